//! Results: a job becomes done in the same transaction that writes its checked results and
//! their checksum; runs are read back in canonical order for the report and the digest, after
//! every done job's results were checked against their checksum.
//!
//! Why checksums: SQLite's integrity check proves the file's structure (pages, b-trees,
//! records), not the values in it. Bytes changed inside a blob (a bad sector, a stray write, a
//! copy gone wrong) leave a valid file whose digest and report silently change. Each done
//! job's `jobs.results_checksum` is blake3 over its rows of `runs` and `run_targets` as the
//! digest hashes them, so any such change is found and the job named.

use super::*;

use indoor_core::analysis::RunRecord;

impl Store {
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
                        train_dynamics, train_sigma, agent, seed, run_identity,
                        train_block_means, train_returns, train_truncated, visited_states_len,
                        visited_states_count, visited_states, taken_rows_len, taken_rows_count,
                        taken_rows, steps, fidelity)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14,
                        ?15, ?16, ?17, ?18, ?19, ?20)",
                )
                .at(&path)?;
            let mut target_stmt = tx
                .prepare_cached(
                    "INSERT INTO run_targets (job_id, run_index, target_index, target,
                        target_layout, target_dynamics, target_sigma, blocks, curve, truncated)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
                )
                .at(&path)?;
            let keep_episodes = self.train_returns == TrainReturns::Episodes;
            for (i, (spec, result)) in specs.iter().zip(results).enumerate() {
                let len = |b: &BitSet| to_i64(b.len as u64, "bitset length").map_err(bad);
                let block_means = block_means(
                    &result.train_returns,
                    spec.protocol.train_episodes_per_block,
                );
                run_stmt
                    .execute(params![
                        job_id,
                        i as i64,
                        spec.train.name(),
                        spec.train.layout_name(),
                        spec.train.dynamics().to_string(),
                        spec.train.sigma().get(),
                        spec.agent.name(),
                        to_i64(spec.seed, "seed").map_err(bad)?,
                        format!("{:016x}", spec.identity()),
                        blob::zlib(&blob::f32_blob(&block_means)),
                        keep_episodes.then(|| blob::zlib(&blob::f32_blob(&result.train_returns))),
                        result.train_truncated,
                        len(&result.visited_states)?,
                        result.visited_states.count() as i64,
                        blob::zlib(&blob::u64_blob(&result.visited_states.words)),
                        len(&result.taken_rows)?,
                        result.taken_rows.count() as i64,
                        blob::zlib(&blob::u64_blob(&result.taken_rows.words)),
                        to_i64(result.steps, "steps").map_err(bad)?,
                        spec.effective_fidelity().to_string(),
                    ])
                    .at(&path)?;
                for (t, (world, curve)) in spec.targets.iter().zip(&result.targets).enumerate() {
                    target_stmt
                        .execute(params![
                            job_id,
                            i as i64,
                            t as i64,
                            curve.target,
                            world.layout_name(),
                            world.dynamics().to_string(),
                            world.sigma().get(),
                            curve.scores.len() as i64,
                            blob::zlib(&blob::f32_blob(&curve.scores)),
                            curve.truncated,
                        ])
                        .at(&path)?;
                }
            }
        }
        // Computed from the rows as stored (read back within the transaction), by the same
        // code that verifies it: what is checked later is exactly what was written.
        let checksum = job_checksum(&tx, &path, SCHEMA_VERSION, job_id)?;
        tx.execute(
            "UPDATE jobs SET state = 'done', lease_deadline_ms = NULL, finished_at_ms = ?2,
                    seconds = ?3, results_checksum = ?4
             WHERE job_id = ?1",
            params![job_id, now_ms(), seconds, checksum],
        )
        .at(&path)?;
        tx.commit().at(&path)?;
        Ok(true)
    }

    /// Checks every done job's results against its checksum, and that no results are stored
    /// for a job that is not done (or not in the store), all in one snapshot of the file. A
    /// store of schema version 1 has no checksums: nothing is verified (`checksums` false).
    pub fn verify_results(&self) -> Result<ResultCheck> {
        if self.version < 2 {
            return Ok(ResultCheck {
                checksums: false,
                verified: 0,
                damaged: Vec::new(),
            });
        }
        self.snapshot(|| verify(&self.conn, &self.path, self.version))
    }

    /// [`Store::verify_results`], as an error (`Damaged`, naming the jobs) if any job is
    /// damaged: what every reader of results calls first, so damage is never used silently.
    pub fn ensure_undamaged(&self) -> Result<ResultCheck> {
        let check = self.verify_results()?;
        if !check.damaged.is_empty() {
            return Err(StoreError::Damaged {
                path: self.path.clone(),
                jobs: check.damaged.iter().map(|d| d.job_id.clone()).collect(),
                shard: self.shard_info()?.map(|i| i.shard),
            });
        }
        Ok(check)
    }

    /// The repair of `indoor run --rerun-damaged`: every damaged job's results are deleted
    /// and the job goes back to pending with a fresh attempt count (its `last_error` says
    /// why); results of jobs not in the store are deleted. One transaction. Damaged kept R*
    /// is deleted too (the sweep solves it again). Returns the damaged jobs.
    pub fn rerun_damaged(&mut self) -> Result<Vec<DamagedJob>> {
        self.writable()?;
        // Damaged R* too: the sweep solves it again (`solve_optimal_returns`).
        let fingerprint = self.sweep_info()?.fingerprint;
        self.forget_damaged_optimal_returns(&fingerprint)?;
        let path = self.path.clone();
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .at(&path)?;
        let damaged = verify(&tx, &path, self.version)?.damaged;
        for d in &damaged {
            tx.execute("DELETE FROM run_targets WHERE job_id = ?1", [&d.job_id])
                .at(&path)?;
            tx.execute("DELETE FROM runs WHERE job_id = ?1", [&d.job_id])
                .at(&path)?;
            tx.execute(
                "UPDATE jobs SET state = 'pending', attempts = 0, worker = NULL,
                        lease_deadline_ms = NULL, finished_at_ms = NULL, seconds = NULL,
                        results_checksum = NULL, last_error = ?2
                 WHERE job_id = ?1",
                params![d.job_id, format!("damaged results deleted: {}", d.reason)],
            )
            .at(&path)?;
        }
        tx.commit().at(&path)?;
        Ok(damaged)
    }

    /// Calls `f` on every stored run in canonical order (job ordinal, run index), one at a
    /// time, so a large store need not fit in memory. The results are verified first (one
    /// snapshot with the reading): damaged ones are an error naming their jobs.
    pub fn for_each_run(&self, f: impl FnMut(StoredRun) -> Result<()>) -> Result<()> {
        self.snapshot(|| {
            self.ensure_undamaged()?;
            self.each_run(f)
        })
    }

    fn each_run(&self, mut f: impl FnMut(StoredRun) -> Result<()>) -> Result<()> {
        let path = &self.path;
        let version = self.version;
        let corrupt = |reason: String| corrupt(path, reason);
        // Stores before version 3 have the per-episode returns only (block means follow).
        let means_column = if version < 3 {
            "NULL"
        } else {
            "r.train_block_means"
        };
        let fidelity_column = fidelity_column(version);
        let mut runs = self
            .conn
            .prepare(&format!(
                "SELECT r.job_id, r.run_index, j.ordinal, r.train_world, r.train_layout,
                        r.train_dynamics, r.train_sigma, r.agent, r.seed, r.run_identity,
                        {means_column}, r.train_returns, r.train_truncated, r.visited_states_len,
                        r.visited_states, r.taken_rows_len, r.taken_rows, r.steps,
                        {fidelity_column}
                 FROM runs r JOIN jobs j ON j.job_id = r.job_id
                 ORDER BY j.ordinal, r.run_index"
            ))
            .at(path)?;
        let limits = self.limits()?;
        let mut curves_stmt = self.conn.prepare(CURVES_SQL).at(path)?;
        let mut curves = CurveReader::new(&mut curves_stmt, [], path, version, limits.clone())?;
        let mut specs = SpecOfRuns::new(self)?;
        let mut rows = runs.query([]).at(path)?;
        let mut inflater = blob::Inflater::new();
        while let Some(r) = rows.next().at(path)? {
            let job_id: String = r.get(0).at(path)?;
            let run_index: u32 = r.get(1).at(path)?;
            let place = values::Place {
                table: "runs",
                job_id: &job_id,
                run_index: i64::from(run_index),
                target_index: None,
            };
            let identity: String = column(r, 9, &place, path)?;
            // Exactly the values the sweep's protocol implies, else refused before inflating.
            let mut f32s_of = |column: &str, blob: Vec<u8>, values: usize| -> Result<Vec<f32>> {
                let bytes = values_of(version, blob, values * 4, &mut inflater)
                    .and_then(|b| {
                        if b.len() == values * 4 {
                            Ok(b)
                        } else {
                            Err(format!(
                                "{} bytes where its values have {}",
                                b.len(),
                                values * 4
                            ))
                        }
                    })
                    .map_err(|e| place.corrupt(path, format!("{column}: {e}")))?;
                blob::f32s(&bytes).map_err(|e| place.corrupt(path, format!("{column}: {e}")))
            };
            let targets = curves.of(&job_id, run_index)?;
            // The run's training length: its curves' (checked to be one of the sweep's).
            let blocks = targets.first().map_or(limits.blocks, |t| t.scores.len());
            let train_returns = column::<Option<Vec<u8>>>(r, 11, &place, path)?
                .map(|b| f32s_of("train_returns", b, blocks * limits.per_block))
                .transpose()?;
            let train_block_means = match column::<Option<Vec<u8>>>(r, 10, &place, path)? {
                Some(blob) => f32s_of("train_block_means", blob, blocks)?,
                None => {
                    let returns = train_returns.as_deref().unwrap_or_default();
                    let blocks = targets.first().map_or(0, |t| t.scores.len());
                    if blocks == 0 || !returns.len().is_multiple_of(blocks) {
                        return Err(corrupt(format!(
                            "job {job_id} run {run_index}: {} training returns for {blocks} blocks",
                            returns.len()
                        )));
                    }
                    let wide: Vec<f64> = returns.iter().map(|&x| f64::from(x)).collect();
                    let means = block_means(&wide, returns.len() / blocks);
                    means.iter().map(|&m| m as f32).collect()
                }
            };
            let (fidelity, hyper) = specs.of(&job_id, run_index, column(r, 18, &place, path)?)?;
            let run = StoredRun {
                fidelity,
                hyper,
                targets,
                job_ordinal: r.get::<_, i64>(2).at(path)? as u64,
                run_index,
                train_world: column(r, 3, &place, path)?,
                train_layout: column(r, 4, &place, path)?,
                train_dynamics: column(r, 5, &place, path)?,
                train_sigma: column(r, 6, &place, path)?,
                agent: column(r, 7, &place, path)?,
                seed: values::check_seed(&place, path, column(r, 8, &place, path)?, &limits)?,
                identity: u64::from_str_radix(&identity, 16)
                    .map_err(|_| place.corrupt(path, format!("run identity {identity:?}")))?,
                train_block_means,
                train_returns,
                train_truncated: values::check_count(
                    &place,
                    path,
                    "train_truncated",
                    column(r, 12, &place, path)?,
                    limits.episodes as u64,
                )?,
                visited_states: bits(r, (13, 14), &place, path, version, &mut inflater)?,
                taken_rows: bits(r, (15, 16), &place, path, version, &mut inflater)?,
                steps: column::<i64>(r, 17, &place, path)?.max(0) as u64,
                job_id: job_id.clone(),
            };
            f(run)?;
        }
        Ok(())
    }

    /// Calls `f` on what the analysis needs of every stored run (curves, exploration bitsets,
    /// variant set), in canonical order, one run at a time. Unlike [`Store::for_each_run`] it
    /// never reads the training returns, which the report does not use and which are most of
    /// a store's bytes, and it keeps the curves in f32, as stored. Verified first, like
    /// [`Store::for_each_run`].
    pub fn for_each_record(&self, f: impl FnMut(RunRecord) -> Result<()>) -> Result<()> {
        self.read_verified(|v| v.for_each_record(None, f))
    }

    /// Runs `f` in one read snapshot of the store after every done job's results were
    /// verified against their checksums (damaged ones are an error naming their jobs): `f`
    /// may read the results several times, in parts, and sees the same verified results.
    pub fn read_verified<T, E: From<StoreError>>(
        &self,
        f: impl FnOnce(&Verified<'_>) -> Result<T, E>,
    ) -> Result<T, E> {
        let mut out = None;
        self.snapshot(|| {
            self.ensure_undamaged()?;
            out = Some(f(&Verified(self)));
            Ok(())
        })?;
        out.expect("the snapshot ran f")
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
    /// The results are verified first (one snapshot with the hashing): damaged ones are an
    /// error naming their jobs, never a digest.
    pub fn digest(&self) -> Result<String> {
        self.snapshot(|| {
            self.ensure_undamaged()?;
            self.check_values()?;
            self.digest_unchecked()
        })
    }

    fn digest_unchecked(&self) -> Result<String> {
        let mut h = blake3::Hasher::new();
        h.update(b"indoor-store-digest\0");
        h.update(&schema::digest_format(self.version).to_le_bytes());
        let run_columns = schema::run_columns(self.version);
        for (table, columns, order) in [
            ("runs", &run_columns[..], "job_id, run_index"),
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
            // The values, not the compressor's bytes: inflated where the store compressed.
            let inflate: Vec<bool> = columns
                .iter()
                .map(|c| self.version >= 3 && schema::COMPRESSED_COLUMNS.contains(c))
                .collect();
            hash_rows(&mut h, stmt.query([]).at(&self.path)?, &inflate, &self.path)?;
        }
        Ok(h.finalize().to_hex().to_string())
    }
}

/// The checksum of one job's results in a store of schema `version`: blake3 (hex) over its
/// rows of `runs` (by run index) and `run_targets` (by run and target index), every column
/// the digest hashes, each value as stored (compressed blobs as they are: damage is in the
/// stored bytes, and hashing them is faster than inflating them), with the row counts.
pub(super) fn job_checksum(
    conn: &Connection,
    path: &Path,
    version: u32,
    job_id: &str,
) -> Result<String> {
    let mut h = blake3::Hasher::new();
    h.update(b"indoor-job-results\0");
    h.update(&(job_id.len() as u64).to_le_bytes());
    h.update(job_id.as_bytes());
    let run_columns = schema::checksum_run_columns(version);
    for (table, columns, order) in [
        ("runs", &run_columns[..], "run_index"),
        (
            "run_targets",
            schema::TARGET_COLUMNS,
            "run_index, target_index",
        ),
    ] {
        h.update(table.as_bytes());
        h.update(b"\0");
        let sql = format!(
            "SELECT {} FROM main.{table} WHERE job_id = ?1 ORDER BY {order}",
            columns.join(", ")
        );
        let mut stmt = conn.prepare_cached(&sql).at(path)?;
        let as_stored = vec![false; columns.len()];
        hash_rows(&mut h, stmt.query([job_id]).at(path)?, &as_stored, path)?;
    }
    Ok(h.finalize().to_hex().to_string())
}

/// Hashes every value of `rows` (one column per entry of `inflate`, as the digest hashes a
/// value; a blob of a column marked in `inflate` as the bytes it inflates to), then the row
/// count: the one encoding of the digest and the job checksums.
fn hash_rows(
    h: &mut blake3::Hasher,
    mut rows: rusqlite::Rows<'_>,
    inflate: &[bool],
    path: &Path,
) -> Result<()> {
    let mut n: u64 = 0;
    while let Some(row) = rows.next().at(path)? {
        for (i, &inflate) in inflate.iter().enumerate() {
            match row.get_ref(i).at(path)? {
                rusqlite::types::ValueRef::Blob(b) if inflate => {
                    let bytes = blob::unzlib(b, MAX_RETURNS_BYTES)
                        .map_err(|reason| corrupt(path, reason))?;
                    blob::hash_value(h, rusqlite::types::ValueRef::Blob(&bytes));
                }
                value => blob::hash_value(h, value),
            }
        }
        n += 1;
    }
    h.update(&n.to_le_bytes());
    Ok(())
}

/// The check of [`Store::verify_results`] on a connection to a store of schema `version`
/// (inside the caller's transaction).
pub(super) fn verify(conn: &Connection, path: &Path, version: u32) -> Result<ResultCheck> {
    let mut check = ResultCheck {
        checksums: true,
        verified: 0,
        damaged: Vec::new(),
    };
    type JobRow = (String, i64, String, String, Option<String>);
    let jobs: Vec<JobRow> = {
        let mut stmt = conn
            .prepare(
                "SELECT job_id, ordinal, layout, state, results_checksum FROM main.jobs
                 ORDER BY ordinal",
            )
            .at(path)?;
        stmt.query_map([], |r| {
            Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
        })
        .at(path)?
        .collect::<rusqlite::Result<_>>()
        .at(path)?
    };
    let mut has_rows = conn
        .prepare(
            "SELECT EXISTS (SELECT 1 FROM main.runs WHERE job_id = ?1)
                 OR EXISTS (SELECT 1 FROM main.run_targets WHERE job_id = ?1)",
        )
        .at(path)?;
    for (job_id, ordinal, layout, state, stored) in jobs {
        let reason = if state == "done" {
            match stored {
                None => Some("done, but without a results checksum".to_string()),
                Some(stored) => match job_checksum(conn, path, version, &job_id) {
                    Ok(c) if c == stored => None,
                    Ok(c) => Some(format!(
                        "its results do not match their checksum (stored {}, now {})",
                        &stored[..stored.len().min(16)],
                        &c[..16]
                    )),
                    // SQLite itself could not read the rows: damaged too, and named.
                    Err(StoreError::Corrupt { reason, .. }) => {
                        Some(format!("its results cannot be read: {reason}"))
                    }
                    Err(e) => return Err(e),
                },
            }
        } else if has_rows
            .query_row([&job_id], |r| r.get::<_, bool>(0))
            .at(path)?
        {
            Some(format!("results are stored for it, but it is {state}"))
        } else {
            None
        };
        match reason {
            None if state == "done" => check.verified += 1,
            None => {}
            Some(reason) => check.damaged.push(DamagedJob {
                job_id,
                ordinal: Some(ordinal as u64),
                layout,
                reason,
            }),
        }
    }
    let mut orphans = conn
        .prepare(
            "SELECT job_id FROM main.runs WHERE job_id NOT IN (SELECT job_id FROM main.jobs)
             UNION
             SELECT job_id FROM main.run_targets
             WHERE job_id NOT IN (SELECT job_id FROM main.jobs)
             ORDER BY job_id",
        )
        .at(path)?;
    let unknown: Vec<String> = orphans
        .query_map([], |r| r.get(0))
        .at(path)?
        .collect::<rusqlite::Result<_>>()
        .at(path)?;
    for job_id in unknown {
        check.damaged.push(DamagedJob {
            job_id,
            ordinal: None,
            layout: String::new(),
            reason: "results of a job that is not in the store".into(),
        });
    }
    Ok(check)
}

/// A result that does not fit its job is refused before anything is written.
fn check_results(job_id: &str, specs: &[RunSpec], results: &[RunResult]) -> Result<()> {
    let bad = |reason: String| StoreError::BadResult {
        job_id: job_id.into(),
        reason,
    };
    if indoor_core::plan::job_id(specs) != job_id {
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

fn corrupt(path: &Path, reason: String) -> StoreError {
    StoreError::Corrupt {
        path: path.to_path_buf(),
        reason,
    }
}

/// A bitset from a row's length and word-blob columns of a store of schema `version`,
/// checked against each other (the blob inflated to exactly the bytes its length needs).
fn bits(
    r: &rusqlite::Row<'_>,
    columns: (usize, usize),
    place: &values::Place<'_>,
    path: &Path,
    version: u32,
    inflater: &mut blob::Inflater,
) -> Result<BitSet> {
    let raw = raw_bits(r, columns, place, path)?;
    bits_of(raw, place, path, version, inflater)
}

/// A bitset as stored: (column, length, blob), its length checked against the largest MDP.
type RawBits = (&'static str, i64, Vec<u8>);

fn raw_bits(
    r: &rusqlite::Row<'_>,
    (len_col, blob_col): (usize, usize),
    place: &values::Place<'_>,
    path: &Path,
) -> Result<RawBits> {
    let name = if r
        .as_ref()
        .column_name(blob_col)
        .is_ok_and(|n| n.ends_with("visited_states"))
    {
        "visited_states"
    } else {
        "taken_rows"
    };
    let len: i64 = column(r, len_col, place, path)?;
    values::check_bits_len(place, path, name, len)?;
    Ok((name, len, column(r, blob_col, place, path)?))
}

fn bits_of(
    (name, len, blob): RawBits,
    place: &values::Place<'_>,
    path: &Path,
    version: u32,
    inflater: &mut blob::Inflater,
) -> Result<BitSet> {
    let Ok(len) = usize::try_from(len) else {
        return Err(place.corrupt(path, format!("{name}_len {len}")));
    };
    let bytes = values_of(version, blob, len.div_ceil(64) * 8, inflater)
        .map_err(|reason| place.corrupt(path, format!("{name}: {reason}")))?;
    let words =
        blob::u64s(&bytes).map_err(|reason| place.corrupt(path, format!("{name}: {reason}")))?;
    if words.len() != len.div_ceil(64) {
        return Err(place.corrupt(
            path,
            format!(
                "{name}: a bitset of length {len} with {} words",
                words.len()
            ),
        ));
    }
    let bits = BitSet { len, words };
    values::check_bits_within(place, path, name, &bits)?;
    Ok(bits)
}

/// Column `c` of a result row as a `T`, or `Corrupt` naming the table, job, run and column
/// (SQLite stores any type in any column).
fn column<T: rusqlite::types::FromSql>(
    r: &rusqlite::Row<'_>,
    c: usize,
    place: &values::Place<'_>,
    path: &Path,
) -> Result<T> {
    r.get(c).map_err(|e| {
        let name = r.as_ref().column_name(c).unwrap_or("?").to_string();
        place.corrupt(path, format!("{name}: {e}"))
    })
}

/// The most bytes a training-returns blob may inflate to (16 M episodes a run; the paper's
/// runs have 1,000): a damaged blob is refused before it can make the reader allocate more.
const MAX_RETURNS_BYTES: usize = 64 << 20;

/// A curve's or a bitset's blob as its values' bytes, `len` of them: inflated (exactly) in a
/// store of schema version 3 or later; as stored in older ones (the caller checks the length).
fn values_of(
    version: u32,
    blob: Vec<u8>,
    len: usize,
    inflater: &mut blob::Inflater,
) -> Result<Vec<u8>, String> {
    if version < 3 {
        Ok(blob)
    } else {
        inflater.exact(&blob, len)
    }
}

/// The mean of each block of `per_block` consecutive training returns.
fn block_means(returns: &[f64], per_block: usize) -> Vec<f64> {
    if per_block == 0 {
        return Vec::new();
    }
    returns
        .chunks(per_block)
        .map(|b| b.iter().sum::<f64>() / b.len() as f64)
        .collect()
}

/// A row of [`CURVES_SQL`]: the job id and run index, then (target, blocks, curve, truncated)
/// as stored, of any type (checked, and named when wrong, by [`CurveReader::raw_of`]).
type TargetRow = (String, u32, [rusqlite::types::Value; 4]);
type TargetRows<'s> =
    rusqlite::MappedRows<'s, fn(&rusqlite::Row<'_>) -> rusqlite::Result<TargetRow>>;

/// The target curves of the runs, read in canonical order beside a reader of `runs` in the
/// same order (one pass over each table; runs come job by job, run by run).
struct CurveReader<'s> {
    rows: std::iter::Peekable<TargetRows<'s>>,
    path: &'s Path,
    version: u32,
    limits: values::Limits,
    inflater: blob::Inflater,
}

/// The query [`CurveReader`] reads.
const CURVES_SQL: &str = "SELECT t.job_id, t.run_index, t.target, t.blocks, t.curve, t.truncated
     FROM run_targets t JOIN jobs j ON j.job_id = t.job_id
     ORDER BY j.ordinal, t.run_index, t.target_index";

impl<'s> CurveReader<'s> {
    /// `stmt` selects (job id, run index, target, blocks, curve, truncated) in canonical order, as
    /// [`CURVES_SQL`] does, with `params`.
    fn new(
        stmt: &'s mut rusqlite::Statement<'_>,
        params: impl rusqlite::Params,
        path: &'s Path,
        version: u32,
        limits: values::Limits,
    ) -> Result<CurveReader<'s>> {
        let map: fn(&rusqlite::Row<'_>) -> rusqlite::Result<TargetRow> = |r| {
            Ok((
                r.get(0)?,
                r.get(1)?,
                [r.get(2)?, r.get(3)?, r.get(4)?, r.get(5)?],
            ))
        };
        let rows = stmt.query_map(params, map).at(path)?.peekable();
        Ok(CurveReader {
            rows,
            path,
            version,
            limits,
            inflater: blob::Inflater::new(),
        })
    }

    /// The curves of run `run_index` of `job_id`, in target order.
    fn of(&mut self, job_id: &str, run_index: u32) -> Result<Vec<StoredCurve>> {
        let (path, version) = (self.path, self.version);
        self.raw_of(job_id, run_index)?
            .into_iter()
            .map(|c| c.decode(path, version, &mut self.inflater))
            .collect()
    }

    /// [`CurveReader::of`] as stored, not decoded.
    fn raw_of(&mut self, job_id: &str, run_index: u32) -> Result<Vec<RawCurve>> {
        let mut out = Vec::new();
        loop {
            match self.rows.peek() {
                Some(Ok((job, index, ..))) if job == job_id && *index == run_index => {}
                Some(Err(_)) => {
                    return Err(sql_error(
                        self.path,
                        self.rows.next().expect("peeked").unwrap_err(),
                    ));
                }
                _ => return Ok(out),
            }
            let (_, _, [target, blocks, blob, truncated]) =
                self.rows.next().expect("peeked").expect("peeked");
            let place = values::Place {
                table: "run_targets",
                job_id,
                run_index: i64::from(run_index),
                target_index: Some(out.len() as i64),
            };
            use rusqlite::types::Value;
            let wrong = |column: &str, v: &Value| {
                place.corrupt(self.path, format!("{column} is a {}", v.data_type()))
            };
            let target = match target {
                Value::Text(t) => t,
                v => return Err(wrong("target", &v)),
            };
            let blocks = match blocks {
                Value::Integer(b) => b,
                v => return Err(wrong("blocks", &v)),
            };
            let blob = match blob {
                Value::Blob(b) => b,
                v => return Err(wrong("curve", &v)),
            };
            let truncated = match truncated {
                Value::Integer(t) => t,
                v => return Err(wrong("truncated", &v)),
            };
            // Before anything is allocated for the curve.
            values::check_blocks(&place, self.path, blocks, &self.limits)?;
            let most = (self.limits.blocks * self.limits.test_episodes) as u64;
            let truncated = values::check_count(&place, self.path, "truncated", truncated, most)?;
            out.push(RawCurve {
                job_id: job_id.to_string(),
                run_index: i64::from(run_index),
                target_index: out.len() as i64,
                target,
                blocks,
                blob,
                truncated,
            });
        }
    }
}

/// A target curve as stored: its blob not decoded yet.
struct RawCurve {
    job_id: String,
    run_index: i64,
    target_index: i64,
    target: String,
    blocks: i64,
    blob: Vec<u8>,
    truncated: u32,
}

impl RawCurve {
    fn decode(
        self,
        path: &Path,
        version: u32,
        inflater: &mut blob::Inflater,
    ) -> Result<StoredCurve> {
        let place = values::Place {
            table: "run_targets",
            job_id: &self.job_id,
            run_index: self.run_index,
            target_index: Some(self.target_index),
        };
        // `blocks` was checked against the sweep's when the row was read.
        let len = usize::try_from(self.blocks).unwrap_or(0) * 4;
        let scores = values_of(version, self.blob, len, inflater)
            .and_then(|bytes| {
                if bytes.len() == len {
                    blob::f32s(&bytes)
                } else {
                    Err(format!("{} bytes for {} blocks", bytes.len(), self.blocks))
                }
            })
            .map_err(|reason| place.corrupt(path, format!("curve: {reason}")))?;
        Ok(StoredCurve {
            target: self.target,
            scores,
            truncated: self.truncated,
        })
    }
}

/// What the analysis needs of a run ([`RunRecord`]), as read from the store, its blobs not
/// decoded yet: the SQL is read on one thread, the blobs are inflated on every core.
struct RawRecord {
    job_id: String,
    run_index: i64,
    fidelity: indoor_core::fidelity::Fidelity,
    hyper: Option<String>,
    curves: Vec<RawCurve>,
    train: String,
    agent: String,
    seed: u64,
    train_truncated: u32,
    visited_states: RawBits,
    taken_rows: RawBits,
}

impl RawRecord {
    fn decode(self, path: &Path, version: u32, inflater: &mut blob::Inflater) -> Result<RunRecord> {
        let job_id = self.job_id;
        let place = values::Place {
            table: "runs",
            job_id: &job_id,
            run_index: self.run_index,
            target_index: None,
        };
        Ok(RunRecord {
            fidelity: self.fidelity,
            hyper: self.hyper,
            curves: self
                .curves
                .into_iter()
                .map(|c| {
                    let c = c.decode(path, version, inflater)?;
                    Ok((c.target, c.scores, c.truncated))
                })
                .collect::<Result<_>>()?,
            train: self.train,
            agent: self.agent,
            seed: self.seed,
            train_truncated: self.train_truncated,
            visited_states: bits_of(self.visited_states, &place, path, version, inflater)?,
            taken_rows: bits_of(self.taken_rows, &place, path, version, inflater)?,
        })
    }
}

/// Decodes `raw` on every core, in order: the records, or the first error.
fn decode_all(raw: Vec<RawRecord>, path: &Path, version: u32) -> Result<Vec<RunRecord>> {
    use rayon::prelude::*;
    let decoded: Vec<Result<RunRecord>> = raw
        .into_par_iter()
        .map_init(blob::Inflater::new, |inflater, r| {
            r.decode(path, version, inflater)
        })
        .collect();
    decoded.into_iter().collect()
}

/// The column of `runs` that holds a run's variant set: `fidelity` from schema version 4 on;
/// before, none (NULL), and [`SpecOfRuns`] recovers it from the job's spec.
fn fidelity_column(version: u32) -> &'static str {
    if version >= 4 { "r.fidelity" } else { "NULL" }
}

/// What the analysis reads of each run's spec, decoded once per job (runs come job by job):
/// its variant set, as stored (schema version 4) or else from the spec, and its
/// hyper-parameter set, from the spec when the sweep names sets.
struct SpecOfRuns<'c> {
    conn: &'c Connection,
    path: &'c Path,
    version: u32,
    /// The sweep names hyper-parameter sets: every job's spec is read.
    sets: bool,
    /// The job read last: its id, and per run its variant set and hyper-parameter set (None:
    /// its spec was not read, the runs of a sweep without sets that store their variant set).
    job: Option<(String, Option<Vec<RunOfSpec>>)>,
}

type RunOfSpec = (indoor_core::fidelity::Fidelity, Option<String>);

impl<'c> SpecOfRuns<'c> {
    fn new(store: &'c Store) -> Result<SpecOfRuns<'c>> {
        Ok(SpecOfRuns {
            conn: &store.conn,
            path: &store.path,
            version: store.version,
            sets: store.has_hyper_sets()?,
            job: None,
        })
    }

    fn of(
        &mut self,
        job_id: &str,
        run_index: u32,
        stored: Option<String>,
    ) -> Result<(indoor_core::fidelity::Fidelity, Option<String>)> {
        let path = self.path;
        if self.job.as_ref().is_none_or(|(id, _)| id != job_id) {
            let runs = if stored.is_some() && !self.sets {
                None
            } else {
                let blob: Vec<u8> = self
                    .conn
                    .prepare_cached("SELECT spec FROM jobs WHERE job_id = ?1")
                    .at(path)?
                    .query_row([job_id], |row| row.get(0))
                    .at(path)?;
                let job = decode_spec(self.version, &blob)
                    .map_err(|e| corrupt(path, format!("the spec of job {job_id}: {e}")))?;
                Some(
                    job.runs
                        .iter()
                        .map(|r| (r.effective_fidelity(), r.hyper.clone()))
                        .collect(),
                )
            };
            self.job = Some((job_id.to_string(), runs));
        }
        let from_spec = match &self.job {
            Some((_, Some(runs))) => {
                Some(runs.get(run_index as usize).cloned().ok_or_else(|| {
                    corrupt(
                        path,
                        format!("job {job_id} has no run {run_index} in its spec"),
                    )
                })?)
            }
            _ => None,
        };
        let hyper = from_spec.as_ref().and_then(|(_, h)| h.clone());
        let fidelity = match (stored, from_spec) {
            (Some(text), _) => text.parse().map_err(|e| {
                corrupt(
                    path,
                    format!("job {job_id} run {run_index}: runs.fidelity {text:?}: {e}"),
                )
            })?,
            (None, Some((fidelity, _))) => fidelity,
            (None, None) => unreachable!("a run without a stored variant set has its spec read"),
        };
        Ok((fidelity, hyper))
    }
}

/// A store inside [`Store::read_verified`]: its results were verified in this snapshot.
pub struct Verified<'s>(&'s Store);

impl Verified<'_> {
    /// Calls `f` on what the analysis needs of every stored run of the jobs of `layouts` (all
    /// jobs for None), in canonical order, one run at a time (see [`Store::for_each_record`]).
    pub fn for_each_record(
        &self,
        layouts: Option<&[String]>,
        mut f: impl FnMut(RunRecord) -> Result<()>,
    ) -> Result<()> {
        let store = self.0;
        let path = &store.path;
        // The jobs of the layouts, as SQL parameters (`?1, ?2, ...`).
        let filter = layouts.map_or(String::new(), |l| {
            let marks: Vec<String> = (1..=l.len()).map(|i| format!("?{i}")).collect();
            format!("WHERE j.layout IN ({})", marks.join(", "))
        });
        let params = rusqlite::params_from_iter(layouts.unwrap_or(&[]).iter());
        let fidelity_column = fidelity_column(store.version);
        let mut runs = store
            .conn
            .prepare(&format!(
                "SELECT r.job_id, r.run_index, r.train_world, r.agent, r.seed,
                        r.train_truncated, r.visited_states_len, r.visited_states,
                        r.taken_rows_len, r.taken_rows, {fidelity_column}
                 FROM runs r JOIN jobs j ON j.job_id = r.job_id {filter}
                 ORDER BY j.ordinal, r.run_index"
            ))
            .at(path)?;
        let mut curves_stmt = store
            .conn
            .prepare(&format!(
                "SELECT t.job_id, t.run_index, t.target, t.blocks, t.curve, t.truncated
                 FROM run_targets t JOIN jobs j ON j.job_id = t.job_id {filter}
                 ORDER BY j.ordinal, t.run_index, t.target_index"
            ))
            .at(path)?;
        let limits = store.limits()?;
        let mut curves = CurveReader::new(
            &mut curves_stmt,
            params.clone(),
            path,
            store.version,
            limits.clone(),
        )?;
        let mut specs = SpecOfRuns::new(store)?;
        let mut rows = runs.query(params).at(path)?;
        // The rows are read in batches (SQLite on this thread) and each batch's blobs are
        // decoded on every core (inflating them was most of the reading).
        const BATCH: usize = 2048;
        let mut done = false;
        while !done {
            let mut batch = Vec::with_capacity(BATCH);
            while batch.len() < BATCH {
                let Some(r) = rows.next().at(path)? else {
                    done = true;
                    break;
                };
                let job_id: String = r.get(0).at(path)?;
                let run_index: u32 = r.get(1).at(path)?;
                let place = values::Place {
                    table: "runs",
                    job_id: &job_id,
                    run_index: i64::from(run_index),
                    target_index: None,
                };
                let train_truncated = column(r, 5, &place, path)?;
                let (fidelity, hyper) =
                    specs.of(&job_id, run_index, column(r, 10, &place, path)?)?;
                batch.push(RawRecord {
                    fidelity,
                    hyper,
                    curves: curves.raw_of(&job_id, run_index)?,
                    train: column(r, 2, &place, path)?,
                    agent: column(r, 3, &place, path)?,
                    seed: values::check_seed(&place, path, column(r, 4, &place, path)?, &limits)?,
                    train_truncated: values::check_count(
                        &place,
                        path,
                        "train_truncated",
                        train_truncated,
                        limits.episodes as u64,
                    )?,
                    visited_states: raw_bits(r, (6, 7), &place, path)?,
                    taken_rows: raw_bits(r, (8, 9), &place, path)?,
                    job_id: job_id.clone(),
                    run_index: i64::from(run_index),
                });
            }
            for record in decode_all(batch, path, store.version)? {
                f(record)?;
            }
        }
        Ok(())
    }
}
