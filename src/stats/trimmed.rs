//! The interquartile mean (rliable's IQM) and its percentile bootstrap interval.

use super::resample::{check_config, percentile_interval, resample_into};
use super::summary::mean_or_nan;
use super::{BootstrapCi, BootstrapConfig, Result, require_nonempty};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// The interquartile mean: the mean of the middle 50 % of the values,
/// `scipy.stats.trim_mean(xs, 0.25)` (what rliable's `aggregate_iqm` computes).
///
/// With `n` values sorted, `k = ⌊0.25 n⌋` are cut from each end and the mean of the
/// remaining `n − 2k` is returned. No fractional weights: when `n` is not a multiple of 4
/// the kept middle is a little more than half (n = 5, 6, 7 keep 3, 4, 5 values), and for
/// `n ≤ 3` nothing is cut, so the IQM is the mean.
///
/// Errors when `xs` is empty; `NaN` when it contains `NaN`.
pub fn interquartile_mean(xs: &[f64]) -> Result<f64> {
    require_nonempty(xs, "sample")?;
    Ok(iqm(xs, &mut Vec::new()))
}

/// [`interquartile_mean`] with a reusable buffer for the sorted values.
fn iqm(xs: &[f64], sorted: &mut Vec<f64>) -> f64 {
    if xs.iter().any(|x| x.is_nan()) {
        return f64::NAN;
    }
    sorted.clear();
    sorted.extend_from_slice(xs);
    sorted.sort_by(f64::total_cmp);
    let cut = xs.len() / 4;
    mean_or_nan(&sorted[cut..xs.len() - cut])
}

/// Percentile bootstrap confidence interval of [`interquartile_mean`].
///
/// Each of the `B = config.resamples` replicates draws `|xs|` values from `xs` uniformly with
/// replacement and records their IQM; the interval is the `(1 - level)/2` and
/// `(1 + level)/2` quantiles of the replicates, interpolated linearly (numpy's default). The
/// generator is `Pcg64Mcg::seed_from_u64(config.seed)`.
///
/// Errors when `xs` is empty, `resamples == 0`, or `level` is not in (0, 1). `lower` and
/// `upper` are `NaN` for a single value (every resample would repeat it) or when the data
/// contain `NaN`.
pub fn interquartile_mean_ci(xs: &[f64], config: BootstrapConfig) -> Result<BootstrapCi> {
    require_nonempty(xs, "sample")?;
    check_config(&config)?;
    let mut sorted = Vec::with_capacity(xs.len());
    let mut ci = BootstrapCi {
        estimate: iqm(xs, &mut sorted),
        lower: f64::NAN,
        upper: f64::NAN,
        level: config.level,
        resamples: config.resamples,
    };
    if xs.len() < 2 || ci.estimate.is_nan() {
        return Ok(ci);
    }
    let mut rng = Pcg64Mcg::seed_from_u64(config.seed);
    let mut resample = Vec::with_capacity(xs.len());
    let mut replicates: Vec<f64> = (0..config.resamples)
        .map(|_| {
            resample_into(&mut rng, xs, &mut resample);
            iqm(&resample, &mut sorted)
        })
        .collect();
    (ci.lower, ci.upper) = percentile_interval(&mut replicates, config.level);
    Ok(ci)
}
