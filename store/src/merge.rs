//! Merging the stores of a sweep's shards (`indoor run --shard I/N`, one a Slurm array task)
//! into one store that `status`, `digest` and `report` read like a single-machine store.
//!
//! Rules: every shard of one sweep (same fingerprint, same N), each exactly once, each whole
//! (all its planned jobs in it) and undamaged (a full integrity check), and finished (no
//! pending or leased job) unless the caller allows otherwise, its results matching their
//! checksums. The rows of `jobs`, `runs` and `run_targets` are copied as they are: the digest
//! hashes those values, so the merged store has the digest of the same sweep run on one
//! machine; shards numbered their jobs as the whole plan does, so the merged jobs keep plan
//! order. The checksums are carried over (they were just verified); a shard of schema version
//! 1 has none, and its done jobs' checksums are computed from the copied rows. The shards' sessions are copied too,
//! and `meta.merged_from` records every shard (store, sweep id, hosts, sessions).
//!
//! Every shard's rows are checked against what its sweep implies before they are copied
//! (`Store::check_values`: a crafted or damaged value is named with its shard and job), and the
//! merged store is verified (checksums, values, digest) before it is put in place: a refused
//! merge leaves no OUT.
//!
//! Crash safety as for a new store: the merged store is built under a temporary name beside
//! OUT and renamed into place when complete. OUT may only be replaced if it is itself a merged
//! store of the same sweep (a merge run again) that no coordinator resumed: a merge takes the
//! writer's lock on it first (refusing while a coordinator writes it), refuses one that a
//! coordinator resumed since (its results beyond the shards' would be lost), and never unlinks
//! its journal: SQLite checkpoints it into OUT and removes it, or, while a reader has OUT open,
//! the merge is refused. Anything else at OUT is refused untouched.

use super::*;

/// How to merge.
#[derive(Debug, Clone, Copy, Default)]
pub struct MergeOptions {
    /// Merge shards that still have pending or leased jobs (a partial result).
    pub allow_unfinished: bool,
}

/// What a merge made.
#[derive(Debug, Clone)]
pub struct MergeSummary {
    pub shards: u32,
    pub counts: JobCounts,
    pub digest: String,
    /// OUT held an earlier merge of the same sweep, now replaced.
    pub replaced: bool,
    /// The builds that wrote the shards (indoor version and git commit of every session),
    /// when there is more than one: the merge goes on, and the caller warns.
    pub mixed_builds: Vec<String>,
}

struct ShardStore {
    path: PathBuf,
    version: u32,
    info: SweepInfo,
    shard: ShardInfo,
    counts: JobCounts,
    comparisons: Vec<ComparisonRow>,
    sessions: Vec<(String, String, i64, i64)>,
    /// The builds of its sessions ([`builds`]).
    builds: Vec<String>,
}

/// Merges `shards` into a new store at `out`. `sweep_id` names the merged store's sweep
/// from its fingerprint (the caller's rule, as for any store).
pub fn merge_shards(
    out: &Path,
    shards: &[PathBuf],
    options: &MergeOptions,
    sweep_id: &dyn Fn(&str) -> String,
) -> Result<MergeSummary> {
    let refuse = |path: &Path, reason: String| StoreError::Merge {
        path: path.to_path_buf(),
        reason,
    };
    if shards.is_empty() {
        return Err(refuse(out, "no shard stores given".into()));
    }
    let mut stores: Vec<ShardStore> = Vec::new();
    for path in shards {
        let store = Store::open_read_only(path)?;
        // Every page, not only the small tables, and every result against its checksum: a
        // damaged shard must not be merged.
        store.check_integrity()?;
        store.ensure_undamaged()?;
        // Values its checksums cannot vouch for (a crafted store), named with the shard's
        // path and the job before anything is copied.
        store.check_values()?;
        let info = store.sweep_info()?;
        let Some(shard) = store.shard_info()? else {
            return Err(refuse(
                path,
                "not a shard store (it holds a whole sweep); merge takes the stores that `indoor run --shard I/N` wrote".into(),
            ));
        };
        let counts = store.counts()?;
        if counts.total() != shard.shard_jobs {
            return Err(refuse(
                path,
                format!(
                    "shard {} holds {} jobs, but {} are planned for it; run its `indoor run --shard {}` again to add them",
                    shard.shard,
                    counts.total(),
                    shard.shard_jobs,
                    shard.shard
                ),
            ));
        }
        stores.push(ShardStore {
            builds: builds(&store)?,
            comparisons: read_comparisons(&store)?,
            sessions: store.sessions()?,
            version: store.schema_version(),
            path: path.clone(),
            info,
            shard,
            counts,
        });
    }
    let first = &stores[0];
    for s in &stores[1..] {
        if s.info.fingerprint != first.info.fingerprint {
            return Err(refuse(
                &s.path,
                format!(
                    "a shard of another sweep (fingerprint {}; {} holds {})",
                    s.info.fingerprint,
                    first.path.display(),
                    first.info.fingerprint
                ),
            ));
        }
        if s.shard.shard.count != first.shard.shard.count
            || s.shard.plan_jobs != first.shard.plan_jobs
        {
            return Err(refuse(
                &s.path,
                format!(
                    "shard {} of a {}-shard split ({} jobs), but {} is shard {} ({} jobs)",
                    s.shard.shard,
                    s.shard.shard.count,
                    s.shard.plan_jobs,
                    first.path.display(),
                    first.shard.shard,
                    first.shard.plan_jobs
                ),
            ));
        }
    }
    // Rows are copied as they are, so the merged store has the shards' layout: version 4
    // from shards of version 4, 3 from 3, and version 2 (checksums added) from shards of
    // versions 1 and 2.
    let merged_version = |v: u32| v.max(2);
    let version = merged_version(first.version);
    for s in &stores[1..] {
        if merged_version(s.version) != version {
            return Err(refuse(
                &s.path,
                format!(
                    "a shard of schema version {}, but {} has version {}: merge the shards of one indoor",
                    s.version,
                    first.path.display(),
                    first.version
                ),
            ));
        }
    }
    let count = first.shard.shard.count;
    let mut by_index: BTreeMap<u32, &ShardStore> = BTreeMap::new();
    for s in &stores {
        if let Some(other) = by_index.insert(s.shard.shard.index, s) {
            return Err(refuse(
                out,
                format!(
                    "shard {} given twice: {} and {}",
                    s.shard.shard,
                    other.path.display(),
                    s.path.display()
                ),
            ));
        }
    }
    let missing: Vec<String> = (0..count)
        .filter(|i| !by_index.contains_key(i))
        .map(|i| format!("{i}/{count}"))
        .collect();
    if !missing.is_empty() {
        return Err(refuse(
            out,
            format!(
                "missing shard{} {} (given: {})",
                if missing.len() > 1 { "s" } else { "" },
                missing.join(", "),
                stores
                    .iter()
                    .map(|s| format!("{} from {}", s.shard.shard, s.path.display()))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    let planned: u64 = stores.iter().map(|s| s.shard.shard_jobs).sum();
    if planned != first.shard.plan_jobs {
        return Err(refuse(
            out,
            format!(
                "the shards plan {planned} jobs together, the sweep has {}",
                first.shard.plan_jobs
            ),
        ));
    }
    if !options.allow_unfinished {
        for s in by_index.values() {
            let left = s.counts.pending + s.counts.leased;
            if left > 0 {
                return Err(refuse(
                    &s.path,
                    format!(
                        "shard {} is unfinished ({} pending, {} leased of {} jobs); resume it with `indoor run CONFIG --shard {}`, or merge anyway with --allow-unfinished",
                        s.shard.shard,
                        s.counts.pending,
                        s.counts.leased,
                        s.counts.total(),
                        s.shard.shard
                    ),
                ));
            }
        }
    }
    // Held until the merged store is in place: no coordinator opens OUT meanwhile.
    let out_lock = check_out(out, &first.info.fingerprint)?;
    let replaced = out_lock.is_some();
    open::remove_dead_leftovers(out);
    let mut mixed_builds: Vec<String> = stores.iter().flat_map(|s| s.builds.clone()).collect();
    mixed_builds.sort();
    mixed_builds.dedup();
    if mixed_builds.len() < 2 {
        mixed_builds.clear();
    }
    // The resolved sweep, from the first shard that recorded it (shards of older stores
    // did not: the merged store then falls back to its config as they do).
    let mut sweep_json = None;
    for s in by_index.values() {
        if let Some(j) = Store::open_read_only(&s.path)?.meta("sweep")? {
            sweep_json = Some(j);
            break;
        }
    }

    let init = SweepInit {
        sweep_id: sweep_id(&first.info.fingerprint),
        config_path: first.info.config_path.clone(),
        config_text: first.info.config_text.clone(),
        overrides: first.info.overrides.clone(),
        fingerprint: first.info.fingerprint.clone(),
        flat: first.info.flat.clone(),
        comparisons: first.comparisons.clone(),
        git_commit: first.info.git_commit.clone(),
        versions: first.info.versions.clone(),
        host: host_name(),
        shard: None,
        sweep_json,
        // A merge writes no results of its own: the shards' rows are copied as they are.
        train_returns: TrainReturns::default(),
    };
    let io = |path: &Path, source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match out.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&dir).map_err(|e| io(&dir, e))?;
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "store".into());
    let tmp = dir.join(crate::leftovers::temp_name(&name, "merging"));
    open::claim_temp(&tmp, &dir)?;
    let remove = |p: &Path| {
        for suffix in ["", "-wal", "-shm", "-journal"] {
            let _ = fs::remove_file(sibling(p, suffix));
        }
    };
    let ordered: Vec<&ShardStore> = by_index.values().copied().collect();
    let made = open::build(&tmp, &init, version)
        .and_then(|()| fill(&tmp, &ordered, version))
        .and_then(|()| verify_merged(&tmp, out))
        .and_then(|(counts, digest)| {
            if replaced {
                retire_journal(out)?;
            }
            Ok((counts, digest))
        });
    let (counts, digest) = match made {
        Ok(m) => m,
        Err(e) => {
            remove(&tmp);
            return Err(e);
        }
    };
    if let Err(e) = fs::rename(&tmp, out) {
        remove(&tmp);
        return Err(io(out, e));
    }
    drop(out_lock);
    if let Ok(d) = File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(MergeSummary {
        shards: count,
        counts,
        digest,
        replaced,
        mixed_builds,
    })
}

/// The merged store at `tmp`, checked as every reader checks it (checksums, values, digest)
/// before it is put in place at `out`: its counts and digest.
fn verify_merged(tmp: &Path, out: &Path) -> Result<(JobCounts, String)> {
    let check = || -> Result<(JobCounts, String)> {
        let merged = Store::open_read_only(tmp)?;
        Ok((merged.counts()?, merged.digest()?))
    };
    check().map_err(|e| StoreError::Merge {
        path: out.to_path_buf(),
        reason: format!("the merged store failed its check ({e}); nothing was put in place"),
    })
}

/// Has SQLite fold OUT's write-ahead log into OUT and remove it with its index (`-shm`), as
/// the last connection to close does, before OUT is replaced (the caller holds the writer's
/// lock): a log left beside the new file would be read with it. While another process has
/// OUT open (a reader), the log stays, and the merge is refused rather than unlink it.
fn retire_journal(out: &Path) -> Result<()> {
    let conn = Connection::open_with_flags(
        out,
        OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .at(out)?;
    conn.busy_timeout(BUSY_TIMEOUT).at(out)?;
    conn.query_row("PRAGMA wal_checkpoint(TRUNCATE)", [], |_| Ok(()))
        .at(out)?;
    conn.close().map_err(|(_, e)| sql_error(out, e))?;
    let open: Vec<String> = ["-wal", "-shm"]
        .iter()
        .map(|suffix| sibling(out, suffix))
        .filter(|p| p.exists())
        .map(|p| p.display().to_string())
        .collect();
    if !open.is_empty() {
        return Err(StoreError::Merge {
            path: out.to_path_buf(),
            reason: format!(
                "another process has the store open (a reader such as `indoor status` or a report: {} in use); merge again once it is closed; the file was left untouched",
                open.join(", ")
            ),
        });
    }
    Ok(())
}

/// The builds that wrote a store: indoor's version and the git commit of every session.
fn builds(store: &Store) -> Result<Vec<String>> {
    let mut stmt = store
        .conn
        .prepare("SELECT DISTINCT git_commit, versions FROM sessions")
        .at(&store.path)?;
    let rows = stmt
        .query_map([], |r| {
            Ok((r.get::<_, Option<String>>(0)?, r.get::<_, String>(1)?))
        })
        .at(&store.path)?;
    let mut out = Vec::new();
    for row in rows {
        let (commit, versions) = row.at(&store.path)?;
        let versions: BTreeMap<String, String> =
            serde_json::from_str(&versions).unwrap_or_default();
        out.push(format!(
            "indoor {} (git {})",
            versions.get("indoor").map_or("unknown", String::as_str),
            commit
                .as_deref()
                .filter(|c| !c.is_empty())
                .unwrap_or("unknown")
        ));
    }
    out.sort();
    out.dedup();
    Ok(out)
}

/// Whether OUT holds an earlier merge of the same sweep that may be replaced (then the
/// writer's lock on it, held by the caller until it is replaced); None if there is no file; an
/// error for anything else: another file, a store a coordinator is writing (the lock is held)
/// or resumed since the merge.
fn check_out(out: &Path, fingerprint: &str) -> Result<Option<File>> {
    match fs::symlink_metadata(out) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => {
            return Err(StoreError::Io {
                path: out.to_path_buf(),
                source: e,
            });
        }
        Ok(_) => {}
    }
    let refuse = |reason: String| StoreError::Merge {
        path: out.to_path_buf(),
        reason: format!("{reason}; the file was left untouched"),
    };
    // The lock first, as a coordinator takes it: none may open OUT while it is replaced.
    let lock = match open::lock(out) {
        Err(StoreError::Locked { .. }) => {
            return Err(refuse(
                "another coordinator is writing this store (it resumed the merged sweep): wait until it ends, then merge into a new output".into(),
            ));
        }
        other => other?,
    };
    let existing = Store::open_read_only(out)
        .map_err(|e| refuse(format!("the output exists and is not a merged store ({e})")))?;
    let Some(merged_from) = existing.meta("merged_from")? else {
        return Err(refuse(
            "the output exists and is not a merged store (name a new output)".into(),
        ));
    };
    if existing.sweep_info()?.fingerprint != fingerprint {
        return Err(refuse(
            "the output exists and holds the merge of another sweep".into(),
        ));
    }
    // The merge copied the shards' sessions; a coordinator that resumed OUT added its own.
    let merged_sessions: usize = serde_json::from_str::<Vec<serde_json::Value>>(&merged_from)
        .unwrap_or_default()
        .iter()
        .map(|s| s["sessions"].as_array().map_or(0, Vec::len))
        .sum();
    let sessions = existing.sessions()?.len();
    if sessions > merged_sessions {
        return Err(refuse(format!(
            "the output is a merged store that `indoor run` resumed since ({} session(s) after the merge): it may hold results no shard has, which a merge would drop; merge into a new output",
            sessions - merged_sessions
        )));
    }
    Ok(Some(lock))
}

fn read_comparisons(store: &Store) -> Result<Vec<ComparisonRow>> {
    let mut stmt = store
        .conn
        .prepare("SELECT name, kind, target, l_train, g_train FROM comparisons ORDER BY ordinal")
        .at(&store.path)?;
    let rows = stmt
        .query_map([], |r| {
            Ok(ComparisonRow {
                name: r.get(0)?,
                kind: r.get(1)?,
                target: r.get(2)?,
                l_train: r.get(3)?,
                g_train: r.get(4)?,
            })
        })
        .at(&store.path)?;
    rows.collect::<rusqlite::Result<_>>().at(&store.path)
}

/// The columns of a table of a database (`main`, `shard`), in schema order.
pub(crate) fn columns(
    conn: &Connection,
    path: &Path,
    schema: &str,
    table: &str,
) -> Result<Vec<String>> {
    let mut stmt = conn
        .prepare(&format!(
            "SELECT name FROM pragma_table_info('{table}', '{schema}')"
        ))
        .at(path)?;
    let rows = stmt.query_map([], |r| r.get(0)).at(path)?;
    rows.collect::<rusqlite::Result<_>>().at(path)
}

/// Copies every shard's jobs, runs, targets and sessions into the new store at `tmp`, one
/// shard (attached read-only) and one transaction at a time, then records the provenance.
fn fill(tmp: &Path, shards: &[&ShardStore], version: u32) -> Result<()> {
    let mut conn = Connection::open_with_flags(
        tmp,
        OpenFlags::SQLITE_OPEN_READ_WRITE
            | OpenFlags::SQLITE_OPEN_URI
            | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .at(tmp)?;
    conn.busy_timeout(BUSY_TIMEOUT).at(tmp)?;
    conn.pragma_update(None, "synchronous", "FULL").at(tmp)?;
    let mut provenance = Vec::new();
    for s in shards {
        conn.execute("ATTACH DATABASE ?1 AS shard", [uri(&s.path, "mode=ro")])
            .map_err(|e| sql_error(&s.path, e))?;
        let tx = conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .at(tmp)?;
        let twice: Option<String> = tx
            .query_row(
                "SELECT job_id FROM shard.jobs WHERE job_id IN (SELECT job_id FROM main.jobs) LIMIT 1",
                [],
                |r| r.get(0),
            )
            .optional()
            .at(&s.path)?;
        if let Some(job) = twice {
            return Err(StoreError::Merge {
                path: s.path.clone(),
                reason: format!("job {job} is in two of the shards given"),
            });
        }
        for table in ["jobs", "runs", "run_targets"] {
            // The columns both have: a version 1 shard's `jobs` lacks `results_checksum`.
            let theirs = columns(&tx, &s.path, "shard", table)?;
            let cols = columns(&tx, tmp, "main", table)?
                .into_iter()
                .filter(|c| theirs.contains(c))
                .collect::<Vec<_>>()
                .join(", ");
            tx.execute(
                &format!("INSERT INTO main.{table} ({cols}) SELECT {cols} FROM shard.{table}"),
                [],
            )
            .map_err(|e| StoreError::Merge {
                path: s.path.clone(),
                reason: format!("copying its table {table}: {e}"),
            })?;
        }
        let unsummed: Vec<String> = {
            let mut stmt = tx
                .prepare(
                    "SELECT job_id FROM main.jobs WHERE state = 'done' AND results_checksum IS NULL",
                )
                .at(tmp)?;
            stmt.query_map([], |r| r.get(0))
                .at(tmp)?
                .collect::<rusqlite::Result<_>>()
                .at(tmp)?
        };
        for job_id in unsummed {
            let checksum = results::job_checksum(&tx, tmp, version, &job_id)?;
            tx.execute(
                "UPDATE main.jobs SET results_checksum = ?2 WHERE job_id = ?1",
                params![job_id, checksum],
            )
            .at(tmp)?;
        }
        tx.execute(
            "INSERT INTO main.sessions (opened, started_at_ms, host, pid, git_commit, versions)
             SELECT opened, started_at_ms, host, pid, git_commit, versions
             FROM shard.sessions ORDER BY session",
            [],
        )
        .at(&s.path)?;
        tx.commit().at(tmp)?;
        conn.execute("DETACH DATABASE shard", []).at(tmp)?;
        provenance.push(serde_json::json!({
            "shard": s.shard.shard.to_string(),
            "store": s.path.display().to_string(),
            "sweep_id": s.info.sweep_id,
            "jobs": s.counts.total(),
            "done": s.counts.done,
            "failed": s.counts.failed,
            "started_at_ms": s.info.started_at_ms,
            "finished_at_ms": s.info.finished_at_ms,
            "sessions": s.sessions.iter().map(|(opened, host, pid, at)| serde_json::json!({
                "opened": opened, "host": host, "pid": pid, "started_at_ms": at,
            })).collect::<Vec<_>>(),
        }));
    }
    let finished = shards
        .iter()
        .all(|s| s.counts.pending + s.counts.leased == 0 && s.info.finished_at_ms.is_some());
    let started = shards
        .iter()
        .map(|s| s.info.started_at_ms)
        .min()
        .unwrap_or_else(now_ms);
    // R*, which shard 0 solves (`meta.optimal_returns`): kept when the shards that have it
    // agree; else the merged store's report solves it.
    let mut optimal: Option<String> = None;
    let mut agree = true;
    for s in shards {
        let store = Store::open_read_only(&s.path)?;
        if store.optimal_returns(&s.info.fingerprint)?.is_some() {
            let text = store.meta(super::optimal::KEY)?.expect("read just now");
            match &optimal {
                None => optimal = Some(text),
                Some(kept) => agree &= *kept == text,
            }
        }
    }
    let optimal = optimal.filter(|_| agree);
    let tx = conn.transaction().at(tmp)?;
    tx.execute(
        "UPDATE sweep SET started_at_ms = ?1, finished_at_ms = ?2",
        params![started, finished.then(now_ms)],
    )
    .at(tmp)?;
    for (k, v) in [
        ("merged_from", json(&provenance)),
        ("merged_at_ms", now_ms().to_string()),
        ("merged_on", host_name()),
    ]
    .into_iter()
    .chain(optimal.into_iter().flat_map(|text| {
        let checksum = super::optimal::checksum(&text);
        [
            (super::optimal::KEY, text),
            (super::optimal::CHECKSUM_KEY, checksum),
        ]
    })) {
        tx.execute(
            "INSERT INTO meta (key, value) VALUES (?1, ?2)",
            params![k, v],
        )
        .at(tmp)?;
    }
    tx.commit().at(tmp)?;
    super::open::close_and_sync(conn, tmp)
}
