//! The worker's end of the bus: a client of the sweep's iceoryx2 request-response service that
//! pulls work. Each request says whether the worker is idle and carries the previous job's
//! result; the reply is the next job, `Wait`, `Shutdown` or `Refused`. While a job runs, the
//! worker sends heartbeats at the interval the job came with ([`WorkerBus::keep_alive`]), so
//! that the coordinator renews the job's lease instead of presuming the worker hung.
//!
//! The service layout is the coordinator's ([`crate::server`]); this side only opens what the
//! coordinator created, requiring the settings of [`crate::service`]. All names come from
//! [`crate::names`].

use std::cell::{Cell, RefCell};
use std::fmt;
use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;

use crate::frame::{
    EncodeError, FrameHeader, HeartbeatRef, MessageKind, PROTOCOL_VERSION, ProtocolError, Reply,
    RequestRef, decode_reply,
};
use crate::names::{
    COORDINATOR_NODE_NAME, REQUEST_EVENT, WAKE_EVENT, replies_event_name, requests_event_name,
    validate_id, worker_node_name,
};
use crate::service::{
    BusError, EventFactory, Ipc, JobsFactory, SIGNAL_POLL, Signals, create_node, ipc, jobs_service,
    open_event, sweep_config,
};

type JobsClient = Client<Ipc, [u8], FrameHeader, [u8], FrameHeader>;

/// Connection settings.
#[derive(Debug, Clone)]
pub struct WorkerOptions {
    /// How long [`WorkerBus::connect`] waits for the coordinator to create the sweep's services.
    pub connect_timeout: Duration,
    /// Initial size of a request (result) slice in bytes; larger results make iceoryx2
    /// reallocate (power-of-two strategy).
    pub initial_max_result_len: usize,
    /// How often a worker waiting for a reply checks that the coordinator is still alive.
    pub liveness_check: Duration,
    /// Tests only: the protocol version written into request headers.
    #[doc(hidden)]
    pub wire_version: u32,
}

impl Default for WorkerOptions {
    fn default() -> Self {
        WorkerOptions {
            connect_timeout: Duration::from_secs(30),
            initial_max_result_len: 1 << 20,
            liveness_check: Duration::from_secs(1),
            wire_version: PROTOCOL_VERSION,
        }
    }
}

/// What the coordinator answered, with the job (if any) copied out of shared memory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Answer {
    /// Run this job.
    Job(Vec<u8>),
    /// Nothing to do now; call [`WorkerBus::wait_for_work`] and ask again.
    Wait,
    /// Stop.
    Shutdown,
}

/// The worker's end of the bus. Single-threaded.
pub struct WorkerBus {
    sweep_id: String,
    worker_id: String,
    config: Config,
    options: WorkerOptions,
    // Field order is drop order: ports before their services, services before the node.
    client: JobsClient,
    requests: Notifier<Ipc>,
    replies: Listener<Ipc>,
    _jobs: JobsFactory,
    _requests_event: EventFactory,
    _replies_event: EventFactory,
    node: Node<Ipc>,
    signals: Signals,
    /// The heartbeats of the job in hand (see [`WorkerBus::keep_alive`]).
    beat: Beat,
}

/// Heartbeat state of the job in hand. `Cell`s: [`WorkerBus::keep_alive`] is called from the
/// job's `should_stop` closure, which holds only a shared reference.
#[derive(Debug, Default)]
struct Beat {
    /// The interval the job came with; `None`: send none (no job, the coordinator asked for
    /// none, or it answered that the worker lost the job).
    every: Cell<Option<Duration>>,
    /// When the last heartbeat was sent (or the job received).
    last: Cell<Option<Instant>>,
    /// Why a heartbeat failed (the coordinator is gone or refused it): `run` returns it once
    /// the job gave up.
    failed: RefCell<Option<BusError>>,
}

/// What the coordinator answered a heartbeat.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BeatAnswer {
    /// The job's lease is renewed.
    Renewed,
    /// This worker does not hold the job any more; the reason says why.
    Lost(String),
}

impl fmt::Debug for WorkerBus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("WorkerBus")
            .field("sweep_id", &self.sweep_id)
            .field("worker_id", &self.worker_id)
            .finish_non_exhaustive()
    }
}

impl WorkerBus {
    /// Creates the node `indoor-worker-<worker_id>` in the sweep's namespace and connects to the
    /// coordinator's services, waiting up to `options.connect_timeout` for them to appear.
    pub fn connect(
        sweep_id: &str,
        worker_id: &str,
        options: &WorkerOptions,
    ) -> Result<Self, BusError> {
        validate_id("worker id", worker_id)?;
        let config = sweep_config(sweep_id)?;
        let node = create_node(&config, &worker_node_name(worker_id))?;
        let started = Instant::now();
        let signals = Signals::default();
        let jobs = loop {
            match jobs_service(&node, sweep_id)?.open() {
                Ok(jobs) => break jobs,
                Err(
                    RequestResponseOpenError::DoesNotExist
                    | RequestResponseOpenError::IsMarkedForDestruction
                    | RequestResponseOpenError::HangsInCreation,
                ) if started.elapsed() < options.connect_timeout => {
                    if signals.wait(&node, Duration::from_millis(20)) {
                        return Err(BusError::Interrupted);
                    }
                }
                Err(
                    RequestResponseOpenError::DoesNotExist
                    | RequestResponseOpenError::IsMarkedForDestruction
                    | RequestResponseOpenError::HangsInCreation,
                ) => {
                    return Err(BusError::NoCoordinator {
                        sweep_id: sweep_id.to_owned(),
                        waited: started.elapsed(),
                    });
                }
                Err(e) => return Err(ipc("opening the jobs service")(e)),
            }
        };
        // The coordinator creates both event services before the jobs service.
        let requests_event = open_event(&node, &requests_event_name(sweep_id))?;
        let replies_event = open_event(&node, &replies_event_name(sweep_id))?;
        let client = jobs
            .client_builder()
            .initial_max_slice_len(options.initial_max_result_len.max(64))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .create()
            .map_err(ipc("creating the client"))?;
        let requests = requests_event
            .notifier_builder()
            .default_event_id(EventId::new(REQUEST_EVENT))
            .create()
            .map_err(ipc("creating the requests notifier"))?;
        let replies = replies_event
            .listener_builder()
            .create()
            .map_err(ipc("creating the replies listener"))?;
        Ok(WorkerBus {
            sweep_id: sweep_id.to_owned(),
            worker_id: worker_id.to_owned(),
            config,
            options: options.clone(),
            client,
            requests,
            replies,
            _jobs: jobs,
            _requests_event: requests_event,
            _replies_event: replies_event,
            node,
            signals,
            beat: Beat::default(),
        })
    }

    /// This worker's id.
    pub fn worker_id(&self) -> &str {
        &self.worker_id
    }

    /// The sweep id.
    pub fn sweep_id(&self) -> &str {
        &self.sweep_id
    }

    /// Number of SIGINT/SIGTERM received so far (iceoryx2 catches them; each is counted once).
    /// A job that runs long should call this now and then and stop early when it grows.
    pub fn termination_signals(&self) -> u32 {
        self.poll_signal();
        self.signals.count()
    }

    fn poll_signal(&self) -> bool {
        self.signals.poll(&self.node)
    }

    /// Is the coordinator's node alive? (Absent or dead both count as gone.)
    pub fn coordinator_alive(&self) -> Result<bool, BusError> {
        let mut alive = false;
        Node::<Ipc>::list(&self.config, |state| {
            if let NodeState::Alive(view) = &state
                && let Some(details) = view.details()
                && details.name().as_str() == COORDINATOR_NODE_NAME
            {
                alive = true;
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        })
        .map_err(ipc("listing the sweep's nodes"))?;
        Ok(alive)
    }

    /// Sends one request (idle flag and the previous job's result) and waits for the answer.
    ///
    /// Keeps waiting through the first termination signal (the coordinator decides what happens
    /// next; send `idle = false` afterwards); returns [`BusError::Interrupted`] on a second one.
    /// Returns [`BusError::CoordinatorGone`] when the coordinator's node dies or it drops the
    /// request unanswered, and [`BusError::Refused`] when it refused the request. A job's
    /// heartbeat interval is kept for [`keep_alive`](Self::keep_alive).
    pub fn exchange(&self, idle: bool, previous: Option<&[u8]>) -> Result<Answer, BusError> {
        let request = RequestRef {
            worker_id: &self.worker_id,
            idle,
            previous,
        };
        self.beat.every.set(None);
        match self.send_and_wait(request.encoded_len(), |out| request.encode_into(out))? {
            Reply::Job { job, heartbeat_ms } => {
                self.beat
                    .every
                    .set((heartbeat_ms > 0).then(|| Duration::from_millis(heartbeat_ms.into())));
                self.beat.last.set(Some(Instant::now()));
                Ok(Answer::Job(job))
            }
            Reply::Wait => Ok(Answer::Wait),
            Reply::Shutdown => Ok(Answer::Shutdown),
            Reply::Refused(reason) => Err(self.refused(reason)),
            Reply::Renewed => Err(unexpected("a reply to a request", MessageKind::Renewed)),
            Reply::Lost(_) => Err(unexpected("a reply to a request", MessageKind::Lost)),
        }
    }

    /// Sends a heartbeat for `job_id` now and waits for the answer (the coordinator answers
    /// at once). Errors as [`exchange`](Self::exchange).
    pub fn heartbeat(&self, job_id: &str) -> Result<BeatAnswer, BusError> {
        let beat = HeartbeatRef {
            worker_id: &self.worker_id,
            job_id,
        };
        match self.send_and_wait(beat.encoded_len(), |out| beat.encode_into(out))? {
            Reply::Renewed => Ok(BeatAnswer::Renewed),
            Reply::Lost(reason) => Ok(BeatAnswer::Lost(reason)),
            Reply::Refused(reason) => Err(self.refused(reason)),
            other => Err(unexpected(
                "a reply to a heartbeat (Renewed, Lost or Refused)",
                other.as_ref().kind(),
            )),
        }
    }

    /// Called while the job `job_id` runs, as often as the job can (its `should_stop` check):
    /// sends a heartbeat when the job's interval has passed since the last one, so that the
    /// coordinator renews the lease. Returns `false` when the heartbeat failed (the
    /// coordinator is gone, or refused it): the job should stop, and [`run`](Self::run)
    /// returns that error. When the coordinator answers that the worker lost the job, the
    /// worker stops beating and goes on: the coordinator takes the result anyway while the
    /// job is open, and the job is done soonest by finishing it.
    pub fn keep_alive(&self, job_id: &str) -> bool {
        let (Some(every), Some(last)) = (self.beat.every.get(), self.beat.last.get()) else {
            return self.beat.failed.borrow().is_none();
        };
        if last.elapsed() < every {
            return true;
        }
        self.beat.last.set(Some(Instant::now()));
        match self.heartbeat(job_id) {
            Ok(BeatAnswer::Renewed) => true,
            Ok(BeatAnswer::Lost(reason)) => {
                eprintln!(
                    "indoor-worker {}: the coordinator says this worker lost job {job_id} ({reason}); finishing it anyway",
                    self.worker_id
                );
                self.beat.every.set(None);
                true
            }
            Err(e) => {
                self.beat.every.set(None);
                *self.beat.failed.borrow_mut() = Some(e);
                false
            }
        }
    }

    fn refused(&self, reason: String) -> BusError {
        BusError::Refused {
            version: self.options.wire_version,
            reason,
        }
    }

    /// Sends one message (`len` payload bytes written by `encode`) and waits for the reply.
    fn send_and_wait(
        &self,
        len: usize,
        encode: impl Fn(&mut [u8]) -> Result<FrameHeader, EncodeError>,
    ) -> Result<Reply, BusError> {
        let signals_before = self.signals.count();
        let started = Instant::now();
        let pending = loop {
            let mut sample = self
                .client
                .loan_slice(len)
                .map_err(ipc("loaning a request"))?;
            let mut header = encode(sample.payload_mut())?;
            header.version = self.options.wire_version;
            *sample.user_header_mut() = header;
            let pending = sample.send().map_err(ipc("sending a request"))?;
            if pending.number_of_server_connections() > 0 {
                break pending;
            }
            // The service exists but no server is connected (yet, or any more).
            drop(pending);
            if started.elapsed() > self.options.connect_timeout {
                return Err(BusError::CoordinatorGone {
                    sweep_id: self.sweep_id.clone(),
                    detail: "no server is connected to the jobs service",
                });
            }
            self.signals.wait(&self.node, Duration::from_millis(20));
            if self.signals.count() >= signals_before + 2 {
                return Err(BusError::Interrupted);
            }
        };
        self.requests
            .notify()
            .map_err(ipc("notifying the coordinator"))?;

        let mut next_liveness_check = Instant::now() + self.options.liveness_check;
        loop {
            if let Some(response) = pending.receive().map_err(ipc("receiving the reply"))? {
                return Ok(decode_reply(response.user_header(), response.payload())?.to_owned());
            }
            if !pending.is_connected() {
                // Either the reply raced in just now, or the server dropped our request.
                if let Some(response) = pending.receive().map_err(ipc("receiving the reply"))? {
                    return Ok(decode_reply(response.user_header(), response.payload())?.to_owned());
                }
                return Err(BusError::CoordinatorGone {
                    sweep_id: self.sweep_id.clone(),
                    detail: "it dropped our request without answering",
                });
            }
            if Instant::now() >= next_liveness_check {
                if !self.coordinator_alive()? {
                    return Err(BusError::CoordinatorGone {
                        sweep_id: self.sweep_id.clone(),
                        detail: "its node is dead or absent",
                    });
                }
                next_liveness_check = Instant::now() + self.options.liveness_check;
            }
            // Any replies event (ours or another worker's) makes us look again.
            let _ = self.replies.timed_wait(|_| {}, SIGNAL_POLL);
            self.poll_signal();
            if self.signals.count() >= signals_before + 2 {
                return Err(BusError::Interrupted);
            }
        }
    }

    /// After [`Answer::Wait`]: sleeps up to `timeout`, returning early when the coordinator calls
    /// `wake_workers` or a termination signal arrives. Replies to other workers do not end the
    /// sleep (that would make idle workers poll each other awake).
    pub fn wait_for_work(&self, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        loop {
            let now = Instant::now();
            if now >= deadline {
                return;
            }
            let mut woken = false;
            let _ = self.replies.timed_wait(
                |activation| woken |= activation.id == EventId::new(WAKE_EVENT),
                (deadline - now).min(SIGNAL_POLL),
            );
            if woken || self.poll_signal() {
                return;
            }
        }
    }

    /// The worker's pull loop: asks for work, runs `run_job` on each job and returns its result
    /// with the next request, until the coordinator answers `Shutdown`. After a first termination
    /// signal the job in hand finishes and is delivered with `idle = false` (the coordinator then
    /// answers `Shutdown`); `run_job` returns `None` when a second signal made it abandon the job
    /// (the coordinator requeues it), which ends the loop with [`BusError::Interrupted`].
    pub fn run<F>(&self, wait_timeout: Duration, mut run_job: F) -> Result<RunStats, BusError>
    where
        F: FnMut(&[u8], &WorkerBus) -> Option<Vec<u8>>,
    {
        let mut stats = RunStats::default();
        let mut previous: Option<Vec<u8>> = None;
        loop {
            let idle = self.termination_signals() == 0;
            match self.exchange(idle, previous.as_deref())? {
                Answer::Job(job) => {
                    previous = match run_job(&job, self) {
                        Some(outcome) => Some(outcome),
                        // A failed heartbeat (see `keep_alive`) or a second signal.
                        None => {
                            return Err(self.beat.failed.take().unwrap_or(BusError::Interrupted));
                        }
                    };
                    stats.jobs += 1;
                }
                Answer::Wait => {
                    previous = None;
                    stats.waits += 1;
                    self.wait_for_work(wait_timeout);
                }
                Answer::Shutdown => return Ok(stats),
            }
        }
    }
}

/// A reply of a kind that does not answer what was sent.
fn unexpected(expected: &'static str, found: MessageKind) -> BusError {
    BusError::Protocol(ProtocolError::UnexpectedKind { expected, found })
}

/// Counters of [`WorkerBus::run`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunStats {
    /// Jobs run.
    pub jobs: u64,
    /// `Wait` answers received.
    pub waits: u64,
}
