//! Sweeps end to end: real `indoor` and `indoor-worker` processes, real iceoryx2, real
//! SQLite. Faults and resumes are compared by the store's digest.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::Duration;

use indoor_core::exit::Exit;
use indoor_tests::{
    SLOW_SWEEP, children, digest, jobs_done as done, kill, meta, quick, spawn as spawn_exe, status,
    text, wait_until,
};

/// The quick sweep shrunk to test size, stored at `store`.
fn small(store: &Path, extra: &[&str]) -> Vec<String> {
    indoor_tests::small_run(&quick(), store, extra)
}

fn indoor() -> PathBuf {
    indoor_tests::indoor()
}

/// A fresh folder for one test's stores and reports.
fn scratch(name: &str) -> PathBuf {
    indoor_tests::scratch("sweep", name)
}

fn run(args: &[String]) -> Output {
    indoor_tests::run(&indoor(), args)
}

fn spawn(args: &[String]) -> Child {
    spawn_exe(&indoor(), args)
}

/// The reference: the small sweep with 2 workers, uninterrupted.
fn reference(dir: &Path, extra: &[&str]) -> String {
    let store = dir.join("reference.sqlite");
    let mut args = vec!["--workers", "2", "--no-report"];
    args.extend_from_slice(extra);
    let o = run(&small(&store, &args));
    assert!(o.status.success(), "{}", text(&o));
    digest(&store)
}

#[test]
fn quick_sweep_end_to_end_with_two_workers() {
    let dir = scratch("e2e");
    let store = dir.join("quick.sqlite");
    let o = run(&small(&store, &["--workers", "2"]));
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let report = out
        .lines()
        .find_map(|l| l.strip_prefix("report: "))
        .expect("prints the report path");
    assert!(Path::new(report).is_file(), "{report}");
    let s = status(&store);
    assert!(s.contains("finished"), "{s}");
    assert!(s.contains("0 leased, 0 pending, 0 failed"), "{s}");
    // Running it again finds everything done and redoes nothing.
    let again = run(&small(&store, &["--workers", "2", "--no-report"]));
    assert!(again.status.success(), "{}", text(&again));
    assert!(
        String::from_utf8_lossy(&again.stderr).contains("resuming"),
        "{}",
        text(&again)
    );
}

#[test]
fn digest_is_the_same_for_one_and_three_workers() {
    let dir = scratch("workers");
    let want = reference(&dir, &[]);
    for n in ["1", "3"] {
        let store = dir.join(format!("w{n}.sqlite"));
        let o = run(&small(&store, &["--workers", n, "--no-report"]));
        assert!(o.status.success(), "{}", text(&o));
        assert_eq!(digest(&store), want, "{n} workers");
    }
}

#[test]
fn killed_workers_lose_nothing() {
    let dir = scratch("sigkill-worker");
    let want = reference(&dir, SLOW_SWEEP);
    let store = dir.join("killed.sqlite");
    let child = spawn(&small(
        &store,
        &[&["--workers", "2", "--no-report"], SLOW_SWEEP].concat(),
    ));
    let pid = child.id();
    assert!(
        wait_until(Duration::from_secs(20), || children(pid).len() == 2),
        "workers started"
    );
    std::thread::sleep(Duration::from_millis(300));
    for w in children(pid) {
        kill(w, "KILL");
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    // The kills landed mid-job: jobs went back to the queue.
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("back to the queue"),
        "{}",
        text(&o)
    );
    assert_eq!(digest(&store), want);
}

#[test]
fn a_killed_sweep_resumes_to_the_same_digest() {
    let dir = scratch("sigkill-all");
    let want = reference(&dir, SLOW_SWEEP);
    let store = dir.join("resumed.sqlite");
    let child = spawn(&small(
        &store,
        &[&["--workers", "2", "--no-report"], SLOW_SWEEP].concat(),
    ));
    let pgid = child.id() as i32;
    assert!(
        wait_until(Duration::from_secs(30), || done(&store) >= 1),
        "some jobs done"
    );
    // The whole process group: coordinator and workers.
    kill(-pgid, "KILL");
    let o = child.wait_with_output().unwrap();
    assert!(!o.status.success());
    let o = run(&small(
        &store,
        &[&["--workers", "2", "--no-report"], SLOW_SWEEP].concat(),
    ));
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("resuming"),
        "{}",
        text(&o)
    );
    assert_eq!(digest(&store), want);
    // R*, lost with the killed session, is solved by the one that finishes the sweep.
    let kept = meta(&store, "optimal_returns").expect("the finished sweep keeps R*");
    assert_eq!(
        Some(kept),
        meta(&dir.join("reference.sqlite"), "optimal_returns")
    );
}

#[test]
fn two_sweeps_run_side_by_side() {
    let dir = scratch("two");
    let (a, b) = (dir.join("a.sqlite"), dir.join("b.sqlite"));
    let first = spawn(&small(&a, &["--workers", "1", "--no-report"]));
    let second = spawn(&small(
        &b,
        &["--workers", "1", "--no-report", "--set", "sweep_seed=7"],
    ));
    for c in [first, second] {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", text(&o));
    }
    assert_ne!(
        digest(&a),
        digest(&b),
        "another sweep seed gives other results"
    );
}

#[test]
fn a_job_that_keeps_failing_is_recorded_and_the_sweep_goes_on() {
    let dir = scratch("failing");
    let store = dir.join("failing.sqlite");
    let o = run(&small(
        &store,
        &[
            "--workers",
            "2",
            "--no-report",
            "--worker-arg=--test-fail-seed",
            "--worker-arg=0",
        ],
    ));
    assert_eq!(
        o.status.code(),
        Some(Exit::JobsFailed.code().into()),
        "{}",
        text(&o)
    );
    let s = status(&store);
    // Seed 0 sits in one job per layout: v2, v3, p1, b1, b3.
    assert!(s.contains(", 5 failed"), "{s}");
    assert!(s.contains("injected failure"), "{s}");
}

#[test]
fn a_hung_worker_is_killed_when_its_lease_runs_out() {
    let dir = scratch("hung");
    let store = dir.join("hung.sqlite");
    let args = small(
        &store,
        &[
            "--workers",
            "2",
            "--no-report",
            "--lease-seconds",
            "1",
            "--max-attempts",
            "2",
            "--worker-arg=--test-hang-seed",
            "--worker-arg=0",
        ],
    );
    let o = run(&args);
    assert_eq!(
        o.status.code(),
        Some(Exit::JobsFailed.code().into()),
        "{}",
        text(&o)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no result within the lease"), "{err}");
    assert!(status(&store).contains(", 5 failed"));
}

/// Jobs of several seconds (24 seeds a job, 600 blocks: 1 to 7 s each on this machine), of
/// runs of tens of milliseconds: each run is followed by a `should_stop` poll, which sends the
/// heartbeats.
const LONG_JOBS: &[&str] = &[
    "--set",
    "seeds=24",
    "--set",
    "seeds_per_job=24",
    "--set",
    "protocol.blocks=600",
];

#[test]
fn jobs_longer_than_the_lease_keep_their_workers_by_heartbeats() {
    let dir = scratch("long-jobs");
    let store = dir.join("long.sqlite");
    let mut args = vec!["--workers", "2", "--no-report", "--lease-seconds", "1"];
    args.extend_from_slice(LONG_JOBS);
    let o = run(&small(&store, &args));
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    for fault in [
        "within the lease",
        "died",
        "back to the queue",
        "not renewed",
        "giving up",
    ] {
        assert!(!err.contains(fault), "{fault:?} in:\n{err}");
    }
    // Every job done on its first attempt, and some took several leases.
    let db = rusqlite::Connection::open(&store).unwrap();
    let jobs: Vec<(String, u32, f64, Option<String>)> = db
        .prepare("SELECT state, attempts, seconds, last_error FROM jobs")
        .unwrap()
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(jobs.len(), 5);
    for (state, attempts, _, error) in &jobs {
        assert_eq!(
            (state.as_str(), *attempts, error),
            ("done", 0, &None),
            "{jobs:?}"
        );
    }
    let longest = jobs.iter().map(|j| j.2).fold(0.0, f64::max);
    assert!(longest >= 3.0, "the longest job took {longest} s: {jobs:?}");
    drop(db);
    assert_eq!(digest(&store), reference(&dir, LONG_JOBS));
}

#[test]
fn a_changed_config_is_refused_with_the_keys_that_differ() {
    let dir = scratch("changed");
    let store = dir.join("c.sqlite");
    let o = run(&small(&store, &["--workers", "1", "--no-report"]));
    assert!(o.status.success(), "{}", text(&o));
    let o = run(&small(
        &store,
        &[
            "--workers",
            "1",
            "--no-report",
            "--set",
            "protocol.max_steps=500",
        ],
    ));
    assert_eq!(
        o.status.code(),
        Some(Exit::ConfigChanged.code().into()),
        "{}",
        text(&o)
    );
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("protocol.max_steps"),
        "{}",
        text(&o)
    );
}

#[test]
fn a_store_that_is_not_ours_is_never_touched() {
    let dir = scratch("foreign");
    for (name, bytes) in [
        ("garbage.sqlite", b"this is not a database at all".to_vec()),
        ("empty-ish.sqlite", vec![0u8; 4096]),
    ] {
        let store = dir.join(name);
        std::fs::write(&store, &bytes).unwrap();
        let o = run(&small(&store, &["--workers", "1", "--no-report"]));
        assert_eq!(
            o.status.code(),
            Some(Exit::BadInput.code().into()),
            "{}",
            text(&o)
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.starts_with("error: ") && err.contains(name), "{err}");
        assert_eq!(std::fs::read(&store).unwrap(), bytes, "{name} unchanged");
    }
}

#[test]
fn spoiled_results_are_refused_and_nothing_is_lost() {
    let dir = scratch("spoiled");
    let want = reference(&dir, &[]);
    for how in ["garbage", "truncated"] {
        let store = dir.join(format!("{how}.sqlite"));
        let spoil = format!("--worker-arg=--test-spoil-first-result={how}");
        let o = run(&small(&store, &["--workers", "2", "--no-report", &spoil]));
        assert!(o.status.success(), "{}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("sent an unreadable result"), "{how}: {err}");
        assert_eq!(digest(&store), want, "{how}");
    }
}

#[test]
fn a_worker_of_another_protocol_version_is_refused_and_the_sweep_completes() {
    let dir = scratch("version");
    let want = reference(&dir, SLOW_SWEEP);
    let store = dir.join("v.sqlite");
    let (mut child, id, stderr) = spawn_with_id(&small(
        &store,
        &[&["--workers", "1", "--no-report"], SLOW_SWEEP].concat(),
    ));
    let worker = indoor_tests::worker();
    let bad = Command::new(worker)
        .args([
            "--sweep",
            &id,
            "--worker-id",
            "old",
            "--demo-wire-version",
            "99",
            "--connect-timeout",
            "10",
        ])
        .output()
        .unwrap();
    assert_eq!(
        bad.status.code(),
        Some(Exit::Refused.code().into()),
        "{}",
        text(&bad)
    );
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("99"),
        "{}",
        text(&bad)
    );
    let log = rest(stderr);
    assert!(child.wait().unwrap().success(), "{log}");
    assert_eq!(digest(&store), want);
}

/// A worker built with another version of the lockstep engine (a stale binary beside a
/// rebuilt coordinator) computes other numbers: its results are refused, naming both
/// versions, it is served no more, and the sweep completes with the results of its own
/// workers.
#[test]
fn a_worker_of_another_lockstep_engine_is_refused_and_its_results_never_kept() {
    let dir = scratch("engine-version");
    let lockstep: Vec<&str> = [SLOW_SWEEP, &["--set", "protocol.engine=\"lockstep\""]].concat();
    let want = reference(&dir, &lockstep);
    let store = dir.join("e.sqlite");
    let (mut child, id, stderr) = spawn_with_id(&small(
        &store,
        &[&["--workers", "1", "--no-report"], &lockstep[..]].concat(),
    ));
    let stale = Command::new(indoor_tests::worker())
        .args([
            "--sweep",
            &id,
            "--worker-id",
            "stale",
            "--test-engine-version",
            "lockstep-0",
            "--connect-timeout",
            "10",
        ])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&stale.stderr);
    assert_eq!(
        stale.status.code(),
        Some(Exit::Refused.code().into()),
        "{}",
        text(&stale)
    );
    let ours = indoor_core::run::lockstep::ENGINE_VERSION;
    assert!(
        said.contains(&format!(
            "runs the lockstep engine lockstep-0, this sweep's is {ours}"
        )),
        "{said}"
    );
    let log = rest(stderr);
    assert!(child.wait().unwrap().success(), "{log}");
    assert!(log.contains("lockstep-0"), "{log}");
    assert_eq!(digest(&store), want);
}

/// Starts a sweep and returns it with its id (read from its first line on stderr) and the
/// reader of the rest of its stderr.
fn spawn_with_id(
    args: &[String],
) -> (Child, String, std::io::BufReader<std::process::ChildStderr>) {
    use std::io::BufRead;
    let mut child = spawn(args);
    let mut stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut first = String::new();
    stderr.read_line(&mut first).unwrap();
    let id = first
        .strip_prefix("sweep ")
        .and_then(|l| l.split(':').next())
        .expect("the sweep id")
        .to_string();
    (child, id, stderr)
}

fn rest(stderr: std::io::BufReader<std::process::ChildStderr>) -> String {
    use std::io::BufRead;
    stderr
        .lines()
        .map_while(Result::ok)
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn workers_started_by_hand_serve_a_sweep() {
    let dir = scratch("by-hand");
    let want = reference(&dir, &[]);
    let store = dir.join("h.sqlite");
    let (mut child, id, stderr) = spawn_with_id(&small(&store, &["--workers", "0", "--no-report"]));
    let worker = indoor_tests::worker();
    let workers: Vec<Child> = (0..2)
        .map(|i| {
            Command::new(&worker)
                .args(["--sweep", &id, "--worker-id", &format!("hand{i}")])
                .spawn()
                .unwrap()
        })
        .collect();
    let status = child.wait().unwrap();
    let log = rest(stderr);
    assert!(status.success(), "{log}");
    for mut w in workers {
        assert!(
            w.wait().unwrap().success(),
            "a worker exits 0 when told to shut down"
        );
    }
    assert_eq!(digest(&store), want);
}

#[test]
fn ctrl_c_finishes_the_jobs_in_flight_and_resumes_later() {
    let dir = scratch("ctrl-c");
    let want = reference(&dir, SLOW_SWEEP);
    for signals in [1, 2] {
        let store = dir.join(format!("c{signals}.sqlite"));
        let args = small(
            &store,
            &[&["--workers", "2", "--no-report"], SLOW_SWEEP].concat(),
        );
        let (mut child, _, stderr) = spawn_with_id(&args);
        assert!(
            wait_until(Duration::from_secs(30), || done(&store) >= 1),
            "some jobs done"
        );
        // As a terminal's Ctrl-C: the whole process group.
        let pgid = -(child.id() as i32);
        kill(pgid, "INT");
        if signals == 2 {
            std::thread::sleep(Duration::from_millis(100));
            kill(pgid, "INT");
        }
        let status = child.wait().unwrap();
        let log = rest(stderr);
        assert_eq!(
            status.code(),
            Some(Exit::Interrupted.code().into()),
            "{signals} signal(s): {log}"
        );
        let expected = if signals == 1 {
            "finishing the jobs in flight"
        } else {
            "stopping now"
        };
        assert!(log.contains(expected), "{log}");
        let o = run(&args);
        assert!(o.status.success(), "{}", text(&o));
        assert_eq!(digest(&store), want, "{signals} signal(s)");
    }
}
