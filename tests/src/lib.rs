//! What the end-to-end tests share, written once: where the binaries and the repository's
//! files are, scratch folders, running and spawning processes, signals, waiting.
//!
//! The tests run the real `indoor` and `indoor-worker` binaries. Only a package's own
//! integration tests get `CARGO_BIN_EXE_<bin>` (and only then does `cargo test` build a
//! package's binaries); these tests are a package of their own, so [`binary`] has Cargo build
//! the workspace's binaries once per test process, with the test's own profile and target
//! folder (a no-op when they are up to date), and returns their path. A test can therefore never
//! run a stale binary.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The path of a workspace binary (`indoor`, `indoor-worker`), built with the profile the tests
/// were built with.
pub fn binary(name: &str) -> PathBuf {
    static PROFILE_DIR: OnceLock<PathBuf> = OnceLock::new();
    let dir = PROFILE_DIR.get_or_init(build_binaries);
    dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX))
}

/// Runs `cargo build --workspace --bins` for the test executable's profile and target folder;
/// returns the profile's folder (`target/<profile>/`).
fn build_binaries() -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable's path");
    // target/<profile>/deps/<test>-<hash>
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("the test executable is in target/<profile>/deps")
        .to_path_buf();
    let target_dir = profile_dir.parent().expect("target/<profile>");
    let profile = match profile_dir.file_name().and_then(|n| n.to_str()) {
        Some("debug") => "dev".to_string(),
        Some(other) => other.to_string(),
        None => panic!("cannot tell the profile of {}", exe.display()),
    };
    // Through `sh` with umask 022: iceoryx2 sets the process's umask for a moment while it
    // makes a socket (iceoryx2-bb-posix, unix_datagram_socket.rs), and a test thread doing so
    // while this one spawns cargo gave cargo umask 077: binaries of mode 0600 that no test
    // could run ("Permission denied", seen in CI).
    let out = Command::new("sh")
        .arg("-c")
        .arg("umask 022 && exec \"$0\" \"$@\"")
        .arg(env!("CARGO"))
        .args([
            "build",
            "--quiet",
            "--workspace",
            "--bins",
            "--profile",
            &profile,
        ])
        .arg("--manifest-path")
        .arg(repo_file("Cargo.toml"))
        .arg("--target-dir")
        .arg(target_dir)
        .stdin(Stdio::null())
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "building the binaries failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    profile_dir
}

/// The `indoor` binary.
pub fn indoor() -> PathBuf {
    binary("indoor")
}

/// The `indoor-worker` binary.
pub fn worker() -> PathBuf {
    binary("indoor-worker")
}

/// A file of the repository, by its path from the repository's root.
pub fn repo_file(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

/// `configs/quick.toml`, the built-in default sweep.
pub fn quick() -> PathBuf {
    repo_file("configs/quick.toml")
}

/// A fresh, empty folder for one test (`group` and `name` keep tests of different files and
/// concurrent test processes apart). It is left behind for a look after a failure.
pub fn scratch(group: &str, name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("indoor-test-{group}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a scratch folder in the temp dir");
    dir
}

/// Runs a binary to completion with no standard input.
pub fn run(exe: &Path, args: &[String]) -> Output {
    Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .env_remove("RUST_BACKTRACE")
        .output()
        .unwrap_or_else(|e| panic!("{} runs: {e}", exe.display()))
}

/// Starts a binary in a process group of its own (so that a test can signal it and all its
/// children at once), with its output piped.
pub fn spawn(exe: &Path, args: &[String]) -> Child {
    use std::os::unix::process::CommandExt;
    Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()
        .unwrap_or_else(|e| panic!("{} starts: {e}", exe.display()))
}

/// Both output streams of a finished process, for assertion messages.
pub fn text(o: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Sends `signal` (e.g. `KILL`, `INT`) to a process, or to a process group if `pid` is negative.
pub fn kill(pid: i32, signal: &str) {
    let ok = Command::new("kill")
        .args(["-s", signal, "--", &pid.to_string()])
        .status()
        .expect("kill runs")
        .success();
    assert!(ok, "kill -s {signal} -- {pid}");
}

/// The child processes of `pid` (e.g. the workers a coordinator started).
pub fn children(pid: u32) -> Vec<i32> {
    let o = Command::new("pgrep")
        .args(["-P", &pid.to_string()])
        .output()
        .expect("pgrep runs");
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| l.trim().parse().ok())
        .collect()
}

/// Polls `ok` every 20 ms until it holds (`true`) or `limit` has passed (`false`).
pub fn wait_until(limit: Duration, mut ok: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < limit {
        if ok() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

/// Overrides that make a sweep's jobs long (10 seeds of 100 blocks): long enough to kill,
/// interrupt or resume a sweep in the middle of its jobs.
pub const SLOW_SWEEP: &[&str] = &[
    "--set",
    "protocol.blocks=100",
    "--set",
    "seeds=40",
    "--set",
    "seeds_per_job=10",
];

/// `indoor run CONFIG` shrunk to test size (6 seeds, 2 a job, 6 blocks) with its store at
/// `store`, then `extra` arguments: the sweep the fault tests run and compare by digest.
pub fn small_run(config: &Path, store: &Path, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = vec![
        "run".into(),
        config.display().to_string(),
        "--set".into(),
        format!("store={}", store.display()),
        "--set".into(),
        "seeds=6".into(),
        "--set".into(),
        "seeds_per_job=2".into(),
        "--set".into(),
        "protocol.blocks=6".into(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// A `meta` value of a store (None when the key is absent).
pub fn meta(store: &Path, key: &str) -> Option<String> {
    let conn = rusqlite::Connection::open(store).unwrap();
    rusqlite::OptionalExtension::optional(conn.query_row(
        "SELECT value FROM meta WHERE key = ?1",
        [key],
        |r| r.get(0),
    ))
    .unwrap()
}

/// The digest of a store: the last line `indoor digest` prints.
pub fn digest(store: &Path) -> String {
    let o = run(&indoor(), &["digest".into(), store.display().to_string()]);
    assert!(o.status.success(), "{}", text(&o));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .last()
        .expect("a digest line")
        .to_string()
}

/// What `indoor status STORE` prints.
pub fn status(store: &Path) -> String {
    let o = run(&indoor(), &["status".into(), store.display().to_string()]);
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// Jobs done, read from `indoor status` (0 while the store cannot be read yet).
pub fn jobs_done(store: &Path) -> u64 {
    status(store)
        .lines()
        .find(|l| l.starts_with("jobs"))
        .and_then(|l| l.split(": ").nth(1))
        .and_then(|l| l.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0)
}

/// Chi-square critical value at p = 0.001 (Wilson-Hilferty).
pub fn chi2_critical_001(df: usize) -> f64 {
    let k = df as f64;
    let z = 3.090_232;
    k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3)
}

/// Pearson's chi-square of `draws` samples (states drawn by `sample`) against the
/// distribution `dense`, the cells with an expected count below 5 pooled into one; returns
/// (chi-square, its critical value at p = 0.001). Asserts that no sample lands where `dense`
/// is 0.
pub fn chi_square(dense: &[f64], mut sample: impl FnMut() -> usize, draws: usize) -> (f64, f64) {
    let mut counts = vec![0usize; dense.len()];
    for _ in 0..draws {
        let j = sample();
        assert!(dense[j] > 0.0, "sampled state {j} has probability 0");
        counts[j] += 1;
    }
    let (mut chi2, mut cells, mut pooled_obs, mut pooled_exp) = (0.0, 0, 0.0, 0.0);
    for j in 0..dense.len() {
        let exp = dense[j] * draws as f64;
        if exp < 5.0 {
            pooled_obs += counts[j] as f64;
            pooled_exp += exp;
        } else {
            chi2 += (counts[j] as f64 - exp).powi(2) / exp;
            cells += 1;
        }
    }
    if pooled_exp > 0.0 {
        chi2 += (pooled_obs - pooled_exp).powi(2) / pooled_exp;
        cells += 1;
    }
    (chi2, chi2_critical_001(cells - 1))
}

/// The world of a built-in layout under `dynamics` (e.g. `random`, `following:0.3`) at
/// noise `sigma`.
pub fn world(name: &str, dynamics: &str, sigma: f64) -> indoor_core::world::WorldSpec {
    let text =
        indoor_core::layout::builtin(name).unwrap_or_else(|| panic!("no built-in layout {name}"));
    let layout = indoor_core::layout::Layout::parse(name, text).unwrap();
    indoor_core::world::WorldSpec::build(
        &std::sync::Arc::new(layout),
        Some(dynamics),
        indoor_core::sigma::Sigma::new(sigma).unwrap(),
    )
    .unwrap()
}

/// Every run of a sweep's plan, run in this process, as the analysis reads it.
pub fn records(sweep: &indoor_core::plan::Sweep) -> Vec<indoor_core::analysis::RunRecord> {
    let mut out = Vec::new();
    for job in &sweep.plan().jobs {
        let results = indoor_core::run::run_tabular_job(&job.runs, &|| false)
            .expect("the job runs")
            .expect("nothing stops it");
        for (spec, result) in job.runs.iter().zip(&results) {
            out.push(indoor_core::analysis::RunRecord::from_run(spec, result));
        }
    }
    out
}
