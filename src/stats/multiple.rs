//! Holm–Bonferroni adjustment across comparisons, and the per-comparison verdict.

use super::{Result, StatsError, require_nonempty};
use serde::{Deserialize, Serialize};

/// Significance level of the verdicts, as in the paper.
pub const ALPHA: f64 = 0.05;

/// Holm–Bonferroni step-down adjusted p-values, in the order of the input.
///
/// With the `m` non-NaN p-values sorted ascending, `p_(1) ≤ … ≤ p_(m)`, the
/// adjusted value of `p_(i)` is `max_{j ≤ i} min(1, (m - j + 1) · p_(j))`:
/// the running maximum keeps the adjusted values in the same order as the raw
/// ones. This is `statsmodels.stats.multitest.multipletests(method="holm")`.
///
/// `NaN` inputs (degenerate tests) stay `NaN` and do not count towards `m`.
/// Errors on a p-value that is neither `NaN` nor in `[0, 1]`. An empty input
/// gives an empty output.
pub fn holm_adjust(p_values: &[f64]) -> Result<Vec<f64>> {
    if let Some(&bad) = p_values
        .iter()
        .find(|p| !p.is_nan() && !(0.0..=1.0).contains(*p))
    {
        return Err(StatsError::InvalidPValue(bad));
    }
    // Indices of the usable p-values, smallest p first (stable for ties).
    let mut order: Vec<usize> = (0..p_values.len())
        .filter(|&i| !p_values[i].is_nan())
        .collect();
    order.sort_by(|&i, &j| p_values[i].total_cmp(&p_values[j]));
    let m = order.len();

    let mut adjusted = vec![f64::NAN; p_values.len()];
    let mut running_max: f64 = 0.0;
    for (rank, &i) in order.iter().enumerate() {
        let scaled = ((m - rank) as f64 * p_values[i]).min(1.0);
        running_max = running_max.max(scaled);
        adjusted[i] = running_max;
    }
    Ok(adjusted)
}

/// Outcome of one G-versus-L comparison. Higher scores are better.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Verdict {
    /// Training in the noisy environment (G) ends significantly higher.
    GBetter,
    /// Training in the target environment (L) ends significantly higher.
    LBetter,
    /// The difference is not significant at the given level.
    NoDifference,
    /// The test was degenerate (p-value `NaN`), so no verdict can be given.
    Undetermined,
}

/// The verdict of a comparison from the final-point scores of G and L and the
/// (Holm-adjusted) p-value of their test: significant when `p < alpha`, with
/// the direction given by the sign of `mean(g) - mean(l)`. Use [`ALPHA`] for
/// the paper's 0.05.
///
/// `p = NaN` gives [`Verdict::Undetermined`]. Errors when a sample is empty,
/// the p-value is outside `[0, 1]`, or `alpha` is not in (0, 1).
pub fn verdict(g: &[f64], l: &[f64], p_adjusted: f64, alpha: f64) -> Result<Verdict> {
    require_nonempty(g, "sample g")?;
    require_nonempty(l, "sample l")?;
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(StatsError::InvalidParameter("alpha must be in (0, 1)"));
    }
    if p_adjusted.is_nan() {
        return Ok(Verdict::Undetermined);
    }
    if !(0.0..=1.0).contains(&p_adjusted) {
        return Err(StatsError::InvalidPValue(p_adjusted));
    }
    let diff = super::summary::mean_or_nan(g) - super::summary::mean_or_nan(l);
    Ok(if p_adjusted >= alpha || diff == 0.0 {
        Verdict::NoDifference
    } else if diff > 0.0 {
        Verdict::GBetter
    } else {
        Verdict::LBetter
    })
}

/// The verdict of a rank test: significant when `p_adjusted < alpha`, G better when
/// `P(G > L) > ½` ([`super::probability_of_improvement`]), L better when it is below ½.
/// The non-parametric counterpart of [`verdict`], whose direction is the sign of the
/// difference of means (the two can disagree on skewed or bimodal data).
///
/// `p = NaN` or `P(G > L) = NaN` gives [`Verdict::Undetermined`]. Errors when the p-value
/// is outside `[0, 1]` or `alpha` is not in (0, 1).
pub fn rank_verdict(p_improvement: f64, p_adjusted: f64, alpha: f64) -> Result<Verdict> {
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(StatsError::InvalidParameter("alpha must be in (0, 1)"));
    }
    if p_adjusted.is_nan() || p_improvement.is_nan() {
        return Ok(Verdict::Undetermined);
    }
    if !(0.0..=1.0).contains(&p_adjusted) {
        return Err(StatsError::InvalidPValue(p_adjusted));
    }
    Ok(if p_adjusted >= alpha || p_improvement == 0.5 {
        Verdict::NoDifference
    } else if p_improvement > 0.5 {
        Verdict::GBetter
    } else {
        Verdict::LBetter
    })
}
