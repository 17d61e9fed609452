//! The store's hardening (issue 9), end to end: real `indoor` processes on real files. Damage
//! that SQLite cannot see (result checksums), the one-writer lock through other names of the
//! file (hard links, symlinks), read-only media, a store that makes its report alone, reports
//! that are written all or nothing (a full disk), and the leftovers of a killed creation.
//!
//! Mounts: as root (a container), read-only media and a full disk are real mounts (a
//! read-only bind mount, a small tmpfs). Without root, read-only media are `chmod a-w`
//! folders and files (permissions then bind), and the full-disk test is skipped, saying so
//! (it fails instead when `CI` is set).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

use indoor_core::exit::Exit;
use indoor_tests::{SLOW_SWEEP, meta, quick, small_run as small, spawn, text};

fn indoor() -> PathBuf {
    indoor_tests::indoor()
}

fn scratch(name: &str) -> PathBuf {
    indoor_tests::scratch("store", name)
}

fn run(args: &[String]) -> Output {
    indoor_tests::run(&indoor(), args)
}

fn indoor_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(indoor())
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn cmd(args: &[&str]) -> Output {
    run(&args.iter().map(|s| s.to_string()).collect::<Vec<_>>())
}

fn code(o: &Output) -> Option<i32> {
    o.status.code()
}

fn exit(e: Exit) -> Option<i32> {
    Some(e.code().into())
}

fn digest_of(o: &Output) -> String {
    assert!(o.status.success(), "{}", text(o));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .last()
        .unwrap()
        .to_string()
}

fn digest(store: &Path) -> String {
    digest_of(&cmd(&["digest", &store.display().to_string()]))
}

/// A finished small sweep at `dir/NAME` (no report); returns its path and digest.
fn finished(dir: &Path, name: &str, extra: &[&str]) -> (PathBuf, String) {
    let store = dir.join(name);
    let mut args = vec!["--workers", "2", "--no-report"];
    args.extend_from_slice(extra);
    let o = run(&small(&quick(), &store, &args));
    assert!(o.status.success(), "{}", text(&o));
    let d = digest(&store);
    (store, d)
}

/// Every entry of a folder with its bytes (folders as None), sorted by name.
fn files(dir: &Path) -> Vec<(String, Option<Vec<u8>>)> {
    let mut out: Vec<(String, Option<Vec<u8>>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let name = e.file_name().to_string_lossy().into_owned();
            let bytes = e
                .file_type()
                .unwrap()
                .is_file()
                .then(|| std::fs::read(e.path()).unwrap());
            (name, bytes)
        })
        .collect();
    out.sort();
    out
}

fn names(dir: &Path) -> Vec<String> {
    files(dir).into_iter().map(|(n, _)| n).collect()
}

/// The job of one stored result blob, and where that blob lies in the file: a `curve` of
/// `run_targets` whose bytes occur exactly once in the file (read with SQLite, found with
/// plain reads).
fn find_blob(store: &Path) -> (String, usize, usize) {
    let conn =
        rusqlite::Connection::open_with_flags(store, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .unwrap();
    let mut stmt = conn
        .prepare("SELECT job_id, train_block_means FROM runs ORDER BY job_id, run_index")
        .unwrap();
    let rows: Vec<(String, Vec<u8>)> = stmt
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .unwrap()
        .map(Result::unwrap)
        .collect();
    drop(stmt);
    drop(conn);
    let bytes = std::fs::read(store).unwrap();
    for (job, blob) in rows {
        if blob.len() < 32 {
            continue;
        }
        let hits: Vec<usize> = bytes
            .windows(blob.len())
            .enumerate()
            .filter(|(_, w)| *w == blob.as_slice())
            .map(|(i, _)| i)
            .take(2)
            .collect();
        if hits.len() == 1 {
            return (job, hits[0], blob.len());
        }
    }
    panic!("no result blob found once in {}", store.display());
}

#[test]
fn damaged_results_are_found_named_and_redone_on_request() {
    let dir = scratch("damaged");
    let (_, want) = finished(&dir, "reference.sqlite", &[]);
    let (store, _) = finished(&dir, "damaged.sqlite", &[]);
    assert!(
        std::fs::metadata(dir.join("damaged.sqlite-wal")).map_or(0, |m| m.len()) == 0,
        "a finished store's changes are all in its file (no write-ahead log holds any)"
    );
    // Eight bytes inside a result blob: two f32 training returns become 1234.5 and -9.25.
    let (job, at, len) = find_blob(&store);
    let mut bytes = std::fs::read(&store).unwrap();
    let patch: Vec<u8> = [1234.5f32, -9.25]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let offset = at + (len / 2 / 4) * 4;
    assert_ne!(&bytes[offset..offset + 8], patch.as_slice());
    bytes[offset..offset + 8].copy_from_slice(&patch);
    std::fs::write(&store, &bytes).unwrap();
    let s = store.display().to_string();

    // SQLite's own check sees nothing wrong with the file; ours names the job.
    let o = cmd(&["status", &s, "--check"]);
    assert_eq!(code(&o), exit(Exit::BadInput), "{}", text(&o));
    let all = text(&o);
    assert!(all.contains(&job) && all.contains("checksum"), "{all}");
    assert!(all.contains("--rerun-damaged"), "{all}");
    for args in [vec!["digest", &s], vec!["report", &s, "--out"]] {
        let mut args: Vec<String> = args.iter().map(|a| a.to_string()).collect();
        if args[0] == "report" {
            args.push(dir.join("report").display().to_string());
        }
        let o = run(&args);
        assert_eq!(code(&o), exit(Exit::BadInput), "{args:?}: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(&job), "{args:?}: {err}");
    }
    assert!(
        !dir.join("report").exists(),
        "no report from damaged results"
    );
    // Resuming refuses to go on with damaged results, and changes nothing.
    let before = std::fs::read(&store).unwrap();
    let o = run(&small(&quick(), &store, &["--workers", "2", "--no-report"]));
    assert_eq!(code(&o), exit(Exit::BadInput), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&job) && err.contains("--rerun-damaged"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(&store).unwrap(),
        before,
        "the store is untouched"
    );
    // The repair: the damaged job goes back to the queue and is done again.
    let o = run(&small(
        &quick(),
        &store,
        &["--workers", "2", "--no-report", "--rerun-damaged"],
    ));
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(&job), "the repair names the job: {err}");
    assert_eq!(digest(&store), want);
    let o = cmd(&["status", &s, "--check"]);
    assert!(o.status.success(), "{}", text(&o));
}

/// Waits until a spawned coordinator has opened its store: its first stderr line ("sweep
/// ID: ...") is printed after the store was opened for writing (and locked).
fn wait_opened(child: &mut Child) -> std::io::BufReader<std::process::ChildStderr> {
    use std::io::BufRead;
    let mut stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut first = String::new();
    stderr.read_line(&mut first).unwrap();
    assert!(first.starts_with("sweep "), "{first}");
    stderr
}

#[test]
fn a_second_coordinator_through_a_hard_link_or_a_symlink_is_refused() {
    let dir = scratch("lock");
    let (_, want) = finished(&dir, "reference.sqlite", SLOW_SWEEP);
    let store = dir.join("a.sqlite");
    let args = small(
        &quick(),
        &store,
        &[&["--workers", "2", "--no-report"], SLOW_SWEEP].concat(),
    );
    let mut first = spawn(&indoor(), &args);
    let stderr = wait_opened(&mut first);
    let hard = dir.join("other-folder/hard.sqlite");
    std::fs::create_dir_all(hard.parent().unwrap()).unwrap();
    std::fs::hard_link(&store, &hard).unwrap();
    let soft = dir.join("soft.sqlite");
    std::os::unix::fs::symlink(&store, &soft).unwrap();
    for (how, path) in [
        ("same name", &store),
        ("hard link", &hard),
        ("symlink", &soft),
    ] {
        let o = run(&small(
            &quick(),
            path,
            &[&["--workers", "1", "--no-report"], SLOW_SWEEP].concat(),
        ));
        assert_eq!(code(&o), exit(Exit::BadInput), "{how}: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("another coordinator"), "{how}: {err}");
        assert!(
            first.try_wait().unwrap().is_none(),
            "{how}: the first coordinator was still running (else this test proves nothing)"
        );
    }
    // Read its log to the end (closing the pipe early would fail its writes), then its end.
    let mut log = String::new();
    std::io::Read::read_to_string(&mut { stderr }, &mut log).unwrap();
    assert!(first.wait().unwrap().success(), "{log}");
    assert_eq!(digest(&store), want);
    assert_eq!(digest(&hard), want);
    let o = cmd(&["status", &store.display().to_string(), "--check"]);
    assert!(o.status.success(), "{}", text(&o));
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// A mount made by a test, undone when dropped (also when the test fails).
struct Mount(PathBuf);

impl Mount {
    fn new(args: &[&str], at: &Path) -> Option<Mount> {
        std::fs::create_dir_all(at).unwrap();
        let ok = Command::new("mount")
            .args(args)
            .arg(at)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Mount(at.to_path_buf()))
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// `dir` made read-only: as root a read-only bind mount of it (returned path inside the
/// mount), else `chmod a-w` on the folder and its files.
fn read_only(dir: &Path, mount_at: &Path) -> (PathBuf, Option<Mount>) {
    if is_root() {
        let m = Mount::new(&["--bind", &dir.display().to_string()], mount_at)
            .expect("root can bind-mount");
        let ok = Command::new("mount")
            .args(["-o", "remount,ro,bind"])
            .arg(mount_at)
            .status()
            .unwrap()
            .success();
        assert!(ok, "remount read-only");
        (mount_at.to_path_buf(), Some(m))
    } else {
        use std::os::unix::fs::PermissionsExt;
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o444)).unwrap();
        }
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o555)).unwrap();
        (dir.to_path_buf(), None)
    }
}

#[test]
fn a_finished_store_on_read_only_media_is_read() {
    let base = scratch("ro-media");
    let dir = base.join("data");
    std::fs::create_dir_all(&dir).unwrap();
    let (_, want) = finished(&dir, "s.sqlite", &[]);
    // As the store is copied onto read-only media: the file alone (the empty `-wal` and the
    // `-shm` that reading made are not part of it).
    assert_eq!(
        std::fs::metadata(dir.join("s.sqlite-wal")).map_or(0, |m| m.len()),
        0
    );
    for side in ["s.sqlite-wal", "s.sqlite-shm"] {
        let _ = std::fs::remove_file(dir.join(side));
    }
    let before = files(&dir);
    let (ro, _mount) = read_only(&dir, &base.join("mnt"));
    let store = ro.join("s.sqlite").display().to_string();
    // The folder really is read-only.
    assert!(std::fs::write(ro.join("probe"), "x").is_err());
    let o = cmd(&["status", &store, "--check"]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("read-only medium"),
        "status says how it read the store: {out}"
    );
    assert_eq!(digest(Path::new(&store)), want);
    let report = base.join("report");
    let o = cmd(&["report", &store, "--out", &report.display().to_string()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(report.join("index.html").is_file());
    // The report's default folder is beside the store: unwritable, so bad input (the user
    // names another with --out), not an I/O failure.
    let o = cmd(&["report", &store]);
    assert_eq!(code(&o), exit(Exit::BadInput), "{}", text(&o));
    // A new store in the folder: it is said not to be writable, once, on one line (SQLite's
    // "unable to open database file" was printed three times; issue 20, item 10).
    let new = ro.join("new.sqlite");
    let o = run(&small(&quick(), &new, &["--workers", "1", "--no-report"]));
    assert_eq!(code(&o), exit(Exit::BadInput), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "{err}");
    assert!(errors[0].contains("the folder cannot be written"), "{err}");
    let cause = if is_root() {
        "Read-only file system"
    } else {
        "Permission denied"
    };
    assert_eq!(errors[0].matches(cause).count(), 1, "{err}");
    drop(_mount);
    assert_eq!(files(&dir), before, "nothing was written beside the store");
}

/// A sweep file in its own folder with its own layout file.
fn own_layout_sweep(dir: &Path) -> PathBuf {
    let layout =
        std::fs::read_to_string(indoor_tests::repo_file("configs/layouts/v3.lay")).unwrap();
    std::fs::write(dir.join("mine.lay"), layout).unwrap();
    let config = dir.join("mine.toml");
    std::fs::write(
        &config,
        r#"
store = "mine.sqlite"
seeds = 4
seeds_per_job = 2
agents = ["qlearning-boltzmann"]

[protocol]
blocks = 5
train_episodes_per_block = 3
test_episodes = 2
max_steps = 200

[[noise]]
layouts = ["mine.lay"]
dynamics = ["random"]
sigmas = [0.5]
"#,
    )
    .unwrap();
    config
}

#[test]
fn the_store_alone_makes_its_report_anywhere() {
    let dir = scratch("self-contained");
    let config = own_layout_sweep(&dir);
    let store = dir.join("mine.sqlite");
    // Run from the sweep's folder, naming the files relatively, as a user does.
    let o = indoor_in(&dir, &["run", "mine.toml", "--workers", "1", "--no-report"]);
    assert!(o.status.success(), "{}", text(&o));
    let s = store.display().to_string();
    let report = |out: &Path| {
        let o = indoor_in(
            Path::new("/"),
            &["report", &s, "--out", &out.display().to_string()],
        );
        assert!(o.status.success(), "{}", text(&o));
        std::fs::read_to_string(out.join("summary.csv")).unwrap()
    };
    let first = report(&dir.join("r1"));
    // The layout file edited (or gone): the store still holds the sweep as it ran.
    std::fs::write(dir.join("mine.lay"), "%%%%\n%P.%\n%%%%\n").unwrap();
    assert_eq!(report(&dir.join("r2")), first);
    std::fs::remove_file(dir.join("mine.lay")).unwrap();
    std::fs::remove_file(&config).unwrap();
    assert_eq!(report(&dir.join("r3")), first);
    for args in [vec!["status", &s], vec!["digest", &s]] {
        let o = indoor_in(Path::new("/"), &args);
        assert!(o.status.success(), "{args:?}: {}", text(&o));
    }
}

#[test]
fn a_report_is_written_all_or_nothing_and_a_full_disk_is_an_io_failure() {
    if !is_root() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set: the full-disk test needs root (a tmpfs mount)"
        );
        eprintln!("skipped: a full disk needs a tmpfs mount (root)");
        return;
    }
    let dir = scratch("full-disk");
    let (store, _) = finished(&dir, "s.sqlite", &[]);
    let s = store.display().to_string();
    // The report's size, from one written to the ordinary disk.
    let probe = dir.join("probe");
    let o = cmd(&["report", &s, "--out", &probe.display().to_string()]);
    assert!(o.status.success(), "{}", text(&o));
    let mut sizes: Vec<u64> = std::fs::read_dir(&probe)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .collect();
    sizes.sort();
    let page = 4096;
    let pages = |n: u64| n.div_ceil(page) * page;
    let total: u64 = sizes.iter().map(|&n| pages(n)).sum();
    let largest = *sizes.last().unwrap();
    assert!(largest > 4 * page, "the largest file has {largest} bytes");
    let disk = dir.join("disk");
    let _mount = Mount::new(
        &[
            "-t",
            "tmpfs",
            "-o",
            &format!("size={}", 2 * total + 64 * page),
            "tmpfs",
        ],
        &disk,
    )
    .expect("root mounts a tmpfs");
    let out = disk.join("report");
    let o = cmd(&["report", &s, "--out", &out.display().to_string()]);
    assert!(o.status.success(), "{}", text(&o));
    let old = files(&out);
    // Fill the disk, leaving room for every file but the largest: a writer that replaced the
    // files one by one would put some new ones beside old ones.
    let room = total - pages(largest);
    std::fs::write(disk.join("reserve"), vec![7u8; room as usize]).unwrap();
    {
        use std::io::Write;
        let mut filler = std::fs::File::create(disk.join("filler")).unwrap();
        let chunk = vec![0u8; page as usize];
        while filler.write_all(&chunk).is_ok() {}
    }
    std::fs::remove_file(disk.join("reserve")).unwrap();
    // A second later, so that the new report's time differs from the old one's.
    std::thread::sleep(Duration::from_millis(1100));
    let o = cmd(&["report", &s, "--out", &out.display().to_string()]);
    assert_eq!(code(&o), exit(Exit::Io), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("No space left"), "{err}");
    assert_eq!(files(&out), old, "the old report is whole and unchanged");
    assert_eq!(names(&disk), ["filler", "report"], "no leftovers");
    // With room again, the new report replaces the old one whole.
    std::fs::remove_file(disk.join("filler")).unwrap();
    let o = cmd(&["report", &s, "--out", &out.display().to_string()]);
    assert!(o.status.success(), "{}", text(&o));
    assert_ne!(files(&out), old);
    assert_eq!(names(&disk), ["report"], "no leftovers");
}

#[test]
fn a_report_folder_holding_other_files_is_not_replaced() {
    let dir = scratch("foreign-out");
    let (store, _) = finished(&dir, "s.sqlite", &[]);
    let out = dir.join("mine");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "my notes").unwrap();
    let o = cmd(&[
        "report",
        &store.display().to_string(),
        "--out",
        &out.display().to_string(),
    ]);
    assert_eq!(code(&o), exit(Exit::BadInput), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("notes.txt"),
        "{}",
        text(&o)
    );
    assert_eq!(names(&out), ["notes.txt"]);
}

/// A process id that is not alive: a process that ran and was reaped.
fn dead_pid() -> u32 {
    let mut c = Command::new("true").spawn().unwrap();
    let pid = c.id();
    c.wait().unwrap();
    pid
}

#[test]
fn leftovers_of_a_killed_creation_are_cleaned_but_not_a_live_creators() {
    let dir = scratch("leftovers");
    let mut live = Command::new("sleep").arg("120").spawn().unwrap();
    let dead = dead_pid();
    let mut leftovers = Vec::new();
    for (pid, n) in [(dead, 11), (live.id(), 12)] {
        for suffix in ["", "-journal"] {
            let p = dir.join(format!(".s.sqlite.creating-{pid}-{n}{suffix}"));
            std::fs::write(&p, b"half a store").unwrap();
            leftovers.push((pid, p));
        }
    }
    // Another store's leftovers in the same folder are not this store's business.
    let other = dir.join(format!(".t.sqlite.creating-{dead}-13"));
    std::fs::write(&other, b"x").unwrap();
    let store = dir.join("s.sqlite");
    let o = run(&small(&quick(), &store, &["--workers", "2", "--no-report"]));
    live.kill().unwrap();
    live.wait().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    for (pid, p) in &leftovers {
        assert_eq!(p.exists(), *pid != dead, "{}", p.display());
    }
    assert!(other.exists());
}

/// A Python 3 with numpy and pandas: `python3`, else Debian's `/usr/bin/python3` (a pyenv or
/// virtualenv `python3` may lack them).
fn python_with_pandas() -> Option<&'static str> {
    ["python3", "/usr/bin/python3"].into_iter().find(|exe| {
        Command::new(exe)
            .args(["-c", "import numpy, pandas"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    })
}

/// docs/store.md's pandas snippet, run as written on a finished quick sweep: the blob
/// encodings it decodes are those the store writes (every bitset's count matches its bits,
/// its own assertion), and it prints what it says.
#[test]
fn the_pandas_snippet_of_the_docs_reads_a_store() {
    let Some(python) = python_with_pandas() else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set: this test needs python3 with numpy and pandas (python3-pandas)"
        );
        eprintln!("skipped: no python3 with numpy and pandas");
        return;
    };
    let docs = std::fs::read_to_string(indoor_tests::repo_file("docs/store.md")).unwrap();
    let start = docs.find("```python\n").expect("a python block") + "```python\n".len();
    let snippet = &docs[start..start + docs[start..].find("```").unwrap()];
    assert!(snippet.contains("runs/quick.sqlite"), "{snippet}");
    let dir = scratch("pandas");
    let (store, _) = finished(&dir, "quick.sqlite", &[]);
    let script = snippet.replace("runs/quick.sqlite", &store.display().to_string());
    let o = Command::new(python).args(["-c", &script]).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let jobs = indoor_tests::jobs_done(&store);
    assert!(
        out.lines()
            .any(|l| l.split_whitespace().collect::<Vec<_>>() == ["done", &jobs.to_string()]),
        "no `done {jobs}` line in:\n{out}"
    );
    assert!(
        out.contains("mean training return of the last block:"),
        "{out}"
    );
    assert!(out.contains("v3/random/0.5"), "{out}");
}

fn set_meta(store: &Path, key: &str, value: Option<&str>) {
    let conn = rusqlite::Connection::open(store).unwrap();
    conn.execute("DELETE FROM meta WHERE key = ?1", [key])
        .unwrap();
    if let Some(v) = value {
        conn.execute("INSERT INTO meta (key, value) VALUES (?1, ?2)", [key, v])
            .unwrap();
    }
}

/// The `r_star` column of a report's summary.csv, one value a row.
fn r_stars_of(report: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(report.join("summary.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = header.iter().position(|h| *h == "r_star").unwrap();
    // The comparison names hold no comma; the target names neither.
    lines
        .map(|l| l.split(',').nth(at).unwrap().to_string())
        .collect()
}

/// Kept R* with the checksum an indoor writes beside it (`meta.optimal_returns_checksum`,
/// docs/store.md), as someone who knows the format would keep an edited value.
fn set_kept_optimal(store: &Path, text: &str) {
    let mut h = blake3::Hasher::new();
    h.update(b"indoor-optimal-returns\0");
    h.update(text.as_bytes());
    set_meta(store, "optimal_returns", Some(text));
    set_meta(
        store,
        "optimal_returns_checksum",
        Some(h.finalize().to_hex().as_str()),
    );
}

/// The sweep keeps R*, the targets' optimal returns, in its store (`meta.optimal_returns`,
/// under a checksum), and the report reads them instead of solving them: the report is the one
/// that solves them (the key removed), a kept value is the one shown, values of another sweep
/// are not used, and the digest does not see them. An edited value (its checksum not
/// recomputed), one outside what the rewards allow, or one that does not parse is damage:
/// named by `status --check` and the report (exit 2, no report), and solved again by
/// `indoor run --rerun-damaged` (issue 20, item 3).
#[test]
fn the_sweep_keeps_its_optimal_returns_for_the_report() {
    let dir = scratch("optimal-returns");
    let (store, digest_kept) = finished(&dir, "kept.sqlite", &[]);
    let kept = meta(&store, "optimal_returns").expect("the sweep keeps R*");
    assert!(meta(&store, "optimal_returns_checksum").is_some());
    let report = |store: &Path, name: &str| -> Output {
        let out = dir.join(name);
        cmd(&[
            "report",
            &store.display().to_string(),
            "--out",
            &out.display().to_string(),
        ])
    };
    let files = |name: &str| {
        ["summary.csv", "curves.csv", "claims.csv"]
            .map(|f| std::fs::read_to_string(dir.join(name).join(f)).unwrap())
    };
    assert!(report(&store, "r-kept").status.success());

    // Solved by the report itself: the same files, the same digest.
    let solved = dir.join("solved.sqlite");
    std::fs::copy(&store, &solved).unwrap();
    set_meta(&solved, "optimal_returns", None);
    assert_eq!(digest(&solved), digest_kept);
    assert!(report(&solved, "r-solved").status.success());
    assert_eq!(files("r-kept"), files("r-solved"));
    let truth = r_stars_of(&dir.join("r-solved"));
    assert!(truth.iter().any(|r| !r.is_empty()), "{truth:?}");

    // The kept values are what the report shows: one changed (its checksum too) shows changed.
    let mut stored: serde_json::Value = serde_json::from_str(&kept).unwrap();
    let values = stored["values"].as_array_mut().unwrap();
    assert!(!values.is_empty());
    let first = values[0]["r_star"].as_f64().unwrap();
    values[0]["r_star"] = serde_json::json!(first + 1000.0);
    let changed = serde_json::to_string(&stored).unwrap();
    set_kept_optimal(&solved, &changed);
    assert!(report(&solved, "r-changed").status.success());
    let shown = r_stars_of(&dir.join("r-changed"));
    assert_ne!(shown, truth);
    assert!(
        shown
            .iter()
            .any(|r| r.parse::<f64>().is_ok_and(|x| x == first + 1000.0)),
        "{shown:?}"
    );

    // Values of another sweep (fingerprint) are not used.
    let mut other = stored.clone();
    other["fingerprint"] = serde_json::json!("0123456789abcdef0123456789abcdef");
    set_kept_optimal(&solved, &serde_json::to_string(&other).unwrap());
    assert!(report(&solved, "r-other").status.success());
    assert_eq!(r_stars_of(&dir.join("r-other")), truth);

    // Damage: edited without the checksum, beyond the rewards' bounds, not parsing.
    let mut huge = stored.clone();
    huge["values"][0]["r_star"] = serde_json::json!(1e308);
    let edited = kept.replacen(&format!("{first}"), &format!("{}", first + 1.0), 1);
    assert_ne!(edited, kept);
    let huge = serde_json::to_string(&huge).unwrap();
    for name in ["edited", "huge", "garbled"] {
        let p = dir.join(format!("{name}.sqlite"));
        std::fs::copy(&store, &p).unwrap();
        match name {
            "edited" => set_meta(&p, "optimal_returns", Some(&edited)),
            "huge" => set_kept_optimal(&p, &huge),
            _ => set_kept_optimal(&p, "{\"solver\": 1, \"values\": 3"),
        }
        let o = report(&p, &format!("r-{name}"));
        assert_eq!(code(&o), Some(2), "{name}: {}", text(&o));
        assert!(
            text(&o).contains("meta.optimal_returns") && text(&o).contains("damaged"),
            "{name}: {}",
            text(&o)
        );
        assert!(!dir.join(format!("r-{name}")).exists(), "{name}");
        let o = cmd(&["status", &p.display().to_string(), "--check"]);
        assert_eq!(code(&o), Some(2), "{name}: {}", text(&o));
        assert!(
            text(&o).contains("meta.optimal_returns"),
            "{name}: {}",
            text(&o)
        );
        if name == "edited" {
            // The repair solves them again: the report shows the truth.
            let o = run(&small(
                &quick(),
                &p,
                &["--workers", "2", "--no-report", "--rerun-damaged"],
            ));
            assert!(o.status.success(), "{}", text(&o));
            assert_eq!(meta(&p, "optimal_returns").as_deref(), Some(kept.as_str()));
            assert!(report(&p, "r-repaired").status.success());
            assert_eq!(r_stars_of(&dir.join("r-repaired")), truth);
        }
    }
}
