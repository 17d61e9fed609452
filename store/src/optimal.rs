//! R* kept with the sweep: `meta.optimal_returns`, the optimal returns of the sweep's targets
//! (dynamic programming, `indoor_core::dp`), computed by `indoor run` while its workers run, so
//! that a report reads them instead of solving them again (they were most of its work).
//!
//! They are derived values, not results: the digest leaves them out, and a report that finds
//! none (a store of an older indoor, an interrupted first session, a merge of shards that
//! disagree) computes them as before. Those of another sweep or of another solver are
//! ignored, never used.

use rusqlite::params;
use serde::{Deserialize, Serialize};

use indoor_core::analysis::{OptimalReturn, OptimalReturns};

use super::{At, Result, Store, StoreError};

/// The `meta` key.
pub const KEY: &str = "optimal_returns";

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
    /// The R* kept for the sweep of `fingerprint`; None when there are none, or when they
    /// are of another sweep or another solver. A value that does not parse is damage, named.
    pub fn optimal_returns(&self, fingerprint: &str) -> Result<Option<OptimalReturns>> {
        let Some(text) = self.meta(KEY)? else {
            return Ok(None);
        };
        let stored: Stored = serde_json::from_str(&text).map_err(|e| StoreError::Corrupt {
            path: self.path.clone(),
            reason: format!("meta.{KEY} is not a list of optimal returns: {e}"),
        })?;
        Ok(
            (stored.solver == indoor_core::dp::SOLVER_VERSION && stored.fingerprint == fingerprint)
                .then(|| OptimalReturns::from_entries(stored.values)),
        )
    }

    /// Keeps `values` as the R* of the sweep of `fingerprint` (replacing any kept before).
    /// A value that is not a finite number (JSON has none) is not kept: a report solves it.
    pub fn save_optimal_returns(&self, fingerprint: &str, values: &OptimalReturns) -> Result<()> {
        let mut values = values.entries();
        values.retain(|v| v.r_star.is_finite());
        let text = serde_json::to_string(&Stored {
            solver: indoor_core::dp::SOLVER_VERSION,
            fingerprint: fingerprint.to_string(),
            values,
        })
        .expect("plain data serialises");
        self.conn
            .execute(
                "INSERT OR REPLACE INTO meta (key, value) VALUES (?1, ?2)",
                params![KEY, text],
            )
            .at(&self.path)?;
        Ok(())
    }
}
