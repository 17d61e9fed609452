//! DQN with ε-greedy exploration (Mnih et al. 2015; SPEC 7), for S seeds in lockstep.
//!
//!   act:    a_t = a uniformly random legal action with probability ε_t,
//!                 else argmax_{a legal in s_t} Q(o(s_t), a; θ)          (random ties)
//!           ε_t = ε_start + (ε_end − ε_start) · min(1, t / T_ε)
//!   store:  (s_t, a_t, r_t, s_{t+1}, terminal_{t+1}) in the replay memory D (capacity N)
//!   learn:  every `train_period` steps once |D| ≥ `learning_starts`, a minibatch from D:
//!           y = r + γ (1 − terminal) max_{a' legal in s'} Q(o(s'), a'; θ⁻)
//!           θ ← Adam(θ, ∇_θ mean_minibatch (y − Q(o(s), a; θ))²)
//!   target: θ⁻ ← θ every C gradient steps
//!
//! o(s) is the grid observation of state s (`obs`). Each seed has its own θ, θ⁻, Adam
//! moments, D, random streams and δ draw; the seeds share only the tensors' leading
//! dimension. All seeds start together and take one step per tick, so t (and with it ε and
//! whether to learn) is the same for every seed that is still training; a seed whose
//! training is over stops acting, and its further (harmless) updates are never read.
//!
//! Per seed the order of events is exactly that of training it alone: act and store; learn;
//! copy the target; if the episode ended, count it, and after every block of training
//! episodes test greedily on every target (SPEC 5.3).

use std::time::{Duration, Instant};

use indoor_core::agents::{BitSet, DqnParams, Streams, Trace};
use indoor_core::explore::greedy;
use indoor_core::games::StateKind;
use indoor_core::mdp::Mdp;
use indoor_core::noise::World;
use indoor_core::run::{Protocol, TargetCurve};
use rand::RngExt;

use serde::Serialize;

use crate::allocated;
use crate::net::{ACTIONS, Minibatch, NetBytes, QNetwork};
use crate::obs::Observations;
use crate::replay::{Replay, Transition};
use crate::{DqnError, Rng};

/// ε at step t.
pub fn epsilon(p: &DqnParams, t: usize) -> f64 {
    let progress = if p.epsilon_decay_steps == 0 {
        1.0
    } else {
        (t as f64 / p.epsilon_decay_steps as f64).min(1.0)
    };
    p.epsilon_start + (p.epsilon_end - p.epsilon_start) * progress
}

/// The reward the network learns from for a step into `next` with the game's reward `r`
/// (SPEC 3): `r` itself, or under `authors_rewards` the authors' PacmanDQN remap (SPEC 7):
/// +500 for a win, −500 for a loss, +10 for a step that eats food, −1 for any other step.
/// The returns recorded in the curves are always the game's.
pub fn learned_reward(p: &DqnParams, mdp: &Mdp, next: usize, r: f64) -> f64 {
    if !p.authors_rewards {
        return r;
    }
    match mdp.kind[next] {
        StateKind::Win => 500.0,
        StateKind::Lose => -500.0,
        StateKind::Live if r > 0.0 => 10.0,
        StateKind::Live => -1.0,
    }
}

/// The legal actions of every state of an MDP: which action each row is, as a 0/1 mask.
#[derive(Debug, Clone)]
pub struct Legal {
    mask: Vec<[f32; ACTIONS]>,
}

impl Legal {
    pub fn new(mdp: &Mdp) -> Legal {
        let mask = (0..mdp.n_states())
            .map(|s| {
                let mut m = [0.0; ACTIONS];
                for r in mdp.rows(s) {
                    m[mdp.row_action[r] as usize] = 1.0;
                }
                m
            })
            .collect();
        Legal { mask }
    }

    pub fn mask(&self, s: usize) -> &[f32; ACTIONS] {
        &self.mask[s]
    }

    pub fn bytes(&self) -> usize {
        allocated(&self.mask)
    }
}

/// Bytes of a lockstep training, each figure from the allocations that hold it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Memory {
    /// One seed's replay memory once full (the configured capacity).
    pub replay_at_capacity: usize,
    /// One seed's network; None where it lives on a device.
    pub network: Option<NetBytes>,
    /// One seed's share of the trainer's minibatch and acting buffers.
    pub minibatch: usize,
    /// One seed's trace: the states it visited and the rows it took, one bit each.
    pub trace: usize,
    /// The sum of the four above.
    pub per_seed: usize,
    /// Shared by all seeds, once per MDP: the observations and legal-action masks of the
    /// training MDP and of each target's.
    pub shared: usize,
}

impl Memory {
    /// Bytes of `seeds` seeds batched: `seeds` × per seed + shared.
    pub fn for_seeds(&self, seeds: usize) -> usize {
        seeds * self.per_seed + self.shared
    }
}

/// Chooses among the legal rows of `s` by their Q values `q` (indexed by action): greedy
/// with random ties, or with probability `eps` uniformly at random. Returns the row.
fn choose(mdp: &Mdp, s: usize, q: &[f32], eps: f64, rng: &mut Rng) -> usize {
    let rows = mdp.rows(s);
    if eps > 0.0 && rng.random::<f64>() < eps {
        return rows.start + rng.random_range(0..rows.len());
    }
    let mut values = [0.0; ACTIONS];
    for (v, r) in values.iter_mut().zip(rows.clone()) {
        *v = q[mdp.row_action[r] as usize] as f64;
    }
    rows.start + greedy(&values[..rows.len()], rng)
}

/// Where the time of a run goes.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timers {
    /// Forward passes (acting, targets, tests), backward passes and Adam.
    pub network: Duration,
    /// Drawing minibatches and assembling their observations.
    pub replay: Duration,
    /// Environment steps, traces and bookkeeping.
    pub env: Duration,
}

/// A target world as one seed is tested on it.
pub struct Target<'a> {
    pub world: World<'a>,
    /// Index into the trainer's target observations.
    pub obs: usize,
    pub streams: Streams,
    pub curve: TargetCurve,
}

/// One seed's part of the lockstep training.
pub struct Seed<'a> {
    pub world: World<'a>,
    /// Exploration and ties (`agent`), transitions (`env`): as the tabular agents.
    pub streams: Streams,
    pub replay_rng: Rng,
    pub targets: Vec<Target<'a>>,
    pub replay: Replay,
    pub trace: Trace,
    state: usize,
    ret: f64,
    episode_steps: usize,
    episodes: usize,
    pub train_returns: Vec<f64>,
    pub train_truncated: u32,
    pub steps: u64,
    pub finished: bool,
}

impl<'a> Seed<'a> {
    pub fn new(
        world: World<'a>,
        streams: Streams,
        replay_rng: Rng,
        targets: Vec<Target<'a>>,
        params: &DqnParams,
    ) -> Seed<'a> {
        let mdp = world.mdp;
        let mut trace = Trace {
            visited_states: BitSet::new(mdp.n_states()),
            taken_rows: BitSet::new(mdp.n_rows()),
        };
        trace.visited_states.insert(0);
        Seed {
            world,
            streams,
            replay_rng,
            targets,
            replay: Replay::new(params.replay_capacity),
            trace,
            state: 0,
            ret: 0.0,
            episode_steps: 0,
            episodes: 0,
            train_returns: Vec::new(),
            train_truncated: 0,
            steps: 0,
            finished: false,
        }
    }
}

/// S seeds of one (training world, agent, protocol) trained in lockstep.
pub struct Trainer<'a> {
    pub params: DqnParams,
    pub protocol: Protocol,
    pub seeds: Vec<Seed<'a>>,
    net: Box<dyn QNetwork>,
    /// Buffers reused every step: the acting observations and Q values, the minibatch.
    act_x: Vec<f32>,
    act_q: Vec<f32>,
    batch: Minibatch,
    train_obs: &'a Observations,
    train_legal: &'a Legal,
    target_obs: &'a [(Observations, Legal)],
    /// Steps taken by every seed still training.
    pub t: usize,
    pub gradient_steps: usize,
    pub timers: Timers,
}

impl<'a> Trainer<'a> {
    /// `init_rngs[k]` draws seed k's initial θ (θ⁻ = θ).
    pub fn new(
        params: DqnParams,
        protocol: Protocol,
        seeds: Vec<Seed<'a>>,
        init_rngs: &mut [Rng],
        train_obs: &'a Observations,
        train_legal: &'a Legal,
        target_obs: &'a [(Observations, Legal)],
    ) -> Result<Trainer<'a>, DqnError> {
        let net = network(train_obs.grid, &params, init_rngs)?;
        let (n, rows) = (seeds.len(), seeds.len() * params.batch_size);
        let len = train_obs.grid.len();
        let batch = Minibatch {
            x: Vec::with_capacity(rows * len),
            x_next: Vec::with_capacity(rows * len),
            actions: Vec::with_capacity(rows),
            rewards: Vec::with_capacity(rows),
            discount: Vec::with_capacity(rows),
            legal_next: Vec::with_capacity(rows),
        };
        Ok(Trainer {
            params,
            protocol,
            seeds,
            net,
            act_x: vec![0.0; n * len],
            act_q: vec![0.0; n * ACTIONS],
            batch,
            train_obs,
            train_legal,
            target_obs,
            t: 0,
            gradient_steps: 0,
            timers: Timers::default(),
        })
    }

    pub fn done(&self) -> bool {
        self.seeds.iter().all(|s| s.finished)
    }

    /// What computes the network.
    pub fn network(&self) -> &'static str {
        self.net.name()
    }

    /// Bytes per seed and shared (the seeds all have the same replay capacity and network).
    pub fn memory(&self) -> Memory {
        let n = self.seeds.len().max(1);
        let b = &self.batch;
        let buffers = allocated(&b.x)
            + allocated(&b.x_next)
            + allocated(&b.actions)
            + allocated(&b.rewards)
            + allocated(&b.discount)
            + allocated(&b.legal_next)
            + allocated(&self.act_x)
            + allocated(&self.act_q);
        let (replay, trace) = self.seeds.first().map_or((0, 0), |s| {
            let t = &s.trace;
            (
                s.replay.bytes_at_capacity(),
                allocated(&t.visited_states.words) + allocated(&t.taken_rows.words),
            )
        });
        let network = self.net.seed_bytes();
        let minibatch = buffers / n;
        let shared = self.train_obs.bytes()
            + self.train_legal.bytes()
            + self
                .target_obs
                .iter()
                .map(|(o, l)| o.bytes() + l.bytes())
                .sum::<usize>();
        Memory {
            replay_at_capacity: replay,
            network,
            minibatch,
            trace,
            per_seed: replay + network.map_or(0, |b| b.total()) + minibatch + trace,
            shared,
        }
    }

    /// One step of every seed still training, then learning, then the ends of episodes.
    pub fn tick(&mut self) -> Result<(), DqnError> {
        let clock = Instant::now();
        let len = self.train_obs.grid.len();
        for (x, seed) in self.act_x.chunks_exact_mut(len).zip(&self.seeds) {
            x.copy_from_slice(self.train_obs.get(seed.state));
        }
        self.net.q_values(&self.act_x, 1, &mut self.act_q)?;
        let q = &self.act_q;
        self.timers.network += clock.elapsed();

        let clock = Instant::now();
        let eps = epsilon(&self.params, self.t);
        let max_steps = self.protocol.max_steps;
        let mut ended = Vec::new();
        for (k, seed) in self.seeds.iter_mut().enumerate() {
            if seed.finished {
                continue;
            }
            let mdp = seed.world.mdp;
            let s = seed.state;
            let row = choose(
                mdp,
                s,
                &q[k * ACTIONS..(k + 1) * ACTIONS],
                eps,
                &mut seed.streams.agent,
            );
            let (next, r) = seed.world.step(s, row, &mut seed.streams.env);
            seed.trace.taken_rows.insert(row);
            seed.trace.visited_states.insert(next);
            let terminal = mdp.kind[next].is_terminal();
            seed.replay.push(Transition {
                s: s as u32,
                action: mdp.row_action[row],
                reward: learned_reward(&self.params, mdp, next, r) as f32,
                next: next as u32,
                terminal,
            });
            seed.ret += r;
            seed.state = next;
            seed.episode_steps += 1;
            seed.steps += 1;
            if terminal || seed.episode_steps == max_steps {
                seed.train_truncated += !terminal as u32;
                ended.push(k);
            }
        }
        self.t += 1;
        self.timers.env += clock.elapsed();

        let p = self.params;
        if self.t >= p.learning_starts && self.t.is_multiple_of(p.train_period) {
            self.learn()?;
            self.gradient_steps += 1;
            if self.gradient_steps.is_multiple_of(p.target_update_period) {
                let clock = Instant::now();
                self.net.sync_target()?;
                self.timers.network += clock.elapsed();
            }
        }

        let per_block = self.protocol.train_episodes_per_block;
        let total = self.protocol.blocks * per_block;
        for k in ended {
            let seed = &mut self.seeds[k];
            seed.train_returns.push(seed.ret);
            seed.ret = 0.0;
            seed.state = 0;
            seed.episode_steps = 0;
            seed.episodes += 1;
            if seed.episodes.is_multiple_of(per_block) {
                self.test(k)?;
            }
            let seed = &mut self.seeds[k];
            seed.finished = seed.episodes == total;
        }
        Ok(())
    }

    /// One gradient step of every seed on a minibatch from its own replay memory.
    fn learn(&mut self) -> Result<(), DqnError> {
        let clock = Instant::now();
        let b = &mut self.batch;
        b.clear();
        for seed in &mut self.seeds {
            for tr in seed
                .replay
                .sample(self.params.batch_size, &mut seed.replay_rng)
            {
                b.x.extend_from_slice(self.train_obs.get(tr.s as usize));
                b.x_next
                    .extend_from_slice(self.train_obs.get(tr.next as usize));
                b.actions.push(tr.action);
                b.rewards.push(tr.reward);
                b.discount.push(if tr.terminal {
                    0.0
                } else {
                    self.params.gamma as f32
                });
                b.legal_next.push(*self.train_legal.mask(tr.next as usize));
            }
        }
        self.timers.replay += clock.elapsed();

        let clock = Instant::now();
        self.net.learn(&self.batch)?;
        self.timers.network += clock.elapsed();
        Ok(())
    }

    /// Seed k's greedy test episodes on every target: no learning, no exploration.
    fn test(&mut self, k: usize) -> Result<(), DqnError> {
        let (tests, max_steps) = (self.protocol.test_episodes, self.protocol.max_steps);
        for j in 0..self.seeds[k].targets.len() {
            let (obs, _) = &self.target_obs[self.seeds[k].targets[j].obs];
            let mdp = self.seeds[k].targets[j].world.mdp;
            // Greedy values do not change during a test: each state is evaluated once.
            let mut cache: Vec<Option<[f32; ACTIONS]>> = vec![None; mdp.n_states()];
            let (mut total, mut steps, mut truncated) = (0.0, 0u64, 0u32);
            for _ in 0..tests {
                let mut s = 0;
                let mut ended = false;
                for _ in 0..max_steps {
                    let q = match cache[s] {
                        Some(q) => q,
                        None => {
                            let clock = Instant::now();
                            let q = self.net.seed_q_values(k, obs.get(s))?;
                            self.timers.network += clock.elapsed();
                            cache[s] = Some(q);
                            q
                        }
                    };
                    let t = &mut self.seeds[k].targets[j];
                    let row = choose(mdp, s, &q, 0.0, &mut t.streams.agent);
                    let (next, r) = t.world.step(s, row, &mut t.streams.env);
                    total += r;
                    steps += 1;
                    s = next;
                    if mdp.kind[s].is_terminal() {
                        ended = true;
                        break;
                    }
                }
                truncated += !ended as u32;
            }
            let seed = &mut self.seeds[k];
            seed.steps += steps;
            let t = &mut seed.targets[j];
            t.curve.truncated += truncated;
            t.curve.scores.push(total / tests as f64);
        }
        Ok(())
    }
}

/// The network to train with: candle's on the first CUDA GPU with the `cuda` feature when
/// there is one, else the native one.
fn network(
    grid: crate::obs::Grid,
    params: &DqnParams,
    init_rngs: &mut [crate::Rng],
) -> Result<Box<dyn crate::net::QNetwork>, crate::DqnError> {
    #[cfg(feature = "cuda")]
    if let Some(net) = crate::candle_net::CandleNet::on_cuda(grid, params, init_rngs)? {
        return Ok(Box::new(net));
    }
    Ok(Box::new(crate::net::Native::new(grid, params, init_rngs)))
}
