//! The Mann–Whitney U test, two-sided, as `scipy.stats.mannwhitneyu(a, b)`.

use super::correlation::average_ranks;
use super::{Result, require_nonempty};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, Normal};

/// Largest smaller-sample size for which the exact null distribution is used (scipy's
/// `method="auto"`: exact unless both samples have more than 8 values, or there are ties).
pub const MANN_WHITNEY_EXACT_MAX: usize = 8;

/// How the p-value of a [`MannWhitney`] test was computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MannWhitneyMethod {
    /// The exact null distribution of U (no ties, the smaller sample at most
    /// [`MANN_WHITNEY_EXACT_MAX`] values).
    Exact,
    /// The normal approximation with tie and continuity corrections.
    Asymptotic,
}

/// Outcome of a Mann–Whitney U test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MannWhitney {
    /// U of the first sample `a`: the number of pairs `(a_i, b_j)` with `a_i > b_j`, ties
    /// counting one half (scipy's `statistic`). `U / (n_a n_b)` is `P(A > B) + ½ P(A = B)`.
    pub u: f64,
    /// Two-sided p-value.
    pub p_value: f64,
    pub method: MannWhitneyMethod,
}

/// The two-sided Mann–Whitney U test of `a` against `b`
/// (`scipy.stats.mannwhitneyu(a, b)`: `alternative="two-sided"`, `method="auto"`,
/// `use_continuity=True`).
///
/// With the average ranks `R` of the pooled sample, `U_a = Σ R(a_i) − n_a(n_a + 1)/2` and
/// `U_b = n_a n_b − U_a`. The p-value is `2 · P(U ≥ max(U_a, U_b))` under the null, clipped
/// to 1:
/// * **exact** when there are no ties and the smaller sample has at most
///   [`MANN_WHITNEY_EXACT_MAX`] values (scipy's rule: exact unless *both* samples have more
///   than 8). The null distribution of U is the coefficient list of the Gaussian binomial
///   `[n_a + n_b choose n_a]_q`, counted exactly in 128-bit integers. Should the count
///   overflow them (a smaller sample of 8 against more than about 200 000 values) the
///   normal approximation is used instead, and `method` says so.
/// * **asymptotic** otherwise: `z = (max(U_a, U_b) − n_a n_b/2 − ½) / σ` with the tie
///   correction `σ² = n_a n_b/12 · ((n + 1) − Σ (t³ − t)/(n(n − 1)))`, `t` running over the
///   sizes of the groups of tied values, and `p = 2 · (1 − Φ(z))`.
///
/// Errors when either sample is empty. `u` and `p` are `NaN` when the data contain `NaN`;
/// `p` is `NaN` when every value of both samples is the same (σ = 0: the data say nothing;
/// scipy returns `p = 1` there).
pub fn mann_whitney_u(a: &[f64], b: &[f64]) -> Result<MannWhitney> {
    require_nonempty(a, "sample a")?;
    require_nonempty(b, "sample b")?;
    let (na, nb) = (a.len(), b.len());
    let pooled: Vec<f64> = a.iter().chain(b).copied().collect();
    if pooled.iter().any(|x| x.is_nan()) {
        return Ok(MannWhitney {
            u: f64::NAN,
            p_value: f64::NAN,
            method: MannWhitneyMethod::Asymptotic,
        });
    }
    let ranks = average_ranks(&pooled);
    let (nfa, nfb) = (na as f64, nb as f64);
    let u_a = ranks[..na].iter().sum::<f64>() - nfa * (nfa + 1.0) / 2.0;
    let u_big = u_a.max(nfa * nfb - u_a);
    let ties = tie_sizes(&pooled);
    let exact = ties.iter().all(|&t| t == 1) && na.min(nb) <= MANN_WHITNEY_EXACT_MAX;
    if exact && let Some(counts) = u_counts(na.min(nb), na.max(nb)) {
        // Without ties U is an integer; P(U ≥ u) from the exact counts.
        let u = u_big.round() as usize;
        let total: i128 = counts.iter().sum();
        let upper: i128 = counts[u.min(counts.len())..].iter().sum();
        let p = (2.0 * (upper as f64 / total as f64)).min(1.0);
        return Ok(MannWhitney {
            u: u_a,
            p_value: p,
            method: MannWhitneyMethod::Exact,
        });
    }
    let n = nfa + nfb;
    let tie_term: f64 = ties.iter().map(|&t| (t as f64).powi(3) - t as f64).sum();
    let variance = nfa * nfb / 12.0 * ((n + 1.0) - tie_term / (n * (n - 1.0)));
    let p_value = if variance > 0.0 {
        let z = (u_big - nfa * nfb / 2.0 - 0.5) / variance.sqrt();
        let normal = Normal::standard();
        (2.0 * normal.sf(z)).min(1.0)
    } else {
        f64::NAN
    };
    Ok(MannWhitney {
        u: u_a,
        p_value,
        method: MannWhitneyMethod::Asymptotic,
    })
}

/// The sizes of the groups of equal values (1 for a value that is not tied).
fn tie_sizes(xs: &[f64]) -> Vec<usize> {
    let mut sorted = xs.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mut sizes = Vec::new();
    let mut start = 0;
    while start < sorted.len() {
        let end = start
            + sorted[start..]
                .iter()
                .take_while(|&&x| x == sorted[start])
                .count();
        sizes.push(end - start);
        start = end;
    }
    sizes
}

/// The number of arrangements of `m + n` distinct values into samples of `m` and `n` that
/// give each `U = 0, 1, …, m·n`: the coefficients of the Gaussian binomial
/// `∏_{i=1}^{m} (1 − q^{n+i}) / (1 − q^i)`. Built factor by factor, each intermediate
/// product is `[n + i choose i]_q`, a polynomial with non-negative integer coefficients.
/// `None` if a count would overflow `i128`.
fn u_counts(m: usize, n: usize) -> Option<Vec<i128>> {
    // Every count is at most the total C(m + n, m): check that it fits before allocating.
    (1..=m as i128).try_fold(1i128, |acc, k| Some(acc.checked_mul(n as i128 + k)? / k))?;
    let len = m.checked_mul(n)?.checked_add(1)?;
    let mut c = vec![0i128; len];
    c[0] = 1;
    for i in 1..=m {
        // Multiply by (1 − q^{n+i}), highest degree first so each term reads the old value.
        let shift = n + i;
        for k in (shift..len).rev() {
            c[k] = c[k].checked_sub(c[k - shift])?;
        }
        // Divide by (1 − q^i): a running sum with stride i.
        for k in i..len {
            c[k] = c[k].checked_add(c[k - i])?;
        }
    }
    Some(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_counts_are_binomial_and_symmetric() {
        for (m, n) in [(1, 1), (2, 3), (3, 3), (8, 12), (5, 40)] {
            let c = u_counts(m, n).unwrap();
            assert_eq!(c.len(), m * n + 1);
            let total: i128 = c.iter().sum();
            let binom = (1..=m as i128).fold(1i128, |acc, k| acc * (n as i128 + k) / k);
            assert_eq!(total, binom, "{m} {n}");
            assert!(
                c.iter().eq(c.iter().rev()),
                "{m} {n}: U is symmetric about mn/2"
            );
            assert!(c.iter().all(|&x| x > 0));
        }
        // m = 2, n = 2: U in 0..=4 with counts 1 1 2 1 1.
        assert_eq!(u_counts(2, 2).unwrap(), vec![1, 1, 2, 1, 1]);
    }

    #[test]
    fn exact_counts_overflow_is_detected() {
        // C(160, 60) ≈ 1e44 > i128::MAX ≈ 1.7e38; C(120, 60) ≈ 1e35 fits.
        assert!(u_counts(60, 100).is_none());
        assert!(u_counts(60, 60).is_some());
        // Refused before allocating 8 · 10^9 counts.
        assert!(u_counts(8, 1_000_000_000).is_none());
    }
}
