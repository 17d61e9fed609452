//! The transport between the sweep coordinator and its workers: iceoryx2 shared memory on one
//! host, and the wire format spoken over it. Both binaries use this crate and nothing else for
//! it; the core library (`indoor_core`) knows nothing of the transport.
//!
//! One file a role, as in iceoryx2's own examples:
//!
//! | module | what |
//! |---|---|
//! | [`frame`] | the wire format: frame header, message kinds, request/reply encoding, the job and result payload encoding (bincode 2), CRC-32C checksums |
//! | [`names`] | service, event and node names derived from the sweep id; id checks |
//! | [`service`] | what both ends share: the jobs service settings, the sweep's iceoryx2 namespace, signal counting, [`BusError`] |
//! | [`server`] | the coordinator's end ([`CoordinatorBus`]) |
//! | [`client`] | the worker's end ([`WorkerBus`]) |
//! | [`cleanup`] | listing a sweep's nodes, removing the files of a dead sweep, finding the sweeps whose files outlived their processes |
//! | [`raw`] | a client that sends frames as given, for transport tests |
//!
//! `docs/bus.md` describes the topology, the message flow and the failure cases.

pub mod cleanup;
pub mod client;
pub mod frame;
pub mod names;
#[doc(hidden)]
pub mod raw;
pub mod server;
pub mod service;

pub use cleanup::{
    NodeInfo, NodeLiveness, SweepFiles, SweepState, leftover_sweeps, list_nodes, purge_sweep_files,
    purge_unless_live, release_sweep_files, remove_leftovers, sweeps_with_files,
};
pub use client::{Answer, BeatAnswer, RunStats, WorkerBus, WorkerOptions};
pub use frame::{PROTOCOL_VERSION, PayloadError, decode_payload, encode_payload};
pub use server::{
    BusOptions, CleanupReport, CoordinatorBus, Incoming, PendingRequest, Refusal, Rejection,
    WorkerNode,
};
pub use service::{BusError, Ipc, SIGNAL_POLL, sweep_config};

/// Sets iceoryx2's log level from the environment, or to errors only: iceoryx2 would warn that
/// it runs on its default config, and only its errors matter to a user of the binaries.
pub fn quiet_iceoryx2_logs() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
}
