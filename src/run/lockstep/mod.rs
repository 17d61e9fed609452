//! The lockstep engine for tabular runs: a job's runs in SIMD-friendly lanes, one step of
//! every lane per iteration.
//!
//! Today's engine ([`super::run`]) runs one seed at a time: a chain of dependent loads and
//! unpredictable branches. Our work is hundreds of independent runs on the same MDPs, so
//! this engine steps `LANES` runs together, each with its own Q table, streams and state.
//! It is a different algorithm in its random numbers and floats (f32 Q values, xoshiro128++
//! streams, an inline exp, a fixed number of draws per decision and step), so its results
//! are not today's; they are, bit for bit, those of its scalar reference
//! ([`protocol::run_scalar`]), whichever lane, job or worker runs a seed.
//!
//! Why f32: 8 lanes per AVX2 register instead of 4; Q values stay below 5,000 in magnitude
//! (|r| ≤ 510, γ = 0.9), where f32's 24 bits resolve an update of α·(target − Q) to 3e-4,
//! and rewards and returns (integers) are exact.
//!
//! Files: `generator` (xoshiro128++), `sampler` (padded successor rows; noisy steps through
//! the exact sampler of the engine's own δ draws, [`GENERATOR`]), `policy` (the choice rules,
//! the softmax's exp from [`crate::math32`]),
//! `protocol` (a run's setup and the scalar reference), `lanes` (the lockstep loop).
//!
//! Coverage ([`uncovered`]): every tabular agent (Q-learning, SARSA; Boltzmann, ε-greedy),
//! noise-free and noisy targets (one draw, `noise-per-episode`, `signed-noise`), and every
//! variant: `jump`, `sarsa-update`, `sarsa-test-learning` (tests that learn on an extended
//! table), `aliased-ball`, `no-step-cap`, and those that act on the models (`physics`,
//! `teleport-noop`). A DQN run goes to its own engine.

mod generator;
mod lanes;
mod policy;
mod protocol;
mod sampler;

pub use protocol::GENERATOR;
pub use sampler::TooManyActions;

use crate::agents::Algorithm;

use super::{RunError, RunResult, RunSpec};

/// Runs stepped together.
pub const LANES: usize = 8;

/// The version of the engine: what it runs and how. It enters the identity of every run it
/// runs and the fingerprint of a sweep that asks for it, so that a store begun by another
/// version is another sweep. `lockstep-2` (0.5.1): `sarsa-test-learning` runs, which
/// `lockstep-1` left to the sequential engine, run in lanes; every other run gives the same
/// results as under `lockstep-1`. `lockstep-3` (0.7.0): the δ draws are the hashed
/// generator's ([`crate::noise::Generator::Hashed`]), so every noisy result changes.
pub const ENGINE_VERSION: &str = "lockstep-3";

/// Why the lockstep engine does not run `spec` (it then runs on today's engine), or `None`.
pub fn uncovered(spec: &RunSpec) -> Option<&'static str> {
    if matches!(spec.agent.algorithm, Algorithm::Dqn(_)) {
        return Some("a DQN agent");
    }
    None
}

/// Runs a job's runs (all covered, see [`uncovered`]) in lanes; results in the job's order.
/// `Ok(None)` if `should_stop` said stop (polled whenever a lane takes a run).
pub fn run_job(
    runs: &[RunSpec],
    should_stop: &dyn Fn() -> bool,
) -> Result<Option<Vec<RunResult>>, RunError> {
    Job::prepare(runs)?.run(should_stop)
}

/// The scalar reference of [`run_job`]: the same results, one run after another.
pub fn run_job_scalar(runs: &[RunSpec]) -> Result<Vec<RunResult>, RunError> {
    Job::prepare(runs)?.run_scalar()
}

/// A job's runs with their models built (MDPs, δ draws, tables): so that a bench can time
/// the runs apart from the builds.
pub struct Job<'r> {
    runs: &'r [RunSpec],
    prepared: protocol::Prepared,
}

impl<'r> Job<'r> {
    pub fn prepare(runs: &'r [RunSpec]) -> Result<Job<'r>, RunError> {
        Ok(Job {
            runs,
            prepared: protocol::Prepared::new(runs)?,
        })
    }

    /// The runs in [`LANES`] lanes.
    pub fn run(&self, should_stop: &dyn Fn() -> bool) -> Result<Option<Vec<RunResult>>, RunError> {
        let setups = self.prepared.setups(self.runs)?;
        Ok(lanes::run_lanes::<LANES>(&setups, should_stop))
    }

    /// The runs by the scalar reference.
    pub fn run_scalar(&self) -> Result<Vec<RunResult>, RunError> {
        let setups = self.prepared.setups(self.runs)?;
        Ok(setups.iter().map(protocol::run_scalar).collect())
    }
}

#[cfg(test)]
mod tests;
