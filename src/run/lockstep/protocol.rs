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
//! Under `sarsa-test-learning` (SPEC 8.3) a test is a SARSA episode on the target that
//! learns in the same table: a target state starts its slots at `learn[s]`, the matching
//! training state's, or 4 slots of its own after the table's (0 on its legal actions).

use std::collections::HashMap;
use std::sync::Arc;

use crate::agents::{Algorithm, BitSet, Trace};
use crate::explore::Exploration;
use crate::fidelity::{NO_STEP_CAP, Variant};
use crate::mdp::Mdp;
use crate::noise::{EpisodeNoise, Generator, Phase};
use crate::run::{Protocol, RunError, RunResult, RunSpec, TargetCurve, Worlds};
use crate::seed::{self, stream};

use super::generator::Xoshiro128pp;
use super::policy::{Rule, decide, top};
use super::sampler::{ACTIONS, Ground, Table};

/// The generator of the engine's δ draws (whatever engine a spec asks for: a bench runs
/// the same specs on both engines).
pub const GENERATOR: Generator = Generator::Hashed;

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
            worlds.prepare_with(r, GENERATOR)?;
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
            let noise = |w| worlds.episode_noise(w, r.noise_seed(), f, GENERATOR);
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
    /// Per target state, its 4 Q slots; `None` when the target's states are the training
    /// states (the same MDP, not aliased): a test then reads a state's own 4 slots, one
    /// contiguous load instead of 4 through the table (the values are the same: an illegal
    /// action's own slot holds −∞ forever, as the table's −∞ slot does).
    pub slots: Option<Vec<[u32; ACTIONS]>>,
    /// Under `sarsa-test-learning`: per target state, the start of its 4 learning slots.
    pub learn: Option<Vec<u32>>,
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
    /// Whether `qbase[s]` is 4·s (every run but an aliased one's): the lanes then compute
    /// it instead of loading it.
    pub qbase_is_dense: bool,
    /// The slot that holds 0 (a target state the training MDP lacks).
    zero: u32,
    /// The table's length: the training states' slots, the 0 and −∞ slots, then the
    /// learning slots of target states the training MDP lacks.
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
            let world = worlds.world(w, spec.noise_seed(), fidelity, GENERATOR, episode)?;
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
        let (zero, neg) = (
            (ACTIONS * mdp.n_states()) as u32,
            (ACTIONS * mdp.n_states() + 1) as u32,
        );
        let mut q_len = ACTIONS * mdp.n_states() + 2;
        let test_learning = fidelity.contains(Variant::SarsaTestLearning);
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
            let slots = row_map.map(|map| {
                (0..tm.n_states())
                    .map(|s| {
                        let rows = tm.rows(s);
                        std::array::from_fn(|k| {
                            if k >= rows.len() {
                                return neg;
                            }
                            map[rows.start + k].map_or(zero, |tr| {
                                let ts = mdp.row_state(tr as usize);
                                qbase[ts] + (tr - mdp.row_start[ts])
                            })
                        })
                    })
                    .collect()
            });
            // The matching state's slots start at the training state's first one: matched
            // states have the same actions in the same order.
            let learn = test_learning.then(|| {
                (0..tm.n_states())
                    .map(|s| {
                        let first = tm.rows(s).start;
                        match row_map {
                            None => qbase[s],
                            Some(map) => match map[first] {
                                Some(tr) => {
                                    let ts = mdp.row_state(tr as usize);
                                    qbase[ts] + (tr - mdp.row_start[ts])
                                }
                                None => {
                                    q_len += ACTIONS;
                                    (q_len - ACTIONS) as u32
                                }
                            },
                        }
                    })
                    .collect()
            });
            let tid = seed::stable_hash(t.name().as_bytes());
            targets.push(TargetSetup {
                ground: g,
                noise: episode.as_ref(),
                slots,
                learn,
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
            qbase_is_dense: !aliased,
            qbase,
            zero,
            q_len,
            agent_seed: seed::derive(&[spec.sweep_seed, stream::AGENT, id]),
            env_seed: seed::derive(&[spec.sweep_seed, stream::ENV, id]),
            targets,
        })
    }

    /// The Q table before learning: 0 on the legal slots, −∞ elsewhere, then 0 and −∞, then
    /// the target states' own learning slots likewise.
    pub fn initial_q(&self) -> Vec<f32> {
        let mut q = vec![f32::NEG_INFINITY; self.q_len];
        let mut legal = |base: u32, n: u8| {
            for k in 0..n as usize {
                q[base as usize + k] = 0.0;
            }
        };
        for (s, &b) in self.qbase.iter().enumerate() {
            legal(b, self.train.table.n_legal[s]);
        }
        for t in &self.targets {
            for (s, &b) in t.learn.iter().flatten().enumerate() {
                if b > self.zero {
                    legal(b, t.ground.table.n_legal[s]);
                }
            }
        }
        q[self.zero as usize] = 0.0;
        q
    }

    /// The rule of a learning test after block `block` (`sarsa-test-learning`): exploring
    /// as in training after the first episode.
    pub fn test_learning_rule(&self, block: usize) -> Rule {
        self.train_rule((block + 1) * self.protocol.train_episodes_per_block)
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

/// The Q slots a greedy test reads in target state `s` (see [`TargetSetup::slots`]).
#[inline(always)]
pub fn test_slots(
    q: &[f32],
    slots: Option<&[[u32; ACTIONS]]>,
    qbase: &[u32],
    s: usize,
) -> [f32; ACTIONS] {
    match slots {
        None => slots_at(q, qbase[s] as usize),
        Some(slots) => slots_of(q, &slots[s]),
    }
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
            let train = (&setup.train, setup.qbase.as_slice());
            let (ret, n, cut) = match setup.learner {
                Learner::QLearning => qlearning(setup, &mut q, rule, streams, &mut trace),
                Learner::Sarsa | Learner::SarsaAuthors => {
                    sarsa(setup, train, &mut q, rule, streams, Some(&mut trace))
                }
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
                let (ret, n, cut) = match &t.learn {
                    None => test(setup, t, &q, agent, env),
                    Some(bases) => {
                        let rule = setup.test_learning_rule(block);
                        sarsa(
                            setup,
                            (&t.ground, bases.as_slice()),
                            &mut q,
                            rule,
                            (agent, env),
                            None,
                        )
                    }
                };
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

/// A SARSA episode on `world` whose states' slots start at `qbase` (the training world, or
/// a target under `sarsa-test-learning`, untraced); under `sarsa-update` the bootstrap
/// action is a second draw, which is then the remembered one (SPEC 8.2).
fn sarsa(
    setup: &RunSetup,
    (g, qbase): (&Ground, &[u32]),
    q: &mut [f32],
    rule: Rule,
    (agent, env): (&mut Xoshiro128pp, &mut Xoshiro128pp),
    mut trace: Option<&mut Trace>,
) -> Outcome {
    let authors = setup.learner == Learner::SarsaAuthors;
    let t = g.table;
    let mut s = 0usize;
    let mut ret = 0.0;
    if let Some(trace) = trace.as_deref_mut() {
        trace.visited_states.insert(s);
    }
    let b = qbase[s] as usize;
    let mut a = decide(slots_at(q, b), t.n_legal[s] as u32, rule, agent.pair()) as usize;
    let mut qa = b + a;
    for step in 1..=setup.max_steps {
        let row = t.row_start[s] as usize + a;
        let (s2, r, done) = g.step(s, row, env.pair());
        let s2 = s2 as usize;
        if let Some(trace) = trace.as_deref_mut() {
            trace.taken_rows.insert(row);
            trace.visited_states.insert(s2);
        }
        ret += r as f64;
        if done {
            update(&mut q[qa], setup.alpha, r);
            return (ret, step, false);
        }
        let b2 = qbase[s2] as usize;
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
        let values = test_slots(q, target.slots.as_deref(), &setup.qbase, s);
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
