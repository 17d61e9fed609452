//! The exact model: golden state counts, table invariants for all 60 MDPs, δ-environments
//! against brute force, dynamic programming on hand-checked cases.

use indoor_core::dp;
use indoor_core::games::{Dynamics, StateKind, experiment_dynamics};
use indoor_core::layout::{BUILTIN, Layout, builtin};
use indoor_core::mdp::Mdp;
use indoor_core::noise::{DeltaEnv, expected_off_support_share};
use indoor_core::seed;
use indoor_core::sigma::Sigma;

fn build(name: &str, dynamics: &str) -> Mdp {
    let layout = Layout::parse(name, builtin(name).unwrap()).unwrap();
    Mdp::build(&layout, dynamics.parse().unwrap()).unwrap()
}

fn figures(m: &Mdp) -> (usize, usize, usize, usize, usize) {
    (
        m.n_states(),
        m.n_rows(),
        m.n_entries(),
        m.count(StateKind::Win),
        m.count(StateKind::Lose),
    )
}

/// (layout, dynamics, states, rows, non-zeros, win, lose). PacMan random/directional are the
/// authors' figures (SPEC 2.1); the rest are what our rules give (docs/games.md).
const GOLDEN: &[(&str, &str, usize, usize, usize, usize, usize)] = &[
    ("v2", "random", 982, 2874, 8526, 25, 71),
    ("v2", "directional:0.3", 982, 2874, 8526, 25, 71),
    ("v2", "directional:0.6", 982, 2874, 8526, 25, 71),
    ("v3", "random", 466, 816, 1600, 17, 49),
    ("v3", "directional:0.3", 466, 816, 1600, 17, 49),
    ("v3", "directional:0.6", 466, 816, 1600, 17, 49),
    ("v4", "random", 626, 1148, 2160, 18, 54),
    ("v4", "directional:0.3", 626, 1148, 2160, 18, 54),
    ("v4", "directional:0.6", 626, 1148, 2160, 18, 54),
    ("v2", "teleporting:0.5", 1825, 5520, 124545, 50, 71),
    ("v2", "teleporting:0.2", 1825, 5520, 124545, 50, 71),
    ("v3", "teleporting:0.5", 935, 1734, 27078, 35, 50),
    ("v4", "teleporting:0.5", 1158, 2204, 39140, 38, 56),
    ("p1", "random", 1376, 3252, 8160, 40, 40),
    ("p1", "following:0.3", 1376, 3252, 8160, 40, 40),
    ("p1", "following:0.6", 1376, 3252, 8160, 40, 40),
    ("p2", "random", 984, 2324, 5820, 28, 28),
    ("p2", "following:0.6", 984, 2324, 5820, 28, 28),
    ("b1", "deterministic", 446, 1076, 1076, 7, 45),
    ("b2", "deterministic", 417, 1021, 1021, 7, 36),
    ("b3", "deterministic", 123, 281, 281, 6, 16),
];

#[test]
fn golden_state_counts() {
    for &(layout, dynamics, states, rows, nnz, win, lose) in GOLDEN {
        let m = build(layout, dynamics);
        assert_eq!(
            figures(&m),
            (states, rows, nnz, win, lose),
            "{layout}/{dynamics}"
        );
    }
}

/// The distinct transition structures behind SPEC 5.1's 60 MDPs (σ only adds noise).
fn all_variants() -> Vec<Mdp> {
    let mut out = Vec::new();
    for (name, text) in BUILTIN {
        let layout = Layout::parse(name, text).unwrap();
        for d in experiment_dynamics(layout.game) {
            out.push(Mdp::build(&layout, d.parse().unwrap()).unwrap());
        }
    }
    out
}

#[test]
fn every_table_is_a_proper_mdp() {
    for m in all_variants() {
        assert_eq!(m.code[0], m.game.start(), "{}: start is state 0", m.name);
        for s in 0..m.n_states() {
            let rows = m.rows(s);
            assert_eq!(
                m.kind[s].is_terminal(),
                rows.is_empty(),
                "{}: state {s}",
                m.name
            );
            for r in rows {
                let total: f64 = m.entries(r).map(|e| m.prob[e]).sum();
                assert!(
                    (total - 1.0).abs() < 1e-12,
                    "{}: row {r} sums to {total}",
                    m.name
                );
                for e in m.entries(r) {
                    assert!((m.next[e] as usize) < m.n_states() && m.prob[e] > 0.0);
                    assert_eq!(m.reward[e], m.reward_of(s, m.next[e] as usize));
                }
            }
        }
    }
}

#[test]
fn numbering_is_deterministic_and_identities_match_across_variants() {
    let a = build("v2", "random");
    let b = build("v2", "random");
    assert_eq!(a.code, b.code);
    assert_eq!(a.next, b.next);
    // Directional has the same reachable states, teleporting more: every random state is in it.
    let t = build("v2", "teleporting:0.5");
    let matched = a.match_states(&t);
    assert!(matched.iter().all(|m| m.is_some()));
    assert_eq!(matched[0], Some(0));
    let back = t.match_states(&a);
    assert_eq!(
        back.iter().filter(|m| m.is_none()).count(),
        t.n_states() - a.n_states()
    );
}

#[test]
fn rewards_follow_the_game() {
    // PacMan v2: eating the last food is -1 + 10 + 500; being caught is -1 - 500.
    let m = build("v2", "random");
    let rewards: std::collections::BTreeSet<i64> = m.reward.iter().map(|&r| r as i64).collect();
    assert_eq!(
        rewards.into_iter().collect::<Vec<_>>(),
        vec![-501, -491, -1, 9, 509]
    );
    let p = build("p1", "random");
    let rewards: std::collections::BTreeSet<i64> = p.reward.iter().map(|&r| r as i64).collect();
    assert_eq!(rewards.into_iter().collect::<Vec<_>>(), vec![-501, -1, 499]);
}

/// A corridor: PacMan, a gap, the food, a gap, the ghost (which can only come west).
const CORRIDOR: &str = "%%%%%%%\n%P .G %\n%%%%%%%\n";

fn corridor() -> Mdp {
    let layout = Layout::parse("corridor", CORRIDOR).unwrap();
    Mdp::build(&layout, Dynamics::Random).unwrap()
}

#[test]
fn dynamic_programming_on_a_corridor() {
    let m = corridor();
    // The optimal values satisfy the Bellman optimality equation everywhere.
    let sol = dp::discounted(&m, None, 0.9, 1e-12);
    for s in 0..m.n_states() {
        let best = m
            .rows(s)
            .map(|r| {
                m.entries(r)
                    .map(|e| m.prob[e] * (m.reward[e] + 0.9 * sol.v[m.next[e] as usize]))
                    .sum::<f64>()
            })
            .fold(f64::NEG_INFINITY, f64::max);
        let want = if m.rows(s).is_empty() { 0.0 } else { best };
        assert!((sol.v[s] - want).abs() < 1e-9, "Bellman fails at {s}");
    }
    // A state one step from the food with the ghost behind PacMan: V = 509, R* = 509.
    let layout = Layout::parse("c2", "%%%%%%%\n%G P. %\n%%%%%%%\n").unwrap();
    let m2 = Mdp::build(&layout, Dynamics::Random).unwrap();
    let v = dp::discounted(&m2, None, 0.9, 1e-12).v[0];
    assert!((v - 509.0).abs() < 1e-9, "{v}");
    assert!((dp::undiscounted(&m2, None, 1000).v[0] - 509.0).abs() < 1e-9);
    // Two steps from the food, ghost far behind: -1 + 0.9·509 discounted, 508 undiscounted.
    let layout = Layout::parse("c3", "%%%%%%%%%\n%G  P . %\n%%%%%%%%%\n").unwrap();
    let m3 = Mdp::build(&layout, Dynamics::Random).unwrap();
    assert!((dp::discounted(&m3, None, 0.9, 1e-12).v[0] - (-1.0 + 0.9 * 509.0)).abs() < 1e-9);
    assert!((dp::undiscounted(&m3, None, 1000).v[0] - 508.0).abs() < 1e-9);
    // With one step allowed the food is out of reach: the best is a plain step.
    assert!((dp::undiscounted(&m3, None, 1).v[0] - (-1.0)).abs() < 1e-9);
}

/// The best of state `s`'s rows of E[reward + γ v(s')] under the dense rows of `env`: the
/// Bellman backup by brute force.
fn dense_backup(m: &Mdp, env: &DeltaEnv, s: usize, gamma: f64, v: &[f64]) -> f64 {
    m.rows(s)
        .map(|r| {
            env.dense_row(m, r)
                .iter()
                .enumerate()
                .map(|(j, p)| p * (m.reward_of(s, j) + gamma * v[j]))
                .sum::<f64>()
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The report solves a draw's δ-environments at several σ together (one pass over the draw
/// per sweep): each comes out bit for bit as it does alone, whatever the others are, with its
/// own number of sweeps; and the undiscounted R* of a noisy world satisfies the dense
/// finite-horizon Bellman equation at the start state.
#[test]
fn worlds_solved_together_are_solved_as_alone() {
    let m = build("v3", "random");
    let unit = std::sync::Arc::new(indoor_core::noise::UnitNoise::new(&m, 11));
    let envs: Vec<DeltaEnv> = [0.1, 0.5, 1.0, 0.25]
        .iter()
        .map(|&sigma| DeltaEnv::scaled(unit.clone(), Sigma::new(sigma).unwrap()))
        .collect();
    let alone: Vec<dp::Solution> = envs
        .iter()
        .map(|e| dp::undiscounted(&m, Some(e), 1000))
        .collect();
    for group in [vec![0, 1, 2, 3], vec![2, 0], vec![3]] {
        let refs: Vec<&DeltaEnv> = group.iter().map(|&i| &envs[i]).collect();
        let together = dp::undiscounted_together(&m, &refs, 1000);
        for (&i, sol) in group.iter().zip(&together) {
            assert_eq!(sol.v, alone[i].v, "sigma {}", envs[i].sigma());
            assert_eq!(sol.q, alone[i].q);
            assert_eq!(sol.iterations, alone[i].iterations);
        }
    }
    let sweeps: Vec<usize> = alone.iter().map(|s| s.iterations).collect();
    assert!(sweeps.iter().any(|&n| n != sweeps[0]), "{sweeps:?}");
    // No noise: one world, as `undiscounted` of the MDP.
    let plain = dp::undiscounted_together(&m, &[], 1000);
    assert_eq!(plain.len(), 1);
    assert_eq!(plain[0].v, dp::undiscounted(&m, None, 1000).v);
    // Horizon 1 from the start state, against the dense rows.
    let short = dp::undiscounted(&m, Some(&envs[1]), 1);
    let s0 = 0;
    let best = dense_backup(&m, &envs[1], s0, 0.0, &vec![0.0; m.n_states()]);
    assert!(
        (short.v[s0] - best).abs() < 1e-9 * best.abs().max(1.0),
        "{} vs {best}",
        short.v[s0]
    );
}

#[test]
fn noisy_dynamic_programming_satisfies_the_dense_bellman_equation() {
    let m = corridor();
    let env = DeltaEnv::new(&m, Sigma::new(0.5).unwrap(), 3);
    let sol = dp::discounted(&m, Some(&env), 0.9, 1e-10);
    for s in 0..m.n_states() {
        if m.rows(s).is_empty() {
            continue;
        }
        let best = dense_backup(&m, &env, s, 0.9, &sol.v);
        // The DP keeps |δ| in f32: agreement to about 1e-6 relative.
        assert!(
            (sol.v[s] - best).abs() < 1e-4 * best.abs().max(1.0),
            "state {s}: {} vs {best}",
            sol.v[s]
        );
    }
}

#[test]
fn dense_noisy_rows_are_distributions() {
    let m = build("v3", "random");
    let env = DeltaEnv::new(&m, Sigma::new(1.0).unwrap(), 11);
    for r in (0..m.n_rows()).step_by(37) {
        let row = env.dense_row(&m, r);
        assert_eq!(row.len(), m.n_states());
        assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(row.iter().all(|&p| p > 0.0));
    }
}

#[test]
fn sampler_matches_brute_force_distribution() {
    // v3: 466 states, so a row's noise spans 15 regenerated blocks.
    let m = build("v3", "random");
    for (sigma, seed) in [(0.1, 1u64), (0.5, 2), (1.0, 3)] {
        let env = DeltaEnv::new(&m, Sigma::new(sigma).unwrap(), seed);
        let r = 5;
        let dense = env.dense_row(&m, r);
        let mut rng = seed::rng(&[99, seed]);
        let (chi2, crit) =
            indoor_tests::chi_square(&dense, || env.sample(&m, r, &mut rng), 200_000);
        assert!(
            chi2 < crit,
            "sigma {sigma}: chi2 {chi2:.1}, critical {crit:.1}"
        );
    }
}

#[test]
fn off_support_mass_matches_its_exact_expectation() {
    let m = build("v3", "random");
    let n = m.n_states();
    for sigma in [0.1, 0.5, 1.0] {
        let env = DeltaEnv::new(&m, Sigma::new(sigma).unwrap(), 5);
        let (mut measured, mut expected) = (0.0, 0.0);
        let mut deltas = Vec::new();
        for r in 0..m.n_rows() {
            env.abs_delta_row(r, &mut deltas);
            let support: Vec<usize> = m.entries(r).map(|e| m.next[e] as usize).collect();
            let off: f64 = deltas
                .iter()
                .enumerate()
                .filter(|(j, _)| !support.contains(j))
                .map(|(_, d)| d)
                .sum();
            measured += off / (n as f64 + env.row_noise(r));
            expected += expected_off_support_share(n, support.len(), sigma);
        }
        measured /= m.n_rows() as f64;
        expected /= m.n_rows() as f64;
        let large_n = {
            let mean = sigma * (2.0 / std::f64::consts::PI).sqrt();
            mean / (1.0 + mean)
        };
        assert!(
            (measured - expected).abs() < 5e-4,
            "sigma {sigma}: measured {measured}, expected {expected}"
        );
        // The large-|S| figure of SPEC 4 is close but not exact on 466 states.
        assert!(
            (expected - large_n).abs() < 0.01,
            "sigma {sigma}: {expected} vs {large_n}"
        );
    }
}

#[test]
fn noise_is_a_pure_function_of_mdp_sigma_and_seed() {
    let m = build("v3", "random");
    let a = DeltaEnv::new(&m, Sigma::new(0.5).unwrap(), 7);
    let b = DeltaEnv::new(&m, Sigma::new(0.5).unwrap(), 7);
    let c = DeltaEnv::new(&m, Sigma::new(0.5).unwrap(), 8);
    let (mut ra, mut rb, mut rc) = (Vec::new(), Vec::new(), Vec::new());
    a.abs_delta_row(100, &mut ra);
    b.abs_delta_row(100, &mut rb);
    c.abs_delta_row(100, &mut rc);
    assert_eq!(ra, rb);
    assert_ne!(ra, rc);
    // Another dynamics of the same layout is another MDP identity, so other noise.
    let d = DeltaEnv::new(&build("v3", "directional:0.3"), Sigma::new(0.5).unwrap(), 7);
    let mut rd = Vec::new();
    d.abs_delta_row(100, &mut rd);
    assert_ne!(ra, rd);
}

#[test]
fn layout_errors_name_the_place() {
    let cases: &[(&str, &str, (usize, usize))] = &[
        ("%%%%%\n%G .%\n%%%%%\n", "no PacMan", (1, 1)),
        ("%%%%%%\n%PG .%\n%P   %\n%%%%%%\n", "second PacMan", (3, 2)),
        (
            "%%%%%%\n%|  |%\n%|  .%\n%|  |%\n%|   %\n%%%%%%\n",
            "paddle",
            (2, 2),
        ),
        (
            "%%%%%%%\n%BBBB %\n%     %\n% _._ %\n%%%%%%%\n",
            "brick run is 4",
            (2, 2),
        ),
    ];
    for (text, want, (line, col)) in cases {
        let layout = Layout::parse("bad.lay", text);
        let err = match layout {
            Err(e) => e.to_string(),
            Ok(l) => Mdp::build(&l, Dynamics::default_for(l.game))
                .unwrap_err()
                .to_string(),
        };
        assert!(err.contains(want), "{err}");
        assert!(err.starts_with(&format!("bad.lay:{line}:{col}:")), "{err}");
    }
}
