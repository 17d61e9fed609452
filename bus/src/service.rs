//! What both ends of the bus share: the iceoryx2 service flavour and port types, the sweep's
//! iceoryx2 configuration (its own namespace), the settings of the jobs service that both sides
//! must agree on, signal counting, and the one error type.

use std::cell::Cell;
use std::fmt;
use std::time::Duration;

use iceoryx2::prelude::*;
use iceoryx2::service::builder::request_response::Builder as RequestResponseBuilder;
use iceoryx2::service::port_factory::request_response::PortFactory as RequestResponseFactory;

use crate::frame::{EncodeError, FrameHeader, ProtocolError};
use crate::names::{IdError, shm_prefix, validate_sweep_id};

/// The iceoryx2 service flavour of the bus (inter-process, single-threaded ports).
pub type Ipc = ipc::Service;

/// The longest a wait sleeps before it looks for termination signals again.
pub const SIGNAL_POLL: Duration = Duration::from_millis(100);

/// The jobs service: `[u8]` payloads with a [`FrameHeader`] user header both ways.
pub(crate) type JobsFactory = RequestResponseFactory<Ipc, [u8], FrameHeader, [u8], FrameHeader>;
pub(crate) type EventFactory = iceoryx2::service::port_factory::event::PortFactory<Ipc>;
type JobsBuilder = RequestResponseBuilder<[u8], FrameHeader, [u8], FrameHeader, Ipc>;

/// The errors of either end of the bus.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The sweep or worker id cannot be used in iceoryx2 names.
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
    /// No coordinator created the sweep's service in time.
    #[error("no coordinator serves sweep {sweep_id:?} (waited {waited:?})")]
    NoCoordinator {
        /// The sweep.
        sweep_id: String,
        /// How long the worker waited.
        waited: Duration,
    },
    /// The coordinator went away while a worker waited for its answer.
    #[error("the coordinator of sweep {sweep_id:?} is gone: {detail}")]
    CoordinatorGone {
        /// The sweep.
        sweep_id: String,
        /// How the worker noticed.
        detail: &'static str,
    },
    /// The coordinator refused a worker's request.
    #[error("the coordinator refused our request (sent as protocol version {version}): {reason}")]
    Refused {
        /// The version the request claimed.
        version: u32,
        /// The coordinator's reason.
        reason: String,
    },
    /// The coordinator's reply failed a protocol check.
    #[error("invalid reply from the coordinator: {0}")]
    Protocol(#[from] ProtocolError),
    /// A message could not be encoded.
    #[error(transparent)]
    Encode(#[from] EncodeError),
    /// A second termination signal arrived while waiting.
    #[error("interrupted by a termination signal")]
    Interrupted,
    /// An iceoryx2 call failed.
    #[error("iceoryx2 failed while {context}: {detail}")]
    Ipc {
        /// What the bus was doing.
        context: &'static str,
        /// The iceoryx2 error.
        detail: String,
    },
}

/// Maps an iceoryx2 error to [`BusError::Ipc`] with what the bus was doing.
pub(crate) fn ipc<E: fmt::Debug>(context: &'static str) -> impl FnOnce(E) -> BusError {
    move |e| BusError::Ipc {
        context,
        detail: format!("{e:?}"),
    }
}

/// The iceoryx2 [`Config`] of a sweep: the global config with the sweep's file prefix, so that
/// the sweep is its own namespace (`Node::list` sees only its nodes; two sweeps never meet).
pub fn sweep_config(sweep_id: &str) -> Result<Config, BusError> {
    validate_sweep_id(sweep_id)?;
    let mut config = Config::global_config().clone();
    config.global.prefix = FileName::new(shm_prefix(sweep_id).as_bytes())
        .map_err(ipc("building the sweep's file prefix"))?;
    Ok(config)
}

/// A node named `name` in the sweep's namespace.
pub(crate) fn create_node(config: &Config, name: &str) -> Result<Node<Ipc>, BusError> {
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(ipc("naming the node"))?)
        .config(config)
        .create::<Ipc>()
        .map_err(ipc("creating the node"))
}

/// The jobs service with the settings that the coordinator creates it with and that every
/// opener must require: `[u8]` payloads, [`FrameHeader`] user headers both ways, and safe
/// overflow off for requests and responses (on, iceoryx2 silently drops the oldest data).
/// The coordinator adds its sizing (see `server`) before `open_or_create`.
pub(crate) fn jobs_service(node: &Node<Ipc>, sweep_id: &str) -> Result<JobsBuilder, BusError> {
    let name = ServiceName::new(&crate::names::jobs_service_name(sweep_id))
        .map_err(ipc("naming the jobs service"))?;
    Ok(node
        .service_builder(&name)
        .request_response::<[u8], [u8]>()
        .request_user_header::<FrameHeader>()
        .response_user_header::<FrameHeader>()
        .enable_safe_overflow_for_requests(false)
        .enable_safe_overflow_for_responses(false))
}

/// Opens an event service the coordinator created.
pub(crate) fn open_event(node: &Node<Ipc>, name: &str) -> Result<EventFactory, BusError> {
    node.service_builder(&ServiceName::new(name).map_err(ipc("naming an event service"))?)
        .event()
        .open()
        .map_err(ipc("opening an event service"))
}

/// Counts SIGINT/SIGTERM. iceoryx2 installs the handlers in every process that creates a node
/// and reports a signal once (reading it consumes it), so each end keeps the count.
#[derive(Debug, Default)]
pub(crate) struct Signals(Cell<u32>);

impl Signals {
    /// Looks for a new signal without waiting; `true` if one arrived.
    pub(crate) fn poll(&self, node: &Node<Ipc>) -> bool {
        self.wait(node, Duration::ZERO)
    }

    /// Sleeps up to `timeout` on the node; `true` if a signal arrived (and was counted).
    pub(crate) fn wait(&self, node: &Node<Ipc>, timeout: Duration) -> bool {
        if node.wait(timeout).is_err() {
            self.0.set(self.0.get() + 1);
            true
        } else {
            false
        }
    }

    /// Signals counted so far.
    pub(crate) fn count(&self) -> u32 {
        self.0.get()
    }
}
