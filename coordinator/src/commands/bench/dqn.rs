//! `indoor bench dqn`: DQN agent steps per second for 1, 10 and 50 seeds batched in lockstep,
//! and the share of the time in the network, the replay sampling and the environment.

use anyhow::Result;
use clap::Args;

#[derive(Debug, Args)]
pub struct BenchDqnArgs {
    /// The PacMan layout to train on.
    #[arg(long, default_value = "v2")]
    pub layout: String,
    /// Lockstep ticks (agent steps of every seed) per measurement.
    #[arg(long, default_value_t = 20)]
    pub ticks: usize,
    /// Batched seed counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,10,50")]
    pub seeds: Vec<usize>,
}

pub fn execute(args: &BenchDqnArgs) -> Result<()> {
    anyhow::ensure!(args.ticks > 0, "--ticks must be at least 1");
    anyhow::ensure!(
        args.seeds.iter().all(|&n| (1..=1000).contains(&n)),
        "--seeds: each count must be from 1 to 1000"
    );
    let report = indoor_dqn::bench(&args.layout, &args.seeds, args.ticks)?;
    say!(
        "DQN (the SPEC 7 network on candle), layout {}, {} ticks per row",
        report.layout,
        report.ticks
    );
    say!(
        "{:>6} {:>16} {:>10} {:>10} {:>10}",
        "seeds",
        "agent steps/s",
        "network",
        "replay",
        "env"
    );
    for row in &report.rows {
        say!(
            "{:>6} {:>16.1} {:>9.1}% {:>9.2}% {:>9.2}%",
            row.seeds,
            row.steps_per_second,
            100.0 * row.network_share,
            100.0 * row.replay_share,
            100.0 * row.env_share
        );
    }
    Ok(())
}
