//! Effect size (Hedges' g) and a bootstrap confidence interval of the
//! difference of means.

use super::resample::{check_config, percentile_interval};
use super::summary::sum_sq_dev;
use super::{Result, is_constant, require_nonempty};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use super::summary::mean_or_nan as sample_mean;

/// Hedges' g of `a` against `b`: Cohen's d with the pooled standard deviation,
/// times the small-sample bias correction,
///
/// `d = (mean a - mean b) / s_p`, `s_p = √((SS_a + SS_b) / (n_a + n_b - 2))`,
/// `g = d · (1 - 3 / (4 (n_a + n_b) - 9))`.
///
/// The correction is the usual approximation `1 - 3/(4·df - 1)` of the exact
/// gamma-function factor (Hedges & Olkin 1985); it differs from it by less
/// than 0.1% once `df ≥ 10`.
///
/// Errors when either sample is empty. `NaN` when `n_a + n_b < 3` or both
/// samples are constant (zero pooled standard deviation).
pub fn hedges_g(a: &[f64], b: &[f64]) -> Result<f64> {
    require_nonempty(a, "sample a")?;
    require_nonempty(b, "sample b")?;
    let n = (a.len() + b.len()) as f64;
    let df = n - 2.0;
    if df < 1.0 || (is_constant(a) && is_constant(b)) {
        return Ok(f64::NAN);
    }
    let pooled_sd = ((sum_sq_dev(a) + sum_sq_dev(b)) / df).sqrt();
    let d = (sample_mean(a) - sample_mean(b)) / pooled_sd;
    let correction = 1.0 - 3.0 / (4.0 * n - 9.0);
    Ok(d * correction)
}

/// Settings of [`bootstrap_mean_diff_ci`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BootstrapConfig {
    /// Number of bootstrap resamples B.
    pub resamples: usize,
    /// Coverage of the interval, in (0, 1).
    pub level: f64,
    /// Seed of the `Pcg64Mcg` generator; the same seed gives the same interval.
    pub seed: u64,
}

impl BootstrapConfig {
    /// B = 2000 resamples, a 95% interval, and the given seed.
    pub fn new(seed: u64) -> Self {
        BootstrapConfig {
            resamples: 2000,
            level: 0.95,
            seed,
        }
    }
}

/// A bootstrap percentile confidence interval of a statistic: of `mean(g) - mean(l)`
/// ([`bootstrap_mean_diff_ci`]), of `P(G > L)` ([`super::probability_of_improvement_ci`]),
/// of an interquartile mean ([`super::interquartile_mean_ci`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BootstrapCi {
    /// The statistic of the observed data (e.g. the difference `mean(g) - mean(l)`).
    pub estimate: f64,
    pub lower: f64,
    pub upper: f64,
    pub level: f64,
    pub resamples: usize,
}

/// Percentile bootstrap confidence interval of `mean(g) - mean(l)`.
///
/// Each of the `B = config.resamples` replicates draws `|g|` values from `g`
/// and, independently, `|l|` values from `l`, uniformly with replacement, and
/// records the difference of the two resample means. The interval is the
/// `(1 - level)/2` and `(1 + level)/2` quantiles of the B replicates, with
/// linear interpolation between order statistics (numpy's default quantile).
/// The generator is `Pcg64Mcg::seed_from_u64(config.seed)`, so the result is
/// a pure function of the data and the config.
///
/// Errors when a sample is empty, `resamples == 0`, or `level` is not in
/// (0, 1). `lower` and `upper` are `NaN` when either group has a single value
/// (every resample would repeat it, giving a spurious zero-width interval
/// for that group) or the data contain `NaN`.
pub fn bootstrap_mean_diff_ci(
    g: &[f64],
    l: &[f64],
    config: BootstrapConfig,
) -> Result<BootstrapCi> {
    require_nonempty(g, "sample g")?;
    require_nonempty(l, "sample l")?;
    check_config(&config)?;
    let mut ci = BootstrapCi {
        estimate: sample_mean(g) - sample_mean(l),
        lower: f64::NAN,
        upper: f64::NAN,
        level: config.level,
        resamples: config.resamples,
    };
    let has_nan = g.iter().chain(l).any(|x| x.is_nan());
    if g.len() < 2 || l.len() < 2 || has_nan {
        return Ok(ci);
    }

    let mut rng = Pcg64Mcg::seed_from_u64(config.seed);
    let mut resample_mean = |xs: &[f64]| {
        let total: f64 = (0..xs.len())
            .map(|_| xs[rng.random_range(0..xs.len())])
            .sum();
        total / xs.len() as f64
    };
    let mut diffs: Vec<f64> = (0..config.resamples)
        .map(|_| resample_mean(g) - resample_mean(l))
        .collect();
    (ci.lower, ci.upper) = percentile_interval(&mut diffs, config.level);
    Ok(ci)
}
