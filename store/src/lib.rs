//! The sweep store: one SQLite file (WAL mode) holding the sweep, its jobs and their
//! results. The coordinator is its only writer; `indoor status`, `digest` and the report
//! read it, also while a sweep runs. Schema and blob encodings: docs/store.md.
//!
//! Crash safety rests on three rules. A new store is built under a temporary name and
//! linked into place only when complete, so a file at the store's path is either a whole
//! store or not ours. A job becomes done in the same transaction that writes its results
//! and their checksum, and every commit is fsynced (`synchronous = FULL`). A file that is
//! not ours, of another schema version, or damaged is refused before anything is written to
//! it; results that no longer match their checksum (damage SQLite cannot see) are named and
//! never used.

//! | module | what |
//! |---|---|
//! | this file | the store's types, the one error type, encodings shared by the parts |
//! | `open.rs` | making a store (temporary name, then linked into place), opening it for writing (the lock, WAL, fsync) or reading, checking it |
//! | `queue.rs` | the job queue: inserting the plan's jobs, leases, releases, counts |
//! | `results.rs` | results: completing a job with its results in one transaction, reading them back, the digest |
//! | `merge.rs` | merging the stores of a sweep's shards into one store |
//! | `leftovers.rs` | files being made beside their final name (a new store, a merge, a report) and what a killed maker left of them |
//! | `host.rs` | this machine's name, recorded with a sweep and in the names of files being made |
//! | `optimal.rs` | R* kept with the sweep (`meta.optimal_returns`, under a checksum and within the rewards' bounds), so that a report need not solve it again |
//! | `values.rs` | the stored results' lengths, counts and names checked against what the sweep implies, before anything is allocated for them |
//! | `schema.rs`, `blob.rs` | the tables and the blob encodings (docs/store.md) |

mod blob;
mod host;
pub mod leftovers;
mod merge;
mod open;
mod optimal;
mod queue;
mod results;
mod schema;
#[cfg(test)]
mod tests;
mod values;

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use indoor_core::agents::AgentSpec;
use indoor_core::agents::BitSet;
use indoor_core::plan::{ComparisonKind, Job, Shard, Sweep, TrainReturns};
use indoor_core::run::{Protocol, RunResult, RunSpec};
use indoor_core::world::WorldSpec;
use rusqlite::{Connection, ErrorCode, OpenFlags, OptionalExtension, TransactionBehavior, params};

pub use host::host_name;
pub use merge::{MergeOptions, MergeSummary, merge_shards};
pub use results::Verified;
pub use schema::{APPLICATION_ID, OLDEST_READABLE_VERSION, SCHEMA_VERSION};

/// The version of the SQLite compiled into the store (recorded with a sweep's provenance).
pub fn sqlite_version() -> &'static str {
    rusqlite::version()
}

/// Whether an error (one link of a chain) is SQLite saying that the medium failed: the disk
/// filled up (`SQLITE_FULL`) or an I/O error. The command line exits 7 on those (src/exit.rs).
pub fn is_sqlite_io_failure(e: &(dyn std::error::Error + 'static)) -> bool {
    e.downcast_ref::<rusqlite::Error>().is_some_and(|s| {
        matches!(
            s.sqlite_error_code(),
            Some(ErrorCode::DiskFull | ErrorCode::SystemIoFailure)
        )
    })
}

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
    #[error(
        "{}: a store of schema version {found}, made by an older indoor: status, digest, report and merge read it, but this indoor writes only version {expected} stores; finish the sweep with the indoor that made it, or name a new store (--set store=PATH); the file was left untouched",
        path.display()
    )]
    OldSchema {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    #[error("{}: the store is corrupted: {reason}", path.display())]
    Corrupt { path: PathBuf, reason: String },
    #[error(
        "{}: {} job(s) whose stored results do not match their checksum (damaged after they were written): {}; `{}` deletes their results and does them again",
        path.display(),
        jobs.len(),
        list_keys(jobs),
        rerun_damaged_command(*shard)
    )]
    Damaged {
        path: PathBuf,
        /// The damaged jobs' ids, in plan order.
        jobs: Vec<String>,
        /// The shard the store holds, if it is a shard's: the repair must name it.
        shard: Option<Shard>,
    },
    #[error(
        "{}: another coordinator is writing this store (it holds the lock on the file itself, whichever name it opened it by: the same path, a hard link or a symlink)",
        path.display()
    )]
    Locked { path: PathBuf },
    #[error(
        "{}: the store's folder cannot be written (read-only medium) and a write-ahead log with changes not yet in the store is beside it ({}), which SQLite cannot read there; copy the store with its -wal file to a writable folder",
        path.display(),
        wal.display()
    )]
    UnreadableWal { path: PathBuf, wal: PathBuf },
    #[error(
        "the sweep config differs from the one this store was made for ({} key(s) differ: {}); run the original config to resume, or name a new store (--set store=PATH)",
        differing_keys.len(),
        list_keys(changes)
    )]
    ConfigChanged {
        differing_keys: Vec<String>,
        /// Per differing key, `key: the store's value → this sweep's`.
        changes: Vec<String>,
    },
    #[error("{}: {found}, but {wanted}; the file was left untouched", path.display())]
    ShardMismatch {
        path: PathBuf,
        /// What the store holds ("shard 0/3 of a sweep", "a whole sweep").
        found: String,
        /// What was asked for.
        wanted: String,
    },
    #[error(
        "{}: the kept optimal returns R* (meta.optimal_returns) are damaged: {reason}; they are not used (the report refuses them): `{}` solves and keeps them again",
        path.display(),
        rerun_damaged_command(*shard)
    )]
    DamagedOptimal {
        path: PathBuf,
        reason: String,
        /// The shard the store holds, if it is a shard's.
        shard: Option<Shard>,
    },
    #[error("{}: cannot merge: {reason}", path.display())]
    Merge { path: PathBuf, reason: String },
    #[error(
        "{}: the folder cannot be written ({source}); name a store in a folder that can",
        dir.display()
    )]
    FolderNotWritable {
        dir: PathBuf,
        #[source]
        source: std::io::Error,
    },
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

/// The command that repairs a damaged store: a shard's store is resumed as that shard.
fn rerun_damaged_command(shard: Option<Shard>) -> String {
    let shard = shard.map(|s| format!(" --shard {s}")).unwrap_or_default();
    format!("indoor run CONFIG{shard} --rerun-damaged --set store=THIS_STORE")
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
    /// Set when the store holds one shard of the sweep (recorded in `meta`).
    pub shard: Option<ShardInfo>,
    /// The resolved sweep (`Sweep` as JSON, layouts' texts included), recorded in `meta` so
    /// that the store alone makes its report, from any folder, whatever became of the sweep
    /// and layout files.
    pub sweep_json: Option<String>,
    /// What the writer keeps of the training returns (the sweep's `train_returns`).
    pub train_returns: TrainReturns,
}

/// Which part of a sweep a shard store holds: `meta` rows `shard`, `shard_jobs` and
/// `plan_jobs`, written when the store is made and checked on every open.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShardInfo {
    pub shard: Shard,
    /// Jobs of this shard (the merge checks that they are all in the store).
    pub shard_jobs: u64,
    /// Jobs of the whole plan (equal in every shard of a sweep).
    pub plan_jobs: u64,
}

impl ShardInfo {
    fn describe(info: Option<&ShardInfo>) -> String {
        match info {
            Some(i) => format!("shard {} of a sweep", i.shard),
            None => "a whole sweep (not a shard)".into(),
        }
    }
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
            shard: None,
            sweep_json: Some(json(sweep)),
            train_returns: sweep.train_returns,
        }
    }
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

/// What resuming a store may do to its existing results.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ResumeOptions {
    /// Open a store whose results do not all match their checksums (to redo those jobs)
    /// instead of refusing it.
    pub rerun_damaged: bool,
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
    /// The variants that acted on the run (from its job's spec).
    pub fidelity: indoor_core::fidelity::Fidelity,
    /// The hyper-parameter set the run is stored under (from its job's spec; None when the
    /// sweep names no sets).
    pub hyper: Option<String>,
    pub seed: u64,
    /// `RunSpec::identity()`.
    pub identity: u64,
    /// The mean training return of each block.
    pub train_block_means: Vec<f32>,
    /// The return of every training episode, if the store kept them (stores of schema
    /// versions 1 and 2 always did; later ones when the sweep said `train_returns =
    /// "episodes"`).
    pub train_returns: Option<Vec<f32>>,
    pub train_truncated: u32,
    pub visited_states: BitSet,
    pub taken_rows: BitSet,
    pub steps: u64,
    pub targets: Vec<StoredCurve>,
}

/// A done job whose results cannot be trusted (see [`Store::verify_results`]).
#[derive(Debug, Clone, PartialEq)]
pub struct DamagedJob {
    pub job_id: String,
    /// None for results of a job id the `jobs` table does not hold.
    pub ordinal: Option<u64>,
    pub layout: String,
    pub reason: String,
}

/// What [`Store::verify_results`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultCheck {
    /// False for a store of schema version 1, which has no checksums: nothing was verified.
    pub checksums: bool,
    /// Done jobs whose results matched their checksum.
    pub verified: u64,
    /// In plan order (results of unknown jobs last).
    pub damaged: Vec<DamagedJob>,
}

/// How a reader got at the store's file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read-write (the coordinator).
    Write,
    /// Read-only, with SQLite's usual locking (readers follow a running sweep).
    Read,
    /// On a read-only medium where SQLite cannot make the store's `-shm` file: opened
    /// `immutable=1` (no locking, no write-ahead log: there is none to read).
    Immutable,
}

/// The sweep store. Methods that write need a store from `create_or_open`.
pub struct Store {
    // Field order is drop order: the connection closes before the lock is let go.
    conn: Connection,
    path: PathBuf,
    access: Access,
    /// The file's schema version (1: no result checksums; 1 and 2: blobs not compressed,
    /// per-episode training returns; both read only).
    version: u32,
    /// What [`Store::complete`] keeps of the training returns (a writer's sweep).
    train_returns: TrainReturns,
    _lock: Option<File>,
}

/// First byte of a `spec` blob whose runs carry variant sets but no hyper-parameter set. A
/// bincode 2 varint never starts with 255, so no blob of the first layout (a job's id length
/// first) starts with it.
const SPEC_WITH_FIDELITY: u8 = 0xFF;

/// First byte of a `spec` blob holding the whole `Job`: one whose runs carry a
/// hyper-parameter set or ask for an engine other than the sequential one. 254 starts no
/// varint either.
const SPEC_WHOLE_JOB: u8 = 0xFE;

/// Encodes a job for the `spec` column (bincode 2, serde API, standard config). A job whose
/// runs are all exact and of no hyper-parameter set is written as stores wrote every job
/// before runs had a variant set (`(id, [(train, targets, agent, protocol, sweep_seed,
/// seed)])`), so the store of an exact sweep is the same as before, and an older store reads
/// unchanged; a job of no hyper-parameter set on the sequential engine is
/// [`SPEC_WITH_FIDELITY`] followed by the job as it was encoded before runs had a set or an
/// engine; any other job is [`SPEC_WHOLE_JOB`] followed by the whole `Job`.
pub fn encode_job(job: &Job) -> Vec<u8> {
    fn encode(value: &impl serde::Serialize) -> Vec<u8> {
        bincode::serde::encode_to_vec(value, bincode::config::standard()).expect("plain data")
    }
    if job
        .runs
        .iter()
        .any(|r| r.hyper.is_some() || !r.engine.is_sequential())
    {
        let mut out = vec![SPEC_WHOLE_JOB];
        out.extend(encode(&job));
        out
    } else if job.runs.iter().all(|r| r.fidelity.is_exact()) {
        let runs: Vec<_> = job.runs.iter().map(legacy_run).collect();
        encode(&(&job.id, runs))
    } else {
        let runs: Vec<_> = job
            .runs
            .iter()
            .map(|r| (legacy_run(r), r.fidelity))
            .collect();
        let mut out = vec![SPEC_WITH_FIDELITY];
        out.extend(encode(&(&job.id, runs)));
        out
    }
}

/// A run as specs held it before runs had a variant set.
type LegacyRun = (WorldSpec, Vec<WorldSpec>, AgentSpec, Protocol, u64, u64);

/// A run as specs held it before runs had a hyper-parameter set.
type FidelityRun = (LegacyRun, indoor_core::fidelity::Fidelity);

fn legacy_run(r: &RunSpec) -> LegacyRun {
    (
        r.train.clone(),
        r.targets.clone(),
        r.agent,
        r.protocol,
        r.sweep_seed,
        r.seed,
    )
}

fn from_legacy(
    (train, targets, agent, protocol, sweep_seed, seed): LegacyRun,
    fidelity: indoor_core::fidelity::Fidelity,
) -> RunSpec {
    RunSpec {
        train,
        targets,
        agent,
        protocol,
        sweep_seed,
        seed,
        fidelity,
        engine: Default::default(),
        hyper: None,
    }
}

/// The most bytes a `spec` blob may inflate to (the paper's jobs have 126 kB): a damaged
/// blob is refused before it can make the reader allocate more.
const MAX_SPEC_BYTES: usize = 256 << 20;

/// Decodes a `spec` column of a store of schema `version` (compressed from version 3 on).
pub fn decode_spec(version: u32, blob: &[u8]) -> Result<Job, String> {
    if version < 3 {
        decode_job(blob)
    } else {
        decode_job(&blob::unzlib(blob, MAX_SPEC_BYTES)?)
    }
}

/// Decodes a `spec` blob (either layout of [`encode_job`]). A decoded job must have the id
/// its runs hash to, so that no blob can be misread as another layout's job.
pub fn decode_job(blob: &[u8]) -> Result<Job, String> {
    fn whole<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
        let (value, used): (T, usize) =
            bincode::serde::decode_from_slice(bytes, bincode::config::standard())
                .map_err(|e| e.to_string())?;
        if used != bytes.len() {
            return Err(format!("{} trailing bytes", bytes.len() - used));
        }
        Ok(value)
    }
    let checked = |job: Job| -> Result<Job, String> {
        let id = indoor_core::plan::job_id(&job.runs);
        if id == job.id {
            Ok(job)
        } else {
            Err(format!("its runs hash to job {id}, not to {}", job.id))
        }
    };
    if let Some(rest) = blob.strip_prefix(&[SPEC_WHOLE_JOB]) {
        return checked(whole::<Job>(rest)?);
    }
    if let Some(rest) = blob.strip_prefix(&[SPEC_WITH_FIDELITY]) {
        let (id, runs) = whole::<(String, Vec<FidelityRun>)>(rest)?;
        let runs = runs.into_iter().map(|(r, f)| from_legacy(r, f)).collect();
        return checked(Job { id, runs });
    }
    let (id, runs) = whole::<(String, Vec<LegacyRun>)>(blob)?;
    let runs = runs
        .into_iter()
        .map(|r| from_legacy(r, indoor_core::fidelity::Fidelity::EXACT))
        .collect();
    checked(Job { id, runs })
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

/// `key: old → new` for each of `keys`, "(none)" where a side lacks the key: what a refusal
/// to resume names, so that the user sees both values (the engine's version among them).
pub fn describe_changes(
    old: &BTreeMap<String, String>,
    new: &BTreeMap<String, String>,
    keys: &[String],
) -> Vec<String> {
    let value = |m: &BTreeMap<String, String>, k: &str| {
        m.get(k).cloned().unwrap_or_else(|| "(none)".into())
    };
    keys.iter()
        .map(|k| format!("{k}: {} → {}", value(old, k), value(new, k)))
        .collect()
}

/// Milliseconds since the Unix epoch (lease deadlines and timestamps in the store).
pub fn now_ms() -> i64 {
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

/// A path as an SQLite URI filename (`file:` with percent-escapes) with the given query
/// (`mode=ro`, `immutable=1`).
fn uri(path: &Path, query: &str) -> String {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut s = String::from("file:");
    for b in abs.as_os_str().as_encoded_bytes() {
        match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' | b'/' => {
                s.push(*b as char)
            }
            _ => s.push_str(&format!("%{b:02X}")),
        }
    }
    s.push('?');
    s.push_str(query);
    s
}

impl Store {
    fn writable(&self) -> Result<()> {
        if self.access != Access::Write {
            return Err(StoreError::ReadOnly {
                path: self.path.clone(),
            });
        }
        Ok(())
    }

    /// How the file was opened.
    pub fn access(&self) -> Access {
        self.access
    }

    /// The file's schema version.
    pub fn schema_version(&self) -> u32 {
        self.version
    }

    /// Runs `f` in one read transaction (one snapshot of the file, so that a sweep being
    /// written meanwhile cannot show a job as pending in one query and its results in the
    /// next), unless a transaction is open already.
    fn snapshot<T>(&self, f: impl FnOnce() -> Result<T>) -> Result<T> {
        if !self.conn.is_autocommit() {
            return f();
        }
        self.conn.execute_batch("BEGIN").at(&self.path)?;
        let out = f();
        // A read transaction: ending it cannot lose anything.
        let _ = self.conn.execute_batch("ROLLBACK");
        out
    }

    /// The resolved sweep the store was made for (`meta.sweep`), checked against the sweep
    /// row's fingerprint; None for a store made before it was recorded.
    pub fn stored_sweep(&self) -> Result<Option<Sweep>> {
        let Some(text) = self.meta("sweep")? else {
            return Ok(None);
        };
        let corrupt = |reason: String| StoreError::Corrupt {
            path: self.path.clone(),
            reason,
        };
        let sweep: Sweep = serde_json::from_str(&text)
            .map_err(|e| corrupt(format!("meta.sweep is not a sweep: {e}")))?;
        let fingerprint = self.sweep_info()?.fingerprint;
        // Both: the fingerprint proves the results' sweep, the text everything else (claims).
        if sweep.fingerprint() != fingerprint || json(&sweep) != text {
            return Err(corrupt(format!(
                "meta.sweep does not read back as the sweep of fingerprint {fingerprint}"
            )));
        }
        Ok(Some(sweep))
    }

    /// The sweep row.
    /// Whether the store's sweep names hyper-parameter sets (its runs' sets are then read
    /// from their jobs' specs). A store made before stores kept their sweep has none.
    pub fn has_hyper_sets(&self) -> Result<bool> {
        #[derive(serde::Deserialize)]
        struct Sets {
            #[serde(default)]
            hyper_sets: Vec<serde::de::IgnoredAny>,
        }
        let Some(text) = self.meta("sweep")? else {
            return Ok(false);
        };
        let sets: Sets = serde_json::from_str(&text).map_err(|e| StoreError::Corrupt {
            path: self.path.clone(),
            reason: format!("meta.sweep is not a sweep: {e}"),
        })?;
        Ok(!sets.hyper_sets.is_empty())
    }

    pub fn sweep_info(&self) -> Result<SweepInfo> {
        open::read_sweep(&self.conn, &self.path)
    }

    /// The shard this store holds, if it is a shard store.
    pub fn shard_info(&self) -> Result<Option<ShardInfo>> {
        open::read_shard(&self.conn, &self.path)
    }

    /// A `meta` value (e.g. `merged_from` of a merged store).
    pub fn meta(&self, key: &str) -> Result<Option<String>> {
        self.conn
            .query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
            .optional()
            .at(&self.path)
    }

    /// The sessions that wrote the store, oldest first: (opened, host, pid, started at ms).
    pub fn sessions(&self) -> Result<Vec<(String, String, i64, i64)>> {
        let mut stmt = self
            .conn
            .prepare("SELECT opened, host, pid, started_at_ms FROM sessions ORDER BY session")
            .at(&self.path)?;
        let rows = stmt
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
            .at(&self.path)?;
        rows.collect::<rusqlite::Result<_>>().at(&self.path)
    }
}
