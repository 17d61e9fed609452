//! The job checksums and the store digest (one encoding of a result's values), the
//! verification of every done job against its checksum, and the re-run of damaged jobs.

use super::*;

impl Store {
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
pub(crate) fn job_checksum(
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
pub(crate) fn verify(conn: &Connection, path: &Path, version: u32) -> Result<ResultCheck> {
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
