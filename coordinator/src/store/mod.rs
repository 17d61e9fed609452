//! The sweep store: one SQLite file (WAL mode) holding the sweep, its jobs and their
//! results. The coordinator is its only writer; `indoor status`, `digest` and the report
//! read it, also while a sweep runs. Schema and blob encodings: docs/store.md.
//!
//! Crash safety rests on three rules. A new store is built under a temporary name and
//! linked into place only when complete, so a file at the store's path is either a whole
//! store or not ours. A job becomes done in the same transaction that writes its results,
//! and every commit is fsynced (`synchronous = FULL`). A file that is not ours, of another
//! schema version, or damaged is refused before anything is written to it.

mod blob;
mod schema;
#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use indoor::agents::BitSet;
use indoor::plan::{ComparisonKind, Job, Sweep};
use indoor::run::{RunResult, RunSpec};
use rusqlite::{Connection, ErrorCode, OpenFlags, OptionalExtension, TransactionBehavior, params};

pub use schema::{APPLICATION_ID, SCHEMA_VERSION};

/// How long a reader or the writer waits for a lock held by the other side.
const BUSY_TIMEOUT: Duration = Duration::from_secs(10);

/// Everything that can go wrong with a store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{}: no such store", path.display())]
    Missing { path: PathBuf },
    #[error("{}: not an indoor store: {reason}; the file was left untouched", path.display())]
    NotOurs { path: PathBuf, reason: String },
    #[error(
        "{}: store schema version {found}, but this indoor reads version {expected}; the file was left untouched",
        path.display()
    )]
    SchemaVersion {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    #[error("{}: the store is corrupted: {reason}", path.display())]
    Corrupt { path: PathBuf, reason: String },
    #[error(
        "{}: another coordinator is writing this store (it holds {})",
        path.display(),
        lock.display()
    )]
    Locked { path: PathBuf, lock: PathBuf },
    #[error(
        "the sweep config differs from the one this store was made for ({} key(s) differ: {}); run the original config to resume, or name a new store (--set store=PATH)",
        differing_keys.len(),
        list_keys(differing_keys)
    )]
    ConfigChanged { differing_keys: Vec<String> },
    #[error("{}: the store was opened read-only", path.display())]
    ReadOnly { path: PathBuf },
    #[error("no job {0} in the store")]
    UnknownJob(String),
    #[error("job {job_id}: {reason}")]
    BadJob { job_id: String, reason: String },
    #[error("job {job_id}: result rejected: {reason}")]
    BadResult { job_id: String, reason: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Sqlite {
        path: PathBuf,
        #[source]
        source: rusqlite::Error,
    },
}

fn list_keys(keys: &[String]) -> String {
    const SHOWN: usize = 12;
    let mut s = keys[..keys.len().min(SHOWN)].join(", ");
    if keys.len() > SHOWN {
        s.push_str(&format!(" and {} more", keys.len() - SHOWN));
    }
    s
}

type Result<T, E = StoreError> = std::result::Result<T, E>;

/// Attaches the store's path to an SQLite error, and tells corruption apart.
trait At<T> {
    fn at(self, path: &Path) -> Result<T>;
}

impl<T> At<T> for rusqlite::Result<T> {
    fn at(self, path: &Path) -> Result<T> {
        self.map_err(|e| sql_error(path, e))
    }
}

fn sql_error(path: &Path, e: rusqlite::Error) -> StoreError {
    if let rusqlite::Error::SqliteFailure(f, msg) = &e
        && matches!(f.code, ErrorCode::DatabaseCorrupt | ErrorCode::NotADatabase)
    {
        return StoreError::Corrupt {
            path: path.to_path_buf(),
            reason: msg.clone().unwrap_or_else(|| f.to_string()),
        };
    }
    StoreError::Sqlite {
        path: path.to_path_buf(),
        source: e,
    }
}

/// What a new sweep writes into its store; checked against it on resume.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepInit {
    /// The caller's name for the sweep (kept from the first session on resume).
    pub sweep_id: String,
    /// The sweep file as named on the command line.
    pub config_path: String,
    /// The sweep file's text as read.
    pub config_text: String,
    /// The `--set key=value` overrides, in order.
    pub overrides: Vec<String>,
    /// `Sweep::fingerprint()`: equal fingerprints resume, different ones are refused.
    pub fingerprint: String,
    /// `Sweep::flat()`, to name the keys that differ.
    pub flat: BTreeMap<String, String>,
    /// The sweep's comparisons, for readers of the store.
    pub comparisons: Vec<ComparisonRow>,
    pub git_commit: Option<String>,
    /// Crate name → version.
    pub versions: BTreeMap<String, String>,
    pub host: String,
}

/// One comparison as the `comparisons` table holds it (world names).
#[derive(Debug, Clone, PartialEq)]
pub struct ComparisonRow {
    pub name: String,
    pub kind: String,
    pub target: String,
    pub l_train: String,
    pub g_train: String,
}

impl SweepInit {
    /// Fills fingerprint, flat config, comparisons and host from the sweep; git commit and
    /// crate versions are left to the caller.
    pub fn new(
        sweep_id: &str,
        config_path: &str,
        config_text: &str,
        overrides: &[String],
        sweep: &Sweep,
    ) -> SweepInit {
        SweepInit {
            sweep_id: sweep_id.into(),
            config_path: config_path.into(),
            config_text: config_text.into(),
            overrides: overrides.to_vec(),
            fingerprint: sweep.fingerprint(),
            flat: sweep.flat(),
            comparisons: sweep
                .comparisons
                .iter()
                .map(|c| ComparisonRow {
                    name: c.name.clone(),
                    kind: match c.kind {
                        ComparisonKind::Noise => "noise",
                        ComparisonKind::Semantic => "semantic",
                        ComparisonKind::Explicit => "explicit",
                    }
                    .into(),
                    target: c.target.name(),
                    l_train: c.l_train.name(),
                    g_train: c.g_train.name(),
                })
                .collect(),
            git_commit: None,
            versions: BTreeMap::new(),
            host: host_name(),
        }
    }
}

/// This machine's name (`/proc/sys/kernel/hostname`, else `$HOSTNAME`, else `unknown`).
pub fn host_name() -> String {
    fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

/// The sweep row of a store.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepInfo {
    pub sweep_id: String,
    pub config_path: String,
    pub config_text: String,
    pub overrides: Vec<String>,
    pub fingerprint: String,
    pub flat: BTreeMap<String, String>,
    pub git_commit: Option<String>,
    pub versions: BTreeMap<String, String>,
    pub host: String,
    pub started_at_ms: i64,
    pub finished_at_ms: Option<i64>,
}

/// How `create_or_open` found the store.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Opened {
    /// There was no file: a new store was made.
    Created,
    /// A store of the same sweep (same fingerprint) was there.
    Resumed,
}

/// Jobs by state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct JobCounts {
    pub pending: u64,
    pub leased: u64,
    pub done: u64,
    pub failed: u64,
}

impl JobCounts {
    pub fn total(&self) -> u64 {
        self.pending + self.leased + self.done + self.failed
    }
}

/// A job that kept failing.
#[derive(Debug, Clone, PartialEq)]
pub struct FailedJob {
    pub job_id: String,
    pub ordinal: u64,
    pub layout: String,
    pub attempts: u32,
    pub error: Option<String>,
}

/// A job out with a worker.
#[derive(Debug, Clone, PartialEq)]
pub struct Lease {
    pub job_id: String,
    pub worker: String,
    pub deadline_ms: i64,
    /// Failed attempts before this one.
    pub attempts: u32,
}

/// What `release` did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Released {
    /// Back to pending, after this many failed attempts.
    Requeued { attempts: u32 },
    /// The attempt limit was reached: the job is failed.
    Failed { attempts: u32 },
    /// The job was not leased (done, failed or pending already): nothing changed.
    NotLeased,
}

/// One target's curve of a stored run.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredCurve {
    pub target: String,
    /// Mean test return after each block (stored as f32).
    pub scores: Vec<f32>,
    pub truncated: u32,
}

/// One run of a done job, as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredRun {
    pub job_id: String,
    pub job_ordinal: u64,
    pub run_index: u32,
    pub train_world: String,
    pub train_layout: String,
    pub train_dynamics: String,
    pub train_sigma: f64,
    pub agent: String,
    pub seed: u64,
    /// `RunSpec::identity()`.
    pub identity: u64,
    pub train_returns: Vec<f32>,
    pub train_truncated: u32,
    pub visited_states: BitSet,
    pub taken_rows: BitSet,
    pub steps: u64,
    pub targets: Vec<StoredCurve>,
}

/// The sweep store. Methods that write need a store from `create_or_open`.
pub struct Store {
    // Field order is drop order: the connection closes before the lock is let go.
    conn: Connection,
    path: PathBuf,
    read_only: bool,
    _lock: Option<File>,
}

/// Encodes a job for the `spec` column (bincode 2, serde API, standard config).
pub fn encode_job(job: &Job) -> Vec<u8> {
    bincode::serde::encode_to_vec(job, bincode::config::standard()).expect("plain data")
}

/// Decodes a `spec` blob.
pub fn decode_job(blob: &[u8]) -> Result<Job, String> {
    let (job, used): (Job, usize) =
        bincode::serde::decode_from_slice(blob, bincode::config::standard())
            .map_err(|e| e.to_string())?;
    if used != blob.len() {
        return Err(format!("{} trailing bytes", blob.len() - used));
    }
    Ok(job)
}

/// The keys whose values differ between two flat configs (added, removed or changed),
/// sorted.
pub fn differing_keys(
    old: &BTreeMap<String, String>,
    new: &BTreeMap<String, String>,
) -> Vec<String> {
    let mut keys: Vec<String> = old
        .keys()
        .chain(new.keys())
        .filter(|k| old.get(*k) != new.get(*k))
        .cloned()
        .collect();
    keys.sort();
    keys.dedup();
    keys
}

fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

fn to_i64(v: u64, what: &str) -> Result<i64, String> {
    i64::try_from(v).map_err(|_| format!("{what} {v} does not fit in a signed 64-bit integer"))
}

fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

fn json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).expect("plain data")
}

impl Store {
    /// Opens the store at `path` for writing, making it if there is no file. An existing
    /// store of the same sweep (same fingerprint) is resumed; a different sweep is refused
    /// with the keys that differ. A file that is not a store of this schema version, or is
    /// damaged, is refused and left as it was. Only one writer at a time: a second gets
    /// `Locked`.
    pub fn create_or_open(path: impl AsRef<Path>, init: &SweepInit) -> Result<(Store, Opened)> {
        let path = path.as_ref().to_path_buf();
        let created = match fs::symlink_metadata(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => create(&path, init)?,
            Err(e) => return Err(StoreError::Io { path, source: e }),
            Ok(_) => false,
        };
        let info = {
            // A full page check before resuming (about 1 s per GB): damage is found now, by
            // a read-only connection, not by the writer halfway through the sweep.
            let conn = inspect(&path)?;
            if !created {
                quick_check(&conn, &path, None)?;
            }
            read_sweep(&conn, &path)?
        };
        if info.fingerprint != init.fingerprint {
            let mut differing = differing_keys(&info.flat, &init.flat);
            if differing.is_empty() {
                differing.push("fingerprint".into());
            }
            return Err(StoreError::ConfigChanged {
                differing_keys: differing,
            });
        }
        let lock = lock(&path)?;
        let conn = Connection::open_with_flags(
            &path,
            OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .at(&path)?;
        conn.busy_timeout(BUSY_TIMEOUT).at(&path)?;
        let mode: String = conn
            .pragma_update_and_check(None, "journal_mode", "WAL", |r| r.get(0))
            .at(&path)?;
        if !mode.eq_ignore_ascii_case("wal") {
            return Err(StoreError::Io {
                path: path.clone(),
                source: std::io::Error::other(format!(
                    "journal_mode is {mode}: WAL could not be set"
                )),
            });
        }
        conn.pragma_update(None, "synchronous", "FULL").at(&path)?;
        conn.pragma_update(None, "foreign_keys", true).at(&path)?;
        let mut store = Store {
            conn,
            path,
            read_only: false,
            _lock: Some(lock),
        };
        let opened = if created {
            Opened::Created
        } else {
            Opened::Resumed
        };
        store.start_session(init, opened)?;
        Ok((store, opened))
    }

    /// Opens a store for reading only (status, digest, report); works while the
    /// coordinator writes it.
    pub fn open_read_only(path: impl AsRef<Path>) -> Result<Store> {
        let path = path.as_ref().to_path_buf();
        let conn = inspect(&path)?;
        conn.pragma_update(None, "query_only", true).at(&path)?;
        Ok(Store {
            conn,
            path,
            read_only: true,
            _lock: None,
        })
    }

    fn writable(&self) -> Result<()> {
        if self.read_only {
            return Err(StoreError::ReadOnly {
                path: self.path.clone(),
            });
        }
        Ok(())
    }

    fn start_session(&mut self, init: &SweepInit, opened: Opened) -> Result<()> {
        let path = self.path.clone();
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .at(&path)?;
        tx.execute(
            "INSERT INTO sessions (opened, started_at_ms, host, pid, git_commit, versions)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            params![
                match opened {
                    Opened::Created => "created",
                    Opened::Resumed => "resumed",
                },
                now_ms(),
                init.host,
                std::process::id(),
                init.git_commit,
                json(&init.versions),
            ],
        )
        .at(&path)?;
        if opened == Opened::Resumed {
            tx.execute("UPDATE sweep SET finished_at_ms = NULL", [])
                .at(&path)?;
        }
        tx.commit().at(&path)
    }

    /// The sweep row.
    pub fn sweep_info(&self) -> Result<SweepInfo> {
        read_sweep(&self.conn, &self.path)
    }

    /// Adds the jobs not in the store yet as pending, numbered on from the last ordinal
    /// (so the whole plan inserted at once gets plan order); jobs already there, in any
    /// state, are left alone. Returns how many were added.
    pub fn insert_jobs(&mut self, jobs: &[Job]) -> Result<usize> {
        self.writable()?;
        for job in jobs {
            if indoor::plan::job_id(&job.runs) != job.id {
                return Err(StoreError::BadJob {
                    job_id: job.id.clone(),
                    reason: "the id is not the hash of its runs".into(),
                });
            }
        }
        let path = self.path.clone();
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .at(&path)?;
        let mut next: i64 = tx
            .query_row("SELECT COALESCE(MAX(ordinal) + 1, 0) FROM jobs", [], |r| {
                r.get(0)
            })
            .at(&path)?;
        let mut added = 0;
        {
            let mut exists = tx
                .prepare_cached("SELECT 1 FROM jobs WHERE job_id = ?1")
                .at(&path)?;
            let mut insert = tx
                .prepare_cached(
                    "INSERT INTO jobs (job_id, ordinal, layout, n_runs, spec, state, attempts)
                     VALUES (?1, ?2, ?3, ?4, ?5, 'pending', 0)",
                )
                .at(&path)?;
            for job in jobs {
                if exists.exists([&job.id]).at(&path)? {
                    continue;
                }
                let layout = job.runs.first().map_or("", |r| r.train.layout.as_str());
                insert
                    .execute(params![
                        job.id,
                        next,
                        layout,
                        job.runs.len() as i64,
                        encode_job(job)
                    ])
                    .at(&path)?;
                next += 1;
                added += 1;
            }
        }
        tx.commit().at(&path)?;
        Ok(added)
    }

    /// On coordinator start: every leased job goes back to pending (its coordinator
    /// died). The attempt count is kept as it was. Returns how many.
    pub fn reset_leases(&mut self) -> Result<usize> {
        self.writable()?;
        self.conn
            .execute(
                "UPDATE jobs SET state = 'pending', worker = NULL, lease_deadline_ms = NULL
                 WHERE state = 'leased'",
                [],
            )
            .at(&self.path)
    }

    /// On resume: failed jobs are tried again, with a fresh attempt count (their last error
    /// is kept until they succeed). Returns how many.
    pub fn requeue_failed(&mut self) -> Result<usize> {
        self.writable()?;
        self.conn
            .execute(
                "UPDATE jobs SET state = 'pending', attempts = 0, worker = NULL,
                        lease_deadline_ms = NULL, finished_at_ms = NULL
                 WHERE state = 'failed'",
                [],
            )
            .at(&self.path)
    }

    /// Up to `limit` pending jobs in plan order: (job id, spec blob; see `decode_job`).
    pub fn next_pending(&self, limit: usize) -> Result<Vec<(String, Vec<u8>)>> {
        let mut stmt = self
            .conn
            .prepare_cached(
                "SELECT job_id, spec FROM jobs WHERE state = 'pending' ORDER BY ordinal LIMIT ?1",
            )
            .at(&self.path)?;
        let rows = stmt
            .query_map([limit.min(i64::MAX as usize) as i64], |r| {
                Ok((r.get(0)?, r.get(1)?))
            })
            .at(&self.path)?;
        rows.collect::<rusqlite::Result<_>>().at(&self.path)
    }

    /// A job's spec, decoded.
    pub fn job(&self, job_id: &str) -> Result<Option<Job>> {
        let blob: Option<Vec<u8>> = self
            .conn
            .query_row("SELECT spec FROM jobs WHERE job_id = ?1", [job_id], |r| {
                r.get(0)
            })
            .optional()
            .at(&self.path)?;
        blob.map(|b| {
            decode_job(&b).map_err(|reason| StoreError::Corrupt {
                path: self.path.clone(),
                reason: format!("job {job_id}: spec: {reason}"),
            })
        })
        .transpose()
    }

    /// Gives a pending job to `worker` until `deadline_ms` (unix ms). Returns false if the
    /// job is not pending (leased, done or failed).
    pub fn lease(&mut self, job_id: &str, worker: &str, deadline_ms: i64) -> Result<bool> {
        self.writable()?;
        let n = self
            .conn
            .execute(
                "UPDATE jobs SET state = 'leased', worker = ?2, lease_deadline_ms = ?3,
                        started_at_ms = ?4
                 WHERE job_id = ?1 AND state = 'pending'",
                params![job_id, worker, deadline_ms, now_ms()],
            )
            .at(&self.path)?;
        if n == 0 && self.state(job_id)?.is_none() {
            return Err(StoreError::UnknownJob(job_id.into()));
        }
        Ok(n == 1)
    }

    fn state(&self, job_id: &str) -> Result<Option<(String, u32)>> {
        self.conn
            .query_row(
                "SELECT state, attempts FROM jobs WHERE job_id = ?1",
                [job_id],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()
            .at(&self.path)
    }

    /// A leased job's attempt failed with `error` (worker died, hung, or reported an
    /// error): back to pending with one more attempt, or failed once `max_attempts` is
    /// reached. A job that is not leased is left alone.
    pub fn release(&mut self, job_id: &str, error: &str, max_attempts: u32) -> Result<Released> {
        self.writable()?;
        let path = self.path.clone();
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .at(&path)?;
        let state: Option<(String, u32)> = tx
            .query_row(
                "SELECT state, attempts FROM jobs WHERE job_id = ?1",
                [job_id],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()
            .at(&path)?;
        let Some((state, attempts)) = state else {
            return Err(StoreError::UnknownJob(job_id.into()));
        };
        if state != "leased" {
            return Ok(Released::NotLeased);
        }
        let attempts = attempts + 1;
        let out = if attempts >= max_attempts {
            tx.execute(
                "UPDATE jobs SET state = 'failed', attempts = ?2, last_error = ?3,
                        lease_deadline_ms = NULL, finished_at_ms = ?4
                 WHERE job_id = ?1",
                params![job_id, attempts, error, now_ms()],
            )
            .at(&path)?;
            Released::Failed { attempts }
        } else {
            tx.execute(
                "UPDATE jobs SET state = 'pending', attempts = ?2, last_error = ?3,
                        worker = NULL, lease_deadline_ms = NULL
                 WHERE job_id = ?1",
                params![job_id, attempts, error],
            )
            .at(&path)?;
            Released::Requeued { attempts }
        };
        tx.commit().at(&path)?;
        Ok(out)
    }

    /// Writes a job's results and marks it done, in one transaction. `specs` are the job's
    /// runs (as decoded from its spec), `results` one per run in the same order. Returns
    /// false, writing nothing, if the job is done already (a duplicate). Results that do
    /// not fit the job are rejected with `BadResult` and nothing is written.
    pub fn complete(
        &mut self,
        job_id: &str,
        specs: &[RunSpec],
        results: &[RunResult],
        seconds: f64,
    ) -> Result<bool> {
        self.writable()?;
        check_results(job_id, specs, results)?;
        let path = self.path.clone();
        let bad = |reason: String| StoreError::BadResult {
            job_id: job_id.into(),
            reason,
        };
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .at(&path)?;
        let row: Option<(String, i64)> = tx
            .query_row(
                "SELECT state, n_runs FROM jobs WHERE job_id = ?1",
                [job_id],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()
            .at(&path)?;
        let Some((state, n_runs)) = row else {
            return Err(StoreError::UnknownJob(job_id.into()));
        };
        if state == "done" {
            return Ok(false);
        }
        if n_runs != specs.len() as i64 {
            return Err(bad(format!(
                "{} runs, the stored job has {n_runs}",
                specs.len()
            )));
        }
        {
            let mut run_stmt = tx
                .prepare_cached(
                    "INSERT INTO runs (job_id, run_index, train_world, train_layout,
                        train_dynamics, train_sigma, agent, seed, run_identity, train_returns,
                        train_truncated, visited_states_len, visited_states_count,
                        visited_states, taken_rows_len, taken_rows_count, taken_rows, steps)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14,
                        ?15, ?16, ?17, ?18)",
                )
                .at(&path)?;
            let mut target_stmt = tx
                .prepare_cached(
                    "INSERT INTO run_targets (job_id, run_index, target_index, target,
                        target_layout, target_dynamics, target_sigma, blocks, curve, truncated)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
                )
                .at(&path)?;
            for (i, (spec, result)) in specs.iter().zip(results).enumerate() {
                let len = |b: &BitSet| to_i64(b.len as u64, "bitset length").map_err(bad);
                run_stmt
                    .execute(params![
                        job_id,
                        i as i64,
                        spec.train.name(),
                        spec.train.layout,
                        spec.train.dynamics.to_string(),
                        spec.train.sigma,
                        spec.agent.name(),
                        to_i64(spec.seed, "seed").map_err(bad)?,
                        format!("{:016x}", spec.identity()),
                        blob::f32_blob(&result.train_returns),
                        result.train_truncated,
                        len(&result.visited_states)?,
                        result.visited_states.count() as i64,
                        blob::u64_blob(&result.visited_states.words),
                        len(&result.taken_rows)?,
                        result.taken_rows.count() as i64,
                        blob::u64_blob(&result.taken_rows.words),
                        to_i64(result.steps, "steps").map_err(bad)?,
                    ])
                    .at(&path)?;
                for (t, (world, curve)) in spec.targets.iter().zip(&result.targets).enumerate() {
                    target_stmt
                        .execute(params![
                            job_id,
                            i as i64,
                            t as i64,
                            curve.target,
                            world.layout,
                            world.dynamics.to_string(),
                            world.sigma,
                            curve.scores.len() as i64,
                            blob::f32_blob(&curve.scores),
                            curve.truncated,
                        ])
                        .at(&path)?;
                }
            }
        }
        tx.execute(
            "UPDATE jobs SET state = 'done', lease_deadline_ms = NULL, finished_at_ms = ?2,
                    seconds = ?3
             WHERE job_id = ?1",
            params![job_id, now_ms(), seconds],
        )
        .at(&path)?;
        tx.commit().at(&path)?;
        Ok(true)
    }

    /// Jobs by state.
    pub fn counts(&self) -> Result<JobCounts> {
        let mut stmt = self
            .conn
            .prepare_cached("SELECT state, COUNT(*) FROM jobs GROUP BY state")
            .at(&self.path)?;
        let mut rows = stmt.query([]).at(&self.path)?;
        let mut c = JobCounts::default();
        while let Some(row) = rows.next().at(&self.path)? {
            let state: String = row.get(0).at(&self.path)?;
            let n: i64 = row.get(1).at(&self.path)?;
            let slot = match state.as_str() {
                "pending" => &mut c.pending,
                "leased" => &mut c.leased,
                "done" => &mut c.done,
                "failed" => &mut c.failed,
                other => {
                    return Err(StoreError::Corrupt {
                        path: self.path.clone(),
                        reason: format!("job state {other:?}"),
                    });
                }
            };
            *slot = n as u64;
        }
        Ok(c)
    }

    /// Failed jobs in plan order, with their last error.
    pub fn failed_jobs(&self) -> Result<Vec<FailedJob>> {
        let mut stmt = self
            .conn
            .prepare_cached(
                "SELECT job_id, ordinal, layout, attempts, last_error FROM jobs
                 WHERE state = 'failed' ORDER BY ordinal",
            )
            .at(&self.path)?;
        let rows = stmt
            .query_map([], |r| {
                Ok(FailedJob {
                    job_id: r.get(0)?,
                    ordinal: r.get::<_, i64>(1)? as u64,
                    layout: r.get(2)?,
                    attempts: r.get(3)?,
                    error: r.get(4)?,
                })
            })
            .at(&self.path)?;
        rows.collect::<rusqlite::Result<_>>().at(&self.path)
    }

    /// Leased jobs in plan order.
    pub fn leases(&self) -> Result<Vec<Lease>> {
        let mut stmt = self
            .conn
            .prepare_cached(
                "SELECT job_id, COALESCE(worker, ''), COALESCE(lease_deadline_ms, 0), attempts
                 FROM jobs WHERE state = 'leased' ORDER BY ordinal",
            )
            .at(&self.path)?;
        let rows = stmt
            .query_map([], |r| {
                Ok(Lease {
                    job_id: r.get(0)?,
                    worker: r.get(1)?,
                    deadline_ms: r.get(2)?,
                    attempts: r.get(3)?,
                })
            })
            .at(&self.path)?;
        rows.collect::<rusqlite::Result<_>>().at(&self.path)
    }

    /// Records the end of the sweep (cleared again when it is resumed).
    pub fn finish_sweep(&mut self) -> Result<()> {
        self.writable()?;
        self.conn
            .execute("UPDATE sweep SET finished_at_ms = ?1", [now_ms()])
            .at(&self.path)?;
        Ok(())
    }

    /// Calls `f` on every stored run in canonical order (job ordinal, run index), one at a
    /// time, so a large store need not fit in memory.
    pub fn for_each_run(&self, mut f: impl FnMut(StoredRun) -> Result<()>) -> Result<()> {
        let path = &self.path;
        let corrupt = |reason: String| StoreError::Corrupt {
            path: path.clone(),
            reason,
        };
        let mut runs = self
            .conn
            .prepare(
                "SELECT r.job_id, j.ordinal, r.run_index, r.train_world, r.train_layout,
                        r.train_dynamics, r.train_sigma, r.agent, r.seed, r.run_identity,
                        r.train_returns, r.train_truncated, r.visited_states_len,
                        r.visited_states, r.taken_rows_len, r.taken_rows, r.steps
                 FROM runs r JOIN jobs j ON j.job_id = r.job_id
                 ORDER BY j.ordinal, r.run_index",
            )
            .at(path)?;
        let mut targets = self
            .conn
            .prepare(
                "SELECT t.job_id, t.run_index, t.target, t.curve, t.truncated
                 FROM run_targets t JOIN jobs j ON j.job_id = t.job_id
                 ORDER BY j.ordinal, t.run_index, t.target_index",
            )
            .at(path)?;
        type TargetRow = (String, u32, String, Vec<u8>, u32);
        let mut targets = targets
            .query_map([], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
            })
            .at(path)?
            .peekable();
        let mut rows = runs.query([]).at(path)?;
        while let Some(r) = rows.next().at(path)? {
            let get_bits = |len_col: usize, blob_col: usize| -> Result<BitSet> {
                let len: i64 = r.get(len_col).at(path)?;
                let words =
                    blob::u64s(&r.get::<_, Vec<u8>>(blob_col).at(path)?).map_err(corrupt)?;
                if words.len() != (len as usize).div_ceil(64) {
                    return Err(corrupt(format!(
                        "a bitset of length {len} with {} words",
                        words.len()
                    )));
                }
                Ok(BitSet {
                    len: len as usize,
                    words,
                })
            };
            let identity: String = r.get(9).at(path)?;
            let mut run = StoredRun {
                job_id: r.get(0).at(path)?,
                job_ordinal: r.get::<_, i64>(1).at(path)? as u64,
                run_index: r.get(2).at(path)?,
                train_world: r.get(3).at(path)?,
                train_layout: r.get(4).at(path)?,
                train_dynamics: r.get(5).at(path)?,
                train_sigma: r.get(6).at(path)?,
                agent: r.get(7).at(path)?,
                seed: r.get::<_, i64>(8).at(path)? as u64,
                identity: u64::from_str_radix(&identity, 16)
                    .map_err(|_| corrupt(format!("run identity {identity:?}")))?,
                train_returns: blob::f32s(&r.get::<_, Vec<u8>>(10).at(path)?).map_err(corrupt)?,
                train_truncated: r.get(11).at(path)?,
                visited_states: get_bits(12, 13)?,
                taken_rows: get_bits(14, 15)?,
                steps: r.get::<_, i64>(16).at(path)? as u64,
                targets: Vec::new(),
            };
            loop {
                match targets.peek() {
                    Some(Ok((job, index, ..))) if *job == run.job_id && *index == run.run_index => {
                    }
                    Some(Err(_)) => {
                        return Err(sql_error(path, targets.next().unwrap().unwrap_err()));
                    }
                    _ => break,
                }
                let (_, _, target, curve, truncated): TargetRow =
                    targets.next().expect("peeked").expect("peeked");
                run.targets.push(StoredCurve {
                    target,
                    scores: blob::f32s(&curve).map_err(corrupt)?,
                    truncated,
                });
            }
            f(run)?;
        }
        Ok(())
    }

    /// Every stored run in canonical order (job ordinal, run index).
    pub fn load_results(&self) -> Result<Vec<StoredRun>> {
        let mut out = Vec::new();
        self.for_each_run(|r| {
            out.push(r);
            Ok(())
        })?;
        Ok(out)
    }

    /// One blake3 hash (hex) over every stored result value, in canonical order (job id,
    /// run index, target index), with a type tag and length per value: the same for the
    /// same sweep however it was executed (no timing, worker or attempt column enters).
    pub fn digest(&self) -> Result<String> {
        let mut h = blake3::Hasher::new();
        h.update(b"indoor-store-digest\0");
        h.update(&SCHEMA_VERSION.to_le_bytes());
        for (table, columns, order) in [
            ("runs", schema::RUN_COLUMNS, "job_id, run_index"),
            (
                "run_targets",
                schema::TARGET_COLUMNS,
                "job_id, run_index, target_index",
            ),
        ] {
            h.update(table.as_bytes());
            h.update(b"\0");
            let sql = format!(
                "SELECT {} FROM {table} ORDER BY {order}",
                columns.join(", ")
            );
            let mut stmt = self.conn.prepare(&sql).at(&self.path)?;
            let mut rows = stmt.query([]).at(&self.path)?;
            let mut n: u64 = 0;
            while let Some(row) = rows.next().at(&self.path)? {
                for i in 0..columns.len() {
                    blob::hash_value(&mut h, row.get_ref(i).at(&self.path)?);
                }
                n += 1;
            }
            h.update(&n.to_le_bytes());
        }
        Ok(h.finalize().to_hex().to_string())
    }

    /// A full `PRAGMA quick_check` of the file (reads every page, about 1 s per GB).
    /// `create_or_open` does it before resuming; `open_read_only` checks only the header
    /// and the small tables.
    pub fn check_integrity(&self) -> Result<()> {
        quick_check(&self.conn, &self.path, None)
    }
}

/// A result that does not fit its job is refused before anything is written.
fn check_results(job_id: &str, specs: &[RunSpec], results: &[RunResult]) -> Result<()> {
    let bad = |reason: String| StoreError::BadResult {
        job_id: job_id.into(),
        reason,
    };
    if indoor::plan::job_id(specs) != job_id {
        return Err(bad("the runs given are not this job's".into()));
    }
    if specs.len() != results.len() {
        return Err(bad(format!(
            "{} results for {} runs",
            results.len(),
            specs.len()
        )));
    }
    for (i, (spec, result)) in specs.iter().zip(results).enumerate() {
        if result.targets.len() != spec.targets.len() {
            return Err(bad(format!(
                "run {i}: {} target curves for {} targets",
                result.targets.len(),
                spec.targets.len()
            )));
        }
        for (world, curve) in spec.targets.iter().zip(&result.targets) {
            if curve.target != world.name() {
                return Err(bad(format!(
                    "run {i}: curve for {:?} where {:?} was expected",
                    curve.target,
                    world.name()
                )));
            }
            if curve.scores.len() != spec.protocol.blocks {
                return Err(bad(format!(
                    "run {i}: target {}: {} scores for {} blocks",
                    curve.target,
                    curve.scores.len(),
                    spec.protocol.blocks
                )));
            }
        }
        let episodes = spec.protocol.blocks * spec.protocol.train_episodes_per_block;
        if result.train_returns.len() != episodes {
            return Err(bad(format!(
                "run {i}: {} training returns for {episodes} episodes",
                result.train_returns.len()
            )));
        }
        for (b, what) in [
            (&result.visited_states, "visited states"),
            (&result.taken_rows, "taken rows"),
        ] {
            if b.words.len() != b.len.div_ceil(64) {
                return Err(bad(format!(
                    "run {i}: {what}: {} words for {} bits",
                    b.words.len(),
                    b.len
                )));
            }
        }
    }
    Ok(())
}

/// Builds a new store under a temporary name beside `path` and links it into place, so
/// that a crash never leaves a half-made store at `path`. Returns false if another
/// process made one there first (ours is dropped and theirs is opened).
fn create(path: &Path, init: &SweepInit) -> Result<bool> {
    let io = |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&dir).map_err(io)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "store".into());
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let tmp = dir.join(format!(".{name}.creating-{}-{nanos}", std::process::id()));
    let cleanup = |tmp: &Path| {
        for suffix in ["", "-wal", "-shm", "-journal"] {
            let _ = fs::remove_file(sibling(tmp, suffix));
        }
    };
    let built = build(&tmp, init);
    if let Err(e) = built {
        cleanup(&tmp);
        return Err(e);
    }
    let linked = fs::hard_link(&tmp, path);
    cleanup(&tmp);
    match linked {
        Ok(()) => {
            if let Ok(d) = File::open(&dir) {
                let _ = d.sync_all();
            }
            Ok(true)
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
        Err(e) => Err(io(e)),
    }
}

fn build(tmp: &Path, init: &SweepInit) -> Result<()> {
    let mut conn = Connection::open_with_flags(
        tmp,
        OpenFlags::SQLITE_OPEN_READ_WRITE
            | OpenFlags::SQLITE_OPEN_CREATE
            | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .at(tmp)?;
    conn.pragma_update(None, "application_id", APPLICATION_ID)
        .at(tmp)?;
    conn.pragma_update(None, "user_version", SCHEMA_VERSION)
        .at(tmp)?;
    let _: String = conn
        .pragma_update_and_check(None, "journal_mode", "WAL", |r| r.get(0))
        .at(tmp)?;
    conn.pragma_update(None, "synchronous", "FULL").at(tmp)?;
    let tx = conn.transaction().at(tmp)?;
    tx.execute_batch(schema::SCHEMA_SQL).at(tmp)?;
    for (k, v) in [
        ("format", "indoor sweep store".to_string()),
        ("schema_version", SCHEMA_VERSION.to_string()),
        (
            "created_by",
            format!("indoor {}", env!("CARGO_PKG_VERSION")),
        ),
        ("docs", "docs/store.md".to_string()),
    ] {
        tx.execute(
            "INSERT INTO meta (key, value) VALUES (?1, ?2)",
            params![k, v],
        )
        .at(tmp)?;
    }
    tx.execute(
        "INSERT INTO sweep (id, sweep_id, config_path, config_text, overrides, fingerprint,
            flat_config, git_commit, versions, host, started_at_ms, finished_at_ms)
         VALUES (1, ?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, NULL)",
        params![
            init.sweep_id,
            init.config_path,
            init.config_text,
            json(&init.overrides),
            init.fingerprint,
            json(&init.flat),
            init.git_commit,
            json(&init.versions),
            init.host,
            now_ms(),
        ],
    )
    .at(tmp)?;
    for (i, c) in init.comparisons.iter().enumerate() {
        tx.execute(
            "INSERT INTO comparisons (ordinal, name, kind, target, l_train, g_train)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            params![i as i64, c.name, c.kind, c.target, c.l_train, c.g_train],
        )
        .at(tmp)?;
    }
    tx.commit().at(tmp)?;
    conn.close().map_err(|(_, e)| sql_error(tmp, e))?;
    File::open(tmp)
        .and_then(|f| f.sync_all())
        .map_err(|source| StoreError::Io {
            path: tmp.to_path_buf(),
            source,
        })
}

/// Checks an existing file without writing to it: the header by plain reads, then,
/// through a read-only connection, the pragmas, the tables and the small tables' pages.
/// Returns that connection.
fn inspect(path: &Path) -> Result<Connection> {
    schema::check_header(path)?;
    let conn = Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .at(path)?;
    conn.busy_timeout(BUSY_TIMEOUT).at(path)?;
    let app: i32 = conn
        .pragma_query_value(None, "application_id", |r| r.get(0))
        .at(path)?;
    if app != APPLICATION_ID {
        return Err(StoreError::NotOurs {
            path: path.to_path_buf(),
            reason: format!("application_id {app:#010x}"),
        });
    }
    let version: u32 = conn
        .pragma_query_value(None, "user_version", |r| r.get(0))
        .at(path)?;
    if version != SCHEMA_VERSION {
        return Err(StoreError::SchemaVersion {
            path: path.to_path_buf(),
            found: version,
            expected: SCHEMA_VERSION,
        });
    }
    let names: Vec<String> = {
        let mut stmt = conn
            .prepare("SELECT name FROM sqlite_master WHERE type IN ('table', 'view')")
            .at(path)?;
        stmt.query_map([], |r| r.get(0))
            .at(path)?
            .collect::<rusqlite::Result<_>>()
            .at(path)?
    };
    for object in schema::OBJECTS {
        if !names.iter().any(|n| n == object) {
            return Err(StoreError::Corrupt {
                path: path.to_path_buf(),
                reason: format!("the table {object} is missing"),
            });
        }
    }
    for table in schema::SMALL_TABLES {
        quick_check(&conn, path, Some(table))?;
    }
    Ok(conn)
}

fn quick_check(conn: &Connection, path: &Path, table: Option<&str>) -> Result<()> {
    let sql = match table {
        Some(t) => format!("PRAGMA quick_check({t})"),
        None => "PRAGMA quick_check".into(),
    };
    let mut stmt = conn.prepare(&sql).at(path)?;
    let problems: Vec<String> = stmt
        .query_map([], |r| r.get(0))
        .at(path)?
        .collect::<rusqlite::Result<_>>()
        .at(path)?;
    if problems.len() == 1 && problems[0] == "ok" {
        return Ok(());
    }
    Err(StoreError::Corrupt {
        path: path.to_path_buf(),
        reason: problems.join("; "),
    })
}

fn read_sweep(conn: &Connection, path: &Path) -> Result<SweepInfo> {
    let corrupt = |reason: String| StoreError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let row = conn
        .query_row(
            "SELECT sweep_id, config_path, config_text, overrides, fingerprint, flat_config,
                    git_commit, versions, host, started_at_ms, finished_at_ms
             FROM sweep WHERE id = 1",
            [],
            |r| {
                Ok((
                    SweepInfo {
                        sweep_id: r.get(0)?,
                        config_path: r.get(1)?,
                        config_text: r.get(2)?,
                        overrides: Vec::new(),
                        fingerprint: r.get(4)?,
                        flat: BTreeMap::new(),
                        git_commit: r.get(6)?,
                        versions: BTreeMap::new(),
                        host: r.get(8)?,
                        started_at_ms: r.get(9)?,
                        finished_at_ms: r.get(10)?,
                    },
                    r.get::<_, String>(3)?,
                    r.get::<_, String>(5)?,
                    r.get::<_, String>(7)?,
                ))
            },
        )
        .optional()
        .at(path)?;
    let Some((mut info, overrides, flat, versions)) = row else {
        return Err(corrupt("the sweep row is missing".into()));
    };
    info.overrides =
        serde_json::from_str(&overrides).map_err(|e| corrupt(format!("sweep.overrides: {e}")))?;
    info.flat =
        serde_json::from_str(&flat).map_err(|e| corrupt(format!("sweep.flat_config: {e}")))?;
    info.versions =
        serde_json::from_str(&versions).map_err(|e| corrupt(format!("sweep.versions: {e}")))?;
    Ok(info)
}

/// The writer's lock: an exclusive advisory lock on `STORE.lock`, held while the store is
/// open for writing and let go by the kernel if the process dies.
fn lock(path: &Path) -> Result<File> {
    let lock_path = sibling(path, ".lock");
    let file = OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(|source| StoreError::Io {
            path: lock_path.clone(),
            source,
        })?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => Err(StoreError::Locked {
            path: path.to_path_buf(),
            lock: lock_path,
        }),
        Err(std::fs::TryLockError::Error(source)) => Err(StoreError::Io {
            path: lock_path,
            source,
        }),
    }
}
