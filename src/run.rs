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
    AgentSpec, Algorithm, BitSet, Episode, EpisodeOutcome, Keyed, Streams, Trace, qlearning, sarsa,
    sarsa_authors,
};
use crate::explore::greedy;
use crate::fidelity::{Fidelity, NO_STEP_CAP, Variant};
use crate::games::pong::picture;
use crate::games::{Dynamics, GameError, Physics, StateCode};
use crate::jump::PacmanJump;
use crate::layout::{GameKind, Layout, LayoutError};
use crate::mdp::Mdp;
use crate::noise::{
    DeltaEnv, Draw, EpisodeNoise, Noise, NoiseError, Phase, Sign, UnitNoise, World,
};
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

    /// The world's MDP, without the noise, as the fidelity builds it: the cells, the
    /// dynamics the MDP is built with (`teleport-noop` builds `random` for `teleporting:P`)
    /// and whether the authors' physics is used.
    pub fn mdp_key(&self, fidelity: Fidelity) -> MdpKey {
        (
            self.layout_text.clone(),
            model_dynamics(self.dynamics, fidelity).to_string(),
            fidelity.contains(Variant::Physics),
        )
    }
}

/// What identifies a built MDP in [`Worlds`]: (layout text, dynamics built, authors' physics).
pub type MdpKey = (String, String, bool);

/// A row matching: (training MDP, target MDP, matched by picture for an aliased learner).
type RowMapKey = (MdpKey, MdpKey, bool);

/// The dynamics an MDP is built with: the world's, except that under `teleport-noop` the
/// teleporting ghost is the random one (SPEC 8.4: the authors' teleport option is a no-op).
/// The world keeps its own name, so the run identity and the curve names stay distinct.
fn model_dynamics(dynamics: Dynamics, fidelity: Fidelity) -> Dynamics {
    match dynamics {
        Dynamics::Teleporting(_) if fidelity.contains(Variant::TeleportNoop) => Dynamics::Random,
        d => d,
    }
}

/// The one place where an MDP is built from a world under a fidelity.
pub fn build_mdp(
    layout: &Layout,
    dynamics: Dynamics,
    fidelity: Fidelity,
) -> Result<Mdp, GameError> {
    let physics = if fidelity.contains(Variant::Physics) {
        Physics::Authors
    } else {
        Physics::Exact
    };
    Mdp::build_with_physics(layout, model_dynamics(dynamics, fidelity), physics)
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
    /// Which of the authors' variants (SPEC 8) the run uses; the default is exact. Only the
    /// variants that act on the run's game and algorithm count ([`RunSpec::effective_fidelity`]).
    #[serde(default)]
    pub fidelity: Fidelity,
}

impl RunSpec {
    /// A stable identity of the run's training: what its streams are derived from. The
    /// targets are not part of it, so a run tested on more targets trains identically
    /// (except under `sarsa-test-learning`, where tests change the training: there the
    /// target is part of it).
    ///
    /// The effective fidelity enters only when it is not exact, so exact runs keep the
    /// identity (and so the streams and results) they had before the variants existed.
    pub fn identity(&self) -> u64 {
        let fidelity = self.effective_fidelity();
        let config = bincode::config::standard();
        let mut protocol = self.protocol;
        if fidelity.contains(Variant::NoStepCap) {
            // The requested cap does not act: runs that differ only in it are the same run.
            protocol.max_steps = NO_STEP_CAP;
        }
        let core = (
            &self.train,
            &self.agent,
            &protocol,
            self.sweep_seed,
            self.seed,
        );
        let bytes = if fidelity.is_exact() {
            bincode::serde::encode_to_vec(core, config)
        } else if fidelity.contains(Variant::SarsaTestLearning) {
            bincode::serde::encode_to_vec((core, fidelity.to_string(), &self.targets), config)
        } else {
            bincode::serde::encode_to_vec((core, fidelity.to_string()), config)
        }
        .expect("encoding plain data cannot fail");
        seed::stable_hash(&bytes)
    }

    /// The game of the training layout (`None` if the layout does not parse).
    pub fn game(&self) -> Option<GameKind> {
        Layout::parse(&self.train.layout, &self.train.layout_text)
            .ok()
            .map(|l| l.game)
    }

    /// The variants of `fidelity` that act on this run's game and algorithm: what the run
    /// uses and what enters its identity. (A layout that does not parse keeps the requested
    /// set: such a run fails in [`Worlds::prepare`] anyway.)
    pub fn effective_fidelity(&self) -> Fidelity {
        if self.fidelity.is_exact() {
            return Fidelity::EXACT;
        }
        match self.game() {
            Some(game) => self.fidelity.effective(game, self.agent.algorithm),
            None => self.fidelity,
        }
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
    #[error(
        "sarsa-test-learning: a run learns during its tests, so it is tested on one target (the authors train one agent per target), got {0} targets"
    )]
    TestLearningTargets(usize),
    #[error("agent {0} is not tabular: DQN runs are run by indoor-dqn")]
    NotTabular(&'static str),
}

/// The models a set of runs needs, each built once: MDPs, δ-environments, and the row
/// matching between a training MDP and a target MDP (and, under the variants, the PacMan
/// jump rules and the aliased Q keys).
#[derive(Default)]
pub struct Worlds {
    mdps: HashMap<MdpKey, Arc<Mdp>>,
    /// One unit draw per (MDP, noise seed, sign), shared by every σ.
    units: HashMap<(MdpKey, u64, Sign), Arc<UnitNoise>>,
    noise: HashMap<(MdpKey, u64, u64, Sign), Arc<DeltaEnv>>,
    /// Target rows → training Q entries, per (training MDP, target MDP, aliased).
    row_maps: HashMap<RowMapKey, Arc<Vec<Option<u32>>>>,
    jumps: HashMap<MdpKey, Arc<PacmanJump>>,
    /// Per state of a Pong MDP, the first row of the first state with the same picture.
    aliases: HashMap<MdpKey, Arc<Vec<u32>>>,
}

impl Worlds {
    pub fn new() -> Worlds {
        Worlds::default()
    }

    /// Builds whatever `spec` needs that is not built yet.
    pub fn prepare(&mut self, spec: &RunSpec) -> Result<(), RunError> {
        let fidelity = spec.effective_fidelity();
        validate(spec, fidelity)?;
        let sign = noise_sign(fidelity);
        for w in std::iter::once(&spec.train).chain(&spec.targets) {
            let key = w.mdp_key(fidelity);
            if !self.mdps.contains_key(&key) {
                let layout = Layout::parse(&w.layout, &w.layout_text)?;
                let mdp = build_mdp(&layout, w.dynamics, fidelity)?;
                self.mdps.insert(key.clone(), Arc::new(mdp));
            }
            if w.sigma < 0.0 || !w.sigma.is_finite() {
                return Err(NoiseError::BadSigma(w.sigma).into());
            }
            if w.sigma == 0.0 {
                continue;
            }
            if fidelity.contains(Variant::Jump)
                && !self.jumps.contains_key(&key)
                && let Some(jump) = PacmanJump::new(&self.mdps[&key])
            {
                self.jumps.insert(key.clone(), Arc::new(jump));
            }
            // Per-episode noise is drawn by the run itself, episode by episode.
            if fidelity.contains(Variant::NoisePerEpisode) {
                continue;
            }
            let nkey = (key.clone(), w.sigma.to_bits(), spec.noise_seed(), sign);
            if !self.noise.contains_key(&nkey) {
                let unit = self
                    .units
                    .entry((key.clone(), spec.noise_seed(), sign))
                    .or_insert_with(|| {
                        Arc::new(UnitNoise::with_sign(
                            &self.mdps[&key],
                            spec.noise_seed(),
                            sign,
                        ))
                    });
                self.noise
                    .insert(nkey, Arc::new(DeltaEnv::scaled(unit.clone(), w.sigma)?));
            }
        }
        let aliased = fidelity.contains(Variant::AliasedBall);
        let train_key = spec.train.mdp_key(fidelity);
        if aliased && !self.aliases.contains_key(&train_key) {
            let starts = alias_starts(&self.mdps[&train_key]);
            self.aliases.insert(train_key.clone(), Arc::new(starts));
        }
        for t in &spec.targets {
            let pair = (train_key.clone(), t.mdp_key(fidelity), aliased);
            if (aliased || pair.0 != pair.1) && !self.row_maps.contains_key(&pair) {
                let (train, target) = (&self.mdps[&pair.0], &self.mdps[&pair.1]);
                let map = if aliased {
                    match_rows_by(target, train, picture)
                } else {
                    target.match_rows(train)
                };
                self.row_maps.insert(pair, Arc::new(map));
            }
        }
        Ok(())
    }

    /// The exact MDP of a world (prepared before).
    pub fn mdp(&self, w: &WorldSpec) -> Result<&Arc<Mdp>, RunError> {
        self.mdp_with(w, Fidelity::EXACT)
    }

    /// The MDP of a world under an effective fidelity (prepared before).
    pub fn mdp_with(&self, w: &WorldSpec, fidelity: Fidelity) -> Result<&Arc<Mdp>, RunError> {
        self.mdps
            .get(&w.mdp_key(fidelity))
            .ok_or_else(|| RunError::NotPrepared(w.name()))
    }

    /// The per-episode noise of a noisy world under `noise-per-episode`, else `None`. A run
    /// makes its own (the draw changes every episode); L and G of seed k make equal ones for
    /// the same target, since (MDP identity, noise seed) is all it depends on.
    pub fn episode_noise(
        &self,
        w: &WorldSpec,
        noise_seed: u64,
        fidelity: Fidelity,
    ) -> Result<Option<EpisodeNoise>, RunError> {
        if w.sigma == 0.0 || !fidelity.contains(Variant::NoisePerEpisode) {
            return Ok(None);
        }
        let mdp = self.mdp_with(w, fidelity)?;
        Ok(Some(EpisodeNoise::new(
            mdp,
            w.sigma,
            noise_sign(fidelity),
            noise_seed,
        )?))
    }

    /// The world `w` of the exact model as seed `noise_seed` meets it: its MDP and, if noisy,
    /// that seed's δ draw (prepared before). For learners outside this crate (`indoor-dqn`).
    pub fn exact_world<'a>(
        &'a self,
        w: &WorldSpec,
        noise_seed: u64,
    ) -> Result<World<'a>, RunError> {
        self.world(w, noise_seed, Fidelity::EXACT, None)
    }

    /// The world to play in; `per_episode` is its [`Worlds::episode_noise`].
    fn world<'a>(
        &'a self,
        w: &WorldSpec,
        noise_seed: u64,
        fidelity: Fidelity,
        per_episode: Option<&'a EpisodeNoise>,
    ) -> Result<World<'a>, RunError> {
        let key = w.mdp_key(fidelity);
        let mdp = self.mdp_with(w, fidelity)?;
        if w.sigma == 0.0 {
            return Ok(World { mdp, noise: None });
        }
        let draw = match per_episode {
            Some(env) => Draw::PerEpisode(env),
            None => {
                let nkey = (
                    key.clone(),
                    w.sigma.to_bits(),
                    noise_seed,
                    noise_sign(fidelity),
                );
                Draw::Fixed(
                    self.noise
                        .get(&nkey)
                        .ok_or_else(|| RunError::NotPrepared(w.name()))?
                        .as_ref(),
                )
            }
        };
        let jump = if fidelity.contains(Variant::Jump) {
            self.jumps.get(&key).map(Arc::as_ref)
        } else {
            None
        };
        Ok(World {
            mdp,
            noise: Some(Noise { draw, jump }),
        })
    }

    /// Drops the δ-environments (they are per seed; MDPs are kept).
    pub fn clear_noise(&mut self) {
        self.units.clear();
        self.noise.clear();
    }
}

/// The sign rule of the δ values under a fidelity (`signed-noise`: clipped at 0).
pub fn noise_sign(fidelity: Fidelity) -> Sign {
    if fidelity.contains(Variant::SignedNoise) {
        Sign::Clipped
    } else {
        Sign::Abs
    }
}

/// For each state of a Pong MDP, the first row of the first state with the same picture
/// (`aliased-ball`, SPEC 8.6): the Q entries it shares. States of one picture have the same
/// paddle, so the same legal actions in the same order.
pub fn alias_starts(mdp: &Mdp) -> Vec<u32> {
    let mut first: HashMap<StateCode, usize> = HashMap::new();
    (0..mdp.n_states())
        .map(|s| {
            let c = *first.entry(picture(mdp.code[s])).or_insert(s);
            debug_assert_eq!(
                mdp.rows(c).map(|r| mdp.row_action[r]).collect::<Vec<_>>(),
                mdp.rows(s).map(|r| mdp.row_action[r]).collect::<Vec<_>>()
            );
            mdp.row_start[c]
        })
        .collect()
}

/// For each row of `target`, the row of `train` whose state has the same `key` (the first
/// such state) and the same action: how an aliased learner finds a target state's Q values.
pub fn match_rows_by(
    target: &Mdp,
    train: &Mdp,
    key: impl Fn(StateCode) -> StateCode,
) -> Vec<Option<u32>> {
    let mut first: HashMap<StateCode, usize> = HashMap::new();
    for (s, &c) in train.code.iter().enumerate() {
        first.entry(key(c)).or_insert(s);
    }
    let mut out = Vec::with_capacity(target.n_rows());
    for (s, &c) in target.code.iter().enumerate() {
        let t = first.get(&key(c)).copied();
        for r in target.rows(s) {
            let a = target.row_action[r];
            out.push(t.and_then(|t| {
                train
                    .rows(t)
                    .find(|&r2| train.row_action[r2] == a)
                    .map(|r2| r2 as u32)
            }));
        }
    }
    out
}

fn validate(spec: &RunSpec, fidelity: Fidelity) -> Result<(), RunError> {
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
    if fidelity.contains(Variant::SarsaTestLearning) && spec.targets.len() != 1 {
        return Err(RunError::TestLearningTargets(spec.targets.len()));
    }
    Ok(())
}

/// The training episode function of a run, chosen once per run.
#[derive(Clone, Copy)]
enum Learner {
    QLearning,
    Sarsa,
    /// `sarsa-update`: the authors' second draw (SPEC 8.2).
    SarsaAuthors,
}

impl Learner {
    fn of(agent: &AgentSpec, fidelity: Fidelity) -> Result<Learner, RunError> {
        Ok(match agent.algorithm {
            Algorithm::QLearning => Learner::QLearning,
            Algorithm::Sarsa if fidelity.contains(Variant::SarsaUpdate) => Learner::SarsaAuthors,
            Algorithm::Sarsa => Learner::Sarsa,
            Algorithm::Dqn(_) => return Err(RunError::NotTabular(agent.name())),
        })
    }

    /// One episode, with the Q values of a state in its own rows or found through `keys`.
    fn episode(
        self,
        keys: Option<&Keyed>,
        q: &mut [f64],
        ep: &Episode,
        rng: &mut Streams,
        trace: &mut Trace,
    ) -> EpisodeOutcome {
        match (self, keys) {
            (Learner::QLearning, None) => qlearning::train_episode(q, ep, rng, trace),
            (Learner::QLearning, Some(k)) => qlearning::train_episode_keyed(q, ep, k, rng, trace),
            (Learner::Sarsa, None) => sarsa::train_episode(q, ep, rng, trace),
            (Learner::Sarsa, Some(k)) => sarsa::train_episode_keyed(q, ep, k, rng, trace),
            (Learner::SarsaAuthors, None) => sarsa_authors::train_episode(q, ep, rng, trace),
            (Learner::SarsaAuthors, Some(k)) => {
                sarsa_authors::train_episode_keyed(q, ep, k, rng, trace)
            }
        }
    }
}

/// Where a SARSA agent that learns during its tests (`sarsa-test-learning`, SPEC 8.3) keeps
/// the Q values of each target state: the training entries of the matching state (by
/// identity, or by picture for an aliased learner), and for a target state the training
/// MDP does not have, entries of its own appended after the training table, starting at 0.
/// The authors key Q by state in a dictionary, so such a state gets an entry the first time
/// it is met and keeps what it learns; that is what these extra entries are (and, since the
/// training MDP never reaches such a state, they are used only on this target). Returns
/// the start of every target state's entries and the number of extra entries.
pub fn test_learning_starts(
    target: &Mdp,
    train_rows: usize,
    row_map: Option<&[Option<u32>]>,
) -> (Vec<u32>, usize) {
    let mut extra = 0;
    let starts = (0..target.n_states())
        .map(|s| {
            let rows = target.rows(s);
            let Some(map) = row_map else {
                return rows.start as u32;
            };
            match rows.clone().next().and_then(|r| map[r]) {
                Some(first) => {
                    // The matching state has the same actions in the same order.
                    debug_assert!(
                        rows.clone()
                            .enumerate()
                            .all(|(i, r)| map[r] == Some(first + i as u32))
                    );
                    first
                }
                None => {
                    let start = (train_rows + extra) as u32;
                    extra += rows.len();
                    start
                }
            }
        })
        .collect();
    (starts, extra)
}

/// Runs the protocol: `blocks` × (train `train_episodes_per_block` episodes, then test
/// `test_episodes` greedy episodes on every target), under the run's effective fidelity.
pub fn run(spec: &RunSpec, worlds: &Worlds) -> Result<RunResult, RunError> {
    let fidelity = spec.effective_fidelity();
    validate(spec, fidelity)?;
    let p = spec.protocol;
    let max_steps = if fidelity.contains(Variant::NoStepCap) {
        NO_STEP_CAP
    } else {
        p.max_steps
    };
    let learner = Learner::of(&spec.agent, fidelity)?;
    let test_learning = fidelity.contains(Variant::SarsaTestLearning);
    let aliased = fidelity.contains(Variant::AliasedBall);
    let id = spec.identity();
    let train_noise = worlds.episode_noise(&spec.train, spec.noise_seed(), fidelity)?;
    let train = worlds.world(
        &spec.train,
        spec.noise_seed(),
        fidelity,
        train_noise.as_ref(),
    )?;
    let train_key = spec.train.mdp_key(fidelity);
    let mdp = train.mdp;
    let alias = if aliased {
        Some(Keyed {
            start: worlds
                .aliases
                .get(&train_key)
                .ok_or_else(|| RunError::NotPrepared(spec.train.name()))?,
        })
    } else {
        None
    };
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
        noise: Option<&'a EpisodeNoise>,
        row_map: Option<&'a [Option<u32>]>,
        /// Under `sarsa-test-learning`: the Q entries of each target state.
        learning: Option<Vec<u32>>,
        streams: Streams,
        curve: TargetCurve,
    }
    let target_noise = spec
        .targets
        .iter()
        .map(|t| worlds.episode_noise(t, spec.noise_seed(), fidelity))
        .collect::<Result<Vec<_>, _>>()?;
    let mut extra_rows = 0;
    let mut targets = Vec::with_capacity(spec.targets.len());
    for (t, noise) in spec.targets.iter().zip(&target_noise) {
        let row_map = if !aliased && t.mdp_key(fidelity) == train_key {
            None
        } else {
            let pair = (train_key.clone(), t.mdp_key(fidelity), aliased);
            Some(
                worlds
                    .row_maps
                    .get(&pair)
                    .ok_or_else(|| RunError::NotPrepared(t.name()))?
                    .as_slice(),
            )
        };
        let world = worlds.world(t, spec.noise_seed(), fidelity, noise.as_ref())?;
        let learning = if test_learning {
            let (starts, extra) =
                test_learning_starts(world.mdp, mdp.n_rows() + extra_rows, row_map);
            extra_rows += extra;
            Some(starts)
        } else {
            None
        };
        let tid = seed::stable_hash(t.name().as_bytes());
        targets.push(Target {
            world,
            noise: noise.as_ref(),
            row_map,
            learning,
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
    // Training uses the first n_rows entries; a test-learning target's own states follow.
    let mut q = vec![0.0; mdp.n_rows() + extra_rows];

    // Where learning tests go: not part of the result (the trace is the training's).
    let largest = |size: fn(&Mdp) -> usize| targets.iter().map(|t| size(t.world.mdp)).max();
    let mut test_trace = Trace {
        visited_states: BitSet::new(largest(Mdp::n_states).unwrap_or(0)),
        taken_rows: BitSet::new(largest(Mdp::n_rows).unwrap_or(0)),
    };
    let mut train_returns = Vec::with_capacity(p.blocks * p.train_episodes_per_block);
    let mut train_truncated = 0;
    let mut steps = 0u64;
    for block in 0..p.blocks {
        for e in 0..p.train_episodes_per_block {
            let index = block * p.train_episodes_per_block + e;
            if let Some(noise) = &train_noise {
                noise.begin(Phase::Train, index as u64);
            }
            let ep = Episode {
                world: train,
                agent: &spec.agent,
                index,
                max_steps,
            };
            let out = learner.episode(alias.as_ref(), &mut q, &ep, &mut streams, &mut trace);
            train_returns.push(out.ret);
            train_truncated += out.truncated as u32;
            steps += out.steps as u64;
        }
        for t in &mut targets {
            let mut total = 0.0;
            for j in 0..p.test_episodes {
                if let Some(noise) = t.noise {
                    noise.begin(Phase::Test, (block * p.test_episodes + j) as u64);
                }
                let (ret, n, truncated) = match &t.learning {
                    None => test_episode(&q, t.row_map, t.world, max_steps, &mut t.streams),
                    Some(starts) => {
                        // Exploring as in training after the first episode (ε-greedy's ε
                        // is that of any later episode).
                        let ep = Episode {
                            world: t.world,
                            agent: &spec.agent,
                            index: (block + 1) * p.train_episodes_per_block,
                            max_steps,
                        };
                        let keys = Keyed { start: starts };
                        let out = learner.episode(
                            Some(&keys),
                            &mut q,
                            &ep,
                            &mut t.streams,
                            &mut test_trace,
                        );
                        (out.ret, out.steps, out.truncated)
                    }
                };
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
        let (s_next, r, done) = world.play(s, a, &mut rng.env);
        ret += r;
        s = s_next;
        if done {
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
