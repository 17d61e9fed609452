//! The analysis on hand-made results: pairing, tests, Holm, verdicts, trivial cells,
//! exploration overlap against a count by hand, regret against the DP optimum.

use indoor_core::agents::BitSet;
use indoor_core::analysis::{Options, RunRecord, analyse};
use indoor_core::dp;
use indoor_core::fidelity::Fidelity;
use indoor_core::layout::{Layout, builtin, builtin_layout};
use indoor_core::mdp::Mdp;
use indoor_core::plan::{Sweep, parse_sweep};
use indoor_core::stats::{self, Verdict};

const SWEEP: &str = r#"
store = "unused.sqlite"
seeds = 4
agents = ["qlearning-egreedy"]
[protocol]
blocks = 3
[[noise]]
layouts = ["v3"]
dynamics = ["random"]
sigmas = [0.5, 0.0]
"#;

fn sweep() -> Sweep {
    parse_sweep("test.toml", SWEEP, &[], &builtin_layout).unwrap()
}

fn v3() -> Mdp {
    Mdp::build(
        &Layout::parse("v3", builtin("v3").unwrap()).unwrap(),
        "random".parse().unwrap(),
    )
    .unwrap()
}

fn record(
    train: &str,
    seed: u64,
    target: &str,
    curve: [f32; 3],
    states: &[usize],
    mdp: &Mdp,
) -> RunRecord {
    let mut visited = BitSet::new(mdp.n_states());
    for &s in states {
        visited.insert(s);
    }
    let mut taken = BitSet::new(mdp.n_rows());
    for &s in states {
        // The first action of every visited live state.
        if let Some(r) = mdp.rows(s).next() {
            taken.insert(r);
        }
    }
    RunRecord {
        train: train.into(),
        agent: "qlearning-egreedy".into(),
        fidelity: Fidelity::EXACT,
        hyper: None,
        seed,
        curves: vec![(target.into(), curve.to_vec(), 0)],
        train_truncated: 0,
        visited_states: visited,
        taken_rows: taken,
    }
}

#[test]
fn cells_pair_seeds_test_and_measure_overlap() {
    let sweep = sweep();
    let mdp = v3();
    let target = "v3/random/0.5";
    let g_train = "v3/random/0";
    let l_final: [f64; 4] = [10.0, 12.0, 11.0, 13.0];
    let g_final: [f64; 3] = [30.0, 28.0, 33.0];
    let mut runs = Vec::new();
    for k in 0..4u64 {
        runs.push(record(
            target,
            k,
            target,
            [0.0, 5.0, l_final[k as usize] as f32],
            &[0, 1, 2],
            &mdp,
        ));
    }
    // G misses seed 3 (a partial sweep); it also reports on the trivial σ = 0 target.
    for k in 0..3u64 {
        let mut r = record(
            g_train,
            k,
            target,
            [0.0, 9.0, g_final[k as usize] as f32],
            &[0, 1, 3],
            &mdp,
        );
        r.curves
            .push((g_train.into(), vec![1.0, 2.0, 3.0 + k as f32], 0));
        runs.push(r);
    }
    let a = analyse(&sweep, Fidelity::EXACT, &runs, Options::default()).unwrap();
    assert_eq!(a.cells.len(), 2);
    let c = a.cells.iter().find(|c| c.target == target).unwrap();
    assert_eq!((c.n_l, c.n_g, c.n_paired), (4, 3, 3));
    assert_eq!(c.l_final, l_final);
    assert_eq!(c.g_final, g_final);
    let t = stats::student_t_test(&g_final, &l_final).unwrap();
    assert_eq!(c.student.unwrap().p_value, t.p_value);
    // One non-trivial cell: Holm leaves its p as it is.
    assert_eq!(c.p_holm, t.p_value);
    assert_eq!(c.verdict, Verdict::GBetter);
    assert!(!c.trivial);
    // Every G seed beats every L seed, but with 3 against 4 seeds the exact Mann–Whitney p
    // can go no lower than 2 / C(7, 3) = 2/35 > 0.05: the rank verdict differs, and says so.
    let mw = c.mann_whitney.unwrap();
    assert_eq!(mw.method, stats::MannWhitneyMethod::Exact);
    assert_eq!(mw.u, 12.0);
    assert!((mw.p_value - 2.0 / 35.0).abs() < 1e-15);
    assert_eq!(c.p_holm_mann_whitney, mw.p_value);
    assert_eq!(c.improvement.unwrap().estimate, 1.0);
    assert_eq!(c.rank_verdict, Verdict::NoDifference);
    assert!(c.verdicts_differ);
    // v3 is PacMan: a final score above 0 is a won block; these are all small positives.
    assert_eq!(
        (c.win_threshold, c.l_win_share, c.g_win_share),
        (0.0, 1.0, 1.0)
    );
    // Exploration by state coverage: L met states {0, 1, 2}, G {0, 1, 3}; a pair (s, a)
    // counts when s was visited, so P_LG = rows of {0, 1} over rows of {0, 1, 2, 3}.
    let rows = |s: usize| mdp.rows(s).len() as f64;
    let either = rows(0) + rows(1) + rows(2) + rows(3);
    let e = c.exploration.as_ref().unwrap();
    assert!((e.by_state.p_lg - 100.0 * (rows(0) + rows(1)) / either).abs() < 1e-12);
    assert!((e.by_state.p_l - 100.0 * rows(2) / either).abs() < 1e-12);
    assert!((e.by_state.p_g - 100.0 * rows(3) / either).abs() < 1e-12);
    assert!((e.by_state.d_lg - (e.by_state.p_l + e.by_state.p_g)).abs() < 1e-12);
    // By actions taken: one row per state, so 2 shared of 4.
    assert!((e.by_action.p_lg - 50.0).abs() < 1e-12);
    assert_eq!(e.by_state.per_seed_d_lg.len(), 3);
    // The grid of the first paired seed marks exactly those rows.
    let both = e.grid.cells.iter().filter(|x| x.2 == 1).count() as f64;
    assert_eq!(both, rows(0) + rows(1));

    // The σ = 0 comparison trains L and G alike: trivial, no difference by construction.
    let trivial = a.cells.iter().find(|c| c.target == g_train).unwrap();
    assert!(trivial.trivial);
    assert_eq!(trivial.verdict, Verdict::NoDifference);
    assert!(trivial.p_holm.is_nan());
    assert_eq!(trivial.rank_verdict, Verdict::NoDifference);
    assert!(trivial.p_holm_mann_whitney.is_nan() && !trivial.verdicts_differ);

    // Regret against R* of the noise-free target: Σ over blocks of R* - mean score.
    let r_star = dp::undiscounted(&mdp, None, sweep.protocol.max_steps).v[0];
    let reg = trivial.regret.as_ref().unwrap();
    assert!((reg.r_star - r_star).abs() < 1e-9);
    let mean_curve = [1.0, 2.0, 4.0]; // seeds 0..3 of G give 3, 4, 5 at the last block
    let want: f64 = mean_curve.iter().map(|m| r_star - m).sum();
    assert!(
        (reg.g_regret - want).abs() < 1e-9,
        "{} vs {want}",
        reg.g_regret
    );
}

#[test]
fn one_seed_and_no_variance_are_undetermined_not_significant() {
    let sweep = sweep();
    let mdp = v3();
    let target = "v3/random/0.5";
    let runs = vec![
        record(target, 0, target, [0.0, 0.0, 5.0], &[0], &mdp),
        record("v3/random/0", 0, target, [0.0, 0.0, 9.0], &[0], &mdp),
    ];
    let a = analyse(&sweep, Fidelity::EXACT, &runs, Options::default()).unwrap();
    let c = a.cells.iter().find(|c| c.target == target).unwrap();
    assert!(c.student.is_none_or(|t| t.p_value.is_nan()));
    assert_eq!(c.verdict, Verdict::Undetermined);
    assert!(c.l_curve[2].sem.is_nan());
}

/// PacMan-like final scores, a win near +500 and a loss near −500: every G seed won, three of
/// four L seeds did. The one lost L seed makes L's variance huge, so Student's test sees no
/// difference; the ranks see every G seed above every L seed (exact p = 2/70).
#[test]
fn bimodal_scores_flag_a_rank_verdict_that_differs_from_students() {
    let sweep = sweep();
    let mdp = v3();
    let target = "v3/random/0.5";
    let g_train = "v3/random/0";
    let l_final = [480.0f32, 481.0, 482.0, -510.0];
    let g_final = [490.0f32, 491.0, 492.0, 493.0];
    let mut runs = Vec::new();
    for k in 0..4u64 {
        let (l, g) = (l_final[k as usize], g_final[k as usize]);
        runs.push(record(target, k, target, [0.0, 0.0, l], &[0, 1], &mdp));
        runs.push(record(g_train, k, target, [0.0, 0.0, g], &[0, 1], &mdp));
    }
    let a = analyse(&sweep, Fidelity::EXACT, &runs, Options::default()).unwrap();
    let c = a.cells.iter().find(|c| c.target == target).unwrap();
    assert_eq!(c.verdict, Verdict::NoDifference, "p_holm {}", c.p_holm);
    let mw = c.mann_whitney.unwrap();
    assert_eq!((mw.u, mw.method), (16.0, stats::MannWhitneyMethod::Exact));
    assert!((mw.p_value - 2.0 / 70.0).abs() < 1e-15, "{mw:?}");
    assert_eq!(c.rank_verdict, Verdict::GBetter);
    assert!(c.verdicts_differ);
    let improvement = c.improvement.unwrap();
    assert_eq!(
        (improvement.estimate, improvement.lower, improvement.upper),
        (1.0, 1.0, 1.0)
    );
    // IQM: ⌊4/4⌋ = 1 value cut from each end.
    let (l_iqm, g_iqm) = (c.l_iqm.unwrap(), c.g_iqm.unwrap());
    assert_eq!((l_iqm.estimate, g_iqm.estimate), (480.5, 491.5));
    assert!(
        l_iqm.lower < l_iqm.estimate && l_iqm.estimate <= l_iqm.upper,
        "{l_iqm:?}"
    );
    assert_ne!(l_iqm, g_iqm);
    assert_eq!((c.l_win_share, c.g_win_share), (0.75, 1.0));
    // Deterministic: the same runs give the same cell.
    let again = analyse(&sweep, Fidelity::EXACT, &runs, Options::default()).unwrap();
    let d = again.cells.iter().find(|c| c.target == target).unwrap();
    assert_eq!(
        (d.improvement, d.l_iqm, d.g_iqm),
        (c.improvement, c.l_iqm, c.g_iqm)
    );
}

/// A run whose visit sets are shorter than its training MDP (a store edited with its
/// checksums made again: the store knows only the largest MDP's size) is refused by name;
/// the exploration overlap indexed past its words and panicked before.
#[test]
fn a_run_whose_sets_do_not_fit_its_training_mdp_is_refused() {
    let sweep = sweep();
    let mdp = v3();
    let target = "v3/random/0.5";
    let g_train = "v3/random/0";
    let mut runs: Vec<RunRecord> = (0..2u64)
        .flat_map(|k| {
            [target, g_train].map(|t| record(t, k, target, [0.0, 1.0, 2.0], &[0, 1, 2], &mdp))
        })
        .collect();
    assert!(analyse(&sweep, Fidelity::EXACT, &runs, Options::default()).is_ok());
    runs[3].visited_states = BitSet::new(5);
    let e = analyse(&sweep, Fidelity::EXACT, &runs, Options::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("seed 1 of qlearning-egreedy trained on v3/random/0")
            && e.contains("visited-state set has 5 entries"),
        "{e}"
    );
    runs[3].visited_states = BitSet::new(mdp.n_states());
    runs[0].taken_rows = BitSet::new(mdp.n_rows() + 64);
    let e = analyse(&sweep, Fidelity::EXACT, &runs, Options::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("taken-row set"), "{e}");
}
