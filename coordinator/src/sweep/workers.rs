//! The worker processes a coordinator starts on its own machine: where the executable is,
//! starting them (with ids `w1-c<pid>`, `w2-c<pid>`, ... after the coordinator's process id),
//! noticing their exits, restarting dead ones within a budget, and stopping them.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};

use anyhow::{Context, Result, bail};

/// `indoor-worker`, beside the running `indoor` executable (the workspace builds both).
pub fn worker_exe() -> Result<PathBuf> {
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

/// Most local workers one coordinator starts (`indoor run --workers`). Each is a process with
/// its own share of the bus's shared memory, whose segments grow with the number of worker
/// slots, and all of them start, connect and stop at once; far more workers than cores only
/// slows every job down (128 workers for 5 jobs took 45 s on 2 cores, 2 workers 3.6 s). A
/// machine with more cores than this runs more coordinators (shards, `indoor slurm submit`).
pub const MAX_LOCAL_WORKERS: usize = 256;

/// The local workers to start for `requested` and the jobs left to do: never more than
/// there are jobs, since a worker with no job to take only waits to be told to stop.
pub fn local_workers(requested: usize, jobs_left: u64) -> usize {
    requested.min(usize::try_from(jobs_left).unwrap_or(usize::MAX))
}

struct LocalWorker {
    id: String,
    child: Child,
}

/// The local worker processes of one sweep.
pub struct LocalWorkers {
    exe: PathBuf,
    sweep_id: String,
    /// Extra arguments for every worker (tests inject faults this way).
    args: Vec<String>,
    running: Vec<LocalWorker>,
    spawned: usize,
    restarts: usize,
    max_restarts: usize,
    /// Workers stopped for good (their results were refused): not replaced.
    retired: BTreeSet<String>,
}

impl LocalWorkers {
    pub fn new(exe: &Path, sweep_id: &str, args: &[String], max_restarts: usize) -> LocalWorkers {
        LocalWorkers {
            exe: exe.to_path_buf(),
            sweep_id: sweep_id.to_string(),
            args: args.to_vec(),
            running: Vec::new(),
            spawned: 0,
            restarts: 0,
            max_restarts,
            retired: BTreeSet::new(),
        }
    }

    /// Starts one more worker.
    pub fn spawn(&mut self) -> Result<()> {
        self.spawned += 1;
        // The coordinator's pid in the id: workers of an earlier coordinator of the sweep
        // (killed, its workers still finishing their jobs) and workers started by hand as
        // `w1` never share an id with ours.
        let id = format!("w{}-c{}", self.spawned, std::process::id());
        let child = Command::new(&self.exe)
            .args(["--sweep", &self.sweep_id, "--worker-id", &id])
            .args(&self.args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .with_context(|| format!("cannot start worker {}", self.exe.display()))?;
        self.running.push(LocalWorker { id, child });
        Ok(())
    }

    /// Is there restart budget left?
    pub fn can_restart(&self) -> bool {
        self.restarts < self.max_restarts
    }

    /// Starts a replacement for a dead worker if the restart budget allows; `false` if not.
    pub fn restart(&mut self) -> Result<bool> {
        if !self.can_restart() {
            return Ok(false);
        }
        self.restarts += 1;
        self.spawn()?;
        Ok(true)
    }

    /// The workers that exited since the last call, with their status (they are forgotten).
    pub fn reap(&mut self) -> Result<Vec<(String, ExitStatus)>> {
        let mut exited = Vec::new();
        let mut i = 0;
        while i < self.running.len() {
            if let Some(status) = self.running[i].child.try_wait()? {
                exited.push((self.running.remove(i).id, status));
            } else {
                i += 1;
            }
        }
        Ok(exited)
    }

    /// Is `id` one of the running local workers?
    pub fn contains(&self, id: &str) -> bool {
        self.running.iter().any(|w| w.id == id)
    }

    pub fn is_empty(&self) -> bool {
        self.running.is_empty()
    }

    /// Kills worker `id` (a hung one); its exit is seen by the next [`reap`](Self::reap).
    pub fn kill(&mut self, id: &str) {
        if let Some(w) = self.running.iter_mut().find(|w| w.id == id) {
            let _ = w.child.kill();
        }
    }

    /// Stops worker `id` for good: it is killed, and its exit starts no replacement.
    pub fn retire(&mut self, id: &str) {
        self.retired.insert(id.to_string());
        self.kill(id);
    }

    /// Was `id` stopped for good ([`retire`](Self::retire))?
    pub fn is_retired(&self, id: &str) -> bool {
        self.retired.contains(id)
    }

    /// How many workers were stopped for good.
    pub fn retired(&self) -> usize {
        self.retired.len()
    }

    /// Kills and waits for every running worker.
    pub fn kill_all(&mut self) {
        for w in &mut self.running {
            let _ = w.child.kill();
            let _ = w.child.wait();
        }
        self.running.clear();
    }
}
