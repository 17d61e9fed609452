//! Coordinator side of the sweep bus: the single server of the sweep's iceoryx2
//! request-response service.
//!
//! Topology (all names are functions of the sweep id, see [`indoor::protocol`]):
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

use std::cell::Cell;
use std::collections::BTreeSet;
use std::fmt;
use std::mem::MaybeUninit;
use std::path::Path as StdPath;
use std::time::{Duration, Instant};

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::request_response::PortFactory as RequestResponseFactory;
use iceoryx2::service::port_factory::server::ServerCreateError;

use indoor::protocol::{
    self, COORDINATOR_NODE_NAME, EncodeError, FrameHeader, IdError, ProtocolError, REPLY_EVENT,
    REQUEST_EVENT, ReplyRef, WAKE_EVENT, decode_request, jobs_service_name, replies_event_name,
    requests_event_name, shm_prefix, validate_id, worker_id_of_node,
};

/// The iceoryx2 service flavour used by the bus (inter-process, single-threaded ports).
pub type Ipc = ipc::Service;

/// The longest a wait sleeps before it looks for termination signals again.
pub const SIGNAL_POLL: Duration = Duration::from_millis(100);

type JobsServer = Server<Ipc, [u8], FrameHeader, [u8], FrameHeader>;
type JobsActiveRequest = ActiveRequest<Ipc, [u8], FrameHeader, [u8], FrameHeader>;
type JobsFactory = RequestResponseFactory<Ipc, [u8], FrameHeader, [u8], FrameHeader>;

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

/// Errors of the coordinator bus.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The sweep id cannot be used in iceoryx2 names.
    #[error(transparent)]
    Id(#[from] IdError),
    /// Another live coordinator already serves this sweep.
    #[error(
        "another coordinator is already serving sweep {sweep_id:?}{}; stop it or use another sweep id",
        pid.map(|p| format!(" (pid {p})")).unwrap_or_default()
    )]
    CoordinatorAlreadyRunning {
        /// The sweep.
        sweep_id: String,
        /// Its process id, when known.
        pid: Option<i32>,
    },
    /// A reply could not be encoded.
    #[error(transparent)]
    Encode(#[from] EncodeError),
    /// An iceoryx2 call failed.
    #[error("iceoryx2 failed while {context}: {detail}")]
    Ipc {
        /// What the bus was doing.
        context: &'static str,
        /// The iceoryx2 error.
        detail: String,
    },
}

fn ipc<E: fmt::Debug>(context: &'static str) -> impl FnOnce(E) -> BusError {
    move |e| BusError::Ipc {
        context,
        detail: format!("{e:?}"),
    }
}

/// The iceoryx2 [`Config`] of a sweep: the global config with the sweep's file prefix.
pub fn sweep_config(sweep_id: &str) -> Result<Config, BusError> {
    validate_id("sweep id", sweep_id)?;
    let mut config = Config::global_config().clone();
    config.global.prefix = FileName::new(shm_prefix(sweep_id).as_bytes())
        .map_err(ipc("building the sweep's file prefix"))?;
    Ok(config)
}

/// A request that passed every protocol check. Holding it keeps the worker waiting (a long poll):
/// answer it with [`CoordinatorBus::reply`], now or later.
pub struct PendingRequest {
    active: JobsActiveRequest,
    worker_id: String,
    idle: bool,
    previous_start: Option<usize>,
    received_at: Instant,
}

impl PendingRequest {
    /// The asking worker.
    pub fn worker_id(&self) -> &str {
        &self.worker_id
    }

    /// `true`: the worker wants a job. `false`: it delivers `previous` and leaves (answer
    /// [`ReplyRef::Shutdown`]).
    pub fn idle(&self) -> bool {
        self.idle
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
            .field("previous_len", &self.previous().map(<[u8]>::len))
            .finish()
    }
}

/// A request that failed a protocol check. The bus already logged it and answered the client
/// with [`ReplyRef::Refused`] carrying the reason.
#[derive(Debug, Clone)]
pub struct Rejection {
    /// The iceoryx2 id of the sending client port.
    pub client: String,
    /// What was wrong.
    pub reason: ProtocolError,
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "rejected a request from client {}: {}",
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

/// Liveness of a worker node, as `Node::list` reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeLiveness {
    /// Its process is alive.
    Alive,
    /// Its process died without cleaning up (until someone runs
    /// [`CoordinatorBus::cleanup_dead_nodes`]). A node that was already cleaned up is simply
    /// absent from the list: treat absent as dead too.
    Dead,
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

/// A node of a sweep's namespace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// Node name (`indoor-coordinator`, `indoor-worker-<id>`, ...).
    pub name: String,
    /// Process id.
    pub pid: i32,
    /// Alive or dead.
    pub liveness: NodeLiveness,
}

/// Every named node of the namespace of `config` (see [`sweep_config`]), sorted by name. Nodes
/// whose details cannot be read are left out.
pub fn list_nodes(config: &Config) -> Result<Vec<NodeInfo>, BusError> {
    let mut out = Vec::new();
    Node::<Ipc>::list(config, |state| {
        let (details, liveness) = match &state {
            NodeState::Alive(view) => (view.details(), NodeLiveness::Alive),
            NodeState::Dead(view) => (view.details(), NodeLiveness::Dead),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => (&None, NodeLiveness::Dead),
        };
        if let Some(details) = details {
            out.push(NodeInfo {
                name: details.name().as_str().to_owned(),
                pid: details.process_id().value(),
                liveness,
            });
        }
        CallbackProgression::Continue
    })
    .map_err(ipc("listing the sweep's nodes"))?;
    out.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(out)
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
    _requests_event: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    _replies_event: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    node: Node<Ipc>,
    signals: Cell<u32>,
    rejected: Cell<u64>,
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
        let node = NodeBuilder::new()
            .name(&NodeName::new(COORDINATOR_NODE_NAME).map_err(ipc("naming the node"))?)
            .config(&config)
            .create::<Ipc>()
            .map_err(ipc("creating the coordinator node"))?;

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

        let jobs_name = ServiceName::new(&jobs_service_name(sweep_id))
            .map_err(ipc("naming the jobs service"))?;
        let jobs = node
            .service_builder(&jobs_name)
            .request_response::<[u8], [u8]>()
            .request_user_header::<FrameHeader>()
            .response_user_header::<FrameHeader>()
            .enable_safe_overflow_for_requests(false)
            .enable_safe_overflow_for_responses(false)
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
            signals: Cell::new(0),
            rejected: Cell::new(0),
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
    /// Invalid requests are logged to stderr, refused, and returned as [`Incoming::Rejected`].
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
            if let Err(e) = self.requests.timed_wait(|_| {}, slice) {
                if self.poll_signal() {
                    return Ok(None);
                }
                return Err(ipc("waiting for requests")(e));
            }
        }
    }

    /// Like [`recv`](Self::recv) without waiting.
    pub fn try_recv(&self) -> Result<Option<Incoming>, BusError> {
        self.recv(Duration::ZERO)
    }

    fn accept(&self, active: JobsActiveRequest) -> Result<Incoming, BusError> {
        let decoded = decode_request(active.user_header(), active.payload()).map(|r| {
            let start = r.previous.map(|p| active.payload().len() - p.len());
            (r.worker_id.to_owned(), r.idle, start)
        });
        match decoded {
            Ok((worker_id, idle, previous_start)) => Ok(Incoming::Request(PendingRequest {
                active,
                worker_id,
                idle,
                previous_start,
                received_at: Instant::now(),
            })),
            Err(reason) => {
                let rejection = Rejection {
                    client: active.origin().to_string(),
                    reason,
                };
                eprintln!("indoor bus [{}]: {rejection}", self.sweep_id);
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
        self.signals.get()
    }

    fn poll_signal(&self) -> bool {
        if self.node.wait(Duration::ZERO).is_err() {
            self.signals.set(self.signals.get() + 1);
            true
        } else {
            false
        }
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
    let len = reply.encoded_len();
    let mut response = active
        .loan_slice_uninit(len)
        .map_err(ipc("loaning a reply"))?;
    let header = reply.encode_into(zeroed(response.payload_mut()))?;
    *response.user_header_mut() = header;
    // SAFETY: `zeroed` initialized every byte of the payload.
    let response = unsafe { response.assume_init() };
    response.send().map_err(ipc("sending a reply"))?;
    Ok(())
}

/// Zero-fills a loaned, uninitialized byte slice and returns it as initialized bytes.
pub(crate) fn zeroed(buf: &mut [MaybeUninit<u8>]) -> &mut [u8] {
    // SAFETY: every byte is written before the slice is viewed as `[u8]`; `u8` has no invalid
    // bit patterns and the same layout as `MaybeUninit<u8>`.
    unsafe {
        core::ptr::write_bytes(buf.as_mut_ptr(), 0, buf.len());
        &mut *(buf as *mut [MaybeUninit<u8>] as *mut [u8])
    }
}

/// Removes every iceoryx2 file of the sweep (shared memory under `/dev/shm`, node and service
/// files under the iceoryx2 root) and returns how many were removed. Only for when no process of
/// the sweep is alive (tests, or a sweep directory a crash left behind).
pub fn purge_sweep_files(sweep_id: &str) -> Result<usize, BusError> {
    let config = sweep_config(sweep_id)?;
    let prefix = shm_prefix(sweep_id);
    let root = config.global.root_path().to_string();
    let mut removed = 0;
    for dir in ["/dev/shm", root.as_str()] {
        removed += purge_dir(StdPath::new(dir), &prefix);
    }
    Ok(removed)
}

fn purge_dir(dir: &StdPath, prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() {
            removed += purge_dir(&path, prefix);
        } else if name.to_string_lossy().starts_with(prefix) && std::fs::remove_file(&path).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

/// For tests and diagnostics: a client of the sweep's jobs service that sends arbitrary frames
/// (wrong versions, garbage, truncated payloads) exactly as given.
#[doc(hidden)]
pub mod raw {
    use super::*;
    use iceoryx2::port::client::Client;

    type JobsClient = Client<Ipc, [u8], FrameHeader, [u8], FrameHeader>;

    /// A raw client with its own node.
    pub struct RawClient {
        client: JobsClient,
        requests: Notifier<Ipc>,
        _jobs: JobsFactory,
        _requests_event: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
        node: Node<Ipc>,
    }

    impl RawClient {
        /// Connects to the (existing) jobs service of `sweep_id` as node `node_name`.
        pub fn connect(sweep_id: &str, node_name: &str) -> Result<Self, BusError> {
            let config = sweep_config(sweep_id)?;
            let node = NodeBuilder::new()
                .name(&NodeName::new(node_name).map_err(ipc("naming the node"))?)
                .config(&config)
                .create::<Ipc>()
                .map_err(ipc("creating the node"))?;
            let jobs = node
                .service_builder(
                    &ServiceName::new(&jobs_service_name(sweep_id)).map_err(ipc("naming"))?,
                )
                .request_response::<[u8], [u8]>()
                .request_user_header::<FrameHeader>()
                .response_user_header::<FrameHeader>()
                .open()
                .map_err(ipc("opening the jobs service"))?;
            let requests_event = node
                .service_builder(
                    &ServiceName::new(&requests_event_name(sweep_id)).map_err(ipc("naming"))?,
                )
                .event()
                .open()
                .map_err(ipc("opening the requests event"))?;
            let client = jobs
                .client_builder()
                .initial_max_slice_len(4096)
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .create()
                .map_err(ipc("creating the client"))?;
            let requests = requests_event
                .notifier_builder()
                .default_event_id(EventId::new(REQUEST_EVENT))
                .create()
                .map_err(ipc("creating the notifier"))?;
            Ok(RawClient {
                client,
                requests,
                _jobs: jobs,
                _requests_event: requests_event,
                node,
            })
        }

        /// Sends `header` + `payload` as they are and waits up to `timeout` for the answer
        /// (`None` if none came).
        pub fn send(
            &self,
            header: FrameHeader,
            payload: &[u8],
            timeout: Duration,
        ) -> Result<Option<(FrameHeader, Vec<u8>)>, BusError> {
            let mut request = self
                .client
                .loan_slice_uninit(payload.len())
                .map_err(ipc("loaning"))?;
            zeroed(request.payload_mut()).copy_from_slice(payload);
            *request.user_header_mut() = header;
            // SAFETY: initialized above.
            let request = unsafe { request.assume_init() };
            let pending = request.send().map_err(ipc("sending"))?;
            self.requests.notify().map_err(ipc("notifying"))?;
            let deadline = Instant::now() + timeout;
            loop {
                if let Some(response) = pending.receive().map_err(ipc("receiving"))? {
                    return Ok(Some((*response.user_header(), response.payload().to_vec())));
                }
                if Instant::now() >= deadline {
                    return Ok(None);
                }
                self.node
                    .wait(Duration::from_millis(1))
                    .map_err(ipc("waiting"))?;
            }
        }
    }

    /// A well-formed request frame (for building variations of it).
    pub fn request_frame(
        worker_id: &str,
        idle: bool,
        previous: Option<&[u8]>,
    ) -> (FrameHeader, Vec<u8>) {
        protocol::RequestRef {
            worker_id,
            idle,
            previous,
        }
        .encode()
        .expect("valid worker id")
    }
}
