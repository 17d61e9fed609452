//! `indoor bench ...`: performance figures, measured, printed, never asserted (see the README's
//! Benchmarks section).

pub mod dqn;
pub mod model;
pub mod sweep;
pub mod train;

use anyhow::Result;
use clap::Subcommand;

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Model timings: enumeration per MDP, δ-environment build rate, noisy step cost.
    Model(model::BenchModelArgs),
    /// ns per agent step for each agent type on v2, p2, b2, noise-free and at σ = 0.5, against
    /// a minimal reference loop on the same worlds.
    Train(train::BenchTrainArgs),
    /// A sweep through the workers and the same jobs in-process: wall times and ratio; or
    /// (`--engines`) the tabular engines side by side on the sweep's jobs: CPU times and ratio.
    Sweep(sweep::BenchSweepArgs),
    /// DQN agent steps per second for 1, 10 and 50 batched seeds, and where the time goes.
    Dqn(dqn::BenchDqnArgs),
}

/// Seconds of CPU time the calling thread has used. The single-thread figures are per CPU
/// second of that thread, so that the time it spends descheduled on a shared machine does not
/// count (on 2 busy cores, wall-clock figures of the same loop varied by a factor of 2).
fn thread_seconds() -> f64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    t.tv_sec as f64 + 1e-9 * t.tv_nsec as f64
}

pub fn execute(command: &BenchCommand) -> Result<()> {
    match command {
        BenchCommand::Model(args) => model::execute(args),
        BenchCommand::Train(args) => train::execute(args),
        BenchCommand::Sweep(args) => sweep::execute(args),
        BenchCommand::Dqn(args) => dqn::execute(args),
    }
}
