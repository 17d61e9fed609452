//! Hardening (issue 9): each test reproduces one defect with real `indoor` and `indoor-worker`
//! processes, real iceoryx2 and real SQLite, and checks the fix. Faults are compared by the
//! store's digest against the same sweep run without them.
//!
//! | item | tests |
//! |---|---|
//! | worker identity | `a_duplicate_worker_id_is_refused_and_no_job_fails`, `a_hand_started_worker_named_w1_does_not_collide_with_local_workers`, `a_restarted_coordinator_accepts_the_old_workers_results` |
//! | one bad worker | `local_workers_whose_results_are_refused_are_stopped_and_fail_no_job`, `a_hand_started_worker_whose_results_are_refused_is_no_longer_served` |
//! | size limits | `a_sweep_too_large_to_plan_is_refused_before_allocating`, `train_refuses_more_seeds_than_it_can_hold` |
//! | unwinnable layouts | `unwinnable_layouts_are_refused_with_the_cell_that_makes_them_so` |
//! | leftovers | `clean_removes_a_killed_sweeps_files_and_keeps_a_live_ones`, `a_worker_that_found_no_coordinator_leaves_no_file`, `run_removes_the_files_of_a_killed_sweep_at_start_up` |
//! | messages | `set_errors_name_only_the_offending_override`, `a_store_folder_under_a_file_names_the_file`, `a_flood_of_bad_frames_is_logged_a_few_times` |

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

use indoor_bus::raw::{RawClient, request_frame};
use indoor_bus::{NodeLiveness, list_nodes, sweep_config};
use indoor_core::exit::Exit;
use indoor_tests::{
    children, digest, jobs_done as done, kill, quick, status as store_status, text, wait_until,
};

fn indoor() -> PathBuf {
    indoor_tests::indoor()
}

fn scratch(name: &str) -> PathBuf {
    indoor_tests::scratch("harden", name)
}

/// The quick sweep at `store`, shrunk or slowed by `sets` (`KEY=VALUE` overrides).
fn sweep_args(store: &Path, sets: &[&str], extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = vec![
        "run".into(),
        quick().display().to_string(),
        "--set".into(),
        format!("store={}", store.display()),
    ];
    for s in sets {
        args.push("--set".into());
        args.push(s.to_string());
    }
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// 5 layouts × 3 jobs of 2 seeds: a few seconds.
const SMALL: &[&str] = &["seeds=6", "seeds_per_job=2", "protocol.blocks=6"];
/// 5 layouts × 4 jobs of 5 seeds at 60 blocks: long enough for workers to overlap.
const SLOW: &[&str] = &["seeds=20", "seeds_per_job=5", "protocol.blocks=60"];

fn run(args: &[String]) -> Output {
    indoor_tests::run(&indoor(), args)
}

fn code(o: &Output) -> Option<i32> {
    o.status.code()
}

/// The digest of a sweep run with two local workers and no fault, computed once per test
/// process for each set of overrides.
fn reference(sets: &'static [&'static str]) -> String {
    static SMALL_REF: OnceLock<String> = OnceLock::new();
    static SLOW_REF: OnceLock<String> = OnceLock::new();
    let cell = if std::ptr::eq(sets, SMALL) {
        &SMALL_REF
    } else {
        &SLOW_REF
    };
    cell.get_or_init(|| {
        let dir = scratch(&format!("reference-{}", sets.len() + sets[0].len()));
        let store = dir.join("reference.sqlite");
        let (status, log) = run_sweep(&sweep_args(
            &store,
            sets,
            &["--workers", "2", "--no-report"],
        ));
        assert!(status.success(), "{log}");
        digest(&store)
    })
    .clone()
}

/// `indoor run` removes the files of dead sweeps when it starts, and so may any test's sweep
/// while another test has a killed sweep's files in hand: the tests that look at leftovers
/// hold this lock, and every sweep started here takes it until its coordinator is up.
static STARTS: Mutex<()> = Mutex::new(());

fn start_lock() -> MutexGuard<'static, ()> {
    STARTS.lock().unwrap_or_else(|e| e.into_inner())
}

/// A started sweep: its process, its id (from its `sweep ID: ...` line on stderr) and a
/// thread collecting all of its stderr.
struct Started {
    child: Child,
    id: Option<String>,
    log: std::thread::JoinHandle<String>,
}

impl Started {
    fn id(&self) -> String {
        self.id.clone().expect("the sweep printed its id")
    }

    /// Waits for the end: the exit status and the whole stderr.
    fn finish(mut self) -> (std::process::ExitStatus, String) {
        let status = self.child.wait().unwrap();
        (status, self.log.join().unwrap())
    }
}

/// Starts `indoor` with `args` (a sweep) and returns once it printed its sweep id (its
/// start-up clean-up is over then) or ended. The caller holds [`STARTS`].
fn start_held(args: &[String]) -> Started {
    use std::io::BufRead;
    let mut child = indoor_tests::spawn(&indoor(), args);
    let mut stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut seen = String::new();
    let mut id = None;
    loop {
        let mut line = String::new();
        if stderr.read_line(&mut line).unwrap_or(0) == 0 {
            break;
        }
        seen.push_str(&line);
        if let Some(rest) = line.strip_prefix("sweep ") {
            id = rest.split([':', ' ']).next().map(str::to_string);
            break;
        }
    }
    let log = std::thread::spawn(move || {
        use std::io::Read;
        let _ = stderr.read_to_string(&mut seen);
        seen
    });
    Started { child, id, log }
}

/// [`start_held`], taking [`STARTS`] for the start.
fn start(args: &[String]) -> Started {
    let _starting = start_lock();
    start_held(args)
}

/// Runs a sweep to its end: (exit status, stderr).
fn run_sweep(args: &[String]) -> (std::process::ExitStatus, String) {
    start(args).finish()
}

fn worker(sweep: &str, id: &str, extra: &[&str]) -> Child {
    Command::new(indoor_tests::worker())
        .args([
            "--sweep",
            sweep,
            "--worker-id",
            id,
            "--connect-timeout",
            "20",
        ])
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Is a node of this name alive in the sweep?
fn node_alive(sweep: &str, name: &str) -> bool {
    indoor_bus::quiet_iceoryx2_logs();
    list_nodes(&sweep_config(sweep).unwrap())
        .unwrap_or_default()
        .iter()
        .any(|n| n.name == name && n.liveness == NodeLiveness::Alive)
}

/// The sweep's files in /dev/shm.
fn shm_files(sweep: &str) -> Vec<String> {
    let prefix = indoor_bus::names::shm_prefix(sweep);
    let mut out: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect();
    out.sort();
    out
}

// --- 1. worker identity ------------------------------------------------------------------

#[test]
fn a_duplicate_worker_id_is_refused_and_no_job_fails() {
    let want = reference(SLOW);
    let dir = scratch("duplicate-id");
    let store = dir.join("d.sqlite");
    let sweep = start(&sweep_args(
        &store,
        SLOW,
        &["--workers", "0", "--no-report", "--max-attempts", "1"],
    ));
    let id = sweep.id();
    let first = worker(&id, "dup", &[]);
    assert!(
        wait_until(Duration::from_secs(60), || done(&store) >= 1),
        "the first worker serves"
    );
    // Same id, another process, while the first is alive and holds a job.
    let second = worker(&id, "dup", &[]);
    let (status, log) = sweep.finish();
    let outputs: Vec<Output> = [first, second]
        .into_iter()
        .map(|w| w.wait_with_output().unwrap())
        .collect();
    assert!(status.success(), "{log}");
    let refused: Vec<&Output> = outputs
        .iter()
        .filter(|o| code(o) == Some(Exit::Refused.code().into()))
        .collect();
    assert_eq!(refused.len(), 1, "exactly one is refused: {log}");
    let why = String::from_utf8_lossy(&refused[0].stderr);
    assert!(
        why.contains("worker id \"dup\" is in use by another live worker"),
        "{why}"
    );
    assert!(store_status(&store).contains(", 0 failed"), "{log}");
    assert_eq!(digest(&store), want);
}

#[test]
fn a_hand_started_worker_named_w1_does_not_collide_with_local_workers() {
    let want = reference(SLOW);
    let dir = scratch("w1");
    let store = dir.join("w1.sqlite");
    let sweep = start(&sweep_args(
        &store,
        SLOW,
        &["--workers", "1", "--no-report", "--max-attempts", "1"],
    ));
    let hand = worker(&sweep.id(), "w1", &[]);
    let (status, log) = sweep.finish();
    let hand = hand.wait_with_output().unwrap();
    assert!(status.success(), "{log}");
    assert!(hand.status.success(), "{}", text(&hand));
    assert!(store_status(&store).contains(", 0 failed"), "{log}");
    assert_eq!(digest(&store), want);
}

#[test]
fn a_restarted_coordinator_accepts_the_old_workers_results() {
    let want = reference(SLOW);
    let dir = scratch("restart");
    let store = dir.join("r.sqlite");
    let args = sweep_args(
        &store,
        SLOW,
        &["--workers", "2", "--no-report", "--max-attempts", "1"],
    );
    let mut first = start(&args);
    assert!(
        wait_until(Duration::from_secs(60), || done(&store) >= 1),
        "some jobs done"
    );
    let old_workers = children(first.child.id());
    assert_eq!(old_workers.len(), 2);
    // The coordinator alone: its workers go on with their jobs and deliver them to the
    // next coordinator.
    kill(first.child.id() as i32, "KILL");
    first.child.wait().unwrap();
    let (status, log) = run_sweep(&args);
    for w in old_workers {
        // Told to shut down by the new coordinator, or gone already.
        let _ = Command::new("kill")
            .args(["-KILL", &w.to_string()])
            .status();
    }
    assert!(status.success(), "{log}");
    assert!(!log.contains("with a result for job"), "{log}");
    assert!(store_status(&store).contains(", 0 failed"), "{log}");
    assert_eq!(digest(&store), want);
}

// --- 2. one bad worker -------------------------------------------------------------------

#[test]
fn local_workers_whose_results_are_refused_are_stopped_and_fail_no_job() {
    let want = reference(SMALL);
    let dir = scratch("echo-local");
    let store = dir.join("e.sqlite");
    let started = Instant::now();
    let (status, err) = run_sweep(&sweep_args(
        &store,
        SMALL,
        &[
            "--workers",
            "2",
            "--no-report",
            "--max-attempts",
            "1",
            "--worker-arg=--demo-echo",
        ],
    ));
    assert_eq!(
        status.code(),
        Some(Exit::Interrupted.code().into()),
        "{err}"
    );
    assert!(err.contains("refused 3 results"), "{err}");
    assert!(err.contains("every local worker was stopped"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(60));
    let s = store_status(&store);
    assert!(s.contains(", 0 failed"), "{s}");
    // Nothing was charged to the jobs: a good run resumes to the same results.
    let (status, err) = run_sweep(&sweep_args(
        &store,
        SMALL,
        &["--workers", "2", "--no-report"],
    ));
    assert!(status.success(), "{err}");
    assert_eq!(digest(&store), want);
}

#[test]
fn a_hand_started_worker_whose_results_are_refused_is_no_longer_served() {
    let want = reference(SLOW);
    let dir = scratch("echo-hand");
    let store = dir.join("e.sqlite");
    let sweep = start(&sweep_args(
        &store,
        SLOW,
        &["--workers", "1", "--no-report", "--max-attempts", "1"],
    ));
    let bad = worker(&sweep.id(), "echo", &["--demo-echo"]);
    let bad = bad.wait_with_output().unwrap();
    assert_eq!(
        code(&bad),
        Some(Exit::Refused.code().into()),
        "{}",
        text(&bad)
    );
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("no longer served"),
        "{}",
        text(&bad)
    );
    let (status, log) = sweep.finish();
    assert!(status.success(), "{log}");
    assert_eq!(log.matches("sent an unreadable result").count(), 3, "{log}");
    assert!(store_status(&store).contains(", 0 failed"), "{log}");
    assert_eq!(digest(&store), want);
}

// --- 3. size limits ----------------------------------------------------------------------

/// Runs `indoor` with its address space capped at 4 GiB and a time limit of 60 s, so a
/// command that allocates without bound fails fast instead of filling the machine.
fn run_capped(args: &[&str]) -> Output {
    let mut script = String::from("ulimit -v 4194304; exec \"$0\"");
    for i in 1..=args.len() {
        script.push_str(&format!(" \"${i}\""));
    }
    Command::new("timeout")
        .arg("60")
        .arg("sh")
        .arg("-c")
        .arg(script)
        .arg(indoor())
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

#[test]
fn a_sweep_too_large_to_plan_is_refused_before_allocating() {
    let quick = quick().display().to_string();
    let started = Instant::now();
    let o = run_capped(&["plan", &quick, "--set", "seeds=1000000"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(code(&o), Some(Exit::BadInput.code().into()), "{}", text(&o));
    assert!(err.contains("key `seeds` (from --set)"), "{err}");
    assert!(err.contains("at most 5,000,000 runs"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(10), "{err}");
    // `run` refuses it before making the store.
    let dir = scratch("too-large");
    let store = dir.join("big.sqlite");
    let o = run_capped(&[
        "run",
        &quick,
        "--set",
        &format!("store={}", store.display()),
        "--set",
        "seeds=1000000",
        "--workers",
        "1",
    ]);
    assert_eq!(code(&o), Some(Exit::BadInput.code().into()), "{}", text(&o));
    assert!(!store.exists());
    assert!(!dir.join("big.sqlite-wal").exists());
}

#[test]
fn train_refuses_more_seeds_than_it_can_hold() {
    let o = run_capped(&[
        "train",
        "v2",
        "--agent",
        "qlearning-boltzmann",
        "--seeds",
        "99999999999",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(code(&o), Some(Exit::BadInput.code().into()), "{}", text(&o));
    assert!(err.contains("--seeds 99999999999"), "{err}");
    assert!(err.contains("at most 100,000"), "{err}");
}

// --- 4. unwinnable layouts ---------------------------------------------------------------

#[test]
fn unwinnable_layouts_are_refused_with_the_cell_that_makes_them_so() {
    let dir = scratch("unwinnable");
    let cases: &[(&str, &str, &[&str], &str)] = &[
        (
            "food-walled-off.lay",
            "%%%%%%%\n%P G%.%\n%%%%%%%\n",
            &[],
            "food-walled-off.lay:2:6: the layout cannot be won: this food cannot be reached from PacMan (line 2, column 2) over open cells",
        ),
        (
            "pacman-walled-in.lay",
            "%%%%%%%\n%P%G .%\n%%%%%%%\n",
            &[],
            "pacman-walled-in.lay:2:2: the layout cannot be won: PacMan is walled in",
        ),
        (
            // The food is reachable, but only past the ghost in a one-cell corridor: the
            // rules (PacMan stepping onto the ghost loses) make every path end in a loss.
            "ghost-in-the-corridor.lay",
            "%%%%%%\n%P G.%\n%%%%%%\n",
            &[],
            "ghost-in-the-corridor.lay:2:5: the layout cannot be won: no reachable state has this food eaten",
        ),
        (
            "brick-boxed-in.lay",
            "%%%%%%%%%\n%%BBB%  %\n%%%%%%  %\n%       %\n%  _._  %\n%%%%%%%%%\n",
            &[],
            "brick-boxed-in.lay:2:3: the layout cannot be won: no reachable state has this brick destroyed",
        ),
    ];
    for (name, layout, extra, want) in cases {
        let path = dir.join(name);
        std::fs::write(&path, layout).unwrap();
        let mut args = vec!["mdp".to_string(), path.display().to_string()];
        args.extend(extra.iter().map(|s| s.to_string()));
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(
            code(&o),
            Some(Exit::BadInput.code().into()),
            "{name}: {}",
            text(&o)
        );
        assert!(err.contains(want), "{name}: {err}");
    }
}

// --- 5. leftovers ------------------------------------------------------------------------

/// Starts a sweep, waits until its coordinator is up, SIGKILLs its process group and
/// returns its id (its files stay behind). The caller holds [`STARTS`], so that no other
/// test's sweep removes them meanwhile.
fn killed_sweep(store: &Path, _held: &MutexGuard<'static, ()>) -> String {
    let mut sweep = start_held(&sweep_args(store, SLOW, &["--workers", "1", "--no-report"]));
    let id = sweep.id();
    assert!(
        wait_until(Duration::from_secs(30), || node_alive(
            &id,
            indoor_bus::names::COORDINATOR_NODE_NAME
        )),
        "the coordinator is up"
    );
    kill(-(sweep.child.id() as i32), "KILL");
    sweep.child.wait().unwrap();
    assert!(!shm_files(&id).is_empty(), "a killed sweep leaves files");
    id
}

#[test]
fn clean_removes_a_killed_sweeps_files_and_keeps_a_live_ones() {
    let dir = scratch("clean");
    let held = start_lock();
    // The live one first: starting it would clean the dead one's files.
    let live = start_held(&sweep_args(
        &dir.join("live.sqlite"),
        SMALL,
        &["--workers", "0", "--no-report"],
    ));
    let live_id = live.id();
    assert!(wait_until(Duration::from_secs(30), || node_alive(
        &live_id,
        indoor_bus::names::COORDINATOR_NODE_NAME
    )));
    let dead = killed_sweep(&dir.join("dead.sqlite"), &held);
    let live_files = shm_files(&live_id);
    assert!(!live_files.is_empty());

    let o = run(&["clean".into(), "--dry-run".into()]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains(&format!("would remove {dead}")), "{out}");
    assert!(out.contains(&format!("kept     {live_id}")), "{out}");
    assert!(!out.contains(&format!("would remove {live_id}")), "{out}");
    assert!(!shm_files(&dead).is_empty(), "--dry-run removes nothing");

    let o = run(&["clean".into()]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains(&format!("removed  {dead}")), "{out}");
    assert!(!out.contains(&format!("removed  {live_id}")), "{out}");
    assert_eq!(shm_files(&dead), Vec::<String>::new());
    assert_eq!(
        shm_files(&live_id),
        live_files,
        "the live sweep's files are kept"
    );
    drop(held);

    // The live sweep still works.
    let mut w = worker(&live_id, "after-clean", &[]);
    let (status, log) = live.finish();
    assert!(status.success(), "{log}");
    assert!(w.wait().unwrap().success());
}

#[test]
fn run_removes_the_files_of_a_killed_sweep_at_start_up() {
    let dir = scratch("run-cleans");
    let held = start_lock();
    let dead = killed_sweep(&dir.join("dead.sqlite"), &held);
    let (status, log) = start_held(&sweep_args(
        &dir.join("next.sqlite"),
        SMALL,
        &["--workers", "1", "--no-report"],
    ))
    .finish();
    drop(held);
    assert!(status.success(), "{log}");
    assert_eq!(shm_files(&dead), Vec::<String>::new(), "{log}");
    assert!(log.contains("left by dead sweeps"), "{log}");
}

#[test]
fn a_worker_that_found_no_coordinator_leaves_no_file() {
    let sweep = format!("t-nocoord-{}", std::process::id());
    let o = Command::new(indoor_tests::worker())
        .args(["--sweep", &sweep, "--connect-timeout", "0.3"])
        .output()
        .unwrap();
    assert_eq!(
        code(&o),
        Some(Exit::NoCoordinator.code().into()),
        "{}",
        text(&o)
    );
    assert_eq!(shm_files(&sweep), Vec::<String>::new());
}

// --- 6. messages -------------------------------------------------------------------------

#[test]
fn set_errors_name_only_the_offending_override() {
    let quick = quick().display().to_string();
    for (bad, want) in [
        ("=5", "--set \"=5\": expected key=value, the key is empty"),
        ("protocol.blocks=many", "--set \"protocol.blocks=many\":"),
    ] {
        let o = run(&[
            "plan".into(),
            quick.clone(),
            "--set".into(),
            "seeds=3".into(),
            "--set".into(),
            bad.into(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(code(&o), Some(Exit::BadInput.code().into()), "{err}");
        assert!(err.contains(want), "{err}");
        assert!(!err.contains("seeds=3"), "{err}");
    }
}

#[test]
fn a_store_folder_under_a_file_names_the_file() {
    let dir = scratch("store-under-file");
    let file = dir.join("plain-file");
    std::fs::write(&file, "not a folder").unwrap();
    // The folder is the file ("File exists"), or lies under it ("Not a directory").
    for store in [file.join("s.sqlite"), file.join("sub").join("s.sqlite")] {
        let (status, err) = run_sweep(&sweep_args(
            &store,
            SMALL,
            &["--workers", "1", "--no-report"],
        ));
        assert_eq!(status.code(), Some(Exit::BadInput.code().into()), "{err}");
        assert!(
            err.contains(&format!("{} is a file, not a folder", file.display())),
            "{err}"
        );
    }
}

#[test]
fn a_flood_of_bad_frames_is_logged_a_few_times() {
    let dir = scratch("flood");
    let store = dir.join("f.sqlite");
    let sweep = start(&sweep_args(
        &store,
        SMALL,
        &["--workers", "0", "--no-report"],
    ));
    let id = sweep.id();
    assert!(wait_until(Duration::from_secs(30), || node_alive(
        &id,
        indoor_bus::names::COORDINATOR_NODE_NAME
    )));
    let (header, mut payload) = request_frame("flood", true, None);
    payload.push(0); // one byte more than the header announces
    let raw = RawClient::connect(&id, "indoor-flood").unwrap();
    let n = 2000;
    for _ in 0..n {
        let answer = raw.send(header, &payload, Duration::from_secs(10)).unwrap();
        assert!(answer.is_some(), "every bad frame is answered");
    }
    drop(raw);
    let mut w = worker(&id, "after-flood", &[]);
    let (status, log) = sweep.finish();
    assert!(status.success(), "{log}");
    assert!(w.wait().unwrap().success());
    let lines = log
        .lines()
        .filter(|l| l.contains("length mismatch"))
        .count();
    assert!(
        (1..=10).contains(&lines),
        "{lines} lines about the {n} bad frames:\n{log}"
    );
    assert!(log.contains(&format!("{n} requests refused")), "{log}");
}

/// `--workers` was not capped (issue 20): 128 workers for 5 jobs took 45 s to start, run and
/// stop on 2 cores (2 workers: 3.6 s), 200 did not finish in 90 s. A coordinator starts no
/// more local workers than jobs are left, and refuses more than `MAX_LOCAL_WORKERS`.
#[test]
fn more_workers_than_jobs_left_start_as_many_as_the_jobs_and_too_many_are_refused() {
    let store = scratch("workers-capped").join("w.sqlite");
    let (status, log) = run_sweep(&sweep_args(
        &store,
        SMALL,
        &["--workers", "40", "--no-report"],
    ));
    assert!(status.success(), "{log}");
    let start = log
        .lines()
        .find(|l| l.starts_with("sweep "))
        .unwrap_or_default();
    assert!(
        start.contains("; 15 workers (--workers 40, capped at the 15 jobs left)"),
        "{start}"
    );
    assert_eq!(digest(&store), reference(SMALL));
    let o = run(&sweep_args(&store, SMALL, &["--workers", "257"]));
    assert_eq!(code(&o), Some(2), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--workers 257: at most 256 local workers"),
        "{err}"
    );
}

/// A coordinator paused for longer than a lease (issue 20: `kill -STOP` of it or of its
/// process group for 5 s with 2 s leases, as `scontrol suspend` or a paused VM does) blamed
/// its workers when it continued: their leases had run out on its clock while it could not
/// read their heartbeats, and with `--max-attempts 1` the sweep exited 1 with jobs failed.
/// Time the coordinator did not look does not count against a lease.
#[test]
fn a_coordinator_paused_longer_than_a_lease_blames_no_worker() {
    let want = reference(SLOW);
    for (name, group) in [("pause-group", true), ("pause-coordinator", false)] {
        let store = scratch(name).join("p.sqlite");
        let started = start(&sweep_args(
            &store,
            SLOW,
            &[
                "--workers",
                "2",
                "--lease-seconds",
                "2",
                "--max-attempts",
                "1",
                "--no-report",
            ],
        ));
        let pid = started.child.id() as i32;
        assert!(
            wait_until(Duration::from_secs(60), || done(&store) >= 1),
            "{name}: no job done"
        );
        let target = if group { -pid } else { pid };
        kill(target, "STOP");
        std::thread::sleep(Duration::from_secs(5));
        kill(target, "CONT");
        let (status, log) = started.finish();
        assert!(status.success(), "{name}: {status}\n{log}");
        assert!(!log.contains("within the lease"), "{name}: {log}");
        assert_eq!(digest(&store), want, "{name}");
    }
}

/// A coordinator stopped and continued (Ctrl-Z and `fg`, `kill -STOP`/`-CONT`, Slurm's
/// `scontrol suspend`/`resume`) goes on: SIGCONT interrupts its wait for requests, which is
/// not a termination signal. (It exited 2 with "iceoryx2 failed while waiting for requests:
/// InterruptSignal", found when a paper-scale sweep was paused for a benchmark.)
#[test]
fn a_coordinator_stopped_and_continued_finishes_the_sweep() {
    let store = scratch("stop-continue").join("s.sqlite");
    let started = start(&sweep_args(
        &store,
        SLOW,
        &["--workers", "2", "--no-report"],
    ));
    let pid = started.child.id() as i32;
    for _ in 0..10 {
        std::thread::sleep(Duration::from_millis(150));
        kill(pid, "STOP");
        std::thread::sleep(Duration::from_millis(50));
        kill(pid, "CONT");
    }
    let (status, log) = started.finish();
    assert!(status.success(), "{log}");
    assert_eq!(digest(&store), reference(SLOW));
}
