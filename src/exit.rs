//! The exit statuses of both binaries, `indoor` and `indoor-worker`: one table, so that a
//! number means the same thing whichever process returned it (a script or a Slurm job can
//! act on it without knowing which one ran).
//!
//! | code | name | meaning |
//! |---|---|---|
//! | 0 | [`Exit::Success`] | done: every job done (`indoor run`), or the command did what it was asked |
//! | 1 | [`Exit::JobsFailed`] | `indoor run` finished, but some jobs failed `--max-attempts` times (`indoor status` says why) |
//! | 2 | [`Exit::BadInput`] | bad input: usage, config, layout, a store that is not ours or is damaged (never overwritten); nothing was changed |
//! | 3 | [`Exit::ConfigChanged`] | `indoor run`: the store holds a sweep of another configuration (the differing keys are listed) |
//! | 4 | [`Exit::NoCoordinator`] | `indoor-worker`: no coordinator serves the sweep, or it went away |
//! | 5 | [`Exit::Refused`] | `indoor-worker`: the coordinator refused it (another protocol version, a bad frame) |
//! | 6 | [`Exit::Transport`] | `indoor-worker`: a shared-memory (iceoryx2) call failed |
//! | 7 | [`Exit::Io`] | the medium failed while writing: disk full, quota exceeded, file too large, an I/O error ([`is_io_failure`]); what was written before is intact |
//! | 101 | | a panic: a defect of ours, please report it |
//! | 130 | [`Exit::Interrupted`] | stopped by a signal (Ctrl-C); `indoor run` resumes when run again |
//!
//! Bad input (2) or I/O (7)? The cause decides, not the place: a folder the user named that
//! cannot be written (permission denied, a read-only file system, a file in the way, a missing
//! parent) is bad input, fixed by naming another; a disk that fills up, a quota, a file size
//! limit or a failing device is I/O, fixed by making room (running the same command again
//! then succeeds: a sweep resumes, a report is written whole).

/// An exit status of `indoor` or `indoor-worker` (see the module's table).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    Success,
    JobsFailed,
    BadInput,
    ConfigChanged,
    NoCoordinator,
    Refused,
    Transport,
    Io,
    Interrupted,
}

impl Exit {
    /// Every status, in the table's order.
    pub const ALL: [Exit; 9] = [
        Exit::Success,
        Exit::JobsFailed,
        Exit::BadInput,
        Exit::ConfigChanged,
        Exit::NoCoordinator,
        Exit::Refused,
        Exit::Transport,
        Exit::Io,
        Exit::Interrupted,
    ];

    /// The process exit status.
    pub fn code(self) -> u8 {
        match self {
            Exit::Success => 0,
            Exit::JobsFailed => 1,
            Exit::BadInput => 2,
            Exit::ConfigChanged => 3,
            Exit::NoCoordinator => 4,
            Exit::Refused => 5,
            Exit::Transport => 6,
            Exit::Io => 7,
            Exit::Interrupted => 130,
        }
    }
}

impl Exit {
    /// The status of a process exit code (e.g. a Slurm job's), if it is in the table.
    pub fn from_code(code: i32) -> Option<Exit> {
        Exit::ALL.into_iter().find(|e| i32::from(e.code()) == code)
    }
}

/// Whether an I/O error is a failure of the medium (exit [`Exit::Io`]) rather than a place
/// that cannot be written (bad input): no space left, quota exceeded, file too large, or the
/// device's own I/O error (EIO).
pub fn is_io_failure(e: &std::io::Error) -> bool {
    use std::io::ErrorKind;
    // EIO has no ErrorKind of its own; 5 is EIO on Linux.
    matches!(
        e.kind(),
        ErrorKind::StorageFull | ErrorKind::QuotaExceeded | ErrorKind::FileTooLarge
    ) || e.raw_os_error() == Some(5)
}

impl From<Exit> for std::process::ExitCode {
    fn from(exit: Exit) -> std::process::ExitCode {
        std::process::ExitCode::from(exit.code())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_distinct_and_match_the_table() {
        let codes: Vec<u8> = Exit::ALL.iter().map(|e| e.code()).collect();
        let mut unique = codes.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), codes.len(), "{codes:?}");
        // The table in the module docs lists exactly these codes, in this order.
        let doc = include_str!("exit.rs");
        let rows: Vec<u8> = doc
            .lines()
            .filter_map(|l| l.strip_prefix("//! | "))
            .filter_map(|l| l.split(' ').next()?.parse().ok())
            .filter(|&c| c != 101)
            .collect();
        assert_eq!(rows, codes);
        for e in Exit::ALL {
            assert_eq!(Exit::from_code(i32::from(e.code())), Some(e));
        }
        assert_eq!(Exit::from_code(101), None);
    }

    #[test]
    fn a_full_disk_is_io_and_an_unwritable_folder_is_not() {
        use std::io::{Error, ErrorKind};
        for kind in [
            ErrorKind::StorageFull,
            ErrorKind::QuotaExceeded,
            ErrorKind::FileTooLarge,
        ] {
            assert!(is_io_failure(&Error::from(kind)), "{kind:?}");
        }
        assert!(is_io_failure(&Error::from_raw_os_error(28)), "ENOSPC");
        assert!(is_io_failure(&Error::from_raw_os_error(5)), "EIO");
        for kind in [
            ErrorKind::PermissionDenied,
            ErrorKind::ReadOnlyFilesystem,
            ErrorKind::NotFound,
            ErrorKind::NotADirectory,
        ] {
            assert!(!is_io_failure(&Error::from(kind)), "{kind:?}");
        }
    }
}
