//! The stored runs read back in canonical order (job ordinal, run index), verified first:
//! whole (`StoredRun`, the Python package, the merge) or as the analysis needs them
//! (`RunRecord`, decoded on every core).

use super::*;

use indoor_core::analysis::RunRecord;

impl Store {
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
