//! The store's SQL schema and the checks made on a file before SQLite is let near it.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use super::StoreError;

/// `PRAGMA application_id` of every indoor store: "INDR" in ASCII.
pub const APPLICATION_ID: i32 = 0x494E_4452;

/// `PRAGMA user_version`: the layout of the tables below. Version 2 added
/// `jobs.results_checksum`. Version 3 compresses the blobs (zlib) and keeps the training
/// returns as block means (`runs.train_block_means`), the per-episode `runs.train_returns`
/// only when the sweep asks for them. Stores of versions 1 and 2 are read as before (version
/// 1 with nothing to verify its results against) but never written; any other version is
/// refused; none is migrated in place. Version 4 records each run's variant set
/// (`runs.fidelity`), which readers of older stores recover from the job's spec.
pub const SCHEMA_VERSION: u32 = 4;

/// The oldest schema version this indoor reads (status, digest, report, merge).
pub const OLDEST_READABLE_VERSION: u32 = 1;

/// The digest's own format number, hashed first: 1 for stores of schema versions 1 and 2
/// (version 2's checksums changed no result column, so the same results kept the same
/// digest), 2 from version 3 on, whose columns differ and whose compressed blobs the digest
/// hashes inflated (so it does not depend on the compressor's output, only on the values).
pub fn digest_format(version: u32) -> u32 {
    if version < 3 { 1 } else { 2 }
}

/// The schema of a store of `version`: [`SCHEMA_SQL`] for version 4; for version 3 (which
/// `indoor merge` writes from shards of version 3) the same tables without `runs.fidelity`;
/// for version 2 (merged from shards of versions 1 and 2) also with version 2's
/// `runs.train_returns` in place of the block means.
pub fn schema_sql(version: u32) -> String {
    let mut sql = SCHEMA_SQL.to_string();
    let edit = |sql: &mut String, from: &str, to: &str| {
        assert!(sql.contains(from), "schema_sql: the runs table changed");
        *sql = sql.replace(from, to);
    };
    if version < 4 {
        edit(
            &mut sql,
            ",\n    fidelity             TEXT NOT NULL,\n",
            ",\n",
        );
    }
    if version < 3 {
        let v3 = "    train_block_means    BLOB NOT NULL,\n    train_returns        BLOB,\n";
        edit(&mut sql, v3, "    train_returns        BLOB NOT NULL,\n");
    }
    sql
}

/// Tables and views a store of this version has.
pub const OBJECTS: &[&str] = &[
    "meta",
    "sweep",
    "sessions",
    "comparisons",
    "jobs",
    "runs",
    "run_targets",
    "curves",
];

/// Small tables checked with `PRAGMA quick_check(TABLE)` whenever a store is opened.
pub const SMALL_TABLES: &[&str] = &["meta", "sweep", "sessions", "comparisons", "jobs"];

/// The schema (docs/store.md explains every column). Plain SQLite (no STRICT tables), so
/// that the sqlite3 shell and Python's sqlite3 of older releases read it.
pub const SCHEMA_SQL: &str = r#"
CREATE TABLE meta (
    key   TEXT PRIMARY KEY NOT NULL,
    value TEXT NOT NULL
);

CREATE TABLE sweep (
    id             INTEGER PRIMARY KEY CHECK (id = 1),
    sweep_id       TEXT NOT NULL,
    config_path    TEXT NOT NULL,
    config_text    TEXT NOT NULL,
    overrides      TEXT NOT NULL,
    fingerprint    TEXT NOT NULL,
    flat_config    TEXT NOT NULL,
    git_commit     TEXT,
    versions       TEXT NOT NULL,
    host           TEXT NOT NULL,
    started_at_ms  INTEGER NOT NULL,
    finished_at_ms INTEGER
);

CREATE TABLE sessions (
    session       INTEGER PRIMARY KEY,
    opened        TEXT NOT NULL CHECK (opened IN ('created', 'resumed')),
    started_at_ms INTEGER NOT NULL,
    host          TEXT NOT NULL,
    pid           INTEGER NOT NULL,
    git_commit    TEXT,
    versions      TEXT NOT NULL
);

CREATE TABLE comparisons (
    ordinal INTEGER PRIMARY KEY,
    name    TEXT NOT NULL UNIQUE,
    kind    TEXT NOT NULL,
    target  TEXT NOT NULL,
    l_train TEXT NOT NULL,
    g_train TEXT NOT NULL
);

CREATE TABLE jobs (
    job_id            TEXT PRIMARY KEY NOT NULL,
    ordinal           INTEGER NOT NULL UNIQUE,
    layout            TEXT NOT NULL,
    n_runs            INTEGER NOT NULL,
    spec              BLOB NOT NULL,
    state             TEXT NOT NULL DEFAULT 'pending'
                      CHECK (state IN ('pending', 'leased', 'done', 'failed')),
    worker            TEXT,
    lease_deadline_ms INTEGER,
    attempts          INTEGER NOT NULL DEFAULT 0,
    last_error        TEXT,
    started_at_ms     INTEGER,
    finished_at_ms    INTEGER,
    seconds           REAL,
    results_checksum  TEXT
);
CREATE INDEX jobs_by_state ON jobs (state, ordinal);

CREATE TABLE runs (
    job_id               TEXT NOT NULL REFERENCES jobs (job_id),
    run_index            INTEGER NOT NULL,
    train_world          TEXT NOT NULL,
    train_layout         TEXT NOT NULL,
    train_dynamics       TEXT NOT NULL,
    train_sigma          REAL NOT NULL,
    agent                TEXT NOT NULL,
    seed                 INTEGER NOT NULL,
    run_identity         TEXT NOT NULL,
    train_block_means    BLOB NOT NULL,
    train_returns        BLOB,
    train_truncated      INTEGER NOT NULL,
    visited_states_len   INTEGER NOT NULL,
    visited_states_count INTEGER NOT NULL,
    visited_states       BLOB NOT NULL,
    taken_rows_len       INTEGER NOT NULL,
    taken_rows_count     INTEGER NOT NULL,
    taken_rows           BLOB NOT NULL,
    steps                INTEGER NOT NULL,
    fidelity             TEXT NOT NULL,
    PRIMARY KEY (job_id, run_index)
);

CREATE TABLE run_targets (
    job_id          TEXT NOT NULL,
    run_index       INTEGER NOT NULL,
    target_index    INTEGER NOT NULL,
    target          TEXT NOT NULL,
    target_layout   TEXT NOT NULL,
    target_dynamics TEXT NOT NULL,
    target_sigma    REAL NOT NULL,
    blocks          INTEGER NOT NULL,
    curve           BLOB NOT NULL,
    truncated       INTEGER NOT NULL,
    PRIMARY KEY (job_id, run_index, target_index),
    FOREIGN KEY (job_id, run_index) REFERENCES runs (job_id, run_index)
);

CREATE VIEW curves AS
SELECT r.job_id       AS job_id,
       r.run_index    AS run_index,
       r.train_world  AS train_world,
       r.agent        AS agent,
       r.seed         AS seed,
       t.target       AS target,
       t.blocks       AS blocks,
       t.curve        AS curve,
       t.truncated    AS truncated
FROM jobs j
JOIN runs r ON r.job_id = j.job_id
JOIN run_targets t ON t.job_id = r.job_id AND t.run_index = r.run_index
ORDER BY j.ordinal, r.run_index, t.target_index;
"#;

/// The columns of `runs` and `run_targets` that the digest (and each job's results checksum)
/// hashes, in this order: every column of both tables (a test checks that none is missing),
/// none of them about timing, but `runs.fidelity` (schema version 4), which only the
/// checksums hash ([`checksum_run_columns`]). The checksums live in `jobs`, not in these
/// tables, so that this rule stays simple: every column of a result table is a result.
pub const RUN_COLUMNS: &[&str] = &[
    "job_id",
    "run_index",
    "train_world",
    "train_layout",
    "train_dynamics",
    "train_sigma",
    "agent",
    "seed",
    "run_identity",
    "train_block_means",
    "train_returns",
    "train_truncated",
    "visited_states_len",
    "visited_states_count",
    "visited_states",
    "taken_rows_len",
    "taken_rows_count",
    "taken_rows",
    "steps",
];

/// The columns of `runs` the digest hashes in a store of schema version `version`:
/// [`RUN_COLUMNS`], less the block means before version 3.
pub fn run_columns(version: u32) -> Vec<&'static str> {
    RUN_COLUMNS
        .iter()
        .copied()
        .filter(|&c| version >= 3 || c != "train_block_means")
        .collect()
}

/// The columns of `runs` a job's results checksum hashes in a store of schema `version`: the
/// digest's ([`run_columns`]) and, from version 4 on, the run's variant set `fidelity`.
///
/// The digest leaves `fidelity` out: it is the job spec's variant set of the run, written down
/// for readers (and under the checksum against damage), and already in the results through
/// `run_identity` wherever it acts. So the same results have the same digest in a store of
/// version 3 and of version 4.
pub fn checksum_run_columns(version: u32) -> Vec<&'static str> {
    let mut columns = run_columns(version);
    if version >= 4 {
        columns.push("fidelity");
    }
    columns
}

/// The blob columns stored zlib-compressed from schema version 3 on (`jobs.spec` too).
pub const COMPRESSED_COLUMNS: &[&str] = &[
    "train_block_means",
    "train_returns",
    "visited_states",
    "taken_rows",
    "curve",
];

pub const TARGET_COLUMNS: &[&str] = &[
    "job_id",
    "run_index",
    "target_index",
    "target",
    "target_layout",
    "target_dynamics",
    "target_sigma",
    "blocks",
    "curve",
    "truncated",
];

const MAGIC: &[u8; 16] = b"SQLite format 3\0";

fn be32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

/// Reads the file's 100-byte SQLite header with plain file I/O (SQLite never sees a file
/// that fails here) and checks: SQLite magic, indoor's application id, a schema version this
/// indoor reads (returned), and, when no write-ahead log is beside it, that the file is as
/// long as its header says (a truncated copy is caught here).
pub fn check_header(path: &Path) -> Result<u32, StoreError> {
    let io = |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    };
    let not_ours = |reason: String| StoreError::NotOurs {
        path: path.to_path_buf(),
        reason,
    };
    let corrupt = |reason: String| StoreError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let mut file = match File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(StoreError::Missing {
                path: path.to_path_buf(),
            });
        }
        Err(e) => return Err(io(e)),
    };
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(not_ours("not a regular file".into()));
    }
    let len = meta.len();
    let mut header = Vec::with_capacity(100);
    (&mut file).take(100).read_to_end(&mut header).map_err(io)?;
    if len == 0 {
        return Err(not_ours("the file is empty".into()));
    }
    if !header.starts_with(MAGIC) {
        if MAGIC.starts_with(&header) {
            return Err(corrupt(format!("truncated to {len} bytes")));
        }
        return Err(not_ours("not an SQLite database".into()));
    }
    if header.len() < 100 {
        return Err(corrupt(format!(
            "truncated to {len} bytes (an SQLite header alone is 100)"
        )));
    }
    let app = be32(&header, 68) as i32;
    if app != APPLICATION_ID {
        return Err(not_ours(if app == 0 {
            "an SQLite database without indoor's application id (another program's database)".into()
        } else {
            format!(
                "an SQLite database of another application (application_id {app:#010x}; indoor stores have {APPLICATION_ID:#010x})"
            )
        }));
    }
    let version = be32(&header, 60);
    if !(OLDEST_READABLE_VERSION..=SCHEMA_VERSION).contains(&version) {
        return Err(StoreError::SchemaVersion {
            path: path.to_path_buf(),
            found: version,
            expected: SCHEMA_VERSION,
        });
    }
    let page_size = match u16::from_be_bytes([header[16], header[17]]) {
        1 => 65536u64,
        n => n as u64,
    };
    if !(512..=65536).contains(&page_size) || !page_size.is_power_of_two() {
        return Err(corrupt(format!(
            "invalid page size {page_size} in the header"
        )));
    }
    let pages = be32(&header, 28) as u64;
    let size_valid = be32(&header, 24) == be32(&header, 92) && pages > 0;
    let mut wal = path.as_os_str().to_owned();
    wal.push("-wal");
    let wal_len = std::fs::metadata(&wal).map(|m| m.len()).unwrap_or(0);
    if size_valid && wal_len == 0 && len < pages * page_size {
        return Err(corrupt(format!(
            "truncated: the file has {len} bytes, its header says {} pages of {page_size}",
            pages
        )));
    }
    Ok(version)
}
