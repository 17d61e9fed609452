//! Hyper-parameter sets: identities with and without sets, grid expansion, the crossing with
//! agent types, and every bad input named with its key and line.

use super::*;
use crate::layout::Layout;

/// Two agent types, one Boltzmann and one ε-greedy, on one noise comparison.
const BASE: &str = r#"store = "x.sqlite"
seeds = 4
seeds_per_job = 2
agents = ["qlearning-boltzmann", "sarsa-egreedy"]
[[noise]]
layouts = ["v2"]
dynamics = ["random"]
sigmas = [0.5]
"#;

fn sweep_of(text: &str) -> Result<Sweep, PlanError> {
    parse_sweep("t.toml", text, &[], &|name| {
        crate::layout::builtin(name)
            .map(|text| Layout::parse(name, text).expect("built-in"))
            .ok_or_else(|| format!("no layout {name}"))
    })
}

fn with(extra: &str) -> Result<Sweep, PlanError> {
    sweep_of(&format!("{BASE}{extra}"))
}

fn job_ids(s: &Sweep) -> Vec<String> {
    s.plan().jobs.into_iter().map(|j| j.id).collect()
}

#[test]
fn a_sweep_without_sets_has_no_set_in_its_runs_or_its_json() {
    let s = with("").unwrap();
    assert!(s.hyper_sets.is_empty());
    assert!(
        s.plan()
            .jobs
            .iter()
            .flat_map(|j| &j.runs)
            .all(|r| r.hyper.is_none())
    );
    let json = serde_json::to_string(&s).unwrap();
    assert!(!json.contains("hyper_sets"), "{json}");
}

#[test]
fn a_set_of_the_defaults_trains_the_same_runs_under_other_job_ids_and_fingerprint() {
    let plain = with("").unwrap();
    let named = with("[[hyper_set]]\nname = \"paper\"\n").unwrap();
    let runs = |s: &Sweep| -> Vec<u64> {
        s.plan()
            .jobs
            .iter()
            .flat_map(|j| &j.runs)
            .map(|r| r.identity())
            .collect()
    };
    // The same trainings (the set names no value that differs), so the same streams...
    assert_eq!(runs(&plain), runs(&named));
    // ...but the set is part of the job ids and of the fingerprint.
    let (a, b) = (job_ids(&plain), job_ids(&named));
    assert_eq!(a.len(), b.len());
    assert!(a.iter().all(|id| !b.contains(id)));
    assert_ne!(plain.fingerprint(), named.fingerprint());
    assert!(
        named
            .plan()
            .jobs
            .iter()
            .flat_map(|j| &j.runs)
            .all(|r| r.hyper.as_deref() == Some("paper"))
    );
}

#[test]
fn named_sets_take_the_rest_from_hyper_and_protocol() {
    let s = with(
        "[hyper]\ngamma = 0.95\n[[hyper_set]]\nname = \"alpha-0.2\"\nalpha = 0.2\n[[hyper_set]]\nname = \"long\"\nblocks = 48\n",
    )
    .unwrap();
    assert_eq!(s.hyper_sets.len(), 2);
    let t = s.trainings();
    // 2 sets × 2 agent types × (L, G).
    assert_eq!(t.len(), 8);
    let first = &t[0];
    assert_eq!(first.hyper.as_deref(), Some("alpha-0.2"));
    assert_eq!((first.agent.alpha, first.agent.gamma), (0.2, 0.95));
    assert_eq!(first.protocol.blocks, 100);
    let long = t
        .iter()
        .find(|t| t.hyper.as_deref() == Some("long"))
        .unwrap();
    assert_eq!((long.agent.alpha, long.protocol.blocks), (0.05, 48));
    // Distinct sets, distinct runs and jobs.
    let ids = job_ids(&s);
    let unique: std::collections::HashSet<_> = ids.iter().collect();
    assert_eq!(unique.len(), ids.len());
}

#[test]
fn a_grid_is_the_product_named_by_its_values_and_keys_act_only_where_they_act() {
    let s = with(
        "[hyper_grid]\nalpha = [0.02, 0.2]\ntemperature = [0.5, 5]\nepsilon_later = [0.01, 0.1, 0.025]\n",
    )
    .unwrap();
    let names: Vec<&str> = s.hyper_sets.iter().map(|h| h.name.as_str()).collect();
    assert_eq!(names.len(), 12);
    assert_eq!(names[0], "alpha=0.02,temperature=0.5,epsilon_later=0.01");
    assert_eq!(names[1], "alpha=0.02,temperature=0.5,epsilon_later=0.1");
    assert_eq!(names[11], "alpha=0.2,temperature=5,epsilon_later=0.025");
    // The Boltzmann agent is trained under 2 × 2 settings (ε does not act on it), the
    // ε-greedy one under 2 × 3 (τ does not): 10 settings, not 24.
    let settings = s.agent_settings();
    let of = |agent: usize| settings.iter().filter(|x| x.agent == agent).count();
    assert_eq!((of(0), of(1)), (4, 6));
    assert_eq!(s.trainings().len(), 10 * 2);
    assert_eq!(s.plan().runs(), 10 * 2 * 4);
    // A setting is stored under the first set that trains it so.
    assert_eq!(
        settings[0].set.as_deref(),
        Some("alpha=0.02,temperature=0.5,epsilon_later=0.01")
    );
    assert_eq!(
        settings[0].acting.as_deref(),
        Some("alpha=0.02,gamma=0.9,temperature=0.5,blocks=100")
    );
}

/// The error of a sweep file, as the command line prints it.
fn error(extra: &str) -> String {
    with(extra).unwrap_err().to_string()
}

#[test]
fn bad_sets_are_refused_naming_the_key_and_line() {
    // BASE has 8 lines; the extra text starts on line 9.
    let cases = [
        (
            "[[hyper_set]]\nname = \"a\"\nalpha = 0\n",
            "t.toml: key `hyper_set[0].alpha` (line 11): must be in (0, 1], got 0",
        ),
        (
            "[[hyper_set]]\nname = \"a\"\nalpha = 1.5\n",
            "t.toml: key `hyper_set[0].alpha` (line 11): must be in (0, 1], got 1.5",
        ),
        (
            "[[hyper_set]]\nname = \"a\"\n[[hyper_set]]\nname = \"b\"\ntemperature = 0\n",
            "t.toml: key `hyper_set[1].temperature` (line 13): must be a positive number, got 0",
        ),
        (
            "[[hyper_set]]\nname = \"a\"\ntemperature = -1\n",
            "t.toml: key `hyper_set[0].temperature` (line 11): must be a positive number, got -1",
        ),
        (
            "[[hyper_set]]\nname = \"a\"\nepsilon_later = 1.1\n",
            "t.toml: key `hyper_set[0].epsilon_later` (line 11): must be in [0, 1], got 1.1",
        ),
        (
            "[[hyper_set]]\nname = \"a\"\nepsilon_first = -0.1\n",
            "t.toml: key `hyper_set[0].epsilon_first` (line 11): must be in [0, 1], got -0.1",
        ),
        (
            "[[hyper_set]]\nname = \"a\"\ngamma = 1\n",
            "t.toml: key `hyper_set[0].gamma` (line 11): must be in [0, 1), got 1",
        ),
        (
            "[[hyper_set]]\nname = \"a\"\nblocks = 0\n",
            "t.toml: key `hyper_set[0].blocks` (line 11): must be at least 1, got 0",
        ),
        (
            "[[hyper_set]]\nname = \"a\"\n[[hyper_set]]\nname = \"a\"\nalpha = 0.2\n",
            "t.toml: key `hyper_set[1].name` (line 12): \"a\" names two hyper-parameter sets",
        ),
        (
            "[[hyper_set]]\nname = \" \"\n",
            "t.toml: key `hyper_set[0].name` (line 10): must not be empty",
        ),
        (
            "[hyper_grid]\nalpha = [0.1]\ntemperature = []\n",
            "t.toml: key `hyper_grid.temperature` (line 11): the list is empty: give at least one value",
        ),
        (
            "[hyper_grid]\nalpha = [0.1, 0.1]\n",
            "t.toml: key `hyper_grid.alpha` (line 10): 0.1 is listed twice",
        ),
        (
            "[hyper_grid]\ngamma = [0.9, 1.0]\n",
            "t.toml: key `hyper_grid.gamma` (line 10): must be in [0, 1), got 1",
        ),
        (
            "[hyper_grid]\n",
            "t.toml: key `hyper_grid` (line 9): give a list of values for at least one of alpha, gamma, temperature, epsilon_first, epsilon_later, blocks",
        ),
        (
            "[[hyper_set]]\nname = \"a\"\n[hyper_grid]\nalpha = [0.1]\n",
            "t.toml: key `hyper_grid` (line 11): a sweep names its hyper-parameter sets one by one (`[[hyper_set]]`) or as a grid (`[hyper_grid]`), not both",
        ),
        (
            "[hyper]\ngamma = 1.0\n",
            "t.toml: key `hyper.gamma` (line 10): must be in [0, 1), got 1",
        ),
    ];
    for (extra, expected) in cases {
        assert_eq!(error(extra), expected, "{extra}");
    }
}

#[test]
fn an_unknown_key_in_a_set_or_the_grid_is_refused_with_its_line() {
    let e = error("[[hyper_set]]\nname = \"a\"\nalpah = 0.2\n");
    assert!(
        e.contains("line 11") && e.contains("unknown field `alpah`"),
        "{e}"
    );
    let e = error("[hyper_grid]\nmax_steps = [10]\n");
    assert!(
        e.contains("line 10") && e.contains("unknown field `max_steps`"),
        "{e}"
    );
    // A blocks count is a whole number.
    let e = error("[hyper_grid]\nblocks = [1.5]\n");
    assert!(e.contains("line 10"), "{e}");
}

#[test]
fn a_set_over_the_run_limit_counts_its_trainings() {
    // 12 grid sets → 20 trainings; 5,000,000 / 20 = 250,000 seeds at most.
    let grid = "[hyper_grid]\nalpha = [0.02, 0.2]\ntemperature = [0.5, 5]\nepsilon_later = [0.01, 0.1, 0.025]\n";
    let text = format!("{BASE}{grid}");
    let at = |seeds: u64| sweep_of(&text.replace("seeds = 4", &format!("seeds = {seeds}")));
    assert!(at(250_000).is_ok());
    let e = at(250_001).unwrap_err().to_string();
    assert!(e.contains("so at most 250,000 seeds here"), "{e}");
}

/// The ```toml blocks of docs/sweeps.md that name hyper-parameter sets.
fn documented_examples() -> Vec<String> {
    let doc = include_str!("../../docs/sweeps.md");
    doc.split("```toml\n")
        .skip(1)
        .filter_map(|rest| rest.split_once("```").map(|(block, _)| block.to_string()))
        .filter(|block| block.contains("[[hyper_set]]") || block.contains("[hyper_grid]"))
        .collect()
}

#[test]
fn the_documented_examples_parse_and_expand_as_the_doc_says() {
    let examples = documented_examples();
    assert_eq!(examples.len(), 2, "{examples:?}");
    let named = with(&examples[0]).unwrap();
    let names: Vec<&str> = named.hyper_sets.iter().map(|h| h.name.as_str()).collect();
    assert_eq!(names, ["paper", "alpha-0.2", "long-cold"]);
    let long = &named.hyper_sets[2];
    assert_eq!(
        (long.blocks, long.temperature, long.alpha),
        (400, 0.5, 0.05)
    );
    let grid = with(&examples[1]).unwrap();
    assert_eq!(grid.hyper_sets.len(), 18);
    assert_eq!(
        grid.hyper_sets[0].name,
        "alpha=0.05,temperature=0.5,epsilon_later=0.01"
    );
    // "a Boltzmann agent under 2 × 3 = 6 settings and an ε-greedy one under 2 × 3 = 6".
    let settings = grid.agent_settings();
    let of = |agent: usize| settings.iter().filter(|x| x.agent == agent).count();
    assert_eq!((of(0), of(1)), (6, 6));
}
