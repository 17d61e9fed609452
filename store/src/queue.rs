//! The job queue: the plan's jobs as rows, leased to workers, released on failure (with
//! attempts counted), counted by state.

use super::*;

impl Store {
    /// Adds the jobs not in the store yet as pending, numbered on from the last ordinal
    /// (so the whole plan inserted at once gets plan order); jobs already there, in any
    /// state, are left alone. Returns how many were added.
    pub fn insert_jobs(&mut self, jobs: &[Job]) -> Result<usize> {
        self.insert(jobs.iter().map(|j| (None, j)).collect())
    }

    /// Adds the jobs not in the store yet as pending, each with the ordinal given: a shard's
    /// store numbers its jobs as the whole plan does, so that merged shards keep plan order.
    pub fn insert_jobs_at(&mut self, jobs: &[(u64, &Job)]) -> Result<usize> {
        let mut numbered = Vec::with_capacity(jobs.len());
        for &(ordinal, job) in jobs {
            let ordinal = to_i64(ordinal, "ordinal").map_err(|reason| StoreError::BadJob {
                job_id: job.id.clone(),
                reason,
            })?;
            numbered.push((Some(ordinal), job));
        }
        self.insert(numbered)
    }

    fn insert(&mut self, jobs: Vec<(Option<i64>, &Job)>) -> Result<usize> {
        self.writable()?;
        for (_, job) in &jobs {
            if indoor_core::plan::job_id(&job.runs) != job.id {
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
            for (ordinal, job) in jobs {
                if exists.exists([&job.id]).at(&path)? {
                    continue;
                }
                let layout = job.layout_name();
                let ordinal = ordinal.unwrap_or(next);
                insert
                    .execute(params![
                        job.id,
                        ordinal,
                        layout,
                        job.runs.len() as i64,
                        blob::zlib(&encode_job(job))
                    ])
                    .at(&path)?;
                next = next.max(ordinal + 1);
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

    /// The ids of up to `limit` pending jobs, in plan order (their specs: [`Store::job`]).
    pub fn next_pending(&self, limit: usize) -> Result<Vec<String>> {
        let mut stmt = self
            .conn
            .prepare_cached(
                "SELECT job_id FROM jobs WHERE state = 'pending' ORDER BY ordinal LIMIT ?1",
            )
            .at(&self.path)?;
        let rows = stmt
            .query_map([limit.min(i64::MAX as usize) as i64], |r| r.get(0))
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
            decode_spec(self.version, &b).map_err(|reason| StoreError::Corrupt {
                path: self.path.clone(),
                reason: format!("job {job_id}: spec: {reason}"),
            })
        })
        .transpose()
    }

    /// Gives a pending job to `worker` until `deadline_ms` (unix ms). Returns false if the
    /// job is not pending (leased, done or failed).
    pub fn lease(&mut self, job_id: &str, worker: &str, deadline_ms: i64) -> Result<bool> {
        self.update_job(
            job_id,
            "UPDATE jobs SET state = 'leased', worker = ?2, lease_deadline_ms = ?3,
                    started_at_ms = ?4
             WHERE job_id = ?1 AND state = 'pending'",
            params![job_id, worker, deadline_ms, now_ms()],
        )
    }

    /// Moves `worker`'s lease of `job_id` to `deadline_ms` (a heartbeat: the worker is alive
    /// and runs the job). Returns false, changing nothing, unless the job is leased to `worker`
    /// (its lease ran out and it went back to the queue, or another worker holds it).
    pub fn renew_lease(&mut self, job_id: &str, worker: &str, deadline_ms: i64) -> Result<bool> {
        self.update_job(
            job_id,
            "UPDATE jobs SET lease_deadline_ms = ?3
             WHERE job_id = ?1 AND state = 'leased' AND worker = ?2",
            params![job_id, worker, deadline_ms],
        )
    }

    /// Gives a job that is leased already (to a worker whose result for it was refused) to
    /// `worker` until `deadline_ms`, its attempts as they were: the lease then names the
    /// worker that runs the job, whose heartbeats renew it. Returns false if the job is not
    /// leased.
    pub fn hand_over_lease(
        &mut self,
        job_id: &str,
        worker: &str,
        deadline_ms: i64,
    ) -> Result<bool> {
        self.update_job(
            job_id,
            "UPDATE jobs SET worker = ?2, lease_deadline_ms = ?3, started_at_ms = ?4
             WHERE job_id = ?1 AND state = 'leased'",
            params![job_id, worker, deadline_ms, now_ms()],
        )
    }

    /// Runs an `UPDATE` of job `job_id` whose `WHERE` says in which state it applies: true if
    /// it changed the job, false if the job is in another state, `UnknownJob` if there is none.
    fn update_job(
        &mut self,
        job_id: &str,
        sql: &str,
        params: impl rusqlite::Params,
    ) -> Result<bool> {
        self.writable()?;
        let n = self.conn.execute(sql, params).at(&self.path)?;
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

    /// Jobs by state.
    /// How many runs the done jobs hold (0: nothing to report yet).
    pub fn done_runs(&self) -> Result<u64> {
        self.conn
            .query_row(
                "SELECT COALESCE(SUM(n_runs), 0) FROM jobs WHERE state = 'done'",
                [],
                |r| r.get::<_, i64>(0),
            )
            .at(&self.path)
            .map(|n| n.max(0) as u64)
    }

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
}
