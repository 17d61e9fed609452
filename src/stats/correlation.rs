//! Spearman rank correlation, as `scipy.stats.spearmanr`.

use super::ttest::two_sided_p;
use super::{Result, StatsError, is_constant, require_nonempty};
use serde::{Deserialize, Serialize};

/// Spearman's rank correlation and its two-sided p-value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spearman {
    pub rho: f64,
    pub p_value: f64,
    /// Number of (x, y) pairs.
    pub n: usize,
}

/// Ranks `1..=n` of the values, ties getting the average of the ranks they
/// span (`scipy.stats.rankdata(method="average")`). Values are compared with
/// `f64::total_cmp`.
pub fn average_ranks(xs: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..xs.len()).collect();
    order.sort_by(|&i, &j| xs[i].total_cmp(&xs[j]));
    let mut ranks = vec![0.0; xs.len()];
    let mut start = 0;
    while start < order.len() {
        // order[start..end] is a run of equal values, at 0-based positions start..end.
        let mut end = start + 1;
        while end < order.len() && xs[order[end]] == xs[order[start]] {
            end += 1;
        }
        let average_rank = (start + end + 1) as f64 / 2.0; // mean of start+1 ..= end
        for &i in &order[start..end] {
            ranks[i] = average_rank;
        }
        start = end;
    }
    ranks
}

/// Pearson correlation of two equal-length samples, clamped to [-1, 1].
fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (&a, &b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    (sxy / (sxx * syy).sqrt()).clamp(-1.0, 1.0)
}

/// Spearman's rho (the Pearson correlation of the average ranks) with the
/// two-sided p-value from the t approximation that scipy uses:
/// `t = rho · √((n - 2) / ((1 + rho)(1 - rho)))` on `n - 2` degrees of freedom.
///
/// Errors when the inputs are empty or differ in length. Degenerate cases, as
/// scipy: fewer than two pairs, a constant input, or a `NaN` in the data give
/// `rho = p = NaN`; two pairs give `rho = ±1` and `p = NaN`. A perfect rank
/// correlation with `n > 2` gives `p = 0`, as scipy does (the t
/// approximation is crude for very small n).
pub fn spearman(x: &[f64], y: &[f64]) -> Result<Spearman> {
    require_nonempty(x, "sample x")?;
    require_nonempty(y, "sample y")?;
    if x.len() != y.len() {
        return Err(StatsError::LengthMismatch {
            left: x.len(),
            right: y.len(),
        });
    }
    let n = x.len();
    let has_nan = x.iter().chain(y).any(|v| v.is_nan());
    if n < 2 || has_nan || is_constant(x) || is_constant(y) {
        return Ok(Spearman {
            rho: f64::NAN,
            p_value: f64::NAN,
            n,
        });
    }
    let rho = pearson(&average_ranks(x), &average_ranks(y));
    let df = n as f64 - 2.0;
    let t = rho * (df / ((1.0 + rho) * (1.0 - rho))).max(0.0).sqrt();
    Ok(Spearman {
        rho,
        p_value: two_sided_p(t, df),
        n,
    })
}
