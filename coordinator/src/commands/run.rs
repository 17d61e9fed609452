//! `indoor run [CONFIG]`: run a sweep with a coordinator and N worker processes, resuming where
//! an earlier run stopped, and write its report. Exit statuses: [`indoor_core::exit`].

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Result, bail};
use clap::Args;

use indoor_core::exit::Exit;

use indoor_core::plan::Shard;
use indoor_report::from_store::write_for_store;

use crate::sweep::config::{load_sweep, shard_store_path, sweep_path};
use crate::sweep::workers::MAX_LOCAL_WORKERS;
use crate::sweep::{SweepEnd, SweepOptions, run_sweep};

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The sweep file (default: configs/quick.toml).
    #[arg(value_name = "CONFIG")]
    pub config: Option<PathBuf>,
    /// Worker processes to start here (default: the number of cores), at most 256 and never
    /// more than jobs are left; 0 waits for workers started by hand with
    /// `indoor-worker --sweep ID`.
    #[arg(long)]
    pub workers: Option<usize>,
    /// Override a sweep-file value, e.g. --set seeds=50 --set store=runs/x.sqlite.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Seconds of a job's lease (at least 1). A worker running a job renews its lease with a
    /// heartbeat every quarter lease (at most every 30 s), so a long job keeps its worker; a
    /// worker that sends neither result nor heartbeat for a whole lease (hung, stopped, or
    /// starved of CPU that long) is presumed hung: a local one is killed, the job requeued
    /// and the attempt counted.
    #[arg(long, default_value_t = 900.0)]
    pub lease_seconds: f64,
    /// Failed attempts after which a job is recorded as failed.
    #[arg(long, default_value_t = 3)]
    pub max_attempts: u32,
    /// Give the jobs that failed in an earlier run another set of attempts.
    #[arg(long)]
    pub retry_failed: bool,
    /// Delete the results of jobs that no longer match their checksums (damaged in the file
    /// after they were written; `indoor status --check` names them) and do those jobs again.
    /// Without it, a resume refuses such a store.
    #[arg(long)]
    pub rerun_damaged: bool,
    /// Do not write the report at the end.
    #[arg(long)]
    pub no_report: bool,
    /// Run one shard of the sweep: I/N with 0 <= I < N (a Slurm array task runs
    /// `--shard $SLURM_ARRAY_TASK_ID/N`). The results go to the shard's own store; no report
    /// (merge the shards with `indoor merge`).
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// The shard's store (default: beside the sweep's store, e.g.
    /// runs/quick.shard-1-of-3.sqlite).
    #[arg(long, value_name = "PATH", requires = "shard")]
    pub shard_store: Option<PathBuf>,
    /// Test only: an argument passed to every worker started here.
    #[arg(long = "worker-arg", hide = true, allow_hyphen_values = true)]
    pub worker_args: Vec<String>,
}

pub fn execute(args: &RunArgs) -> Result<Exit> {
    let path = sweep_path(&args.config);
    // The shard and the workers are checked before anything is read or written.
    let shard: Option<Shard> = args.shard.as_deref().map(str::parse).transpose()?;
    if args.max_attempts == 0 {
        bail!(
            "--max-attempts 0: a job needs at least 1 attempt (1 records it failed at its first failure)"
        );
    }
    if let Some(n) = args.workers
        && n > MAX_LOCAL_WORKERS
    {
        bail!(
            "--workers {n}: at most {MAX_LOCAL_WORKERS} local workers (more than the cores only slow every job down); run more coordinators for more (--shard I/N, indoor slurm submit)"
        );
    }
    let mut loaded = load_sweep(&path, &args.set)?;
    if let Some(shard) = shard {
        // From here on the sweep's store is the shard's (its fingerprint ignores the store).
        let store = args
            .shard_store
            .clone()
            .unwrap_or_else(|| shard_store_path(Path::new(&loaded.sweep.store), shard));
        loaded.sweep.store = store.display().to_string();
    }
    let store = loaded.sweep.store.clone();
    if !(args.lease_seconds.is_finite() && args.lease_seconds > 0.0) {
        bail!(
            "--lease-seconds must be a positive number of seconds, got {}",
            args.lease_seconds
        );
    }
    let options = SweepOptions {
        workers: args
            .workers
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        lease: Duration::from_secs_f64(args.lease_seconds.clamp(1.0, 365.0 * 86_400.0)),
        max_attempts: args.max_attempts,
        retry_failed: args.retry_failed,
        rerun_damaged: args.rerun_damaged,
        worker_args: args.worker_args.clone(),
        shard,
    };
    let counts = match run_sweep(&path, &loaded, &options)? {
        SweepEnd::ConfigChanged { changes } if shard.is_some() => {
            // The same exit as a whole store's (3): a script tells the case apart by status.
            eprintln!(
                "{store}: a shard store of another sweep (keys that differ, the store's value → this sweep's: {}); the file was left untouched",
                changes.join("; ")
            );
            return Ok(Exit::ConfigChanged);
        }
        SweepEnd::ConfigChanged { changes } => {
            eprintln!(
                "the store {store} holds a sweep with another configuration; keys that differ (the store's value → this sweep's): {}. Name a new store (--set store=...) to start afresh",
                changes.join("; ")
            );
            return Ok(Exit::ConfigChanged);
        }
        SweepEnd::Dispatched(counts) => counts,
    };
    eprintln!(
        "jobs: {} done, {} failed, {} left",
        counts.done,
        counts.failed,
        counts.pending + counts.leased
    );
    if let Some(shard) = shard {
        eprintln!(
            "shard {shard} of the sweep in {store}; merge the shards with `indoor merge OUT SHARD_STORE...`"
        );
    } else if !args.no_report && counts.done > 0 {
        let out = write_for_store(Path::new(&store), None, None, super::report::reparse)?;
        say!("report: {}", out.display());
    }
    if counts.pending + counts.leased > 0 {
        eprintln!("interrupted: run the same command again to resume");
        return Ok(Exit::Interrupted);
    }
    if counts.failed > 0 {
        eprintln!(
            "{} jobs failed; `indoor status {store}` shows why",
            counts.failed
        );
        return Ok(Exit::JobsFailed);
    }
    Ok(Exit::Success)
}
