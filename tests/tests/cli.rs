//! End-to-end tests of the `indoor` command line: each test runs the real binary in a child
//! process.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

struct Run {
    code: i32,
    stdout: String,
    stderr: String,
}

fn indoor(args: &[&str]) -> Run {
    let out = Command::new(indoor_tests::indoor())
        .args(args)
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("the indoor binary runs");
    Run {
        code: out.status.code().expect("exited, not killed"),
        stdout: String::from_utf8(out.stdout).unwrap(),
        stderr: String::from_utf8(out.stderr).unwrap(),
    }
}

fn ok(args: &[&str]) -> String {
    let r = indoor(args);
    assert_eq!(r.code, 0, "indoor {args:?} failed: {}", r.stderr);
    r.stdout
}

fn json(args: &[&str]) -> Value {
    serde_json::from_str(&ok(args)).expect("one JSON object")
}

/// A fresh scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    indoor_tests::scratch("cli", name)
}

use indoor_tests::repo_file;

#[test]
fn mdp_v2_json_has_the_golden_figures() {
    let v = json(&["mdp", "v2", "--json"]);
    assert_eq!(v["states"], 982);
    assert_eq!(v["terminal_win"], 25);
    assert_eq!(v["terminal_lose"], 71);
    assert_eq!(v["rows"], 2874);
    assert_eq!(v["nonzeros"], 8526);
    assert_eq!(v["game"], "pacman");
    assert_eq!(v["layout"], "v2");
    assert_eq!(v["dynamics"], "random");
    assert_eq!(v["sigma"], 0.0);
    assert!(v["noise_digest"].is_null());
    assert!(v["build_seconds"].as_f64().unwrap() >= 0.0);
    let (vd, r) = (
        v["v_star_discounted"].as_f64().unwrap(),
        v["return_star"].as_f64().unwrap(),
    );
    // Both food can be eaten: the optimal return is at most 2·10 + 500 - 2 steps.
    assert!(vd > 0.0 && vd < 518.0, "{vd}");
    assert!(r > vd && r < 518.0, "{r}");
}

#[test]
fn mdp_reads_a_layout_file_like_the_built_in() {
    let path = repo_file("configs/layouts/v3.lay");
    let from_file = json(&["mdp", path.to_str().unwrap(), "--json"]);
    let built_in = json(&["mdp", "v3", "--json"]);
    for key in [
        "states",
        "rows",
        "nonzeros",
        "v_star_discounted",
        "return_star",
    ] {
        assert_eq!(from_file[key], built_in[key], "{key}");
    }
    assert_eq!(from_file["states"], 466);
}

#[test]
fn mdp_human_output_names_the_figures() {
    let out = ok(&["mdp", "b3"]);
    for word in [
        "breakout",
        "deterministic",
        "states",
        "123",
        "build time",
        "V*",
        "R*",
    ] {
        assert!(out.contains(word), "{word} missing in\n{out}");
    }
}

#[test]
fn noisy_mdp_is_the_same_in_two_processes() {
    let args = ["mdp", "v3", "--sigma", "0.5", "--seed", "7", "--json"];
    let a = json(&args);
    let b = json(&args);
    let digest = a["noise_digest"].as_str().expect("a digest with noise");
    assert_eq!(digest.len(), 16);
    for key in ["noise_digest", "v_star_discounted", "return_star", "states"] {
        assert_eq!(a[key], b[key], "{key}");
    }
    assert_eq!(a["sigma"], 0.5);
    assert_eq!(a["seed"], 7);
    let other = json(&["mdp", "v3", "--sigma", "0.5", "--seed", "8", "--json"]);
    assert_ne!(other["noise_digest"], a["noise_digest"]);
    let clean = json(&["mdp", "v3", "--json"]);
    assert_ne!(clean["v_star_discounted"], a["v_star_discounted"]);
}

/// Transition lines as (state, action) -> probabilities, checking the header.
fn read_transitions(path: &Path) -> (usize, BTreeMap<(usize, String), Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("state,action,next_state,probability,reward")
    );
    let mut rows: BTreeMap<(usize, String), Vec<f64>> = BTreeMap::new();
    let mut n = 0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 5, "{line}");
        let p: f64 = f[3].parse().unwrap();
        let _reward: f64 = f[4].parse().unwrap();
        let _next: usize = f[2].parse().unwrap();
        rows.entry((f[0].parse().unwrap(), f[1].to_string()))
            .or_default()
            .push(p);
        n += 1;
    }
    (n, rows)
}

#[test]
fn export_v3_writes_the_three_files() {
    let dir = scratch("export-v3");
    let out = dir.join("v3-export");
    ok(&["export", "v3", "--out", out.to_str().unwrap()]);
    let states = std::fs::read_to_string(out.join("states.csv")).unwrap();
    let lines: Vec<&str> = states.lines().collect();
    assert_eq!(lines[0], "state,kind,items,contents");
    assert_eq!(lines.len(), 466 + 1);
    let kinds = |k: &str| {
        lines[1..]
            .iter()
            .filter(|l| l.split(',').nth(1) == Some(k))
            .count()
    };
    assert_eq!((kinds("live"), kinds("win"), kinds("lose")), (400, 17, 49));
    assert!(lines[1].starts_with("0,live,2,\"pacman=2,1 ghost=5,4 food="));

    let (n, rows) = read_transitions(&out.join("transitions.csv"));
    assert_eq!(n, 1600);
    assert_eq!(rows.len(), 816);
    for ((s, a), ps) in &rows {
        let total: f64 = ps.iter().sum();
        assert!((total - 1.0).abs() < 1e-12, "({s}, {a}) sums to {total}");
        assert!(["North", "South", "East", "West"].contains(&a.as_str()));
    }

    let meta: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["format_version"], 1);
    assert_eq!(meta["game"], "pacman");
    assert_eq!(meta["layout"], "v3");
    assert_eq!(meta["states"], 466);
    assert_eq!(meta["rows"], 816);
    assert_eq!(meta["transitions"], 1600);
    assert_eq!(meta["actions"][3], "West");
    assert!(meta["noise"].is_null());
}

#[test]
fn noisy_export_is_the_dense_distribution() {
    let dir = scratch("export-v3-noisy");
    ok(&[
        "export",
        "v3",
        "--sigma",
        "0.5",
        "--seed",
        "7",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let (n, rows) = read_transitions(&dir.join("transitions.csv"));
    assert_eq!(n, 816 * 466);
    assert_eq!(rows.len(), 816);
    for ((s, a), ps) in &rows {
        assert_eq!(ps.len(), 466);
        assert!(ps.iter().all(|&p| p > 0.0));
        let total: f64 = ps.iter().sum();
        assert!((total - 1.0).abs() < 1e-12, "({s}, {a}) sums to {total}");
    }
    let meta: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("meta.json")).unwrap()).unwrap();
    let digest =
        json(&["mdp", "v3", "--sigma", "0.5", "--seed", "7", "--json"])["noise_digest"].clone();
    assert_eq!(meta["noise"]["digest"], digest);
    assert_eq!(meta["sigma"], 0.5);
}

#[test]
fn layouts_lists_the_built_ins() {
    let out = ok(&["layouts"]);
    for name in ["v2", "v3", "v4", "p1", "p2", "b1", "b2", "b3"] {
        assert!(
            out.lines()
                .any(|l| l.split_whitespace().next() == Some(name)),
            "{name} missing in\n{out}"
        );
    }
    assert!(out.contains("pacman") && out.contains("pong") && out.contains("breakout"));
    assert!(out.contains("11x7"));
}

#[test]
fn bench_model_runs() {
    let out = ok(&["bench", "model", "--quick"]);
    for word in [
        "v2/teleporting:0.5",
        "b3/deterministic",
        "M values/s",
        "hashed ms",
        "σ=0.5 blocks",
        "σ=0.5 hashed",
    ] {
        assert!(out.contains(word), "{word} missing in\n{out}");
    }
}

#[test]
fn bench_train_json_has_one_row_per_agent_layout_and_sigma() {
    let v = json(&["bench", "train", "--seeds", "1", "--rounds", "1", "--json"]);
    let rows = v.as_array().expect("a JSON array of rows");
    let mut seen = BTreeSet::new();
    for row in rows {
        let keys: Vec<&str> = row
            .as_object()
            .expect("each row an object")
            .keys()
            .map(String::as_str)
            .collect();
        let mut expected = vec![
            "agent",
            "layout",
            "sigma",
            "ns_per_step",
            "reference_ns_per_step",
            "ratio",
            "all_cores_ns_per_step",
            "build_ms_per_seed",
            "lockstep_ns_per_step",
            "lockstep_scalar_ns_per_step",
            "lockstep_seeds",
            "lockstep_speedup",
            "load",
        ];
        expected.sort();
        let mut keys = keys;
        keys.sort();
        assert_eq!(keys, expected, "{row}");
        let figure = |k: &str| row[k].as_f64().unwrap_or_else(|| panic!("{k} in {row}"));
        for k in [
            "ns_per_step",
            "reference_ns_per_step",
            "all_cores_ns_per_step",
            "lockstep_ns_per_step",
            "lockstep_scalar_ns_per_step",
        ] {
            assert!(figure(k).is_finite() && figure(k) > 0.0, "{k} in {row}");
        }
        let ratio = figure("ns_per_step") / figure("reference_ns_per_step");
        assert!((figure("ratio") - ratio).abs() <= 1e-9 * ratio, "{row}");
        let speedup = figure("ns_per_step") / figure("lockstep_ns_per_step");
        assert!(
            (figure("lockstep_speedup") - speedup).abs() <= 1e-9 * speedup,
            "{row}"
        );
        assert!(figure("build_ms_per_seed") >= 0.0, "{row}");
        let sigma = figure("sigma");
        assert!(sigma == 0.0 || sigma == 0.5, "{row}");
        seen.insert((
            row["agent"].as_str().unwrap().to_string(),
            row["layout"].as_str().unwrap().to_string(),
            sigma.to_string(),
        ));
    }
    assert_eq!(rows.len(), 4 * 3 * 2);
    assert_eq!(seen.len(), rows.len(), "a row twice");
    for agent in indoor_core::agents::AGENT_NAMES {
        for layout in ["v2", "p2", "b2"] {
            for sigma in ["0", "0.5"] {
                let key = (agent.to_string(), layout.to_string(), sigma.to_string());
                assert!(seen.contains(&key), "no row {key:?}");
            }
        }
    }
}

#[test]
fn bench_train_rows_are_picked_by_agent_layout_and_sigma() {
    let v = json(&[
        "bench",
        "train",
        "--seeds",
        "1",
        "--rounds",
        "1",
        "--json",
        "--agent",
        "sarsa-egreedy",
        "--layout",
        "b2",
        "--sigma",
        "0.5",
    ]);
    let rows = v.as_array().expect("a JSON array of rows");
    assert_eq!(rows.len(), 1, "{v}");
    assert_eq!(rows[0]["agent"], "sarsa-egreedy");
    assert_eq!(rows[0]["layout"], "b2");
    assert_eq!(rows[0]["sigma"], 0.5);
    assert_bad(&["bench", "train", "--sigma", "0.3"], "--sigma 0.3");
}

#[test]
fn bench_sweep_engines_times_every_job_under_both_engines() {
    let quick = repo_file("configs/quick.toml");
    let v = json(&[
        "bench",
        "sweep",
        quick.to_str().unwrap(),
        "--engines",
        "--json",
        "--workers",
        "2",
        "--set",
        "seeds=5",
        "--set",
        "protocol.blocks=4",
    ]);
    let rows = v.as_array().expect("a JSON array of rows");
    let layouts: Vec<&str> = rows.iter().map(|r| r["layout"].as_str().unwrap()).collect();
    assert_eq!(layouts, ["v2", "v3", "p1", "b1", "b3", "all"], "{v}");
    let all = &rows[5];
    assert_eq!(all["jobs"], 5, "{v}");
    for r in rows {
        for key in ["sequential_seconds", "lockstep_seconds", "ratio"] {
            let x = r[key].as_f64().unwrap();
            assert!(x.is_finite() && x > 0.0, "{key} in {r}");
        }
        // Both engines ran: their random streams differ, so do their step counts.
        assert_ne!(r["sequential_steps"], r["lockstep_steps"], "{r}");
    }
    let sum = |key: &str| -> f64 { rows[..5].iter().map(|r| r[key].as_f64().unwrap()).sum() };
    assert!((sum("lockstep_seconds") - all["lockstep_seconds"].as_f64().unwrap()).abs() < 1e-9);
}

#[test]
fn bench_train_table_has_the_reference_and_ratio_columns() {
    let out = ok(&["bench", "train", "--seeds", "1", "--rounds", "1"]);
    let header = out
        .lines()
        .find(|l| l.starts_with("agent"))
        .expect("a header line");
    for word in ["ns/step", "reference", "ratio", "all cores"] {
        assert!(header.contains(word), "{word} missing in {header}");
    }
    let rows: Vec<&str> = out
        .lines()
        .filter(|l| {
            indoor_core::agents::AGENT_NAMES
                .iter()
                .any(|a| l.starts_with(a))
        })
        .collect();
    assert_eq!(rows.len(), 24, "{out}");
    // agent, layout, sigma, "x M" (steps a second), ns/step, reference, ratio, the lockstep
    // lanes' and scalar reference's ns/step and the speedup, then all cores' "x M" and
    // ns/step, the build time and the load: 16 words.
    for row in rows {
        let words: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(words.len(), 16, "{row}");
        let ratio: f64 = words[7].parse().expect("a ratio");
        let (engine, reference, lanes): (f64, f64, f64) = (
            words[5].parse().unwrap(),
            words[6].parse().unwrap(),
            words[8].parse().unwrap(),
        );
        assert!(
            (ratio - engine / reference).abs() < 0.02 + 0.01 * ratio,
            "{row}"
        );
        let speedup: f64 = words[10].parse().expect("a speedup");
        assert!(
            (speedup - engine / lanes).abs() < 0.02 + 0.01 * speedup,
            "{row}"
        );
    }
}

/// A bad input: exit status 2, one line on stderr naming the problem, no panic.
fn assert_bad(args: &[&str], keyword: &str) {
    let r = indoor(args);
    assert_eq!(r.code, 2, "indoor {args:?}: {}", r.stderr);
    let lines: Vec<&str> = r.stderr.lines().collect();
    assert_eq!(
        lines.len(),
        1,
        "indoor {args:?}: not one line:\n{}",
        r.stderr
    );
    assert!(lines[0].starts_with("error: "), "{}", lines[0]);
    assert!(
        lines[0].contains(keyword),
        "indoor {args:?}: {:?} lacks {keyword:?}",
        lines[0]
    );
    assert!(!r.stderr.contains("panicked") && !r.stderr.contains("backtrace"));
    assert!(r.stdout.is_empty(), "{}", r.stdout);
}

#[test]
fn bad_input_is_one_line_and_exit_status_2() {
    let dir = scratch("bad-input");
    let ragged = dir.join("ragged.lay");
    std::fs::write(&ragged, "%%%%%\n%P .%\n%%%%\n").unwrap();
    let ragged = ragged.to_str().unwrap();
    let no_ghost = dir.join("no-ghost.lay");
    std::fs::write(&no_ghost, "%%%%%\n%P .%\n%%%%%\n").unwrap();
    let no_ghost = no_ghost.to_str().unwrap();
    let missing = dir.join("missing.lay");
    let missing = missing.to_str().unwrap();
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    for command in [&["mdp"][..], &["export", "--out", out][..]] {
        let with = |rest: &[&'static str]| -> Vec<String> {
            command
                .iter()
                .map(|s| s.to_string())
                .chain(rest.iter().map(|s| s.to_string()))
                .collect()
        };
        let cases: Vec<(Vec<String>, &str)> = vec![
            (with(&["v9"]), "unknown layout \"v9\""),
            (with(&["v2", "--dynamics", "ghostly"]), "unknown dynamics"),
            (with(&["v2", "--dynamics", "directional:1.5"]), "[0, 1]"),
            (with(&["v2", "--dynamics", "teleporting:-0.2"]), "[0, 1]"),
            (with(&["p1", "--dynamics", "directional"]), "[0, 1]"),
            (with(&["v2", "--sigma", "-0.5"]), "--sigma"),
            (with(&["v2", "--sigma=-1", "--seed", "3"]), "--sigma"),
            (
                with(&["p1", "--dynamics", "teleporting:0.5"]),
                "does not fit pong",
            ),
            (
                with(&["v3", "--dynamics", "following:0.3"]),
                "does not fit pacman",
            ),
            (
                with(&["b1", "--dynamics", "random"]),
                "does not fit breakout",
            ),
        ];
        for (args, keyword) in cases {
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            assert_bad(&args, keyword);
        }
        let file_cases = [
            (missing, format!("cannot read layout file {missing}")),
            (ragged, format!("{ragged}:3:5: malformed layout")),
            (
                no_ghost,
                format!("{no_ghost}:1:1: malformed layout: no ghost"),
            ),
        ];
        for (file, keyword) in &file_cases {
            let mut args = command.to_vec();
            args.push(file);
            assert_bad(&args, keyword);
        }
    }
}

/// Issue 20: a 100 KB `--fidelity` value was echoed whole in its error; a layout whose
/// border is of spaces was reported as "0 x 6"; `--max-attempts 0` was taken (as 1).
#[test]
fn a_huge_value_is_cut_in_its_error_and_blank_borders_and_zero_attempts_are_named() {
    let huge = "x".repeat(100_000);
    for value in [huge.clone(), format!("exact,{huge}"), format!(",{huge}")] {
        let r = indoor(&["mdp", "v2", "--fidelity", &value]);
        assert_eq!(r.code, 2, "{}", &r.stderr[..r.stderr.len().min(300)]);
        assert!(r.stderr.len() < 600, "{} bytes of error", r.stderr.len());
        assert!(r.stderr.contains("(100"), "says how long: {}", r.stderr);
    }
    let dir = scratch("blank-border");
    let spaces = dir.join("spaces.lay");
    std::fs::write(&spaces, "      \n %P.G \n      \n").unwrap();
    let spaces = spaces.to_str().unwrap();
    assert_bad(
        &["mdp", spaces],
        &format!("{spaces}:1:1: malformed layout: row 1 is blank"),
    );
    assert_bad(
        &["run", "--max-attempts", "0", "--no-report"],
        "--max-attempts 0: a job needs at least 1 attempt",
    );
}

#[test]
fn a_too_large_noisy_export_is_refused() {
    let dir = scratch("too-large");
    let out = dir.join("out");
    assert_bad(
        &[
            "export",
            "v3",
            "--sigma",
            "0.5",
            "--max-entries",
            "1000",
            "--out",
            out.to_str().unwrap(),
        ],
        "--max-entries 1000",
    );
    assert!(!out.exists(), "nothing is written when refusing");
}

#[test]
fn an_unwritable_output_directory_is_an_error() {
    let dir = scratch("unwritable");
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let out = file.join("sub");
    assert_bad(
        &["export", "v3", "--out", out.to_str().unwrap()],
        "cannot create output directory",
    );
}

#[test]
fn ci_runs_the_test_command_of_the_readme() {
    let readme = std::fs::read_to_string(repo_file("README.md")).unwrap();
    let ci = std::fs::read_to_string(repo_file(".ci/run")).unwrap();
    let command = "cargo test --workspace --release";
    // The README opens with the main command and then the test command, in one code block.
    let first_block: Vec<&str> = readme
        .split("```")
        .nth(1)
        .expect("a code block")
        .lines()
        .filter(|l| !l.trim().is_empty())
        .collect();
    assert_eq!(
        first_block,
        [
            "cargo build --release && target/release/indoor run",
            command
        ]
    );
    let ci_commands: Vec<&str> = ci.lines().filter(|l| l.starts_with("cargo ")).collect();
    assert_eq!(
        ci_commands,
        [
            "cargo fmt --all --check",
            "cargo clippy --release --workspace --all-targets -- -D warnings",
            command,
            // The DQN network against candle's, behind a feature the workspace leaves out.
            "cargo test --release -p indoor-dqn --features candle --test candle_reference",
        ]
    );
    assert!(ci.contains("set -euo pipefail"));
}

const TRAIN_TWO_TARGETS: &[&str] = &[
    "train",
    "v3",
    "--agent",
    "sarsa-egreedy",
    "--seeds",
    "4",
    "--episodes",
    "200",
    "--test-on",
    "random/0.5",
    "--test-on",
    "v3/teleporting:0.5/0",
    "--json",
];

#[test]
fn train_prints_curves_per_target() {
    let v = json(TRAIN_TWO_TARGETS);
    let targets = v["targets"].as_array().unwrap();
    assert_eq!(targets.len(), 2);
    assert_eq!(targets[0]["target"], "v3/random/0.5");
    assert_eq!(targets[1]["target"], "v3/teleporting:0.5/0");
    for t in targets {
        assert_eq!(t["curve_mean"].as_array().unwrap().len(), 20);
        assert_eq!(t["curve_sem"].as_array().unwrap().len(), 20);
        assert_eq!(t["per_seed_final"].as_array().unwrap().len(), 4);
        let finals: Vec<f64> = t["per_seed_final"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let mean = finals.iter().sum::<f64>() / 4.0;
        assert!((t["final_mean"].as_f64().unwrap() - mean).abs() < 1e-9);
        assert!(t["final_sem"].as_f64().unwrap() >= 0.0);
    }
    // The same command prints the same numbers.
    let again = json(TRAIN_TWO_TARGETS);
    assert_eq!(v["targets"], again["targets"]);
}

#[test]
fn train_refuses_bad_input() {
    assert_bad(
        &["train", "v3", "--agent", "qlearning-softmax"],
        "unknown agent",
    );
    assert_bad(
        &["train", "v3", "--agent", "sarsa-egreedy", "--seeds", "0"],
        "--seeds",
    );
    assert_bad(
        &["train", "v3", "--agent", "sarsa-egreedy", "--episodes", "0"],
        "at least 1",
    );
    assert_bad(
        &[
            "train",
            "v3",
            "--agent",
            "sarsa-egreedy",
            "--episodes",
            "95",
        ],
        "does not divide",
    );
    assert_bad(
        &[
            "train",
            "v3",
            "--agent",
            "sarsa-egreedy",
            "--test-on",
            "v2/random/0.5",
        ],
        "layout",
    );
    assert_bad(
        &[
            "train",
            "v3",
            "--agent",
            "sarsa-egreedy",
            "--test-on",
            "following:0.3/0",
        ],
        "does not fit",
    );
}

#[test]
fn train_takes_dqn_hyper_parameters_and_names_a_bad_one() {
    const DQN: &[&str] = &[
        "train",
        "v2",
        "--agent",
        "dqn-egreedy",
        "--seeds",
        "2",
        "--episodes",
        "4",
        "--block-size",
        "2",
        "--test-episodes",
        "1",
        "--max-steps",
        "30",
    ];
    let with = |extra: &[&'static str]| [DQN, extra].concat();
    let v = json(&with(&[
        "--dqn",
        "learning_starts=16",
        "--dqn",
        "batch_size=8",
        "--dqn",
        "authors_rewards=true",
        "--json",
    ]));
    assert_eq!(v["agent"], "dqn-egreedy");
    // The given values, and SPEC 7's for the others.
    assert_eq!(v["dqn"]["learning_starts"], 16);
    assert_eq!(v["dqn"]["batch_size"], 8);
    assert_eq!(v["dqn"]["authors_rewards"], true);
    assert_eq!(v["dqn"]["replay_capacity"], 100_000);
    assert_eq!(
        v["targets"][0]["per_seed_final"].as_array().unwrap().len(),
        2
    );
    assert_bad(
        &with(&["--dqn", "learning_start=16"]),
        "--dqn \"learning_start=16\": unknown field `learning_start`",
    );
    assert_bad(&with(&["--dqn", "batch_size=-1"]), "batch_size=-1");
    assert_bad(&with(&["--dqn", "gamma=2"]), "gamma must be in [0, 1]");
    assert_bad(
        &[
            "train",
            "v3",
            "--agent",
            "sarsa-egreedy",
            "--dqn",
            "learning_starts=5",
        ],
        "DQN hyper-parameters are for --agent dqn-egreedy, not sarsa-egreedy",
    );
}

#[test]
fn sweep_file_errors_name_the_key_and_line() {
    let dir = scratch("sweep-file");
    let file = dir.join("bad.toml");
    std::fs::write(
        &file,
        "store = \"x.sqlite\"\nseeds = 2\nagents = [\"sarsa-egreedy\"]\ncolour = 3\n",
    )
    .unwrap();
    let f = file.to_str().unwrap();
    assert_bad(&["plan", f, "--no-estimate"], "line 4");
    std::fs::write(&file, "store = \"x.sqlite\"\nseeds = 0\nagents = [\"sarsa-egreedy\"]\n[[noise]]\nlayouts = [\"v3\"]\nsigmas = [0.5]\n").unwrap();
    assert_bad(&["plan", f, "--no-estimate"], "`seeds` (line 2)");
    std::fs::write(&file, "store = \"x.sqlite\"\nseeds = 2\nagents = [\"sarsa-egreedy\"]\n[[noise]]\nlayouts = [\"v9\"]\nsigmas = [0.5]\n").unwrap();
    assert_bad(&["plan", f, "--no-estimate"], "unknown layout \"v9\"");
    assert_bad(
        &[
            "plan",
            repo_file("configs/quick.toml").to_str().unwrap(),
            "--no-estimate",
            "--set",
            "protocol.blocks=-3",
        ],
        "--set",
    );
}

#[test]
fn plan_counts_the_quick_sweep_and_estimates_its_time() {
    let out = ok(&["plan", repo_file("configs/quick.toml").to_str().unwrap()]);
    // 5 noise targets over v2, v3, p1, b1, b3 plus 2 semantic: 9 comparisons x 2 agents.
    assert!(out.contains("comparisons 9 (noise 7, semantic 2"), "{out}");
    assert!(out.contains("jobs       30 (up to 5 seeds each)"), "{out}");
    let estimate = out
        .lines()
        .find(|l| l.starts_with("estimate"))
        .expect("an estimate line");
    let seconds: f64 = estimate.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!(seconds > 0.0, "{estimate}");
}

#[test]
fn bad_shards_and_slurm_input_are_one_line_and_exit_status_2() {
    let dir = scratch("shards");
    let quick = repo_file("configs/quick.toml");
    let quick = quick.to_str().unwrap();
    let store = dir.join("q.sqlite");
    let set_store = format!("store={}", store.display());
    for (shard, keyword) in [
        ("3/3", "shard \"3/3\": the index must be below the count"),
        ("0/0", "shard \"0/0\": the count N must be at least 1"),
        ("1/0", "shard \"1/0\": the count N must be at least 1"),
        ("one/2", "shard \"one/2\""),
    ] {
        assert_bad(
            &["run", quick, "--set", &set_store, "--shard", shard],
            keyword,
        );
    }
    assert_bad(
        &["plan", quick, "--shards", "0", "--no-estimate"],
        "--shards 0",
    );
    assert!(
        std::fs::read_dir(&dir).unwrap().next().is_none(),
        "nothing written"
    );

    // A shard store of this sweep, then given to another sweep and to another shard.
    let tiny = [
        "--set",
        "seeds=2",
        "--set",
        "seeds_per_job=1",
        "--set",
        "protocol.blocks=2",
    ];
    let mut first = vec![
        "run",
        quick,
        "--set",
        &set_store,
        "--shard",
        "0/2",
        "--workers",
        "1",
    ];
    first.extend(tiny);
    ok(&first);
    let shard_store = dir.join("q.shard-0-of-2.sqlite");
    let before = std::fs::read(&shard_store).unwrap();
    let shard_store = shard_store.to_str().unwrap();
    let mut other = vec![
        "run",
        quick,
        "--set",
        &set_store,
        "--shard",
        "0/2",
        "--workers",
        "1",
        "--set",
        "seeds=3",
    ];
    other.extend(tiny[2..].iter());
    // Exit 3, as a whole store of another configuration (issue 20).
    let r = indoor(&other);
    assert_eq!(r.code, 3, "indoor {other:?}: {}", r.stderr);
    assert!(
        r.stderr
            .contains("a shard store of another sweep (keys that differ, the store's value → this sweep's: seeds: "),
        "{}",
        r.stderr
    );
    let mut wrong = vec![
        "run",
        quick,
        "--set",
        &set_store,
        "--shard",
        "1/2",
        "--shard-store",
        shard_store,
        "--workers",
        "1",
    ];
    wrong.extend(tiny);
    assert_bad(
        &wrong,
        "it holds shard 0/2 of a sweep, but this run is shard 1/2",
    );
    assert_eq!(
        std::fs::read(shard_store).unwrap(),
        before,
        "left untouched"
    );

    // Submitting without Slurm: no sbatch on PATH, or one whose controller does not answer.
    let submit = |path: &str| {
        Command::new(indoor_tests::indoor())
            .args([
                "slurm", "submit", quick, "--set", &set_store, "--shards", "2",
            ])
            .env("PATH", path)
            .env_remove("RUST_BACKTRACE")
            .output()
            .unwrap()
    };
    let empty = dir.join("empty-bin");
    std::fs::create_dir_all(&empty).unwrap();
    let o = submit(empty.to_str().unwrap());
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("error: sbatch not found on PATH"), "{err}");
    let fake = dir.join("fake-bin");
    std::fs::create_dir_all(&fake).unwrap();
    for tool in ["sbatch", "scontrol"] {
        let p = fake.join(tool);
        std::fs::write(
            &p,
            "#!/bin/sh\necho 'slurm_load_ctl_conf error: Unable to contact slurm controller' >&2\nexit 1\n",
        )
        .unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    let o = submit(&format!("{}:/usr/bin:/bin", fake.display()));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("`scontrol ping` failed")
            && err.contains("Unable to contact slurm controller"),
        "{err}"
    );
    assert!(!dir.join("q.slurm").exists(), "no run folder written");

    // --dry-run needs no Slurm: it writes the scripts and submits nothing.
    let o = Command::new(indoor_tests::indoor())
        .args([
            "slurm",
            "submit",
            quick,
            "--set",
            &set_store,
            "--shards",
            "2",
            "--dry-run",
        ])
        .args([
            "--partition",
            "long",
            "--time",
            "1:00:00",
            "--cpus-per-task",
            "4",
        ])
        .env("PATH", empty.to_str().unwrap())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let script = std::fs::read_to_string(dir.join("q.slurm/array.sbatch")).unwrap();
    for line in [
        "#SBATCH --array=0-1",
        "#SBATCH --requeue",
        // Values that come from the user are quoted as sbatch reads them back.
        "#SBATCH --partition=\"long\"",
        "#SBATCH --time=\"1:00:00\"",
        "#SBATCH --cpus-per-task=4",
        "--shard \"$((SLURM_ARRAY_TASK_ID))/2\"",
    ] {
        assert!(script.contains(line), "{line} not in\n{script}");
    }
}

#[test]
fn plan_shows_each_shard_and_the_imbalance() {
    let out = ok(&[
        "plan",
        repo_file("configs/quick.toml").to_str().unwrap(),
        "--shards",
        "3",
        "--no-estimate",
    ]);
    let shards: Vec<&str> = out
        .lines()
        .filter(|l| l.trim_start().starts_with("shard "))
        .collect();
    assert_eq!(shards.len(), 3, "{out}");
    // 5 layouts x 6 seed blocks of the quick sweep: 10 jobs a shard, round-robin.
    for (i, l) in shards.iter().enumerate() {
        assert!(l.contains(&format!("shard {i}/3: 10 jobs")), "{l}");
    }
    assert!(
        out.contains("imbalance: the largest shard is 0% above the mean"),
        "{out}"
    );
}

/// Runs `indoor args` with its standard output a pipe whose reading end is already closed
/// (as `indoor ... | head -0` ends up): every write fails with a broken pipe.
fn with_stdout_closed(args: &[&str]) -> Run {
    let (reader, writer) = std::io::pipe().expect("a pipe");
    drop(reader);
    let out = Command::new(indoor_tests::indoor())
        .args(args)
        .env_remove("RUST_BACKTRACE")
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .expect("the indoor binary runs");
    Run {
        code: out.status.code().expect("exited, not killed"),
        stdout: String::new(),
        stderr: String::from_utf8(out.stderr).unwrap(),
    }
}

#[test]
fn every_command_survives_a_closed_output() {
    // A finished store to read from.
    let dir = scratch("closed-output");
    let store = dir.join("s.sqlite");
    let quick = repo_file("configs/quick.toml");
    let small = [
        "--set",
        &format!("store={}", store.display()),
        "--set",
        "seeds=2",
        "--set",
        "seeds_per_job=2",
        "--set",
        "protocol.blocks=3",
    ]
    .map(String::from);
    let mut run_args = vec!["run".to_string(), quick.display().to_string()];
    run_args.extend(small.iter().cloned());
    run_args.extend(["--workers", "1", "--no-report"].map(String::from));
    let args: Vec<&str> = run_args.iter().map(String::as_str).collect();
    let r = indoor(&args);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let s = store.display().to_string();
    let out = dir.join("report").display().to_string();
    let mut plan = vec!["plan", quick.to_str().unwrap(), "--no-estimate"];
    let small_refs: Vec<&str> = small.iter().map(String::as_str).collect();
    plan.extend(&small_refs);
    for args in [
        vec!["status", s.as_str()],
        vec!["digest", s.as_str()],
        vec!["report", s.as_str(), "--out", out.as_str()],
        plan,
        vec!["layouts"],
        vec!["clean", "--dry-run"],
        vec!["mdp", "v3"],
        vec!["mdp", "v3", "--json"],
        vec![
            "train",
            "v3",
            "--agent",
            "sarsa-egreedy",
            "--seeds",
            "1",
            "--episodes",
            "20",
        ],
    ] {
        let r = with_stdout_closed(&args);
        assert_eq!(r.code, 0, "indoor {args:?}: {}", r.stderr);
        assert!(
            !r.stderr.contains("panicked"),
            "indoor {args:?}: {}",
            r.stderr
        );
    }
}

/// `indoor ARGS` in a shell whose address space is capped at 2 GB (a read that does not stop
/// fails there instead of taking the machine's memory), killed after 20 s (a read that
/// blocks): (exit status, stderr); `None` for the status when it had to be killed.
fn indoor_bounded(args: &[&str]) -> (Option<i32>, String) {
    use std::time::{Duration, Instant};
    let mut child = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 2000000; exec \"$0\" \"$@\"")
        .arg(indoor_tests::indoor())
        .args(args)
        .env_remove("RUST_BACKTRACE")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("sh runs");
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status.code();
        }
        if started.elapsed() > Duration::from_secs(20) {
            child.kill().unwrap();
            child.wait().unwrap();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    (status, stderr)
}

#[test]
fn layout_reads_are_bounded_to_regular_files_of_64_kib() {
    let dir = scratch("bounded-layout");
    let fifo = dir.join("layout.fifo");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let big = dir.join("big.lay");
    // A valid first row, then more than 64 KiB: refused for its size, not its content.
    std::fs::write(&big, format!("%%%%%\n{}", " ".repeat(70 * 1024))).unwrap();
    let sweep = dir.join("sweep.toml");
    std::fs::write(
        &sweep,
        "store = \"x.sqlite\"\nseeds = 1\nagents = [\"qlearning-boltzmann\"]\n[[noise]]\nlayouts = [\"/dev/zero\"]\nsigmas = [0.5]\n",
    )
    .unwrap();
    let (fifo, big, sweep) = (
        fifo.to_str().unwrap(),
        big.to_str().unwrap(),
        sweep.to_str().unwrap(),
    );
    let cases: Vec<(Vec<&str>, &str, &str)> = vec![
        (vec!["mdp", "/dev/zero"], "/dev/zero", "not a regular file"),
        (
            vec!["mdp", "/dev/urandom"],
            "/dev/urandom",
            "not a regular file",
        ),
        (vec!["mdp", fifo], fifo, "not a regular file"),
        (vec!["mdp", big], big, "64 KiB"),
        (
            vec!["train", fifo, "--agent", "qlearning-boltzmann"],
            fifo,
            "not a regular file",
        ),
        (
            vec!["plan", sweep, "--no-estimate"],
            "/dev/zero",
            "not a regular file",
        ),
    ];
    for (args, file, why) in cases {
        let (status, stderr) = indoor_bounded(&args);
        assert_eq!(status, Some(2), "indoor {args:?}: {stderr}");
        let line = stderr.trim_end();
        assert!(
            !line.contains('\n'),
            "indoor {args:?}: not one line: {stderr}"
        );
        assert!(
            line.starts_with("error: ") && line.contains(file) && line.contains(why),
            "indoor {args:?}: {line:?} should name {file} and say {why:?}"
        );
    }
}

/// Issue 23: a bad hyper-parameter set is refused by `plan` and `run` with exit status 2,
/// naming the key and its line, and `run` writes no store.
#[test]
fn a_bad_hyper_parameter_set_is_refused_before_anything_is_written() {
    let dir = scratch("bad-hyper-set");
    let store = dir.join("never.sqlite");
    let cases = [
        (
            "[[hyper_set]]\nname = \"hot\"\ntemperature = 0\n",
            "key `hyper_set[0].temperature` (line 12): must be a positive number, got 0",
        ),
        (
            "[[hyper_set]]\nname = \"a\"\n[[hyper_set]]\nname = \"a\"\n",
            "key `hyper_set[1].name` (line 13): \"a\" names two hyper-parameter sets",
        ),
        (
            "[hyper_grid]\nalpha = []\n",
            "key `hyper_grid.alpha` (line 11): the list is empty",
        ),
        ("[hyper_grid]\nalfa = [0.1]\n", "unknown field `alfa`"),
    ];
    for (i, (extra, keyword)) in cases.iter().enumerate() {
        let file = dir.join(format!("sweep{i}.toml"));
        std::fs::write(
            &file,
            format!(
                "store = {:?}\nseeds = 2\nagents = [\"qlearning-boltzmann\"]\n[protocol]\nblocks = 2\n[[noise]]\nlayouts = [\"v2\"]\ndynamics = [\"random\"]\nsigmas = [0.5]\n{extra}",
                store.to_str().unwrap()
            ),
        )
        .unwrap();
        let file = file.to_str().unwrap();
        assert_bad(&["plan", file], keyword);
        assert_bad(&["run", file, "--workers", "1", "--no-report"], keyword);
        assert!(!store.exists(), "{extra}: a store was written");
    }
}
