//! The lockstep engine's runs: what a run needs (its tables, Q layout, rules and stream
//! seeds, [`RunSetup`]), and the scalar reference of the algorithm, one run at a time, in
//! the plain order of the protocol. The lanes ([`super::lanes`]) must give its results bit
//! for bit.
//!
//! Q layout: 4 f32 slots per training state (the legal actions in row order, then −∞),
//! then one slot holding 0 (the value of a target state the training MDP does not have)
//! and one holding −∞. An aliased learner (SPEC 8.6) keeps the slots of the first state of
//! each picture only; `qbase[s]` is where state s's slots start. A test on a target reads
//! each target state's slots through `slots[s]` (the matching training state's, 0 or −∞).

use std::collections::HashMap;
use std::sync::Arc;

use crate::agents::{Algorithm, BitSet, Trace};
use crate::explore::Exploration;
use crate::fidelity::{NO_STEP_CAP, Variant};
use crate::mdp::Mdp;
use crate::noise::{EpisodeNoise, Phase};
use crate::run::{Protocol, RunError, RunResult, RunSpec, TargetCurve, Worlds};
use crate::seed::{self, stream};

use super::generator::Xoshiro128pp;
use super::policy::{Rule, decide, top};
use super::sampler::{ACTIONS, Ground, Table};

/// The learning rule of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Learner {
    QLearning,
    Sarsa,
    /// `sarsa-update` (SPEC 8.2): the bootstrap action is a second, independent draw.
    SarsaAuthors,
}

/// The models of a job's runs laid out for the engine: the worlds, a table per MDP, and each
/// run's per-episode noise (`noise-per-episode`: a run draws its own, episode by episode).
pub struct Prepared {
    pub worlds: Worlds,
    tables: HashMap<*const Mdp, Table>,
    /// Per run: the training world's and each target's per-episode noise.
    episode_noise: Vec<(Option<EpisodeNoise>, Vec<Option<EpisodeNoise>>)>,
}

impl Prepared {
    pub fn new(runs: &[RunSpec]) -> Result<Prepared, RunError> {
        let mut worlds = Worlds::new();
        for r in runs {
            worlds.prepare(r)?;
        }
        let mut tables = HashMap::new();
        let mut episode_noise = Vec::with_capacity(runs.len());
        for r in runs {
            let f = r.effective_fidelity();
            for w in std::iter::once(&r.train).chain(&r.targets) {
                let mdp = worlds.mdp_with(w, f)?;
                let key = Arc::as_ptr(mdp);
                if let std::collections::hash_map::Entry::Vacant(e) = tables.entry(key) {
                    e.insert(Table::new(mdp)?);
                }
            }
            let noise = |w| worlds.episode_noise(w, r.noise_seed(), f);
            episode_noise.push((
                noise(&r.train)?,
                r.targets.iter().map(noise).collect::<Result<_, _>>()?,
            ));
        }
        Ok(Prepared {
            worlds,
            tables,
            episode_noise,
        })
    }

    /// The setup of each of `runs` (the runs this was prepared for, in that order).
    pub fn setups<'a>(&'a self, runs: &'a [RunSpec]) -> Result<Vec<RunSetup<'a>>, RunError> {
        runs.iter()
            .zip(&self.episode_noise)
            .map(|(r, noise)| RunSetup::new(r, self, noise))
            .collect()
    }
}

/// A test target of a run.
pub struct TargetSetup<'a> {
    pub ground: Ground<'a>,
    pub noise: Option<&'a EpisodeNoise>,
    /// Per target state, its 4 Q slots.
    pub slots: Vec<[u32; ACTIONS]>,
    pub agent_seed: u64,
    pub env_seed: u64,
    pub name: String,
}

/// Everything one run of the engine reads.
pub struct RunSetup<'a> {
    pub learner: Learner,
    pub exploration: Exploration,
    pub alpha: f32,
    pub gamma: f32,
    pub protocol: Protocol,
    pub max_steps: usize,
    pub train: Ground<'a>,
    pub train_noise: Option<&'a EpisodeNoise>,
    pub train_mdp: &'a Mdp,
    /// Per training state, the start of its Q slots.
    pub qbase: Vec<u32>,
    pub q_len: usize,
    pub agent_seed: u64,
    pub env_seed: u64,
    pub targets: Vec<TargetSetup<'a>>,
}

impl<'a> RunSetup<'a> {
    fn new(
        spec: &RunSpec,
        prepared: &'a Prepared,
        noise: &'a (Option<EpisodeNoise>, Vec<Option<EpisodeNoise>>),
    ) -> Result<RunSetup<'a>, RunError> {
        let fidelity = spec.effective_fidelity();
        let worlds = &prepared.worlds;
        let learner = match spec.agent.algorithm {
            Algorithm::QLearning => Learner::QLearning,
            Algorithm::Sarsa if fidelity.contains(Variant::SarsaUpdate) => Learner::SarsaAuthors,
            Algorithm::Sarsa => Learner::Sarsa,
            Algorithm::Dqn(_) => return Err(RunError::NotTabular(spec.agent.name())),
        };
        let ground = |w, episode: Option<&'a EpisodeNoise>| -> Result<Ground<'a>, RunError> {
            let world = worlds.world(w, spec.noise_seed(), fidelity, episode)?;
            Ok(Ground {
                table: &prepared.tables[&(world.mdp as *const Mdp)],
                world,
            })
        };
        let train = ground(&spec.train, noise.0.as_ref())?;
        let mdp = train.world.mdp;
        let train_key = spec.train.mdp_key(fidelity);
        let aliased = fidelity.contains(Variant::AliasedBall);
        let qbase: Vec<u32> = if aliased {
            let starts = worlds
                .aliases
                .get(&train_key)
                .ok_or_else(|| RunError::NotPrepared(spec.train.name()))?;
            starts
                .iter()
                .map(|&r| (ACTIONS * mdp.row_state(r as usize)) as u32)
                .collect()
        } else {
            (0..mdp.n_states()).map(|s| (ACTIONS * s) as u32).collect()
        };
        let q_len = ACTIONS * mdp.n_states() + 2;
        let (zero, neg) = ((q_len - 2) as u32, (q_len - 1) as u32);
        let id = spec.identity();
        let mut targets = Vec::with_capacity(spec.targets.len());
        for (t, episode) in spec.targets.iter().zip(&noise.1) {
            let g = ground(t, episode.as_ref())?;
            let tm = g.world.mdp;
            let row_map = if !aliased && t.mdp_key(fidelity) == train_key {
                None
            } else {
                let pair = (train_key.clone(), t.mdp_key(fidelity), aliased);
                Some(
                    worlds
                        .row_maps
                        .get(&pair)
                        .ok_or_else(|| RunError::NotPrepared(t.name()))?,
                )
            };
            let slots = (0..tm.n_states())
                .map(|s| {
                    let rows = tm.rows(s);
                    std::array::from_fn(|k| {
                        if k >= rows.len() {
                            return neg;
                        }
                        match row_map {
                            None => qbase[s] + k as u32,
                            Some(map) => map[rows.start + k].map_or(zero, |tr| {
                                let ts = mdp.row_state(tr as usize);
                                qbase[ts] + (tr - mdp.row_start[ts])
                            }),
                        }
                    })
                })
                .collect();
            let tid = seed::stable_hash(t.name().as_bytes());
            targets.push(TargetSetup {
                ground: g,
                noise: episode.as_ref(),
                slots,
                agent_seed: seed::derive(&[spec.sweep_seed, stream::AGENT, id, tid]),
                env_seed: seed::derive(&[spec.sweep_seed, stream::ENV, id, tid]),
                name: t.name(),
            });
        }
        Ok(RunSetup {
            learner,
            exploration: spec.agent.exploration,
            alpha: spec.agent.alpha as f32,
            gamma: spec.agent.gamma as f32,
            protocol: spec.protocol,
            max_steps: if fidelity.contains(Variant::NoStepCap) {
                NO_STEP_CAP
            } else {
                spec.protocol.max_steps
            },
            train,
            train_noise: noise.0.as_ref(),
            train_mdp: mdp,
            qbase,
            q_len,
            agent_seed: seed::derive(&[spec.sweep_seed, stream::AGENT, id]),
            env_seed: seed::derive(&[spec.sweep_seed, stream::ENV, id]),
            targets,
        })
    }

    /// The Q table before learning: 0 on the legal slots, −∞ elsewhere, then 0 and −∞.
    pub fn initial_q(&self) -> Vec<f32> {
        let mut q = vec![f32::NEG_INFINITY; self.q_len];
        for (s, &b) in self.qbase.iter().enumerate() {
            for k in 0..self.train.table.n_legal[s] as usize {
                q[b as usize + k] = 0.0;
            }
        }
        q[self.q_len - 2] = 0.0;
        q
    }

    /// The rule of training episode `index` (ε-greedy's ε depends on it).
    pub fn train_rule(&self, index: usize) -> Rule {
        match self.exploration {
            Exploration::Boltzmann(b) => Rule {
                boltzmann: true,
                inv_temperature: (1.0 / b.temperature) as f32,
                epsilon: 0.0,
            },
            Exploration::EpsilonGreedy(e) => Rule {
                boltzmann: false,
                inv_temperature: 0.0,
                epsilon: e.epsilon(index) as f32,
            },
        }
    }

    pub fn new_trace(&self) -> Trace {
        Trace {
            visited_states: BitSet::new(self.train_mdp.n_states()),
            taken_rows: BitSet::new(self.train_mdp.n_rows()),
        }
    }
}

#[inline(always)]
pub fn slots_at(q: &[f32], b: usize) -> [f32; ACTIONS] {
    [q[b], q[b + 1], q[b + 2], q[b + 3]]
}

#[inline(always)]
pub fn slots_of(q: &[f32], s: &[u32; ACTIONS]) -> [f32; ACTIONS] {
    s.map(|i| q[i as usize])
}

/// One Q update: q ← q + α (target − q).
#[inline(always)]
pub fn update(q: &mut f32, alpha: f32, target: f32) {
    *q += alpha * (target - *q);
}

/// How an episode ended: (return, steps, truncated).
type Outcome = (f64, usize, bool);

/// The scalar reference: the whole protocol of one run, in order.
pub fn run_scalar(setup: &RunSetup) -> RunResult {
    let p = setup.protocol;
    let mut q = setup.initial_q();
    let mut trace = setup.new_trace();
    let mut agent = Xoshiro128pp::seeded(setup.agent_seed);
    let mut env = Xoshiro128pp::seeded(setup.env_seed);
    let mut tests: Vec<(Xoshiro128pp, Xoshiro128pp, TargetCurve)> = setup
        .targets
        .iter()
        .map(|t| {
            (
                Xoshiro128pp::seeded(t.agent_seed),
                Xoshiro128pp::seeded(t.env_seed),
                TargetCurve {
                    target: t.name.clone(),
                    scores: Vec::with_capacity(p.blocks),
                    truncated: 0,
                },
            )
        })
        .collect();
    let mut train_returns = Vec::with_capacity(p.blocks * p.train_episodes_per_block);
    let (mut train_truncated, mut steps) = (0, 0u64);
    for block in 0..p.blocks {
        for e in 0..p.train_episodes_per_block {
            let index = block * p.train_episodes_per_block + e;
            if let Some(noise) = setup.train_noise {
                noise.begin(Phase::Train, index as u64);
            }
            let rule = setup.train_rule(index);
            let streams = (&mut agent, &mut env);
            let (ret, n, cut) = match setup.learner {
                Learner::QLearning => qlearning(setup, &mut q, rule, streams, &mut trace),
                Learner::Sarsa => sarsa(setup, &mut q, rule, streams, &mut trace, false),
                Learner::SarsaAuthors => sarsa(setup, &mut q, rule, streams, &mut trace, true),
            };
            train_returns.push(ret);
            train_truncated += cut as u32;
            steps += n as u64;
        }
        for (t, (agent, env, curve)) in setup.targets.iter().zip(&mut tests) {
            let mut total = 0.0;
            for j in 0..p.test_episodes {
                if let Some(noise) = t.noise {
                    noise.begin(Phase::Test, (block * p.test_episodes + j) as u64);
                }
                let (ret, n, cut) = test(setup, t, &q, agent, env);
                total += ret;
                steps += n as u64;
                curve.truncated += cut as u32;
            }
            curve.scores.push(total / p.test_episodes as f64);
        }
    }
    RunResult {
        targets: tests.into_iter().map(|t| t.2).collect(),
        train_returns,
        train_truncated,
        visited_states: trace.visited_states,
        taken_rows: trace.taken_rows,
        steps,
    }
}

/// A Q-learning training episode: choose in s, step, bootstrap on max Q(s′, ·).
fn qlearning(
    setup: &RunSetup,
    q: &mut [f32],
    rule: Rule,
    (agent, env): (&mut Xoshiro128pp, &mut Xoshiro128pp),
    trace: &mut Trace,
) -> Outcome {
    let (g, t) = (&setup.train, setup.train.table);
    let mut s = 0usize;
    let mut ret = 0.0;
    trace.visited_states.insert(s);
    for step in 1..=setup.max_steps {
        let b = setup.qbase[s] as usize;
        let a = decide(slots_at(q, b), t.n_legal[s] as u32, rule, agent.pair()) as usize;
        let row = t.row_start[s] as usize + a;
        let (s2, r, done) = g.step(s, row, env.pair());
        let s2 = s2 as usize;
        trace.taken_rows.insert(row);
        trace.visited_states.insert(s2);
        let next = if done {
            0.0
        } else {
            top(slots_at(q, setup.qbase[s2] as usize))
        };
        update(&mut q[b + a], setup.alpha, r + setup.gamma * next);
        ret += r as f64;
        s = s2;
        if done {
            return (ret, step, false);
        }
    }
    (ret, setup.max_steps, true)
}

/// A SARSA training episode (`authors`: the bootstrap action is a second draw, which is
/// then the remembered one, SPEC 8.2).
fn sarsa(
    setup: &RunSetup,
    q: &mut [f32],
    rule: Rule,
    (agent, env): (&mut Xoshiro128pp, &mut Xoshiro128pp),
    trace: &mut Trace,
    authors: bool,
) -> Outcome {
    let (g, t) = (&setup.train, setup.train.table);
    let mut s = 0usize;
    let mut ret = 0.0;
    trace.visited_states.insert(s);
    let b = setup.qbase[s] as usize;
    let mut a = decide(slots_at(q, b), t.n_legal[s] as u32, rule, agent.pair()) as usize;
    let mut qa = b + a;
    for step in 1..=setup.max_steps {
        let row = t.row_start[s] as usize + a;
        let (s2, r, done) = g.step(s, row, env.pair());
        let s2 = s2 as usize;
        trace.taken_rows.insert(row);
        trace.visited_states.insert(s2);
        ret += r as f64;
        if done {
            update(&mut q[qa], setup.alpha, r);
            return (ret, step, false);
        }
        let b2 = setup.qbase[s2] as usize;
        let next = slots_at(q, b2);
        let n = t.n_legal[s2] as u32;
        let executed = decide(next, n, rule, agent.pair()) as usize;
        let remembered = if authors {
            decide(next, n, rule, agent.pair()) as usize
        } else {
            executed
        };
        update(&mut q[qa], setup.alpha, r + setup.gamma * next[remembered]);
        s = s2;
        a = executed;
        qa = b2 + remembered;
    }
    (ret, setup.max_steps, true)
}

/// A greedy test episode on a target: no learning, ties broken at random.
fn test(
    setup: &RunSetup,
    target: &TargetSetup,
    q: &[f32],
    agent: &mut Xoshiro128pp,
    env: &mut Xoshiro128pp,
) -> Outcome {
    let (g, t) = (&target.ground, target.ground.table);
    let mut s = 0usize;
    let mut ret = 0.0;
    for step in 1..=setup.max_steps {
        let values = slots_of(q, &target.slots[s]);
        let a = decide(values, t.n_legal[s] as u32, Rule::GREEDY, agent.pair()) as usize;
        let (s2, r, done) = g.step(s, t.row_start[s] as usize + a, env.pair());
        ret += r as f64;
        s = s2 as usize;
        if done {
            return (ret, step, false);
        }
    }
    (ret, setup.max_steps, true)
}
