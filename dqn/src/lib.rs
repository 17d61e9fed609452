//! The supplement's fifth agent (SPEC 7): DQN with ε-greedy exploration on the PacMan
//! layouts, in the same worlds as the tabular agents (the explicit MDP and its
//! δ-environments, stepped by `World::step`), recording the same traces, and returning the
//! core's `RunResult`, so that the store, the analysis and the report take it unchanged.
//!
//! The many seeds of a job that share a training world and agent train in lockstep as one
//! batched computation (a leading seed dimension on every tensor, see `net`); each keeps its
//! own weights, Adam moments, replay memory, random streams and δ draw.
//!
//! Tensor library: candle (CPU; the `cuda` feature trains on a GPU where there is one).
//! Measured on the project's 2-core machine, one Adam step of the SPEC 7 network at batch
//! 32, one thread: candle 20 ms (7×7×4) / 45 ms (11×7×4); burn 0.22 with its ndarray backend
//! 70 / 105 ms (and that backend is deprecated upstream). burn's new `flex` backend measured
//! 6.3 / 9.2 ms and is the candidate to switch to once its API settles.
//!
//! Throughput (`bench`, v2, one thread, on the shared 2-core machine under load): 18 agent
//! steps/s for 1 seed, 14.5 for 10 batched seeds, 10.9 for 50: a step (one environment step
//! and one gradient step) is ~99.9 % network. Batching gives no gain on the CPU: candle's
//! cost here is per element (the 401k-weight dense layer, its gradient, Adam), not per
//! operation. It keeps one code path for the CPU and a GPU, where the batch is what pays.
//!
//! Wiring: the sweep planner (`indoor_core::plan`) overwrites an agent's `alpha`, `gamma` and
//! ε with the sweep's tabular values; for DQN those fields are only mirrors, and the
//! hyper-parameters that count are `Algorithm::Dqn(DqnParams)`.
//!
//! Determinism: a run's numbers are a pure function of its spec on one machine and thread
//! count (`RAYON_NUM_THREADS`, which candle's matrix products read). Another CPU (other SIMD
//! width, so other summation order inside the products) may give other low bits, and from
//! there other greedy choices: curves agree in distribution, not bit for bit.

pub mod dqn;
pub mod job;
pub mod net;
pub mod obs;
pub mod replay;

pub use dqn::{Timers, Trainer};
pub use job::{BenchReport, BenchRow, bench, run_any_job, run_job};

/// Every random stream's generator (the core's).
pub type Rng = indoor_core::seed::Rng;

/// Why a DQN job cannot run.
#[derive(Debug, thiserror::Error)]
pub enum DqnError {
    #[error(transparent)]
    Run(#[from] indoor_core::run::RunError),
    #[error("tensor computation failed: {0}")]
    Tensor(#[from] candle_core::Error),
    #[error("run {index} of the job has agent {agent}: indoor-dqn runs dqn-egreedy only")]
    NotDqn { index: usize, agent: &'static str },
    #[error("DQN plays PacMan only (SPEC 7); {0} is not a PacMan MDP")]
    NotPacman(String),
    #[error("DQN hyper-parameter {0}")]
    BadParam(#[from] indoor_core::agents::DqnParamError),
}

/// The device tensors live on: the first CUDA GPU with the `cuda` feature when there is
/// one, else the CPU.
pub fn device() -> Result<candle_core::Device, DqnError> {
    #[cfg(feature = "cuda")]
    {
        Ok(candle_core::Device::cuda_if_available(0)?)
    }
    #[cfg(not(feature = "cuda"))]
    {
        Ok(candle_core::Device::Cpu)
    }
}
