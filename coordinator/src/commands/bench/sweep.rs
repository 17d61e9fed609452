//! `indoor bench sweep`: a sweep through the workers (iceoryx2, the store, processes) against
//! the same jobs in-process, both wall times and their ratio. Both solve the sweep's R* beside
//! the jobs, as `indoor run` does.
//!
//! With `--engines`, the tabular engines instead: every job of the sweep in-process under the
//! sequential engine and under the lockstep engine, back to back on one thread (which goes
//! first alternates from job to job, so that a machine that slows down or speeds up during
//! the run weighs on both alike), timed by that thread's CPU clock; per layout and in all,
//! the seconds, ns per step and the ratio.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use rayon::prelude::*;

use indoor_core::plan::Plan;
use indoor_core::run::{Engine, RunSpec};
use indoor_runner::run_job;

use super::thread_seconds;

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
    /// Compare the tabular engines instead of the bus: each job in-process under the
    /// sequential and the lockstep engine, back to back on one of `--workers` threads; CPU
    /// seconds per layout and their ratio.
    #[arg(long, conflicts_with = "workers_only")]
    pub engines: bool,
    /// With --engines: print one JSON array, one object per layout and one for the whole
    /// sweep (`"layout": "all"`), instead of the table.
    #[arg(long, requires = "engines")]
    pub json: bool,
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
    if args.engines {
        let _ = std::fs::remove_dir_all(&scratch);
        return compare_engines(&plan, workers, args.json);
    }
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

/// One layout's (or the sweep's) jobs under both engines: CPU seconds and steps.
#[derive(Debug, Clone, Default, serde::Serialize)]
struct EngineRow {
    layout: String,
    jobs: usize,
    sequential_seconds: f64,
    lockstep_seconds: f64,
    /// `lockstep_seconds / sequential_seconds`: below 1, the lockstep engine is faster.
    ratio: f64,
    sequential_ns_per_step: f64,
    lockstep_ns_per_step: f64,
    sequential_steps: u64,
    lockstep_steps: u64,
}

impl EngineRow {
    fn add(&mut self, other: &EngineRow) {
        self.jobs += other.jobs;
        self.sequential_seconds += other.sequential_seconds;
        self.lockstep_seconds += other.lockstep_seconds;
        self.sequential_steps += other.sequential_steps;
        self.lockstep_steps += other.lockstep_steps;
    }

    fn finish(mut self) -> EngineRow {
        self.ratio = self.lockstep_seconds / self.sequential_seconds;
        self.sequential_ns_per_step = 1e9 * self.sequential_seconds / self.sequential_steps as f64;
        self.lockstep_ns_per_step = 1e9 * self.lockstep_seconds / self.lockstep_steps as f64;
        self
    }
}

/// The CPU seconds and steps of `runs` under `engine`, on this thread.
fn time_job(runs: &[RunSpec], engine: Engine) -> Result<(f64, u64)> {
    let runs: Vec<RunSpec> = runs
        .iter()
        .map(|r| RunSpec {
            engine,
            ..r.clone()
        })
        .collect();
    let start = thread_seconds();
    let results = run_job(&runs, &|| false)?.expect("never told to stop");
    Ok((
        thread_seconds() - start,
        results.iter().map(|r| r.steps).sum(),
    ))
}

fn compare_engines(plan: &Plan, workers: usize, json: bool) -> Result<()> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(workers)
        .build()?;
    let jobs: Vec<EngineRow> = pool.install(|| {
        plan.jobs
            .par_iter()
            .enumerate()
            .map(|(i, job)| -> Result<EngineRow> {
                let ((s, s_steps), (l, l_steps)) = if i % 2 == 0 {
                    let s = time_job(&job.runs, Engine::Sequential)?;
                    (s, time_job(&job.runs, Engine::Lockstep)?)
                } else {
                    let l = time_job(&job.runs, Engine::Lockstep)?;
                    (time_job(&job.runs, Engine::Sequential)?, l)
                };
                Ok(EngineRow {
                    layout: job.layout_name().to_string(),
                    jobs: 1,
                    sequential_seconds: s,
                    lockstep_seconds: l,
                    sequential_steps: s_steps,
                    lockstep_steps: l_steps,
                    ..EngineRow::default()
                })
            })
            .collect::<Result<Vec<_>>>()
    })?;
    // Layouts in the order the plan first meets them, then the whole sweep.
    let mut rows: Vec<EngineRow> = Vec::new();
    let mut all = EngineRow {
        layout: "all".into(),
        ..EngineRow::default()
    };
    for job in &jobs {
        let i = match rows.iter().position(|r| r.layout == job.layout) {
            Some(i) => i,
            None => {
                rows.push(EngineRow {
                    layout: job.layout.clone(),
                    ..EngineRow::default()
                });
                rows.len() - 1
            }
        };
        rows[i].add(job);
        all.add(job);
    }
    let rows: Vec<EngineRow> = rows
        .into_iter()
        .chain([all])
        .map(EngineRow::finish)
        .collect();
    if json {
        say!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    say!(
        "{} jobs on {workers} threads, each under both engines back to back; CPU seconds of the job's thread (model builds included)",
        plan.jobs.len()
    );
    say!(
        "{:<8} {:>5} {:>14} {:>12} {:>7} {:>15} {:>13}",
        "layout",
        "jobs",
        "sequential s",
        "lockstep s",
        "ratio",
        "seq ns/step",
        "ls ns/step"
    );
    for r in &rows {
        say!(
            "{:<8} {:>5} {:>14.2} {:>12.2} {:>7.3} {:>15.1} {:>13.1}",
            r.layout,
            r.jobs,
            r.sequential_seconds,
            r.lockstep_seconds,
            r.ratio,
            r.sequential_ns_per_step,
            r.lockstep_ns_per_step
        );
    }
    Ok(())
}
