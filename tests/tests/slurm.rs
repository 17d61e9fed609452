//! A sweep on a real Slurm cluster (one node on loopback: `tests/slurm/cluster.sh start`, which
//! `.ci/run` does): `indoor slurm submit --wait` in shards, a requeued task, and the merge's
//! refusals, compared by digest with the same sweep run on one machine.
//!
//! Without a cluster (no `sbatch`, or no controller answering) the cluster tests print that
//! they skipped, except with `CI=true`, where they fail: CI must run them.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indoor_tests::{quick, text, wait_until};

fn indoor() -> PathBuf {
    indoor_tests::indoor()
}

fn scratch(name: &str) -> PathBuf {
    indoor_tests::scratch("slurm", name)
}

/// The cluster has 2 CPUs: one Slurm test at a time keeps each one's timing its own.
static CLUSTER: Mutex<()> = Mutex::new(());

/// Whether a Slurm cluster answers here; without one, says so (and fails under CI).
fn cluster() -> bool {
    let ping = Command::new("scontrol").arg("ping").output();
    let up = Command::new("sbatch").arg("--version").output().is_ok()
        && ping.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("is UP"));
    if up {
        return true;
    }
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "CI=true but no Slurm cluster answers (sbatch, scontrol ping): .ci/run starts one with tests/slurm/cluster.sh"
    );
    eprintln!(
        "skipped: no Slurm cluster here (start one with `sudo tests/slurm/cluster.sh install && sudo tests/slurm/cluster.sh start`)"
    );
    false
}

/// The quick sweep shrunk to test size ([`indoor_tests::small_run`]'s arguments without its
/// `run`, for `slurm submit` and `run --shard`), stored at `store`.
fn small(store: &str, extra: &[&str]) -> Vec<String> {
    indoor_tests::small_run(&quick(), Path::new(store), extra).split_off(1)
}

/// A sweep long enough (about 5 s a shard on one CPU) to requeue a task in the middle.
const SLOWER: &[&str] = &["--set", "protocol.blocks=100", "--set", "seeds=60"];

fn indoor_in(dir: &Path, args: &[String]) -> Output {
    Command::new(indoor())
        .args(args)
        .current_dir(dir)
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("indoor runs")
}

fn args(first: &[&str], rest: Vec<String>) -> Vec<String> {
    first.iter().map(|s| s.to_string()).chain(rest).collect()
}

fn digest(dir: &Path, store: &str) -> String {
    let o = indoor_in(dir, &args(&["digest", store], vec![]));
    assert!(o.status.success(), "{}", text(&o));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .last()
        .unwrap()
        .to_string()
}

/// The digest of the sweep run on this machine, the reference every Slurm run must equal.
fn local_digest(dir: &Path, extra: &[&str]) -> String {
    let mut rest = extra.to_vec();
    rest.extend(["--workers", "2", "--no-report"]);
    let o = indoor_in(dir, &args(&["run"], small("local.sqlite", &rest)));
    assert!(o.status.success(), "{}", text(&o));
    digest(dir, "local.sqlite")
}

fn done_jobs(dir: &Path, store: &str) -> u64 {
    let o = indoor_in(dir, &args(&["status", store], vec![]));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("jobs"))
        .and_then(|l| l.split(": ").nth(1))
        .and_then(|l| l.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0)
}

#[test]
fn quick_sweep_in_three_shards_through_slurm_has_the_local_digest() {
    let _one = CLUSTER.lock().unwrap_or_else(|e| e.into_inner());
    if !cluster() {
        return;
    }
    let dir = scratch("submit");
    let want = local_digest(&dir, &[]);
    let start = Instant::now();
    let o = indoor_in(
        &dir,
        &args(
            &["slurm", "submit"],
            small("runs/q.sqlite", &["--shards", "3", "--wait"]),
        ),
    );
    assert!(o.status.success(), "{}", text(&o));
    eprintln!(
        "slurm submit --wait: {:.1} s",
        start.elapsed().as_secs_f64()
    );
    assert_eq!(digest(&dir, "runs/q.sqlite"), want);
    // The run folder holds both scripts, the logs and the record; the report was written.
    let run_dir = dir.join("runs/q.slurm");
    let array = std::fs::read_to_string(run_dir.join("array.sbatch")).unwrap();
    assert!(array.contains("#SBATCH --array=0-2"), "{array}");
    assert!(array.contains("#SBATCH --requeue"), "{array}");
    assert!(
        array.contains("--shard \"$((SLURM_ARRAY_TASK_ID))/3\""),
        "{array}"
    );
    let merge = std::fs::read_to_string(run_dir.join("merge.sbatch")).unwrap();
    assert!(merge.contains("#SBATCH --dependency=afterok:"), "{merge}");
    assert!(dir.join("runs/q-report/index.html").is_file());
    let o = indoor_in(&dir, &args(&["slurm", "status", "runs/q.slurm"], vec![]));
    assert!(o.status.success(), "{}", text(&o));
    let status = String::from_utf8_lossy(&o.stdout);
    for i in 0..3 {
        assert!(
            status
                .lines()
                .any(|l| l.starts_with(&format!("shard {i}/3"))
                    && l.contains(" 0 pending, 0 failed")),
            "{status}"
        );
    }
    assert!(status.contains("merged   "), "{status}");
    let o = indoor_in(&dir, &args(&["status", "runs/q.sqlite"], vec![]));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("merged   from 3 shards"), "{s}");
    assert!(s.contains("finished"), "{s}");
}

/// `scontrol show job -o ID` field of the first line.
fn job_field(job: &str, key: &str) -> Option<String> {
    let o = Command::new("scontrol")
        .args(["show", "job", "-o", job])
        .output()
        .ok()?;
    String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{key}=")).map(str::to_string))
}

#[test]
fn a_requeued_shard_task_resumes_its_store_and_the_digest_holds() {
    let _one = CLUSTER.lock().unwrap_or_else(|e| e.into_inner());
    if !cluster() {
        return;
    }
    let dir = scratch("requeue");
    let want = local_digest(&dir, SLOWER);
    let start = Instant::now();
    let mut rest = SLOWER.to_vec();
    rest.extend(["--shards", "3", "--wait"]);
    let cmd = args(&["slurm", "submit"], small("runs/q.sqlite", &rest));
    // In `dir`, so that the relative stores are the test's own.
    let child = Command::new(indoor())
        .args(&cmd)
        .current_dir(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let record = dir.join("runs/q.slurm/submission.json");
    let mut array = String::new();
    assert!(
        wait_until(Duration::from_secs(30), || {
            let Ok(t) = std::fs::read_to_string(&record) else {
                return false;
            };
            let v: serde_json::Value = serde_json::from_str(&t).unwrap_or_default();
            match v["array_job"].as_str() {
                Some(a) => {
                    array = a.to_string();
                    true
                }
                None => false,
            }
        }),
        "no submission record"
    );
    let task = format!("{array}_1");
    let shard = "runs/q.shard-1-of-3.sqlite";
    // Mid-run: the task is running and has finished some of its jobs, not all.
    let mut done_before = 0;
    assert!(
        wait_until(Duration::from_secs(60), || {
            if job_field(&task, "JobState").as_deref() != Some("RUNNING") {
                return false;
            }
            done_before = done_jobs(&dir, shard);
            done_before >= 2
        }),
        "task {task} never ran with jobs done"
    );
    let o = Command::new("scontrol")
        .args(["requeue", &task])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", text(&out));
    eprintln!(
        "submit --wait with a requeue: {:.1} s",
        start.elapsed().as_secs_f64()
    );
    assert_eq!(job_field(&task, "Restarts").as_deref(), Some("1"));
    assert_eq!(digest(&dir, "runs/q.sqlite"), want);
    // The rerun resumed the shard's store with the jobs done before the requeue.
    let log = std::fs::read_to_string(dir.join("runs/q.slurm/logs/shard-1.log")).unwrap();
    assert!(log.contains("restart 1"), "{log}");
    let resumed: u64 = log
        .split("(resuming, ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("the rerun did not resume:\n{log}"));
    assert!(resumed >= done_before, "{resumed} < {done_before}\n{log}");
}

#[test]
fn merge_refuses_a_missing_shard_and_a_shard_of_another_sweep() {
    // Shards run here with `indoor run --shard`, as a Slurm task would: no cluster needed.
    let dir = scratch("merge");
    let mut stores = Vec::new();
    for i in 0..3 {
        let shard = format!("{i}/3");
        let o = indoor_in(
            &dir,
            &args(
                &["run"],
                small("q.sqlite", &["--shard", &shard, "--workers", "1"]),
            ),
        );
        assert!(o.status.success(), "{}", text(&o));
        stores.push(format!("q.shard-{i}-of-3.sqlite"));
    }
    let o = indoor_in(
        &dir,
        &args(
            &["run"],
            small(
                "other.sqlite",
                &["--set", "seeds=4", "--shard", "1/3", "--workers", "1"],
            ),
        ),
    );
    assert!(o.status.success(), "{}", text(&o));
    let refused = |shards: &[&str], keyword: &str| {
        let o = indoor_in(
            &dir,
            &args(
                &["merge", "merged.sqlite"],
                shards.iter().map(|s| s.to_string()).collect(),
            ),
        );
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(keyword), "{err} lacks {keyword}");
        assert!(!dir.join("merged.sqlite").exists(), "nothing written");
    };
    refused(&[&stores[0], &stores[2]], "missing shard 1/3");
    refused(
        &[&stores[0], "other.shard-1-of-3.sqlite", &stores[2]],
        "other.shard-1-of-3.sqlite: cannot merge: a shard of another sweep",
    );
    refused(
        &[&stores[0], &stores[0], &stores[1]],
        "shard 0/3 given twice",
    );
    // A list file that names no store, or is not a file, is refused naming it.
    std::fs::write(dir.join("empty.list"), "\n\n").unwrap();
    refused(
        &["--shard-list", "empty.list"],
        "--shard-list empty.list: names no shard store",
    );
    refused(&["--shard-list", "."], "--shard-list .: not a regular file");
    let o = indoor_in(&dir, &args(&["merge", "merged.sqlite"], stores.clone()));
    assert!(o.status.success(), "{}", text(&o));
    let local = local_digest(&dir, &[]);
    assert_eq!(digest(&dir, "merged.sqlite"), local);
    // The same merge from a list file (and one store on the command line) gives the same.
    std::fs::write(
        dir.join("shards.list"),
        format!("{}\n\n{}\n", stores[2], stores[0]),
    )
    .unwrap();
    std::fs::remove_file(dir.join("merged.sqlite")).unwrap();
    let o = indoor_in(
        &dir,
        &args(
            &["merge", "merged.sqlite", "--shard-list", "shards.list"],
            vec![stores[1].clone()],
        ),
    );
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(digest(&dir, "merged.sqlite"), local);
}

/// The arguments of a batch script's `#SBATCH` lines, read back as sbatch reads them
/// (`_opt_batch_script` and `get_argument` of Slurm's src/sbatch/opt.c): the directives end at
/// the first line that is neither blank nor a comment; in a line, `\` escapes the next
/// character, '...' and "..." group (with `\` still escaping), an unquoted `#` ends the line.
fn directives(script: &str) -> Vec<String> {
    let mut args = Vec::new();
    for line in script.lines() {
        let Some(rest) = line.strip_prefix("#SBATCH") else {
            let t = line.trim_start();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            break;
        };
        let mut chars = rest.chars().peekable();
        'line: loop {
            while chars.peek().is_some_and(|c| c.is_whitespace()) {
                chars.next();
            }
            if chars.peek().is_none() {
                break;
            }
            let (mut arg, mut quote, mut comment) = (String::new(), None, false);
            while let Some(&c) = chars.peek() {
                if quote.is_none() && c.is_whitespace() {
                    break;
                }
                chars.next();
                match (c, quote) {
                    ('\\', _) => arg.extend(chars.next()),
                    (c, Some(q)) if c == q => quote = None,
                    (c, Some(_)) => arg.push(c),
                    ('"' | '\'', None) => quote = Some(c),
                    ('#', None) => {
                        comment = true;
                        break;
                    }
                    (c, None) => arg.push(c),
                }
            }
            assert!(
                quote.is_none(),
                "sbatch refuses an unmatched quote: {line:?}"
            );
            if !arg.is_empty() {
                args.push(arg);
            }
            if comment {
                break 'line;
            }
        }
    }
    args
}

/// The value of `--key=value` among the directives (None when absent).
fn directive<'a>(args: &'a [String], key: &str) -> Option<&'a str> {
    args.iter()
        .find_map(|a| a.strip_prefix(&format!("--{key}="))?.into())
}

/// A folder name with everything a shell, sbatch's directive parser or Slurm's file-name
/// patterns read specially: spaces, `#`, `%j`/`%a`, both quotes, `$(...)`, backticks, `;&|<>`,
/// globs, `=`, `,`, `~`, `!`. (A backslash and control characters are refused: see below.)
const HOSTILE: &str = "we ird #1 %j %a 'q' \"d\" $(touch PWNED) `touch PWNED` ;&|<>*?[] =,~!";

/// Whether `touch PWNED` ran in `dir` (the hostile names hold it as text, never as a file).
fn pwned(dir: &Path) -> bool {
    dir.join("PWNED").exists()
}

#[test]
fn scripts_from_hostile_paths_parse_back_as_written_and_run() {
    // The working folder (--chdir), the sweep file and the store all under hostile names.
    let dir = scratch("hostile").join(HOSTILE);
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("sweep #2 'x'.toml");
    std::fs::copy(quick(), &config).unwrap();
    let store_rel = format!("runs {HOSTILE}/q %x.sqlite");
    let mut cmd = vec!["slurm".to_string(), "submit".into()];
    cmd.extend(indoor_tests::small_run(&config, Path::new(&store_rel), &[]).split_off(1));
    cmd.extend(["--shards", "2", "--dry-run"].map(String::from));
    let o = indoor_in(&dir, &cmd);
    assert!(o.status.success(), "{}", text(&o));
    let store = dir.join(&store_rel);
    let run_dir = dir.join(format!("runs {HOSTILE}/q %x.slurm"));
    let logs = format!("{}/logs", run_dir.display()).replace('%', "%%");
    for (name, log) in [
        ("array.sbatch", "shard-%a.log"),
        ("merge.sbatch", "merge.log"),
    ] {
        let path = run_dir.join(name);
        let script = std::fs::read_to_string(&path).unwrap();
        let check = Command::new("bash").arg("-n").arg(&path).output().unwrap();
        assert!(
            check.status.success(),
            "bash -n {name}: {}\n{script}",
            text(&check)
        );
        let args = directives(&script);
        let chdir = dir.display().to_string();
        assert_eq!(directive(&args, "chdir"), Some(chdir.as_str()), "{script}");
        let output = format!("{logs}/{log}");
        assert_eq!(
            directive(&args, "output"),
            Some(output.as_str()),
            "{script}"
        );
        let job = directive(&args, "job-name").unwrap_or_default();
        assert!(job.starts_with("indoor-q %x"), "{job:?}\n{script}");
        assert!(args.contains(&"--open-mode=append".to_string()), "{script}");
        if name == "array.sbatch" {
            assert_eq!(directive(&args, "array"), Some("0-1"), "{script}");
            assert!(args.contains(&"--requeue".to_string()), "{script}");
        } else {
            assert_eq!(directive(&args, "dependency"), Some("afterok:ARRAY_JOB_ID"));
        }
    }
    // The scripts run as Slurm would run them (from --chdir, with the task's variables): the
    // shard stores and the merged store land at the hostile paths, and nothing is injected.
    let bash = |name: &str, task: &str| {
        let o = Command::new("bash")
            .arg(run_dir.join(name))
            .current_dir(&dir)
            .env("SLURM_ARRAY_TASK_ID", task)
            .env("SLURM_ARRAY_JOB_ID", "7")
            .env("SLURM_CPUS_PER_TASK", "1")
            .env_remove("RUST_BACKTRACE")
            .output()
            .unwrap();
        assert!(o.status.success(), "{name} task {task}: {}", text(&o));
    };
    bash("array.sbatch", "0");
    bash("array.sbatch", "1");
    for i in 0..2 {
        let shard = store.with_file_name(format!("q %x.shard-{i}-of-2.sqlite"));
        assert!(shard.is_file(), "no {}", shard.display());
    }
    bash("merge.sbatch", "0");
    let merged = indoor_tests::status(&store);
    assert!(merged.contains("merged   from 2 shards"), "{merged}");
    assert!(!pwned(&dir) && !pwned(&run_dir), "a command in a path ran");
}

#[test]
fn control_characters_in_a_scripted_path_are_refused_before_anything_is_written() {
    let base = scratch("control");
    let submit = |dir: &Path, config: &Path, store: &str| {
        let mut cmd = vec!["slurm".to_string(), "submit".into()];
        cmd.extend(indoor_tests::small_run(config, Path::new(store), &[]).split_off(1));
        cmd.extend(["--shards", "2", "--dry-run"].map(String::from));
        indoor_in(dir, &cmd)
    };
    let refused = |o: Output, keyword: &str| {
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(keyword), "{err} lacks {keyword:?}");
        assert!(!err.contains("INJECTED\n"), "{err}");
    };
    // The issue's injection: a newline in `--set store=...` put `echo INJECTED` into both
    // scripts and ended sbatch's directives before --array.
    let o = submit(&base, &quick(), "/x/a\necho INJECTED\nb.sqlite");
    refused(o, "the store path");
    // The same in a sweep file's `store`, a tab, and a carriage return.
    let text_of = std::fs::read_to_string(quick()).unwrap();
    for (name, bad) in [
        ("nl", "a\\nb.sqlite"),
        ("tab", "a\\tb.sqlite"),
        ("cr", "a\\rb.sqlite"),
    ] {
        let config = base.join(format!("{name}.toml"));
        let body: String = text_of
            .lines()
            .filter(|l| !l.starts_with("store"))
            .map(|l| format!("{l}\n"))
            .collect();
        std::fs::write(&config, format!("store = \"{bad}\"\n{body}")).unwrap();
        let mut cmd = vec![
            "slurm".to_string(),
            "submit".into(),
            config.display().to_string(),
        ];
        cmd.extend(["--shards", "2", "--dry-run"].map(String::from));
        refused(indoor_in(&base, &cmd), "control character");
    }
    // A newline in the working folder (the scripts' --chdir) and in the sweep file's path.
    let odd = base.join("odd\nfolder");
    std::fs::create_dir_all(&odd).unwrap();
    refused(submit(&odd, &quick(), "q.sqlite"), "the working folder");
    let config = odd.join("quick.toml");
    std::fs::copy(quick(), &config).unwrap();
    refused(submit(&base, &config, "q.sqlite"), "the sweep file");
    // A backslash in the run folder: Slurm's file-name patterns (--output) take `\` to mean
    // "no replacements" and drop it, so the logs would go to another folder.
    refused(submit(&base, &quick(), "a\\b/q.sqlite"), "backslash");
    // A path that is not UTF-8 would be written into the scripts as another path.
    use std::os::unix::ffi::OsStrExt;
    let latin = base.join(std::ffi::OsStr::from_bytes(b"caf\xe9"));
    std::fs::create_dir_all(&latin).unwrap();
    refused(submit(&latin, &quick(), "q.sqlite"), "UTF-8");
    // Nothing was written anywhere: no run folder, no script.
    let written: Vec<_> = walk(&base)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "sbatch" || e == "slurm"))
        .collect();
    assert!(written.is_empty(), "{written:?}");
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        }
        out.push(p);
    }
    out
}

#[test]
fn a_sweep_under_a_hostile_path_runs_through_slurm_with_its_logs_in_place() {
    let _one = CLUSTER.lock().unwrap_or_else(|e| e.into_inner());
    if !cluster() {
        return;
    }
    let dir = scratch("hostile-cluster").join(HOSTILE);
    std::fs::create_dir_all(&dir).unwrap();
    let want = local_digest(&dir, &[]);
    let store_rel = format!("runs {HOSTILE}/q %x.sqlite");
    let o = indoor_in(
        &dir,
        &args(
            &["slurm", "submit"],
            small(&store_rel, &["--shards", "2", "--wait"]),
        ),
    );
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(digest(&dir, &store_rel), want);
    // Slurm wrote the logs where the scripts say, `%j` and `%a` of the path kept as text.
    let logs = dir.join(format!("runs {HOSTILE}/q %x.slurm/logs"));
    for log in ["shard-0.log", "shard-1.log", "merge.log"] {
        assert!(logs.join(log).is_file(), "no {log} in {}", logs.display());
    }
    assert!(!pwned(&dir), "a command in a path ran");
}

/// `--shards 100000` for the quick sweep's 30 jobs wrote a 100000-task array and a merge
/// command line of 5 MB, past the kernel's limit on one argument list (issue 20): the shards
/// are capped at the jobs, and the cap is said.
#[test]
fn more_shards_than_jobs_are_capped_at_the_jobs() {
    let dir = scratch("many-shards");
    let o = indoor_in(
        &dir,
        &args(
            &["slurm", "submit"],
            vec![
                quick().display().to_string(),
                "--set".into(),
                "store=q.sqlite".into(),
                "--shards".into(),
                "100000".into(),
                "--dry-run".into(),
            ],
        ),
    );
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--shards 100000: the sweep has 30 jobs; 30 shards"),
        "{err}"
    );
    let array = std::fs::read_to_string(dir.join("q.slurm/array.sbatch")).unwrap();
    assert_eq!(
        directive(&directives(&array), "array"),
        Some("0-29"),
        "{array}"
    );
    // The merge reads the shard stores from a list file, not its command line.
    let merge = std::fs::read_to_string(dir.join("q.slurm/merge.sbatch")).unwrap();
    assert!(merge.contains("--shard-list"), "{merge}");
    assert_eq!(merge.matches(".shard-").count(), 0, "{merge}");
    let list = std::fs::read_to_string(dir.join("q.slurm/shards.list")).unwrap();
    assert_eq!(list.lines().count(), 30, "{list}");
    assert!(list.lines().all(|l| l.contains(".shard-")), "{list}");
    assert!(list.contains("q.shard-29-of-30.sqlite"), "{list}");
}
