//! The dispatcher: the coordinator's event loop. It owns the job queue and the leases, is
//! the only writer of the store, and answers the workers' pull requests over the bus.
//!
//! A worker's request says "idle" and carries its previous job's outcome. The answer is the
//! next job, "wait" (nothing pending, but leases are out and may come back), or "shutdown".
//! Faults: a worker whose child process exits, whose iceoryx2 node disappears, or whose lease
//! runs out loses its job back to the queue (the attempt counts); a job failing
//! `max_attempts` times is recorded as failed and the sweep goes on without it.
//!
//! Leases: a job is leased for `lease`, and the worker running it sends a heartbeat every
//! [`heartbeat_interval`] (the interval comes with the job); each heartbeat for the job the
//! worker holds moves the deadline to a full `lease` from now, in memory and in the store
//! (`renew_lease`). So the lease runs out only for a worker that sent no heartbeat for a whole
//! lease: hung, stopped (SIGSTOP) or starved of CPU for that long, however long its job is.
//! Time the coordinator itself did not look (stopped, suspended, starved) does not count
//! against the workers: after such a pause every lease runs a full lease again.
//!
//! A result is checked against the store's job it names, not against what its sender was
//! given: a correct result for a pending or leased job is taken whoever sends it (a worker
//! of an earlier coordinator, one whose lease ran out). A result refused for the worker's
//! fault (unreadable, for a job it does not hold or the sweep does not have, not fitting
//! the job) does not count against the job's attempts: the job goes back to the queue still
//! leased in the store (see `parked`). A worker with [`MAX_REFUSED_RESULTS`] refused results
//! is no longer served (answered `Refused`; a local one is stopped and not replaced).
//! Signals: the first SIGINT/SIGTERM stops handing out jobs and lets in-flight ones finish;
//! the second stops at once. Either way, leases left behind are requeued on the next start.

use std::collections::{BTreeMap, BTreeSet, HashMap, VecDeque};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Result;

use indoor_bus::frame::{PayloadError, ReplyRef, decode_payload, encode_payload};
use indoor_bus::{CoordinatorBus, Incoming, PendingRequest};
use indoor_core::plan::{Job, JobOutcome};
use indoor_core::run::{Engine, lockstep};

use crate::sweep::progress::Progress;
use crate::sweep::refusals::RefusalLog;
use crate::sweep::workers::LocalWorkers;
use indoor_store::{Released, Store, now_ms};

/// Results of one worker connection refused for the worker's fault after which it is no
/// longer served. One refused result can be a fluke (a spoiled write); three in a row from
/// one process are a broken worker, which would otherwise take and spoil job after job.
pub const MAX_REFUSED_RESULTS: u32 = 3;

/// Why a worker's result was refused, and whether the worker can never send one this sweep
/// takes (then it is no longer served at once, not after [`MAX_REFUSED_RESULTS`]).
struct Fault {
    why: String,
    fatal: bool,
}

impl Fault {
    fn strike(why: String) -> Fault {
        Fault { why, fatal: false }
    }

    fn fatal(why: String) -> Fault {
        Fault { why, fatal: true }
    }
}

/// Longest interval between a worker's heartbeats: one SQLite commit per heartbeat is nothing
/// at this rate, and a worker that stops beating is seen within a lease anyway.
pub const MAX_HEARTBEAT_INTERVAL: Duration = Duration::from_secs(30);

/// How often a worker sends a heartbeat while it runs a job of a `lease`: a quarter of the
/// lease, at most [`MAX_HEARTBEAT_INTERVAL`] (900 s: every 30 s; the tests' 1 s: every 250 ms),
/// so that three heartbeats may be late or lost before the lease runs out. At least 1 ms
/// (0 on the wire means "send none").
pub fn heartbeat_interval(lease: Duration) -> Duration {
    (lease / 4)
        .min(MAX_HEARTBEAT_INTERVAL)
        .max(Duration::from_millis(1))
}

#[derive(Debug, Clone)]
pub struct DispatchOptions {
    /// Worker processes to start on this machine (0: wait for workers started by hand).
    pub workers: usize,
    pub worker_exe: PathBuf,
    /// How long a job may be out without a heartbeat from its worker before the worker is
    /// presumed hung.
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
    /// The worker's connection (iceoryx2 client port) the job was given to.
    client: String,
    since: Instant,
    deadline: Instant,
}

pub struct Dispatcher<'a> {
    store: &'a mut Store,
    bus: &'a CoordinatorBus,
    options: DispatchOptions,
    queue: VecDeque<String>,
    /// Jobs in `queue` that are still leased in the store: a worker's result for them was
    /// refused for the worker's fault, and the store's only way back to pending (`release`)
    /// would charge the job an attempt. They are handed out again without a new lease;
    /// a coordinator that stops meanwhile leaves them leased, and the next one's
    /// `reset_leases` makes them pending with their attempts as they were.
    parked: BTreeSet<String>,
    out: BTreeMap<String, Out>,
    local: LocalWorkers,
    progress: Progress,
    /// Refused results per worker connection.
    strikes: HashMap<String, u32>,
    /// Connections no longer served, with the reason they are told.
    banned: HashMap<String, String>,
    refusals: RefusalLog,
    /// When this coordinator last looked at its queue and leases (see `forgive_pause`).
    last_look: Instant,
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
        let queue = store.next_pending(usize::MAX)?.into_iter().collect();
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
            parked: BTreeSet::new(),
            out: BTreeMap::new(),
            local,
            progress,
            strikes: HashMap::new(),
            banned: HashMap::new(),
            refusals: RefusalLog::new(Instant::now()),
            last_look: Instant::now(),
        })
    }

    /// Runs until every job is done or failed, or a signal stops it.
    pub fn run(mut self) -> Result<Ending> {
        for _ in 0..self.options.workers {
            self.local.spawn()?;
        }
        let mut last_check = Instant::now();
        let mut draining_logged = false;
        self.last_look = Instant::now();
        loop {
            self.forgive_pause()?;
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
                    Incoming::Rejected(r) => self.log_refusal(&r.client.clone(), || r.to_string()),
                }
            }
            if last_check.elapsed() >= Duration::from_millis(250) {
                last_check = Instant::now();
                self.check_workers()?;
                if let Some(line) = self.refusals.summary(Instant::now()) {
                    self.progress.log(&line);
                }
                self.progress.update(self.store.counts()?, &self.activity());
            }
            let nothing_left = self.queue.is_empty() && self.out.is_empty();
            if nothing_left || (draining && self.out.is_empty()) {
                return self.finish(draining);
            }
            // Replacements are started as soon as a death is seen (`check_workers`), so no
            // local worker left means none will come.
            if self.options.workers > 0 && self.local.is_empty() {
                self.progress.log(if self.local.retired() > 0 {
                    "every local worker was stopped for sending results that were refused (see above): stopping; run the same command again to resume"
                } else {
                    "every local worker died and the restart limit is reached: stopping"
                });
                self.log_refusal_total();
                return Ok(Ending::Interrupted);
            }
        }
    }

    fn activity(&self) -> Vec<(String, String, f64)> {
        self.out
            .iter()
            .map(|(w, o)| {
                let layout = o.job.layout_name().to_string();
                (w.clone(), layout, o.since.elapsed().as_secs_f64())
            })
            .collect()
    }

    /// Logs a refused request, rate-limited ([`RefusalLog`]).
    fn log_refusal(&mut self, client: &str, line: impl FnOnce() -> String) {
        if let Some(line) = self.refusals.refused(client, line) {
            self.progress.log(&line);
        }
    }

    fn log_refusal_total(&self) {
        if let Some(line) = self.refusals.total() {
            self.progress.log(&line);
        }
    }

    /// Takes a request's outcome, then answers it.
    fn answer(&mut self, req: PendingRequest, draining: bool) -> Result<()> {
        let worker = req.worker_id().to_string();
        let client = req.client();
        if let Some(reason) = self.banned.get(&client).cloned() {
            self.log_refusal(&client, || {
                format!("worker {worker} asked again: refused ({reason})")
            });
            return Ok(self.bus.reply(req, ReplyRef::Refused(&reason))?);
        }
        if self.out.get(&worker).is_some_and(|o| o.client != client) {
            // The bus gives a worker id to a new connection only once the old one is gone.
            self.lose(
                &worker,
                "its connection is gone (the process died, another took its id)",
            )?;
        }
        if let Some(job_id) = req.heartbeat().map(str::to_owned) {
            return self.renew(req, &worker, &job_id);
        }
        let fault = match req.previous() {
            Some(bytes) => {
                let outcome = decode_payload::<JobOutcome>("job outcome", bytes);
                self.take_outcome(&worker, outcome)?
            }
            None if req.idle() && self.out.contains_key(&worker) => {
                // The same connection asks for work while holding a job and brings no
                // result: it dropped the job (a worker of ours never does).
                let why = format!("worker {worker} asked for new work without returning its job");
                let out = self.out.remove(&worker).expect("checked");
                self.park(out, &why)?;
                Some(Fault::strike(why))
            }
            None => None,
        };
        if let Some(Fault { why, fatal }) = fault {
            let strikes = self.strikes.entry(client.clone()).or_insert(0);
            *strikes = if fatal {
                MAX_REFUSED_RESULTS
            } else {
                *strikes + 1
            };
            if *strikes >= MAX_REFUSED_RESULTS {
                let n = *strikes;
                let reason = if fatal {
                    format!("{why}; this worker is no longer served")
                } else {
                    format!(
                        "this worker's results were refused {n} times (last: {why}); it is no longer served"
                    )
                };
                let local = self.local.contains(&worker);
                self.progress.log(&format!(
                    "worker {worker} {}: no longer served{}",
                    if fatal {
                        "cannot give results this sweep takes".to_string()
                    } else {
                        format!("refused {n} results")
                    },
                    if local {
                        ", stopped and not replaced"
                    } else {
                        ""
                    }
                ));
                if local {
                    self.local.retire(&worker);
                }
                self.banned.insert(client, reason.clone());
                return Ok(self.bus.reply(req, ReplyRef::Refused(&reason))?);
            }
        }
        if draining || !req.idle() {
            return Ok(self.bus.reply(req, ReplyRef::Shutdown)?);
        }
        while let Some(job_id) = self.queue.pop_front() {
            let parked = self.parked.remove(&job_id);
            let Some(job) = self.store.job(&job_id)? else {
                continue;
            };
            let deadline = Instant::now() + self.options.lease;
            let deadline_ms = now_ms() + self.options.lease.as_millis() as i64;
            // A parked job is leased in the store already (see `parked`): the lease moves to
            // this worker, whose heartbeats renew it.
            let leased = if parked {
                self.store.hand_over_lease(&job_id, &worker, deadline_ms)?
            } else {
                self.store.lease(&job_id, &worker, deadline_ms)?
            };
            if !leased {
                continue; // done or failed meanwhile
            }
            let bytes = encode_payload("job", &job)?;
            self.out.insert(
                worker.clone(),
                Out {
                    job_id,
                    job,
                    client,
                    since: Instant::now(),
                    deadline,
                },
            );
            let heartbeat_ms = heartbeat_interval(self.options.lease)
                .as_millis()
                .try_into()
                .unwrap_or(u32::MAX);
            return Ok(self.bus.reply(
                req,
                ReplyRef::Job {
                    job: &bytes,
                    heartbeat_ms,
                },
            )?);
        }
        let reply = if self.out.is_empty() {
            ReplyRef::Shutdown
        } else {
            ReplyRef::Wait
        };
        Ok(self.bus.reply(req, reply)?)
    }

    /// Answers a heartbeat: `worker` is alive and runs `job_id`. If it holds that job (on
    /// this connection), its lease is a full lease from now again, in memory and in the store;
    /// otherwise (its lease ran out, the job is done or given to another) it is told `Lost`,
    /// and a result it sends later is judged like any other (taken while the job is open).
    fn renew(&mut self, req: PendingRequest, worker: &str, job_id: &str) -> Result<()> {
        let holds = self
            .out
            .get(worker)
            .is_some_and(|o| o.job_id == job_id && o.client == req.client());
        let renewed = holds
            && self.store.renew_lease(
                job_id,
                worker,
                now_ms() + self.options.lease.as_millis() as i64,
            )?;
        if renewed {
            let out = self.out.get_mut(worker).expect("checked");
            out.deadline = Instant::now() + self.options.lease;
            return Ok(self.bus.reply(req, ReplyRef::Renewed)?);
        }
        let why = if holds {
            format!("the store does not lease job {} to it", short(job_id))
        } else {
            format!(
                "it does not hold job {} (its lease ran out, or the job is done)",
                short(job_id)
            )
        };
        self.progress
            .log(&format!("heartbeat of worker {worker} not renewed: {why}"));
        Ok(self.bus.reply(req, ReplyRef::Lost(&why))?)
    }

    /// Takes the outcome `worker` sent. Returns why, when the worker is at fault (its result
    /// was refused, or it left the job it held unanswered); `None` when the outcome was
    /// taken, or ignored without blame (a late duplicate, a stale report of a failure).
    fn take_outcome(
        &mut self,
        worker: &str,
        outcome: Result<JobOutcome, PayloadError>,
    ) -> Result<Option<Fault>> {
        let held = self.out.remove(worker);
        let outcome = match outcome {
            Ok(o) => o,
            Err(e) => {
                let why = format!("worker {worker} sent an unreadable result: {e}");
                match held {
                    Some(out) => self.park(out, &why)?,
                    None => self.progress.log(&why),
                }
                return Ok(Some(Fault::strike(why)));
            }
        };
        let job_id = outcome.job_id.clone();
        let (mine, other) = match held {
            Some(out) if out.job_id == job_id => (Some(out), None),
            Some(out) => (None, Some(out)),
            None => (None, None),
        };
        let mut fault = None;
        if let Some(out) = other {
            let why = format!(
                "worker {worker} holds job {} but sent a result for job {}",
                short(&out.job_id),
                short(&job_id)
            );
            self.park(out, &why)?;
            fault = Some(Fault::strike(why));
        }
        let results = match outcome.results {
            Ok(results) => results,
            Err(error) => {
                match mine {
                    // The job's own failure: an attempt.
                    Some(out) => self.requeue(out, &format!("worker {worker}: {error}"))?,
                    None => self.progress.log(&format!(
                        "worker {worker} reported job {} failed ({error}) but does not hold it: ignored",
                        short(&job_id)
                    )),
                }
                return Ok(fault);
            }
        };
        // Which job the result is for, by the store: the sender's, one out with another
        // worker, or one in the queue are taken; one already done or failed is ignored.
        let runs = match &mine {
            Some(out) => out.job.runs.clone(),
            None => {
                let open =
                    self.queue.contains(&job_id) || self.out.values().any(|o| o.job_id == job_id);
                match self.store.job(&job_id)? {
                    None => {
                        let why = format!(
                            "worker {worker} sent a result for job {:?}, which this sweep does not have",
                            job_id
                        );
                        self.progress.log(&why);
                        return Ok(Some(Fault::strike(why)));
                    }
                    Some(_) if !open => {
                        self.progress.log(&format!(
                            "worker {worker} sent a result for job {}, which is done or failed already: ignored",
                            short(&job_id)
                        ));
                        return Ok(fault);
                    }
                    Some(job) => job.runs,
                }
            }
        };
        if outcome.engine_version != lockstep::ENGINE_VERSION
            && runs.iter().any(|r| Engine::of(r) == Engine::Lockstep)
        {
            let why = format!(
                "worker {worker} runs the lockstep engine {}, this sweep's is {}: its results for job {} were refused (a stale indoor-worker binary? build it again)",
                outcome.engine_version,
                lockstep::ENGINE_VERSION,
                short(&job_id)
            );
            match mine {
                Some(out) => self.park(out, &why)?,
                None => self.progress.log(&why),
            }
            // It will never send results this sweep takes: no longer served, at once.
            return Ok(Some(Fault::fatal(why)));
        }
        match self
            .store
            .complete(&job_id, &runs, &results, outcome.seconds)
        {
            Ok(written) => {
                if written {
                    self.progress
                        .job_done(runs.iter().map(episodes).sum(), outcome.seconds);
                }
                if mine.is_none() {
                    if written {
                        self.progress.log(&format!(
                            "job {} done by worker {worker}, which this coordinator did not give it to: taken",
                            short(&job_id)
                        ));
                    }
                    // Out of the queue, or off the worker that holds it (its result will be
                    // a duplicate).
                    self.queue.retain(|j| *j != job_id);
                    self.parked.remove(&job_id);
                    self.out.retain(|_, o| o.job_id != job_id);
                }
                Ok(fault)
            }
            Err(indoor_store::StoreError::BadResult { reason, .. }) => {
                let why =
                    format!("worker {worker} sent a result that does not fit the job: {reason}");
                match mine {
                    Some(out) => self.park(out, &why)?,
                    None => self.progress.log(&why),
                }
                Ok(Some(Fault::strike(why)))
            }
            Err(e) => Err(e.into()),
        }
    }

    /// A job back to the queue for its worker's fault: no attempt is charged (see `parked`).
    fn park(&mut self, out: Out, why: &str) -> Result<()> {
        self.progress.log(&format!(
            "job {} back to the queue, no attempt counted (the worker's fault): {why}",
            short(&out.job_id)
        ));
        self.parked.insert(out.job_id.clone());
        self.queue.push_front(out.job_id);
        self.bus.wake_workers()?;
        Ok(())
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

    /// Gives every lease out a full lease from now when this coordinator has not looked for
    /// longer than a heartbeat interval: it was stopped (`kill -STOP`, `scontrol suspend`),
    /// paused with its VM or starved of CPU. Meanwhile the workers' heartbeats waited unread
    /// on the bus, so a lease running out on this coordinator's clock would charge the workers
    /// an attempt for its own pause (and kill them mid-job). A worker that is really hung is
    /// still seen a lease later. Called every turn of the loop and before leases are checked.
    fn forgive_pause(&mut self) -> Result<()> {
        let now = Instant::now();
        let gap = now - self.last_look;
        self.last_look = now;
        if gap <= heartbeat_interval(self.options.lease) || self.out.is_empty() {
            return Ok(());
        }
        let deadline_ms = now_ms() + self.options.lease.as_millis() as i64;
        for (worker, out) in &mut self.out {
            out.deadline = now + self.options.lease;
            self.store.renew_lease(&out.job_id, worker, deadline_ms)?;
        }
        // Short stalls (a slow disk, a busy machine) are forgiven without a word; a pause
        // that would have ended leases is worth a line.
        if gap > self.options.lease {
            self.progress.log(&format!(
                "this coordinator was paused for {:.1} s (stopped, suspended or starved of CPU): the {} leases out run a full lease from now, no worker is blamed",
                gap.as_secs_f64(),
                self.out.len()
            ));
        }
        Ok(())
    }

    /// Child exits, vanished nodes and expired leases.
    fn check_workers(&mut self) -> Result<()> {
        self.forgive_pause()?;
        for (id, status) in self.local.reap()? {
            if self.out.contains_key(&id) {
                self.lose(&id, &format!("the process exited ({status}) holding a job"))?;
            }
            let work_left = !self.queue.is_empty() || !self.out.is_empty();
            if self.local.is_retired(&id) {
                // Stopped for its refused results: a replacement would run the same binary.
                continue;
            }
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
                    "no result within the lease of {} s, and no heartbeat renewed it (hung?)",
                    self.options.lease.as_secs_f64()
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
            match self.bus.recv(Duration::from_millis(50))? {
                Some(Incoming::Request(req)) if req.heartbeat().is_some() => {
                    // Every job is done, failed or abandoned by now: nothing is held.
                    self.bus.reply(
                        req,
                        ReplyRef::Lost("the sweep is ending: no job is leased any more"),
                    )?;
                }
                Some(Incoming::Request(req)) => {
                    let worker = req.worker_id().to_string();
                    if let Some(bytes) = req.previous()
                        && !self.banned.contains_key(&req.client())
                    {
                        self.take_outcome(&worker, decode_payload("job outcome", bytes))?;
                    }
                    self.bus.reply(req, ReplyRef::Shutdown)?;
                    told.insert(worker);
                }
                Some(Incoming::Rejected(r)) => {
                    self.log_refusal(&r.client.clone(), || r.to_string())
                }
                None => {}
            }
            self.bus.wake_workers()?;
        }
        self.log_refusal_total();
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

fn episodes(r: &indoor_core::run::RunSpec) -> u64 {
    let p = r.protocol;
    (p.blocks * (p.train_episodes_per_block + p.test_episodes * r.targets.len())) as u64
}

fn short(job_id: &str) -> &str {
    &job_id[..job_id.len().min(10)]
}
