//! A job's results written and the job marked done, in one transaction, after they were
//! checked against its spec.

use super::*;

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
