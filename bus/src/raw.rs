//! For tests and diagnostics: a client of a sweep's jobs service that sends arbitrary frames
//! (wrong versions, garbage, truncated payloads) exactly as given, skipping every check of
//! [`crate::client`].

use std::time::{Duration, Instant};

use iceoryx2::port::client::Client;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use crate::frame::{FrameHeader, RequestRef};
use crate::names::{REQUEST_EVENT, requests_event_name};
use crate::service::{
    BusError, EventFactory, Ipc, JobsFactory, create_node, ipc, jobs_service, open_event,
    sweep_config,
};

type JobsClient = Client<Ipc, [u8], FrameHeader, [u8], FrameHeader>;

/// A raw client with its own node.
pub struct RawClient {
    // Field order is drop order: ports before their services, services before the node.
    client: JobsClient,
    requests: Notifier<Ipc>,
    _jobs: JobsFactory,
    _requests_event: EventFactory,
    node: Node<Ipc>,
}

impl RawClient {
    /// Connects to the (existing) jobs service of `sweep_id` as node `node_name`.
    pub fn connect(sweep_id: &str, node_name: &str) -> Result<Self, BusError> {
        let config = sweep_config(sweep_id)?;
        let node = create_node(&config, node_name)?;
        let jobs = jobs_service(&node, sweep_id)?
            .open()
            .map_err(ipc("opening the jobs service"))?;
        let requests_event = open_event(&node, &requests_event_name(sweep_id))?;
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
            .loan_slice(payload.len())
            .map_err(ipc("loaning"))?;
        request.payload_mut().copy_from_slice(payload);
        *request.user_header_mut() = header;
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
    RequestRef {
        worker_id,
        idle,
        previous,
    }
    .encode()
    .expect("valid worker id")
}
