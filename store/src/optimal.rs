//! R* kept with the sweep: `meta.optimal_returns`, the optimal returns of the sweep's targets
//! (dynamic programming, `indoor_core::dp`), computed by `indoor run` while its workers run, so
//! that a report reads them instead of solving them again (they were most of its work).
//!
//! They are derived values, not results: the digest leaves them out, and a report that finds
//! none (a store of an older indoor, an interrupted first session, a merge of shards that
//! disagree) computes them as before. Those of another sweep or of another solver are
//! ignored, never used.
//!
//! Kept values are protected as results are: `meta.optimal_returns_checksum` is blake3 over
//! the kept text, and every value lies within what the rewards (SPEC 3) and the step cap
//! allow. A value that fails either is damage ([`StoreError::DamagedOptimal`], named by
//! `status --check` and refused by the report, which never shows a wrong R*); `indoor run
//! --rerun-damaged` solves them again. Values kept by an indoor that wrote no checksum are
//! not trusted: the report solves them again.

use rusqlite::params;
use serde::{Deserialize, Serialize};

use indoor_core::analysis::{OptimalReturn, OptimalReturns};

use super::{At, Result, Store, StoreError};

/// The `meta` key.
pub const KEY: &str = "optimal_returns";

/// The `meta` key of the checksum of [`KEY`]'s value.
pub const CHECKSUM_KEY: &str = "optimal_returns_checksum";

/// The most items (food, bricks) a layout has: the games' limit (`MAX_FOOD` of PacMan,
/// `MAX_BRICKS` of Breakout; Pong has none).
const MAX_ITEMS: f64 = 64.0;

/// The range of an undiscounted return of at most `max_steps` steps: every step earns at
/// least -1 and at most -1 + 10 × (the items removed, all of them after a noise jump), and the
/// one last step ±500 (SPEC 3).
pub fn return_bounds(max_steps: usize) -> (f64, f64) {
    let steps = max_steps as f64;
    (-steps - 500.0, steps * (10.0 * MAX_ITEMS - 1.0) + 500.0)
}

/// The checksum of a kept text.
pub(crate) fn checksum(text: &str) -> String {
    let mut h = blake3::Hasher::new();
    h.update(b"indoor-optimal-returns\0");
    h.update(text.as_bytes());
    h.finalize().to_hex().to_string()
}

/// What `meta.optimal_returns` holds (JSON).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Stored {
    /// [`indoor_core::dp::SOLVER_VERSION`] of the indoor that solved them.
    solver: u32,
    /// The fingerprint of the sweep they are of.
    fingerprint: String,
    values: Vec<OptimalReturn>,
}

impl Store {
    /// The R* kept for the sweep of `fingerprint`; None when there are none, when they are
    /// of another sweep or another solver, or were kept without a checksum (by an older
    /// indoor). Values that do not match their checksum, do not parse or lie outside the
    /// rewards' bounds are damage, named ([`StoreError::DamagedOptimal`]).
    pub fn optimal_returns(&self, fingerprint: &str) -> Result<Option<OptimalReturns>> {
        let Some(text) = self.meta(KEY)? else {
            return Ok(None);
        };
        let shard = self.shard_info()?.map(|i| i.shard);
        let damaged = |reason: String| StoreError::DamagedOptimal {
            path: self.path.clone(),
            reason,
            shard,
        };
        match self.meta(CHECKSUM_KEY)? {
            None => return Ok(None),
            Some(kept) if kept != checksum(&text) => {
                return Err(damaged(format!(
                    "they do not match their checksum ({CHECKSUM_KEY}): changed after they were kept"
                )));
            }
            Some(_) => {}
        }
        let stored: Stored = serde_json::from_str(&text)
            .map_err(|e| damaged(format!("not a list of optimal returns: {e}")))?;
        if stored.solver != indoor_core::dp::SOLVER_VERSION || stored.fingerprint != fingerprint {
            return Ok(None);
        }
        let (lo, hi) = return_bounds(self.limits()?.max_steps);
        if let Some(v) = stored
            .values
            .iter()
            .find(|v| !(lo..=hi).contains(&v.r_star) || v.noise_draws > v.draws)
        {
            return Err(damaged(format!(
                "R* of {} is {} over {} of {} draws, where a return of the sweep's episodes lies in [{lo}, {hi}]",
                v.target, v.r_star, v.noise_draws, v.draws
            )));
        }
        Ok(Some(OptimalReturns::from_entries(stored.values)))
    }

    /// Keeps `values` as the R* of the sweep of `fingerprint` (replacing any kept before),
    /// with their checksum. A value that is not a finite number (JSON has none) or lies
    /// outside the rewards' bounds ([`return_bounds`]) is not kept: a report solves it.
    pub fn save_optimal_returns(&self, fingerprint: &str, values: &OptimalReturns) -> Result<()> {
        let (lo, hi) = return_bounds(self.limits()?.max_steps);
        let mut values = values.entries();
        values.retain(|v| (lo..=hi).contains(&v.r_star));
        let text = serde_json::to_string(&Stored {
            solver: indoor_core::dp::SOLVER_VERSION,
            fingerprint: fingerprint.to_string(),
            values,
        })
        .expect("plain data serialises");
        keep_text(&self.conn, &self.path, &text)
    }

    /// Deletes kept R* that is damaged (the repair of `--rerun-damaged`: the sweep then solves
    /// it again); true if there was some.
    pub(crate) fn forget_damaged_optimal_returns(&self, fingerprint: &str) -> Result<bool> {
        self.writable()?;
        if !matches!(
            self.optimal_returns(fingerprint),
            Err(StoreError::DamagedOptimal { .. })
        ) {
            return Ok(false);
        }
        self.conn
            .execute(
                "DELETE FROM meta WHERE key IN (?1, ?2)",
                params![KEY, CHECKSUM_KEY],
            )
            .at(&self.path)?;
        Ok(true)
    }
}

/// Writes a kept text of R* and its checksum, in one transaction.
pub(crate) fn keep_text(
    conn: &rusqlite::Connection,
    path: &std::path::Path,
    text: &str,
) -> Result<()> {
    let tx = conn.unchecked_transaction().at(path)?;
    for (k, v) in [(KEY, text.to_string()), (CHECKSUM_KEY, checksum(text))] {
        tx.execute(
            "INSERT OR REPLACE INTO meta (key, value) VALUES (?1, ?2)",
            params![k, v],
        )
        .at(path)?;
    }
    tx.commit().at(path)
}
