//! Sweep-file resolution: the run limit, overrides, DQN assignments.

use super::*;
use crate::layout::Layout;

const SWEEP: &str = r#"
store = "x.sqlite"
seeds = 10
agents = ["qlearning-boltzmann"]
[[noise]]
layouts = ["v2"]
dynamics = ["random"]
sigmas = [0.5]
"#;

fn parse(overrides: &[&str]) -> Result<Sweep, PlanError> {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    parse_sweep("t.toml", SWEEP, &overrides, &|name| {
        crate::layout::builtin(name)
            .map(|text| Layout::parse(name, text).expect("built-in"))
            .ok_or_else(|| format!("no layout {name}"))
    })
}

#[test]
fn too_many_runs_are_refused_before_planning_naming_the_key_and_figures() {
    // 2 trainings (L on σ = 0.5, G on σ = 0): at most 2,500,000 seeds.
    assert!(parse(&["seeds=2500000"]).is_ok());
    let e = parse(&["seeds=2500001"]).unwrap_err().to_string();
    assert_eq!(
        e,
        "t.toml: key `seeds` (from --set): 2,500,001 seeds × 2 trainings would be 5,000,002 runs; a sweep may have at most 5,000,000 runs, so at most 2,500,000 seeds here"
    );
    // The largest count TOML can write does not overflow the product.
    let e = parse(&[&format!("seeds={}", i64::MAX)]).unwrap_err();
    assert!(
        e.to_string().contains("18,446,744,073,709,551,614 runs"),
        "{e}"
    );
}

#[test]
fn a_sweep_over_the_limit_is_refused_before_the_rest_is_expanded() {
    // 10,000 noise levels: 10,001 trainings (L on each, one G on σ = 0). At 1,000 seeds the
    // limit allows 5,000; the refusal comes at the 5,001st, the other 5,000 never made.
    let sigmas: Vec<String> = (1..=10_000)
        .map(|i| format!("{}", i as f64 / 1e4))
        .collect();
    let text = SWEEP.replace(
        "sigmas = [0.5]",
        &format!("sigmas = [{}]", sigmas.join(", ")),
    );
    let parse = |seeds: &str| {
        parse_sweep("t.toml", &text, &[seeds.to_string()], &|name| {
            Ok(Layout::parse(name, crate::layout::builtin(name).unwrap()).unwrap())
        })
    };
    let e = parse("seeds=1000").unwrap_err().to_string();
    assert_eq!(
        e,
        "t.toml: key `seeds` (from --set): 1,000 seeds × at least 5,001 trainings would be at least 5,001,000 runs; a sweep may have at most 5,000,000 runs, so at most 999 seeds here"
    );
    // Within the limit, every comparison is there and each training found once.
    let sweep = parse("seeds=10").unwrap();
    assert_eq!(sweep.comparisons.len(), 10_000);
    let trainings = sweep.trainings();
    assert_eq!(trainings.len(), 10_001);
    // G, trained on σ = 0, is tested on every target; each L on its own.
    assert_eq!(trainings[1].targets.len(), 10_000);
    assert!(trainings.iter().filter(|t| t.targets.len() == 1).count() == 10_000);
}

#[test]
fn an_override_error_quotes_only_the_override_to_blame() {
    let e = parse(&["seeds=3", "=5"]).unwrap_err().to_string();
    assert_eq!(
        e,
        "t.toml: --set \"=5\": expected key=value, the key is empty"
    );
    let e = parse(&["seeds=3", "protocol.blocks=many", "sweep_seed=2"])
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("t.toml: --set \"protocol.blocks=many\": "),
        "{e}"
    );
    let e = parse(&["protocol..blocks=3"]).unwrap_err().to_string();
    assert!(e.contains("has an empty part"), "{e}");
}

#[test]
fn thousands_groups_digits() {
    assert_eq!(thousands(0), "0");
    assert_eq!(thousands(999), "999");
    assert_eq!(thousands(1000), "1,000");
    assert_eq!(thousands(156_000), "156,000");
    assert_eq!(thousands(5_000_000), "5,000,000");
}

#[test]
fn dqn_params_read_assignments_and_name_the_bad_one() {
    let set = |xs: &[&str]| dqn_params(&xs.iter().map(|x| x.to_string()).collect::<Vec<_>>());
    assert_eq!(set(&[]), Ok(crate::agents::DQN_DEFAULTS));
    let p = set(&[
        "learning_starts=500",
        "epsilon_decay_steps=2000",
        "learning_rate=1e-3",
    ])
    .unwrap();
    assert_eq!(
        (
            p.learning_starts,
            p.epsilon_decay_steps,
            p.learning_rate,
            p.batch_size
        ),
        (500, 2000, 1e-3, 32)
    );
    let e = set(&["learning_starts=500", "learning_start=5"]).unwrap_err();
    assert!(
        e.starts_with("\"learning_start=5\": unknown field `learning_start`"),
        "{e}"
    );
    let e = set(&["batch_size=many"]).unwrap_err();
    assert!(e.starts_with("\"batch_size=many\": "), "{e}");
    assert_eq!(set(&["gamma=1.5"]).unwrap_err(), "gamma must be in [0, 1]");
    assert_eq!(
        set(&["gamma"]).unwrap_err(),
        "\"gamma\": expected key=value"
    );
}

#[test]
fn impossible_dqn_values_are_refused_without_a_dqn_agent() {
    // The sweep lists only a tabular agent; its `[dqn]` is still the file's.
    let e = parse(&["dqn.batch_size=0"]).unwrap_err().to_string();
    assert!(e.contains("dqn.batch_size"), "{e}");
    assert!(parse(&["dqn.batch_size=32"]).is_ok());
}

#[test]
fn a_huge_set_value_is_not_echoed_whole() {
    let huge = format!("agents=[\"{}\"]", "x".repeat(100_000));
    let e = parse(&[&huge]).unwrap_err().to_string();
    assert!(e.len() < 1_000, "{} bytes: {}", e.len(), &e[..200]);
    assert!(e.contains("agents"), "{e}");
    let e = parse(&[&format!("{}=1", "k".repeat(100_000))])
        .unwrap_err()
        .to_string();
    assert!(e.len() < 1_000 && e.contains("bytes"), "{} bytes", e.len());
}
