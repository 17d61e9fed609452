//! Making, opening and checking a store. A new store is built under a temporary name and
//! linked into place only when complete; an existing file is inspected read-only before any
//! write; one writer at a time holds the lock.

use super::*;

impl Store {
    /// Opens the store at `path` for writing, making it if there is no file. An existing
    /// store of the same sweep (same fingerprint) is resumed; a different sweep is refused
    /// with the keys that differ. A file that is not a store of this schema version, or is
    /// damaged, is refused and left as it was. Only one writer at a time: a second gets
    /// `Locked`. A store whose results do not match their checksums is refused (`Damaged`,
    /// naming the jobs) and left as it was: see [`Store::create_or_open_with`] for the repair.
    pub fn create_or_open(path: impl AsRef<Path>, init: &SweepInit) -> Result<(Store, Opened)> {
        Store::create_or_open_with(path, init, ResumeOptions::default())
    }

    /// [`Store::create_or_open`], with `resume.rerun_damaged` letting a store with damaged
    /// results open (the caller then calls [`Store::rerun_damaged`]).
    pub fn create_or_open_with(
        path: impl AsRef<Path>,
        init: &SweepInit,
        resume: ResumeOptions,
    ) -> Result<(Store, Opened)> {
        let path = path.as_ref().to_path_buf();
        remove_dead_leftovers(&path);
        let created = match fs::symlink_metadata(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => create(&path, init)?,
            Err(e) => return Err(StoreError::Io { path, source: e }),
            Ok(_) => false,
        };
        // The lock first: a second coordinator must not even read the file through another
        // name (a hard link has its own `-wal`, which would hide the first one's changes).
        let lock = lock(&path)?;
        let info = {
            // A full page check before resuming (about 1 s per GB): damage is found now, by
            // a read-only connection, not by the writer halfway through the sweep.
            let (conn, version, _) = inspect(&path, false)?;
            if version != SCHEMA_VERSION {
                return Err(StoreError::OldSchema {
                    path,
                    found: version,
                    expected: SCHEMA_VERSION,
                });
            }
            if !created {
                quick_check(&conn, &path, None)?;
            }
            let found = read_shard(&conn, &path)?;
            if !created {
                // Damage SQLite cannot see, before anything is written (no session row).
                let damaged = results::verify(&conn, &path, version)?.damaged;
                if !damaged.is_empty() && !resume.rerun_damaged {
                    return Err(StoreError::Damaged {
                        path,
                        jobs: damaged.into_iter().map(|d| d.job_id).collect(),
                        shard: found.map(|f| f.shard),
                    });
                }
            }
            if found != init.shard {
                // Compare what identifies the shard, not the job counts: those follow from
                // the fingerprint, checked next.
                let same_shard = match (&found, &init.shard) {
                    (Some(a), Some(b)) => a.shard == b.shard,
                    _ => false,
                };
                if !same_shard {
                    return Err(StoreError::ShardMismatch {
                        path,
                        found: format!("it holds {}", ShardInfo::describe(found.as_ref())),
                        wanted: format!("this run is {}", ShardInfo::describe(init.shard.as_ref())),
                    });
                }
            }
            read_sweep(&conn, &path)?
        };
        if info.fingerprint != init.fingerprint {
            let differing = differing_keys(&info.flat, &init.flat);
            if differing.is_empty() {
                // The same keys and values, another fingerprint: what identifies the
                // results changed in the binary (a store of an older format or engine).
                return Err(StoreError::ConfigChanged {
                    differing_keys: vec!["fingerprint".into()],
                    changes: vec![format!(
                        "fingerprint: {} → {}",
                        info.fingerprint, init.fingerprint
                    )],
                });
            }
            return Err(StoreError::ConfigChanged {
                changes: describe_changes(&info.flat, &init.flat, &differing),
                differing_keys: differing,
            });
        }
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
            access: Access::Write,
            version: SCHEMA_VERSION,
            train_returns: init.train_returns,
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
    /// coordinator writes it, and on a read-only medium (see [`Access::Immutable`]). Stores
    /// of schema versions 1 and 2 are read as before (version 1 has no checksums to verify).
    pub fn open_read_only(path: impl AsRef<Path>) -> Result<Store> {
        let path = path.as_ref().to_path_buf();
        let (conn, version, access) = inspect(&path, true)?;
        conn.pragma_update(None, "query_only", true).at(&path)?;
        Ok(Store {
            conn,
            path,
            access,
            version,
            train_returns: TrainReturns::default(),
            _lock: None,
        })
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

    /// A full `PRAGMA quick_check` of the file (reads every page, about 1 s per GB).
    /// `create_or_open` does it before resuming; `open_read_only` checks only the header
    /// and the small tables.
    pub fn check_integrity(&self) -> Result<()> {
        quick_check(&self.conn, &self.path, None)
    }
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
    let tmp = dir.join(crate::leftovers::temp_name(&name, "creating"));
    claim_temp(&tmp, &dir)?;
    let cleanup = |tmp: &Path| {
        for suffix in ["", "-wal", "-shm", "-journal"] {
            let _ = fs::remove_file(sibling(tmp, suffix));
        }
    };
    let built = build(&tmp, init, SCHEMA_VERSION);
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

/// Makes the (empty) file `tmp` in `dir` that a new store is built in, so that a folder that
/// cannot be written is said to be one, once, before SQLite tries (which says only "unable
/// to open database file").
pub(super) fn claim_temp(tmp: &Path, dir: &Path) -> Result<()> {
    use std::io::ErrorKind;
    match File::create_new(tmp) {
        Ok(_) => Ok(()),
        Err(e)
            if matches!(
                e.kind(),
                ErrorKind::PermissionDenied | ErrorKind::ReadOnlyFilesystem
            ) =>
        {
            Err(StoreError::FolderNotWritable {
                dir: dir.to_path_buf(),
                source: e,
            })
        }
        Err(e) => Err(StoreError::Io {
            path: tmp.to_path_buf(),
            source: e,
        }),
    }
}

/// Makes the store at `tmp` with the tables of schema `version`: [`SCHEMA_VERSION`], or an
/// older one (3 or 2) for `indoor merge` of shards made by an older indoor.
pub(super) fn build(tmp: &Path, init: &SweepInit, version: u32) -> Result<()> {
    let mut conn = Connection::open_with_flags(
        tmp,
        OpenFlags::SQLITE_OPEN_READ_WRITE
            | OpenFlags::SQLITE_OPEN_CREATE
            | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .at(tmp)?;
    conn.pragma_update(None, "application_id", APPLICATION_ID)
        .at(tmp)?;
    conn.pragma_update(None, "user_version", version).at(tmp)?;
    let _: String = conn
        .pragma_update_and_check(None, "journal_mode", "WAL", |r| r.get(0))
        .at(tmp)?;
    conn.pragma_update(None, "synchronous", "FULL").at(tmp)?;
    let tx = conn.transaction().at(tmp)?;
    tx.execute_batch(&schema::schema_sql(version)).at(tmp)?;
    for (k, v) in [
        ("format", "indoor sweep store".to_string()),
        ("schema_version", version.to_string()),
        (
            "created_by",
            format!("indoor {}", env!("CARGO_PKG_VERSION")),
        ),
        ("docs", "docs/store.md".to_string()),
    ]
    .into_iter()
    .chain(init.shard.iter().flat_map(|s| {
        [
            ("shard", s.shard.to_string()),
            ("shard_jobs", s.shard_jobs.to_string()),
            ("plan_jobs", s.plan_jobs.to_string()),
        ]
    }))
    .chain(init.sweep_json.iter().map(|j| ("sweep", j.clone())))
    {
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
    close_and_sync(conn, tmp)
}

/// Closes the connection of a store being made at `tmp` and syncs the file to disk, before
/// it is linked into place.
pub(super) fn close_and_sync(conn: Connection, tmp: &Path) -> Result<()> {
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
/// Returns that connection, the file's schema version and how it was opened. With
/// `allow_immutable`, a store on a read-only medium (SQLite cannot make its `-shm` file
/// there) is opened `immutable=1`, which is exact only when no write-ahead log holds changes:
/// with one, the store is refused (`UnreadableWal`) rather than read without them.
pub(super) fn inspect(path: &Path, allow_immutable: bool) -> Result<(Connection, u32, Access)> {
    let version = schema::check_header(path)?;
    let open = |uri_query: Option<&str>| -> Result<Connection> {
        let conn = match uri_query {
            None => Connection::open_with_flags(
                path,
                OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
            ),
            Some(q) => Connection::open_with_flags(
                uri(path, q),
                OpenFlags::SQLITE_OPEN_READ_ONLY
                    | OpenFlags::SQLITE_OPEN_URI
                    | OpenFlags::SQLITE_OPEN_NO_MUTEX,
            ),
        }
        .at(path)?;
        conn.busy_timeout(BUSY_TIMEOUT).at(path)?;
        Ok(conn)
    };
    let app_id = |conn: &Connection| -> rusqlite::Result<i32> {
        conn.pragma_query_value(None, "application_id", |r| r.get(0))
    };
    let mut conn = open(None)?;
    let mut access = Access::Read;
    // The first read opens the write-ahead log's index (`-shm`), which SQLite must be able
    // to create or open for writing; on a read-only medium it cannot, and says
    // SQLITE_CANTOPEN ("unable to open database file").
    let app = match app_id(&conn) {
        Err(e) if allow_immutable && e.sqlite_error_code() == Some(ErrorCode::CannotOpen) => {
            let wal = sibling(path, "-wal");
            if fs::metadata(&wal).is_ok_and(|m| m.len() > 0) {
                return Err(StoreError::UnreadableWal {
                    path: path.to_path_buf(),
                    wal,
                });
            }
            drop(conn);
            conn = open(Some("mode=ro&immutable=1"))?;
            access = Access::Immutable;
            app_id(&conn).at(path)?
        }
        other => other.at(path)?,
    };
    if app != APPLICATION_ID {
        return Err(StoreError::NotOurs {
            path: path.to_path_buf(),
            reason: format!("application_id {app:#010x}"),
        });
    }
    let found: u32 = conn
        .pragma_query_value(None, "user_version", |r| r.get(0))
        .at(path)?;
    if found != version {
        // The header was read a moment ago by plain I/O; a file replaced in between is
        // not the one checked.
        return Err(StoreError::Corrupt {
            path: path.to_path_buf(),
            reason: format!("schema version {version} in the header, {found} through SQLite"),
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
    Ok((conn, version, access))
}

pub(super) fn quick_check(conn: &Connection, path: &Path, table: Option<&str>) -> Result<()> {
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

pub(super) fn read_sweep(conn: &Connection, path: &Path) -> Result<SweepInfo> {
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

/// The writer's lock: an exclusive advisory `flock` on the store's file itself, held while
/// the store is open for writing and let go by the kernel if the process dies. A lock on the
/// file (its inode), not on a name beside it, so that a second coordinator reaching the same
/// file by a hard link or a symlink meets it too. On Linux `flock` and SQLite's POSIX
/// (`fcntl`) locks are independent, so this one neither blocks readers nor is released
/// when SQLite closes a descriptor of the file. The file is opened read-only: locking
/// writes nothing, not even to a file that turns out not to be ours.
pub(super) fn lock(path: &Path) -> Result<File> {
    let file = File::open(path).map_err(|source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => Err(StoreError::Locked {
            path: path.to_path_buf(),
        }),
        Err(std::fs::TryLockError::Error(source)) => Err(StoreError::Io {
            path: path.to_path_buf(),
            source,
        }),
    }
}

/// Removes what a killed maker of the store at `path` left beside it (`.NAME.creating-PID-...`
/// of a new store, `.NAME.merging-PID-...` of a merge, with their side files), if the maker is
/// provably dead ([`crate::leftovers::remove_dead`]).
pub(super) fn remove_dead_leftovers(path: &Path) -> Vec<PathBuf> {
    crate::leftovers::remove_dead(path, &["creating", "merging"])
}

/// The `meta` rows of a shard store, or None for a whole sweep's store.
pub(super) fn read_shard(conn: &Connection, path: &Path) -> Result<Option<ShardInfo>> {
    let get = |key: &str| -> Result<Option<String>> {
        conn.query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
            .optional()
            .at(path)
    };
    let Some(shard) = get("shard")? else {
        return Ok(None);
    };
    let corrupt = |reason: String| StoreError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let shard: Shard = shard
        .parse()
        .map_err(|e: indoor_core::plan::ShardError| corrupt(format!("meta: {e}")))?;
    let count = |key: &str| -> Result<u64> {
        get(key)?
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| corrupt(format!("meta: shard {shard} without a number {key}")))
    };
    Ok(Some(ShardInfo {
        shard,
        shard_jobs: count("shard_jobs")?,
        plan_jobs: count("plan_jobs")?,
    }))
}
