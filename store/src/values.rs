//! The values of a store's results checked against what the sweep implies, before anything is
//! allocated for them.
//!
//! A job's checksum proves that its rows are the ones written, not that they were ever
//! possible: a store crafted (or written by a defective indoor) with its checksums recomputed
//! can hold a curve of 2^40 blocks, a bitset of 2^45 states or bits set past a bitset's length.
//! Every length and count is therefore checked, by two passes of different cost:
//!
//! - every reader of results ([`Limits`], from the sweep row) refuses a curve of another number
//!   of blocks than the sweep's, training values of another number of episodes, a bitset longer
//!   than an MDP can be (`indoor_core::mdp::MAX_STATES`, `MAX_ENTRIES`) or with bits past its
//!   length, a seed outside the sweep's, before allocating anything for them;
//! - [`Store::check_values`] (`status --check`, `digest`, `merge`) checks every done job's rows
//!   against the job's own spec as well: its runs, their seeds, identities, worlds, agents,
//!   variant sets and targets, and the bitsets' counts.
//!
//! A bitset's exact length (the training MDP's states and rows) is not known to the store,
//! which builds no MDP: it is bounded here, and the analysis compares it with the MDP.
//!
//! What does not fit is "the store is corrupted", naming the table, the job and the run.

use rusqlite::types::{Value, ValueRef};

use super::*;

/// The most values a stored curve or training blob may hold (16 M: 64 MiB of f32; the paper's
/// protocol has 100 blocks and 1,000 episodes), whatever a sweep row claims.
const MAX_VALUES: usize = 16 << 20;

/// What the sweep row implies of every stored run (its flat config's protocol and seeds).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Limits {
    /// Blocks of the longest curve: `protocol.blocks`, or the most of a hyper-parameter set.
    pub blocks: usize,
    /// Every training length a run may have: `protocol.blocks`, and each hyper-parameter
    /// set's `blocks` when the sweep has sets.
    pub lengths: Vec<usize>,
    pub per_block: usize,
    /// Training episodes of the longest run (blocks × episodes per block).
    pub episodes: usize,
    pub test_episodes: usize,
    /// The step cap of every episode.
    pub max_steps: usize,
    /// Seeds are 0 .. seeds.
    pub seeds: u64,
}

/// The longest bitsets a run can have: one bit per state, one per row of an MDP.
const MAX_VISITED_LEN: i64 = indoor_core::mdp::MAX_STATES as i64;
const MAX_TAKEN_LEN: i64 = indoor_core::mdp::MAX_ENTRIES as i64;

impl Limits {
    /// The limits of the sweep of the store at `path` (its sweep row's flat config).
    pub(crate) fn of(info: &SweepInfo, path: &Path) -> Result<Limits> {
        let number = |key: &str| -> Result<u64> {
            info.flat
                .get(key)
                .and_then(|v| v.parse::<u64>().ok())
                .filter(|&v| v >= 1)
                .ok_or_else(|| {
                    corrupt(
                        path,
                        format!(
                            "sweep.flat_config: {key} is {}, not a count",
                            info.flat.get(key).map_or("missing", String::as_str)
                        ),
                    )
                })
        };
        let size = |key: &str, most: u64| -> Result<usize> {
            let v = number(key)?;
            if v > most {
                return Err(corrupt(
                    path,
                    format!("sweep.flat_config: {key} is {v}, more than a store holds ({most})"),
                ));
            }
            Ok(v as usize)
        };
        let most = MAX_VALUES as u64;
        let mut lengths = vec![size("protocol.blocks", most)?];
        for key in info.flat.keys() {
            if key.starts_with("hyper_sets[") && key.ends_with("].blocks") {
                lengths.push(size(key, most)?);
            }
        }
        lengths.sort_unstable();
        lengths.dedup();
        let blocks = *lengths.last().expect("protocol.blocks");
        let per_block = size("protocol.train_episodes_per_block", most)?;
        let episodes = blocks
            .checked_mul(per_block)
            .filter(|&e| e <= MAX_VALUES)
            .ok_or_else(|| {
                corrupt(
                    path,
                    format!(
                        "sweep.flat_config: {blocks} blocks of {per_block} training episodes, more than a store holds ({MAX_VALUES})"
                    ),
                )
            })?;
        Ok(Limits {
            blocks,
            lengths,
            per_block,
            episodes,
            test_episodes: size("protocol.test_episodes", most)?,
            max_steps: size("protocol.max_steps", u64::from(u32::MAX))?,
            seeds: number("seeds")?,
        })
    }
}

/// Where a value was read: for the error naming it.
pub(crate) struct Place<'a> {
    pub table: &'static str,
    pub job_id: &'a str,
    pub run_index: i64,
    pub target_index: Option<i64>,
}

impl Place<'_> {
    pub(crate) fn corrupt(&self, path: &Path, what: String) -> StoreError {
        let target = self
            .target_index
            .map_or(String::new(), |t| format!(" target {t}"));
        corrupt(
            path,
            format!(
                "{}: job {} run {}{target}: {what}",
                self.table, self.job_id, self.run_index
            ),
        )
    }
}

/// A curve's stored block count, checked against the sweep's before its blob is inflated.
pub(crate) fn check_blocks(
    at: &Place<'_>,
    path: &Path,
    blocks: i64,
    limits: &Limits,
) -> Result<()> {
    if !limits.lengths.iter().any(|&l| l as i64 == blocks) {
        let lengths: Vec<String> = limits.lengths.iter().map(usize::to_string).collect();
        return Err(at.corrupt(
            path,
            format!(
                "a curve of {blocks} blocks, where the sweep has {}",
                lengths.join(" or ")
            ),
        ));
    }
    Ok(())
}

/// A bitset's stored length, checked against the largest MDP before its blob is inflated.
pub(crate) fn check_bits_len(at: &Place<'_>, path: &Path, column: &str, len: i64) -> Result<()> {
    let most = if column.starts_with("visited") {
        MAX_VISITED_LEN
    } else {
        MAX_TAKEN_LEN
    };
    if !(0..=most).contains(&len) {
        return Err(at.corrupt(
            path,
            format!("{column}_len {len}, where an MDP has at most {most}"),
        ));
    }
    Ok(())
}

/// A decoded bitset's words: none of its bits past its length.
pub(crate) fn check_bits_within(
    at: &Place<'_>,
    path: &Path,
    column: &str,
    b: &BitSet,
) -> Result<()> {
    let spare = b.len % 64;
    if spare != 0
        && let Some(last) = b.words.last()
        && last >> spare != 0
    {
        return Err(at.corrupt(
            path,
            format!("{column} has bits set past its length {}", b.len),
        ));
    }
    Ok(())
}

/// A stored seed, within the sweep's.
pub(crate) fn check_seed(at: &Place<'_>, path: &Path, seed: i64, limits: &Limits) -> Result<u64> {
    match u64::try_from(seed) {
        Ok(s) if s < limits.seeds => Ok(s),
        _ => Err(at.corrupt(
            path,
            format!(
                "seed {seed}, where the sweep has seeds 0 to {}",
                limits.seeds - 1
            ),
        )),
    }
}

/// A stored count (truncated episodes), within `most`.
pub(crate) fn check_count(
    at: &Place<'_>,
    path: &Path,
    column: &str,
    v: i64,
    most: u64,
) -> Result<u32> {
    match u32::try_from(v) {
        Ok(c) if u64::from(c) <= most => Ok(c),
        _ => Err(at.corrupt(
            path,
            format!("{column} {v}, where at most {most} are possible"),
        )),
    }
}

impl Store {
    /// The limits of this store's sweep ([`Limits`]).
    pub(crate) fn limits(&self) -> Result<Limits> {
        Limits::of(&self.sweep_info()?, &self.path)
    }

    /// Checks every done job's stored rows against its spec and the sweep (see the module's
    /// comment): the first that does not fit is `Corrupt`, naming the table, job and run.
    /// Returns the number of runs checked. Blobs are inflated to exactly the bytes their
    /// values need, or refused.
    pub fn check_values(&self) -> Result<u64> {
        self.snapshot(|| check(self))
    }
}

/// A job's rows of `runs`, as [`check`] selects them.
const RUNS_SQL: &str = "SELECT run_index, train_world, train_layout, train_dynamics, train_sigma,
        agent, seed, run_identity, {means}, train_returns, train_truncated, visited_states_len,
        visited_states_count, visited_states, taken_rows_len, taken_rows_count, taken_rows,
        steps, {fidelity}
     FROM runs WHERE job_id = ?1 ORDER BY run_index";

const TARGETS_SQL: &str = "SELECT run_index, target_index, target, target_layout,
        target_dynamics, target_sigma, blocks, curve, truncated
     FROM run_targets WHERE job_id = ?1 ORDER BY run_index, target_index";

fn check(store: &Store) -> Result<u64> {
    let (conn, path, version) = (&store.conn, store.path.as_path(), store.version);
    let limits = store.limits()?;
    let runs_sql = RUNS_SQL
        .replace(
            "{means}",
            if version >= 3 {
                "train_block_means"
            } else {
                "NULL"
            },
        )
        .replace("{fidelity}", if version >= 4 { "fidelity" } else { "NULL" });
    let mut jobs = conn
        .prepare("SELECT job_id, n_runs, spec FROM jobs WHERE state = 'done' ORDER BY ordinal")
        .at(path)?;
    let mut runs_stmt = conn.prepare(&runs_sql).at(path)?;
    let mut targets_stmt = conn.prepare(TARGETS_SQL).at(path)?;
    let mut inflater = blob::Inflater::new();
    let mut checked = 0;
    let mut rows = jobs.query([]).at(path)?;
    while let Some(row) = rows.next().at(path)? {
        let job_id: String = text(row, 0, path, "jobs", "?")?;
        let job_corrupt = |what: String| corrupt(path, format!("jobs: job {job_id}: {what}"));
        let n_runs: i64 = row
            .get(1)
            .map_err(|e| job_corrupt(format!("n_runs: {e}")))?;
        let spec: Vec<u8> = row.get(2).map_err(|e| job_corrupt(format!("spec: {e}")))?;
        let job = decode_spec(version, &spec).map_err(|e| job_corrupt(format!("its spec: {e}")))?;
        if job.id != job_id {
            return Err(job_corrupt(format!("its spec is of job {}", job.id)));
        }
        if n_runs != job.runs.len() as i64 {
            return Err(job_corrupt(format!(
                "n_runs {n_runs}, where its spec has {} runs",
                job.runs.len()
            )));
        }
        let mut runs = runs_stmt.query([&job_id]).at(path)?;
        let mut seen = 0usize;
        while let Some(r) = runs.next().at(path)? {
            let run_index: i64 = r
                .get(0)
                .map_err(|e| job_corrupt(format!("runs.run_index: {e}")))?;
            let at = Place {
                table: "runs",
                job_id: &job_id,
                run_index,
                target_index: None,
            };
            if run_index != seen as i64 || seen >= job.runs.len() {
                return Err(at.corrupt(
                    path,
                    format!("a run where its spec has run {seen} of {}", job.runs.len()),
                ));
            }
            let spec = &job.runs[seen];
            check_run(r, &at, path, version, spec, &limits, &mut inflater)?;
            seen += 1;
            checked += 1;
        }
        if seen != job.runs.len() {
            return Err(job_corrupt(format!(
                "{seen} runs stored, its spec has {}",
                job.runs.len()
            )));
        }
        let mut targets = targets_stmt.query([&job_id]).at(path)?;
        let mut expected = job
            .runs
            .iter()
            .enumerate()
            .flat_map(|(i, r)| (0..r.targets.len()).map(move |t| (i, t)));
        while let Some(t) = targets.next().at(path)? {
            let index = |c: usize| -> Result<i64> {
                t.get(c)
                    .map_err(|e| corrupt(path, format!("run_targets: job {job_id}: {e}")))
            };
            let at = Place {
                table: "run_targets",
                job_id: &job_id,
                run_index: index(0)?,
                target_index: Some(index(1)?),
            };
            match expected.next() {
                Some((i, k))
                    if (i as i64, k as i64) == (at.run_index, at.target_index.unwrap()) =>
                {
                    let spec = &job.runs[i];
                    check_target(t, &at, path, version, spec, &spec.targets[k], &mut inflater)?;
                }
                _ => {
                    return Err(
                        at.corrupt(path, "a target curve its job's spec does not have".into())
                    );
                }
            }
        }
        if let Some((i, k)) = expected.next() {
            return Err(corrupt(
                path,
                format!("run_targets: job {job_id} run {i} target {k}: missing"),
            ));
        }
    }
    Ok(checked)
}

/// A text column, named when it is not one (SQLite stores any type in any column).
fn text(r: &rusqlite::Row<'_>, c: usize, path: &Path, table: &str, job_id: &str) -> Result<String> {
    r.get(c).map_err(|e| {
        corrupt(
            path,
            format!("{table}: job {job_id}: column {c} is not text: {e}"),
        )
    })
}

/// Whether a stored value is the one [`Store::complete`] writes (reals bit for bit).
fn same(stored: ValueRef<'_>, expected: &Value) -> bool {
    match (stored, ValueRef::from(expected)) {
        (ValueRef::Real(a), ValueRef::Real(b)) => a.to_bits() == b.to_bits(),
        (a, b) => a == b,
    }
}

/// The bytes of a stored blob of values (inflated to exactly `len` bytes in a store of version
/// 3 or later; as stored, of exactly `len` bytes, before).
fn exact(
    at: &Place<'_>,
    path: &Path,
    column: &str,
    v: ValueRef<'_>,
    len: usize,
    version: u32,
    inflater: &mut blob::Inflater,
) -> Result<Vec<u8>> {
    let ValueRef::Blob(b) = v else {
        return Err(at.corrupt(path, format!("{column} is a {}, not a blob", v.data_type())));
    };
    let bytes = if version >= 3 {
        inflater
            .exact(b, len)
            .map_err(|e| at.corrupt(path, format!("{column}: {e}")))?
    } else {
        b.to_vec()
    };
    if bytes.len() != len {
        return Err(at.corrupt(
            path,
            format!(
                "{column} of {} bytes, where its values have {len}",
                bytes.len()
            ),
        ));
    }
    Ok(bytes)
}

#[allow(clippy::too_many_arguments)]
fn check_run(
    r: &rusqlite::Row<'_>,
    at: &Place<'_>,
    path: &Path,
    version: u32,
    spec: &RunSpec,
    limits: &Limits,
    inflater: &mut blob::Inflater,
) -> Result<()> {
    let get = |c: usize| r.get_ref(c).map_err(|e| at.corrupt(path, e.to_string()));
    let fidelity = spec.effective_fidelity().to_string();
    let identity = format!("{:016x}", spec.identity());
    let expected: [(usize, &str, Value); 8] = [
        (1, "train_world", Value::Text(spec.train.name())),
        (
            2,
            "train_layout",
            Value::Text(spec.train.layout_name().to_string()),
        ),
        (
            3,
            "train_dynamics",
            Value::Text(spec.train.dynamics().to_string()),
        ),
        (4, "train_sigma", Value::Real(spec.train.sigma().get())),
        (5, "agent", Value::Text(spec.agent.name().to_string())),
        (6, "seed", Value::Integer(spec.seed as i64)),
        (7, "run_identity", Value::Text(identity)),
        (18, "fidelity", Value::Text(fidelity)),
    ];
    for (c, column, want) in expected {
        if c == 18 && version < 4 {
            continue;
        }
        if !same(get(c)?, &want) {
            return Err(at.corrupt(path, format!("{column} is not its spec's")));
        }
    }
    if let ValueRef::Integer(seed) = get(6)? {
        check_seed(at, path, seed, limits)?;
    }
    let p = spec.protocol;
    if !limits.lengths.contains(&p.blocks) || p.train_episodes_per_block != limits.per_block {
        return Err(at.corrupt(
            path,
            format!(
                "its spec's protocol ({} blocks of {} episodes) is not the sweep's",
                p.blocks, p.train_episodes_per_block
            ),
        ));
    }
    if version >= 3 {
        exact(
            at,
            path,
            "train_block_means",
            get(8)?,
            p.blocks * 4,
            version,
            inflater,
        )?;
    }
    match get(9)? {
        ValueRef::Null if version >= 3 => {}
        v => {
            exact(
                at,
                path,
                "train_returns",
                v,
                p.blocks * p.train_episodes_per_block * 4,
                version,
                inflater,
            )?;
        }
    }
    let integer = |c: usize, column: &str| -> Result<i64> {
        match get(c)? {
            ValueRef::Integer(i) => Ok(i),
            v => Err(at.corrupt(
                path,
                format!("{column} is a {}, not an integer", v.data_type()),
            )),
        }
    };
    check_count(
        at,
        path,
        "train_truncated",
        integer(10, "train_truncated")?,
        limits.episodes as u64,
    )?;
    let steps = integer(17, "steps")?;
    if steps < 0 {
        return Err(at.corrupt(path, format!("steps {steps}")));
    }
    for (first, column) in [(11, "visited_states"), (14, "taken_rows")] {
        let len = integer(first, &format!("{column}_len"))?;
        check_bits_len(at, path, column, len)?;
        let bytes = exact(
            at,
            path,
            column,
            get(first + 2)?,
            (len as usize).div_ceil(64) * 8,
            version,
            inflater,
        )?;
        let words = blob::u64s(&bytes).map_err(|e| at.corrupt(path, format!("{column}: {e}")))?;
        let bits = BitSet {
            len: len as usize,
            words,
        };
        check_bits_within(at, path, column, &bits)?;
        let count = integer(first + 1, &format!("{column}_count"))?;
        if count != bits.count() as i64 {
            return Err(at.corrupt(
                path,
                format!(
                    "{column}_count {count}, where its bits hold {}",
                    bits.count()
                ),
            ));
        }
    }
    Ok(())
}

fn check_target(
    t: &rusqlite::Row<'_>,
    at: &Place<'_>,
    path: &Path,
    version: u32,
    spec: &RunSpec,
    world: &WorldSpec,
    inflater: &mut blob::Inflater,
) -> Result<()> {
    let get = |c: usize| t.get_ref(c).map_err(|e| at.corrupt(path, e.to_string()));
    let expected: [(usize, &str, Value); 4] = [
        (2, "target", Value::Text(world.name())),
        (
            3,
            "target_layout",
            Value::Text(world.layout_name().to_string()),
        ),
        (
            4,
            "target_dynamics",
            Value::Text(world.dynamics().to_string()),
        ),
        (5, "target_sigma", Value::Real(world.sigma().get())),
    ];
    for (c, column, want) in expected {
        if !same(get(c)?, &want) {
            return Err(at.corrupt(path, format!("{column} is not its spec's")));
        }
    }
    let blocks = match get(6)? {
        ValueRef::Integer(b) => b,
        v => {
            return Err(at.corrupt(
                path,
                format!("blocks is a {}, not an integer", v.data_type()),
            ));
        }
    };
    if blocks != spec.protocol.blocks as i64 {
        return Err(at.corrupt(
            path,
            format!(
                "a curve of {blocks} blocks, where its spec has {}",
                spec.protocol.blocks
            ),
        ));
    }
    exact(
        at,
        path,
        "curve",
        get(7)?,
        spec.protocol.blocks * 4,
        version,
        inflater,
    )?;
    let truncated = match get(8)? {
        ValueRef::Integer(v) => v,
        v => {
            return Err(at.corrupt(
                path,
                format!("truncated is a {}, not an integer", v.data_type()),
            ));
        }
    };
    check_count(
        at,
        path,
        "truncated",
        truncated,
        (spec.protocol.blocks * spec.protocol.test_episodes) as u64,
    )?;
    Ok(())
}

fn corrupt(path: &Path, reason: String) -> StoreError {
    StoreError::Corrupt {
        path: path.to_path_buf(),
        reason,
    }
}
