//! The share of a sample above a threshold (the share of seeds that won, given the
//! threshold that separates a won block from a lost one).

use super::{Result, require_nonempty};

/// The fraction of the values strictly above `threshold`, in [0, 1].
///
/// Errors when `xs` is empty; `NaN` when `xs` contains `NaN` or `threshold` is `NaN`.
pub fn share_above(xs: &[f64], threshold: f64) -> Result<f64> {
    require_nonempty(xs, "sample")?;
    if threshold.is_nan() || xs.iter().any(|x| x.is_nan()) {
        return Ok(f64::NAN);
    }
    let above = xs.iter().filter(|&&x| x > threshold).count();
    Ok(above as f64 / xs.len() as f64)
}
