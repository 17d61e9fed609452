//! The probability of improvement P(G > L) (Agarwal et al. 2021, rliable) and its
//! percentile bootstrap interval.

use super::correlation::average_ranks;
use super::resample::{check_config, percentile_interval, resample_into};
use super::{BootstrapCi, BootstrapConfig, Result, require_nonempty};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// `P(G > L) = P(X > Y) + ½ P(X = Y)` for `X` drawn from `g` and `Y` from `l`, each
/// uniformly: the share of the `|g| · |l|` pairs in which the G value is higher, a tie
/// counting one half (rliable's `probability_of_improvement` for one task). It equals the
/// Mann–Whitney `U` of `g` divided by `|g| · |l|`, and is computed that way, from the
/// average ranks of the pooled sample, in `O(n log n)`.
///
/// 1 when every G value beats every L value, ½ for identical samples, 0 for the reverse.
/// Errors when a sample is empty; `NaN` when the data contain `NaN`.
pub fn probability_of_improvement(g: &[f64], l: &[f64]) -> Result<f64> {
    require_nonempty(g, "sample g")?;
    require_nonempty(l, "sample l")?;
    Ok(improvement(g, l, &mut Vec::new()))
}

/// [`probability_of_improvement`] with a reusable buffer for the pooled sample.
fn improvement(g: &[f64], l: &[f64], pooled: &mut Vec<f64>) -> f64 {
    pooled.clear();
    pooled.extend_from_slice(g);
    pooled.extend_from_slice(l);
    if pooled.iter().any(|x| x.is_nan()) {
        return f64::NAN;
    }
    let (ng, nl) = (g.len() as f64, l.len() as f64);
    let u_g = average_ranks(pooled)[..g.len()].iter().sum::<f64>() - ng * (ng + 1.0) / 2.0;
    u_g / (ng * nl)
}

/// Percentile bootstrap confidence interval of [`probability_of_improvement`].
///
/// Each of the `B = config.resamples` replicates draws `|g|` values from `g` and,
/// independently, `|l|` values from `l`, uniformly with replacement (G and L are
/// independent samples: seeds are not paired here), and records `P(G > L)` of the two
/// resamples. The interval is the `(1 - level)/2` and `(1 + level)/2` quantiles of the B
/// replicates, interpolated linearly (numpy's default). The generator is
/// `Pcg64Mcg::seed_from_u64(config.seed)`: a pure function of the data and the config.
///
/// Errors when a sample is empty, `resamples == 0`, or `level` is not in (0, 1). `lower` and
/// `upper` are `NaN` when either side has a single value (every resample would repeat it)
/// or the data contain `NaN`.
pub fn probability_of_improvement_ci(
    g: &[f64],
    l: &[f64],
    config: BootstrapConfig,
) -> Result<BootstrapCi> {
    require_nonempty(g, "sample g")?;
    require_nonempty(l, "sample l")?;
    check_config(&config)?;
    let mut pooled = Vec::with_capacity(g.len() + l.len());
    let mut ci = BootstrapCi {
        estimate: improvement(g, l, &mut pooled),
        lower: f64::NAN,
        upper: f64::NAN,
        level: config.level,
        resamples: config.resamples,
    };
    if g.len() < 2 || l.len() < 2 || ci.estimate.is_nan() {
        return Ok(ci);
    }
    let mut rng = Pcg64Mcg::seed_from_u64(config.seed);
    let (mut rg, mut rl) = (Vec::with_capacity(g.len()), Vec::with_capacity(l.len()));
    let mut replicates: Vec<f64> = (0..config.resamples)
        .map(|_| {
            resample_into(&mut rng, g, &mut rg);
            resample_into(&mut rng, l, &mut rl);
            improvement(&rg, &rl, &mut pooled)
        })
        .collect();
    (ci.lower, ci.upper) = percentile_interval(&mut replicates, config.level);
    Ok(ci)
}
