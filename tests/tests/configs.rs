//! The sweep files shipped in `configs/`: each one plans (its layouts found, its keys and
//! claims valid), and `configs/robustness.toml` keeps the design its docs rely on, every set
//! one key away from the paper's setting.

use indoor_core::layout::builtin_layout;
use indoor_core::plan::{HyperKey, parse_sweep};
use indoor_tests::{indoor, repo_file, run, text};

#[test]
fn every_shipped_sweep_file_plans() {
    let mut files: Vec<_> = std::fs::read_dir(repo_file("configs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 10, "{files:?}");
    // Side by side: planning the paper's 500 seeds and the 180-set grid takes a while.
    std::thread::scope(|scope| {
        for file in &files {
            scope.spawn(move || {
                let args = vec![
                    "plan".to_string(),
                    file.display().to_string(),
                    "--no-estimate".to_string(),
                ];
                let out = run(&indoor(), &args);
                assert!(out.status.success(), "{}: {}", file.display(), text(&out));
                assert!(
                    text(&out).contains("jobs "),
                    "{}: {}",
                    file.display(),
                    text(&out)
                );
            });
        }
    });
}

#[test]
fn the_robustness_sets_are_each_one_key_away_from_the_papers() {
    let file = repo_file("configs/robustness.toml");
    let sweep = parse_sweep(
        "robustness.toml",
        &std::fs::read_to_string(file).unwrap(),
        &[],
        &builtin_layout,
    )
    .unwrap();
    let paper = &sweep.hyper_sets[0];
    assert_eq!(paper.name, "paper");
    assert_eq!(sweep.reference_hyper_set(), Some(0));
    let mut changed: Vec<(HyperKey, f64)> = Vec::new();
    for set in &sweep.hyper_sets[1..] {
        let differ: Vec<HyperKey> = HyperKey::ALL
            .into_iter()
            .filter(|&k| set.value(k) != paper.value(k))
            .collect();
        assert_eq!(differ.len(), 1, "{}: {differ:?}", set.name);
        changed.push((differ[0], set.value(differ[0])));
    }
    // Every value of the grid besides the paper's, once.
    let values = |key: HyperKey| -> Vec<f64> {
        changed
            .iter()
            .filter(|(k, _)| *k == key)
            .map(|(_, v)| *v)
            .collect()
    };
    assert_eq!(values(HyperKey::Alpha), [0.02, 0.1, 0.2, 0.5]);
    assert_eq!(values(HyperKey::Gamma), [0.99]);
    assert_eq!(values(HyperKey::Temperature), [0.5, 5.0]);
    assert_eq!(values(HyperKey::EpsilonLater), [0.01, 0.1]);
    assert_eq!(values(HyperKey::Blocks), [400.0]);
    assert!(values(HyperKey::EpsilonFirst).is_empty());
}
