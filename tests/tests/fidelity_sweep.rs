//! Variant sets in sweeps (SPEC 8, issue 8): planning under several sets, the analysis per
//! set, the claims, and a sweep with variant sets and claims run end to end through `indoor`.

use std::collections::HashSet;

use indoor_core::analysis::{Options, RunRecord, analyse, analyse_all};
use indoor_core::claims::{Status, check_all};
use indoor_core::fidelity::{Fidelity, Variant};
use indoor_core::layout::builtin_layout;
use indoor_core::plan::Statement;
use indoor_core::plan::{PlanError, Sweep, parse_sweep};
use indoor_core::stats::Verdict;
use indoor_tests::{indoor, records, run, scratch, text};

fn parse(text: &str) -> Result<Sweep, PlanError> {
    parse_sweep("test.toml", text, &[], &builtin_layout)
}

fn sweep(text: &str) -> Sweep {
    parse(text).expect("the sweep parses")
}

const BASE: &str = r#"
store = "unused.sqlite"
seeds = 3
seeds_per_job = 3
agents = ["qlearning-egreedy", "sarsa-egreedy"]
[protocol]
blocks = 4
train_episodes_per_block = 5
test_episodes = 3
[[noise]]
layouts = ["v3", "p1"]
dynamics = ["random"]
sigmas = [0.1, 0.5]
"#;

fn with_sets(sets: &str) -> String {
    format!("fidelity = {sets}\n{BASE}")
}

#[test]
fn a_variant_set_that_does_not_act_adds_no_runs() {
    let exact = sweep(BASE).trainings();
    let physics = sweep(&with_sets(r#"["exact", "physics"]"#)).trainings();
    // physics acts on Pong only: p1's trainings double, v3's do not.
    let count = |ts: &[indoor_core::plan::Training], layout: &str| {
        ts.iter()
            .filter(|t| t.world.layout_name() == layout)
            .count()
    };
    assert_eq!(count(&physics, "v3"), count(&exact, "v3"));
    assert_eq!(count(&physics, "p1"), 2 * count(&exact, "p1"));
    assert!(
        physics
            .iter()
            .all(|t| t.world.layout_name() == "p1" || t.fidelity.is_exact())
    );
    // authors on Q-learning PacMan: jump, teleport-noop and no-step-cap act (not the SARSA
    // variants); the effective set is what the run carries.
    let authors = sweep(&with_sets(r#"["authors"]"#)).trainings();
    for t in &authors {
        let q = t.agent.name().starts_with("qlearning");
        assert_eq!(t.fidelity.contains(Variant::SarsaUpdate), !q, "{t:?}");
        assert_eq!(
            t.fidelity.contains(Variant::Jump),
            t.world.layout_name() == "v3"
        );
        assert_eq!(
            t.fidelity.contains(Variant::Physics),
            t.world.layout_name() == "p1"
        );
    }
}

#[test]
fn exact_only_sweeps_keep_their_plan_and_fingerprint() {
    let plain = sweep(BASE);
    let named = sweep(&with_sets(r#"["exact"]"#));
    assert_eq!(plain.fingerprint(), named.fingerprint());
    assert_eq!(plain.plan(), named.plan());
    let two = sweep(&with_sets(r#"["exact", "physics"]"#));
    assert_ne!(plain.fingerprint(), two.fingerprint());
    // The exact runs of the two-set sweep are the exact sweep's runs.
    let exact_runs: HashSet<u64> = plain
        .plan()
        .jobs
        .iter()
        .flat_map(|j| j.runs.iter().map(|r| r.identity()))
        .collect();
    let two_exact: HashSet<u64> = two
        .plan()
        .jobs
        .iter()
        .flat_map(|j| j.runs.iter())
        .filter(|r| r.fidelity.is_exact())
        .map(|r| r.identity())
        .collect();
    assert_eq!(exact_runs, two_exact);
}

#[test]
fn sarsa_test_learning_gives_each_target_its_own_training() {
    let s = sweep(&with_sets(r#"["sarsa-test-learning"]"#));
    for t in s.trainings() {
        let sarsa = t.agent.name().starts_with("sarsa");
        assert_eq!(t.fidelity.contains(Variant::SarsaTestLearning), sarsa);
        if sarsa {
            assert_eq!(t.targets.len(), 1, "{t:?}");
        }
    }
    // G (trained on σ = 0) is tested on both σ: one training per target for SARSA, one for
    // both targets for Q-learning.
    let g: Vec<_> = s
        .trainings()
        .into_iter()
        .filter(|t| t.world.layout_name() == "v3" && t.world.sigma().is_zero())
        .collect();
    assert_eq!(
        g.iter()
            .filter(|t| t.agent.name() == "sarsa-egreedy")
            .count(),
        2
    );
    assert_eq!(
        g.iter()
            .find(|t| t.agent.name() == "qlearning-egreedy")
            .map(|t| t.targets.len()),
        Some(2)
    );
}

#[test]
fn each_set_is_analysed_from_its_own_runs_and_exact_matches_the_exact_sweep() {
    let two = sweep(&with_sets(r#"["exact", "physics,no-step-cap"]"#));
    let runs = records(&two);
    let analyses = analyse_all(&two, &runs, Options::default()).unwrap();
    assert_eq!(analyses.len(), 2);
    assert_eq!(analyses[0].fidelity, "exact");
    assert_eq!(analyses[1].fidelity, "physics,no-step-cap");
    let plain = sweep(BASE);
    let alone = analyse(
        &plain,
        Fidelity::EXACT,
        &records(&plain),
        Options::default(),
    )
    .unwrap();
    // Same cells, same numbers: the exact set of a multi-set sweep is the exact sweep.
    assert_eq!(
        serde_json::to_value(&alone.cells).unwrap(),
        serde_json::to_value(&analyses[0].cells).unwrap()
    );
    // The second set's Pong cells come from other runs (other curves); its PacMan cells use
    // the runs where only no-step-cap acts.
    let pong = |a: &indoor_core::analysis::Analysis| -> Vec<Vec<f64>> {
        a.cells
            .iter()
            .filter(|c| c.layout == "p1")
            .map(|c| c.l_final.clone())
            .collect()
    };
    assert_ne!(pong(&analyses[0]), pong(&analyses[1]));
    assert!(analyses[1].cells.iter().all(|c| c.n_l == 3 && c.n_g == 3));
}

const CLAIMS: &str = r#"
[[claim]]
id = "pacman-g"
figure = "Fig. 3"
text = "G beats L on PacMan."
states = "G>L"
games = ["pacman"]

[[claim]]
id = "all-at-least"
figure = "text"
text = "G on par or better everywhere."
states = "G>=L"

[[claim]]
id = "pong-sarsa-l"
figure = "text"
text = "L beats G for SARSA on Pong."
states = "L>G"
layouts = ["p1"]
agents = ["sarsa-egreedy"]

[[claim]]
id = "dlg"
figure = "Fig. 7 e"
text = "D_LG higher where L > G."
states = "dlg-higher-when-l-better"

[[claim]]
id = "rho"
figure = "text"
text = "Spearman positive."
states = "spearman-positive"
"#;

#[test]
fn claims_follow_the_verdicts_of_the_cells_they_cover() {
    let s = sweep(&format!("{}{CLAIMS}", with_sets(r#"["exact", "physics"]"#)));
    let analyses = analyse_all(&s, &records(&s), Options::default()).unwrap();
    let rows = check_all(&s, &analyses);
    assert_eq!(rows.len(), 5);
    for row in &rows {
        assert_eq!(row.checks.len(), 2);
        for (check, analysis) in row.checks.iter().zip(&analyses) {
            assert_eq!(check.fidelity, analysis.fidelity);
            let verdicts: Vec<Verdict> = check
                .cells
                .iter()
                .map(|&i| analysis.cells[i].verdict)
                .collect();
            assert!(check.cells.iter().all(|&i| !analysis.cells[i].trivial));
            let wanted = match row.claim.statement {
                Statement::GBetter => Some(vec![Verdict::GBetter]),
                Statement::GAtLeast => Some(vec![Verdict::GBetter, Verdict::NoDifference]),
                Statement::LBetter => Some(vec![Verdict::LBetter]),
                _ => None,
            };
            if let Some(wanted) = wanted {
                let meeting = verdicts.iter().filter(|v| wanted.contains(v)).count();
                assert_eq!(meeting, check.meeting.len(), "{}", check.detail);
                let expected = if verdicts.is_empty() {
                    Status::NoData
                } else if meeting == verdicts.len() {
                    Status::Holds
                } else if meeting == 0 {
                    Status::Fails
                } else {
                    Status::Partly
                };
                assert_eq!(check.status, expected, "{}: {}", row.claim.id, check.detail);
            }
        }
    }
    // The filters cover what they say.
    let pacman = &rows[0].checks[0];
    assert!(
        pacman
            .cells
            .iter()
            .all(|&i| analyses[0].cells[i].layout == "v3")
    );
    let pong_sarsa = &rows[2].checks[0];
    assert!(pong_sarsa.cells.iter().all(|&i| {
        let c = &analyses[0].cells[i];
        c.layout == "p1" && c.agent == "sarsa-egreedy"
    }));
    // A claim that does not hold in exact names the single variants under which it holds.
    for row in &rows {
        let exact = row.checks[0].status;
        let physics = row.checks[1].status;
        let named = row.made_to_hold_by.contains(&"physics".to_string());
        assert_eq!(
            named,
            matches!(exact, Status::Fails | Status::Partly) && physics == Status::Holds,
            "{}",
            row.claim.id
        );
    }
}

#[test]
fn bad_variant_sets_and_claims_name_the_key_and_line() {
    let err = |text: &str| parse(text).unwrap_err().to_string();
    let e = err(&with_sets(r#"["exact", "jumpy"]"#));
    assert!(
        e.contains("fidelity") && e.contains("jumpy") && e.contains("line 1"),
        "{e}"
    );
    let e = err(&with_sets(r#"["exact,physics"]"#));
    assert!(
        e.contains("exact") && e.contains("cannot be combined"),
        "{e}"
    );
    let e = err(&with_sets(r#"["physics", "physics"]"#));
    assert!(e.contains("listed twice"), "{e}");
    let e = err(&with_sets("[]"));
    assert!(e.contains("at least one"), "{e}");
    let claim = |body: &str| {
        format!("{BASE}\n[[claim]]\nid = \"x\"\nfigure = \"f\"\ntext = \"t\"\n{body}\n")
    };
    let e = err(&claim("states = \"G>>L\""));
    assert!(e.contains("claim[0]") && e.contains("G>>L"), "{e}");
    let e = err(&claim("states = \"G>L\"\nagents = [\"dqn\"]"));
    assert!(e.contains("dqn") && e.contains("not an agent type"), "{e}");
    let e = err(&claim("states = \"G>L\"\ngames = [\"chess\"]"));
    assert!(e.contains("chess"), "{e}");
    let e = err(&claim("states = \"G>L\"\nlayout = [\"v3\"]"));
    assert!(e.contains("layout"), "{e}");
}

#[test]
fn a_sweep_with_variant_sets_and_claims_runs_and_reports_them() {
    let dir = scratch("fidelity", "sweep");
    let config = dir.join("sets.toml");
    let store = dir.join("sets.sqlite");
    let text_of = format!(
        "{}{CLAIMS}",
        with_sets(r#"["exact", "physics", "authors"]"#)
    );
    std::fs::write(&config, text_of).unwrap();
    let args = |extra: &[&str]| -> Vec<String> {
        let mut a = vec![
            "run".to_string(),
            config.display().to_string(),
            "--set".into(),
            format!("store={}", store.display()),
            "--workers".into(),
            "2".into(),
        ];
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let o = run(&indoor(), &args(&[]));
    assert!(o.status.success(), "{}", text(&o));
    let report = dir.join("sets-report");
    for page in [
        "index.html",
        "fidelity-physics.html",
        "fidelity-authors.html",
    ] {
        assert!(report.join(page).is_file(), "{page} missing: {}", text(&o));
    }
    // report.json names one analysis file per set, each complete (every cell of the set).
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("report.json")).unwrap())
            .unwrap();
    let sets: Vec<&str> = json["analyses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["fidelity"].as_str().unwrap())
        .collect();
    assert_eq!(sets, ["exact", "physics", "authors"]);
    let mut cells = Vec::new();
    for entry in json["analyses"].as_array().unwrap() {
        let file = entry["file"].as_str().unwrap();
        assert_eq!(
            file,
            format!("analysis-{}.json", entry["fidelity"].as_str().unwrap())
        );
        let analysis: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(report.join(file)).unwrap()).unwrap();
        assert_eq!(analysis["fidelity"], entry["fidelity"]);
        cells.push(analysis["cells"].as_array().unwrap().len());
    }
    assert!(cells.iter().all(|&n| n > 0 && n == cells[0]), "{cells:?}");
    let index = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(index.contains("The paper's claims"));
    assert!(index.contains(r#"href="fidelity-authors.html""#));
    let claims = std::fs::read_to_string(report.join("claims.csv")).unwrap();
    // Header plus one row per (claim, variant set).
    assert_eq!(claims.lines().count(), 1 + 5 * 3, "{claims}");
    let summary = std::fs::read_to_string(report.join("summary.csv")).unwrap();
    for set in ["exact", "physics", "authors"] {
        assert!(
            summary.lines().any(|l| l.ends_with(&format!(",{set}"))),
            "{set} missing from summary.csv"
        );
    }
    // status names the sets; resuming does nothing; the digest is stable.
    let status = run(&indoor(), &["status".into(), store.display().to_string()]);
    let status = String::from_utf8_lossy(&status.stdout).to_string();
    assert!(
        status.contains("variants exact | physics | authors"),
        "{status}"
    );
    let digest = || {
        let o = run(&indoor(), &["digest".into(), store.display().to_string()]);
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .last()
            .unwrap()
            .to_string()
    };
    let before = digest();
    let again = run(&indoor(), &args(&["--no-report"]));
    assert!(again.status.success(), "{}", text(&again));
    assert!(String::from_utf8_lossy(&again.stderr).contains("resuming"));
    assert_eq!(digest(), before);
}

#[test]
fn analysing_group_by_group_with_r_star_first_is_analysing_all_at_once() {
    // Two layouts (v3, p1): two groups. The report reads a store one group at a time, with R*
    // computed before any run; the analysis must be the one of all runs at once, per set.
    use indoor_core::analysis::{OptimalReturns, analyse_in_groups, layout_groups};
    let two = sweep(&with_sets(r#"["exact", "physics,no-step-cap"]"#));
    let runs = records(&two);
    let groups = layout_groups(&two);
    assert_eq!(
        groups.iter().map(|(l, _)| l.clone()).collect::<Vec<_>>(),
        [vec!["v3".to_string()], vec!["p1".to_string()]]
    );
    let members: Vec<Vec<usize>> = groups.iter().map(|(_, m)| m.clone()).collect();
    let optimal = OptimalReturns::of_sweep(&two, Options::default()).unwrap();
    let whole = analyse_all(&two, &runs, Options::default()).unwrap();
    for (&fidelity, whole) in two.fidelities.iter().zip(&whole) {
        let mut asked = Vec::new();
        let mut by_group = analyse_in_groups(
            &two,
            fidelity,
            Options::default(),
            || Ok::<_, indoor_core::analysis::AnalysisError>(&optimal),
            &members,
            |g| {
                asked.push(g);
                let layouts = &groups[g].0;
                let mine: Vec<RunRecord> = runs
                    .iter()
                    .filter(|r| {
                        layouts
                            .iter()
                            .any(|l| r.train.starts_with(&format!("{l}/")))
                    })
                    .cloned()
                    .collect();
                Ok::<_, indoor_core::analysis::AnalysisError>(std::borrow::Cow::Owned(mine))
            },
        )
        .unwrap();
        assert_eq!(
            by_group.len(),
            1,
            "a sweep without hyper-parameter sets: one analysis"
        );
        let by_group = by_group.remove(0);
        assert_eq!(asked, [0, 1], "each group's runs are asked for once");
        assert_eq!(
            serde_json::to_value(&by_group).unwrap(),
            serde_json::to_value(whole).unwrap(),
            "{fidelity}"
        );
        assert!(by_group.cells.iter().any(|c| c.regret.is_some()));
    }
}
