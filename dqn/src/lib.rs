//! The supplement's fifth agent (SPEC 7): DQN with ε-greedy exploration on the PacMan
//! layouts, in the same worlds as the tabular agents (the explicit MDP and its
//! δ-environments, stepped by `World::step`), recording the same traces, and returning the
//! core's `RunResult`, so that the store, the analysis and the report take it unchanged.
//!
//! The many seeds of a job that share a training world and agent train in lockstep, their
//! networks computed together (see `net`); each keeps its own weights, Adam moments, replay
//! memory, random streams and δ draw.
//!
//! The network (`net`): written for its four layers, im2col and f32 GEMM, the backward
//! pass by hand, Adam in place, no allocation per step but the GEMM libraries' packing
//! buffers, the seeds of a batch in parallel on rayon's pool. Chosen by measurement:
//! candle 0.11's graph reached a few per cent of this machine's GEMM rate (framework cost
//! per operation, for products of a few million multiply-adds); `indoor bench dqn` gives
//! the figures against the peak it measures in the same run. The products go to
//! `matrixmultiply` or to the `gemm` crate by their shape (`net::gemm_crate_takes`):
//! `gemm` was 2.4 to 5 times faster on the convolutions' forward products and the products
//! with few rows (matrixmultiply repacks both operands on every call, which was 44 % of a
//! tick), matrixmultiply faster on the dense layer's 1568-long sums and the large weight
//! gradients; on the shapes given to `gemm` both sum in the same order, so the choice
//! changed no bit (docs/performance.md).
//!
//! What is tested, and what is not:
//! - the native network's gradients against central finite differences (`tests/net.rs`);
//! - with `--features candle`, its forward pass, gradients and one Adam step against the
//!   same network on candle's CPU backend within 1e-4 relative (`tests/candle_reference.rs`).
//!   candle is an optional dependency, not built by default; CI builds it for this test;
//! - the `cuda` feature trains with that candle network on the first CUDA GPU when there is
//!   one. It needs the CUDA toolkit to build, and neither it nor a GPU run is built or
//!   tested here: only the candle CPU network it runs is (above).
//!
//! Determinism: a run's numbers are a pure function of its spec on one CPU: each seed is
//! computed by one thread start to end, with single-threaded products, so neither the
//! number of seeds batched nor the thread count changes a bit. Another CPU (both GEMM crates
//! pick their kernel by the CPU's features, so another summation order inside the products)
//! may give other low bits, and from there other greedy choices: curves agree in
//! distribution, not bit for bit. On candle (`cuda`), the GPU's products give their own.
//!
//! Wiring: the sweep planner (`indoor_core::plan`) overwrites an agent's `alpha`, `gamma` and
//! ε with the sweep's tabular values; for DQN those fields are only mirrors, and the
//! hyper-parameters that count are `Algorithm::Dqn(DqnParams)`.

pub mod bench;
#[cfg(feature = "candle")]
pub mod candle_net;
pub mod job;
pub mod net;
pub mod obs;
pub mod replay;
pub mod trainer;

pub use bench::{BenchReport, BenchRow, bench};
pub use job::run_dqn_job;
pub use trainer::{Memory, Timers, Trainer};

/// Every random stream's generator (the core's).
pub type Rng = indoor_core::seed::Rng;

/// Why a DQN job cannot run.
#[derive(Debug, thiserror::Error)]
pub enum DqnError {
    #[error(transparent)]
    Run(#[from] indoor_core::run::RunError),
    #[cfg(feature = "candle")]
    #[error("tensor computation failed: {0}")]
    Tensor(#[from] candle_core::Error),
    #[error("run {index} of the job has agent {agent}: indoor-dqn runs dqn-egreedy only")]
    NotDqn { index: usize, agent: &'static str },
    #[error("DQN plays PacMan only (SPEC 7); {0} is not a PacMan MDP")]
    NotPacman(String),
    #[error("DQN hyper-parameter {0}")]
    BadParam(#[from] indoor_core::agents::DqnParamError),
}

/// Bytes of a vector's allocation (its capacity, not its length): the memory figures of the
/// bench.
pub(crate) fn allocated<T>(v: &Vec<T>) -> usize {
    v.capacity() * std::mem::size_of::<T>()
}
