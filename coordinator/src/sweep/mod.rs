//! Running a sweep on this machine: the coordinator's side of `indoor run`.
//!
//! | module | what |
//! |---|---|
//! | [`config`] | reading a sweep file: its text, `--set` overrides, layout files; the sweep id |
//! | [`dispatch`] | the event loop: queue, leases, faults, signals; the only writer of the store |
//! | [`workers`] | the local worker processes: start, restart, reap, kill |
//! | [`progress`] | the progress bar (TTY) or log lines (not a TTY) |
//! | [`refusals`] | the rate-limited log of refused requests |
//! | [`estimate`] | a time estimate from a timing sample |
//!
//! [`run_sweep`] ties them together: open (or resume) the store, queue the plan's jobs, open the
//! bus, dispatch until done or interrupted.

pub mod config;
pub mod dispatch;
pub mod estimate;
pub mod progress;
pub mod refusals;
pub mod workers;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};

use indoor_bus::{BusOptions, CoordinatorBus, purge_unless_live, remove_leftovers};

use indoor_core::plan::Shard;

use config::{LoadedSweep, sweep_id};
use dispatch::{DispatchOptions, Dispatcher, Ending};
use indoor_store::{JobCounts, Opened, ResumeOptions, ShardInfo, Store, StoreError, SweepInit};
use progress::Progress;

/// How to run a sweep here.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// Local worker processes (0: wait for workers started by hand).
    pub workers: usize,
    /// How long a job may be out before its worker is presumed hung.
    pub lease: Duration,
    /// Failed attempts after which a job is recorded as failed.
    pub max_attempts: u32,
    /// Give the failed jobs of an earlier run another set of attempts.
    pub retry_failed: bool,
    /// Delete the results of jobs that do not match their checksums and do those jobs
    /// again (without it, such a store is refused).
    pub rerun_damaged: bool,
    /// Extra arguments for every local worker (tests inject faults this way).
    pub worker_args: Vec<String>,
    /// Run only this shard's jobs (the store is then the shard's store, `sweep.store`).
    pub shard: Option<Shard>,
}

/// How a sweep run ended.
#[derive(Debug)]
pub enum SweepEnd {
    /// The store holds a sweep of another configuration; nothing was run. `changes`: per
    /// differing key, `key: the store's value → this sweep's`.
    ConfigChanged { changes: Vec<String> },
    /// Dispatching ended (done, with failures, or interrupted: see the counts).
    Dispatched(JobCounts),
}

/// Runs (or resumes) the sweep of `config_path` with the store its file names.
pub fn run_sweep(
    config_path: &Path,
    loaded: &LoadedSweep,
    options: &SweepOptions,
) -> Result<SweepEnd> {
    let sweep = &loaded.sweep;
    let id = sweep_id(sweep);
    let exe = if options.workers > 0 {
        workers::worker_exe()?
    } else {
        PathBuf::new()
    };
    if let Some(dir) = Path::new(&sweep.store)
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
    {
        create_store_folder(dir)?;
    }
    let mut init = SweepInit::new(
        &id,
        &config_path.display().to_string(),
        &loaded.text,
        &loaded.overrides,
        sweep,
    );
    init.git_commit = git_commit();
    init.versions = versions();
    let plan = sweep.plan();
    let shard_jobs = options.shard.map(|shard| sweep.shard_jobs(&plan, shard));
    if let (Some(shard), Some(jobs)) = (options.shard, &shard_jobs) {
        init.shard = Some(ShardInfo {
            shard,
            shard_jobs: jobs.len() as u64,
            plan_jobs: plan.jobs.len() as u64,
        });
    }
    let resume = ResumeOptions {
        rerun_damaged: options.rerun_damaged,
    };
    let (mut store, opened) = match Store::create_or_open_with(&sweep.store, &init, resume) {
        Ok(x) => x,
        Err(StoreError::ConfigChanged { changes, .. }) => {
            return Ok(SweepEnd::ConfigChanged { changes });
        }
        Err(e) => return Err(e.into()),
    };
    let runs = match &shard_jobs {
        Some(jobs) => {
            store.insert_jobs_at(jobs)?;
            jobs.iter().map(|(_, j)| j.runs.len()).sum()
        }
        None => {
            store.insert_jobs(&plan.jobs)?;
            plan.runs()
        }
    };
    if options.rerun_damaged {
        let damaged = store.rerun_damaged()?;
        eprintln!("{} damaged jobs back in the queue", damaged.len());
        for d in &damaged {
            eprintln!("  job {} ({}): {}", d.job_id, d.layout, d.reason);
        }
    }
    if options.retry_failed {
        let n = store.requeue_failed()?;
        eprintln!("{n} failed jobs back in the queue");
    }
    let counts = store.counts()?;
    let local = workers::local_workers(options.workers, counts.pending + counts.leased);
    // The files of sweeps whose processes are all gone (killed sweeps, crashed workers) would
    // stay until that very sweep is resumed, and a damaged store's sweep never is.
    let leftovers = remove_leftovers();
    let bus = CoordinatorBus::open(
        &id,
        &BusOptions {
            max_workers: local.max(64),
            ..BusOptions::default()
        },
    )?;
    eprintln!(
        "sweep {id}{}: {} jobs, {} runs ({}), store {}{}",
        options
            .shard
            .map_or(String::new(), |s| format!(" shard {s}")),
        counts.total(),
        runs,
        if opened == Opened::Created {
            "new".to_string()
        } else {
            format!("resuming, {} done", counts.done)
        },
        sweep.store,
        if options.workers == 0 {
            format!("; start workers with: indoor-worker --sweep {id}")
        } else if local < options.workers {
            format!(
                "; {local} workers (--workers {}, capped at the {local} jobs left)",
                options.workers
            )
        } else {
            format!("; {local} workers")
        }
    );
    match leftovers {
        Ok(swept) if !swept.is_empty() => eprintln!(
            "removed {} iceoryx2 files left by dead sweeps ({})",
            swept.iter().map(|s| s.files).sum::<usize>(),
            swept
                .iter()
                .map(|s| s.sweep_id.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        Ok(_) => {}
        Err(e) => eprintln!("could not look for the files of dead sweeps: {e}"),
    }
    let solving = solve_optimal_returns(&store, sweep, options.shard)?;
    let progress = Progress::new(counts.total(), counts.done + counts.failed);
    let dispatch = DispatchOptions {
        workers: local,
        worker_exe: exe,
        lease: options.lease,
        max_attempts: options.max_attempts,
        worker_args: options.worker_args.clone(),
        max_restarts: 4 * local.max(1),
    };
    let ending = Dispatcher::new(&mut store, &bus, dispatch, progress)?.run();
    let _ = bus.close();
    // Killed workers' dead nodes keep the files that `close` leaves; a live worker started
    // by hand (not gone yet) keeps them in use.
    let _ = purge_unless_live(&id);
    let ending = ending?;
    if let Some(solving) = solving {
        // An interrupted sweep keeps R* if it is solved already; else the next `indoor run` on the store
        // solves it again (the report would too).
        if !matches!(ending, Ending::Interrupted) || solving.is_finished() {
            let stars = solving
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
                .context("solving the optimal returns R* of the sweep's targets")?;
            store.save_optimal_returns(&sweep.fingerprint(), &stars)?;
        }
    }
    match ending {
        Ending::Done | Ending::FailedJobs(_) => store.finish_sweep()?,
        Ending::Interrupted => {}
    }
    Ok(SweepEnd::Dispatched(store.counts()?))
}

/// Starts solving the optimal returns R* of the sweep's targets (the report's regret) on
/// threads of their own, while the workers run, unless the store keeps them already; the
/// sweep keeps them in the store when it ends, so that its report reads them instead of
/// solving them (most of a report's work). Of a sharded sweep, shard 0 solves them (every
/// shard's are the same; `indoor merge` keeps them).
fn solve_optimal_returns(
    store: &Store,
    sweep: &indoor_core::plan::Sweep,
    shard: Option<Shard>,
) -> Result<Option<SolvingThread>> {
    if shard.is_some_and(|s| s.index != 0) || store.optimal_returns(&sweep.fingerprint())?.is_some()
    {
        return Ok(None);
    }
    let sweep = sweep.clone();
    Ok(Some(std::thread::spawn(move || {
        indoor_core::analysis::OptimalReturns::of_sweep(
            &sweep,
            indoor_core::analysis::Options::default(),
        )
    })))
}

type SolvingThread = std::thread::JoinHandle<
    Result<indoor_core::analysis::OptimalReturns, indoor_core::games::GameError>,
>;

/// Creates the store's folder; when a path on the way is a file, says which (the OS only says
/// "File exists" or "Not a directory").
fn create_store_folder(dir: &Path) -> Result<()> {
    let Err(e) = std::fs::create_dir_all(dir) else {
        return Ok(());
    };
    let file = dir
        .ancestors()
        .find(|a| a.metadata().is_ok_and(|m| !m.is_dir()));
    match file {
        Some(file) => anyhow::bail!(
            "cannot create the store's folder {}: {} is a file, not a folder",
            dir.display(),
            file.display()
        ),
        None => {
            Err(e).with_context(|| format!("cannot create the store's folder {}", dir.display()))
        }
    }
}

/// The versions recorded with a sweep (its provenance).
fn versions() -> BTreeMap<String, String> {
    [
        ("indoor", env!("CARGO_PKG_VERSION")),
        ("iceoryx2", "0.10.0"),
        ("rusqlite-bundled-sqlite", indoor_store::sqlite_version()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect()
}

/// The commit of the working directory's repository, if there is one (never an empty text:
/// without git, the crate versions recorded beside it name the build).
fn git_commit() -> Option<String> {
    let out = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
        .filter(|c| !c.is_empty())
}
