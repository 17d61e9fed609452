//! `indoor slurm submit CONFIG --shards N ...`: the sweep as a Slurm array (one task a shard)
//! and a dependent merge-and-report job; `indoor slurm status RUN_DIR`: per-shard progress
//! from the shard stores (read-only) and the queue. Scripts and Slurm calls: `crate::slurm`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};

use indoor_core::exit::Exit;
use indoor_core::plan::Shard;

use crate::slurm::{self, SUBMISSION, Submission};
use crate::sweep::config::{load_sweep, shard_store_path, sweep_path};
use indoor_store::Store;

#[derive(Debug, Subcommand)]
pub enum SlurmCommand {
    /// Submit a sweep as a Slurm array, one task per shard, and a merge job after it.
    Submit(SubmitArgs),
    /// Per-shard progress of a submitted sweep (from its run folder), and its Slurm jobs.
    Status(SlurmStatusArgs),
}

#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// The sweep file.
    #[arg(value_name = "CONFIG")]
    pub config: Option<PathBuf>,
    /// Shards, one array task each (at most one a job: more are capped at the jobs).
    #[arg(long, value_name = "N")]
    pub shards: u32,
    /// The Slurm partition (default: the cluster's default partition).
    #[arg(long, value_name = "P")]
    pub partition: Option<String>,
    /// The time limit of each task, in Slurm's format (e.g. 2:00:00).
    #[arg(long, value_name = "T")]
    pub time: Option<String>,
    /// CPUs of each task, all used as local workers.
    #[arg(long, value_name = "C", default_value_t = 1)]
    pub cpus_per_task: u32,
    /// Write the scripts into the run folder without submitting them.
    #[arg(long)]
    pub dry_run: bool,
    /// Override a sweep-file value, e.g. --set seeds=50 (passed to every task).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Block until the merge job ends and exit as `indoor run` would (0, 1 jobs failed, ...).
    #[arg(long)]
    pub wait: bool,
}

#[derive(Debug, Args)]
pub struct SlurmStatusArgs {
    /// The run folder `indoor slurm submit` wrote (e.g. runs/quick.slurm).
    #[arg(value_name = "RUN_DIR")]
    pub run_dir: PathBuf,
}

pub fn execute(command: &SlurmCommand) -> Result<Exit> {
    match command {
        SlurmCommand::Submit(args) => submit(args),
        SlurmCommand::Status(args) => status(args).map(|()| Exit::Success),
    }
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("cannot make {} absolute", p.display()))
}

fn submit(args: &SubmitArgs) -> Result<Exit> {
    if args.shards == 0 {
        bail!("--shards 0: a sweep splits into at least 1 shard");
    }
    if args.cpus_per_task == 0 {
        bail!("--cpus-per-task 0: a task needs at least 1 CPU");
    }
    for (flag, value) in [("--partition", &args.partition), ("--time", &args.time)] {
        if let Some(v) = value
            && (v.is_empty() || v.chars().any(|c| c.is_whitespace() || c == '#'))
        {
            bail!("{flag} {v:?}: not a Slurm value (no spaces or #)");
        }
    }
    let path = sweep_path(&args.config);
    let loaded = load_sweep(&path, &args.set)?;
    // A shard beyond the jobs would be a task with nothing to do, and every shard is a word
    // of the merge's command line (100000 of them went past the kernel's argument limit).
    let jobs = u32::try_from(loaded.sweep.plan().jobs.len())
        .unwrap_or(u32::MAX)
        .max(1);
    let shards = args.shards.min(jobs);
    if shards < args.shards {
        eprintln!(
            "--shards {}: the sweep has {jobs} jobs; {shards} shards",
            args.shards
        );
    }
    // Everything the scripts name is absolute: tasks run on other nodes, from --chdir.
    let store = absolute(Path::new(&loaded.sweep.store))?;
    let shard_stores: Vec<PathBuf> = (0..shards)
        .map(|index| {
            shard_store_path(
                &store,
                Shard {
                    index,
                    count: shards,
                },
            )
        })
        .collect();
    let run_dir = slurm::run_dir(&store);
    let mut sub = Submission {
        config: absolute(&path)?,
        sets: args.set.clone(),
        shards,
        workdir: std::env::current_dir().context("the working folder")?,
        indoor: std::env::current_exe().context("the indoor binary's path")?,
        store: store.clone(),
        shard_stores,
        partition: args.partition.clone(),
        time: args.time.clone(),
        cpus_per_task: args.cpus_per_task,
        array_job: None,
        merge_job: None,
    };
    // Before anything is written: a path the scripts cannot carry, or a machine without Slurm,
    // gets one clear error.
    sub.check(&run_dir)?;
    if !args.dry_run {
        slurm::find_program("sbatch")?;
        slurm::check_controller()?;
        refuse_live_submission(&run_dir)?;
    }
    std::fs::create_dir_all(run_dir.join("logs"))
        .with_context(|| format!("cannot create the run folder {}", run_dir.display()))?;
    slurm::write_file(&run_dir.join(slurm::SHARD_LIST), &sub.shard_list())?;
    let array = run_dir.join("array.sbatch");
    slurm::write_file(&array, &sub.array_script(&run_dir))?;
    let record = run_dir.join(SUBMISSION);
    if args.dry_run {
        // The merge script names the array's id, which only sbatch gives.
        let merge = run_dir.join("merge.sbatch");
        slurm::write_file(&merge, &sub.merge_script(&run_dir, "ARRAY_JOB_ID"))?;
        write_record(&record, &sub)?;
        say!("{}", array.display());
        say!("{}", merge.display());
        eprintln!(
            "dry run: nothing submitted; submit with `sbatch {}`, then the merge script with its afterok id set",
            array.display()
        );
        return Ok(Exit::Success);
    }
    let array_job = slurm::sbatch(&array)?;
    sub.array_job = Some(array_job.clone());
    write_record(&record, &sub)?;
    let merge = run_dir.join("merge.sbatch");
    slurm::write_file(&merge, &sub.merge_script(&run_dir, &array_job))?;
    let merge_job = slurm::sbatch(&merge)?;
    sub.merge_job = Some(merge_job.clone());
    write_record(&record, &sub)?;
    say!("array job {array_job} ({shards} shards)");
    say!("merge job {merge_job}");
    eprintln!(
        "run folder {}; progress: indoor slurm status {}",
        run_dir.display(),
        run_dir.display()
    );
    if !args.wait {
        return Ok(Exit::Success);
    }
    wait(&sub, &array_job, &merge_job)
}

/// The exit status of a waited-for submission: the merge job's (as `indoor run`'s), or, when
/// the merge never ran because a shard task failed, the worst task's.
fn wait(sub: &Submission, array_job: &str, merge_job: &str) -> Result<Exit> {
    let end = slurm::wait_for(merge_job, Duration::from_millis(500))?;
    if end.state == "COMPLETED" || (end.state == "FAILED" && end.signal == 0) {
        eprintln!(
            "merge job {merge_job} {}: exit {}; store {}",
            end.state.to_lowercase(),
            end.exit_code,
            sub.store.display()
        );
        return Ok(Exit::from_code(end.exit_code).unwrap_or(Exit::BadInput));
    }
    let tasks = slurm::job_states(array_job)?;
    let mut worst = Exit::Interrupted;
    let mut failed = Vec::new();
    for t in &tasks {
        if t.state != "COMPLETED" {
            failed.push(format!(
                "{} {} exit {}:{}",
                t.id, t.state, t.exit_code, t.signal
            ));
            if t.signal == 0 && t.exit_code != 0 {
                worst = Exit::from_code(t.exit_code).unwrap_or(Exit::BadInput);
            }
        }
    }
    eprintln!(
        "merge job {merge_job} did not run ({}, {}); shard tasks: {}; logs in {}",
        end.state,
        end.reason,
        if failed.is_empty() {
            "all completed".into()
        } else {
            failed.join(", ")
        },
        slurm::run_dir(&sub.store).join("logs").display()
    );
    Ok(worst)
}

fn write_record(record: &Path, sub: &Submission) -> Result<()> {
    let text = serde_json::to_string_pretty(sub).expect("plain data");
    slurm::write_file(record, &format!("{text}\n"))?;
    Ok(())
}

fn read_record(run_dir: &Path) -> Result<Submission> {
    let record = run_dir.join(SUBMISSION);
    let text = std::fs::read_to_string(&record).with_context(|| {
        format!(
            "cannot read {}: not a run folder of `indoor slurm submit`",
            record.display()
        )
    })?;
    serde_json::from_str(&text)
        .with_context(|| format!("{}: not a submission record", record.display()))
}

/// An earlier submission into the same run folder whose jobs are still queued or running
/// would race this one on the same shard stores.
fn refuse_live_submission(run_dir: &Path) -> Result<()> {
    let Ok(old) = read_record(run_dir) else {
        return Ok(());
    };
    for job in [&old.array_job, &old.merge_job].into_iter().flatten() {
        if let Ok(states) = slurm::job_states(job)
            && states.iter().any(|s| !s.ended())
        {
            bail!(
                "{}: job {job} of an earlier submission of this sweep is still queued or running; wait for it (indoor slurm status {}) or scancel it first",
                run_dir.display(),
                run_dir.display()
            );
        }
    }
    Ok(())
}

fn status(args: &SlurmStatusArgs) -> Result<()> {
    let sub = read_record(&args.run_dir)?;
    say!(
        "sweep    {}{}",
        sub.config.display(),
        if sub.sets.is_empty() {
            String::new()
        } else {
            format!(" --set {}", sub.sets.join(" --set "))
        }
    );
    say!(
        "jobs     array {} ({} shards), merge {}",
        sub.array_job.as_deref().unwrap_or("not submitted"),
        sub.shards,
        sub.merge_job.as_deref().unwrap_or("not submitted")
    );
    for (index, path) in sub.shard_stores.iter().enumerate() {
        let line = match Store::open_read_only(path) {
            Err(indoor_store::StoreError::Missing { .. }) => "not started".to_string(),
            Err(e) => format!("unreadable: {e}"),
            Ok(store) => {
                let c = store.counts()?;
                let sessions = store.sessions()?.len();
                format!(
                    "{}/{} jobs done, {} leased, {} pending, {} failed; {} session{}",
                    c.done,
                    c.total(),
                    c.leased,
                    c.pending,
                    c.failed,
                    sessions,
                    if sessions == 1 { "" } else { "s" }
                )
            }
        };
        say!("shard {index}/{}  {line}  ({})", sub.shards, path.display());
    }
    say!(
        "merged   {}",
        match Store::open_read_only(&sub.store) {
            Ok(store) if store.meta("merged_from")?.is_some() => {
                let c = store.counts()?;
                format!(
                    "{}: {}/{} jobs done, {} failed",
                    sub.store.display(),
                    c.done,
                    c.total(),
                    c.failed
                )
            }
            _ => format!("not yet ({})", sub.store.display()),
        }
    );
    let jobs: Vec<&str> = [&sub.array_job, &sub.merge_job]
        .into_iter()
        .flatten()
        .map(String::as_str)
        .collect();
    if !jobs.is_empty() {
        match slurm::queue(&jobs) {
            Some(q) if !q.trim().is_empty() => {
                say!("squeue");
                for l in q.lines() {
                    say!("  {l}");
                }
            }
            Some(_) => say!("squeue   no record (the jobs ended a while ago)"),
            None => say!("squeue   not available here"),
        }
    }
    Ok(())
}
