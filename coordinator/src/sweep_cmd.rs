//! `indoor run`, `indoor status`, `indoor digest`: running a sweep and reading its store.
//!
//! Exit codes of `indoor run` (also in the README):
//! 0 every job done; 1 the sweep finished but some jobs failed (`indoor status` lists them);
//! 2 bad input (config, layout, store that is not ours); 3 the store holds another
//! configuration (the differing keys are listed; name a new store to start afresh);
//! 130 interrupted (run the same command again to resume).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;

use indoor_bus::{BusOptions, CoordinatorBus, purge_sweep_files};

use crate::config::{DEFAULT_SWEEP, load_sweep, sweep_id, sweep_path};
use crate::dispatch::{DispatchOptions, Dispatcher, Ending};
use crate::progress::Progress;
use crate::store::{Opened, Store, StoreError, SweepInit};

/// An error that carries its own exit status.
#[derive(Debug)]
pub struct ExitWith(pub u8, pub String);

impl std::fmt::Display for ExitWith {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.1)
    }
}

impl std::error::Error for ExitWith {}

pub const EXIT_FAILED_JOBS: u8 = 1;
pub const EXIT_CONFIG_CHANGED: u8 = 3;
pub const EXIT_INTERRUPTED: u8 = 130;

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The sweep file (default: configs/quick.toml).
    #[arg(value_name = "CONFIG")]
    pub config: Option<PathBuf>,
    /// Worker processes to start here (default: the number of cores); 0 waits for workers
    /// started by hand with `indoor-worker --sweep ID`.
    #[arg(long)]
    pub workers: Option<usize>,
    /// Override a sweep-file value, e.g. --set seeds=50 --set store=runs/x.sqlite.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Seconds a job may be out before its worker is presumed hung and the job requeued.
    #[arg(long, default_value_t = 900.0)]
    pub lease_seconds: f64,
    /// Failed attempts after which a job is recorded as failed.
    #[arg(long, default_value_t = 3)]
    pub max_attempts: u32,
    /// Give the jobs that failed in an earlier run another set of attempts.
    #[arg(long)]
    pub retry_failed: bool,
    /// Do not write the report at the end.
    #[arg(long)]
    pub no_report: bool,
    /// Test only: an argument passed to every worker started here.
    #[arg(long = "worker-arg", hide = true, allow_hyphen_values = true)]
    pub worker_args: Vec<String>,
}

fn worker_exe() -> Result<PathBuf> {
    let me = std::env::current_exe().context("cannot locate the indoor executable")?;
    let exe = me.with_file_name(format!("indoor-worker{}", std::env::consts::EXE_SUFFIX));
    if !exe.is_file() {
        bail!(
            "the worker executable {} is missing: build it with `cargo build --release` (the workspace builds both)",
            exe.display()
        );
    }
    Ok(exe)
}

fn versions() -> BTreeMap<String, String> {
    [
        ("indoor", env!("CARGO_PKG_VERSION")),
        ("iceoryx2", "0.10.0"),
        ("rusqlite-bundled-sqlite", rusqlite::version()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect()
}

fn git_commit() -> Option<String> {
    let out = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

pub fn run_command(args: &RunArgs) -> Result<()> {
    let path = sweep_path(&args.config);
    let loaded = load_sweep(&path, &args.set)?;
    let sweep = &loaded.sweep;
    let id = sweep_id(sweep);
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let exe = if workers > 0 {
        worker_exe()?
    } else {
        PathBuf::new()
    };
    if let Some(dir) = Path::new(&sweep.store)
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
    {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create the store's folder {}", dir.display()))?;
    }
    let mut init = SweepInit::new(
        &id,
        &path.display().to_string(),
        &loaded.text,
        &loaded.overrides,
        sweep,
    );
    init.git_commit = git_commit();
    init.versions = versions();
    let (mut store, opened) = match Store::create_or_open(&sweep.store, &init) {
        Ok(x) => x,
        Err(StoreError::ConfigChanged { differing_keys, .. }) => {
            return Err(ExitWith(
                EXIT_CONFIG_CHANGED,
                format!(
                    "the store {} holds a sweep with another configuration; keys that differ: {}. Name a new store (--set store=...) to start afresh",
                    sweep.store,
                    differing_keys.join(", ")
                ),
            )
            .into());
        }
        Err(e) => return Err(e.into()),
    };
    let plan = sweep.plan();
    store.insert_jobs(&plan.jobs)?;
    if args.retry_failed {
        let n = store.requeue_failed()?;
        eprintln!("{n} failed jobs back in the queue");
    }
    let counts = store.counts()?;
    let bus = CoordinatorBus::open(
        &id,
        &BusOptions {
            max_workers: workers.max(64),
            ..BusOptions::default()
        },
    )?;
    eprintln!(
        "sweep {id}: {} jobs, {} runs ({}), store {}{}",
        counts.total(),
        plan.runs(),
        if opened == Opened::Created {
            "new".to_string()
        } else {
            format!("resuming, {} done", counts.done)
        },
        sweep.store,
        if workers == 0 {
            format!("; start workers with: indoor-worker --sweep {id}")
        } else {
            format!("; {workers} workers")
        }
    );
    let progress = Progress::new(counts.total(), counts.done + counts.failed);
    let options = DispatchOptions {
        workers,
        worker_exe: exe,
        lease: Duration::from_secs_f64(args.lease_seconds.max(1.0)),
        max_attempts: args.max_attempts.max(1),
        worker_args: args.worker_args.clone(),
        max_restarts: 4 * workers.max(1),
    };
    let ending = Dispatcher::new(&mut store, &bus, options, progress)?.run();
    let _ = bus.close();
    let _ = purge_sweep_files(&id);
    match ending? {
        Ending::Done | Ending::FailedJobs(_) => store.finish_sweep()?,
        Ending::Interrupted => {}
    }
    let counts = store.counts()?;
    eprintln!(
        "jobs: {} done, {} failed, {} left",
        counts.done,
        counts.failed,
        counts.pending + counts.leased
    );
    drop(store);
    if !args.no_report && counts.done > 0 {
        let out = crate::report_cmd::write_for_store(Path::new(&sweep.store), None)?;
        println!("report: {}", out.display());
    }
    if counts.pending + counts.leased > 0 {
        return Err(ExitWith(
            EXIT_INTERRUPTED,
            "interrupted: run the same command again to resume".into(),
        )
        .into());
    }
    if counts.failed > 0 {
        return Err(ExitWith(
            EXIT_FAILED_JOBS,
            format!(
                "{} jobs failed; `indoor status {}` shows why",
                counts.failed, sweep.store
            ),
        )
        .into());
    }
    Ok(())
}

#[derive(Debug, Args)]
pub struct StoreArgs {
    /// The sweep's store (default: the store of configs/quick.toml).
    #[arg(value_name = "STORE")]
    pub store: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct StatusArgs {
    #[command(flatten)]
    pub store: StoreArgs,
    /// Also check the whole database file for damage (SQLite integrity check).
    #[arg(long)]
    pub check: bool,
}

/// The store named, or the default sweep's.
pub fn store_path(arg: &Option<PathBuf>) -> Result<PathBuf> {
    match arg {
        Some(p) => Ok(p.clone()),
        None => Ok(PathBuf::from(
            load_sweep(Path::new(DEFAULT_SWEEP), &[])?.sweep.store,
        )),
    }
}

pub fn status_command(args: &StatusArgs) -> Result<()> {
    let path = store_path(&args.store.store)?;
    let store = Store::open_read_only(&path)?;
    if args.check {
        store.check_integrity()?;
        println!("integrity ok");
    }
    let info = store.sweep_info()?;
    let counts = store.counts()?;
    println!("store    {}", path.display());
    println!(
        "sweep    {} from {} (fingerprint {})",
        info.sweep_id, info.config_path, info.fingerprint
    );
    println!(
        "state    {}",
        match info.finished_at_ms {
            Some(_) => "finished",
            None if counts.leased > 0 => "running (or interrupted with jobs out)",
            None => "not finished",
        }
    );
    println!(
        "jobs     {} in all: {} done, {} leased, {} pending, {} failed",
        counts.total(),
        counts.done,
        counts.leased,
        counts.pending,
        counts.failed
    );
    for lease in store.leases()? {
        println!(
            "  leased {} to {} (attempts before: {})",
            lease.job_id, lease.worker, lease.attempts
        );
    }
    for f in store.failed_jobs()? {
        println!(
            "  failed {} ({}, {} attempts): {}",
            f.job_id,
            f.layout,
            f.attempts,
            f.error.as_deref().unwrap_or("no error recorded")
        );
    }
    Ok(())
}

pub fn digest_command(args: &StoreArgs) -> Result<()> {
    let path = store_path(&args.store)?;
    let store = Store::open_read_only(&path)?;
    let counts = store.counts()?;
    println!("{} of {} jobs done", counts.done, counts.total());
    println!("{}", store.digest()?);
    Ok(())
}
