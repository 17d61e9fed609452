//! Files being made beside their final name (a new store, a merge, a report), and what a
//! killed maker left of them. Each is made under `.NAME.WHAT-PID-NANOS-on-HOST` beside NAME and
//! moved into place only when whole; a later start removes those of makers that are provably
//! dead, and nothing else.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use crate::host::host_name;

/// The name of a file or folder being made beside `name`: `.NAME.WHAT-PID-NANOS-on-HOST`, so
/// that a later start can tell (by the process id, on the same host) whether its maker is dead.
pub fn temp_name(name: &str, what: &str) -> String {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!(
        ".{name}.{what}-{}-{nanos}-on-{}",
        std::process::id(),
        host_name()
    )
}

/// Removes the entries `.NAME.WHAT-PID-...` beside `path` (NAME is its file name, WHAT one of
/// `whats`; side files such as `-journal` included) whose maker is provably dead: made on this
/// host (or by an older indoor, whose names carry no host) and no `/proc/PID`. A live maker's
/// files, another host's, and every entry whose maker cannot be told are left alone. Best
/// effort: what cannot be removed stays (it is never read). Returns what was removed.
pub fn remove_dead(path: &Path, whats: &[&str]) -> Vec<PathBuf> {
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return Vec::new();
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    // Without /proc nothing can be proven dead.
    if !Path::new("/proc/self").exists() {
        return Vec::new();
    }
    let Ok(entries) = fs::read_dir(&dir) else {
        return Vec::new();
    };
    let host = host_name();
    let mut removed = Vec::new();
    for entry in entries.flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = whats
            .iter()
            .find_map(|what| file.strip_prefix(&format!(".{name}.{what}-")))
        else {
            continue;
        };
        let Some((pid, rest)) = rest.split_once('-') else {
            continue;
        };
        let Ok(pid) = pid.parse::<u32>() else {
            continue;
        };
        if let Some((_, on)) = rest.split_once("-on-") {
            // A side file's name ends with its suffix after the host.
            let maker = ["-journal", "-wal", "-shm"]
                .iter()
                .find_map(|s| on.strip_suffix(s))
                .unwrap_or(on);
            if maker != host {
                continue;
            }
        }
        if pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists() {
            continue;
        }
        let p = entry.path();
        let gone = match entry.file_type() {
            Ok(t) if t.is_dir() => fs::remove_dir_all(&p).is_ok(),
            Ok(t) if t.is_file() => fs::remove_file(&p).is_ok(),
            _ => false,
        };
        if gone {
            removed.push(p);
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_dead_makers_leftovers_on_this_host_are_removed() {
        let dir = std::env::temp_dir().join(format!("indoor-leftovers-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let me = std::process::id();
        let host = host_name();
        let gone = [
            format!(".s.sqlite.creating-{dead}-1"),
            format!(".s.sqlite.creating-{dead}-1-journal"),
            format!(".s.sqlite.merging-{dead}-2-on-{host}-wal"),
            format!(".s.sqlite.creating-{dead}-3-on-{host}"),
        ];
        let kept = [
            format!(".s.sqlite.creating-{me}-4-on-{host}"),
            format!(".s.sqlite.creating-{dead}-5-on-another-host"),
            format!(".t.sqlite.creating-{dead}-6"),
            format!(".s.sqlite.creating-x{dead}-7"),
            format!(".s.sqlite.report-{dead}-8"),
            "s.sqlite".to_string(),
        ];
        for n in gone.iter().chain(&kept) {
            fs::write(dir.join(n), "x").unwrap();
        }
        let removed = remove_dead(&dir.join("s.sqlite"), &["creating", "merging"]);
        assert_eq!(removed.len(), gone.len(), "{removed:?}");
        for n in &gone {
            assert!(!dir.join(n).exists(), "{n}");
        }
        for n in &kept {
            assert!(dir.join(n).exists(), "{n}");
        }
        // A folder (a report being written) goes whole.
        let report = dir.join(format!(".r.report-{dead}-9-on-{host}"));
        fs::create_dir_all(&report).unwrap();
        fs::write(report.join("index.html"), "x").unwrap();
        assert_eq!(remove_dead(&dir.join("r"), &["report"]), [report]);
        fs::remove_dir_all(&dir).unwrap();
    }
}
