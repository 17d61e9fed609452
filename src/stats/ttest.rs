//! Two-sample and paired t-tests, two-sided, as `scipy.stats.ttest_ind` and
//! `scipy.stats.ttest_rel`.

use super::summary::{sample_variance, sum_sq_dev};
use super::{Result, StatsError, is_constant, require_nonempty};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// Outcome of a t-test. The statistic is signed as `a - b` (first sample minus second).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TTest {
    pub statistic: f64,
    /// Degrees of freedom (fractional for Welch's test).
    pub df: f64,
    /// Two-sided p-value.
    pub p_value: f64,
}

impl TTest {
    /// A degenerate test: no statistic and no p-value.
    fn undefined(df: f64) -> Self {
        TTest {
            statistic: f64::NAN,
            df,
            p_value: f64::NAN,
        }
    }

    /// Builds the result from a statistic and its degrees of freedom.
    fn from_statistic(statistic: f64, df: f64) -> Self {
        TTest {
            statistic,
            df,
            p_value: two_sided_p(statistic, df),
        }
    }
}

/// Two-sided p-value `2 · P(T > |t|)` for Student's t with `df` degrees of freedom.
///
/// `NaN` when `t` is `NaN` or `df` is not positive; `0` when `|t|` is infinite.
pub(super) fn two_sided_p(t: f64, df: f64) -> f64 {
    if t.is_nan() || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if t.is_infinite() {
        return 0.0;
    }
    let dist = StudentsT::new(0.0, 1.0, df).expect("df > 0 and finite");
    (2.0 * dist.sf(t.abs())).min(1.0)
}

use super::summary::mean_or_nan as sample_mean;

/// Student's two-sample t-test assuming equal variances
/// (`scipy.stats.ttest_ind(a, b)`).
///
/// `t = (mean a - mean b) / √(s_p² (1/n_a + 1/n_b))` with the pooled variance
/// `s_p² = (SS_a + SS_b) / (n_a + n_b - 2)` and `df = n_a + n_b - 2`.
/// A group of one value is allowed (it adds nothing to the pooled variance).
///
/// Errors when either sample is empty. Degenerate (`NaN` statistic and p):
/// * `n_a + n_b < 3` (no degrees of freedom), as scipy;
/// * both samples constant (zero pooled variance). scipy agrees when all
///   values are identical; when the two constants differ scipy returns
///   `±inf` and `p = 0`, this function returns `NaN` because the data carry
///   no estimate of the variance.
pub fn student_t_test(a: &[f64], b: &[f64]) -> Result<TTest> {
    require_nonempty(a, "sample a")?;
    require_nonempty(b, "sample b")?;
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let df = na + nb - 2.0;
    if df < 1.0 || (is_constant(a) && is_constant(b)) {
        return Ok(TTest::undefined(df));
    }
    let pooled_var = (sum_sq_dev(a) + sum_sq_dev(b)) / df;
    let se = (pooled_var * (1.0 / na + 1.0 / nb)).sqrt();
    let t = (sample_mean(a) - sample_mean(b)) / se;
    Ok(TTest::from_statistic(t, df))
}

/// Welch's unequal-variance t-test (`scipy.stats.ttest_ind(a, b, equal_var=False)`).
///
/// `t = (mean a - mean b) / √(v_a/n_a + v_b/n_b)` with ddof = 1 variances and
/// the Welch–Satterthwaite degrees of freedom
/// `df = (v_a/n_a + v_b/n_b)² / ((v_a/n_a)²/(n_a-1) + (v_b/n_b)²/(n_b-1))`.
///
/// Errors when either sample is empty. Degenerate (`NaN` statistic, df and p):
/// * either sample has a single value (its variance is undefined), as scipy;
/// * both samples constant. As for [`student_t_test`], scipy returns `±inf`
///   and `p = 0` when the constants differ; this returns `NaN`.
///   (scipy also reports `df = 1` in its degenerate cases; this reports `NaN`.)
pub fn welch_t_test(a: &[f64], b: &[f64]) -> Result<TTest> {
    require_nonempty(a, "sample a")?;
    require_nonempty(b, "sample b")?;
    if a.len() < 2 || b.len() < 2 || (is_constant(a) && is_constant(b)) {
        return Ok(TTest::undefined(f64::NAN));
    }
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let va = sample_variance(a) / na; // squared standard error of mean a
    let vb = sample_variance(b) / nb;
    let df = (va + vb).powi(2) / (va.powi(2) / (na - 1.0) + vb.powi(2) / (nb - 1.0));
    let t = (sample_mean(a) - sample_mean(b)) / (va + vb).sqrt();
    Ok(TTest::from_statistic(t, df))
}

/// Paired t-test (`scipy.stats.ttest_rel(a, b)`): a one-sample t-test of the
/// differences `d_i = a_i - b_i` against zero,
/// `t = mean(d) / (s_d / √n)`, `df = n - 1`.
///
/// Errors when the samples are empty or differ in length. Degenerate (`NaN`
/// statistic and p):
/// * a single pair (`df = 0`), as scipy;
/// * constant differences (zero variance). scipy agrees when all differences
///   are equal to zero; otherwise scipy returns `±inf` and `p = 0`, this
///   returns `NaN`.
pub fn paired_t_test(a: &[f64], b: &[f64]) -> Result<TTest> {
    require_nonempty(a, "sample a")?;
    require_nonempty(b, "sample b")?;
    if a.len() != b.len() {
        return Err(StatsError::LengthMismatch {
            left: a.len(),
            right: b.len(),
        });
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len() as f64;
    let df = n - 1.0;
    if d.len() < 2 || is_constant(&d) {
        return Ok(TTest::undefined(df));
    }
    let t = sample_mean(&d) / (sample_variance(&d) / n).sqrt();
    Ok(TTest::from_statistic(t, df))
}
