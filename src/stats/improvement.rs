//! The probability of improvement P(G > L) (Agarwal et al. 2021, rliable) and its
//! percentile bootstrap interval.

use super::resample::{check_config, percentile_interval, resample_into};
use super::{BootstrapCi, BootstrapConfig, Result, require_nonempty};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// `P(G > L) = P(X > Y) + ½ P(X = Y)` for `X` drawn from `g` and `Y` from `l`, each
/// uniformly: the share of the `|g| · |l|` pairs in which the G value is higher, a tie
/// counting one half (rliable's `probability_of_improvement` for one task). It equals the
/// Mann–Whitney `U` of `g` divided by `|g| · |l|`; it is counted on the two sorted samples
/// in `O(n log n)`.
///
/// 1 when every G value beats every L value, ½ for identical samples, 0 for the reverse.
/// Errors when a sample is empty; `NaN` when the data contain `NaN`.
pub fn probability_of_improvement(g: &[f64], l: &[f64]) -> Result<f64> {
    require_nonempty(g, "sample g")?;
    require_nonempty(l, "sample l")?;
    Ok(improvement(g, l, &mut Sorted::default()))
}

/// Sorted copies of the two samples, kept between the resamples of a bootstrap.
#[derive(Default)]
struct Sorted {
    g: Vec<f64>,
    l: Vec<f64>,
}

/// [`probability_of_improvement`]: both samples sorted, then one merge walk counts, for each
/// G value, the L values below it and those equal to it.
fn improvement(g: &[f64], l: &[f64], sorted: &mut Sorted) -> f64 {
    if g.iter().chain(l).any(|x| x.is_nan()) {
        return f64::NAN;
    }
    for (from, to) in [(g, &mut sorted.g), (l, &mut sorted.l)] {
        to.clear();
        to.extend_from_slice(from);
        to.sort_unstable_by(f64::total_cmp);
    }
    let ls = &sorted.l;
    // below: L values < x; not_above: L values <= x (both only grow as x grows).
    let (mut below, mut not_above) = (0usize, 0usize);
    let mut twice_u: u64 = 0;
    for &x in &sorted.g {
        while below < ls.len() && ls[below] < x {
            below += 1;
        }
        not_above = not_above.max(below);
        while not_above < ls.len() && ls[not_above] <= x {
            not_above += 1;
        }
        twice_u += (2 * below + (not_above - below)) as u64;
    }
    twice_u as f64 / (2.0 * g.len() as f64 * l.len() as f64)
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
    let mut sorted = Sorted::default();
    let mut ci = BootstrapCi {
        estimate: improvement(g, l, &mut sorted),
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
            improvement(&rg, &rl, &mut sorted)
        })
        .collect();
    (ci.lower, ci.upper) = percentile_interval(&mut replicates, config.level);
    Ok(ci)
}
