//! `indoor bench dqn`: DQN agent steps per second for 1, 10 and 50 seeds batched in lockstep,
//! the GFLOP/s they make (counted from the network's shapes), against this machine's f32
//! GEMM peak measured in the same run, and where the time goes.

use anyhow::Result;
use clap::Args;

#[derive(Debug, Args)]
pub struct BenchDqnArgs {
    /// The PacMan layouts to train on.
    #[arg(long, value_delimiter = ',', default_value = "v2")]
    pub layout: Vec<String>,
    /// Lockstep ticks (agent steps of every seed) per measurement.
    #[arg(long, default_value_t = 20)]
    pub ticks: usize,
    /// Batched seed counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,10,50")]
    pub seeds: Vec<usize>,
    /// Print the report as one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

pub fn execute(args: &BenchDqnArgs) -> Result<()> {
    anyhow::ensure!(args.ticks > 0, "--ticks must be at least 1");
    anyhow::ensure!(
        args.seeds.iter().all(|&n| (1..=1000).contains(&n)),
        "--seeds: each count must be from 1 to 1000"
    );
    let layouts: Vec<&str> = args.layout.iter().map(String::as_str).collect();
    let report = indoor_dqn::bench(&layouts, &args.seeds, args.ticks)?;
    if args.json {
        say!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    let p = report.peak;
    say!(
        "DQN (the SPEC 7 network, {}), {} ticks per row; peak {:.1} GFLOP/s (f32 GEMM {}×{} on {} threads)",
        report.network,
        report.ticks,
        p.gflops,
        p.size,
        p.size,
        p.threads
    );
    say!(
        "{:>6} {:>6} {:>12} {:>12} {:>12} {:>8} {:>7} {:>8} {:>7} {:>7}",
        "layout",
        "seeds",
        "steps/s",
        "per seed",
        "Adam/s",
        "GFLOP/s",
        "peak",
        "network",
        "replay",
        "env"
    );
    for r in &report.rows {
        say!(
            "{:>6} {:>6} {:>12.1} {:>12.2} {:>12.1} {:>8.2} {:>6.1}% {:>7.1}% {:>6.2}% {:>6.2}%",
            r.layout,
            r.seeds,
            r.steps_per_second,
            r.steps_per_second_per_seed,
            r.adam_steps_per_second,
            r.gflops,
            100.0 * r.peak_share,
            100.0 * r.network_share,
            100.0 * r.replay_share,
            100.0 * r.env_share
        );
    }
    Ok(())
}
