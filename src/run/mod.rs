//! The experiment protocol (SPEC 5.3): one run trains one agent on one world and tests it
//! on every target after each block of training episodes.
//!
//! A run is a pure function of its spec: `run(spec, worlds)` gives the same result for the
//! same spec, whatever thread or process computes it, and whatever else it is computed with.
//! Its random streams are derived from (sweep seed, run identity); a target's δ draw from
//! (target MDP identity, sweep seed, seed k), so L and G of seed k face the same noisy world.
//!
//! Here: what a run is (its spec, result and errors); `worlds` builds the models runs need,
//! once; `protocol` runs them.

pub mod lockstep;
mod protocol;
mod worlds;

pub use protocol::{run, run_tabular_job, test_learning_starts};

pub use worlds::{Worlds, alias_starts, match_rows_by, noise_sign};

use crate::agents::{AgentSpec, BitSet};
use crate::fidelity::{Fidelity, NO_STEP_CAP, Variant};
use crate::games::GameError;
use crate::layout::GameKind;
use crate::noise::Generator;
use crate::seed;
use crate::seed::stream;
use crate::world::WorldSpec;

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

/// Which engine runs a tabular run. The engines are different algorithms in their random
/// numbers and floats (the lockstep engine: f32, xoshiro128++, an inline exp), so the same
/// spec gives other (statistically equivalent) numbers on each: the engine is part of a
/// run's identity, except today's, which keeps the identities runs had before the choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Engine {
    /// One run at a time, f64 Q tables, PCG64-MCG streams ([`run`]).
    #[default]
    Sequential,
    /// Runs in lanes ([`lockstep`]); a run it does not cover ([`lockstep::uncovered`]: a
    /// DQN run) runs on its own engine.
    Lockstep,
}

impl Engine {
    pub fn is_sequential(&self) -> bool {
        *self == Engine::Sequential
    }

    /// The generator of the δ draws of the runs this engine runs: the lockstep engine has
    /// its own (hashed values, landings by rejection, [`crate::noise::Generator::Hashed`]).
    pub fn noise_generator(&self) -> Generator {
        match self {
            Engine::Sequential => Generator::Blocks,
            Engine::Lockstep => lockstep::GENERATOR,
        }
    }

    /// The engine that actually runs `spec`: the lockstep engine runs what it covers.
    pub fn of(spec: &RunSpec) -> Engine {
        match spec.engine {
            Engine::Lockstep if lockstep::uncovered(spec).is_none() => Engine::Lockstep,
            _ => Engine::Sequential,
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
    /// The engine asked for (see [`Engine::of`] for the one that runs it).
    #[serde(default)]
    pub engine: Engine,
    /// The hyper-parameter set the run is stored under, when its sweep names sets. Not part
    /// of [`RunSpec::identity`]: the values it sets are (in `agent` and `protocol`), so two
    /// sets that train an agent alike share its runs.
    #[serde(default)]
    pub hyper: Option<String>,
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
        let mut bytes = if fidelity.is_exact() {
            bincode::serde::encode_to_vec(core, config)
        } else if fidelity.contains(Variant::SarsaTestLearning) {
            bincode::serde::encode_to_vec((core, fidelity.to_string(), &self.targets), config)
        } else {
            bincode::serde::encode_to_vec((core, fidelity.to_string()), config)
        }
        .expect("encoding plain data cannot fail");
        // The engine that runs it, with its version: a lockstep run is another run.
        if Engine::of(self) == Engine::Lockstep {
            bytes.extend_from_slice(lockstep::ENGINE_VERSION.as_bytes());
        }
        seed::stable_hash(&bytes)
    }

    /// The game of the training layout.
    pub fn game(&self) -> GameKind {
        self.train.game()
    }

    /// The variants of `fidelity` that act on this run's game and algorithm: what the run
    /// uses and what enters its identity.
    pub fn effective_fidelity(&self) -> Fidelity {
        self.fidelity.effective(self.game(), self.agent.algorithm)
    }

    /// The generator of this run's δ draws: that of the engine that runs it.
    pub fn noise_generator(&self) -> Generator {
        Engine::of(self).noise_generator()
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
    Game(#[from] GameError),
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
    #[error(transparent)]
    TooManyActions(#[from] lockstep::TooManyActions),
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
        if t.layout_text() != spec.train.layout_text() {
            return Err(RunError::OtherLayout {
                target: t.name(),
                target_layout: t.layout_name().to_string(),
                train_layout: spec.train.layout_name().to_string(),
            });
        }
    }
    if fidelity.contains(Variant::SarsaTestLearning) && spec.targets.len() != 1 {
        return Err(RunError::TestLearningTargets(spec.targets.len()));
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::layout::Layout;
    use crate::sigma::Sigma;

    pub(crate) fn world(name: &str, dynamics: &str, sigma: f64) -> WorldSpec {
        let layout = Layout::parse(name, crate::layout::builtin(name).unwrap()).unwrap();
        WorldSpec::build(
            &Arc::new(layout),
            Some(dynamics),
            Sigma::new(sigma).unwrap(),
        )
        .unwrap()
    }

    pub(crate) fn spec(train: WorldSpec, targets: Vec<WorldSpec>, seed: u64) -> RunSpec {
        RunSpec {
            train,
            targets,
            agent: "qlearning-boltzmann".parse().unwrap(),
            protocol: Protocol {
                blocks: 2,
                train_episodes_per_block: 3,
                test_episodes: 2,
                max_steps: 60,
            },
            sweep_seed: 7,
            seed,
            fidelity: Fidelity::EXACT,
            engine: Engine::Sequential,
            hyper: None,
        }
    }

    #[test]
    fn an_exact_runs_identity_does_not_depend_on_its_targets() {
        let clean = world("v2", "random", 0.0);
        let noisy = world("v2", "random", 0.5);
        let a = spec(clean.clone(), vec![clean.clone()], 3);
        let b = spec(clean.clone(), vec![clean.clone(), noisy], 3);
        assert_eq!(a.identity(), b.identity());
        assert_ne!(a.identity(), spec(clean.clone(), vec![clean], 4).identity());
        assert_eq!(a.game(), GameKind::Pacman);
    }

    #[test]
    fn a_spec_that_cannot_run_is_refused_naming_why() {
        let v2 = world("v2", "random", 0.0);
        let v3 = world("v3", "random", 0.0);
        let check = |s: &RunSpec| validate(s, s.effective_fidelity());
        assert_eq!(
            check(&spec(v2.clone(), vec![], 0)),
            Err(RunError::NoTargets)
        );
        assert!(matches!(
            check(&spec(v2.clone(), vec![v3], 0)),
            Err(RunError::OtherLayout { .. })
        ));
        let mut empty = spec(v2.clone(), vec![v2.clone()], 0);
        empty.protocol.test_episodes = 0;
        assert_eq!(check(&empty), Err(RunError::EmptyProtocol("test episode")));
        let mut learning = spec(
            v2.clone(),
            vec![v2.clone(), v2.at_sigma(Sigma::new(0.5).unwrap())],
            0,
        );
        learning.agent = "sarsa-egreedy".parse().unwrap();
        learning.fidelity = Fidelity::of(&[Variant::SarsaTestLearning]);
        assert_eq!(check(&learning), Err(RunError::TestLearningTargets(2)));
    }
}
