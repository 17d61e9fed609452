//! Names both sides derive from a sweep id, so that they meet: the iceoryx2 service, event and
//! node names, the file prefix of the sweep's namespace, the event ids, and the checks on sweep
//! and worker ids.

/// Longest sweep or worker id accepted by [`validate_id`].
pub const MAX_ID_LEN: usize = 48;

/// A sweep or worker id that cannot be used in service and node names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid {what} {value:?}: {reason}")]
pub struct IdError {
    /// "sweep id" or "worker id".
    pub what: &'static str,
    /// The rejected value.
    pub value: String,
    /// Why.
    pub reason: &'static str,
}

/// Checks that `value` can name a sweep or a worker: 1 to [`MAX_ID_LEN`] bytes of ASCII letters,
/// digits, `-` and `_`. (`what` is only used in the error.)
pub fn validate_id(what: &'static str, value: &str) -> Result<(), IdError> {
    check_id(what, value, true)
}

/// [`validate_id`], with `_` allowed or not; the message names exactly what is allowed.
fn check_id(what: &'static str, value: &str, underscore: bool) -> Result<(), IdError> {
    let err = |reason| IdError {
        what,
        value: value.to_owned(),
        reason,
    };
    if value.is_empty() {
        return Err(err("must not be empty"));
    }
    if value.len() > MAX_ID_LEN {
        return Err(err("longer than 48 bytes"));
    }
    if !value
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'-' || (underscore && b == b'_'))
    {
        return Err(err(if underscore {
            "only ASCII letters, digits, '-' and '_' are allowed"
        } else {
            "only ASCII letters, digits and '-' are allowed (a '_' would end the id in the sweep's file names)"
        }));
    }
    Ok(())
}

/// Checks that `value` can be a sweep id: a [`validate_id`] id without `_`, because `_` ends
/// the sweep id in the names of its files (`indoor_<id>_...`, [`shm_prefix`]): with it, one
/// sweep's prefix could begin another's, and cleaning one would remove the other's files.
pub fn validate_sweep_id(value: &str) -> Result<(), IdError> {
    check_id("sweep id", value, false)
}

/// Name of the sweep's request-response service.
pub fn jobs_service_name(sweep_id: &str) -> String {
    format!("indoor/{sweep_id}/jobs")
}

/// Name of the event service workers notify after sending a request.
pub fn requests_event_name(sweep_id: &str) -> String {
    format!("indoor/{sweep_id}/jobs/requests")
}

/// Name of the event service the coordinator notifies after replying (or to wake waiting workers).
pub fn replies_event_name(sweep_id: &str) -> String {
    format!("indoor/{sweep_id}/jobs/replies")
}

/// Prefix of every iceoryx2 file of the sweep (shared memory, node and service files). Each sweep
/// gets its own iceoryx2 namespace: `Node::list` under it sees only the sweep's own nodes.
pub fn shm_prefix(sweep_id: &str) -> String {
    format!("{SHM_PREFIX_START}{sweep_id}_")
}

/// What every sweep's file names start with, before the sweep id.
pub const SHM_PREFIX_START: &str = "indoor_";

/// Event id, on the requests event service, of "a request was sent".
pub const REQUEST_EVENT: usize = 1;
/// Event id, on the replies event service, of "a reply was sent".
pub const REPLY_EVENT: usize = 1;
/// Event id, on the replies event service, of "wake up and ask again" (ends a worker's sleep
/// after a `Wait` answer).
pub const WAKE_EVENT: usize = 2;

/// Node name of the coordinator.
pub const COORDINATOR_NODE_NAME: &str = "indoor-coordinator";

/// Prefix of worker node names.
pub const WORKER_NODE_PREFIX: &str = "indoor-worker-";

/// Node name of a worker.
pub fn worker_node_name(worker_id: &str) -> String {
    format!("{WORKER_NODE_PREFIX}{worker_id}")
}

/// The worker id in a worker node name, if it is one.
pub fn worker_id_of_node(node_name: &str) -> Option<&str> {
    node_name
        .strip_prefix(WORKER_NODE_PREFIX)
        .filter(|id| !id.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::RequestRef;

    #[test]
    fn ids_and_names() {
        assert!(validate_id("sweep id", "quick-2024_01").is_ok());
        assert!(validate_id("sweep id", "").is_err());
        assert!(validate_id("sweep id", "a/b").is_err());
        assert!(validate_id("sweep id", &"x".repeat(49)).is_err());
        assert!(validate_sweep_id("s0123abc").is_ok());
        assert!(validate_sweep_id("a_b").is_err());
        assert!(validate_id("worker id", "a_b").is_ok());
        assert_eq!(worker_id_of_node(&worker_node_name("7")), Some("7"));
    }

    /// The sweep id's message said "'-' and '_' are allowed", and `a_b` was then refused
    /// (issue 20): each kind of id names the characters it takes.
    #[test]
    fn each_id_names_the_characters_it_takes() {
        let sweep = validate_sweep_id("a b").unwrap_err().to_string();
        assert!(
            sweep.contains("only ASCII letters, digits and '-' are allowed"),
            "{sweep}"
        );
        let worker = validate_id("worker id", "a b").unwrap_err().to_string();
        assert!(
            worker.contains("only ASCII letters, digits, '-' and '_' are allowed"),
            "{worker}"
        );
        assert_eq!(worker_id_of_node(COORDINATOR_NODE_NAME), None);
        assert!(
            RequestRef {
                worker_id: "bad id",
                idle: true,
                previous: None
            }
            .encode()
            .is_err()
        );
    }
}
