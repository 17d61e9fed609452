//! The coordinator's end of the bus: the single server of the sweep's iceoryx2
//! request-response service.
//!
//! Topology (all names are functions of the sweep id, see [`crate::names`]):
//!
//! * request-response service `indoor/<sweep>/jobs`: request and response payloads are `[u8]`
//!   slices, both user headers are [`FrameHeader`]. `max_servers(1)`: a request is delivered to
//!   every server, so exactly one server is what makes it a queue, and the limit doubles as a
//!   one-coordinator lock. Safe overflow is off for requests and responses (on, iceoryx2 silently
//!   drops the oldest data). Fire-and-forget is on, so a result sent by a worker that dies before
//!   the reply is still received.
//! * event service `indoor/<sweep>/jobs/requests`: workers notify after sending a request; the
//!   coordinator's [`CoordinatorBus::recv`] sleeps on it.
//! * event service `indoor/<sweep>/jobs/replies`: the coordinator notifies after every reply
//!   ([`REPLY_EVENT`]) and from [`CoordinatorBus::wake_workers`] ([`WAKE_EVENT`]).
//!
//! Every iceoryx2 file of the sweep carries the prefix [`shm_prefix`], so a sweep is its own
//! iceoryx2 namespace: `Node::list` under the sweep's [`Config`] sees only the sweep's nodes
//! (`indoor-coordinator` and `indoor-worker-<id>`), and two sweeps never meet.
//!
//! iceoryx2 installs SIGINT/SIGTERM handlers in every process that creates a node. A signal is
//! reported once (reading it consumes it); the bus counts them, see
//! [`CoordinatorBus::termination_signals`].

use std::cell::{Cell, RefCell};
use std::collections::{BTreeSet, HashMap};
use std::fmt;
use std::time::{Duration, Instant};

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::identifiers::UniqueClientId;
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::server::ServerCreateError;

use crate::cleanup::{NodeLiveness, list_nodes, purge_sweep_files};
use crate::frame::{FrameHeader, ProtocolError, ReplyRef, ToCoordinator, decode_to_coordinator};
use crate::names::{
    COORDINATOR_NODE_NAME, REPLY_EVENT, WAKE_EVENT, replies_event_name, requests_event_name,
    worker_id_of_node,
};
use crate::service::{
    BusError, EventFactory, Ipc, JobsFactory, SIGNAL_POLL, Signals, create_node, ipc, jobs_service,
    sweep_config,
};

type JobsServer = Server<Ipc, [u8], FrameHeader, [u8], FrameHeader>;
type JobsActiveRequest = ActiveRequest<Ipc, [u8], FrameHeader, [u8], FrameHeader>;

/// Sizing of the sweep's services.
#[derive(Debug, Clone)]
pub struct BusOptions {
    /// Most workers (clients) that may be connected at once. A few more client slots are added
    /// for tools and tests.
    pub max_workers: usize,
    /// Initial size of a reply (job) slice in bytes; larger jobs make iceoryx2 reallocate
    /// (power-of-two strategy).
    pub initial_max_job_len: usize,
}

impl Default for BusOptions {
    fn default() -> Self {
        BusOptions {
            max_workers: 64,
            initial_max_job_len: 64 * 1024,
        }
    }
}

/// Client slots beyond `max_workers` (inspection tools, tests).
const SPARE_CLIENTS: usize = 4;

/// A request or heartbeat that passed every protocol check. Holding it keeps the worker
/// waiting (a long poll): answer it with [`CoordinatorBus::reply`], now or later (a heartbeat:
/// at once, with [`ReplyRef::Renewed`], [`ReplyRef::Lost`] or [`ReplyRef::Refused`]; the
/// worker's job waits for the answer).
pub struct PendingRequest {
    active: JobsActiveRequest,
    worker_id: String,
    idle: bool,
    previous_start: Option<usize>,
    heartbeat: Option<String>,
    received_at: Instant,
}

impl PendingRequest {
    /// The asking worker.
    pub fn worker_id(&self) -> &str {
        &self.worker_id
    }

    /// `true`: the worker wants a job. `false`: it delivers `previous` and leaves (answer
    /// [`ReplyRef::Shutdown`]), or this is a heartbeat.
    pub fn idle(&self) -> bool {
        self.idle
    }

    /// `Some(job id)` when this is a heartbeat: the worker is alive and runs that job.
    pub fn heartbeat(&self) -> Option<&str> {
        self.heartbeat.as_deref()
    }

    /// The previous job's result, read in place from shared memory (valid until the reply).
    pub fn previous(&self) -> Option<&[u8]> {
        self.previous_start
            .map(|start| &self.active.payload()[start..])
    }

    /// When the request was received.
    pub fn received_at(&self) -> Instant {
        self.received_at
    }

    /// `false` once the worker stopped waiting for the answer (it dropped the request or died and
    /// was cleaned up).
    pub fn is_connected(&self) -> bool {
        self.active.is_connected()
    }

    /// The iceoryx2 id of the sending client port.
    pub fn client(&self) -> String {
        self.active.origin().to_string()
    }
}

impl fmt::Debug for PendingRequest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PendingRequest")
            .field("worker_id", &self.worker_id)
            .field("idle", &self.idle)
            .field("heartbeat", &self.heartbeat)
            .field("previous_len", &self.previous().map(<[u8]>::len))
            .finish()
    }
}

/// Why the bus refused a request.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// The frame failed a protocol check.
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
    /// Another live connection of the sweep already uses this worker id. A worker id is one
    /// connection (one iceoryx2 client port): with two, neither the leases nor the results
    /// could be told apart.
    #[error(
        "worker id {worker_id:?} is in use by another live worker of this sweep{}; give each worker its own --worker-id",
        pid.map(|p| format!(" (pid {p})")).unwrap_or_default()
    )]
    DuplicateWorkerId {
        /// The id asked for.
        worker_id: String,
        /// The process that holds it, when known.
        pid: Option<i32>,
    },
}

/// A request the bus refused (a protocol check failed, or its worker id belongs to another
/// live connection). The bus answered the client with [`ReplyRef::Refused`] carrying the
/// reason; it does not log: the caller does, rate-limited (a flood of bad frames must not
/// become a flood of lines).
#[derive(Debug, Clone)]
pub struct Rejection {
    /// The iceoryx2 id of the sending client port.
    pub client: String,
    /// What was wrong.
    pub reason: Refusal,
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "refused a request from client {}: {}",
            self.client, self.reason
        )
    }
}

/// What [`CoordinatorBus::recv`] returns.
#[derive(Debug)]
pub enum Incoming {
    /// A valid request, to be answered.
    Request(PendingRequest),
    /// An invalid one, already refused.
    Rejected(Rejection),
}

/// A worker node of the sweep.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WorkerNode {
    /// The worker id (from the node name `indoor-worker-<id>`).
    pub worker_id: String,
    /// The node name.
    pub node_name: String,
    /// The worker's process id.
    pub pid: i32,
    /// Alive or dead.
    pub liveness: NodeLiveness,
}

/// Result of [`CoordinatorBus::cleanup_dead_nodes`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub cleaned: u64,
    /// Dead nodes that could not be cleaned (permissions, or another process is cleaning them).
    pub failed: u64,
}

/// The coordinator's end of the bus. Single-threaded (iceoryx2 `ipc` ports are not `Send`).
pub struct CoordinatorBus {
    sweep_id: String,
    config: Config,
    // Field order is drop order: ports before their services, services before the node.
    server: JobsServer,
    requests: Listener<Ipc>,
    replies: Notifier<Ipc>,
    _jobs: JobsFactory,
    _requests_event: EventFactory,
    _replies_event: EventFactory,
    node: Node<Ipc>,
    signals: Signals,
    rejected: Cell<u64>,
    /// Which client port (connection) each worker id belongs to: the first to use an id owns
    /// it until its port disconnects or its process dies.
    owners: RefCell<HashMap<String, UniqueClientId>>,
}

impl fmt::Debug for CoordinatorBus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("CoordinatorBus")
            .field("sweep_id", &self.sweep_id)
            .finish_non_exhaustive()
    }
}

impl CoordinatorBus {
    /// Becomes the coordinator of `sweep_id`: creates the node `indoor-coordinator`, removes the
    /// stale resources of dead nodes of the sweep, opens (or creates) the services and creates the
    /// single server. Fails with [`BusError::CoordinatorAlreadyRunning`] when another live
    /// coordinator serves the sweep.
    pub fn open(sweep_id: &str, options: &BusOptions) -> Result<Self, BusError> {
        let config = sweep_config(sweep_id)?;
        let node = create_node(&config, COORDINATOR_NODE_NAME)?;

        // A coordinator killed earlier leaves its server port behind; with max_servers(1) that
        // stale port would lock us out until its node is cleaned up.
        node.try_cleanup_dead_nodes();

        let other = |config: &Config| -> Result<Option<i32>, BusError> {
            let mut found = None;
            Node::<Ipc>::list(config, |state| {
                if let NodeState::Alive(view) = &state
                    && view.id() != node.id()
                    && let Some(details) = view.details()
                    && details.name().as_str() == COORDINATOR_NODE_NAME
                {
                    found = Some(details.process_id().value());
                    return CallbackProgression::Stop;
                }
                CallbackProgression::Continue
            })
            .map_err(ipc("listing the sweep's nodes"))?;
            Ok(found)
        };
        if let Some(pid) = other(&config)? {
            return Err(BusError::CoordinatorAlreadyRunning {
                sweep_id: sweep_id.to_owned(),
                pid: Some(pid),
            });
        }

        let max_clients = options.max_workers.max(1) + SPARE_CLIENTS;
        let max_nodes = max_clients + 2;
        let event = |name: String| {
            let name = ServiceName::new(&name).map_err(ipc("naming an event service"))?;
            node.service_builder(&name)
                .event()
                .max_notifiers(max_clients + 1)
                .max_listeners(max_clients + 1)
                .max_nodes(max_nodes)
                .open_or_create()
                .map_err(ipc("opening an event service"))
        };
        let requests_event = event(requests_event_name(sweep_id))?;
        let replies_event = event(replies_event_name(sweep_id))?;

        // Fire-and-forget: a result sent by a worker that dies before the reply still arrives.
        let jobs = jobs_service(&node, sweep_id)?
            .enable_fire_and_forget_requests(true)
            .max_servers(1)
            .max_clients(max_clients)
            .max_nodes(max_nodes)
            // A worker has one request in flight at a time. These four numbers multiply into
            // the number of chunks of every data segment (the server's: clients × 2 × 3), and a
            // segment grown for a large message grows every chunk: keep them at 1.
            .max_active_requests_per_client(1)
            .max_loaned_requests(1)
            .max_response_buffer_size(1)
            .max_borrowed_responses_per_pending_response(1)
            .open_or_create()
            .map_err(ipc("opening the jobs service"))?;

        let server = match jobs
            .server_builder()
            .initial_max_slice_len(options.initial_max_job_len.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .max_loaned_responses_per_request(1)
            .create()
        {
            Ok(server) => server,
            Err(ServerCreateError::ExceedsMaxSupportedServers) => {
                return Err(BusError::CoordinatorAlreadyRunning {
                    sweep_id: sweep_id.to_owned(),
                    pid: other(&config)?,
                });
            }
            Err(e) => return Err(ipc("creating the server")(e)),
        };
        let requests = requests_event
            .listener_builder()
            .create()
            .map_err(ipc("creating the requests listener"))?;
        let replies = replies_event
            .notifier_builder()
            .default_event_id(EventId::new(REPLY_EVENT))
            .create()
            .map_err(ipc("creating the replies notifier"))?;

        Ok(CoordinatorBus {
            sweep_id: sweep_id.to_owned(),
            config,
            server,
            requests,
            replies,
            _jobs: jobs,
            _requests_event: requests_event,
            _replies_event: replies_event,
            node,
            signals: Signals::default(),
            rejected: Cell::new(0),
            owners: RefCell::new(HashMap::new()),
        })
    }

    /// Ends the coordinator's part: drops the server, the services and the node, then, if no
    /// other node of the sweep remains (alive or dead), removes the sweep's last iceoryx2 file (a
    /// persistent per-namespace segment that iceoryx2 never deletes). Returns the number of files
    /// removed. Dropping the bus without `close` is fine too; it only leaves that small file.
    pub fn close(self) -> Result<usize, BusError> {
        let config = self.config.clone();
        let sweep_id = self.sweep_id.clone();
        drop(self);
        if list_nodes(&config)?.is_empty() {
            purge_sweep_files(&sweep_id)
        } else {
            Ok(0)
        }
    }

    /// The sweep id.
    pub fn sweep_id(&self) -> &str {
        &self.sweep_id
    }

    /// The sweep's iceoryx2 config (its file prefix).
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Waits up to `timeout` for the next request. Returns `Ok(None)` on timeout and as soon as a
    /// termination signal arrives (see [`termination_signals`](Self::termination_signals)).
    /// Invalid requests, and requests under a worker id that another live connection holds,
    /// are refused and returned as [`Incoming::Rejected`] (not logged: the caller decides).
    pub fn recv(&self, timeout: Duration) -> Result<Option<Incoming>, BusError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(active) = self.server.receive().map_err(ipc("receiving a request"))? {
                return self.accept(active).map(Some);
            }
            if self.poll_signal() {
                return Ok(None);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            let slice = (deadline - now).min(SIGNAL_POLL);
            match self.requests.timed_wait(|_| {}, slice) {
                Ok(_) => {}
                Err(_) if self.poll_signal() => return Ok(None),
                // A signal that is not a termination request interrupted the wait: SIGCONT
                // after a stop (Ctrl-Z and `fg`, Slurm's suspend and resume). Wait on.
                Err(ListenerWaitError::InterruptSignal) => {}
                Err(e) => return Err(ipc("waiting for requests")(e)),
            }
        }
    }

    /// Like [`recv`](Self::recv) without waiting.
    pub fn try_recv(&self) -> Result<Option<Incoming>, BusError> {
        self.recv(Duration::ZERO)
    }

    fn accept(&self, active: JobsActiveRequest) -> Result<Incoming, BusError> {
        let decoded = decode_to_coordinator(active.user_header(), active.payload())
            .map_err(Refusal::from)
            .and_then(|message| {
                let worker_id = match message {
                    ToCoordinator::Request(r) => r.worker_id,
                    ToCoordinator::Heartbeat(h) => h.worker_id,
                };
                self.claim(worker_id, active.origin())?;
                Ok(match message {
                    ToCoordinator::Request(r) => (
                        r.worker_id.to_owned(),
                        r.idle,
                        r.previous.map(|p| active.payload().len() - p.len()),
                        None,
                    ),
                    ToCoordinator::Heartbeat(h) => (
                        h.worker_id.to_owned(),
                        false,
                        None,
                        Some(h.job_id.to_owned()),
                    ),
                })
            });
        match decoded {
            Ok((worker_id, idle, previous_start, heartbeat)) => {
                Ok(Incoming::Request(PendingRequest {
                    active,
                    worker_id,
                    idle,
                    previous_start,
                    heartbeat,
                    received_at: Instant::now(),
                }))
            }
            Err(reason) => {
                let rejection = Rejection {
                    client: active.origin().to_string(),
                    reason,
                };
                self.rejected.set(self.rejected.get() + 1);
                let text = rejection.reason.to_string();
                // The client may be gone or not speak our protocol; the refusal is best effort.
                if send_reply(&active, ReplyRef::Refused(&text)).is_ok() {
                    let _ = self.replies.notify();
                }
                Ok(Incoming::Rejected(rejection))
            }
        }
    }

    /// Gives `worker_id` to the connection `client`, unless another connection that is still
    /// alive holds it. A holder whose port is gone (disconnected, or cleaned up after its
    /// process died) or whose process is dead gives the id up: a worker restarted under its
    /// old name is served.
    fn claim(&self, worker_id: &str, client: UniqueClientId) -> Result<(), Refusal> {
        let holder = self.owners.borrow().get(worker_id).copied();
        match holder {
            Some(holder) if holder == client => return Ok(()),
            Some(holder) => {
                if let Some(pid) = self.live_client(holder) {
                    return Err(Refusal::DuplicateWorkerId {
                        worker_id: worker_id.to_owned(),
                        pid,
                    });
                }
            }
            None => {}
        }
        self.owners
            .borrow_mut()
            .insert(worker_id.to_owned(), client);
        Ok(())
    }

    /// `Some(pid)` when the client port is still connected to the jobs service and its node's
    /// process is alive (`Some(None)`: alive, pid unreadable); `None` when it is gone. When the
    /// nodes cannot be listed, the holder counts as alive: refusing a newcomer is the safe
    /// error, serving two workers under one id is not.
    fn live_client(&self, client: UniqueClientId) -> Option<Option<i32>> {
        let mut node = None;
        self._jobs.dynamic_config().list_clients(|details| {
            if details.client_id == client {
                node = Some(details.node_id);
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        let node = node?;
        let mut found: Option<Option<i32>> = None;
        let listed = Node::<Ipc>::list(&self.config, |state| {
            if let NodeState::Alive(view) = &state
                && *view.id() == node
            {
                found = Some(view.details().as_ref().map(|d| d.process_id().value()));
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        });
        match listed {
            Ok(()) => found,
            Err(_) => Some(None),
        }
    }

    /// Answers a request and wakes the workers' reply listeners.
    pub fn reply(&self, request: PendingRequest, reply: ReplyRef<'_>) -> Result<(), BusError> {
        send_reply(&request.active, reply)?;
        drop(request);
        self.replies.notify().map_err(ipc("notifying a reply"))?;
        Ok(())
    }

    /// Wakes every worker that sleeps after a [`ReplyRef::Wait`], so it asks again now.
    pub fn wake_workers(&self) -> Result<(), BusError> {
        self.replies
            .notify_with_custom_event_id(EventId::new(WAKE_EVENT))
            .map_err(ipc("waking the workers"))?;
        Ok(())
    }

    /// Number of invalid requests refused so far.
    pub fn rejected_count(&self) -> u64 {
        self.rejected.get()
    }

    /// Number of SIGINT/SIGTERM received so far (iceoryx2 catches them; each is counted once).
    pub fn termination_signals(&self) -> u32 {
        self.poll_signal();
        self.signals.count()
    }

    fn poll_signal(&self) -> bool {
        self.signals.poll(&self.node)
    }

    /// Every worker node of the sweep that `Node::list` reports, alive or dead. A worker whose
    /// node is absent is dead (its node may already have been cleaned up by another process).
    pub fn worker_nodes(&self) -> Result<Vec<WorkerNode>, BusError> {
        Ok(list_nodes(&self.config)?
            .into_iter()
            .filter_map(|n| {
                Some(WorkerNode {
                    worker_id: worker_id_of_node(&n.name)?.to_owned(),
                    node_name: n.name,
                    pid: n.pid,
                    liveness: n.liveness,
                })
            })
            .collect())
    }

    /// Ids of the workers whose process is alive. Anything not in the set is dead.
    pub fn live_workers(&self) -> Result<BTreeSet<String>, BusError> {
        Ok(self
            .worker_nodes()?
            .into_iter()
            .filter(|w| w.liveness == NodeLiveness::Alive)
            .map(|w| w.worker_id)
            .collect())
    }

    /// Removes the stale resources (node files, ports in the services) of dead processes of the
    /// sweep. Safe to call at any time; nodes another process is already cleaning are skipped.
    pub fn cleanup_dead_nodes(&self) -> CleanupReport {
        let state = self.node.try_cleanup_dead_nodes();
        CleanupReport {
            cleaned: state.cleanups,
            failed: state.failed_cleanups,
        }
    }
}

fn send_reply(active: &JobsActiveRequest, reply: ReplyRef<'_>) -> Result<(), BusError> {
    let mut response = active
        .loan_slice(reply.encoded_len())
        .map_err(ipc("loaning a reply"))?;
    *response.user_header_mut() = reply.encode_into(response.payload_mut())?;
    response.send().map_err(ipc("sending a reply"))?;
    Ok(())
}
