//! Hyper-parameter sets in the analysis and the report (issue 23): each set is analysed as
//! the sweep of its values alone, claims are checked under every set (robust, fragile with
//! the key that flips them, absent), and `indoor run` writes the robustness map and the
//! set-aware tables.

use indoor_core::analysis::{Analysis, Options, analyse_all};
use indoor_core::claims::{RobustnessVerdict, Status, check_all};
use indoor_core::layout::builtin_layout;
use indoor_core::plan::{Sweep, parse_sweep};
use indoor_tests::{indoor, records, run, scratch, text};

const BASE: &str = r#"
store = "unused.sqlite"
seeds = 3
seeds_per_job = 3
agents = ["qlearning-egreedy", "sarsa-boltzmann"]
[protocol]
blocks = 4
train_episodes_per_block = 5
test_episodes = 3
[[noise]]
layouts = ["v3", "p1"]
dynamics = ["random"]
sigmas = [0.1, 0.5]

[[claim]]
id = "all-at-least"
figure = "text"
text = "G on par or better everywhere."
states = "G>=L"

[[claim]]
id = "pacman-g"
figure = "Fig. 3"
text = "G beats L on PacMan."
states = "G>L"
games = ["pacman"]
"#;

/// Two named sets: the sweep's own values, and one that changes α, τ and the length.
const NAMED: &str = r#"
[[hyper_set]]
name = "paper"

[[hyper_set]]
name = "fast-hot"
alpha = 0.3
temperature = 5
blocks = 3
"#;

fn sweep(text: &str, overrides: &[&str]) -> Sweep {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    parse_sweep("test.toml", text, &overrides, &builtin_layout).expect("the sweep parses")
}

/// An analysis' cells as JSON, exploration grids left out (only the reference set keeps
/// them).
fn cells_without_grids(a: &Analysis) -> serde_json::Value {
    let mut cells = serde_json::to_value(&a.cells).unwrap();
    for c in cells.as_array_mut().unwrap() {
        if let Some(e) = c.get_mut("exploration").and_then(|e| e.as_object_mut()) {
            e.remove("grid");
        }
    }
    cells
}

#[test]
fn each_set_is_analysed_as_the_sweep_of_its_values_alone() {
    let sets = sweep(&format!("{BASE}{NAMED}"), &[]);
    assert_eq!(sets.reference_hyper_set(), Some(0));
    let analyses = analyse_all(&sets, &records(&sets), Options::default()).unwrap();
    let names: Vec<Option<&str>> = analyses.iter().map(|a| a.hyper.as_deref()).collect();
    assert_eq!(names, [Some("paper"), Some("fast-hot")]);
    // The reference set is the sweep without sets: the same cells, grids included.
    let plain = sweep(BASE, &[]);
    let alone = analyse_all(&plain, &records(&plain), Options::default()).unwrap();
    assert_eq!(
        serde_json::to_value(&analyses[0].cells).unwrap(),
        serde_json::to_value(&alone[0].cells).unwrap()
    );
    assert!(alone[0].hyper.is_none());
    // The other set is the sweep run with its values: same runs (a set is not part of a run's
    // identity), same cells, same Holm family.
    let hot = sweep(
        BASE,
        &[
            "hyper.alpha=0.3",
            "hyper.temperature=5",
            "protocol.blocks=3",
        ],
    );
    let hot_alone = analyse_all(&hot, &records(&hot), Options::default()).unwrap();
    assert_eq!(
        cells_without_grids(&analyses[1]),
        cells_without_grids(&hot_alone[0])
    );
    assert!(analyses[1].cells.iter().all(|c| c.l_curve.len() == 3));
    assert!(
        analyses[1]
            .cells
            .iter()
            .filter_map(|c| c.exploration.as_ref())
            .all(|e| e.grid.cells.is_empty())
    );
    // Claims: the table's checks are the reference set's; the robustness has both sets.
    let rows = check_all(&sets, &analyses);
    let plain_rows = check_all(&plain, &alone);
    for (row, plain_row) in rows.iter().zip(&plain_rows) {
        assert_eq!(row.checks.len(), 1);
        assert_eq!(row.checks[0].status, plain_row.checks[0].status);
        assert!(plain_row.robustness.is_empty());
        let r = &row.robustness[0];
        assert_eq!(r.fidelity, "exact");
        assert_eq!(r.statuses.len(), 2);
        assert_eq!(r.statuses[0], row.checks[0].status);
        let hot_status = check_all(&hot, &hot_alone)
            .into_iter()
            .find(|h| h.claim.id == row.claim.id)
            .unwrap()
            .checks[0]
            .status;
        assert_eq!(r.statuses[1], hot_status, "{}", row.claim.id);
        let holds = r.statuses.iter().filter(|&&s| s == Status::Holds).count();
        assert_eq!(r.holds_in, holds);
        let expected = match holds {
            0 => RobustnessVerdict::Absent,
            2 => RobustnessVerdict::Robust,
            _ => RobustnessVerdict::Fragile,
        };
        assert_eq!(r.verdict, expected, "{}", row.claim.id);
    }
}

#[test]
fn a_set_that_does_not_act_on_an_agent_shares_its_runs() {
    // τ acts on the Boltzmann agent only: the ε-greedy agent's cells of the two sets are the
    // same runs (stored once, under the first set), the Boltzmann agent's are not.
    let grid = "[hyper_grid]\ntemperature = [1.5, 5]\n";
    let sets = sweep(&format!("{BASE}{grid}"), &[]);
    let stored = sets.stored_hyper_sets();
    let first = Some("temperature=1.5".to_string());
    assert_eq!(stored[1], [first.clone(), Some("temperature=5".into())]);
    assert_eq!(stored[0], [first.clone(), first]);
    let analyses = analyse_all(&sets, &records(&sets), Options::default()).unwrap();
    for (a, b) in analyses[0].cells.iter().zip(&analyses[1].cells) {
        assert_eq!(a.comparison, b.comparison);
        if a.agent == "qlearning-egreedy" {
            assert_eq!(a.l_final, b.l_final, "{}", a.comparison);
            assert_eq!(a.g_final, b.g_final, "{}", a.comparison);
        }
    }
    let boltzmann_differs = analyses[0]
        .cells
        .iter()
        .zip(&analyses[1].cells)
        .any(|(a, b)| a.agent == "sarsa-boltzmann" && !a.trivial && a.l_final != b.l_final);
    assert!(boltzmann_differs, "τ changes the Boltzmann agent's runs");
}

#[test]
fn a_sweep_of_sets_runs_and_reports_the_robustness_map() {
    let dir = scratch("hyper", "report");
    let config = dir.join("sets.toml");
    let store = dir.join("sets.sqlite");
    let grid = "[hyper_grid]\nalpha = [0.05, 0.3]\nblocks = [3, 4]\n";
    std::fs::write(&config, format!("{BASE}{grid}")).unwrap();
    let o = run(
        &indoor(),
        &[
            "run".to_string(),
            config.display().to_string(),
            "--set".into(),
            format!("store={}", store.display()),
            "--workers".into(),
            "2".into(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let report = dir.join("sets-report");
    let index = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(
        index.contains(r#"id="robustness""#),
        "the robustness section"
    );
    assert!(
        index.contains(r#"id="map-all-at-least-exact""#),
        "a map per claim"
    );
    assert!(index.contains("reference of the sweep's 4 sets"));
    // The reference is the set with the sweep's own values: α 0.05 (the default), 4 blocks.
    assert!(index.contains("<code>alpha=0.05,blocks=4</code>"));
    // summary.csv: every set's cells, with a last column `hyper`.
    let summary = std::fs::read_to_string(report.join("summary.csv")).unwrap();
    let header: Vec<&str> = summary.lines().next().unwrap().split(',').collect();
    assert_eq!(header.last(), Some(&"hyper"));
    let cells_per_set = 4 * 2; // comparisons × agent types
    assert_eq!(summary.lines().count(), 1 + 4 * cells_per_set);
    for set in ["alpha=0.05,blocks=3", "alpha=0.3,blocks=4"] {
        let n = summary
            .lines()
            .filter(|l| l.ends_with(&format!("\"{set}\"")))
            .count();
        assert_eq!(n, cells_per_set, "{set}");
    }
    // curves.csv: the reference set's curves only, 4 blocks each.
    let curves = std::fs::read_to_string(report.join("curves.csv")).unwrap();
    assert!(
        curves
            .lines()
            .skip(1)
            .all(|l| l.ends_with("\"alpha=0.05,blocks=4\""))
    );
    assert_eq!(curves.lines().count(), 1 + cells_per_set * 2 * 4);
    // claims.csv: the robustness columns; robustness.csv: a row per claim and set.
    let claims = std::fs::read_to_string(report.join("claims.csv")).unwrap();
    assert!(
        claims
            .lines()
            .next()
            .unwrap()
            .ends_with("hyper,sets_with_data,holds_in,partly_in,robustness,flipped_by")
    );
    let robustness = std::fs::read_to_string(report.join("robustness.csv")).unwrap();
    assert_eq!(
        robustness.lines().next().unwrap(),
        "claim,fidelity,hyper,reference,status,alpha,gamma,temperature,epsilon_first,epsilon_later,blocks"
    );
    assert_eq!(robustness.lines().count(), 1 + 2 * 4);
    assert_eq!(
        robustness.lines().filter(|l| l.contains(",true,")).count(),
        2,
        "one reference row per claim"
    );
    // report.json: one analysis (the reference set's) per variant set.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("report.json")).unwrap())
            .unwrap();
    assert_eq!(json["analyses"].as_array().unwrap().len(), 1);
    let verdicts: Vec<&str> = json["claims"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["robustness"][0]["verdict"].as_str().unwrap())
        .collect();
    assert_eq!(verdicts.len(), 2);
    assert!(
        verdicts
            .iter()
            .all(|v| ["robust", "fragile", "absent"].contains(v))
    );
}
