//! The dispatcher: the coordinator's event loop. It owns the job queue and the leases, is
//! the only writer of the store, and answers the workers' pull requests over the bus.
//!
//! A worker's request says "idle" and carries its previous job's outcome. The answer is the
//! next job, "wait" (nothing pending, but leases are out and may come back), or "shutdown".
//! Faults: a worker whose child process exits, whose iceoryx2 node disappears, or whose lease
//! runs out loses its job back to the queue (the attempt counts); a job failing
//! `max_attempts` times is recorded as failed and the sweep goes on without it.
//! Signals: the first SIGINT/SIGTERM stops handing out jobs and lets in-flight ones finish;
//! the second stops at once. Either way, leases left behind are requeued on the next start.

use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Result;

use indoor::plan::{Job, JobOutcome};
use indoor_bus::frame::{PayloadError, ReplyRef, decode_payload, encode_payload};
use indoor_bus::{CoordinatorBus, Incoming, PendingRequest};

use crate::store::{Released, Store, now_ms};
use crate::sweep::progress::Progress;
use crate::sweep::workers::LocalWorkers;

#[derive(Debug, Clone)]
pub struct DispatchOptions {
    /// Worker processes to start on this machine (0: wait for workers started by hand).
    pub workers: usize,
    pub worker_exe: PathBuf,
    /// How long a job may be out before its worker is presumed hung.
    pub lease: Duration,
    /// Failed attempts after which a job is recorded as failed.
    pub max_attempts: u32,
    /// Extra arguments for every worker started here (tests inject faults this way).
    pub worker_args: Vec<String>,
    /// Restarts of dead local workers allowed in all.
    pub max_restarts: usize,
}

/// How a dispatch ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Every job is done.
    Done,
    /// Every job is done or failed; this many failed.
    FailedJobs(u64),
    /// Stopped by a signal (or all workers lost); resume by running again.
    Interrupted,
}

/// A job out with a worker.
struct Out {
    job_id: String,
    job: Job,
    since: Instant,
    deadline: Instant,
}

pub struct Dispatcher<'a> {
    store: &'a mut Store,
    bus: &'a CoordinatorBus,
    options: DispatchOptions,
    queue: VecDeque<String>,
    out: BTreeMap<String, Out>,
    local: LocalWorkers,
    progress: Progress,
}

impl<'a> Dispatcher<'a> {
    pub fn new(
        store: &'a mut Store,
        bus: &'a CoordinatorBus,
        options: DispatchOptions,
        progress: Progress,
    ) -> Result<Self> {
        let requeued = store.reset_leases()?;
        if requeued > 0 {
            progress.log(&format!(
                "{requeued} jobs leased by an earlier coordinator went back to the queue"
            ));
        }
        let queue = store
            .next_pending(usize::MAX)?
            .into_iter()
            .map(|(id, _)| id)
            .collect();
        let local = LocalWorkers::new(
            &options.worker_exe,
            bus.sweep_id(),
            &options.worker_args,
            options.max_restarts,
        );
        Ok(Dispatcher {
            store,
            bus,
            options,
            queue,
            out: BTreeMap::new(),
            local,
            progress,
        })
    }

    /// Runs until every job is done or failed, or a signal stops it.
    pub fn run(mut self) -> Result<Ending> {
        for _ in 0..self.options.workers {
            self.local.spawn()?;
        }
        let mut last_check = Instant::now();
        let mut draining_logged = false;
        loop {
            let signals = self.bus.termination_signals();
            if signals >= 2 {
                self.progress
                    .log("second signal: stopping now; run the same command again to resume");
                self.local.kill_all();
                return Ok(Ending::Interrupted);
            }
            let draining = signals == 1;
            if draining && !draining_logged {
                draining_logged = true;
                self.progress.log(
                    "signal: finishing the jobs in flight, then stopping (again to stop at once)",
                );
            }
            if let Some(incoming) = self.bus.recv(Duration::from_millis(50))? {
                match incoming {
                    Incoming::Request(req) => self.answer(req, draining)?,
                    Incoming::Rejected(r) => self.progress.log(&format!("{r}")),
                }
            }
            if last_check.elapsed() >= Duration::from_millis(250) {
                last_check = Instant::now();
                self.check_workers()?;
                self.progress.update(self.store.counts()?, &self.activity());
            }
            let nothing_left = self.queue.is_empty() && self.out.is_empty();
            if nothing_left || (draining && self.out.is_empty()) {
                return self.finish(draining);
            }
            if self.options.workers > 0 && self.local.is_empty() && !self.local.can_restart() {
                self.progress
                    .log("every local worker died and the restart limit is reached: stopping");
                return Ok(Ending::Interrupted);
            }
        }
    }

    fn activity(&self) -> Vec<(String, String, f64)> {
        self.out
            .iter()
            .map(|(w, o)| {
                let layout = o
                    .job
                    .runs
                    .first()
                    .map_or(String::new(), |r| r.train.layout.clone());
                (w.clone(), layout, o.since.elapsed().as_secs_f64())
            })
            .collect()
    }

    /// Takes a request's outcome, then answers it.
    fn answer(&mut self, req: PendingRequest, draining: bool) -> Result<()> {
        let worker = req.worker_id().to_string();
        if let Some(bytes) = req.previous() {
            let outcome = decode_payload::<JobOutcome>("job outcome", bytes);
            self.take_outcome(&worker, outcome)?;
        }
        if draining || !req.idle() {
            return Ok(self.bus.reply(req, ReplyRef::Shutdown)?);
        }
        if self.out.contains_key(&worker) {
            // It asks for work while holding a job and brought no result for it: the job is
            // lost (the worker restarted under the same name).
            self.lose(
                &worker,
                "the worker asked for new work without returning its job",
            )?;
        }
        while let Some(job_id) = self.queue.pop_front() {
            let Some(job) = self.store.job(&job_id)? else {
                continue;
            };
            let deadline = Instant::now() + self.options.lease;
            if !self.store.lease(
                &job_id,
                &worker,
                now_ms() + self.options.lease.as_millis() as i64,
            )? {
                continue; // done or failed meanwhile
            }
            let bytes = encode_payload("job", &job)?;
            self.out.insert(
                worker.clone(),
                Out {
                    job_id,
                    job,
                    since: Instant::now(),
                    deadline,
                },
            );
            return Ok(self.bus.reply(req, ReplyRef::Job(&bytes))?);
        }
        let reply = if self.out.is_empty() {
            ReplyRef::Shutdown
        } else {
            ReplyRef::Wait
        };
        Ok(self.bus.reply(req, reply)?)
    }

    fn take_outcome(
        &mut self,
        worker: &str,
        outcome: Result<JobOutcome, PayloadError>,
    ) -> Result<()> {
        let Some(out) = self.out.remove(worker) else {
            self.progress.log(&format!(
                "worker {worker} returned a result for no job it holds: ignored"
            ));
            return Ok(());
        };
        let outcome = match outcome {
            Ok(o) => o,
            Err(e) => {
                return self.requeue(
                    out,
                    &format!("worker {worker} sent an unreadable result: {e}"),
                );
            }
        };
        if outcome.job_id != out.job_id {
            let msg = format!(
                "worker {worker} answered job {} with a result for job {:?}",
                out.job_id, outcome.job_id
            );
            return self.requeue(out, &msg);
        }
        match outcome.results {
            Err(error) => self.requeue(out, &format!("worker {worker}: {error}")),
            Ok(results) => {
                match self
                    .store
                    .complete(&out.job_id, &out.job.runs, &results, outcome.seconds)
                {
                    Ok(_) => {
                        self.progress
                            .job_done(out.job.runs.iter().map(episodes).sum(), outcome.seconds);
                        Ok(())
                    }
                    Err(crate::store::StoreError::BadResult { reason, .. }) => self.requeue(
                        out,
                        &format!(
                            "worker {worker} sent a result that does not fit the job: {reason}"
                        ),
                    ),
                    Err(e) => Err(e.into()),
                }
            }
        }
    }

    fn requeue(&mut self, out: Out, error: &str) -> Result<()> {
        match self
            .store
            .release(&out.job_id, error, self.options.max_attempts)?
        {
            Released::Requeued { attempts } => {
                self.progress.log(&format!(
                    "job {} back to the queue (attempt {attempts} failed): {error}",
                    short(&out.job_id)
                ));
                self.queue.push_front(out.job_id);
                // Workers told to wait may take it now.
                self.bus.wake_workers()?;
            }
            Released::Failed { attempts } => {
                self.progress.log(&format!(
                    "job {} failed {attempts} times, giving up on it: {error}",
                    short(&out.job_id)
                ));
            }
            Released::NotLeased => {}
        }
        Ok(())
    }

    fn lose(&mut self, worker: &str, why: &str) -> Result<()> {
        if let Some(out) = self.out.remove(worker) {
            self.requeue(out, &format!("worker {worker}: {why}"))?;
        }
        Ok(())
    }

    /// Child exits, vanished nodes and expired leases.
    fn check_workers(&mut self) -> Result<()> {
        for (id, status) in self.local.reap()? {
            if self.out.contains_key(&id) {
                self.lose(&id, &format!("the process exited ({status}) holding a job"))?;
            }
            let work_left = !self.queue.is_empty() || !self.out.is_empty();
            if !status.success() && work_left && self.bus.termination_signals() == 0 {
                if self.local.restart()? {
                    self.progress
                        .log(&format!("worker {id} died ({status}); starting another"));
                } else {
                    self.progress.log(&format!(
                        "worker {id} died ({status}); restart limit reached"
                    ));
                }
            }
        }
        // Workers not started here are watched through their iceoryx2 nodes.
        let live = self.bus.live_workers()?;
        let vanished: Vec<String> = self
            .out
            .keys()
            .filter(|w| !self.local.contains(w) && !live.contains(*w))
            .cloned()
            .collect();
        for w in vanished {
            self.lose(&w, "its node is gone (the process died)")?;
            self.bus.cleanup_dead_nodes();
        }
        let expired: Vec<String> = self
            .out
            .iter()
            .filter(|(_, o)| Instant::now() > o.deadline)
            .map(|(w, _)| w.clone())
            .collect();
        for w in expired {
            self.local.kill(&w); // its exit is handled on the next check
            self.lose(
                &w,
                &format!(
                    "no result within the lease of {} s (hung?)",
                    self.options.lease.as_secs()
                ),
            )?;
        }
        Ok(())
    }

    /// Tells the workers to stop (they ask, get "shutdown") and waits for the local ones.
    /// Every worker still alive (local or started by hand) asks once more and is told to
    /// shut down; local ones are then waited for.
    fn finish(mut self, draining: bool) -> Result<Ending> {
        let until = Instant::now() + Duration::from_secs(10);
        let mut told = std::collections::BTreeSet::new();
        loop {
            self.local.reap()?;
            let live = self.bus.live_workers()?;
            let waiting = live.iter().any(|w| !told.contains(w));
            if (self.local.is_empty() && !waiting) || Instant::now() >= until {
                break;
            }
            if let Some(Incoming::Request(req)) = self.bus.recv(Duration::from_millis(50))? {
                let worker = req.worker_id().to_string();
                if let Some(bytes) = req.previous() {
                    self.take_outcome(&worker, decode_payload("job outcome", bytes))?;
                }
                self.bus.reply(req, ReplyRef::Shutdown)?;
                told.insert(worker);
            }
            self.bus.wake_workers()?;
        }
        self.local.kill_all();
        let counts = self.store.counts()?;
        self.progress.update(counts, &[]);
        self.progress.finish();
        Ok(if draining && counts.pending + counts.leased > 0 {
            Ending::Interrupted
        } else if counts.failed > 0 {
            Ending::FailedJobs(counts.failed)
        } else if counts.pending + counts.leased > 0 {
            Ending::Interrupted
        } else {
            Ending::Done
        })
    }
}

fn episodes(r: &indoor::run::RunSpec) -> u64 {
    let p = r.protocol;
    (p.blocks * (p.train_episodes_per_block + p.test_episodes * r.targets.len())) as u64
}

fn short(job_id: &str) -> &str {
    &job_id[..job_id.len().min(10)]
}
