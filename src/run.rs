//! The experiment protocol (SPEC 5.3): one run trains one agent on one world and tests it
//! on every target after each block of training episodes.
//!
//! A run is a pure function of its spec: `run(spec, worlds)` gives the same result for the
//! same spec, whatever thread or process computes it, and whatever else it is computed with.
//! Its random streams are derived from (sweep seed, run identity); a target's δ draw from
//! (target MDP identity, sweep seed, seed k), so L and G of seed k face the same noisy world.

use std::collections::HashMap;
use std::sync::Arc;

use crate::agents::{
    AgentSpec, Algorithm, BitSet, Episode, EpisodeOutcome, Streams, Trace, qlearning, sarsa,
};
use crate::explore::greedy;
use crate::games::{Dynamics, GameError};
use crate::layout::{Layout, LayoutError};
use crate::mdp::Mdp;
use crate::noise::{DeltaEnv, NoiseError, UnitNoise, World};
use crate::seed::{self, stream};

/// A world to train or test in: a layout, the game's dynamics, and a noise level.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WorldSpec {
    /// The layout's name (for humans); `layout_text` is what counts.
    pub layout: String,
    pub layout_text: String,
    pub dynamics: Dynamics,
    /// Noise σ; 0 = the noise-free MDP.
    pub sigma: f64,
}

impl WorldSpec {
    /// `layout/dynamics/σ`, e.g. `v2/directional:0.3/0.5`.
    pub fn name(&self) -> String {
        format!("{}/{}/{}", self.layout, self.dynamics, self.sigma)
    }

    /// The world's MDP, without the noise.
    fn mdp_key(&self) -> (String, String) {
        (self.layout_text.clone(), self.dynamics.to_string())
    }
}

/// The seed of the δ draws of seed k in a sweep: every noisy world of seed k is drawn from it
/// (with the world's MDP identity), so L and G of seed k face the same target.
pub fn noise_seed(sweep_seed: u64, k: u64) -> u64 {
    seed::derive(&[sweep_seed, stream::NOISE, k])
}

/// Episode counts of the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Protocol {
    /// Number of blocks; each is followed by a test on every target (100).
    pub blocks: usize,
    /// Training episodes per block (10).
    pub train_episodes_per_block: usize,
    /// Greedy test episodes per target after each block (10).
    pub test_episodes: usize,
    /// Step cap of every episode (1000).
    pub max_steps: usize,
}

impl Default for Protocol {
    fn default() -> Protocol {
        Protocol {
            blocks: 100,
            train_episodes_per_block: 10,
            test_episodes: 10,
            max_steps: 1000,
        }
    }
}

/// Everything one run depends on.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunSpec {
    pub train: WorldSpec,
    pub targets: Vec<WorldSpec>,
    pub agent: AgentSpec,
    pub protocol: Protocol,
    pub sweep_seed: u64,
    /// The seed index k (0 .. seeds).
    pub seed: u64,
}

impl RunSpec {
    /// A stable identity of the run's training: what its streams are derived from. The
    /// targets are not part of it, so a run tested on more targets trains identically.
    pub fn identity(&self) -> u64 {
        let bytes = bincode::serde::encode_to_vec(
            (
                &self.train,
                &self.agent,
                &self.protocol,
                self.sweep_seed,
                self.seed,
            ),
            bincode::config::standard(),
        )
        .expect("encoding plain data cannot fail");
        seed::stable_hash(&bytes)
    }

    /// The seed of the δ draw of a noisy world in this run (shared by L and G of seed k).
    pub fn noise_seed(&self) -> u64 {
        noise_seed(self.sweep_seed, self.seed)
    }
}

/// The learning curve of a run on one target.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TargetCurve {
    pub target: String,
    /// Mean undiscounted return of the test episodes after each block.
    pub scores: Vec<f64>,
    /// Test episodes cut by the step cap.
    pub truncated: u32,
}

/// What a run produces.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunResult {
    pub targets: Vec<TargetCurve>,
    /// Undiscounted return of every training episode.
    pub train_returns: Vec<f64>,
    pub train_truncated: u32,
    /// States visited and rows taken during training, in the training MDP's numbering.
    pub visited_states: BitSet,
    pub taken_rows: BitSet,
    /// Environment steps, training and test (for throughput figures).
    pub steps: u64,
}

/// Why a run cannot be made.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum RunError {
    #[error(transparent)]
    Layout(#[from] LayoutError),
    #[error(transparent)]
    Game(#[from] GameError),
    #[error(transparent)]
    Noise(#[from] NoiseError),
    #[error(
        "target {target} is on layout {target_layout}, but the agent trains on {train_layout}: targets must share the training layout"
    )]
    OtherLayout {
        target: String,
        target_layout: String,
        train_layout: String,
    },
    #[error("the protocol needs at least one {0}")]
    EmptyProtocol(&'static str),
    #[error("a run needs at least one target")]
    NoTargets,
    #[error("world {0} was not prepared")]
    NotPrepared(String),
    #[error("agent {0} is not tabular: DQN runs are run by indoor-dqn")]
    NotTabular(&'static str),
}

/// Which MDP a world is: (layout text, dynamics).
type MdpKey = (String, String);

/// The models a set of runs needs, each built once: MDPs, δ-environments, and the row
/// matching between a training MDP and a target MDP.
#[derive(Default)]
pub struct Worlds {
    mdps: HashMap<(String, String), Arc<Mdp>>,
    /// One unit draw per (MDP, noise seed), shared by every σ.
    units: HashMap<((String, String), u64), Arc<UnitNoise>>,
    noise: HashMap<((String, String), u64, u64), Arc<DeltaEnv>>,
    row_maps: HashMap<(MdpKey, MdpKey), Arc<Vec<Option<u32>>>>,
}

impl Worlds {
    pub fn new() -> Worlds {
        Worlds::default()
    }

    /// Builds whatever `spec` needs that is not built yet.
    pub fn prepare(&mut self, spec: &RunSpec) -> Result<(), RunError> {
        validate(spec)?;
        for w in std::iter::once(&spec.train).chain(&spec.targets) {
            let key = w.mdp_key();
            if !self.mdps.contains_key(&key) {
                let layout = Layout::parse(&w.layout, &w.layout_text)?;
                self.mdps
                    .insert(key.clone(), Arc::new(Mdp::build(&layout, w.dynamics)?));
            }
            if w.sigma > 0.0 {
                let nkey = (key.clone(), w.sigma.to_bits(), spec.noise_seed());
                if !self.noise.contains_key(&nkey) {
                    let unit = self
                        .units
                        .entry((key.clone(), spec.noise_seed()))
                        .or_insert_with(|| {
                            Arc::new(UnitNoise::new(&self.mdps[&key], spec.noise_seed()))
                        });
                    self.noise
                        .insert(nkey, Arc::new(DeltaEnv::scaled(unit.clone(), w.sigma)?));
                }
            } else if w.sigma < 0.0 || !w.sigma.is_finite() {
                return Err(NoiseError::BadSigma(w.sigma).into());
            }
        }
        let train_key = spec.train.mdp_key();
        for t in &spec.targets {
            let pair = (train_key.clone(), t.mdp_key());
            if pair.0 != pair.1 && !self.row_maps.contains_key(&pair) {
                let map = self.mdps[&pair.1].match_rows(&self.mdps[&pair.0]);
                self.row_maps.insert(pair, Arc::new(map));
            }
        }
        Ok(())
    }

    /// The MDP of a world (prepared before).
    pub fn mdp(&self, w: &WorldSpec) -> Result<&Arc<Mdp>, RunError> {
        self.mdps
            .get(&w.mdp_key())
            .ok_or_else(|| RunError::NotPrepared(w.name()))
    }

    /// The world `w` as seed `noise_seed` meets it: its MDP and, if noisy, that seed's δ draw
    /// (prepared before).
    pub fn world<'a>(&'a self, w: &WorldSpec, noise_seed: u64) -> Result<World<'a>, RunError> {
        let mdp = self.mdp(w)?;
        let noise = if w.sigma > 0.0 {
            let key = (w.mdp_key(), w.sigma.to_bits(), noise_seed);
            Some(
                self.noise
                    .get(&key)
                    .ok_or_else(|| RunError::NotPrepared(w.name()))?
                    .as_ref(),
            )
        } else {
            None
        };
        Ok(World { mdp, noise })
    }

    /// Drops the δ-environments (they are per seed; MDPs are kept).
    pub fn clear_noise(&mut self) {
        self.units.clear();
        self.noise.clear();
    }
}

fn validate(spec: &RunSpec) -> Result<(), RunError> {
    let p = &spec.protocol;
    for (value, what) in [
        (p.blocks, "block"),
        (p.train_episodes_per_block, "training episode per block"),
        (p.test_episodes, "test episode"),
        (p.max_steps, "step per episode"),
    ] {
        if value == 0 {
            return Err(RunError::EmptyProtocol(what));
        }
    }
    if spec.targets.is_empty() {
        return Err(RunError::NoTargets);
    }
    for t in &spec.targets {
        if t.layout_text != spec.train.layout_text {
            return Err(RunError::OtherLayout {
                target: t.name(),
                target_layout: t.layout.clone(),
                train_layout: spec.train.layout.clone(),
            });
        }
    }
    Ok(())
}

/// Runs the protocol: `blocks` × (train `train_episodes_per_block` episodes, then test
/// `test_episodes` greedy episodes on every target).
pub fn run(spec: &RunSpec, worlds: &Worlds) -> Result<RunResult, RunError> {
    validate(spec)?;
    // The learner is chosen once, so the episode loop is the same as before DQN existed.
    type TrainEpisode = fn(&mut [f64], &Episode, &mut Streams, &mut Trace) -> EpisodeOutcome;
    let train_episode: TrainEpisode = match spec.agent.algorithm {
        Algorithm::QLearning => qlearning::train_episode,
        Algorithm::Sarsa => sarsa::train_episode,
        Algorithm::Dqn(_) => return Err(RunError::NotTabular(spec.agent.name())),
    };
    let p = spec.protocol;
    let id = spec.identity();
    let train = worlds.world(&spec.train, spec.noise_seed())?;
    let train_key = spec.train.mdp_key();
    let mdp = train.mdp;
    let mut q = vec![0.0; mdp.n_rows()];
    let mut streams = Streams {
        agent: seed::rng(&[spec.sweep_seed, stream::AGENT, id]),
        env: seed::rng(&[spec.sweep_seed, stream::ENV, id]),
    };
    let mut trace = Trace {
        visited_states: BitSet::new(mdp.n_states()),
        taken_rows: BitSet::new(mdp.n_rows()),
    };

    struct Target<'a> {
        world: World<'a>,
        row_map: Option<&'a [Option<u32>]>,
        streams: Streams,
        curve: TargetCurve,
    }
    let mut targets = Vec::with_capacity(spec.targets.len());
    for t in &spec.targets {
        let row_map = if t.mdp_key() == train_key {
            None
        } else {
            let pair = (train_key.clone(), t.mdp_key());
            Some(
                worlds
                    .row_maps
                    .get(&pair)
                    .ok_or_else(|| RunError::NotPrepared(t.name()))?
                    .as_slice(),
            )
        };
        let tid = seed::stable_hash(t.name().as_bytes());
        targets.push(Target {
            world: worlds.world(t, spec.noise_seed())?,
            row_map,
            streams: Streams {
                agent: seed::rng(&[spec.sweep_seed, stream::AGENT, id, tid]),
                env: seed::rng(&[spec.sweep_seed, stream::ENV, id, tid]),
            },
            curve: TargetCurve {
                target: t.name(),
                scores: Vec::with_capacity(p.blocks),
                truncated: 0,
            },
        });
    }

    let mut train_returns = Vec::with_capacity(p.blocks * p.train_episodes_per_block);
    let mut train_truncated = 0;
    let mut steps = 0u64;
    for block in 0..p.blocks {
        for e in 0..p.train_episodes_per_block {
            let ep = Episode {
                world: train,
                agent: &spec.agent,
                index: block * p.train_episodes_per_block + e,
                max_steps: p.max_steps,
            };
            let out = train_episode(&mut q, &ep, &mut streams, &mut trace);
            train_returns.push(out.ret);
            train_truncated += out.truncated as u32;
            steps += out.steps as u64;
        }
        for t in &mut targets {
            let mut total = 0.0;
            for _ in 0..p.test_episodes {
                let (ret, n, truncated) =
                    test_episode(&q, t.row_map, t.world, p.max_steps, &mut t.streams);
                total += ret;
                steps += n as u64;
                t.curve.truncated += truncated as u32;
            }
            t.curve.scores.push(total / p.test_episodes as f64);
        }
    }
    Ok(RunResult {
        targets: targets.into_iter().map(|t| t.curve).collect(),
        train_returns,
        train_truncated,
        visited_states: trace.visited_states,
        taken_rows: trace.taken_rows,
        steps,
    })
}

/// One greedy episode on a target: no learning, no exploration. `row_map` maps the target's
/// rows to the training Q table's; a row with no match (a state never in the training MDP)
/// has Q = 0. Returns (return, steps, truncated).
fn test_episode(
    q: &[f64],
    row_map: Option<&[Option<u32>]>,
    world: World,
    max_steps: usize,
    rng: &mut Streams,
) -> (f64, usize, bool) {
    let mdp = world.mdp;
    let mut s = 0;
    let mut ret = 0.0;
    let mut values = [0.0; 8];
    for step in 1..=max_steps {
        let rows = mdp.rows(s);
        let n = rows.len();
        let a = match row_map {
            None => rows.start + greedy(&q[rows], &mut rng.agent),
            Some(map) => {
                for (v, r) in values.iter_mut().zip(rows.clone()) {
                    *v = map[r].map_or(0.0, |tr| q[tr as usize]);
                }
                rows.start + greedy(&values[..n], &mut rng.agent)
            }
        };
        let (s_next, r) = world.step(s, a, &mut rng.env);
        ret += r;
        s = s_next;
        if mdp.kind[s].is_terminal() {
            return (ret, step, false);
        }
    }
    (ret, max_steps, true)
}

/// Runs a job's runs, seed by seed so that each seed's δ-environments are built once and
/// shared by its runs (L and G of a seed face the same draw). Results come back in the
/// job's order. `should_stop` is polled between runs; `Ok(None)` means it said stop.
pub fn run_job(
    runs: &[RunSpec],
    should_stop: &dyn Fn() -> bool,
) -> Result<Option<Vec<RunResult>>, RunError> {
    let mut seeds: Vec<u64> = Vec::new();
    for r in runs {
        if !seeds.contains(&r.seed) {
            seeds.push(r.seed);
        }
    }
    let mut results: Vec<Option<RunResult>> = vec![None; runs.len()];
    let mut worlds = Worlds::new();
    for seed in seeds {
        worlds.clear_noise();
        let mine: Vec<usize> = (0..runs.len()).filter(|&i| runs[i].seed == seed).collect();
        for &i in &mine {
            worlds.prepare(&runs[i])?;
        }
        for &i in &mine {
            if should_stop() {
                return Ok(None);
            }
            results[i] = Some(run(&runs[i], &worlds)?);
        }
    }
    Ok(Some(
        results
            .into_iter()
            .map(|r| r.expect("every run was run"))
            .collect(),
    ))
}
