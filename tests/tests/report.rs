//! End-to-end test of the report: a small real sweep (configs/quick.toml, shrunk with
//! overrides) is run in-process, analysed, and written; the files are checked, and
//! index.html is opened in headless Chromium (screenshot + DOM). Without a `chromium` on
//! PATH the browser part is skipped with a notice, unless CI is set: then it fails.
//!
//! The report of the main test stays in
//! `$CARGO_TARGET_TMPDIR/report/quick-partial/` (index.html, screenshot.png) for a look.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use indoor_core::analysis::{Analysis, RunRecord, analyse};
use indoor_core::fidelity::Fidelity;
use indoor_core::plan::{Sweep, parse_sweep};
use rayon::prelude::*;

use indoor_report::{ReportInfo, write_report};

fn sweep(overrides: &[&str]) -> Sweep {
    let file = indoor_tests::quick();
    let text = std::fs::read_to_string(&file).expect("configs/quick.toml");
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    parse_sweep(
        "quick.toml",
        &text,
        &overrides,
        &indoor_core::layout::builtin_layout,
    )
    .expect("the sweep parses")
}

/// Runs the jobs whose index `keep` accepts, in-process; returns the records and the number
/// of jobs run.
fn run(sweep: &Sweep, keep: &dyn Fn(usize) -> bool) -> (Vec<RunRecord>, u64, u64) {
    let plan = sweep.plan();
    let jobs: Vec<_> = plan
        .jobs
        .iter()
        .enumerate()
        .filter(|(i, _)| keep(*i))
        .map(|(_, j)| j)
        .collect();
    let done = jobs.len() as u64;
    let records = jobs
        .par_iter()
        .flat_map_iter(|job| {
            let results = indoor_core::run::run_tabular_job(&job.runs, &|| false)
                .expect("the job runs")
                .expect("not stopped");
            job.runs
                .iter()
                .zip(results)
                .map(|(spec, result)| RunRecord::from_run(spec, &result))
                .collect::<Vec<_>>()
        })
        .collect();
    (records, done, plan.jobs.len() as u64)
}

fn info(sweep: &Sweep, done: u64, total: u64) -> ReportInfo {
    ReportInfo {
        sweep_id: format!("quick <{}>", sweep.fingerprint()),
        store: "runs/quick.sqlite (in-process test: no store)".into(),
        jobs_done: done,
        jobs_total: total,
        generated_at: "2025-01-01 00:00:00 UTC (test)".into(),
        provenance: "config configs/quick.toml (in-process test); escaping check: \
                     <script>alert(\"x\")</script> & 'quotes'"
            .into(),
    }
}

fn out_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("report")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// A minimal RFC 4180 reader for the checks (quoted fields, doubled quotes).
fn parse_csv(text: &str) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    let mut row = Vec::new();
    let mut field = String::new();
    let mut quoted = false;
    let mut chars = text.chars().peekable();
    while let Some(ch) = chars.next() {
        match (quoted, ch) {
            (true, '"') if chars.peek() == Some(&'"') => {
                field.push('"');
                chars.next();
            }
            (true, '"') => quoted = false,
            (true, c) => field.push(c),
            (false, '"') => quoted = true,
            (false, ',') => row.push(std::mem::take(&mut field)),
            (false, '\r') => {}
            (false, '\n') => {
                row.push(std::mem::take(&mut field));
                rows.push(std::mem::take(&mut row));
            }
            (false, c) => field.push(c),
        }
    }
    assert!(
        field.is_empty() && row.is_empty(),
        "CSV ends with a line break"
    );
    rows
}

/// The analysis file of variant set `set`, as report.json names it.
fn analysis_json(dir: &Path, set: &str) -> serde_json::Value {
    serde_json::from_str(&read(dir, &format!("analysis-{set}.json"))).expect("analysis JSON")
}

/// `html` with the payload of every `base64,` data URI left out.
fn without_base64(html: &str) -> String {
    let mut out = String::with_capacity(html.len());
    let mut rest = html;
    while let Some(at) = rest.find("base64,") {
        out.push_str(&rest[..at]);
        let payload = &rest[at + "base64,".len()..];
        let end = payload
            .find(|c: char| !(c.is_ascii_alphanumeric() || matches!(c, '+' | '/' | '=')))
            .unwrap_or(payload.len());
        rest = &payload[end..];
    }
    out.push_str(rest);
    out
}

/// Checks the files every report has, whatever its data.
fn check_files(dir: &Path, analysis: &Analysis) -> String {
    let html = read(dir, "index.html");
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(html.trim_end().ends_with("</html>"));
    // The text of the page, without the embedded images (base64 may spell "NaN").
    let text = without_base64(&html);
    assert!(!text.contains("NaN"), "a NaN leaked into the page");
    assert!(!text.contains("inf<") && !text.contains(">inf"));
    assert!(
        !html.contains("<script"),
        "the page must need no script (and escape text)"
    );
    assert!(
        html.contains("&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; &amp; &#39;quotes&#39;")
    );
    // Self-contained: no external resource (the SVG namespace is not a fetch).
    let external = html.replace("xmlns=\"http://www.w3.org/2000/svg\"", "");
    assert!(!external.contains("http://") && !external.contains("https://"));
    assert!(!external.contains(" src="), "no external images or scripts");

    let summary = parse_csv(&read(dir, "summary.csv"));
    assert_eq!(summary[0].len(), 62);
    assert_eq!(summary[0].last().map(String::as_str), Some("fidelity"));
    assert!(
        summary[1..]
            .iter()
            .all(|r| r.last().map(String::as_str) == Some("exact"))
    );
    assert_eq!(summary.len(), analysis.cells.len() + 1);
    assert!(summary.iter().all(|r| r.len() == summary[0].len()));
    assert!(summary.iter().flatten().all(|f| f != "NaN" && f != "inf"));
    let curves = parse_csv(&read(dir, "curves.csv"));
    let points: usize = analysis
        .cells
        .iter()
        .map(|c| c.l_curve.len() + c.g_curve.len())
        .sum();
    assert_eq!(curves.len(), points + 1);
    assert_eq!(
        curves[0],
        [
            "comparison",
            "agent",
            "role",
            "target",
            "block",
            "episode",
            "mean",
            "sem",
            "n",
            "fidelity"
        ]
    );
    let exploration = parse_csv(&read(dir, "exploration.csv"));
    let with = analysis
        .cells
        .iter()
        .filter(|c| c.exploration.is_some())
        .count();
    assert_eq!(exploration.len(), 2 * with + 1);

    let json: serde_json::Value = serde_json::from_str(&read(dir, "report.json")).expect("JSON");
    assert_eq!(json["schema"], 3);
    assert_eq!(
        read(dir, "claims.csv").lines().count(),
        1,
        "no claims: header only"
    );
    // report.json names one analysis file per variant set, and that file holds the whole
    // analysis: every cell, every seed's final score, every grid.
    assert_eq!(
        json["analyses"],
        serde_json::json!([{"fidelity": "exact", "file": "analysis-exact.json", "page": "index.html"}])
    );
    let stored = analysis_json(dir, "exact");
    assert_eq!(stored["fidelity"], "exact");
    let cells = stored["cells"].as_array().expect("cells");
    assert_eq!(cells.len(), analysis.cells.len());
    for (json, cell) in cells.iter().zip(&analysis.cells) {
        assert_eq!(json["comparison"], cell.comparison.as_str());
        assert_eq!(json["agent"], cell.agent.as_str());
        // The rank statistics are in the JSON too.
        assert_eq!(
            json["rank_verdict"],
            format!("{:?}", cell.rank_verdict).as_str()
        );
        assert_eq!(json["verdicts_differ"], cell.verdicts_differ);
        assert_eq!(
            json["improvement"]["estimate"].as_f64(),
            cell.improvement.map(|b| b.estimate).filter(|x| !x.is_nan())
        );
        // Final scores are f32 values, written as the shortest f32 decimal: they read back
        // exactly as f32.
        for (key, finals) in [("l_final", &cell.l_final), ("g_final", &cell.g_final)] {
            let back: Vec<f32> = json[key]
                .as_array()
                .expect("finals")
                .iter()
                .map(|x| x.as_f64().expect("a number") as f32)
                .collect();
            let want: Vec<f32> = finals.iter().map(|&x| x as f32).collect();
            assert_eq!(back, want, "{key} of {}", cell.comparison);
        }
        match (&json["exploration"], &cell.exploration) {
            (serde_json::Value::Null, None) => {}
            (e, Some(x)) => {
                let codes = e["grid"]["codes"].as_str().expect("codes");
                assert_eq!(codes, x.grid.codes());
                assert_eq!(codes.len(), x.grid.n_states * x.grid.n_actions);
                // Every met pair, at its place; nothing else.
                for &(s, a, code) in &x.grid.cells {
                    let at = s as usize * x.grid.n_actions + a as usize;
                    assert_eq!(codes.as_bytes()[at], b'0' + code);
                }
                let met = codes.bytes().filter(|&c| c != b'0').count();
                assert_eq!(met, x.grid.cells.len());
            }
            (e, None) => panic!("an exploration in the JSON where the analysis has none: {e}"),
        }
    }
    assert!(json["info"]["jobs_total"].is_u64());
    html
}

#[test]
fn report_of_a_partial_quick_sweep_reads_in_a_browser() {
    // 6 seeds in jobs of 3; the second job of the last layout is left out, so its cells
    // have 3 seeds and the others 6.
    let sweep = sweep(&["seeds=6", "seeds_per_job=3", "protocol.blocks=8"]);
    let n_jobs = sweep.plan().jobs.len();
    let (records, done, total) = run(&sweep, &|i| i != n_jobs - 1);
    let analysis =
        analyse(&sweep, Fidelity::EXACT, &records, Default::default()).expect("analysis");
    let dir = out_dir("quick-partial");
    let index = write_report(
        &sweep,
        std::slice::from_ref(&analysis),
        &[],
        &info(&sweep, done, total),
        &dir,
    )
    .expect("report");
    assert_eq!(index, dir.join("index.html"));
    let html = check_files(&dir, &analysis);
    assert!(html.contains("Partial sweep:"), "a partial sweep says so");
    assert!(html.contains(&format!("{} of {} jobs", done, total)));
    // One curve panel per (group, agent); one grid per cell with paired seeds.
    let svgs = html.matches("<svg").count();
    let grids = analysis
        .cells
        .iter()
        .filter(|c| c.exploration.is_some())
        .count();
    assert!(svgs >= grids + 2, "{svgs} figures");
    // Each grid's cells are one image inside its figure.
    assert_eq!(html.matches("href=\"data:image/png;base64,").count(), grids);
    assert!(html.contains(r#"class="v v-"#));
    // Every cell has a row in the overview, reachable by its anchor.
    for i in 0..analysis.cells.len() {
        assert!(html.contains(&format!("id=\"cell-{i}\"")));
    }
    // The verdicts in the CSV are those of the analysis.
    let summary = parse_csv(&read(&dir, "summary.csv"));
    let col = summary[0]
        .iter()
        .position(|h| h == "verdict")
        .expect("verdict");
    for (row, cell) in summary[1..].iter().zip(&analysis.cells) {
        assert_eq!(row[col], format!("{:?}", cell.verdict));
    }
    // So are the rank statistics, and each cell has a row in their table; a cell whose rank
    // verdict differs carries the mark, in the overview and there.
    let column = |name: &str| summary[0].iter().position(|h| h == name).expect(name);
    let (rank, differs, improvement, g_wins) = (
        column("rank_verdict"),
        column("verdicts_differ"),
        column("p_improvement"),
        column("g_win_share"),
    );
    for (i, (row, cell)) in summary[1..].iter().zip(&analysis.cells).enumerate() {
        assert_eq!(row[rank], format!("{:?}", cell.rank_verdict));
        assert_eq!(row[differs], cell.verdicts_differ.to_string());
        let p_improvement = cell.improvement.map(|b| b.estimate);
        assert_eq!(
            row[improvement].parse::<f64>().ok(),
            p_improvement.filter(|x| !x.is_nan())
        );
        assert_eq!(
            row[g_wins].parse::<f64>().ok(),
            Some(cell.g_win_share).filter(|x| !x.is_nan())
        );
        assert!(html.contains(&format!("id=\"rank-{i}\"")));
        let flagged = html.contains(&format!("href=\"#rank-{i}\""));
        assert_eq!(flagged, !cell.trivial && cell.verdicts_differ, "cell {i}");
    }
    browser_check(&index, svgs);
}

/// The whole quick sweep as configured (20 seeds, 30 blocks): slower, for a look at a
/// realistic report. `cargo test -p indoor-coordinator --test report -- --ignored`; the
/// report is left in `$CARGO_TARGET_TMPDIR/report/quick-full/`.
#[test]
#[ignore = "a minute of runs; for looking at a realistic report"]
fn report_of_the_whole_quick_sweep() {
    let sweep = sweep(&[]);
    let (records, done, total) = run(&sweep, &|_| true);
    let analysis =
        analyse(&sweep, Fidelity::EXACT, &records, Default::default()).expect("analysis");
    let dir = out_dir("quick-full");
    let index = write_report(
        &sweep,
        std::slice::from_ref(&analysis),
        &[],
        &info(&sweep, done, total),
        &dir,
    )
    .expect("report");
    let html = check_files(&dir, &analysis);
    assert!(html.contains("Complete sweep:"));
    browser_check(&index, html.matches("<svg").count());
}

#[test]
fn one_seed_gives_na_not_zero() {
    // One comparison of a small layout, one seed: SEM, tests, CI and ρ are all undefined.
    let sweep = sweep(&[
        "seeds=1",
        "protocol.blocks=4",
        "semantic=[]",
        r#"noise=[{layouts=["b3"], sigmas=[0.5]}]"#,
    ]);
    let (records, done, total) = run(&sweep, &|_| true);
    let analysis =
        analyse(&sweep, Fidelity::EXACT, &records, Default::default()).expect("analysis");
    assert!(
        analysis
            .cells
            .iter()
            .all(|c| c.student.is_none_or(|t| t.p_value.is_nan()))
    );
    let dir = out_dir("one-seed");
    write_report(
        &sweep,
        std::slice::from_ref(&analysis),
        &[],
        &info(&sweep, done, total),
        &dir,
    )
    .expect("report");
    let html = check_files(&dir, &analysis);
    assert!(html.contains("n/a"));
    assert!(!html.contains("p<sub>Holm</sub> = 0<"));
    assert!(html.contains("Complete sweep:"));
    // In the CSV an undefined number is an empty field, in the JSON a null.
    let summary = parse_csv(&read(&dir, "summary.csv"));
    let col = summary[0]
        .iter()
        .position(|h| h == "student_p")
        .expect("student_p");
    let sem = summary[0]
        .iter()
        .position(|h| h == "l_final_sem")
        .expect("sem");
    for row in &summary[1..] {
        assert_eq!(row[col], "");
        assert_eq!(row[sem], "");
    }
    let json = analysis_json(&dir, "exact");
    assert!(json["cells"][0]["p_holm"].is_null());
    assert!(json["cells"][0]["l_curve"][0]["sem"].is_null());
}

#[test]
fn a_sweep_without_results_still_reports_and_says_so() {
    let sweep = sweep(&["seeds=2", "protocol.blocks=3"]);
    let analysis = analyse(&sweep, Fidelity::EXACT, &[], Default::default()).expect("analysis");
    let dir = out_dir("empty");
    let total = sweep.plan().jobs.len() as u64;
    write_report(
        &sweep,
        std::slice::from_ref(&analysis),
        &[],
        &info(&sweep, 0, total),
        &dir,
    )
    .expect("report");
    let html = check_files(&dir, &analysis);
    assert!(html.contains("No results yet."));
    assert!(html.contains("no results yet"), "empty panels say so");
}

#[test]
fn an_unwritable_output_directory_is_a_clear_error() {
    let sweep = sweep(&["seeds=1", "protocol.blocks=2"]);
    let analysis = analyse(&sweep, Fidelity::EXACT, &[], Default::default()).expect("analysis");
    let base = out_dir("unwritable");
    std::fs::create_dir_all(&base).unwrap();
    let file = base.join("a-file");
    std::fs::write(&file, "not a directory").unwrap();
    let target = file.join("report");
    let err = write_report(
        &sweep,
        std::slice::from_ref(&analysis),
        &[],
        &info(&sweep, 0, 1),
        &target,
    )
    .unwrap_err();
    let message = format!("{err:#}");
    assert!(
        message.contains("cannot create the report directory") && message.contains("a-file"),
        "{message}"
    );
}

/// The `chromium` to use, or None (skip) when there is none and CI is not set.
fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    for dir in std::env::split_paths(&path) {
        for name in ["chromium", "chromium-browser"] {
            let candidate = dir.join(name);
            if candidate.is_file() {
                return Some(candidate);
            }
        }
    }
    if std::env::var_os("CI").is_some() {
        panic!(
            "CI is set but no `chromium` is on PATH: install it with \
             `apt-get update && apt-get install -y chromium`"
        );
    }
    // Straight to stderr: the test harness captures eprintln! of passing tests.
    use std::io::Write;
    let _ = writeln!(
        std::io::stderr(),
        "NOTICE: skipping the browser check of the report: no `chromium` on PATH \
         (apt-get install -y chromium); set CI to make this a failure"
    );
    None
}

/// Runs headless Chromium with `args` on `url`, killing it after two minutes.
fn headless(chromium: &Path, profile: &Path, args: &[&str], url: &str) -> (String, String) {
    let mut cmd = Command::new(chromium);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--enable-logging=stderr",
        "--v=0",
    ])
    .arg(format!("--user-data-dir={}", profile.display()))
    .args(args)
    .arg(url)
    .stdin(Stdio::null())
    .stdout(Stdio::piped())
    .stderr(Stdio::piped());
    let mut child = cmd.spawn().expect("chromium starts");
    let (mut stdout, mut stderr) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let out = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut s).ok();
        s
    });
    let err = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stderr, &mut s).ok();
        s
    });
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            let (o, e) = (out.join().unwrap(), err.join().unwrap());
            assert!(status.success(), "chromium failed ({status}):\n{e}");
            return (o, e);
        }
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("chromium did not finish in 120 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn browser_check(index: &Path, svgs_written: usize) {
    let Some(chromium) = chromium() else { return };
    let dir = index.parent().unwrap();
    let url = format!("file://{}", index.canonicalize().unwrap().display());
    let profile = dir.join("chromium-profile");
    let _ = std::fs::remove_dir_all(&profile);

    // The DOM as the browser built it: every figure parsed as SVG, no NaN, no errors.
    let (dom, log) = headless(&chromium, &profile, &["--dump-dom"], &url);
    assert!(dom.contains("<body"), "chromium gave no DOM:\n{log}");
    let svgs = dom.matches("<svg").count();
    assert_eq!(svgs, svgs_written, "the browser parsed every figure");
    assert!(
        dom.matches(r#"class="curve""#).count() > 0,
        "the curves are drawn"
    );
    assert!(!without_base64(&dom).contains("NaN"));
    for bad in ["Uncaught", "ERROR:CONSOLE", "Failed to load resource"] {
        assert!(!log.contains(bad), "the page logged {bad}:\n{log}");
    }

    // A screenshot, to look at (the file tool shows it).
    let shot = dir.join("screenshot.png");
    let _ = std::fs::remove_file(&shot);
    let arg = format!("--screenshot={}", shot.display());
    let (_, log) = headless(
        &chromium,
        &profile,
        &[&arg, "--window-size=1400,3000", "--hide-scrollbars"],
        &url,
    );
    let png = std::fs::read(&shot).unwrap_or_else(|e| panic!("no screenshot ({e}):\n{log}"));
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 20_000,
        "a real screenshot"
    );
    for bad in ["Uncaught", "ERROR:CONSOLE"] {
        assert!(!log.contains(bad), "the page logged {bad}:\n{log}");
    }
    let _ = std::fs::remove_dir_all(&profile);
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "report screenshot: {}", shot.display());
}

/// The σ phase diagram, end to end through `indoor run`: a grid of four σ on one layout
/// gives one panel per agent type, one point per σ, and each point's G − L and 95 % interval
/// are the summary table's; a sweep with two σ has no phase diagram.
#[test]
fn the_sigma_phase_diagram_draws_every_sigma_with_the_summary_values() {
    let dir = out_dir("phase");
    std::fs::create_dir_all(&dir).unwrap();
    let sweep_file = |sigmas: &str| {
        format!(
            "store = \"{}/s.sqlite\"\nseeds = 6\nseeds_per_job = 6\n\
             agents = [\"qlearning-egreedy\", \"sarsa-boltzmann\"]\n\
             [protocol]\nblocks = 4\ntrain_episodes_per_block = 5\ntest_episodes = 3\n\
             [[noise]]\nlayouts = [\"b3\"]\nsigmas = {sigmas}\n",
            dir.display()
        )
    };
    let run_sweep = |name: &str, sigmas: &str| -> PathBuf {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, sweep_file(sigmas)).unwrap();
        let store = dir.join(format!("{name}.sqlite"));
        let out = indoor_tests::run(
            &indoor_tests::indoor(),
            &[
                "run".into(),
                file.display().to_string(),
                "--workers".into(),
                "1".into(),
                "--set".into(),
                format!("store={}", store.display()),
            ],
        );
        assert!(out.status.success(), "{}", indoor_tests::text(&out));
        dir.join(format!("{name}-report"))
    };
    let report = run_sweep("grid", "[0.0, 0.25, 0.5, 1.0]");
    let html = read(&report, "index.html");
    let section = &html[html.find(r#"<h2 id="phase">"#).expect("a phase diagram")..];
    let section = &section[..section[1..].find("<h2 ").map_or(section.len(), |i| i + 1)];
    let figures: Vec<&str> = section.split("<figure>").skip(1).collect();
    assert_eq!(figures.len(), 2, "one panel per agent type");
    let summary = parse_csv(&read(&report, "summary.csv"));
    let column = |name: &str| summary[0].iter().position(|c| c == name).unwrap();
    let (target, agent, gap, lower, upper) = (
        column("target"),
        column("agent"),
        column("g_minus_l"),
        column("bootstrap_lower"),
        column("bootstrap_upper"),
    );
    for (figure, name) in figures.iter().zip(["qlearning-egreedy", "sarsa-boltzmann"]) {
        assert!(figure.contains(&format!("Breakout · {name}")), "{figure}");
        // Tooltips: "b3 deterministic, σ = 0.250: G − L = -170 [-396, 54.1]".
        let tips: Vec<&str> = figure
            .split("<title>")
            .skip(1)
            .filter_map(|t| t.split("</title>").next())
            .filter(|t| t.contains("G − L ="))
            .collect();
        let sigmas: Vec<f64> = tips
            .iter()
            .map(|t| t.split("σ = ").nth(1).unwrap().split(':').next().unwrap())
            .map(|x| x.parse().unwrap())
            .collect();
        assert_eq!(sigmas, [0.0, 0.25, 0.5, 1.0], "{tips:?}");
        for (tip, sigma) in tips.iter().zip(["0", "0.25", "0.5", "1"]) {
            let row = summary
                .iter()
                .find(|r| r[agent] == name && r[target] == format!("b3/deterministic/{sigma}"))
                .unwrap_or_else(|| panic!("no summary row for {name} at σ {sigma}"));
            let numbers: Vec<f64> = tip
                .split("G − L = ")
                .nth(1)
                .unwrap()
                .split(['[', ']', ',', ' '])
                .filter_map(|x| x.parse().ok())
                .collect();
            assert_eq!(numbers.len(), 3, "{tip}");
            for (drawn, col) in numbers.iter().zip([gap, lower, upper]) {
                let value: f64 = row[col].parse().unwrap_or(f64::NAN);
                // The tooltip rounds to 3 significant digits.
                let close = (drawn - value).abs() <= 5e-3 * value.abs().max(1.0)
                    || (sigma == "0" && value.is_nan());
                assert!(
                    close,
                    "{tip}: {drawn} against {value} ({})",
                    summary[0][col]
                );
            }
        }
    }
    let two = run_sweep("two", "[0.1, 0.5]");
    assert!(!read(&two, "index.html").contains(r#"id="phase""#));
}
