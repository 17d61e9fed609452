//! Checks `indoor_core::stats` against scipy reference values
//! (tests/fixtures/stats/*.json, made by make_fixtures.py; null = NaN) and
//! checks the degenerate cases, errors and bootstrap determinism.

use indoor_core::stats::{self, BootstrapConfig, StatsError, Verdict};
use serde::Deserialize;
use std::path::PathBuf;

// ------------------------------------------------------------------ helpers

fn load<T: for<'de> Deserialize<'de>>(file: &str) -> T {
    let path: PathBuf = [env!("CARGO_MANIFEST_DIR"), "fixtures", "stats", file]
        .iter()
        .collect();
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// JSON null stands for NaN.
fn nan_of(x: Option<f64>) -> f64 {
    x.unwrap_or(f64::NAN)
}

fn nans_of(xs: &[Option<f64>]) -> Vec<f64> {
    xs.iter().map(|&x| nan_of(x)).collect()
}

/// Statistics: 1e-10 relative (absolute 1e-12 near zero). NaN must match NaN.
fn assert_close(what: &str, got: f64, want: Option<f64>) {
    let want = nan_of(want);
    if want.is_nan() {
        assert!(got.is_nan(), "{what}: got {got}, want NaN");
        return;
    }
    let tol = 1e-10 * want.abs().max(1e-2);
    assert!((got - want).abs() <= tol, "{what}: got {got}, want {want}");
}

/// p-values: 1e-9 absolute. NaN must match NaN.
fn assert_p(what: &str, got: f64, want: Option<f64>) {
    let want = nan_of(want);
    if want.is_nan() {
        assert!(got.is_nan(), "{what}: got {got}, want NaN");
        return;
    }
    assert!((got - want).abs() <= 1e-9, "{what}: got {got}, want {want}");
}

// ----------------------------------------------------------------- fixtures

#[derive(Deserialize)]
struct TestRef {
    statistic: Option<f64>,
    df: Option<f64>,
    p: Option<f64>,
}

fn assert_test(what: &str, got: stats::TTest, want: &TestRef) {
    assert_close(&format!("{what} statistic"), got.statistic, want.statistic);
    assert_close(&format!("{what} df"), got.df, want.df);
    assert_p(&format!("{what} p"), got.p_value, want.p);
}

#[derive(Deserialize)]
struct TwoSample {
    name: String,
    a: Vec<f64>,
    b: Vec<f64>,
    mean_a: Option<f64>,
    sem_a: Option<f64>,
    mean_b: Option<f64>,
    sem_b: Option<f64>,
    student: TestRef,
    welch: TestRef,
    hedges_g: Option<f64>,
}

#[test]
fn two_sample_tests_match_scipy() {
    let cases: Vec<TwoSample> = load("two_sample.json");
    assert!(cases.len() >= 8);
    for c in &cases {
        let n = &c.name;
        assert_close(&format!("{n} mean a"), stats::mean(&c.a).unwrap(), c.mean_a);
        assert_close(&format!("{n} mean b"), stats::mean(&c.b).unwrap(), c.mean_b);
        assert_close(&format!("{n} sem a"), stats::sem(&c.a).unwrap(), c.sem_a);
        assert_close(&format!("{n} sem b"), stats::sem(&c.b).unwrap(), c.sem_b);
        assert_test(
            &format!("{n} student"),
            stats::student_t_test(&c.a, &c.b).unwrap(),
            &c.student,
        );
        assert_test(
            &format!("{n} welch"),
            stats::welch_t_test(&c.a, &c.b).unwrap(),
            &c.welch,
        );
        assert_close(
            &format!("{n} hedges g"),
            stats::hedges_g(&c.a, &c.b).unwrap(),
            c.hedges_g,
        );
    }
}

#[test]
fn tiny_p_values_are_accurate_relatively_too() {
    // The 1e-9 absolute tolerance says nothing about p ~ 1e-17; check those relatively.
    let cases: Vec<TwoSample> = load("two_sample.json");
    let c = cases.iter().find(|c| c.name == "clear_difference").unwrap();
    let rel = |got: f64, want: f64| (got - want).abs() / want;
    let st = stats::student_t_test(&c.a, &c.b).unwrap();
    let we = stats::welch_t_test(&c.a, &c.b).unwrap();
    assert!(
        rel(st.p_value, c.student.p.unwrap()) < 1e-6,
        "{}",
        st.p_value
    );
    assert!(rel(we.p_value, c.welch.p.unwrap()) < 1e-6, "{}", we.p_value);
}

#[derive(Deserialize)]
struct Paired {
    name: String,
    a: Vec<f64>,
    b: Vec<f64>,
    #[serde(flatten)]
    result: TestRef,
}

#[test]
fn paired_test_matches_scipy() {
    let cases: Vec<Paired> = load("paired.json");
    assert!(cases.len() >= 4);
    for c in &cases {
        assert_test(
            &c.name,
            stats::paired_t_test(&c.a, &c.b).unwrap(),
            &c.result,
        );
    }
}

#[derive(Deserialize)]
struct SpearmanRef {
    name: String,
    x: Vec<f64>,
    y: Vec<f64>,
    ranks_x: Vec<f64>,
    rho: Option<f64>,
    p: Option<f64>,
}

#[test]
fn spearman_matches_scipy() {
    let cases: Vec<SpearmanRef> = load("spearman.json");
    assert!(cases.len() >= 6);
    for c in &cases {
        assert_eq!(stats::average_ranks(&c.x), c.ranks_x, "{} ranks", c.name);
        let r = stats::spearman(&c.x, &c.y).unwrap();
        assert_eq!(r.n, c.x.len());
        assert_close(&format!("{} rho", c.name), r.rho, c.rho);
        assert_p(&format!("{} p", c.name), r.p_value, c.p);
    }
}

#[derive(Deserialize)]
struct HolmRef {
    name: String,
    p: Vec<Option<f64>>,
    adjusted: Vec<Option<f64>>,
}

#[test]
fn holm_matches_reference() {
    let cases: Vec<HolmRef> = load("holm.json");
    for c in &cases {
        let got = stats::holm_adjust(&nans_of(&c.p)).unwrap();
        assert_eq!(got.len(), c.p.len());
        for (i, (&g, &w)) in got.iter().zip(&c.adjusted).enumerate() {
            assert_close(&format!("{} [{i}]", c.name), g, w);
        }
    }
}

#[derive(Deserialize)]
struct CurvesRef {
    curves: Vec<Vec<f64>>,
    mean: Vec<Option<f64>>,
    sem: Vec<Option<f64>>,
}

#[test]
fn curve_mean_sem_matches_numpy() {
    let c: CurvesRef = load("curves.json");
    let got = stats::curve_mean_sem(&c.curves).unwrap();
    assert_eq!(got.len(), c.mean.len());
    for (i, point) in got.iter().enumerate() {
        assert_eq!(point.n, c.curves.len());
        assert_close(&format!("mean[{i}]"), point.mean, c.mean[i]);
        assert_close(&format!("sem[{i}]"), point.sem, c.sem[i]);
    }
}

// ------------------------------------------------------- degenerate cases

#[test]
fn zero_variance_gives_nan_never_zero_p() {
    // scipy gives NaN for identical values; for two different constants it
    // gives ±inf and p = 0, which we deliberately report as NaN too.
    for (a, b) in [([3.0; 4], [3.0; 4]), ([1.0; 4], [2.0; 4])] {
        for t in [
            stats::student_t_test(&a, &b).unwrap(),
            stats::welch_t_test(&a, &b).unwrap(),
        ] {
            assert!(
                t.statistic.is_nan() && t.p_value.is_nan(),
                "{a:?} {b:?}: {t:?}"
            );
        }
        assert!(stats::hedges_g(&a, &b).unwrap().is_nan());
    }
    // Constant but non-zero paired differences.
    let t = stats::paired_t_test(&[2.0, 3.0, 4.0], &[1.0, 2.0, 3.0]).unwrap();
    assert!(t.statistic.is_nan() && t.p_value.is_nan(), "{t:?}");
    // Values like 0.1 whose computed mean is not exactly 0.1 are still constant.
    let t = stats::student_t_test(&[0.1; 7], &[0.1; 5]).unwrap();
    assert!(t.p_value.is_nan(), "{t:?}");
}

#[test]
fn one_sample_per_group_gives_nan() {
    let t = stats::student_t_test(&[1.0], &[2.0]).unwrap();
    assert!(
        t.statistic.is_nan() && t.p_value.is_nan() && t.df == 0.0,
        "{t:?}"
    );
    let t = stats::welch_t_test(&[1.0], &[2.0, 3.0]).unwrap();
    assert!(t.statistic.is_nan() && t.p_value.is_nan(), "{t:?}");
    assert!(stats::hedges_g(&[1.0], &[2.0]).unwrap().is_nan());
    assert!(stats::sem(&[1.0]).unwrap().is_nan());
    let ms = stats::mean_sem(&[4.0]).unwrap();
    assert_eq!((ms.mean, ms.n), (4.0, 1));
    assert!(ms.sem.is_nan());
    let r = stats::spearman(&[1.0], &[2.0]).unwrap();
    assert!(r.rho.is_nan() && r.p_value.is_nan());
    let ci = stats::bootstrap_mean_diff_ci(&[1.0], &[0.0, 1.0], BootstrapConfig::new(1)).unwrap();
    assert_eq!(ci.estimate, 0.5);
    assert!(ci.lower.is_nan() && ci.upper.is_nan());
}

#[test]
fn nan_in_data_propagates() {
    let a = [1.0, f64::NAN, 3.0];
    let b = [1.0, 2.0, 4.0];
    assert!(stats::student_t_test(&a, &b).unwrap().p_value.is_nan());
    assert!(stats::welch_t_test(&a, &b).unwrap().p_value.is_nan());
    assert!(stats::paired_t_test(&a, &b).unwrap().p_value.is_nan());
    assert!(stats::spearman(&a, &b).unwrap().p_value.is_nan());
    assert!(stats::hedges_g(&a, &b).unwrap().is_nan());
    let ci = stats::bootstrap_mean_diff_ci(&a, &b, BootstrapConfig::new(1)).unwrap();
    assert!(ci.lower.is_nan() && ci.upper.is_nan());
}

#[test]
fn structural_errors_are_typed() {
    let empty: [f64; 0] = [];
    let x = [1.0, 2.0];
    assert!(matches!(stats::mean(&empty), Err(StatsError::Empty { .. })));
    assert!(matches!(stats::sem(&empty), Err(StatsError::Empty { .. })));
    assert!(matches!(
        stats::student_t_test(&empty, &x),
        Err(StatsError::Empty { .. })
    ));
    assert!(matches!(
        stats::welch_t_test(&x, &empty),
        Err(StatsError::Empty { .. })
    ));
    assert!(matches!(
        stats::hedges_g(&empty, &x),
        Err(StatsError::Empty { .. })
    ));
    assert!(matches!(
        stats::spearman(&empty, &empty),
        Err(StatsError::Empty { .. })
    ));
    assert!(matches!(
        stats::paired_t_test(&x, &[1.0]),
        Err(StatsError::LengthMismatch { left: 2, right: 1 })
    ));
    assert!(matches!(
        stats::spearman(&x, &[1.0, 2.0, 3.0]),
        Err(StatsError::LengthMismatch { .. })
    ));
    let no_curves: Vec<Vec<f64>> = vec![];
    assert!(matches!(
        stats::curve_mean_sem(&no_curves),
        Err(StatsError::Empty { .. })
    ));
    assert_eq!(
        stats::curve_mean_sem(&[vec![1.0, 2.0], vec![1.0, 2.0], vec![1.0]]),
        Err(StatsError::CurveLength {
            index: 2,
            expected: 2,
            found: 1
        })
    );
    assert_eq!(
        stats::holm_adjust(&[0.1, 1.5]),
        Err(StatsError::InvalidPValue(1.5))
    );
    assert!(matches!(
        stats::holm_adjust(&[-0.1]),
        Err(StatsError::InvalidPValue(_))
    ));
    let zero_b = BootstrapConfig {
        resamples: 0,
        ..BootstrapConfig::new(0)
    };
    assert!(matches!(
        stats::bootstrap_mean_diff_ci(&x, &x, zero_b),
        Err(StatsError::InvalidParameter(_))
    ));
    assert!(matches!(
        stats::verdict(&x, &x, 2.0, stats::ALPHA),
        Err(StatsError::InvalidPValue(_))
    ));
    assert!(matches!(
        stats::verdict(&empty, &x, 0.01, stats::ALPHA),
        Err(StatsError::Empty { .. })
    ));
}

// ----------------------------------------------------------- holm, verdict

#[test]
fn holm_edge_cases() {
    assert_eq!(stats::holm_adjust(&[]).unwrap(), Vec::<f64>::new());
    let all_nan = stats::holm_adjust(&[f64::NAN, f64::NAN]).unwrap();
    assert!(all_nan.iter().all(|p| p.is_nan()));
    // NaNs do not count towards m: two real p-values -> factors 2 and 1.
    let got = stats::holm_adjust(&[0.01, f64::NAN, 0.04]).unwrap();
    assert_eq!(got[0], 0.02);
    assert!(got[1].is_nan());
    assert_eq!(got[2], 0.04);
}

#[test]
fn verdicts() {
    let hi = [10.0, 11.0, 12.0];
    let lo = [1.0, 2.0, 3.0];
    let a = stats::ALPHA;
    assert_eq!(
        stats::verdict(&hi, &lo, 0.001, a).unwrap(),
        Verdict::GBetter
    );
    assert_eq!(
        stats::verdict(&lo, &hi, 0.001, a).unwrap(),
        Verdict::LBetter
    );
    assert_eq!(
        stats::verdict(&hi, &lo, 0.05, a).unwrap(),
        Verdict::NoDifference
    );
    assert_eq!(
        stats::verdict(&hi, &lo, 0.2, a).unwrap(),
        Verdict::NoDifference
    );
    assert_eq!(
        stats::verdict(&hi, &lo, f64::NAN, a).unwrap(),
        Verdict::Undetermined
    );
    // End to end: a degenerate test is Undetermined, not "significant".
    let p = stats::student_t_test(&[5.0; 3], &[5.0; 3]).unwrap().p_value;
    assert_eq!(
        stats::verdict(&[5.0; 3], &[5.0; 3], p, a).unwrap(),
        Verdict::Undetermined
    );
}

// ---------------------------------------------------------------- bootstrap

#[test]
fn bootstrap_is_deterministic_and_covers_a_clear_difference() {
    let cases: Vec<TwoSample> = load("two_sample.json");
    let c = cases.iter().find(|c| c.name == "clear_difference").unwrap();
    let true_diff = 10.0; // normal(100, 1) vs normal(90, 1)
    let cfg = BootstrapConfig::new(42);
    let ci = stats::bootstrap_mean_diff_ci(&c.a, &c.b, cfg).unwrap();
    assert_eq!(ci, stats::bootstrap_mean_diff_ci(&c.a, &c.b, cfg).unwrap());
    assert_eq!((ci.resamples, ci.level), (2000, 0.95));
    assert!(ci.lower < ci.estimate && ci.estimate < ci.upper, "{ci:?}");
    assert!(ci.lower < true_diff && true_diff < ci.upper, "{ci:?}");
    assert!(ci.lower > 0.0, "{ci:?}");
    // The normal-theory interval half-width is about 1.96 * sqrt(2/12) ≈ 0.8.
    assert!(
        ci.upper - ci.lower > 0.4 && ci.upper - ci.lower < 1.6,
        "{ci:?}"
    );
    // Another seed moves the interval, but only a little.
    let other = stats::bootstrap_mean_diff_ci(&c.a, &c.b, BootstrapConfig::new(7)).unwrap();
    assert_ne!(ci, other);
    assert!((ci.lower - other.lower).abs() < 0.2 && (ci.upper - other.upper).abs() < 0.2);
}

#[test]
fn bootstrap_of_constant_groups_is_a_point() {
    let ci = stats::bootstrap_mean_diff_ci(&[2.0; 5], &[1.0; 5], BootstrapConfig::new(3)).unwrap();
    assert_eq!((ci.estimate, ci.lower, ci.upper), (1.0, 1.0, 1.0));
}

// ------------------------------------------------------ rank-based statistics

#[derive(Deserialize)]
struct MannWhitneyRef {
    name: String,
    a: Vec<f64>,
    b: Vec<f64>,
    method: String,
    u: Option<f64>,
    p: Option<f64>,
    p_improvement: Option<f64>,
}

#[test]
fn mann_whitney_matches_scipy() {
    let cases: Vec<MannWhitneyRef> = load("mann_whitney.json");
    assert!(cases.len() >= 18);
    // The fixtures cover both methods, ties, and samples from 1 to 60 values.
    assert!(cases.iter().any(|c| c.method == "exact" && c.b.len() == 60));
    assert!(
        cases
            .iter()
            .any(|c| c.method == "asymptotic" && c.a.len() <= 8)
    );
    for c in &cases {
        let n = &c.name;
        let r = stats::mann_whitney_u(&c.a, &c.b).unwrap();
        let method = match r.method {
            stats::MannWhitneyMethod::Exact => "exact",
            stats::MannWhitneyMethod::Asymptotic => "asymptotic",
        };
        assert_eq!(method, c.method, "{n} method");
        assert_close(&format!("{n} U"), r.u, c.u);
        assert_p(&format!("{n} p"), r.p_value, c.p);
        let pi = stats::probability_of_improvement(&c.a, &c.b).unwrap();
        assert_close(&format!("{n} P(a > b)"), pi, c.p_improvement);
        assert_close(
            &format!("{n} U / (n m)"),
            r.u / (c.a.len() * c.b.len()) as f64,
            c.p_improvement,
        );
    }
}

#[test]
fn exact_mann_whitney_p_is_accurate_relatively_too() {
    // Five values all above five others: p = 2 / C(10, 5) = 2/252.
    let r =
        stats::mann_whitney_u(&[10.0, 11.0, 12.0, 13.0, 14.0], &[0.0, 1.0, 2.0, 3.0, 4.0]).unwrap();
    assert_eq!(r.method, stats::MannWhitneyMethod::Exact);
    assert_eq!(r.u, 25.0);
    assert!((r.p_value - 2.0 / 252.0).abs() < 1e-15, "{r:?}");
    // Swapping the samples mirrors U and keeps p.
    let s =
        stats::mann_whitney_u(&[0.0, 1.0, 2.0, 3.0, 4.0], &[10.0, 11.0, 12.0, 13.0, 14.0]).unwrap();
    assert_eq!((s.u, s.p_value), (0.0, r.p_value));
}

#[test]
fn mann_whitney_degenerate_cases() {
    // Every value the same: no information. scipy says p = 1; we say NaN.
    let r = stats::mann_whitney_u(&[500.0; 4], &[500.0; 6]).unwrap();
    assert_eq!(r.u, 12.0);
    assert!(r.p_value.is_nan(), "{r:?}");
    let r = stats::mann_whitney_u(&[1.0, f64::NAN], &[2.0, 3.0]).unwrap();
    assert!(r.u.is_nan() && r.p_value.is_nan(), "{r:?}");
    assert!(
        stats::probability_of_improvement(&[1.0, f64::NAN], &[2.0])
            .unwrap()
            .is_nan()
    );
    assert_eq!(
        stats::probability_of_improvement(&[3.0; 3], &[3.0; 2]).unwrap(),
        0.5
    );
    let empty: [f64; 0] = [];
    assert!(matches!(
        stats::mann_whitney_u(&empty, &[1.0]),
        Err(StatsError::Empty { .. })
    ));
    assert!(matches!(
        stats::probability_of_improvement(&[1.0], &empty),
        Err(StatsError::Empty { .. })
    ));
    assert!(matches!(
        stats::interquartile_mean(&empty),
        Err(StatsError::Empty { .. })
    ));
    assert!(matches!(
        stats::share_above(&empty, 0.0),
        Err(StatsError::Empty { .. })
    ));
}

#[test]
fn rank_verdicts() {
    let a = stats::ALPHA;
    assert_eq!(stats::rank_verdict(0.9, 0.01, a).unwrap(), Verdict::GBetter);
    assert_eq!(stats::rank_verdict(0.1, 0.01, a).unwrap(), Verdict::LBetter);
    assert_eq!(
        stats::rank_verdict(0.9, 0.05, a).unwrap(),
        Verdict::NoDifference
    );
    assert_eq!(
        stats::rank_verdict(0.5, 0.0, a).unwrap(),
        Verdict::NoDifference
    );
    assert_eq!(
        stats::rank_verdict(f64::NAN, 0.01, a).unwrap(),
        Verdict::Undetermined
    );
    assert_eq!(
        stats::rank_verdict(0.9, f64::NAN, a).unwrap(),
        Verdict::Undetermined
    );
    assert!(matches!(
        stats::rank_verdict(0.9, 1.5, a),
        Err(StatsError::InvalidPValue(_))
    ));
    // Bimodal data where the means and the ranks disagree: G wins more often (7 of 10
    // against 3 of 10), but its losses are far worse, so its mean is lower.
    let g = [
        500.0, 500.0, 500.0, 500.0, 500.0, 500.0, 500.0, -5000.0, -5000.0, -5000.0,
    ];
    let l = [
        400.0, 400.0, 400.0, -500.0, -500.0, -500.0, -500.0, -500.0, -500.0, -500.0,
    ];
    assert!(stats::mean(&g).unwrap() < stats::mean(&l).unwrap());
    assert!(stats::probability_of_improvement(&g, &l).unwrap() > 0.5);
}

#[derive(Deserialize)]
struct TrimMeanRef {
    name: String,
    x: Vec<f64>,
    iqm: Option<f64>,
}

#[test]
fn interquartile_mean_matches_scipy_trim_mean() {
    let cases: Vec<TrimMeanRef> = load("trim_mean.json");
    assert!(cases.len() >= 11);
    for c in &cases {
        let got = stats::interquartile_mean(&c.x).unwrap();
        assert_close(&format!("{} iqm", c.name), got, c.iqm);
    }
    assert!(
        stats::interquartile_mean(&[1.0, f64::NAN, 2.0, 3.0])
            .unwrap()
            .is_nan()
    );
}

#[test]
fn share_above_counts_strictly_above() {
    let xs = [-500.0, 0.0, 12.5, 480.0];
    assert_eq!(stats::share_above(&xs, 0.0).unwrap(), 0.5);
    assert_eq!(stats::share_above(&xs, -1000.0).unwrap(), 1.0);
    assert!(stats::share_above(&[1.0, f64::NAN], 0.0).unwrap().is_nan());
    assert!(stats::share_above(&xs, f64::NAN).unwrap().is_nan());
}

// ------------------------------------------- bootstraps of the rank statistics

/// `n` normal(mean, 1) draws (Box–Muller), from a generator seeded by `seed`.
fn normals(seed: u64, n: usize, mean: f64) -> Vec<f64> {
    use rand::RngExt;
    let mut rng = indoor_core::seed::rng(&[seed]);
    (0..n)
        .map(|_| {
            let (u1, u2): (f64, f64) = (1.0 - rng.random::<f64>(), rng.random::<f64>());
            mean + (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        })
        .collect()
}

/// Standard normal CDF by a series that is exact enough for a coverage target.
fn phi(x: f64) -> f64 {
    // Φ(x) = ½ + φ(x) Σ x^(2k+1) / (2k+1)!!
    let (mut term, mut sum) = (x, x);
    for k in 1..200 {
        term *= x * x / (2 * k + 1) as f64;
        sum += term;
    }
    0.5 + sum * (-x * x / 2.0).exp() / (std::f64::consts::TAU).sqrt()
}

#[test]
fn improvement_ci_is_deterministic_and_covers_the_true_probability() {
    // G ~ N(0.5, 1), L ~ N(0, 1): P(G > L) = Φ(0.5 / √2).
    let truth = phi(0.5 / 2f64.sqrt());
    assert!((truth - 0.638).abs() < 1e-3, "{truth}");
    let cfg = |seed| BootstrapConfig {
        resamples: 500,
        level: 0.95,
        seed,
    };
    let (datasets, mut covered) = (200, 0);
    for k in 0..datasets {
        let g = normals(2 * k, 30, 0.5);
        let l = normals(2 * k + 1, 30, 0.0);
        let ci = stats::probability_of_improvement_ci(&g, &l, cfg(k)).unwrap();
        assert!(ci.lower <= ci.estimate && ci.estimate <= ci.upper, "{ci:?}");
        assert!(0.0 <= ci.lower && ci.upper <= 1.0, "{ci:?}");
        covered += (ci.lower < truth && truth < ci.upper) as u32;
    }
    let coverage = covered as f64 / datasets as f64;
    // 95 % nominal; the binomial SD over 200 datasets is 1.5 points.
    assert!((0.89..=0.99).contains(&coverage), "coverage {coverage}");

    let (g, l) = (normals(1, 12, 1.0), normals(2, 12, 0.0));
    let ci = stats::probability_of_improvement_ci(&g, &l, BootstrapConfig::new(9)).unwrap();
    assert_eq!(
        ci,
        stats::probability_of_improvement_ci(&g, &l, BootstrapConfig::new(9)).unwrap()
    );
    assert_ne!(
        ci,
        stats::probability_of_improvement_ci(&g, &l, BootstrapConfig::new(10)).unwrap()
    );
    assert_eq!((ci.resamples, ci.level), (2000, 0.95));
}

#[test]
fn improvement_ci_of_bimodal_returns() {
    // 8 of 10 G seeds win (+500), 2 of 10 L seeds do: P(G > L) = 0.8·0.8 + ½(0.8·0.2 + 0.2·0.8).
    let side = |wins: usize| -> Vec<f64> {
        (0..10)
            .map(|i| if i < wins { 500.0 } else { -500.0 })
            .collect()
    };
    let (g, l) = (side(8), side(2));
    let ci = stats::probability_of_improvement_ci(&g, &l, BootstrapConfig::new(3)).unwrap();
    assert!((ci.estimate - 0.8).abs() < 1e-12, "{ci:?}");
    assert!(ci.lower > 0.5 && ci.upper <= 1.0, "{ci:?}");
    // All G win, all L lose: a point at 1 (every resample says the same).
    let ci =
        stats::probability_of_improvement_ci(&side(10), &side(0), BootstrapConfig::new(3)).unwrap();
    assert_eq!((ci.estimate, ci.lower, ci.upper), (1.0, 1.0, 1.0));
    // One value on a side: no interval.
    let ci = stats::probability_of_improvement_ci(&[500.0], &l, BootstrapConfig::new(3)).unwrap();
    assert!(
        ci.lower.is_nan() && ci.upper.is_nan() && ci.estimate == 0.9,
        "{ci:?}"
    );
}

#[test]
fn iqm_ci_is_deterministic_and_covers_the_centre() {
    // N(2, 1) is symmetric, so its interquartile mean is its mean, 2.
    let cfg = |seed| BootstrapConfig {
        resamples: 500,
        level: 0.95,
        seed,
    };
    let (datasets, mut covered) = (200, 0);
    for k in 0..datasets {
        let xs = normals(1000 + k, 40, 2.0);
        let ci = stats::interquartile_mean_ci(&xs, cfg(k)).unwrap();
        assert_eq!(ci.estimate, stats::interquartile_mean(&xs).unwrap());
        assert!(ci.lower <= ci.estimate && ci.estimate <= ci.upper, "{ci:?}");
        covered += (ci.lower < 2.0 && 2.0 < ci.upper) as u32;
    }
    let coverage = covered as f64 / datasets as f64;
    assert!((0.89..=0.99).contains(&coverage), "coverage {coverage}");

    let xs = normals(5, 20, 0.0);
    let a = stats::interquartile_mean_ci(&xs, BootstrapConfig::new(1)).unwrap();
    assert_eq!(
        a,
        stats::interquartile_mean_ci(&xs, BootstrapConfig::new(1)).unwrap()
    );
    assert_ne!(
        a,
        stats::interquartile_mean_ci(&xs, BootstrapConfig::new(2)).unwrap()
    );
    // Degenerate: a single value has no interval; NaN propagates; bad settings are errors.
    let one = stats::interquartile_mean_ci(&[4.0], BootstrapConfig::new(1)).unwrap();
    assert!(one.estimate == 4.0 && one.lower.is_nan() && one.upper.is_nan());
    let nan = stats::interquartile_mean_ci(&[4.0, f64::NAN], BootstrapConfig::new(1)).unwrap();
    assert!(nan.estimate.is_nan() && nan.lower.is_nan());
    let bad = BootstrapConfig {
        level: 1.0,
        ..BootstrapConfig::new(1)
    };
    assert!(matches!(
        stats::interquartile_mean_ci(&xs, bad),
        Err(StatsError::InvalidParameter(_))
    ));
    assert!(matches!(
        stats::probability_of_improvement_ci(&xs, &xs, bad),
        Err(StatsError::InvalidParameter(_))
    ));
}
