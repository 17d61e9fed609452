//! `indoor bench sweep`: a sweep through the workers (iceoryx2, the store, processes) against
//! the same jobs in-process, both wall times and their ratio. Both solve the sweep's R* beside
//! the jobs, as `indoor run` does.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use rayon::prelude::*;

use indoor_runner::run_job;

use crate::sweep::config::{load_sweep, sweep_path};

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

pub fn execute(args: &BenchSweepArgs) -> Result<()> {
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
    say!(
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
    say!(
        "through {workers} workers (iceoryx2, SQLite; R* solved beside them): {bus_seconds:.2} s wall"
    );

    if !args.workers_only {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(workers)
            .build()?;
        let start = Instant::now();
        // `indoor run` solves R* beside its workers (it keeps it in the store): so does this.
        std::thread::scope(|scope| -> Result<()> {
            let solving = scope.spawn(|| {
                indoor_core::analysis::OptimalReturns::of_sweep(
                    &loaded.sweep,
                    indoor_core::analysis::Options::default(),
                )
            });
            pool.install(|| {
                plan.jobs
                    .par_iter()
                    .map(|j| run_job(&j.runs, &|| false).map(|_| ()))
                    .collect::<Result<Vec<_>, _>>()
            })?;
            solving
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
            Ok(())
        })?;
        let local_seconds = start.elapsed().as_secs_f64();
        say!(
            "in-process, {workers} threads and R* beside them (no bus, no store): {local_seconds:.2} s wall"
        );
        say!(
            "ratio {:.3}: the bus, store and processes cost {:.1} % of the wall time",
            bus_seconds / local_seconds,
            100.0 * (bus_seconds - local_seconds) / bus_seconds
        );
    }
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(())
}
