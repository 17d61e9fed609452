//! Store tests on real SQLite files in a fresh directory under the system temp dir (kept
//! for inspection when `INDOOR_KEEP_TEST_STORES` is set).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};

use indoor_core::agents::BitSet;
use indoor_core::analysis::{OptimalReturn, OptimalReturns};
use indoor_core::plan::{Job, Sweep, parse_sweep};
use indoor_core::run::{RunResult, RunSpec, TargetCurve};

use super::*;

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        static N: AtomicU32 = AtomicU32::new(0);
        let nanos = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap()
            .as_nanos();
        let dir = std::env::temp_dir().join(format!(
            "indoor-store-test-{name}-{}-{nanos}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::env::var_os("INDOOR_KEEP_TEST_STORES").is_some() {
            eprintln!("kept {}", self.0.display());
        } else {
            let _ = fs::remove_dir_all(&self.0);
        }
    }
}

/// Every file in a directory with its length and a hash of its bytes.
fn snapshot(dir: &Path) -> BTreeMap<String, (usize, String)> {
    fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let bytes = fs::read(e.path()).unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                (bytes.len(), blake3::hash(&bytes).to_hex().to_string()),
            )
        })
        .collect()
}

/// `snapshot` without the side files SQLite makes when it reads a WAL-mode store of ours
/// (a `-shm` index and an empty `-wal`): reading cannot avoid them, and they hold nothing.
fn snapshot_stores(dir: &Path) -> BTreeMap<String, (usize, String)> {
    let mut s = snapshot(dir);
    s.retain(|name, (len, _)| !(name.ends_with("-shm") || (name.ends_with("-wal") && *len == 0)));
    s
}

const TOML: &str = r#"
store = "unused.sqlite"
seeds = 4
seeds_per_job = 2
agents = ["qlearning-boltzmann", "sarsa-egreedy"]

[protocol]
blocks = 6
train_episodes_per_block = 3
test_episodes = 2
max_steps = 50

[[noise]]
layouts = ["v3"]
dynamics = ["random"]
sigmas = [0.1, 0.5]

[[noise]]
layouts = ["p1"]
dynamics = ["random"]
sigmas = [0.5]
"#;

fn overrides(o: &[&str]) -> Vec<String> {
    o.iter().map(|s| s.to_string()).collect()
}

fn sweep(o: &[&str]) -> Sweep {
    parse_sweep(
        "test.toml",
        TOML,
        &overrides(o),
        &indoor_core::layout::builtin_layout,
    )
    .unwrap()
}

fn init(s: &Sweep, o: &[&str]) -> SweepInit {
    let mut i = SweepInit::new("test-sweep", "test.toml", TOML, &overrides(o), s);
    i.git_commit = Some("0123abcd".into());
    i.versions.insert("indoor".into(), "0.1.0".into());
    i.versions.insert("rusqlite".into(), "0.44.0".into());
    i
}

fn jobs() -> Vec<Job> {
    let jobs = sweep(&[]).plan().jobs;
    assert!(jobs.len() >= 4, "the test sweep has {} jobs", jobs.len());
    jobs
}

/// A result with the right shape whose every value depends on the run.
fn fake_result(spec: &RunSpec) -> RunResult {
    let id = spec.identity();
    let p = spec.protocol;
    let value = |k: u64| (id.rotate_left((k % 64) as u32) % 1000) as f64 / 7.0 - 50.0;
    let mut visited_states = BitSet::new(70 + (id % 100) as usize);
    for i in (0..visited_states.len).step_by(1 + (id % 5) as usize) {
        visited_states.insert(i);
    }
    let mut taken_rows = BitSet::new(200 + (id % 30) as usize);
    for i in (0..taken_rows.len).step_by(3) {
        taken_rows.insert(i);
    }
    RunResult {
        targets: spec
            .targets
            .iter()
            .enumerate()
            .map(|(t, w)| TargetCurve {
                target: w.name(),
                scores: (0..p.blocks).map(|b| value((b * 7 + t) as u64)).collect(),
                truncated: (id % 3) as u32 + t as u32,
            })
            .collect(),
        train_returns: (0..p.blocks * p.train_episodes_per_block)
            .map(|e| value(e as u64 + 100))
            .collect(),
        train_truncated: (id % 11) as u32,
        visited_states,
        taken_rows,
        steps: id % 100_000,
    }
}

fn results(job: &Job) -> Vec<RunResult> {
    job.runs.iter().map(fake_result).collect()
}

fn lease_and_complete(store: &mut Store, job: &Job, worker: &str) -> bool {
    assert!(store.lease(&job.id, worker, now_ms() + 60_000).unwrap());
    store
        .complete(&job.id, &job.runs, &results(job), 0.25)
        .unwrap()
}

fn open(path: &Path) -> (Store, Opened) {
    let s = sweep(&[]);
    Store::create_or_open(path, &init(&s, &[])).unwrap()
}

fn count(store: &Store, table: &str) -> i64 {
    store
        .conn
        .query_row(&format!("SELECT COUNT(*) FROM {table}"), [], |r| r.get(0))
        .unwrap()
}

#[test]
fn create_lease_complete_reopen_resume() {
    let dir = TempDir::new("lifecycle");
    let path = dir.join("runs/sweep.sqlite");
    let jobs = jobs();
    let s = sweep(&[]);
    {
        let (mut store, opened) = Store::create_or_open(&path, &init(&s, &[])).unwrap();
        assert_eq!(opened, Opened::Created);
        assert_eq!(store.insert_jobs(&jobs).unwrap(), jobs.len());
        assert_eq!(
            store.counts().unwrap(),
            JobCounts {
                pending: jobs.len() as u64,
                ..JobCounts::default()
            }
        );
        let next = store.next_pending(2).unwrap();
        assert_eq!(next, [jobs[0].id.clone(), jobs[1].id.clone()]);
        assert_eq!(store.job(&jobs[0].id).unwrap().as_ref(), Some(&jobs[0]));
        assert_eq!(store.job(&jobs[1].id).unwrap().as_ref(), Some(&jobs[1]));

        assert!(store.lease(&jobs[0].id, "w1", now_ms() + 1000).unwrap());
        assert!(!store.lease(&jobs[0].id, "w2", now_ms() + 1000).unwrap());
        assert_eq!(store.counts().unwrap().leased, 1);
        assert_eq!(store.leases().unwrap()[0].worker, "w1");
        assert!(
            store
                .complete(&jobs[0].id, &jobs[0].runs, &results(&jobs[0]), 1.5)
                .unwrap()
        );
        assert!(lease_and_complete(&mut store, &jobs[1], "w2"));
        assert_eq!(store.counts().unwrap().done, 2);
        // A crash here: the store is dropped without finish_sweep.
    }
    let (mut store, opened) = Store::create_or_open(&path, &init(&s, &[])).unwrap();
    assert_eq!(opened, Opened::Resumed);
    assert_eq!(store.insert_jobs(&jobs).unwrap(), 0);
    let c = store.counts().unwrap();
    assert_eq!(
        (c.done, c.pending, c.total()),
        (2, jobs.len() as u64 - 2, jobs.len() as u64)
    );
    let next = store.next_pending(100).unwrap();
    let expected: Vec<String> = jobs[2..].iter().map(|j| j.id.clone()).collect();
    assert_eq!(next, expected, "done jobs are not handed out again");
    for job in &jobs[2..] {
        assert!(lease_and_complete(&mut store, job, "w1"));
    }
    store.finish_sweep().unwrap();
    let info = store.sweep_info().unwrap();
    assert_eq!(info.sweep_id, "test-sweep");
    assert_eq!(info.config_text, TOML);
    assert_eq!(info.fingerprint, s.fingerprint());
    assert_eq!(info.flat, s.flat());
    assert_eq!(info.git_commit.as_deref(), Some("0123abcd"));
    assert_eq!(info.versions["rusqlite"], "0.44.0");
    assert!(info.finished_at_ms.unwrap() >= info.started_at_ms);
    assert_eq!(count(&store, "sessions"), 2);
    assert_eq!(count(&store, "comparisons"), s.comparisons.len() as i64);
    let runs: usize = jobs.iter().map(|j| j.runs.len()).sum();
    assert_eq!(store.load_results().unwrap().len(), runs);
}

#[test]
fn a_lease_is_renewed_only_for_its_worker_and_handed_over_with_its_attempts() {
    let dir = TempDir::new("renew");
    let (mut store, _) = open(&dir.join("s.sqlite"));
    let jobs = jobs();
    store.insert_jobs(&jobs).unwrap();
    let deadline = |store: &Store| store.leases().unwrap()[0].deadline_ms;
    // Not leased yet: nothing to renew.
    assert!(!store.renew_lease(&jobs[0].id, "w1", 5_000).unwrap());
    assert!(!store.hand_over_lease(&jobs[0].id, "w1", 5_000).unwrap());
    assert!(store.lease(&jobs[0].id, "w1", 1_000).unwrap());
    assert!(store.renew_lease(&jobs[0].id, "w1", 9_000).unwrap());
    assert_eq!(deadline(&store), 9_000);
    // Another worker's heartbeat does not renew w1's lease.
    assert!(!store.renew_lease(&jobs[0].id, "w2", 20_000).unwrap());
    assert_eq!(deadline(&store), 9_000);
    // Handed over (w1's result was refused): w2 holds it, attempts unchanged.
    assert!(store.hand_over_lease(&jobs[0].id, "w2", 10_000).unwrap());
    let lease = &store.leases().unwrap()[0];
    assert_eq!(
        (lease.worker.as_str(), lease.deadline_ms, lease.attempts),
        ("w2", 10_000, 0)
    );
    assert!(!store.renew_lease(&jobs[0].id, "w1", 30_000).unwrap());
    assert!(store.renew_lease(&jobs[0].id, "w2", 30_000).unwrap());
    assert_eq!(deadline(&store), 30_000);
    // Released (its lease ran out): no longer renewed.
    assert!(matches!(
        store.release(&jobs[0].id, "hung", 3).unwrap(),
        Released::Requeued { attempts: 1 }
    ));
    assert!(!store.renew_lease(&jobs[0].id, "w2", 40_000).unwrap());
    assert!(store.leases().unwrap().is_empty());
    assert!(matches!(
        store.renew_lease("nosuchjob", "w1", 1),
        Err(StoreError::UnknownJob(_))
    ));
}

#[test]
fn completing_twice_is_a_no_op() {
    let dir = TempDir::new("twice");
    let (mut store, _) = open(&dir.join("s.sqlite"));
    let jobs = jobs();
    store.insert_jobs(&jobs).unwrap();
    assert!(lease_and_complete(&mut store, &jobs[0], "w1"));
    let digest = store.digest().unwrap();
    let runs = count(&store, "runs");
    // The same job again, even with other values (a late duplicate from a hung worker).
    let mut other = results(&jobs[0]);
    other[0].steps += 1;
    assert!(
        !store
            .complete(&jobs[0].id, &jobs[0].runs, &other, 9.0)
            .unwrap()
    );
    assert!(!store.lease(&jobs[0].id, "w2", now_ms()).unwrap());
    assert_eq!(
        store.release(&jobs[0].id, "late", 3).unwrap(),
        Released::NotLeased
    );
    assert_eq!(store.digest().unwrap(), digest);
    assert_eq!(count(&store, "runs"), runs);
    assert_eq!(store.counts().unwrap().done, 1);
}

/// A lockstep store begun by another engine version is refused, naming both versions (a
/// store of this version records its own, `engine_version` in its flat config).
#[test]
fn a_store_of_another_engine_version_is_refused_naming_both() {
    let dir = TempDir::new("engine-version");
    let path = dir.join("s.sqlite");
    let o = ["protocol.engine=\"lockstep\""];
    let lockstep = sweep(&o);
    let mut older = init(&lockstep, &o);
    assert_eq!(
        older.flat.get("engine_version").map(String::as_str),
        Some(indoor_core::run::lockstep::ENGINE_VERSION)
    );
    // As an older binary would have written it: another version, another fingerprint.
    older
        .flat
        .insert("engine_version".into(), "lockstep-0".into());
    older.fingerprint = "0".repeat(32);
    drop(Store::create_or_open(&path, &older).unwrap());
    let err = Store::create_or_open(&path, &init(&lockstep, &o))
        .err()
        .unwrap();
    let StoreError::ConfigChanged { changes, .. } = &err else {
        panic!("expected ConfigChanged, got {err}");
    };
    assert_eq!(
        changes,
        &[format!(
            "engine_version: lockstep-0 → {}",
            indoor_core::run::lockstep::ENGINE_VERSION
        )],
        "{err}"
    );
    // The sequential engine's results have no engine version.
    assert!(!sweep(&[]).flat().contains_key("engine_version"));
}

#[test]
fn a_changed_config_is_refused_with_the_differing_keys() {
    let dir = TempDir::new("changed");
    let path = dir.join("s.sqlite");
    {
        let (mut store, _) = open(&path);
        store.insert_jobs(&jobs()).unwrap();
    }
    let before = snapshot_stores(&dir.0);
    let o = ["seeds=5", "protocol.blocks=7"];
    let changed = sweep(&o);
    let err = Store::create_or_open(&path, &init(&changed, &o))
        .err()
        .unwrap();
    match &err {
        StoreError::ConfigChanged {
            differing_keys,
            changes,
        } => {
            assert_eq!(differing_keys, &["protocol.blocks", "seeds"], "{err}");
            // Both values of each key: the store's, then this sweep's.
            let stored = sweep(&[]);
            assert_eq!(
                changes,
                &[
                    format!("protocol.blocks: {} → 7", stored.protocol.blocks),
                    format!("seeds: {} → 5", stored.seeds),
                ],
                "{err}"
            );
        }
        other => panic!("expected ConfigChanged, got {other}"),
    }
    assert!(err.to_string().contains("seeds: "), "{err}");
    eprintln!("{err}");
    assert_eq!(
        snapshot_stores(&dir.0),
        before,
        "a refused open writes nothing"
    );
    // Added and removed keys count too.
    let fewer = sweep(&["agents=[\"sarsa-egreedy\"]"]);
    let Err(StoreError::ConfigChanged { differing_keys, .. }) =
        Store::create_or_open(&path, &init(&fewer, &[]))
    else {
        panic!("expected ConfigChanged");
    };
    assert!(
        differing_keys.iter().any(|k| k.starts_with("agents[1]")),
        "{differing_keys:?}"
    );
    // The original config still resumes.
    assert_eq!(open(&path).1, Opened::Resumed);
}

#[test]
fn a_file_that_is_not_sqlite_is_refused_and_untouched() {
    let dir = TempDir::new("notsqlite");
    let mut noise = Vec::new();
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    for _ in 0..10_000 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        noise.push(x as u8);
    }
    for (name, bytes) in [
        ("text.sqlite", b"name,score\nv3,1.5\n".repeat(100)),
        ("random.sqlite", noise),
        ("empty.sqlite", Vec::new()),
    ] {
        let path = dir.join(name);
        fs::write(&path, &bytes).unwrap();
        let before = snapshot(&dir.0);
        let err = Store::create_or_open(&path, &init(&sweep(&[]), &[]))
            .err()
            .unwrap();
        assert!(matches!(err, StoreError::NotOurs { .. }), "{name}: {err}");
        assert!(err.to_string().contains("left untouched"), "{err}");
        eprintln!("{err}");
        let err = Store::open_read_only(&path).err().unwrap();
        assert!(matches!(err, StoreError::NotOurs { .. }), "{name}: {err}");
        assert_eq!(snapshot(&dir.0), before, "{name}: nothing written or added");
    }
    let err = Store::open_read_only(dir.join("absent.sqlite"))
        .err()
        .unwrap();
    assert!(matches!(err, StoreError::Missing { .. }), "{err}");
}

#[test]
fn a_foreign_sqlite_database_is_refused_and_untouched() {
    let dir = TempDir::new("foreign");
    let path = dir.join("other.sqlite");
    {
        let conn = Connection::open(&path).unwrap();
        conn.execute_batch(
            "CREATE TABLE foo (a INTEGER, b TEXT); INSERT INTO foo VALUES (1, 'x'), (2, 'y');",
        )
        .unwrap();
    }
    let before = snapshot(&dir.0);
    let err = Store::create_or_open(&path, &init(&sweep(&[]), &[]))
        .err()
        .unwrap();
    assert!(matches!(err, StoreError::NotOurs { .. }), "{err}");
    assert!(err.to_string().contains("another program"), "{err}");
    eprintln!("{err}");
    assert!(Store::open_read_only(&path).is_err());
    assert_eq!(snapshot(&dir.0), before);

    // Another program's application id.
    let path = dir.join("app.sqlite");
    {
        let conn = Connection::open(&path).unwrap();
        conn.execute_batch("PRAGMA application_id = 1234; CREATE TABLE t (x);")
            .unwrap();
    }
    let before = snapshot(&dir.0);
    let err = Store::create_or_open(&path, &init(&sweep(&[]), &[]))
        .err()
        .unwrap();
    assert!(err.to_string().contains("0x000004d2"), "{err}");
    assert_eq!(snapshot(&dir.0), before);
}

#[test]
fn another_schema_version_is_refused_and_untouched() {
    let dir = TempDir::new("version");
    let path = dir.join("s.sqlite");
    drop(open(&path));
    {
        let conn = Connection::open(&path).unwrap();
        conn.pragma_update(None, "user_version", SCHEMA_VERSION + 1)
            .unwrap();
    }
    let before = snapshot(&dir.0);
    for err in [
        Store::create_or_open(&path, &init(&sweep(&[]), &[]))
            .err()
            .unwrap(),
        Store::open_read_only(&path).err().unwrap(),
    ] {
        match err {
            StoreError::SchemaVersion {
                found, expected, ..
            } => assert_eq!((found, expected), (SCHEMA_VERSION + 1, SCHEMA_VERSION)),
            other => panic!("expected SchemaVersion, got {other}"),
        }
    }
    assert_eq!(snapshot(&dir.0), before);
}

/// A store with every job done, closed (its write-ahead log checkpointed away).
fn filled_store(dir: &TempDir, name: &str) -> PathBuf {
    let path = dir.join(name);
    let (mut store, _) = open(&path);
    let jobs = jobs();
    store.insert_jobs(&jobs).unwrap();
    for job in &jobs {
        lease_and_complete(&mut store, job, "w");
    }
    drop(store);
    assert!(!sibling(&path, "-wal").exists());
    path
}

#[test]
fn a_truncated_or_damaged_store_is_an_error_and_untouched() {
    let dir = TempDir::new("truncated");
    let path = filled_store(&dir, "full.sqlite");
    let full = fs::read(&path).unwrap();
    assert!(full.len() > 8 * 4096, "{} bytes", full.len());
    for keep in [10, 99, 100, 4096, full.len() / 2, full.len() - 4096] {
        let cut = dir.join(&format!("cut-{keep}.sqlite"));
        fs::write(&cut, &full[..keep]).unwrap();
        let before = snapshot_stores(&dir.0);
        let err = Store::create_or_open(&cut, &init(&sweep(&[]), &[]))
            .err()
            .unwrap_or_else(|| panic!("{keep} bytes opened"));
        assert!(matches!(err, StoreError::Corrupt { .. }), "{keep}: {err}");
        eprintln!("{err}");
        assert!(err.to_string().contains("truncated"), "{err}");
        assert!(Store::open_read_only(&cut).is_err());
        assert_eq!(snapshot_stores(&dir.0), before, "{keep}");
    }
    // Garbage over the pages after the first: refused at open or by every read of the
    // results, never a panic.
    let mut damaged = full.clone();
    for (i, b) in damaged[4096..].iter_mut().enumerate() {
        *b = (i as u8).wrapping_mul(37) ^ 0x5a;
    }
    let bad = dir.join("damaged.sqlite");
    fs::write(&bad, &damaged).unwrap();
    let before = snapshot_stores(&dir.0);
    match Store::open_read_only(&bad) {
        Err(e) => assert!(matches!(e, StoreError::Corrupt { .. }), "{e}"),
        Ok(store) => {
            let e = store.check_integrity().unwrap_err();
            assert!(matches!(e, StoreError::Corrupt { .. }), "{e}");
            assert!(store.digest().is_err());
            assert!(store.load_results().is_err());
        }
    }
    match Store::create_or_open(&bad, &init(&sweep(&[]), &[])) {
        Err(e) => {
            assert!(matches!(e, StoreError::Corrupt { .. }), "{e}");
            eprintln!("{e}");
        }
        Ok(_) => panic!("a damaged store opened for writing"),
    }
    assert_eq!(snapshot_stores(&dir.0), before);
}

#[test]
fn the_digest_does_not_depend_on_how_the_sweep_ran() {
    let dir = TempDir::new("digest");
    let jobs = jobs();
    let (mut a, _) = open(&dir.join("a.sqlite"));
    a.insert_jobs(&jobs).unwrap();
    for job in &jobs {
        lease_and_complete(&mut a, job, "w1");
    }
    // B: other workers, reverse order, failed attempts, a coordinator restart.
    let b_path = dir.join("b.sqlite");
    {
        let (mut b, _) = open(&b_path);
        b.insert_jobs(&jobs).unwrap();
        for job in jobs.iter().rev().take(2) {
            b.lease(&job.id, "w9", 0).unwrap();
            assert_eq!(
                b.release(&job.id, "killed", 5).unwrap(),
                Released::Requeued { attempts: 1 }
            );
            lease_and_complete(&mut b, job, "w7");
        }
        b.lease(&jobs[0].id, "w3", 0).unwrap();
    }
    let (mut b, _) = open(&b_path);
    assert_eq!(b.reset_leases().unwrap(), 1);
    for (i, job) in jobs.iter().enumerate().rev().skip(2) {
        lease_and_complete(&mut b, job, &format!("w{i}"));
    }
    assert_eq!(b.counts().unwrap(), a.counts().unwrap());
    let digest = a.digest().unwrap();
    assert_eq!(digest.len(), 64);
    assert_eq!(b.digest().unwrap(), digest);
    assert_eq!(b.load_results().unwrap(), a.load_results().unwrap());

    // A missing job or a changed value changes it.
    let (mut c, _) = open(&dir.join("c.sqlite"));
    c.insert_jobs(&jobs).unwrap();
    for job in &jobs[1..] {
        lease_and_complete(&mut c, job, "w1");
    }
    assert_ne!(c.digest().unwrap(), digest);
    let mut r = results(&jobs[0]);
    r[1].targets[0].scores[3] += 0.5;
    c.lease(&jobs[0].id, "w", 0).unwrap();
    c.complete(&jobs[0].id, &jobs[0].runs, &r, 0.0).unwrap();
    assert_ne!(c.digest().unwrap(), digest);
}

#[test]
fn the_digest_covers_every_result_column() {
    let dir = TempDir::new("columns");
    let (store, _) = open(&dir.join("s.sqlite"));
    // And of the version 2 tables that `indoor merge` still makes from older shards.
    let version_2 = Connection::open_in_memory().unwrap();
    version_2.execute_batch(&schema::schema_sql(2)).unwrap();
    for (conn, table, columns) in [
        (
            &store.conn,
            "runs",
            schema::checksum_run_columns(SCHEMA_VERSION),
        ),
        (&store.conn, "run_targets", schema::TARGET_COLUMNS.to_vec()),
        (&version_2, "runs", schema::run_columns(2)),
        (&version_2, "run_targets", schema::TARGET_COLUMNS.to_vec()),
    ] {
        let mut stmt = conn
            .prepare(&format!("SELECT name FROM pragma_table_info('{table}')"))
            .unwrap();
        let names: Vec<String> = stmt
            .query_map([], |r| r.get(0))
            .unwrap()
            .map(|r| r.unwrap())
            .collect();
        assert_eq!(names, columns, "{table}");
    }
}

#[test]
fn results_round_trip() {
    let dir = TempDir::new("roundtrip");
    let (mut store, _) = open(&dir.join("s.sqlite"));
    let jobs = jobs();
    store.insert_jobs(&jobs).unwrap();
    // Complete in reverse: loading is still in plan order.
    for job in jobs.iter().rev() {
        lease_and_complete(&mut store, job, "w");
    }
    let stored = store.load_results().unwrap();
    let expected: Vec<(usize, usize, &RunSpec)> = jobs
        .iter()
        .enumerate()
        .flat_map(|(j, job)| job.runs.iter().enumerate().map(move |(i, r)| (j, i, r)))
        .collect();
    assert_eq!(stored.len(), expected.len());
    let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    for (run, &(j, i, spec)) in stored.iter().zip(&expected) {
        let result = fake_result(spec);
        assert_eq!(run.job_id, jobs[j].id);
        assert_eq!((run.job_ordinal, run.run_index), (j as u64, i as u32));
        assert_eq!(run.train_world, spec.train.name());
        assert_eq!(run.train_sigma, spec.train.sigma().get());
        assert_eq!(run.agent, spec.agent.name());
        assert_eq!(run.seed, spec.seed);
        assert_eq!(run.identity, spec.identity());
        assert_eq!(run.train_returns, None, "block means only, by default");
        let means: Vec<f64> = result
            .train_returns
            .chunks(spec.protocol.train_episodes_per_block)
            .map(|b| b.iter().sum::<f64>() / b.len() as f64)
            .collect();
        assert_eq!(run.train_block_means, f32s(&means));
        assert_eq!(run.train_truncated, result.train_truncated);
        assert_eq!(run.visited_states, result.visited_states);
        assert_eq!(run.taken_rows, result.taken_rows);
        assert_eq!(run.steps, result.steps);
        assert_eq!(run.targets.len(), result.targets.len());
        for (s, t) in run.targets.iter().zip(&result.targets) {
            assert_eq!(s.target, t.target);
            assert_eq!(s.scores, f32s(&t.scores));
            assert_eq!(s.truncated, t.truncated);
        }
    }
    // The encodings themselves.
    assert_eq!(
        blob::f32_blob(&[1.0, -2.5]),
        [0, 0, 0x80, 0x3f, 0, 0, 0x20, 0xc0]
    );
    assert_eq!(
        blob::f32s(&blob::f32_blob(&[0.1, 1e30])).unwrap(),
        [0.1f32, 1e30]
    );
    assert_eq!(
        blob::u64_blob(&[1, 1 << 63]),
        [1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x80]
    );
    assert!(blob::f32s(&[0; 5]).is_err());
    // The view.
    let curves = count(&store, "curves");
    assert_eq!(
        curves,
        stored.iter().map(|r| r.targets.len() as i64).sum::<i64>()
    );
}

#[test]
fn a_job_is_retried_then_failed() {
    let dir = TempDir::new("retry");
    let (mut store, _) = open(&dir.join("s.sqlite"));
    let jobs = jobs();
    store.insert_jobs(&jobs).unwrap();
    let id = &jobs[0].id;
    for attempt in 1..=2 {
        assert!(store.lease(id, "w", now_ms()).unwrap());
        assert_eq!(
            store.release(id, &format!("boom {attempt}"), 3).unwrap(),
            Released::Requeued { attempts: attempt }
        );
        assert_eq!(store.next_pending(1).unwrap()[0], *id, "retried first");
    }
    assert!(store.lease(id, "w", now_ms()).unwrap());
    assert_eq!(
        store.release(id, "boom 3", 3).unwrap(),
        Released::Failed { attempts: 3 }
    );
    assert_eq!(store.counts().unwrap().failed, 1);
    assert_eq!(
        store.failed_jobs().unwrap(),
        [FailedJob {
            job_id: id.clone(),
            ordinal: 0,
            layout: jobs[0].runs[0].train.layout_name().to_string(),
            attempts: 3,
            error: Some("boom 3".into()),
        }]
    );
    assert!(
        !store.lease(id, "w", now_ms()).unwrap(),
        "failed jobs are not leased"
    );
    assert_eq!(store.release(id, "again", 3).unwrap(), Released::NotLeased);
    // A late good result of a failed job is still taken.
    assert!(
        store
            .complete(id, &jobs[0].runs, &results(&jobs[0]), 1.0)
            .unwrap()
    );
    assert_eq!(store.counts().unwrap().failed, 0);
    // Failed jobs are tried afresh on resume.
    assert!(store.lease(&jobs[1].id, "w", now_ms()).unwrap());
    store.release(&jobs[1].id, "x", 1).unwrap();
    assert_eq!(store.requeue_failed().unwrap(), 1);
    assert_eq!(store.counts().unwrap().failed, 0);
    assert!(store.lease(&jobs[1].id, "w", now_ms()).unwrap());
    assert_eq!(
        store.release(&jobs[1].id, "y", 2).unwrap(),
        Released::Requeued { attempts: 1 }
    );
    assert!(matches!(
        store.lease("nope", "w", 0),
        Err(StoreError::UnknownJob(_))
    ));
    assert!(matches!(
        store.release("nope", "w", 3),
        Err(StoreError::UnknownJob(_))
    ));
}

#[test]
fn leases_of_a_dead_coordinator_are_reset() {
    let dir = TempDir::new("leases");
    let path = dir.join("s.sqlite");
    let jobs = jobs();
    {
        let (mut store, _) = open(&path);
        store.insert_jobs(&jobs).unwrap();
        store.lease(&jobs[0].id, "w1", 123).unwrap();
        store.lease(&jobs[2].id, "w2", 456).unwrap();
        let leases = store.leases().unwrap();
        assert_eq!(leases.len(), 2);
        assert_eq!(
            (leases[1].worker.as_str(), leases[1].deadline_ms),
            ("w2", 456)
        );
    }
    let (mut store, _) = open(&path);
    assert_eq!(store.counts().unwrap().leased, 2);
    assert_eq!(store.reset_leases().unwrap(), 2);
    assert!(store.leases().unwrap().is_empty());
    assert_eq!(store.counts().unwrap().pending, jobs.len() as u64);
    assert_eq!(store.next_pending(1).unwrap()[0], jobs[0].id);
}

#[test]
fn readers_follow_a_running_sweep() {
    let dir = TempDir::new("readers");
    let path = dir.join("s.sqlite");
    let (mut writer, _) = open(&path);
    let jobs = jobs();
    writer.insert_jobs(&jobs).unwrap();
    let mut reader = Store::open_read_only(&path).unwrap();
    assert_eq!(reader.counts().unwrap().pending, jobs.len() as u64);
    lease_and_complete(&mut writer, &jobs[0], "w");
    assert_eq!(reader.counts().unwrap().done, 1);
    assert_eq!(reader.digest().unwrap(), writer.digest().unwrap());
    assert_eq!(reader.load_results().unwrap().len(), jobs[0].runs.len());
    assert!(matches!(
        reader.lease(&jobs[1].id, "w", 0),
        Err(StoreError::ReadOnly { .. })
    ));
    assert!(matches!(
        reader.finish_sweep(),
        Err(StoreError::ReadOnly { .. })
    ));
    // A second writer is refused while the first is open, and welcome after.
    let err = Store::create_or_open(&path, &init(&sweep(&[]), &[]))
        .err()
        .unwrap();
    assert!(matches!(err, StoreError::Locked { .. }), "{err}");
    eprintln!("{err}");
    drop(writer);
    assert_eq!(reader.counts().unwrap().done, 1);
    drop(reader);
    assert_eq!(open(&path).1, Opened::Resumed);
}

#[test]
fn results_that_do_not_fit_the_job_are_rejected() {
    let dir = TempDir::new("bad");
    let (mut store, _) = open(&dir.join("s.sqlite"));
    let jobs = jobs();
    store.insert_jobs(&jobs).unwrap();
    let job = &jobs[0];
    store.lease(&job.id, "w", 0).unwrap();
    let good = results(job);
    let mut cases: Vec<(&str, Vec<RunResult>)> = Vec::new();
    cases.push(("missing run", good[1..].to_vec()));
    let mut r = good.clone();
    r[0].targets[0].scores.pop();
    cases.push(("short curve", r));
    let mut r = good.clone();
    r[0].targets[0].target = "elsewhere".into();
    cases.push(("wrong target", r));
    let mut r = good.clone();
    r[1].targets.pop();
    cases.push(("missing target", r));
    let mut r = good.clone();
    r[0].visited_states.words.pop();
    cases.push(("short bitset", r));
    let mut r = good.clone();
    r[0].train_returns.clear();
    cases.push(("no returns", r));
    for (what, r) in cases {
        let err = store.complete(&job.id, &job.runs, &r, 1.0).err();
        assert!(
            matches!(err, Some(StoreError::BadResult { .. })),
            "{what}: {err:?}"
        );
    }
    let err = store
        .complete(&job.id, &jobs[1].runs, &results(&jobs[1]), 1.0)
        .err();
    assert!(
        matches!(err, Some(StoreError::BadResult { .. })),
        "other job's runs"
    );
    let err = store.complete("nope", &job.runs, &good, 1.0).err();
    assert!(matches!(err, Some(StoreError::BadResult { .. })), "{err:?}");
    assert_eq!(count(&store, "runs"), 0);
    assert_eq!(count(&store, "run_targets"), 0);
    assert_eq!(store.counts().unwrap().leased, 1);
    assert!(store.complete(&job.id, &job.runs, &good, 1.0).unwrap());

    let mut forged = jobs[1].clone();
    forged.runs.pop();
    assert!(matches!(
        store.insert_jobs(&[forged]),
        Err(StoreError::BadJob { .. })
    ));
}

#[test]
fn creation_leaves_no_temporary_files() {
    let dir = TempDir::new("tmpfiles");
    let path = dir.join("s.sqlite");
    let (store, opened) = open(&path);
    assert_eq!(opened, Opened::Created);
    let names: Vec<String> = snapshot(&dir.0).into_keys().collect();
    assert!(names.iter().all(|n| n.starts_with("s.sqlite")), "{names:?}");
    drop(store);
    let names: Vec<String> = snapshot(&dir.0).into_keys().collect();
    // The writer's lock is on the file itself: no lock file beside it.
    assert_eq!(names, ["s.sqlite"]);
    // The file itself says what it is.
    let header = fs::read(&path).unwrap();
    assert_eq!(&header[68..72], &APPLICATION_ID.to_be_bytes());
    assert_eq!(header[18..20], [2, 2], "WAL mode is recorded in the file");
}

/// The child of `a_writer_killed_mid_transaction_loses_nothing_committed`: completes two
/// jobs, then dies by SIGABRT halfway through writing a third.
#[test]
#[ignore = "run by a_writer_killed_mid_transaction_loses_nothing_committed"]
fn crash_child() {
    let Some(path) = std::env::var_os("INDOOR_STORE_CRASH_PATH") else {
        return;
    };
    let path = PathBuf::from(path);
    let (mut store, _) = open(&path);
    let jobs = jobs();
    store.insert_jobs(&jobs).unwrap();
    lease_and_complete(&mut store, &jobs[0], "w");
    lease_and_complete(&mut store, &jobs[1], "w");
    store.lease(&jobs[2].id, "w", 0).unwrap();
    let tx = store.conn.transaction().unwrap();
    tx.execute(
        "INSERT INTO runs SELECT ?1, run_index + 100, train_world, train_layout,
            train_dynamics, train_sigma, agent, seed, run_identity, train_block_means,
            train_returns, train_truncated, visited_states_len, visited_states_count, visited_states,
            taken_rows_len, taken_rows_count, taken_rows, steps, fidelity FROM runs
         WHERE job_id = ?2",
        [&jobs[2].id, &jobs[0].id],
    )
    .unwrap();
    tx.execute(
        "UPDATE jobs SET state = 'done' WHERE job_id = ?1",
        [&jobs[2].id],
    )
    .unwrap();
    std::process::abort();
}

#[test]
fn a_writer_killed_mid_transaction_loses_nothing_committed() {
    let dir = TempDir::new("crash");
    let path = dir.join("s.sqlite");
    let status = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "tests::crash_child", "--ignored", "--nocapture"])
        .env("INDOOR_STORE_CRASH_PATH", &path)
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(!status.success(), "the child was to abort");
    assert!(
        sibling(&path, "-wal").exists(),
        "the child died without a checkpoint"
    );
    let jobs = jobs();
    let (mut store, opened) = open(&path);
    assert_eq!(opened, Opened::Resumed, "the lock died with its holder");
    let c = store.counts().unwrap();
    assert_eq!((c.done, c.leased), (2, 1));
    assert_eq!(
        count(&store, "runs") as usize,
        jobs[0].runs.len() + jobs[1].runs.len(),
        "the half-written job left nothing"
    );
    // The same two jobs done without a crash give the same digest.
    let (mut clean, _) = open(&dir.join("clean.sqlite"));
    clean.insert_jobs(&jobs).unwrap();
    lease_and_complete(&mut clean, &jobs[0], "x");
    lease_and_complete(&mut clean, &jobs[1], "x");
    assert_eq!(store.digest().unwrap(), clean.digest().unwrap());
    assert_eq!(store.reset_leases().unwrap(), 1);
    assert!(lease_and_complete(&mut store, &jobs[2], "w"));
}

/// Throughput of the writer with `synchronous = FULL` and of the checks, on a store of a
/// few thousand runs: `cargo test -p indoor-coordinator --release store_timing -- --ignored --nocapture`.
#[test]
#[ignore = "a measurement, not a check"]
fn store_timing() {
    let dir = TempDir::new("timing");
    let path = dir.join("s.sqlite");
    let s = sweep(&[
        "seeds=400",
        "protocol.blocks=100",
        "protocol.train_episodes_per_block=10",
    ]);
    let jobs = s.plan().jobs;
    let (mut store, _) = Store::create_or_open(&path, &init(&s, &["seeds=400"])).unwrap();
    store.insert_jobs(&jobs).unwrap();
    let t = std::time::Instant::now();
    let mut runs = 0;
    for job in &jobs {
        lease_and_complete(&mut store, job, "w");
        runs += job.runs.len();
    }
    let write = t.elapsed();
    eprintln!(
        "{} jobs, {runs} runs written in {write:?} ({:?} per job: lease + complete)",
        jobs.len(),
        write / jobs.len() as u32
    );
    let t = std::time::Instant::now();
    let d = store.digest().unwrap();
    eprintln!("digest {d} in {:?}", t.elapsed());
    let t = std::time::Instant::now();
    assert_eq!(store.load_results().unwrap().len(), runs);
    eprintln!("load_results in {:?}", t.elapsed());
    drop(store);
    let size = fs::metadata(&path).unwrap().len();
    let t = std::time::Instant::now();
    let store = Store::open_read_only(&path).unwrap();
    eprintln!("open_read_only in {:?}", t.elapsed());
    let t = std::time::Instant::now();
    store.check_integrity().unwrap();
    eprintln!(
        "full quick_check of {} MB in {:?}",
        size / 1_000_000,
        t.elapsed()
    );
}

/// The test sweep's shard `index` of `count` in a store at `path`, its jobs completed with
/// fake results (all of them, or only the first `done`).
fn shard_store(path: &Path, s: &Sweep, index: u32, count: u32, done: Option<usize>) {
    let shard = Shard { index, count };
    let plan = s.plan();
    let jobs = s.shard_jobs(&plan, shard);
    let (mut store, _) = Store::create_or_open(path, &shard_init(s, shard)).unwrap();
    store.insert_jobs_at(&jobs).unwrap();
    for (_, job) in jobs.iter().take(done.unwrap_or(usize::MAX)) {
        assert!(lease_and_complete(&mut store, job, "w"));
    }
    if done.is_none() {
        store.finish_sweep().unwrap();
    }
}

/// An R* value of a target (of no real model: the store keeps what it is given).
fn optimal(target: &str, r_star: f64) -> OptimalReturn {
    OptimalReturn {
        target: target.into(),
        layout_text: "%%%\n".into(),
        model_dynamics: "random".into(),
        physics: false,
        clipped: false,
        draws: 2,
        r_star,
        noise_draws: 2,
    }
}

/// The store keeps the R* of its sweep: finite values only (JSON has no NaN; a report
/// solves what is not kept), given back for the same fingerprint only.
#[test]
fn optimal_returns_are_kept_for_their_sweep() {
    let dir = TempDir::new("optimal");
    let (store, _) = open(&dir.join("s.sqlite"));
    let fingerprint = sweep(&[]).fingerprint();
    assert!(store.optimal_returns(&fingerprint).unwrap().is_none());
    let values = [
        optimal("b", f64::NAN),
        optimal("a", 1.5),
        optimal("c", -2.25),
    ];
    store
        .save_optimal_returns(&fingerprint, &OptimalReturns::from_entries(values))
        .unwrap();
    let kept = store.optimal_returns(&fingerprint).unwrap().unwrap();
    assert_eq!(kept.entries(), [optimal("a", 1.5), optimal("c", -2.25)]);
    assert!(store.optimal_returns("another sweep").unwrap().is_none());
}

/// What `indoor run --shard` makes the store of `shard` of the test sweep with.
fn shard_init(s: &Sweep, shard: Shard) -> SweepInit {
    let plan = s.plan();
    let mut i = init(s, &[]);
    i.shard = Some(ShardInfo {
        shard,
        shard_jobs: s.shard_jobs(&plan, shard).len() as u64,
        plan_jobs: plan.jobs.len() as u64,
    });
    i
}

fn merge(out: &Path, shards: &[PathBuf]) -> Result<MergeSummary> {
    merge_shards(out, shards, &MergeOptions::default(), &|f| {
        format!("id-{f}")
    })
}

#[test]
fn merged_shards_have_the_digest_and_order_of_a_whole_store() {
    let dir = TempDir::new("merge");
    let s = sweep(&[]);
    let whole = dir.join("whole.sqlite");
    {
        let (mut store, _) = open(&whole);
        store.insert_jobs(&s.plan().jobs).unwrap();
        for job in &s.plan().jobs {
            assert!(lease_and_complete(&mut store, job, "w"));
        }
    }
    let shards: Vec<PathBuf> = (0..3)
        .map(|i| dir.join(&format!("shard-{i}.sqlite")))
        .collect();
    for (i, p) in shards.iter().enumerate() {
        shard_store(p, &s, i as u32, 3, None);
    }
    let out = dir.join("merged.sqlite");
    // Any order of the arguments.
    let given = [shards[2].clone(), shards[0].clone(), shards[1].clone()];
    let summary = merge(&out, &given).unwrap();
    let whole = Store::open_read_only(&whole).unwrap();
    assert_eq!(summary.digest, whole.digest().unwrap());
    assert_eq!(summary.counts.done, s.plan().jobs.len() as u64);
    let merged = Store::open_read_only(&out).unwrap();
    assert_eq!(
        merged.load_results().unwrap(),
        whole.load_results().unwrap()
    );
    assert!(merged.shard_info().unwrap().is_none());
    assert!(merged.sweep_info().unwrap().finished_at_ms.is_some());
    let provenance: serde_json::Value =
        serde_json::from_str(&merged.meta("merged_from").unwrap().unwrap()).unwrap();
    assert_eq!(provenance.as_array().unwrap().len(), 3);
    assert_eq!(merged.sessions().unwrap().len(), 3);
    assert!(merged.optimal_returns(&s.fingerprint()).unwrap().is_none());
    drop(merged);
    // R* kept by shards (shard 0 solves it) is kept when they agree, dropped when not.
    let star = |r_star: f64| OptimalReturns::from_entries([optimal("v3/random/0.5", r_star)]);
    let keep = |index: u32, r_star: f64| {
        let init = shard_init(&s, Shard { index, count: 3 });
        let (store, _) = Store::create_or_open(&shards[index as usize], &init).unwrap();
        store
            .save_optimal_returns(&s.fingerprint(), &star(r_star))
            .unwrap();
    };
    let kept = |out: &Path| {
        Store::open_read_only(out)
            .unwrap()
            .optimal_returns(&s.fingerprint())
            .unwrap()
            .map(|o| o.entries())
    };
    keep(0, 401.5);
    merge(&out, &shards).unwrap();
    assert_eq!(kept(&out), Some(star(401.5).entries()));
    keep(1, 401.5);
    merge(&out, &shards).unwrap();
    assert_eq!(kept(&out), Some(star(401.5).entries()));
    keep(2, 402.5);
    let summary = merge(&out, &shards).unwrap();
    assert_eq!(kept(&out), None);
    assert_eq!(summary.digest, whole.digest().unwrap());
    // Merging again replaces the earlier merge; a store that is not a merge is never replaced.
    assert!(merge(&out, &shards).unwrap().replaced);
    let before = snapshot_stores(&dir.0);
    let e = merge(&dir.join("whole.sqlite"), &shards).unwrap_err();
    assert!(e.to_string().contains("not a merged store"), "{e}");
    assert_eq!(snapshot_stores(&dir.0), before);
}

#[test]
fn merge_refuses_missing_duplicate_foreign_and_unfinished_shards() {
    let dir = TempDir::new("merge-refusals");
    // 3 seed blocks of each of the 2 layouts: every shard gets one job of each.
    let s = sweep(&["seeds=6"]);
    let p: Vec<PathBuf> = (0..3).map(|i| dir.join(&format!("s{i}.sqlite"))).collect();
    shard_store(&p[0], &s, 0, 3, None);
    shard_store(&p[1], &s, 1, 3, Some(1));
    shard_store(&p[2], &s, 2, 3, None);
    let other = dir.join("other.sqlite");
    shard_store(&other, &sweep(&["seeds=8"]), 1, 3, None);
    let out = dir.join("out.sqlite");
    let err = |shards: &[&PathBuf]| {
        let shards: Vec<PathBuf> = shards.iter().map(|p| (*p).clone()).collect();
        merge(&out, &shards).unwrap_err().to_string()
    };
    let e = err(&[&p[0], &p[2]]);
    assert!(e.contains("missing shard 1/3"), "{e}");
    let e = err(&[&p[0], &p[0], &p[1], &p[2]]);
    assert!(e.contains("shard 0/3 given twice"), "{e}");
    let e = err(&[&p[0], &other, &p[2]]);
    assert!(
        e.contains("another sweep") && e.contains("other.sqlite"),
        "{e}"
    );
    let e = err(&[&p[0], &p[1], &p[2]]);
    assert!(e.contains("unfinished") && e.contains("s1.sqlite"), "{e}");
    assert!(!out.exists(), "nothing written");
    let partial = merge_shards(
        &out,
        &p,
        &MergeOptions {
            allow_unfinished: true,
        },
        &|f| f.to_string(),
    )
    .unwrap();
    assert!(partial.counts.pending > 0);
    assert!(
        Store::open_read_only(&out)
            .unwrap()
            .sweep_info()
            .unwrap()
            .finished_at_ms
            .is_none()
    );
}

#[test]
fn a_shard_store_is_refused_to_another_shard_and_to_a_whole_run() {
    let dir = TempDir::new("shard-identity");
    let s = sweep(&[]);
    let path = dir.join("s.sqlite");
    shard_store(&path, &s, 0, 2, Some(1));
    let before = snapshot_stores(&dir.0);
    let mut other = init(&s, &[]);
    other.shard = Some(ShardInfo {
        shard: Shard { index: 1, count: 2 },
        shard_jobs: 1,
        plan_jobs: 1,
    });
    let e = Store::create_or_open(&path, &other).err().unwrap();
    assert!(e.to_string().contains("it holds shard 0/2"), "{e}");
    assert!(e.to_string().contains("this run is shard 1/2"), "{e}");
    let e = Store::create_or_open(&path, &init(&s, &[])).err().unwrap();
    assert!(matches!(e, StoreError::ShardMismatch { .. }), "{e}");
    assert_eq!(snapshot_stores(&dir.0), before, "nothing written");
}

#[test]
fn the_digest_of_known_results_is_unchanged() {
    let dir = TempDir::new("golden");
    let path = filled_store(&dir, "g.sqlite");
    let store = Store::open_read_only(&path).unwrap();
    // Schema version 3 (block means, digest format 2) changed it on purpose (CHANGELOG);
    // version 2 stores keep theirs (`stores_of_versions_1_and_2_are_read_as_before...`).
    assert_eq!(
        store.digest().unwrap(),
        "4acad37e09f3ae49eb6dc949fec712ea83f7f3179bf87e966d3b34ecfba17db4"
    );
}

/// The value of one blob column of one row, changed in place through SQLite (a value SQLite
/// sees as valid: only the checksum can tell).
fn overwrite_blob(path: &Path, job_id: &str) {
    let conn = Connection::open(path).unwrap();
    let blob: Vec<u8> = conn
        .query_row(
            "SELECT curve FROM run_targets WHERE job_id = ?1 AND run_index = 1 AND target_index = 0",
            [job_id],
            |r| r.get(0),
        )
        .unwrap();
    let mut changed = blob.clone();
    changed[4..12].copy_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8]);
    assert_ne!(changed, blob);
    conn.execute(
        "UPDATE run_targets SET curve = ?2 WHERE job_id = ?1 AND run_index = 1 AND target_index = 0",
        params![job_id, changed],
    )
    .unwrap();
}

/// The repair a damaged shard's store names is the shard's own run: followed literally it
/// must resume that shard (`--shard I/N`), not start a whole sweep in the shard's file.
#[test]
fn a_damaged_shard_names_its_shard_in_the_repair() {
    let dir = TempDir::new("damaged-shard");
    let path = dir.join("shard-1.sqlite");
    let s = sweep(&[]);
    shard_store(&path, &s, 1, 2, None);
    let shard = Shard { index: 1, count: 2 };
    let job = s.shard_jobs(&s.plan(), shard)[0].1.id.clone();
    overwrite_blob(&path, &job);
    let store = Store::open_read_only(&path).unwrap();
    let e = store.digest().unwrap_err();
    assert!(
        matches!(e, StoreError::Damaged { shard: Some(s), .. } if s == shard),
        "{e}"
    );
    assert!(e.to_string().contains("--shard 1/2 --rerun-damaged"), "{e}");
    drop(store);
    let e = Store::create_or_open(&path, &shard_init(&s, shard))
        .err()
        .unwrap();
    assert!(e.to_string().contains("--shard 1/2 --rerun-damaged"), "{e}");
    // A whole sweep's store names no shard.
    let whole = filled_store(&dir, "whole.sqlite");
    overwrite_blob(&whole, &jobs()[0].id);
    let e = Store::open_read_only(&whole).unwrap().digest().unwrap_err();
    assert!(
        e.to_string().contains("indoor run CONFIG --rerun-damaged"),
        "{e}"
    );
}

#[test]
fn damaged_results_are_named_refused_and_redone() {
    let dir = TempDir::new("checksums");
    let path = filled_store(&dir, "s.sqlite");
    let jobs = jobs();
    let want = Store::open_read_only(&path).unwrap().digest().unwrap();
    {
        let store = Store::open_read_only(&path).unwrap();
        let check = store.verify_results().unwrap();
        assert!(check.checksums && check.damaged.is_empty());
        assert_eq!(check.verified, jobs.len() as u64);
    }
    overwrite_blob(&path, &jobs[2].id);
    // Results of a pending job, and of a job the store does not hold.
    {
        let conn = Connection::open(&path).unwrap();
        // As another program might write it: without the foreign keys' checks.
        conn.pragma_update(None, "foreign_keys", false).unwrap();
        conn.execute(
            "UPDATE jobs SET state = 'pending' WHERE job_id = ?1",
            [&jobs[3].id],
        )
        .unwrap();
        conn.execute(
            "INSERT INTO run_targets (job_id, run_index, target_index, target, target_layout,
                target_dynamics, target_sigma, blocks, curve, truncated)
             VALUES ('feedfeed', 0, 0, 't', 'v3', 'random', 0.5, 1, x'00000000', 0)",
            [],
        )
        .unwrap();
    }
    let store = Store::open_read_only(&path).unwrap();
    store.check_integrity().unwrap();
    let damaged = store.verify_results().unwrap().damaged;
    let ids: Vec<&str> = damaged.iter().map(|d| d.job_id.as_str()).collect();
    assert_eq!(ids, [jobs[2].id.as_str(), jobs[3].id.as_str(), "feedfeed"]);
    assert!(
        damaged[0].reason.contains("checksum"),
        "{}",
        damaged[0].reason
    );
    assert!(
        damaged[1].reason.contains("pending"),
        "{}",
        damaged[1].reason
    );
    assert_eq!(damaged[2].ordinal, None);
    for e in [
        store.digest().unwrap_err(),
        store.load_results().unwrap_err(),
    ] {
        match &e {
            StoreError::Damaged { jobs: named, .. } => assert_eq!(named, &ids),
            other => panic!("expected Damaged, got {other}"),
        }
        assert!(e.to_string().contains("--rerun-damaged"), "{e}");
    }
    drop(store);
    // A resume refuses it and writes nothing.
    let before = snapshot_stores(&dir.0);
    let e = Store::create_or_open(&path, &init(&sweep(&[]), &[]))
        .err()
        .unwrap();
    assert!(matches!(e, StoreError::Damaged { .. }), "{e}");
    assert_eq!(snapshot_stores(&dir.0), before);
    // The repair: their results go, the jobs are pending again, and done again they give
    // the digest of the undamaged store.
    let resume = ResumeOptions {
        rerun_damaged: true,
    };
    let (mut store, _) =
        Store::create_or_open_with(&path, &init(&sweep(&[]), &[]), resume).unwrap();
    assert_eq!(store.rerun_damaged().unwrap().len(), 3);
    assert!(store.verify_results().unwrap().damaged.is_empty());
    let c = store.counts().unwrap();
    assert_eq!((c.pending, c.done), (2, jobs.len() as u64 - 2));
    let (_, error): (String, Option<String>) = store
        .conn
        .query_row(
            "SELECT state, last_error FROM jobs WHERE job_id = ?1",
            [&jobs[2].id],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .unwrap();
    assert!(error.unwrap().starts_with("damaged results deleted"));
    for job in [&jobs[2], &jobs[3]] {
        assert!(lease_and_complete(&mut store, job, "w"));
    }
    assert_eq!(store.digest().unwrap(), want);
}

/// A copy, in `dir`, of a store of schema version 2 that the last indoor to write that
/// version made of the test sweep (tests/fixtures/store-v2: `whole.sqlite`, `shard-0.sqlite`,
/// `shard-1.sqlite`).
fn version_2_store(dir: &TempDir, name: &str) -> PathBuf {
    let from = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/store-v2")
        .join(name);
    let to = dir.join(name);
    fs::copy(&from, &to).unwrap_or_else(|e| panic!("{}: {e}", from.display()));
    to
}

/// The digest of those stores, as the indoor that made them printed it.
const VERSION_2_DIGEST: &str = "7dd1c65c7e31f5ca049fdb855a811d8df8345a1b2105cca5bbbb2ce0c639a179";

/// The store at `path` (of schema version 2) turned into one of version 1, as an older
/// indoor made it: no `results_checksum` column, no recorded sweep, `user_version` 1.
fn as_version_1(path: &Path) {
    let conn = Connection::open(path).unwrap();
    conn.execute_batch(
        "ALTER TABLE jobs DROP COLUMN results_checksum;
         DELETE FROM meta WHERE key = 'sweep';
         UPDATE meta SET value = '1' WHERE key = 'schema_version';
         PRAGMA user_version = 1;",
    )
    .unwrap();
}

#[test]
fn stores_of_versions_1_and_2_are_read_as_before_but_not_resumed() {
    let dir = TempDir::new("version-2");
    let path = version_2_store(&dir, "whole.sqlite");
    let store = Store::open_read_only(&path).unwrap();
    assert_eq!(store.schema_version(), 2);
    let check = store.verify_results().unwrap();
    assert!(check.checksums && check.damaged.is_empty() && check.verified == 4);
    assert_eq!(store.digest().unwrap(), VERSION_2_DIGEST);
    assert_eq!(
        store.stored_sweep().unwrap().unwrap().fingerprint(),
        sweep(&[]).fingerprint()
    );
    let results = store.load_results().unwrap();
    assert_eq!(
        results.len(),
        4 * 2 * 3 + 4 * 2 * 2,
        "L and G runs of 4 seeds"
    );
    for run in &results {
        // Version 2 kept every episode's return; the block means are made from them.
        let returns = run.train_returns.as_ref().expect("version 2 kept them");
        assert_eq!(returns.len(), 6 * 3);
        let means: Vec<f32> = returns
            .chunks(3)
            .map(|b| (b.iter().map(|&x| f64::from(x)).sum::<f64>() / 3.0) as f32)
            .collect();
        assert_eq!(run.train_block_means, means);
        assert!(run.targets.iter().all(|t| t.scores.len() == 6));
    }
    let mut records = 0;
    store
        .for_each_record(|r| {
            assert_eq!(r.visited_states, results[records].visited_states);
            records += 1;
            Ok(())
        })
        .unwrap();
    assert_eq!(records, results.len());
    drop(store);
    let before = snapshot_stores(&dir.0);
    match Store::create_or_open(&path, &init(&sweep(&[]), &[])) {
        Err(e @ StoreError::OldSchema { found: 2, .. }) => {
            assert!(e.to_string().contains("version 2"), "{e}")
        }
        Err(other) => panic!("expected OldSchema, got {other}"),
        Ok(_) => panic!("a version 2 store was opened for writing"),
    }
    assert_eq!(snapshot_stores(&dir.0), before);

    as_version_1(&path);
    let store = Store::open_read_only(&path).unwrap();
    assert_eq!(store.schema_version(), 1);
    let check = store.verify_results().unwrap();
    assert!(!check.checksums && check.damaged.is_empty() && check.verified == 0);
    // The same digest: the digest's format did not change with version 2's checksums.
    assert_eq!(store.digest().unwrap(), VERSION_2_DIGEST);
    assert_eq!(store.load_results().unwrap(), results);
    assert_eq!(store.stored_sweep().unwrap(), None);
    drop(store);
    assert!(matches!(
        Store::create_or_open(&path, &init(&sweep(&[]), &[])),
        Err(StoreError::OldSchema { found: 1, .. })
    ));
}

#[test]
fn shards_of_versions_1_and_2_merge_into_a_version_2_store() {
    let dir = TempDir::new("merge-v2");
    let shards: Vec<PathBuf> = ["shard-0.sqlite", "shard-1.sqlite"]
        .iter()
        .map(|n| version_2_store(&dir, n))
        .collect();
    let summary = merge(&dir.join("new.sqlite"), &shards).unwrap();
    assert_eq!(summary.digest, VERSION_2_DIGEST);
    let merged = Store::open_read_only(dir.join("new.sqlite")).unwrap();
    assert_eq!(merged.schema_version(), 2);
    assert_eq!(merged.verify_results().unwrap().verified, 4);
    drop(merged);
    // A shard of version 1 has no checksums: the merge computes them.
    as_version_1(&shards[1]);
    let summary = merge(&dir.join("mixed.sqlite"), &shards).unwrap();
    assert_eq!(summary.digest, VERSION_2_DIGEST);
    let merged = Store::open_read_only(dir.join("mixed.sqlite")).unwrap();
    assert_eq!(merged.verify_results().unwrap().verified, 4);
    // The sweep came from the shard that has it.
    assert_eq!(
        merged.stored_sweep().unwrap().unwrap().fingerprint(),
        sweep(&[]).fingerprint()
    );
    drop(merged);
    // With a shard of this indoor's version: refused, both versions named.
    let s = sweep(&[]);
    let current = dir.join("current-1.sqlite");
    shard_store(&current, &s, 1, 2, None);
    let e = merge(
        &dir.join("two-versions.sqlite"),
        &[shards[0].clone(), current],
    )
    .unwrap_err();
    assert!(matches!(e, StoreError::Merge { .. }), "{e}");
    assert!(
        e.to_string()
            .contains(&format!("schema version {SCHEMA_VERSION}")),
        "{e}"
    );
    // A damaged shard is refused, named.
    let plan = s.plan();
    let first = s.shard_jobs(&plan, Shard { index: 0, count: 2 })[0]
        .1
        .id
        .clone();
    overwrite_blob(&shards[0], &first);
    let e = merge(&dir.join("bad.sqlite"), &shards).unwrap_err();
    assert!(matches!(e, StoreError::Damaged { .. }), "{e}");
    assert!(e.to_string().contains("shard-0.sqlite"), "{e}");
}

#[test]
fn blobs_are_zlib_streams_of_the_values() {
    let dir = TempDir::new("zlib");
    let path = filled_store(&dir, "s.sqlite");
    let store = Store::open_read_only(&path).unwrap();
    let job = &jobs()[0];
    let result = fake_result(&job.runs[0]);
    let (means, returns, visited): (Vec<u8>, Option<Vec<u8>>, Vec<u8>) = store
        .conn
        .query_row(
            "SELECT train_block_means, train_returns, visited_states FROM runs
             WHERE job_id = ?1 AND run_index = 0",
            [&job.id],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
        )
        .unwrap();
    let curve: Vec<u8> = store
        .conn
        .query_row(
            "SELECT curve FROM run_targets WHERE job_id = ?1 AND run_index = 0 AND target_index = 0",
            [&job.id],
            |r| r.get(0),
        )
        .unwrap();
    // What a reader does: `np.frombuffer(zlib.decompress(blob), "<f4")`.
    let inflate = |b: &[u8]| miniz_oxide::inflate::decompress_to_vec_zlib(b).unwrap();
    assert_eq!(inflate(&curve), blob::f32_blob(&result.targets[0].scores));
    assert_eq!(
        inflate(&visited),
        blob::u64_blob(&result.visited_states.words)
    );
    assert_eq!(inflate(&means).len(), 4 * job.runs[0].protocol.blocks);
    assert_eq!(returns, None);
    let spec: Vec<u8> = store
        .conn
        .query_row("SELECT spec FROM jobs WHERE job_id = ?1", [&job.id], |r| {
            r.get(0)
        })
        .unwrap();
    assert_eq!(decode_job(&inflate(&spec)).unwrap(), *job);
    // A blob that inflates beyond what its value can hold is refused, not allocated.
    let bomb = blob::zlib(&vec![0u8; 1 << 20]);
    let e = blob::unzlib(&bomb, 4096).unwrap_err();
    assert!(e.contains("more than 4096"), "{e}");
    assert!(blob::unzlib(&curve[..curve.len() - 2], 1 << 20).is_err());
    // The readers' inflater takes the size the value must have, and nothing else.
    let mut inflater = blob::Inflater::new();
    let len = 4 * result.targets[0].scores.len();
    assert_eq!(inflater.exact(&curve, len).unwrap(), inflate(&curve));
    for wrong in [len - 4, len + 4, 0] {
        let e = inflater.exact(&curve, wrong).unwrap_err();
        assert!(e.contains(&format!("value has {wrong} bytes")), "{e}");
    }
    assert!(inflater.exact(&curve[..curve.len() - 2], len).is_err());
}

#[test]
fn a_sweep_may_keep_every_training_return() {
    let dir = TempDir::new("episodes");
    let s = sweep(&["train_returns=\"episodes\""]);
    assert_ne!(s.fingerprint(), sweep(&[]).fingerprint());
    let path = dir.join("s.sqlite");
    let (mut store, _) =
        Store::create_or_open(&path, &init(&s, &["train_returns=\"episodes\""])).unwrap();
    let jobs = s.plan().jobs;
    assert_eq!(jobs, self::jobs(), "the same jobs");
    store.insert_jobs(&jobs).unwrap();
    for job in &jobs {
        lease_and_complete(&mut store, job, "w");
    }
    let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let runs = store.load_results().unwrap();
    for (run, spec) in runs.iter().zip(jobs.iter().flat_map(|j| &j.runs)) {
        let result = fake_result(spec);
        assert_eq!(run.train_returns, Some(f32s(&result.train_returns)));
        assert_eq!(run.train_block_means.len(), spec.protocol.blocks);
    }
    let digest = store.digest().unwrap();
    drop(store);
    let default = filled_store(&dir, "default.sqlite");
    assert_ne!(
        Store::open_read_only(&default).unwrap().digest().unwrap(),
        digest
    );
    // Resuming it without the switch names the key.
    match Store::create_or_open(&path, &init(&sweep(&[]), &[])) {
        Err(StoreError::ConfigChanged { differing_keys, .. }) => {
            assert_eq!(differing_keys, ["train_returns"])
        }
        Err(e) => panic!("expected ConfigChanged, got {e}"),
        Ok(_) => panic!("resumed with another train_returns"),
    }
}

#[test]
fn the_store_keeps_the_resolved_sweep() {
    let dir = TempDir::new("stored-sweep");
    let s = sweep(&["hyper.alpha=0.123456789012345678"]);
    let path = dir.join("s.sqlite");
    drop(Store::create_or_open(&path, &init(&s, &["hyper.alpha=0.123456789012345678"])).unwrap());
    let store = Store::open_read_only(&path).unwrap();
    assert_eq!(store.stored_sweep().unwrap().unwrap(), s);
    drop(store);
    // Tampered with, it is not silently misread.
    let conn = Connection::open(&path).unwrap();
    let text: String = conn
        .query_row("SELECT value FROM meta WHERE key = 'sweep'", [], |r| {
            r.get(0)
        })
        .unwrap();
    conn.execute(
        "UPDATE meta SET value = ?1 WHERE key = 'sweep'",
        [text.replacen("\"seeds\":4", "\"seeds\":5", 1)],
    )
    .unwrap();
    drop(conn);
    let e = Store::open_read_only(&path)
        .unwrap()
        .stored_sweep()
        .unwrap_err();
    assert!(matches!(e, StoreError::Corrupt { .. }), "{e}");
}

#[test]
fn the_lock_holds_through_a_hard_link_and_a_symlink() {
    let dir = TempDir::new("lock-names");
    let path = dir.join("s.sqlite");
    let (writer, _) = open(&path);
    fs::create_dir_all(dir.join("elsewhere")).unwrap();
    let hard = dir.join("elsewhere/hard.sqlite");
    fs::hard_link(&path, &hard).unwrap();
    let soft = dir.join("soft.sqlite");
    std::os::unix::fs::symlink(&path, &soft).unwrap();
    for other in [&path, &hard, &soft] {
        match Store::create_or_open(other, &init(&sweep(&[]), &[])) {
            Err(StoreError::Locked { .. }) => {}
            Err(e) => panic!("{}: expected Locked, got {e}", other.display()),
            Ok(_) => panic!("{}: a second writer", other.display()),
        }
        // Nothing was made beside the other name (it was not even read).
        assert!(!sibling(other, "-wal").exists() || other == &path);
    }
    // Readers are not blocked by the writer's lock (a flock, not SQLite's locks).
    assert!(Store::open_read_only(&path).unwrap().counts().is_ok());
    drop(writer);
    assert!(Store::create_or_open(&soft, &init(&sweep(&[]), &[])).is_ok());
}

#[test]
fn job_specs_keep_the_layout_older_stores_wrote() {
    let exact = jobs().remove(0);
    // An exact job is written exactly as before runs had a variant set: (id, runs without it).
    let legacy: Vec<_> = exact.runs.iter().map(legacy_run).collect();
    let old_bytes =
        bincode::serde::encode_to_vec((&exact.id, legacy), bincode::config::standard()).unwrap();
    assert_eq!(encode_job(&exact), old_bytes);
    assert_eq!(decode_job(&old_bytes).unwrap(), exact);
    // A job with variants round-trips through the other layout, which no old blob starts like.
    let mut varied = exact.clone();
    for r in &mut varied.runs {
        r.fidelity = "physics,no-step-cap".parse().unwrap();
    }
    varied.id = indoor_core::plan::job_id(&varied.runs);
    let bytes = encode_job(&varied);
    assert_eq!(bytes[0], SPEC_WITH_FIDELITY);
    assert_ne!(old_bytes[0], SPEC_WITH_FIDELITY);
    assert_eq!(decode_job(&bytes).unwrap(), varied);
    // A job whose runs do not hash to its id is refused, whatever the layout.
    let mut wrong = varied.clone();
    wrong.id = exact.id.clone();
    let err = decode_job(&encode_job(&wrong)).unwrap_err();
    assert!(err.contains("hash to job"), "{err}");
    // Damage is an error, not a misread job.
    assert!(decode_job(&bytes[..bytes.len() - 3]).is_err());
    assert!(decode_job(&old_bytes[..old_bytes.len() / 2]).is_err());
    // The variant layout is the bytes it was before runs had an engine: the whole job as
    // the struct without that field encoded it.
    let before_engines: Vec<_> = varied
        .runs
        .iter()
        .map(|r| {
            let (train, targets, agent, protocol, sweep_seed, seed) = legacy_run(r);
            (
                train, targets, agent, protocol, sweep_seed, seed, r.fidelity,
            )
        })
        .collect();
    let mut was = vec![SPEC_WITH_FIDELITY];
    was.extend(
        bincode::serde::encode_to_vec((&varied.id, before_engines), bincode::config::standard())
            .unwrap(),
    );
    assert_eq!(bytes, was);
    // A job of the lockstep engine round-trips through a third layout, with its engine.
    let mut lanes = varied.clone();
    for r in &mut lanes.runs {
        r.engine = indoor_core::run::Engine::Lockstep;
    }
    lanes.id = indoor_core::plan::job_id(&lanes.runs);
    assert_ne!(lanes.id, varied.id);
    let bytes = encode_job(&lanes);
    assert_eq!(bytes[0], SPEC_WHOLE_JOB);
    assert_eq!(decode_job(&bytes).unwrap(), lanes);
}

/// The store at `path` as schema version 3 wrote it, before runs recorded their variant set:
/// without `runs.fidelity`, its checksums as version 3 computes them.
fn as_version_3(path: &Path) {
    let conn = Connection::open(path).unwrap();
    conn.execute_batch(
        "ALTER TABLE runs DROP COLUMN fidelity;
         UPDATE meta SET value = '3' WHERE key = 'schema_version';
         PRAGMA user_version = 3;",
    )
    .unwrap();
    let done: Vec<String> = conn
        .prepare("SELECT job_id FROM jobs WHERE state = 'done'")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    for id in done {
        let checksum = results::job_checksum(&conn, path, 3, &id).unwrap();
        conn.execute(
            "UPDATE jobs SET results_checksum = ?1 WHERE job_id = ?2",
            [&checksum, &id],
        )
        .unwrap();
    }
}

/// Every run's (train world, agent, seed, variant set), in the readers' order.
fn run_fidelities(store: &Store) -> Vec<(String, String, u64, String)> {
    let mut out = Vec::new();
    store
        .for_each_record(|r| {
            out.push((r.train, r.agent, r.seed, r.fidelity.to_string()));
            Ok(())
        })
        .unwrap();
    out
}

#[test]
fn runs_record_their_variant_set_and_version_3_stores_read_as_before() {
    let dir = TempDir::new("version-3");
    let o = [r#"fidelity=["exact", "authors"]"#];
    let s = sweep(&o);
    let path = dir.join("v4.sqlite");
    let (mut store, _) = Store::create_or_open(&path, &init(&s, &o)).unwrap();
    let jobs = s.plan().jobs;
    store.insert_jobs(&jobs).unwrap();
    for job in &jobs {
        lease_and_complete(&mut store, job, "w");
    }
    // Each run's effective set, as the job's spec has it (the authors' set reduced to what
    // acts on each game and algorithm).
    let stored: Vec<String> = store
        .conn
        .prepare("SELECT r.fidelity FROM runs r JOIN jobs j USING (job_id) ORDER BY j.ordinal, r.run_index")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    let expected: Vec<String> = jobs
        .iter()
        .flat_map(|j| j.runs.iter().map(|r| r.effective_fidelity().to_string()))
        .collect();
    assert_eq!(stored, expected);
    assert!(stored.iter().any(|f| f == "exact") && stored.iter().any(|f| f != "exact"));
    let runs = run_fidelities(&store);
    assert_eq!(
        runs.iter().map(|r| r.3.clone()).collect::<Vec<_>>(),
        expected
    );
    let digest = store.digest().unwrap();
    drop(store);

    // The same results in a version 3 store: the same digest and the same variant sets, read
    // from the job specs; verified against version 3's checksums; read, never resumed.
    let old = dir.join("v3.sqlite");
    std::fs::copy(&path, &old).unwrap();
    as_version_3(&old);
    let v3 = Store::open_read_only(&old).unwrap();
    assert_eq!(v3.schema_version(), 3);
    let check = v3.verify_results().unwrap();
    assert!(check.damaged.is_empty() && check.verified == jobs.len() as u64);
    assert_eq!(v3.digest().unwrap(), digest);
    assert_eq!(run_fidelities(&v3), runs);
    drop(v3);
    let resumed = Store::create_or_open(&old, &init(&s, &o));
    assert!(matches!(resumed, Err(StoreError::OldSchema { .. })));

    // The column is under the checksum: an edited variant set is damage, named.
    let conn = Connection::open(&path).unwrap();
    let edited = conn
        .execute(
            "UPDATE runs SET fidelity = 'exact'
             WHERE rowid = (SELECT rowid FROM runs WHERE fidelity <> 'exact' LIMIT 1)",
            [],
        )
        .unwrap();
    assert_eq!(edited, 1);
    drop(conn);
    let store = Store::open_read_only(&path).unwrap();
    assert!(!store.verify_results().unwrap().damaged.is_empty());
    assert!(store.digest().is_err());
}

// Issue 20: the store's defects found by a hostile pass, each reproduced here.

/// Runs `sql` (with `?1` the job id) on the store at `path`, then recomputes the job's
/// checksum, as someone crafting a store would: only the store's own checks of the values
/// can tell.
fn craft(path: &Path, job_id: &str, sql: &str, values: &[&dyn rusqlite::ToSql]) {
    let conn = Connection::open(path).unwrap();
    // As a crafter would: this build of SQLite enforces foreign keys by default.
    conn.pragma_update(None, "foreign_keys", false).unwrap();
    let mut all: Vec<&dyn rusqlite::ToSql> = vec![&job_id];
    all.extend_from_slice(values);
    conn.execute(sql, all.as_slice()).unwrap();
    let version: u32 = conn
        .pragma_query_value(None, "user_version", |r| r.get(0))
        .unwrap();
    let checksum = results::job_checksum(&conn, path, version, job_id).unwrap();
    conn.execute(
        "UPDATE jobs SET results_checksum = ?1 WHERE job_id = ?2",
        [&checksum, job_id],
    )
    .unwrap();
}

/// Item 1: a merge run again while a coordinator writes OUT (it resumed the merged sweep)
/// is refused, and touches neither OUT nor its write-ahead log: the writer's results stay.
#[test]
fn a_merge_over_a_store_being_written_is_refused_and_touches_nothing() {
    let dir = TempDir::new("merge-live");
    // 3 seed blocks of each of the 2 layouts: every shard gets one job of each.
    let s = sweep(&["seeds=6"]);
    let shard = |index| Shard { index, count: 3 };
    let shards: Vec<PathBuf> = (0..3).map(|i| dir.join(&format!("s{i}.sqlite"))).collect();
    shard_store(&shards[0], &s, 0, 3, None);
    shard_store(&shards[1], &s, 1, 3, Some(0));
    shard_store(&shards[2], &s, 2, 3, None);
    let out = dir.join("m.sqlite");
    let unfinished = MergeOptions {
        allow_unfinished: true,
    };
    let sweep_id = |f: &str| format!("id-{f}");
    merge_shards(&out, &shards, &unfinished, &sweep_id).unwrap();
    // A coordinator resumes the merged store and finishes one of shard 1's jobs.
    let (mut writer, opened) = Store::create_or_open(&out, &init(&s, &["seeds=6"])).unwrap();
    assert_eq!(opened, Opened::Resumed);
    let plan = s.plan();
    let left = s.shard_jobs(&plan, shard(1));
    assert!(lease_and_complete(&mut writer, left[0].1, "w"));
    let done = writer.counts().unwrap().done;
    let without_shm = || {
        let mut files = snapshot(&dir.0);
        files.retain(|name, _| !name.ends_with("-shm"));
        files
    };
    let before = without_shm();
    assert!(before.contains_key("m.sqlite-wal"), "{before:?}");
    let e = merge_shards(&out, &shards, &unfinished, &sweep_id)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("m.sqlite") && e.contains("another coordinator is writing"),
        "{e}"
    );
    assert_eq!(without_shm(), before, "OUT and its journal untouched");
    // The writer goes on, and what it wrote is in the file on disk.
    assert!(lease_and_complete(&mut writer, left[1].1, "w"));
    assert_eq!(
        Store::open_read_only(&out).unwrap().counts().unwrap().done,
        done + 1
    );
    drop(writer);
    // Once it is done, OUT holds results no shard has: a merge would drop them.
    let e = merge_shards(&out, &shards, &unfinished, &sweep_id)
        .unwrap_err()
        .to_string();
    assert!(e.contains("resumed"), "{e}");
    assert_eq!(
        Store::open_read_only(&out).unwrap().counts().unwrap().done,
        done + 1
    );
}

/// Item 3: kept R* is under a checksum (a plausible edit is damage, named) and within the
/// bounds the rewards and the step cap allow.
#[test]
fn kept_optimal_returns_are_checksummed_and_bounded() {
    let dir = TempDir::new("optimal-checked");
    let path = dir.join("s.sqlite");
    let (store, _) = open(&path);
    let fingerprint = sweep(&[]).fingerprint();
    store
        .save_optimal_returns(
            &fingerprint,
            &OptimalReturns::from_entries([optimal("a", 401.5)]),
        )
        .unwrap();
    drop(store);
    let kept = |path: &Path| {
        Store::open_read_only(path)
            .unwrap()
            .optimal_returns(&fingerprint)
            .map(|o| o.map(|o| o.entries()))
    };
    assert_eq!(kept(&path).unwrap(), Some(vec![optimal("a", 401.5)]));
    let text = Store::open_read_only(&path)
        .unwrap()
        .meta(optimal::KEY)
        .unwrap()
        .unwrap();
    for (name, edited) in [
        ("plausible", text.replace("401.5", "401.6")),
        ("999", text.replace("401.5", "999.0")),
        ("huge", text.replace("401.5", "1e308")),
    ] {
        let p = dir.join(&format!("{name}.sqlite"));
        fs::copy(&path, &p).unwrap();
        Connection::open(&p)
            .unwrap()
            .execute(
                "UPDATE meta SET value = ?1 WHERE key = ?2",
                [&edited, optimal::KEY],
            )
            .unwrap();
        let e = kept(&p).unwrap_err().to_string();
        assert!(
            e.contains("meta.optimal_returns") && e.contains("damaged"),
            "{name}: {e}"
        );
    }
    // A value outside what the rewards allow (50 steps of the test sweep: at most
    // 50 × (10 × 64 − 1) + 500) is not kept, like a value that is not a number.
    let (store, _) = open(&path);
    store
        .save_optimal_returns(
            &fingerprint,
            &OptimalReturns::from_entries([optimal("a", 1e308), optimal("b", -2.5)]),
        )
        .unwrap();
    drop(store);
    assert_eq!(kept(&path).unwrap(), Some(vec![optimal("b", -2.5)]));
}

/// The first job of the test sweep (done in a `filled_store`).
fn first_job() -> String {
    jobs()[0].id.clone()
}

/// Item 5: lengths and counts read from a store (checksums recomputed) are checked against
/// what the sweep implies before anything is allocated: every reader says the store is
/// corrupted, naming the table and the job.
#[test]
fn crafted_lengths_and_bits_are_refused_naming_the_table_and_job() {
    let dir = TempDir::new("crafted");
    let path = filled_store(&dir, "s.sqlite");
    let job = first_job();
    let past_len = blob::zlib(&blob::u64_blob(&[0, u64::MAX]));
    let cases: [(&str, &str, &[&dyn rusqlite::ToSql], &str); 6] = [
        (
            "blocks",
            "UPDATE run_targets SET blocks = 1099511627776 WHERE job_id = ?1 AND run_index = 0 AND target_index = 0",
            &[],
            "run_targets",
        ),
        (
            "few-blocks",
            "UPDATE run_targets SET blocks = 2 WHERE job_id = ?1 AND run_index = 0 AND target_index = 0",
            &[],
            "run_targets",
        ),
        (
            "states",
            "UPDATE runs SET visited_states_len = 35184372088832 WHERE job_id = ?1 AND run_index = 0",
            &[],
            "runs",
        ),
        (
            "bits-past-len",
            "UPDATE runs SET visited_states_len = 65, visited_states = ?2 WHERE job_id = ?1 AND run_index = 0",
            &[&past_len],
            "runs",
        ),
        (
            "seed",
            "UPDATE runs SET seed = 1000000 WHERE job_id = ?1 AND run_index = 0",
            &[],
            "runs",
        ),
        (
            "count",
            "UPDATE runs SET taken_rows_count = taken_rows_count + 1 WHERE job_id = ?1 AND run_index = 0",
            &[],
            "runs",
        ),
    ];
    for (name, sql, values, table) in cases {
        let p = dir.join(&format!("{name}.sqlite"));
        fs::copy(&path, &p).unwrap();
        craft(&p, &job, sql, values);
        let store = Store::open_read_only(&p).unwrap();
        let readers = [
            ("digest", store.digest().map(drop)),
            ("runs", store.load_results().map(drop)),
            ("records", store.for_each_record(|_| Ok(()))),
        ];
        for (reader, got) in readers {
            // The count is read by the digest only (the others read the bits themselves).
            if name == "count" && reader != "digest" {
                continue;
            }
            let e = got.expect_err(&format!("{name}: {reader}")).to_string();
            assert!(
                e.contains("corrupted") && e.contains(table) && e.contains(&job),
                "{name}: {reader}: {e}"
            );
        }
    }
}

/// Item 6: a shard whose blob is a zlib bomb (its checksum valid) is refused before anything
/// is renamed into place: no OUT, and the error names the shard and the job.
#[test]
fn a_refused_merge_leaves_no_out_and_names_the_shard_and_job() {
    let dir = TempDir::new("merge-bomb");
    let s = sweep(&[]);
    let shards: Vec<PathBuf> = (0..3).map(|i| dir.join(&format!("s{i}.sqlite"))).collect();
    for (i, p) in shards.iter().enumerate() {
        shard_store(p, &s, i as u32, 3, None);
    }
    let plan = s.plan();
    let job = s.shard_jobs(&plan, Shard { index: 1, count: 3 })[0]
        .1
        .id
        .clone();
    let bomb = blob::zlib(&vec![0u8; 100 << 20]);
    craft(
        &shards[1],
        &job,
        "UPDATE run_targets SET curve = ?2 WHERE job_id = ?1 AND run_index = 0 AND target_index = 0",
        &[&bomb],
    );
    let out = dir.join("m.sqlite");
    let e = merge(&out, &shards).unwrap_err().to_string();
    assert!(!out.exists(), "no OUT: {e}");
    assert!(
        e.contains("s1.sqlite") && e.contains(&job) && e.contains("run_targets"),
        "{e}"
    );
    let left: Vec<String> = fs::read_dir(&dir.0)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("merging"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// The largest single allocation made by this test binary so far: the fuzz test's bound on
/// what a reader of a crafted store may allocate (SQLite's own allocations are not counted;
/// it bounds them itself).
static LARGEST_ALLOCATION: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

struct TrackingAllocator;

// SAFETY: every call is passed on to the system allocator unchanged; only sizes are noted.
// The workspace denies unsafe code; a global allocator cannot be written without it, and this
// one is the test binary's only (no crate in the lock file measures allocations as simply).
#[allow(unsafe_code)]
unsafe impl std::alloc::GlobalAlloc for TrackingAllocator {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        LARGEST_ALLOCATION.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: the caller's contract is the system allocator's.
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: std::alloc::Layout) -> *mut u8 {
        LARGEST_ALLOCATION.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { std::alloc::System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: as above.
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, size: usize) -> *mut u8 {
        LARGEST_ALLOCATION.fetch_max(size, Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { std::alloc::System.realloc(ptr, layout, size) }
    }
}

#[global_allocator]
static ALLOCATOR: TrackingAllocator = TrackingAllocator;

/// Item 5, the fuzz test of the readers: every column of one row of `runs`, `run_targets`
/// and `jobs` of a real store set to each of a list of hostile values (the job's checksum
/// recomputed, so that only the checks of the values can tell), then every reader run on
/// it. None may panic, abort, or allocate more than 512 MiB at once (a crafted length would
/// ask for terabytes); an impossible value is an error, never a digest or a result.
#[test]
fn fuzz_the_readers_of_crafted_stores() {
    let dir = TempDir::new("fuzz");
    let base = filled_store(&dir, "base.sqlite");
    let job = first_job();
    let reference = Store::open_read_only(&base).unwrap().digest().unwrap();
    let bomb = blob::zlib(&vec![0u8; 80 << 20]);
    let garbage = blob::zlib(&[7u8; 13]);
    let values: Vec<rusqlite::types::Value> = {
        use rusqlite::types::Value::*;
        vec![
            Null,
            Integer(0),
            Integer(-1),
            Integer(1),
            Integer(65),
            Integer(1 << 40),
            Integer(i64::MAX),
            Integer(i64::MIN),
            Real(1e308),
            Real(f64::NAN),
            Text("x".into()),
            Blob(Vec::new()),
            Blob(vec![0xFF; 9]),
            Blob(garbage),
            Blob(bomb),
        ]
    };
    let rows = [
        ("runs", "job_id = ?1 AND run_index = 0"),
        (
            "run_targets",
            "job_id = ?1 AND run_index = 0 AND target_index = 0",
        ),
        ("jobs", "job_id = ?1"),
    ];
    let mut cases = 0;
    LARGEST_ALLOCATION.store(0, Ordering::Relaxed);
    for (table, row) in rows {
        let conn = Connection::open(&base).unwrap();
        let columns = merge::columns(&conn, &base, "main", table).unwrap();
        drop(conn);
        for column in &columns {
            for (v, value) in values.iter().enumerate() {
                let p = dir.join(&format!("{table}-{column}-{v}.sqlite"));
                fs::copy(&base, &p).unwrap();
                {
                    let conn = Connection::open(&p).unwrap();
                    let sql = format!("UPDATE {table} SET {column} = ?2 WHERE {row}");
                    if conn.execute(&sql, params![job, value]).is_err() {
                        // A constraint refused it: not a store anyone can make.
                        drop(conn);
                        let _ = fs::remove_file(&p);
                        continue;
                    }
                    if let Ok(version) =
                        conn.pragma_query_value(None, "user_version", |r| r.get::<_, u32>(0))
                        && let Ok(checksum) = results::job_checksum(&conn, &p, version, &job)
                    {
                        let _ = conn.execute(
                            "UPDATE jobs SET results_checksum = ?1 WHERE job_id = ?2",
                            [&checksum, &job],
                        );
                    }
                }
                cases += 1;
                let read = std::panic::catch_unwind(|| {
                    let Ok(store) = Store::open_read_only(&p) else {
                        return Vec::new();
                    };
                    vec![
                        store.check_integrity().map(drop),
                        store.verify_results().map(drop),
                        store.digest().map(drop),
                        store.load_results().map(drop),
                        store.for_each_record(|_| Ok(())),
                        store.counts().map(drop),
                        store.failed_jobs().map(drop),
                    ]
                });
                let outcomes = read
                    .unwrap_or_else(|_| panic!("{table}.{column} = {value:?}: a reader panicked"));
                // The digest of the crafted store is either refused or, for a column it does
                // not read (timing, worker), the reference's.
                if let Some(Ok(())) = outcomes.get(2) {
                    let digest = Store::open_read_only(&p).unwrap().digest().unwrap();
                    let shown = format!("{table}.{column} = {value:?}");
                    if digest != reference {
                        // A changed result value the checks allow (a score, a sigma): the
                        // checksum was recomputed, so only the value checks could refuse it.
                        assert!(
                            ![
                                "blocks",
                                "visited_states_len",
                                "taken_rows_len",
                                "seed",
                                "visited_states_count",
                                "taken_rows_count",
                                "run_index",
                                "target_index"
                            ]
                            .contains(&column.as_str()),
                            "{shown}: an impossible value digested"
                        );
                    }
                }
                let _ = fs::remove_file(&p);
                for suffix in ["-wal", "-shm"] {
                    let _ = fs::remove_file(sibling(&p, suffix));
                }
            }
        }
    }
    assert!(cases > 300, "{cases} cases");
    let largest = LARGEST_ALLOCATION.load(Ordering::Relaxed);
    assert!(
        largest <= 512 << 20,
        "a reader allocated {largest} bytes at once"
    );
}

/// Item 10: what the hostile pass saw merge say without a table or a job (a text that is not
/// UTF-8, a target curve of no run: "FOREIGN KEY constraint failed", a curve stored as text)
/// is named with the shard, the table and the job; shards of different builds merge with the
/// builds named (the caller warns).
#[test]
fn merge_errors_name_the_shard_table_and_job_and_mixed_builds_are_named() {
    let dir = TempDir::new("merge-named");
    let s = sweep(&[]);
    let shards: Vec<PathBuf> = (0..3).map(|i| dir.join(&format!("s{i}.sqlite"))).collect();
    for (i, p) in shards.iter().enumerate() {
        shard_store(p, &s, i as u32, 3, None);
    }
    let plan = s.plan();
    let job = s.shard_jobs(&plan, Shard { index: 2, count: 3 })[0]
        .1
        .id
        .clone();
    let out = dir.join("m.sqlite");
    for (name, sql, table) in [
        (
            "utf-8",
            "UPDATE runs SET train_world = CAST(X'FF' AS TEXT) WHERE job_id = ?1 AND run_index = 0",
            "runs",
        ),
        (
            "no-run",
            "UPDATE run_targets SET run_index = 1000 WHERE job_id = ?1 AND run_index = 0 AND target_index = 0",
            "run_targets",
        ),
        (
            "text-curve",
            "UPDATE run_targets SET curve = 'x' WHERE job_id = ?1 AND run_index = 0 AND target_index = 0",
            "run_targets",
        ),
    ] {
        let crafted = dir.join(&format!("{name}.sqlite"));
        fs::copy(&shards[2], &crafted).unwrap();
        craft(&crafted, &job, sql, &[]);
        let given = [shards[0].clone(), shards[1].clone(), crafted];
        let e = merge(&out, &given).unwrap_err().to_string();
        assert!(
            e.contains(&format!("{name}.sqlite")) && e.contains(table) && e.contains(&job),
            "{name}: {e}"
        );
        assert!(!out.exists(), "{name}");
    }
    let summary = merge(&out, &shards).unwrap();
    assert!(
        summary.mixed_builds.is_empty(),
        "{:?}",
        summary.mixed_builds
    );
    // Shard 1 again, by another build.
    let other = dir.join("s1-other.sqlite");
    {
        let shard = Shard { index: 1, count: 3 };
        let mut init = shard_init(&s, shard);
        init.git_commit = None;
        init.versions.insert("indoor".into(), "0.2.0".into());
        let (mut store, _) = Store::create_or_open(&other, &init).unwrap();
        store.insert_jobs_at(&s.shard_jobs(&plan, shard)).unwrap();
        for (_, job) in s.shard_jobs(&plan, shard) {
            assert!(lease_and_complete(&mut store, job, "w"));
        }
        store.finish_sweep().unwrap();
    }
    let fresh = dir.join("m2.sqlite");
    let summary = merge(&fresh, &[shards[0].clone(), other, shards[2].clone()]).unwrap();
    assert_eq!(
        summary.mixed_builds,
        ["indoor 0.1.0 (git 0123abcd)", "indoor 0.2.0 (git unknown)"]
    );
    assert_eq!(
        summary.digest,
        Store::open_read_only(&out).unwrap().digest().unwrap()
    );
}

/// Issue 23: a sweep with hyper-parameter sets of two training lengths is stored, verified,
/// read and digested; each run's set comes back from its job's spec; a sweep without sets
/// keeps the spec layout (and so the store) it had before sets existed.
#[test]
fn a_sweep_of_hyper_parameter_sets_of_two_lengths_round_trips() {
    let dir = TempDir::new("hyper-sets");
    let path = dir.join("sets.sqlite");
    let sets =
        ["hyper_set=[{name = \"short\"}, {name = \"long-hot\", blocks = 9, temperature = 5}]"];
    let s = sweep(&sets);
    assert_eq!(s.hyper_sets.len(), 2);
    let planned = s.plan().jobs;
    {
        let (mut store, _) = Store::create_or_open(&path, &init(&s, &sets)).unwrap();
        store.insert_jobs(&planned).unwrap();
        for job in &planned {
            assert!(lease_and_complete(&mut store, job, "w"));
        }
    }
    let store = Store::open_read_only(&path).unwrap();
    assert!(store.verify_results().unwrap().damaged.is_empty());
    assert_eq!(store.check_values().unwrap() as usize, s.plan().runs());
    assert_eq!(store.digest().unwrap().len(), 64);
    let mut lengths = std::collections::BTreeSet::new();
    for run in store.load_results().unwrap() {
        let blocks = run.targets[0].scores.len();
        assert_eq!(run.train_block_means.len(), blocks);
        lengths.insert(blocks);
    }
    assert_eq!(lengths.into_iter().collect::<Vec<_>>(), [6, 9]);
    let mut names = std::collections::BTreeMap::new();
    for job in &planned {
        let stored = store.job(&job.id).unwrap().unwrap();
        assert_eq!(&stored, job);
        for r in &stored.runs {
            *names
                .entry((r.hyper.clone().unwrap(), r.agent.name(), r.protocol.blocks))
                .or_insert(0) += 1;
        }
    }
    // The ε-greedy agent is trained alike under both sets but for the length: no set shares.
    let keys: Vec<_> = names.keys().cloned().collect();
    assert_eq!(
        keys,
        [
            ("long-hot".to_string(), "qlearning-boltzmann", 9),
            ("long-hot".to_string(), "sarsa-egreedy", 9),
            ("short".to_string(), "qlearning-boltzmann", 6),
            ("short".to_string(), "sarsa-egreedy", 6),
        ]
    );
    // Without sets, the spec blob of an exact job is the layout of stores before sets.
    let plain = &jobs()[0];
    assert!(plain.runs.iter().all(|r| r.hyper.is_none()));
    assert_ne!(encode_job(plain)[0], 0xFE);
    assert_ne!(encode_job(plain)[0], 0xFF);
    assert_eq!(encode_job(&planned[0])[0], 0xFE);
}
