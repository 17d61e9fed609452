//! `indoor bench train` and `indoor bench sweep`: agent steps per second, and a sweep through
//! the workers against the same jobs in-process.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use rayon::prelude::*;

use indoor::agents::AGENT_NAMES;
use indoor::layout::builtin;
use indoor::run::{Protocol, RunSpec, WorldSpec, Worlds, run, run_job};

use crate::config::{load_sweep, sweep_path};

#[derive(Debug, Args)]
pub struct BenchTrainArgs {
    /// Seeds per measurement (single thread); the all-core figure runs this many per core.
    #[arg(long, default_value_t = 4)]
    pub seeds: u64,
}

fn world(layout: &str, sigma: f64) -> WorldSpec {
    let l =
        indoor::layout::Layout::parse(layout, builtin(layout).expect("built-in")).expect("valid");
    WorldSpec {
        layout: layout.into(),
        layout_text: l.text(),
        dynamics: indoor::games::Dynamics::default_for(l.game),
        sigma,
    }
}

/// Steps per second of `runs` (their MDPs and δ-environments built beforehand, not timed),
/// on one thread or on all cores; and the seconds the builds took.
fn steps_per_second(runs: &[RunSpec], parallel: bool) -> Result<(f64, f64)> {
    let build = Instant::now();
    let mut worlds = Worlds::new();
    for r in runs {
        worlds.prepare(r)?;
    }
    let build_seconds = build.elapsed().as_secs_f64();
    let start = Instant::now();
    let steps: u64 = if parallel {
        runs.par_iter()
            .map(|r| run(r, &worlds).map(|x| x.steps))
            .collect::<Result<Vec<_>, _>>()?
            .iter()
            .sum()
    } else {
        let mut total = 0;
        for r in runs {
            total += run(r, &worlds)?.steps;
        }
        total
    };
    Ok((steps as f64 / start.elapsed().as_secs_f64(), build_seconds))
}

pub fn bench_train(args: &BenchTrainArgs) -> Result<()> {
    let cores = rayon::current_num_threads();
    println!(
        "agent steps per second (training and test episodes; MDP and δ-environment builds timed apart), {cores} cores"
    );
    println!(
        "{:<20} {:<8} {:>6} {:>14} {:>10} {:>14} {:>10} {:>16}",
        "agent", "layout", "sigma", "1 thread", "ns/step", "all cores", "ns/step", "build ms/seed"
    );
    for agent in AGENT_NAMES {
        for layout in ["v2", "p2", "b2"] {
            for sigma in [0.0, 0.5] {
                let make = |n: u64| -> Vec<RunSpec> {
                    (0..n)
                        .map(|seed| RunSpec {
                            train: world(layout, sigma),
                            targets: vec![world(layout, sigma)],
                            agent: agent.parse().expect("a known agent"),
                            protocol: Protocol::default(),
                            sweep_seed: 1,
                            seed,
                        })
                        .collect()
                };
                let (one, build) = steps_per_second(&make(args.seeds), false)?;
                let (all, _) = steps_per_second(&make(args.seeds * cores as u64), true)?;
                println!(
                    "{agent:<20} {layout:<8} {sigma:>6} {:>12.1} M {:>10.1} {:>12.1} M {:>10.1} {:>16.2}",
                    one / 1e6,
                    1e9 / one,
                    all / 1e6,
                    1e9 * cores as f64 / all,
                    1e3 * build / args.seeds as f64
                );
            }
        }
    }
    Ok(())
}

#[derive(Debug, Args)]
pub struct BenchSweepArgs {
    /// The sweep file (default: configs/quick.toml).
    #[arg(value_name = "CONFIG")]
    pub config: Option<PathBuf>,
    /// Override a sweep-file value (the store is always a fresh scratch file).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Workers (and in-process threads); default: the number of cores.
    #[arg(long)]
    pub workers: Option<usize>,
    /// Only run through the workers (skip the in-process comparison).
    #[arg(long)]
    pub workers_only: bool,
}

pub fn bench_sweep(args: &BenchSweepArgs) -> Result<()> {
    let config = sweep_path(&args.config);
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let scratch = std::env::temp_dir().join(format!("indoor-bench-{}", std::process::id()));
    std::fs::create_dir_all(&scratch)?;
    let store = scratch.join("bench.sqlite");
    let mut sets = args.set.clone();
    sets.push(format!("store={}", store.display()));
    let loaded = load_sweep(&config, &sets)?;
    let plan = loaded.sweep.plan();
    println!(
        "sweep {}: {} jobs, {} runs, {} episodes, {workers} workers",
        config.display(),
        plan.jobs.len(),
        plan.runs(),
        plan.episodes()
    );

    let me = std::env::current_exe()?;
    let start = Instant::now();
    let mut cmd = Command::new(&me);
    cmd.arg("run")
        .arg(&config)
        .args(["--workers", &workers.to_string(), "--no-report"]);
    for s in &sets {
        cmd.args(["--set", s]);
    }
    let status = cmd.status().context("cannot start indoor run")?;
    let bus_seconds = start.elapsed().as_secs_f64();
    if !status.success() {
        bail!("indoor run failed ({status})");
    }
    println!("through {workers} workers (iceoryx2, SQLite): {bus_seconds:.2} s wall");

    if !args.workers_only {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(workers)
            .build()?;
        let start = Instant::now();
        pool.install(|| {
            plan.jobs
                .par_iter()
                .map(|j| run_job(&j.runs, &|| false).map(|_| ()))
                .collect::<Result<Vec<_>, _>>()
        })?;
        let local_seconds = start.elapsed().as_secs_f64();
        println!("in-process, {workers} threads (no bus, no store): {local_seconds:.2} s wall");
        println!(
            "ratio {:.3}: the bus, store and processes cost {:.1} % of the wall time",
            bus_seconds / local_seconds,
            100.0 * (bus_seconds - local_seconds) / bus_seconds
        );
    }
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(())
}
