//! The sweep's iceoryx2 files and nodes as seen from outside the ports: listing the nodes of a
//! sweep's namespace, removing the files a sweep left behind when none of its processes is
//! alive, and finding the sweeps on this machine whose files outlived every process
//! ([`leftover_sweeps`], [`remove_leftovers`]: `indoor clean` and the start of `indoor run`).

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use crate::names::{SHM_PREFIX_START, shm_prefix, validate_sweep_id};
use crate::service::{BusError, Ipc, ipc, sweep_config};

/// A sweep without any node whose newest file is younger than this may be starting (a process
/// makes its files just before its node): it is not taken for dead.
pub const STARTING_GRACE: Duration = Duration::from_secs(10);

/// The shared-memory folder iceoryx2 puts its segments in.
const SHM_DIR: &str = "/dev/shm";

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
/// files under the iceoryx2 root, and a node's folder left empty) and returns how many files
/// were removed. Only for when no process of the sweep is alive (tests, crash leftovers: see
/// [`remove_leftovers`], which checks that first).
pub fn purge_sweep_files(sweep_id: &str) -> Result<usize, BusError> {
    sweep_config(sweep_id)?;
    let prefix = shm_prefix(sweep_id);
    let mut removed = 0;
    for dir in roots()? {
        removed += purge_dir(&dir, &prefix);
    }
    Ok(removed)
}

/// After a process of the sweep let its node go: removes the sweep's files if no node of the
/// sweep is left (alive or dead), since iceoryx2 never removes a namespace's management
/// segment. A worker that found no coordinator, or panicked, leaves nothing behind this way.
/// Returns how many files were removed.
pub fn release_sweep_files(sweep_id: &str) -> Result<usize, BusError> {
    let config = sweep_config(sweep_id)?;
    if list_nodes(&config)?.is_empty() {
        purge_sweep_files(sweep_id)
    } else {
        Ok(0)
    }
}

/// At the end of a sweep: removes its files unless a process of it is still alive (a worker
/// started by hand that has not left yet). Dead nodes (killed workers) do not keep them.
/// Returns how many files were removed.
pub fn purge_unless_live(sweep_id: &str) -> Result<usize, BusError> {
    match sweep_state(sweep_id, None)? {
        SweepState::Dead { .. } => purge_sweep_files(sweep_id),
        SweepState::Live(_) | SweepState::Unsure(_) => Ok(0),
    }
}

/// The folders that hold iceoryx2 files: `/dev/shm` and the iceoryx2 root (`/tmp/iceoryx2`).
fn roots() -> Result<Vec<PathBuf>, BusError> {
    let config = sweep_config("x")?;
    Ok(vec![
        PathBuf::from(SHM_DIR),
        PathBuf::from(config.global.root_path().to_string()),
    ])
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
            let here = purge_dir(&path, prefix);
            removed += here;
            // A node's folder (under `nodes/`) holds only its own sweep's files: once they
            // are gone it is an empty leftover too. (Fails, harmlessly, when not empty.)
            if here > 0 {
                let _ = std::fs::remove_dir(&path);
            }
        } else if name.to_string_lossy().starts_with(prefix) && std::fs::remove_file(&path).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

/// A sweep whose iceoryx2 files are still on this machine.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SweepFiles {
    /// The sweep id.
    pub sweep_id: String,
    /// How many files, and their apparent size in bytes.
    pub files: usize,
    pub bytes: u64,
    /// When its newest file was last written.
    pub newest: Option<SystemTime>,
    /// What its nodes say.
    pub state: SweepState,
}

/// Whether a sweep's processes are alive, as its nodes tell.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SweepState {
    /// A process of the sweep is alive (pids of the live nodes): its files are in use.
    Live(Vec<i32>),
    /// Provably dead: every node is dead (the processes are gone), or there is no node and no
    /// file was touched for [`STARTING_GRACE`].
    Dead {
        /// Nodes whose process died without cleaning up.
        dead_nodes: usize,
    },
    /// Cannot be told (a node that cannot be read, or files so new that a process may be
    /// creating its node right now): left alone.
    Unsure(&'static str),
}

/// Every sweep with iceoryx2 files on this machine, sorted by id, with what its nodes say.
/// Sweep ids hold no `_` ([`validate_sweep_id`]), so a file `indoor_<id>_...` names its sweep
/// unambiguously; names that are no sweep id are skipped.
pub fn sweeps_with_files() -> Result<Vec<SweepFiles>, BusError> {
    let mut found: std::collections::BTreeMap<String, (usize, u64, Option<SystemTime>)> =
        Default::default();
    for dir in roots()? {
        scan(&dir, &mut |name, meta| {
            let Some(rest) = name.strip_prefix(SHM_PREFIX_START) else {
                return;
            };
            let Some((id, _)) = rest.split_once('_') else {
                return;
            };
            if validate_sweep_id(id).is_err() {
                return;
            }
            let entry = found.entry(id.to_string()).or_insert((0, 0, None));
            entry.0 += 1;
            entry.1 += meta.len();
            let modified = meta.modified().ok();
            entry.2 = entry.2.max(modified);
        });
    }
    let mut out = Vec::new();
    for (sweep_id, (files, bytes, newest)) in found {
        let state = sweep_state(&sweep_id, newest)?;
        out.push(SweepFiles {
            sweep_id,
            files,
            bytes,
            newest,
            state,
        });
    }
    Ok(out)
}

fn scan(dir: &Path, f: &mut dyn FnMut(&str, &std::fs::Metadata)) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let Ok(meta) = entry.metadata() else {
            continue; // removed meanwhile
        };
        if meta.is_dir() {
            scan(&entry.path(), f);
        } else {
            f(&entry.file_name().to_string_lossy(), &meta);
        }
    }
}

fn sweep_state(sweep_id: &str, newest: Option<SystemTime>) -> Result<SweepState, BusError> {
    let config = sweep_config(sweep_id)?;
    let (mut alive, mut dead, mut unreadable) = (Vec::new(), 0, false);
    Node::<Ipc>::list(&config, |state| {
        match &state {
            NodeState::Alive(view) => alive.push(
                view.details()
                    .as_ref()
                    .map_or(-1, |d| d.process_id().value()),
            ),
            NodeState::Dead(_) => dead += 1,
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => unreadable = true,
        }
        CallbackProgression::Continue
    })
    .map_err(ipc("listing the sweep's nodes"))?;
    Ok(if !alive.is_empty() {
        SweepState::Live(alive)
    } else if unreadable {
        SweepState::Unsure("a node of it cannot be read (being created, or not ours)")
    } else if dead == 0 && newest.is_some_and(|t| t.elapsed().unwrap_or_default() < STARTING_GRACE)
    {
        SweepState::Unsure("no node, but files from the last seconds: it may be starting")
    } else {
        SweepState::Dead { dead_nodes: dead }
    })
}

/// The sweeps whose files outlived every process (state [`SweepState::Dead`]).
pub fn leftover_sweeps() -> Result<Vec<SweepFiles>, BusError> {
    Ok(sweeps_with_files()?
        .into_iter()
        .filter(|s| matches!(s.state, SweepState::Dead { .. }))
        .collect())
}

/// Removes the files of every sweep found dead by [`leftover_sweeps`], each checked again just
/// before (a sweep resumed meanwhile is left alone). Returns the sweeps removed, with the
/// number of files removed in place of the number found.
pub fn remove_leftovers() -> Result<Vec<SweepFiles>, BusError> {
    let mut removed = Vec::new();
    for mut sweep in leftover_sweeps()? {
        if !matches!(
            sweep_state(&sweep.sweep_id, sweep.newest)?,
            SweepState::Dead { .. }
        ) {
            continue;
        }
        sweep.files = purge_sweep_files(&sweep.sweep_id)?;
        removed.push(sweep);
    }
    Ok(removed)
}
