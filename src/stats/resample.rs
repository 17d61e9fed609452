//! What the percentile bootstraps share: the checks of their settings, drawing a resample,
//! and the percentile interval of the replicates.

use super::{BootstrapConfig, Result, StatsError};
use rand::RngExt;
use rand_pcg::Pcg64Mcg;

/// Errors when `config` asks for no resamples or a level outside (0, 1).
pub(super) fn check_config(config: &BootstrapConfig) -> Result<()> {
    if config.resamples == 0 {
        return Err(StatsError::InvalidParameter(
            "bootstrap resamples must be positive",
        ));
    }
    if !(config.level > 0.0 && config.level < 1.0) {
        return Err(StatsError::InvalidParameter(
            "bootstrap level must be in (0, 1)",
        ));
    }
    Ok(())
}

/// Fills `out` with `xs.len()` values drawn from `xs` uniformly with replacement.
pub(super) fn resample_into(rng: &mut Pcg64Mcg, xs: &[f64], out: &mut Vec<f64>) {
    out.clear();
    out.extend((0..xs.len()).map(|_| xs[rng.random_range(0..xs.len())]));
}

/// The `(1 - level)/2` and `(1 + level)/2` quantiles of the replicates (sorted here), with
/// linear interpolation between order statistics (numpy's default quantile).
pub(super) fn percentile_interval(replicates: &mut [f64], level: f64) -> (f64, f64) {
    replicates.sort_by(f64::total_cmp);
    let tail = (1.0 - level) / 2.0;
    (
        quantile_sorted(replicates, tail),
        quantile_sorted(replicates, 1.0 - tail),
    )
}

/// The `q`-quantile of sorted, non-empty data with linear interpolation
/// between order statistics (numpy's default, Hyndman & Fan type 7).
fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * q;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}
