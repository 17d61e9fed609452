//! `indoor bench dqn`: DQN agent steps per second for 1, 10 and 50 seeds batched in lockstep,
//! the GFLOP/s they make (counted from the network's shapes), against this machine's f32
//! GEMM peak measured in the same run, where the time goes, and the bytes per seed.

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
    say!("Bytes per seed (replay memory at its capacity), and shared by the seeds once per MDP:");
    say!(
        "{:>6} {:>6} {:>10} {:>10} {:>10} {:>10} {:>10} {:>11} {:>10} {:>8} {:>11} {:>10} {:>12}",
        "layout",
        "seeds",
        "replay",
        "weights",
        "target",
        "Adam m+v",
        "gradient",
        "activations",
        "minibatch",
        "trace",
        "per seed",
        "shared",
        "all seeds"
    );
    for r in &report.rows {
        let m = &r.memory;
        let net = m.network.unwrap_or_default();
        say!(
            "{:>6} {:>6} {:>10} {:>10} {:>10} {:>10} {:>10} {:>11} {:>10} {:>8} {:>11} {:>10} {:>12}",
            r.layout,
            r.seeds,
            m.replay_at_capacity,
            net.weights,
            net.target,
            net.adam_moments,
            net.gradient,
            net.activations,
            m.minibatch,
            m.trace,
            m.per_seed,
            m.shared,
            m.for_seeds(r.seeds)
        );
    }
    if report.rows.iter().any(|r| r.memory.network.is_none()) {
        say!("(the network is on a device: its bytes are not in this process's memory)");
    }
    Ok(())
}
