//! End-to-end tests of the sweep bus with real processes and real iceoryx2.
//!
//! The test process plays the coordinator through `indoor_bus`'s server side and spawns real
//! `indoor-worker` processes.
//!
//! Every test uses its own sweep id, hence its own iceoryx2 namespace (file prefix), and removes
//! the sweep's files at the end.
//!
//! The measurement is an ignored test: `cargo test -p indoor-tests --test bus -- --ignored
//! --nocapture bench`.

use std::collections::{HashMap, HashSet};
use std::io::Read;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use indoor_bus::frame::{
    self, FrameHeader, MessageKind, PROTOCOL_VERSION, ProtocolError, ReplyRef,
};
use indoor_bus::names;
use indoor_bus::raw::{RawClient, request_frame};
use indoor_bus::{
    BusError, BusOptions, CoordinatorBus, Incoming, NodeLiveness, PendingRequest, Refusal,
    list_nodes, purge_sweep_files, sweep_config,
};
use indoor_core::exit::Exit;

/// The protocol error of a refusal (these tests send no duplicate worker ids).
fn protocol(reason: Refusal) -> ProtocolError {
    match reason {
        Refusal::Protocol(e) => e,
        other => panic!("refused for {other}, not a protocol error"),
    }
}

/// A unique sweep id whose files are removed on drop.
struct Sweep(String);

impl Sweep {
    fn new(name: &str) -> Sweep {
        static N: AtomicUsize = AtomicUsize::new(0);
        let id = format!(
            "t-{name}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        );
        // Leftovers of an earlier crashed run with the same pid are impossible to tell apart
        // from ours; start clean.
        purge_sweep_files(&id).unwrap();
        iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
        Sweep(id)
    }
}

impl Drop for Sweep {
    fn drop(&mut self) {
        // One file is expected unless the test called `close`: the namespace's persistent
        // management segment, which iceoryx2 never removes. More would be a leak.
        match purge_sweep_files(&self.0) {
            Ok(0 | 1) => {}
            Ok(n) => eprintln!("sweep {}: removed {n} leftover iceoryx2 files", self.0),
            Err(e) => eprintln!("sweep {}: cleanup failed: {e}", self.0),
        }
    }
}

/// (apparent size, resident bytes) of the sweep's files in /dev/shm.
fn shm_usage(sweep: &Sweep) -> (u64, u64) {
    use std::os::unix::fs::MetadataExt;
    let prefix = names::shm_prefix(&sweep.0);
    let mut total = (0, 0);
    for entry in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        // Another test's files may vanish between the listing and the look: only ours count.
        if entry.file_name().to_string_lossy().starts_with(&prefix)
            && let Ok(meta) = entry.metadata()
        {
            total.0 += meta.len();
            total.1 += meta.blocks() * 512;
        }
    }
    total
}

struct Worker {
    id: String,
    child: Child,
}

impl Worker {
    fn spawn(sweep: &Sweep, id: &str, extra: &[&str]) -> Worker {
        let child = Command::new(indoor_tests::worker())
            .args([
                "--sweep",
                &sweep.0,
                "--worker-id",
                id,
                "--wait",
                "0.2",
                "--demo-echo",
            ])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn indoor-worker");
        Worker {
            id: id.to_owned(),
            child,
        }
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits for exit (at most `timeout`), returning the status and the stderr text.
    fn wait(mut self, timeout: Duration) -> (ExitStatus, String) {
        let deadline = Instant::now() + timeout;
        let status = loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                break status;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("worker {} did not exit within {timeout:?}", self.id);
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let mut err = String::new();
        self.child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        (status, err)
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig} {pid}");
}

/// Deterministic pseudo-random bytes (xorshift), first 4 bytes = the job index.
/// A `Job` reply asking for no heartbeats: the echo workers test the transport, not leases.
fn job_reply(job: &[u8]) -> ReplyRef<'_> {
    ReplyRef::Job {
        job,
        heartbeat_ms: 0,
    }
}

fn job_bytes(index: usize, len: usize) -> Vec<u8> {
    let mut x = 0x9E37_79B9_7F4A_7C15u64 ^ (index as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
    let mut out = Vec::with_capacity(len.max(4));
    out.extend_from_slice(&(index as u32).to_le_bytes());
    while out.len() < len {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        out.push(x as u8);
    }
    out
}

fn reversed(bytes: &[u8]) -> Vec<u8> {
    bytes.iter().rev().copied().collect()
}

/// A minimal dispatcher: hands out `jobs` in order, checks every result is its job reversed,
/// answers `Wait` while others are still running and `Shutdown` once all are done.
struct Dispatch {
    jobs: Vec<Vec<u8>>,
    next: usize,
    in_flight: HashMap<String, usize>,
    done: Vec<bool>,
    finished: usize,
    shut_down: HashSet<String>,
    rejections: Vec<ProtocolError>,
    per_worker: HashMap<String, usize>,
}

impl Dispatch {
    fn new(jobs: Vec<Vec<u8>>) -> Dispatch {
        let n = jobs.len();
        Dispatch {
            jobs,
            next: 0,
            in_flight: HashMap::new(),
            done: vec![false; n],
            finished: 0,
            shut_down: HashSet::new(),
            rejections: Vec::new(),
            per_worker: HashMap::new(),
        }
    }

    fn handle(&mut self, bus: &CoordinatorBus, req: PendingRequest) {
        let worker = req.worker_id().to_owned();
        if let Some(index) = self.in_flight.remove(&worker) {
            let result = req
                .previous()
                .expect("a worker with a job must return its result");
            assert!(
                result == reversed(&self.jobs[index]).as_slice(),
                "wrong result for job {index} from {worker}"
            );
            assert!(!self.done[index], "job {index} done twice");
            self.done[index] = true;
            self.finished += 1;
            *self.per_worker.entry(worker.clone()).or_default() += 1;
            if self.finished == self.jobs.len() {
                bus.wake_workers().unwrap();
            }
        } else {
            assert!(
                req.previous().is_none(),
                "{worker} returned a result it had no job for"
            );
        }
        if !req.idle() {
            self.shut_down.insert(worker);
            bus.reply(req, ReplyRef::Shutdown).unwrap();
        } else if self.next < self.jobs.len() {
            let index = self.next;
            self.next += 1;
            self.in_flight.insert(worker, index);
            bus.reply(req, job_reply(&self.jobs[index])).unwrap();
        } else if self.finished == self.jobs.len() {
            self.shut_down.insert(worker);
            bus.reply(req, ReplyRef::Shutdown).unwrap();
        } else {
            bus.reply(req, ReplyRef::Wait).unwrap();
        }
    }

    /// Serves until `workers` workers were told to shut down.
    fn serve(&mut self, bus: &CoordinatorBus, workers: usize, timeout: Duration) {
        self.serve_until(bus, timeout, |d| d.shut_down.len() >= workers);
        assert_eq!(self.finished, self.jobs.len());
    }

    /// Serves until `done` holds.
    fn serve_until(
        &mut self,
        bus: &CoordinatorBus,
        timeout: Duration,
        done: impl Fn(&Dispatch) -> bool,
    ) {
        let deadline = Instant::now() + timeout;
        while !done(self) {
            assert!(
                Instant::now() < deadline,
                "sweep did not finish: {}/{} jobs",
                self.finished,
                self.jobs.len()
            );
            match bus.recv(Duration::from_millis(200)).unwrap() {
                Some(Incoming::Request(req)) => self.handle(bus, req),
                Some(Incoming::Rejected(r)) => self.rejections.push(protocol(r.reason)),
                None => {}
            }
        }
    }
}

#[test]
fn two_workers_200_jobs() {
    let sweep = Sweep::new("200");
    let bus = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap();
    let workers = [
        Worker::spawn(&sweep, "a", &[]),
        Worker::spawn(&sweep, "b", &[]),
    ];
    let jobs = (0..200)
        .map(|i| job_bytes(i, 1 + (i * 997) % 20_000))
        .collect();
    let mut dispatch = Dispatch::new(jobs);
    dispatch.serve(&bus, 2, Duration::from_secs(60));
    assert!(dispatch.rejections.is_empty());
    assert_eq!(bus.rejected_count(), 0);
    for w in workers {
        let id = w.id.clone();
        let (status, err) = w.wait(Duration::from_secs(10));
        assert!(status.success(), "worker {id}: {status} {err}");
    }
    eprintln!("jobs per worker: {:?}", dispatch.per_worker);
    assert!(bus.live_workers().unwrap().is_empty());
    // Closing the last node removes the namespace's persistent segment: nothing is left.
    assert_eq!(bus.close().unwrap(), 1);
    assert_eq!(shm_usage(&sweep), (0, 0));
    assert_eq!(purge_sweep_files(&sweep.0).unwrap(), 0);
}

#[test]
fn idle_workers_can_be_held_until_work_arrives() {
    // A long poll: the coordinator keeps idle requests unanswered, then hands out work.
    let sweep = Sweep::new("hold");
    let bus = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap();
    let workers = [
        Worker::spawn(&sweep, "h1", &[]),
        Worker::spawn(&sweep, "h2", &[]),
    ];
    let mut held = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while held.len() < 2 {
        assert!(Instant::now() < deadline);
        if let Some(Incoming::Request(req)) = bus.recv(Duration::from_millis(200)).unwrap() {
            held.push(req);
        }
    }
    // Both wait quietly (no further requests, still connected) across their liveness checks.
    assert!(bus.recv(Duration::from_millis(1500)).unwrap().is_none());
    assert!(held.iter().all(|r| r.is_connected()));
    let mut dispatch = Dispatch::new((0..10).map(|i| job_bytes(i, 500)).collect());
    for req in held {
        dispatch.handle(&bus, req);
    }
    dispatch.serve(&bus, 2, Duration::from_secs(20));
    for w in workers {
        assert!(w.wait(Duration::from_secs(10)).0.success());
    }
}

/// Not a test by itself: the coordinator process of `coordinator_sigkill_is_noticed` (the test
/// binary runs itself with `INDOOR_TEST_COORDINATOR=<sweep id>`). Holds every request forever.
#[test]
#[ignore]
fn child_coordinator() {
    let Ok(sweep_id) = std::env::var("INDOOR_TEST_COORDINATOR") else {
        return;
    };
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let bus = CoordinatorBus::open(&sweep_id, &BusOptions::default()).unwrap();
    let mut held = Vec::new();
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(60) {
        if let Some(Incoming::Request(req)) = bus.recv(Duration::from_millis(100)).unwrap() {
            held.push(req);
        }
    }
}

fn wait_for_node(sweep: &Sweep, name: &str) {
    let config = sweep_config(&sweep.0).unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while !list_nodes(&config)
        .unwrap()
        .iter()
        .any(|n| n.name == name && n.liveness == NodeLiveness::Alive)
    {
        assert!(Instant::now() < deadline, "node {name} did not appear");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn coordinator_sigkill_is_noticed_and_a_new_coordinator_takes_over() {
    let sweep = Sweep::new("ckill");
    let mut coordinator = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "child_coordinator",
            "--ignored",
            "--test-threads",
            "1",
        ])
        .env("INDOOR_TEST_COORDINATOR", &sweep.0)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for_node(&sweep, names::COORDINATOR_NODE_NAME);
    let w = Worker::spawn(&sweep, "survivor", &[]);
    wait_for_node(&sweep, &names::worker_node_name("survivor"));
    std::thread::sleep(Duration::from_millis(300)); // its request is held now
    signal(coordinator.id(), "-KILL");
    coordinator.wait().unwrap();
    let killed = Instant::now();
    let (status, err) = w.wait(Duration::from_secs(10));
    eprintln!(
        "worker noticed the dead coordinator after {:?}",
        killed.elapsed()
    );
    assert_eq!(
        status.code(),
        Some(Exit::NoCoordinator.code().into()),
        "{err}"
    );
    assert!(err.contains("dead or absent"), "{err}");
    assert!(killed.elapsed() < Duration::from_secs(5));

    // The dead coordinator's server port is cleaned up, so the lock is free again.
    let bus = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap();
    let w2 = Worker::spawn(&sweep, "next", &[]);
    let mut dispatch = Dispatch::new((0..5).map(|i| job_bytes(i, 64)).collect());
    dispatch.serve(&bus, 1, Duration::from_secs(20));
    assert!(w2.wait(Duration::from_secs(10)).0.success());
    assert_eq!(bus.close().unwrap(), 1);
}

/// Malformed request frames, each with a check of the reason it must be refused for.
#[allow(clippy::type_complexity)]
fn bad_frames() -> Vec<(FrameHeader, Vec<u8>, fn(&ProtocolError) -> bool)> {
    let (good_h, good_p) = request_frame("raw", true, Some(b"result"));
    let garbage_h = FrameHeader {
        magic: 0x0bad_f00d,
        version: 77,
        kind: 12345,
        flags: 9,
        payload_len: 3,
        checksum: 1,
        reserved: 2,
    };
    let mut wrong_version = good_h;
    wrong_version.version = PROTOCOL_VERSION + 1;
    let mut bad_sum = good_p.clone();
    *bad_sum.last_mut().unwrap() ^= 1;
    // consistent length and checksum, but the worker id length (16) points past the end
    let inner = b"\x01\x00\x10\x00ab".to_vec();
    let inner_h = FrameHeader::for_payload(MessageKind::Request, &inner);
    // a worker of the protocol before heartbeats (version 2)
    let mut version_2 = good_h;
    version_2.version = 2;
    // a heartbeat whose job id is not one
    let beat = b"\x03\x00rawnot a job".to_vec();
    let beat_h = FrameHeader::for_payload(MessageKind::Heartbeat, &beat);
    vec![
        (version_2, good_p.clone(), |e| {
            matches!(e, ProtocolError::VersionMismatch { theirs: 2, ours }
                if *ours == PROTOCOL_VERSION)
        }),
        (beat_h, beat, |e| {
            matches!(
                e,
                ProtocolError::Malformed {
                    what: "heartbeat job id",
                    ..
                }
            )
        }),
        (garbage_h, b"\xff\x00\x13".to_vec(), |e| {
            matches!(e, ProtocolError::BadMagic { .. })
        }),
        (wrong_version, good_p.clone(), |e| {
            matches!(e, ProtocolError::VersionMismatch { theirs, ours }
                if *theirs == PROTOCOL_VERSION + 1 && *ours == PROTOCOL_VERSION)
        }),
        (good_h, good_p[..good_p.len() - 2].to_vec(), |e| {
            matches!(e, ProtocolError::LengthMismatch { .. })
        }),
        (good_h, bad_sum, |e| {
            matches!(e, ProtocolError::ChecksumMismatch { .. })
        }),
        (inner_h, inner, |e| {
            matches!(e, ProtocolError::Truncated { .. })
        }),
    ]
}

#[test]
fn invalid_requests_are_refused_and_the_sweep_completes() {
    let sweep = Sweep::new("bad");
    let bus = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap();
    let w = Worker::spawn(&sweep, "good", &["--demo-delay-ms", "5"]);
    let jobs: Vec<Vec<u8>> = (0..50).map(|i| job_bytes(i, 100 + i * 10)).collect();
    let mut dispatch = Dispatch::new(jobs);
    let n_bad = bad_frames().len();
    std::thread::scope(|s| {
        // The raw client sends its bad frames from another thread (with its own node; iceoryx2
        // ipc ports are not Send, so it is created there) while the real worker is served here.
        let sweep_id = sweep.0.clone();
        let raw_thread = s.spawn(move || {
            let raw = RawClient::connect(&sweep_id, "indoor-raw-client").unwrap();
            bad_frames()
                .into_iter()
                .map(|(header, payload, _)| raw.send(header, &payload, Duration::from_secs(10)))
                .collect::<Result<Vec<_>, _>>()
                .unwrap()
        });
        let deadline = Instant::now() + Duration::from_secs(60);
        while dispatch.rejections.len() < n_bad || dispatch.shut_down.is_empty() {
            assert!(
                Instant::now() < deadline,
                "timed out: {:?}",
                dispatch.rejections
            );
            match bus.recv(Duration::from_millis(200)).unwrap() {
                Some(Incoming::Request(req)) => dispatch.handle(&bus, req),
                Some(Incoming::Rejected(r)) => dispatch.rejections.push(protocol(r.reason)),
                None => {}
            }
        }
        let answers = raw_thread.join().unwrap();
        for (answer, reason) in answers.iter().zip(&dispatch.rejections) {
            let (h, p) = answer.as_ref().expect("a refused request is answered");
            match frame::decode_reply(h, p).unwrap() {
                ReplyRef::Refused(text) => {
                    assert!(text.contains(&reason.to_string()), "{text} vs {reason}")
                }
                other => panic!("expected Refused, got {other:?}"),
            }
        }
    });
    for ((_, _, check), reason) in bad_frames().iter().zip(&dispatch.rejections) {
        assert!(check(reason), "unexpected rejection reason {reason:?}");
    }
    assert_eq!(bus.rejected_count(), n_bad as u64);
    assert_eq!(dispatch.finished, 50);
    let (status, err) = w.wait(Duration::from_secs(10));
    assert!(status.success(), "{status} {err}");
}

#[test]
fn a_worker_with_another_protocol_version_is_refused_and_exits() {
    let sweep = Sweep::new("ver");
    let bus = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap();
    let theirs = (PROTOCOL_VERSION + 1).to_string();
    let old = Worker::spawn(&sweep, "old", &["--demo-wire-version", &theirs]);
    let good = Worker::spawn(&sweep, "good", &[]);
    let mut dispatch = Dispatch::new((0..20).map(|i| job_bytes(i, 300)).collect());
    dispatch.serve_until(&bus, Duration::from_secs(30), |d| {
        d.shut_down.len() == 1 && !d.rejections.is_empty()
    });
    assert_eq!(dispatch.finished, 20);
    let (status, err) = old.wait(Duration::from_secs(10));
    eprintln!("the old worker said: {err}");
    assert_eq!(status.code(), Some(Exit::Refused.code().into()), "{err}");
    assert!(
        err.contains(&format!(
            "the peer speaks version {theirs}, this build speaks version {PROTOCOL_VERSION}"
        )),
        "{err}"
    );
    assert!(matches!(
        dispatch.rejections.as_slice(),
        [ProtocolError::VersionMismatch { .. }]
    ));
    assert!(good.wait(Duration::from_secs(10)).0.success());
}

#[test]
fn large_results_arrive_intact() {
    let sweep = Sweep::new("big");
    let bus = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap();
    let w = Worker::spawn(&sweep, "big", &[]);
    // Growing sizes make both sides reallocate (jobs: 64 KiB initial, results: 1 MiB initial),
    // then many 4 MB round trips check that the pools stay healthy.
    let mut sizes = vec![10, 70_000, 1 << 20, (1 << 20) + 1, 3_000_000, 4 << 20];
    sizes.extend(std::iter::repeat_n(4 << 20, 30));
    sizes.push(100);
    let jobs = sizes
        .iter()
        .enumerate()
        .map(|(i, &n)| job_bytes(i, n))
        .collect();
    let mut dispatch = Dispatch::new(jobs);
    dispatch.serve(&bus, 1, Duration::from_secs(120));
    let (apparent, resident) = shm_usage(&sweep);
    eprintln!("shared memory of the sweep: {apparent} bytes apparent, {resident} bytes resident");
    let (status, err) = w.wait(Duration::from_secs(10));
    assert!(status.success(), "{status} {err}");
}

#[test]
fn sigkill_mid_job_is_noticed() {
    let sweep = Sweep::new("kill");
    let bus = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap();
    let w = Worker::spawn(&sweep, "victim", &["--demo-delay-ms", "60000"]);
    let req = loop {
        if let Some(Incoming::Request(req)) = bus.recv(Duration::from_secs(10)).unwrap() {
            break req;
        }
    };
    assert_eq!(req.worker_id(), "victim");
    bus.reply(req, job_reply(b"slow job")).unwrap();
    let nodes = bus.worker_nodes().unwrap();
    assert_eq!(nodes.len(), 1);
    assert_eq!(nodes[0].liveness, NodeLiveness::Alive);
    assert_eq!(nodes[0].pid as u32, w.pid());
    assert!(bus.live_workers().unwrap().contains("victim"));

    std::thread::sleep(Duration::from_millis(100)); // it is mid-job now
    signal(w.pid(), "-KILL");
    let killed = Instant::now();
    while bus.live_workers().unwrap().contains("victim") {
        assert!(
            killed.elapsed() < Duration::from_secs(5),
            "death not noticed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let noticed = killed.elapsed();
    eprintln!("SIGKILL noticed after {noticed:?}");
    let nodes = bus.worker_nodes().unwrap();
    assert!(nodes.iter().all(|n| n.liveness == NodeLiveness::Dead));
    let report = bus.cleanup_dead_nodes();
    assert_eq!(report.cleaned, 1, "{report:?}");
    assert!(bus.worker_nodes().unwrap().is_empty());
    drop(w);

    // The sweep goes on with a new worker.
    let w2 = Worker::spawn(&sweep, "second", &[]);
    let mut dispatch = Dispatch::new(vec![job_bytes(0, 10)]);
    dispatch.serve(&bus, 1, Duration::from_secs(20));
    assert!(w2.wait(Duration::from_secs(10)).0.success());
}

#[test]
fn second_coordinator_is_refused() {
    let sweep = Sweep::new("lock");
    let first = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap();
    let err = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap_err();
    assert!(
        matches!(&err, BusError::CoordinatorAlreadyRunning { pid: Some(pid), .. }
            if *pid as u32 == std::process::id()),
        "{err:?}"
    );
    let text = err.to_string();
    assert!(
        text.contains("already serving sweep") && text.contains(&sweep.0),
        "{text}"
    );
    drop(first);
    // The lock goes with the coordinator.
    let again = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap();
    // Another sweep is another namespace.
    let other = Sweep::new("lock2");
    let _other_bus = CoordinatorBus::open(&other.0, &BusOptions::default()).unwrap();
    drop(again);
}

#[test]
fn two_sweeps_never_meet() {
    let (s1, s2) = (Sweep::new("one"), Sweep::new("two"));
    let b1 = CoordinatorBus::open(&s1.0, &BusOptions::default()).unwrap();
    let b2 = CoordinatorBus::open(&s2.0, &BusOptions::default()).unwrap();
    // Same worker id in both sweeps.
    let w1 = Worker::spawn(&s1, "w", &[]);
    let w2 = Worker::spawn(&s2, "w", &[]);
    let mut d1 = Dispatch::new((0..20).map(|i| job_bytes(i, 50)).collect());
    let mut d2 = Dispatch::new((0..20).map(|i| job_bytes(1000 + i, 70)).collect());
    let deadline = Instant::now() + Duration::from_secs(30);
    for (bus, w) in [(&b1, &w1), (&b2, &w2)] {
        while bus.worker_nodes().unwrap().is_empty() {
            assert!(Instant::now() < deadline);
            std::thread::sleep(Duration::from_millis(10));
        }
        let nodes = bus.worker_nodes().unwrap();
        assert_eq!(nodes.len(), 1, "{nodes:?}");
        assert_eq!(nodes[0].pid as u32, w.pid());
    }
    while d1.shut_down.is_empty() || d2.shut_down.is_empty() {
        assert!(Instant::now() < deadline);
        for (bus, d) in [(&b1, &mut d1), (&b2, &mut d2)] {
            if d.shut_down.is_empty()
                && let Some(Incoming::Request(r)) = bus.recv(Duration::from_millis(20)).unwrap()
            {
                d.handle(bus, r);
            }
        }
    }
    // Each sweep only ever saw its own worker (same id, different process).
    assert_eq!(d1.per_worker.get("w"), Some(&20));
    assert_eq!(d2.per_worker.get("w"), Some(&20));
    assert!(w1.wait(Duration::from_secs(10)).0.success());
    assert!(w2.wait(Duration::from_secs(10)).0.success());
}

#[test]
fn worker_without_coordinator_gives_up() {
    let sweep = Sweep::new("none");
    let started = Instant::now();
    let w = Worker::spawn(&sweep, "alone", &["--connect-timeout", "0.5"]);
    let (status, err) = w.wait(Duration::from_secs(10));
    assert_eq!(
        status.code(),
        Some(Exit::NoCoordinator.code().into()),
        "{err}"
    );
    assert!(err.contains("no coordinator serves sweep"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(5));
}

#[test]
fn worker_notices_the_coordinator_leaving() {
    let sweep = Sweep::new("gone");
    let bus = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap();
    let w = Worker::spawn(&sweep, "orphan", &[]);
    // Hold its first request unanswered, then go away.
    let req = loop {
        if let Some(Incoming::Request(req)) = bus.recv(Duration::from_secs(10)).unwrap() {
            break req;
        }
    };
    drop(req);
    drop(bus);
    let (status, err) = w.wait(Duration::from_secs(10));
    assert_eq!(
        status.code(),
        Some(Exit::NoCoordinator.code().into()),
        "{err}"
    );
    assert!(err.contains("is gone"), "{err}");
}

#[test]
fn sigint_finishes_the_job_then_shuts_down() {
    let sweep = Sweep::new("int");
    let bus = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap();
    let w = Worker::spawn(&sweep, "polite", &["--demo-delay-ms", "1500"]);
    let job = job_bytes(7, 1000);
    let mut gave = false;
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        assert!(Instant::now() < deadline);
        let Some(Incoming::Request(req)) = bus.recv(Duration::from_millis(200)).unwrap() else {
            continue;
        };
        if !gave {
            bus.reply(req, job_reply(&job)).unwrap();
            gave = true;
            std::thread::sleep(Duration::from_millis(200));
            signal(w.pid(), "-INT");
        } else {
            // The interrupted worker still delivers its result, and says it is leaving.
            assert!(!req.idle());
            assert_eq!(req.previous(), Some(reversed(&job).as_slice()));
            bus.reply(req, ReplyRef::Shutdown).unwrap();
            break;
        }
    }
    let (status, err) = w.wait(Duration::from_secs(10));
    assert!(status.success(), "{status} {err}");
}

/// Round-trip latency of empty messages and throughput of 1 MB results.
#[test]
#[ignore]
fn bench() {
    let sweep = Sweep::new("bench");
    let bus = CoordinatorBus::open(&sweep.0, &BusOptions::default()).unwrap();
    let w = Worker::spawn(&sweep, "bench", &[]);
    let recv = |bus: &CoordinatorBus| loop {
        if let Some(Incoming::Request(req)) = bus.recv(Duration::from_secs(10)).unwrap() {
            return req;
        }
    };
    // Empty job → worker → empty result: one request/reply round trip per job.
    let mut req = recv(&bus);
    for _ in 0..200 {
        bus.reply(req, job_reply(b"")).unwrap();
        req = recv(&bus);
    }
    let n = 5000;
    let mut samples = Vec::with_capacity(n);
    for _ in 0..n {
        let t = Instant::now();
        bus.reply(req, job_reply(b"")).unwrap();
        req = recv(&bus);
        samples.push(t.elapsed());
    }
    samples.sort();
    let mean = samples.iter().sum::<Duration>() / n as u32;
    eprintln!(
        "empty round trip over {n}: mean {mean:?}, p50 {:?}, p99 {:?}, max {:?}",
        samples[n / 2],
        samples[n * 99 / 100],
        samples[n - 1]
    );

    // The same with the coordinator spinning on `try_recv` instead of sleeping on its event:
    // the difference is the coordinator's wake-up cost.
    let t = Instant::now();
    for _ in 0..n {
        bus.reply(req, job_reply(b"")).unwrap();
        req = loop {
            if let Some(Incoming::Request(r)) = bus.try_recv().unwrap() {
                break r;
            }
        };
    }
    eprintln!(
        "empty round trip, coordinator spinning: mean {:?}",
        t.elapsed() / n as u32
    );

    // 1 MB job out, 1 MB result back (the worker reverses it).
    let job = job_bytes(1, 1 << 20);
    let t = Instant::now();
    let mut x = 0;
    for _ in 0..100 {
        x ^= crc32c::crc32c(std::hint::black_box(&job));
    }
    std::hint::black_box(x);
    eprintln!("crc32c of 1 MiB: {:?}", t.elapsed() / 100);
    let m = 300;
    let t = Instant::now();
    for _ in 0..m {
        bus.reply(req, job_reply(&job)).unwrap();
        req = recv(&bus);
        assert_eq!(req.previous().map(<[u8]>::len), Some(1 << 20));
    }
    let dt = t.elapsed();
    eprintln!(
        "1 MiB job + 1 MiB result: {m} round trips in {dt:?}: {:?} each, {:.0} MiB/s of results",
        dt / m,
        m as f64 / dt.as_secs_f64()
    );
    bus.reply(req, ReplyRef::Shutdown).unwrap();
    assert!(w.wait(Duration::from_secs(10)).0.success());
}
