//! Means and standard errors of samples and of sets of learning curves.

use super::{Result, StatsError, is_constant, require_nonempty};
use serde::{Deserialize, Serialize};

/// Arithmetic mean of a non-empty sample.
pub fn mean(xs: &[f64]) -> Result<f64> {
    require_nonempty(xs, "sample")?;
    Ok(mean_or_nan(xs))
}

/// The mean where an empty sample is degenerate data rather than an error: NaN when empty.
/// The one place the project sums and divides (every other mean calls it or [`mean`]).
pub fn mean_or_nan(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Sum of squared deviations from the mean, `Σ (x - mean)²`.
///
/// Exactly zero for a constant sample (see [`is_constant`]).
pub(super) fn sum_sq_dev(xs: &[f64]) -> f64 {
    if is_constant(xs) {
        return 0.0;
    }
    let m = mean_or_nan(xs);
    xs.iter().map(|&x| (x - m) * (x - m)).sum()
}

/// Unbiased sample variance (ddof = 1). `NaN` for fewer than two values.
pub(super) fn sample_variance(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return f64::NAN;
    }
    sum_sq_dev(xs) / (xs.len() - 1) as f64
}

/// Standard error of the mean, `s / √n` with the ddof = 1 standard deviation
/// `s` (as `scipy.stats.sem`).
///
/// `NaN` for a single value (as scipy); an error for an empty sample.
pub fn sem(xs: &[f64]) -> Result<f64> {
    require_nonempty(xs, "sample")?;
    Ok((sample_variance(xs) / xs.len() as f64).sqrt())
}

/// Mean, standard error of the mean and sample size of one sample
/// (e.g. the scores of all seeds at one point of a learning curve).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSem {
    pub mean: f64,
    /// `NaN` when `n == 1`.
    pub sem: f64,
    pub n: usize,
}

/// [`mean`] and [`sem`] of a non-empty sample together.
pub fn mean_sem(xs: &[f64]) -> Result<MeanSem> {
    Ok(MeanSem {
        mean: mean(xs)?,
        sem: sem(xs)?,
        n: xs.len(),
    })
}

/// Point-wise mean and SEM of a set of curves (one curve per seed, one value
/// per evaluation block): element `i` of the result summarises point `i`
/// across all curves.
///
/// Errors when there are no curves, or when the curves differ in length.
/// Curves of length zero give an empty result.
pub fn curve_mean_sem<C: AsRef<[f64]>>(curves: &[C]) -> Result<Vec<MeanSem>> {
    let first = curves.first().ok_or(StatsError::Empty { what: "curves" })?;
    let len = first.as_ref().len();
    for (index, curve) in curves.iter().enumerate() {
        let found = curve.as_ref().len();
        if found != len {
            return Err(StatsError::CurveLength {
                index,
                expected: len,
                found,
            });
        }
    }
    (0..len)
        .map(|i| {
            let column: Vec<f64> = curves.iter().map(|c| c.as_ref()[i]).collect();
            mean_sem(&column)
        })
        .collect()
}
