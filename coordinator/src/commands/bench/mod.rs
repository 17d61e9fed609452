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
    /// A sweep through the workers and the same jobs in-process: wall times and ratio.
    Sweep(sweep::BenchSweepArgs),
    /// DQN agent steps per second for 1, 10 and 50 batched seeds, and where the time goes.
    Dqn(dqn::BenchDqnArgs),
}

pub fn execute(command: &BenchCommand) -> Result<()> {
    match command {
        BenchCommand::Model(args) => model::execute(args),
        BenchCommand::Train(args) => train::execute(args),
        BenchCommand::Sweep(args) => sweep::execute(args),
        BenchCommand::Dqn(args) => dqn::execute(args),
    }
}
