//! The sweep's iceoryx2 files and nodes as seen from outside the ports: listing the nodes of a
//! sweep's namespace, and removing the files a sweep left behind when none of its processes is
//! alive.

use std::path::Path;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use crate::names::shm_prefix;
use crate::service::{BusError, Ipc, ipc, sweep_config};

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

/// Every named node of the namespace of `config` (see [`sweep_config`](crate::sweep_config)), sorted by name. Nodes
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

/// Removes every iceoryx2 file of the sweep (shared memory under `/dev/shm`, node and service
/// files under the iceoryx2 root) and returns how many were removed. Only for when no process of
/// the sweep is alive (tests, or a sweep directory a crash left behind).
pub fn purge_sweep_files(sweep_id: &str) -> Result<usize, BusError> {
    let config = sweep_config(sweep_id)?;
    let prefix = shm_prefix(sweep_id);
    let root = config.global.root_path().to_string();
    let mut removed = 0;
    for dir in ["/dev/shm", root.as_str()] {
        removed += purge_dir(Path::new(dir), &prefix);
    }
    Ok(removed)
}

fn purge_dir(dir: &Path, prefix: &str) -> usize {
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
