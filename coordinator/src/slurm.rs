//! A sweep on a Slurm cluster: Slurm is the scheduler, this module only writes its batch
//! scripts and talks to its commands (`sbatch`, `scontrol`, `squeue`).
//!
//! One array task per shard (`--array=0-(N-1)`, task I runs `indoor run CONFIG --shard I/N`
//! with the task's CPUs as local workers, on the shard's own store), then one merge job that
//! depends on the whole array (`afterok`) and writes the merged store (the sweep's `store`)
//! and its report. Both scripts, their logs and `submission.json` (the job ids) live in the
//! sweep's run folder beside its store (`runs/quick.slurm/` for `runs/quick.sqlite`).

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use serde::{Deserialize, Serialize};

/// What went wrong talking to Slurm.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    #[error(
        "{program} not found on PATH: this machine is not a Slurm submit host (install Slurm's client, or write the scripts only with --dry-run)"
    )]
    Missing { program: String },
    #[error("`{command}` failed ({status}): {stderr}")]
    Failed {
        command: String,
        status: String,
        stderr: String,
    },
    #[error("`{command}` printed {output:?}, not a job id")]
    BadJobId { command: String, output: String },
    #[error("{what} {shown}: {reason}")]
    Unscriptable {
        what: String,
        /// The value as Rust's `{:?}` shows it: control characters escaped, on one line.
        shown: String,
        reason: &'static str,
    },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Everything a submission sets, as written to `submission.json` and into the scripts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Submission {
    /// The sweep file (absolute).
    pub config: PathBuf,
    /// `--set` overrides, in order (passed to every task as given).
    pub sets: Vec<String>,
    pub shards: u32,
    /// The folder the tasks run in (relative store paths resolve from here).
    pub workdir: PathBuf,
    /// The `indoor` binary the tasks run (absolute: the nodes share the file system).
    pub indoor: PathBuf,
    /// The merged store (the sweep's `store`) and the shards' stores beside it.
    pub store: PathBuf,
    pub shard_stores: Vec<PathBuf>,
    pub partition: Option<String>,
    pub time: Option<String>,
    pub cpus_per_task: u32,
    /// Set once submitted.
    pub array_job: Option<String>,
    pub merge_job: Option<String>,
}

/// The sweep's run folder: `runs/quick.slurm/` beside `runs/quick.sqlite`.
pub fn run_dir(store: &Path) -> PathBuf {
    let stem = store
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "store".into());
    store.with_file_name(format!("{stem}.slurm"))
}

/// The name of the submission record in a run folder.
pub const SUBMISSION: &str = "submission.json";

/// The file in the run folder that lists the shard stores for the merge job.
pub const SHARD_LIST: &str = "shards.list";

impl Submission {
    fn job_name(&self) -> String {
        let stem = self
            .store
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "sweep".into());
        format!("indoor-{stem}")
    }

    /// Refuses, before anything is written, every value the scripts would carry but cannot
    /// (see [`scriptable`]); the run folder also holds no backslash (see [`log_pattern`]).
    pub fn check(&self, run_dir: &Path) -> Result<(), SlurmError> {
        scriptable("the working folder", self.workdir.as_os_str())?;
        scriptable("the indoor binary", self.indoor.as_os_str())?;
        scriptable("the sweep file", self.config.as_os_str())?;
        scriptable("the store path", self.store.as_os_str())?;
        let folder = scriptable("the run folder", run_dir.as_os_str())?;
        if folder.contains('\\') {
            return Err(SlurmError::Unscriptable {
                what: "the run folder".into(),
                shown: format!("{folder:?}"),
                reason: "holds a backslash: Slurm's file-name patterns (the logs' --output) read `\\` as \"no replacements\" and drop it, so the logs would go to another folder",
            });
        }
        for shard in &self.shard_stores {
            scriptable("the shard store", shard.as_os_str())?;
        }
        for set in &self.sets {
            scriptable("the override --set", OsStr::new(set))?;
        }
        for (what, value) in [("--partition", &self.partition), ("--time", &self.time)] {
            if let Some(v) = value {
                scriptable(what, OsStr::new(v))?;
            }
        }
        Ok(())
    }

    fn common_lines(&self, out: &mut String) {
        if let Some(p) = &self.partition {
            out.push_str(&directive("partition", p));
        }
        if let Some(t) = &self.time {
            out.push_str(&directive("time", t));
        }
        out.push_str(&directive("chdir", &self.workdir.display().to_string()));
    }

    fn run_args(&self) -> String {
        let mut s = quote(&self.config.display().to_string());
        for set in &self.sets {
            s.push_str(" --set ");
            s.push_str(&quote(set));
        }
        s
    }

    /// The array job: one task per shard.
    pub fn array_script(&self, run_dir: &Path) -> String {
        let n = self.shards;
        let mut s = format!(
            "#!/bin/bash\n\
             # The sweep {config} on Slurm, one array task per shard (written by\n\
             # `indoor slurm submit`; every setting is on the lines below).\n\
             {name}\
             #SBATCH --array=0-{last}\n\
             # A preempted or requeued task starts again from the top and resumes its shard.\n\
             #SBATCH --requeue\n\
             #SBATCH --cpus-per-task={cpus}\n",
            config = self.config.display(),
            name = directive("job-name", &self.job_name()),
            last = n - 1,
            cpus = self.cpus_per_task,
        );
        self.common_lines(&mut s);
        s.push_str(&format!(
            "{output}\
             # Append: a requeued task's log follows its first run's.\n\
             #SBATCH --open-mode=append\n\
             set -u\n\
             echo \"indoor: shard ${{SLURM_ARRAY_TASK_ID}}/{n} of job ${{SLURM_ARRAY_JOB_ID}} on $(hostname), restart ${{SLURM_RESTART_COUNT:-0}}, $(date -u +%FT%TZ)\"\n\
             # The shard's store is beside the sweep's store; running this again (a requeue)\n\
             # resumes it and redoes nothing that is done.\n\
             {indoor} run {args} --shard \"$((SLURM_ARRAY_TASK_ID))/{n}\" --workers \"${{SLURM_CPUS_PER_TASK:-$SLURM_CPUS_ON_NODE}}\"\n\
             status=$?\n\
             # 1: the shard finished but some jobs failed. They are recorded in its store and the\n\
             # merge reports them (exiting 1 itself); ending the task with 0 lets the merge run.\n\
             if [ \"$status\" -eq 1 ]; then status=0; fi\n\
             exit \"$status\"\n",
            output = directive("output", &log_pattern(run_dir, "shard-%a.log")),
            indoor = quote(&self.indoor.display().to_string()),
            args = self.run_args(),
        ));
        s
    }

    /// The merge job: runs after every array task ended with 0.
    pub fn merge_script(&self, run_dir: &Path, array_job: &str) -> String {
        let mut s = format!(
            "#!/bin/bash\n\
             # Merges the shards of {config} into {store} and writes its report (written by\n\
             # `indoor slurm submit`).\n\
             {name}\
             #SBATCH --dependency=afterok:{array_job}\n\
             # If a shard task fails, Slurm cancels this job instead of keeping it pending.\n\
             #SBATCH --kill-on-invalid-dep=yes\n\
             #SBATCH --cpus-per-task=1\n",
            config = self.config.display(),
            store = self.store.display(),
            name = directive("job-name", &format!("{}-merge", self.job_name())),
        );
        self.common_lines(&mut s);
        s.push_str(&format!(
            "{output}\
             #SBATCH --open-mode=append\n\
             set -u\n\
             echo \"indoor: merging {n} shards on $(hostname), $(date -u +%FT%TZ)\"\n\
             {indoor} merge {store} --shard-list {shard_list}\n\
             status=$?\n\
             # 0 or 1 (some jobs failed): the merged store holds results to report.\n\
             if [ \"$status\" -le 1 ]; then\n\
             \x20   {indoor} report {store} || exit $?\n\
             fi\n\
             exit \"$status\"\n",
            output = directive("output", &log_pattern(run_dir, "merge.log")),
            n = self.shards,
            indoor = quote(&self.indoor.display().to_string()),
            store = quote(&self.store.display().to_string()),
            shard_list = quote(&run_dir.join(SHARD_LIST).display().to_string()),
        ));
        s
    }

    /// The shard stores the merge job reads, one path a line (the file [`SHARD_LIST`] in the
    /// run folder): thousands of shards would not fit on one command line, and a path holds
    /// no newline ([`Submission::check`] refuses control characters).
    pub fn shard_list(&self) -> String {
        self.shard_stores
            .iter()
            .map(|p| format!("{}\n", p.display()))
            .collect()
    }
}

/// The text of a path (or another value) that goes into a batch script, or why it cannot.
///
/// sbatch reads a script's `#SBATCH` lines, and bash its commands, line by line: a newline (or
/// another control character) in a path would end a line in the middle of a directive or a
/// quoted word and put what follows on a line of its own, a command that bash runs (and the
/// end of sbatch's directives, losing `--array` and `--requeue`). A path that is not UTF-8
/// would be written as another path.
pub fn scriptable<'a>(what: &str, value: &'a OsStr) -> Result<&'a str, SlurmError> {
    let refuse = |reason| SlurmError::Unscriptable {
        what: what.into(),
        shown: format!("{:?}", value.to_string_lossy()),
        reason,
    };
    let text = value
        .to_str()
        .ok_or_else(|| refuse("is not UTF-8: a batch script would name another path"))?;
    if text.chars().any(char::is_control) {
        return Err(refuse(
            "holds a control character: sbatch reads a script's directives and bash its commands line by line, so a newline in a path would start a line (a command) of its own",
        ));
    }
    Ok(text)
}

/// `#SBATCH --KEY="VALUE"` with the value read back whole by sbatch's directive parser
/// (`get_argument` in Slurm's src/sbatch/opt.c): double quotes keep spaces and `#` (an
/// unquoted `#` starts a comment), and `\` escapes the next character, inside quotes too, so
/// `\` and `"` are escaped. The value holds no control character ([`scriptable`]).
fn directive(key: &str, value: &str) -> String {
    let mut line = format!("#SBATCH --{key}=\"");
    for c in value.chars() {
        if c == '\\' || c == '"' {
            line.push('\\');
        }
        line.push(c);
    }
    line.push_str("\"\n");
    line
}

/// The file-name pattern of a log in the run folder's `logs/`: `file` may use Slurm's
/// replacements (`%a`, the array index); the folder's own `%` are doubled (`%%` is a literal
/// `%`), so that a `%j` in a path stays `%j`. A backslash in a pattern turns the replacements
/// off and is dropped, so [`Submission::check`] refuses one in the run folder.
fn log_pattern(run_dir: &Path, file: &str) -> String {
    format!(
        "{}/logs/{file}",
        run_dir.display().to_string().replace('%', "%%")
    )
}

/// A word for bash: as it is when it holds only safe characters, else in single quotes.
pub fn quote(s: &str) -> String {
    let safe = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c));
    if safe {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The path of a program on PATH, or `Missing`.
pub fn find_program(name: &str) -> Result<PathBuf, SlurmError> {
    std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .map(|dir| dir.join(name))
        .find(|p| {
            use std::os::unix::fs::PermissionsExt;
            p.metadata()
                .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
        .ok_or_else(|| SlurmError::Missing {
            program: name.into(),
        })
}

/// Runs a Slurm command; its stdout, or `Failed` with its stderr on one line.
fn slurm(program: &str, args: &[&str]) -> Result<String, SlurmError> {
    let exe = find_program(program)?;
    let command = format!("{program} {}", args.join(" "));
    let out = Command::new(exe)
        .args(args)
        .output()
        .map_err(|e| SlurmError::Failed {
            command: command.clone(),
            status: "did not start".into(),
            stderr: e.to_string(),
        })?;
    if !out.status.success() {
        return Err(SlurmError::Failed {
            command,
            status: out.status.to_string(),
            stderr: String::from_utf8_lossy(&out.stderr)
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" "),
        });
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Checks that a Slurm controller answers (`scontrol ping`), before anything is written.
pub fn check_controller() -> Result<(), SlurmError> {
    let out = slurm("scontrol", &["ping"])?;
    if out.contains("is UP") {
        return Ok(());
    }
    Err(SlurmError::Failed {
        command: "scontrol ping".into(),
        status: "no controller is UP".into(),
        stderr: out.split_whitespace().collect::<Vec<_>>().join(" "),
    })
}

/// `sbatch --parsable SCRIPT`: the new job's id.
pub fn sbatch(script: &Path) -> Result<String, SlurmError> {
    let path = script.display().to_string();
    let out = slurm("sbatch", &["--parsable", &path])?;
    // `--parsable` prints `ID` or `ID;CLUSTER`.
    let id = out.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(SlurmError::BadJobId {
            command: format!("sbatch --parsable {path}"),
            output: out,
        });
    }
    Ok(id)
}

/// One job (or array task) as `scontrol show job -o` describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct JobState {
    /// `123` or, for an array task, `123_4`.
    pub id: String,
    pub state: String,
    pub reason: String,
    /// The exit code and the signal that ended it (`ExitCode=code:signal`).
    pub exit_code: i32,
    pub signal: i32,
    pub restarts: u32,
}

impl JobState {
    /// Whether Slurm is done with it (not pending, running, being requeued or completing).
    pub fn ended(&self) -> bool {
        !matches!(
            self.state.as_str(),
            "PENDING"
                | "RUNNING"
                | "CONFIGURING"
                | "COMPLETING"
                | "REQUEUED"
                | "REQUEUE_FED"
                | "REQUEUE_HOLD"
                | "RESIZING"
                | "SUSPENDED"
                | "STAGE_OUT"
                | "SIGNALING"
                | "PREEMPTED"
        )
    }
}

/// The job's (or every task of an array's) state, from `scontrol show job -o ID`.
pub fn job_states(job: &str) -> Result<Vec<JobState>, SlurmError> {
    let out = slurm("scontrol", &["show", "job", "-o", job])?;
    Ok(out.lines().filter_map(parse_job_line).collect())
}

fn parse_job_line(line: &str) -> Option<JobState> {
    let field = |key: &str| {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
    };
    let id = match (field("ArrayJobId"), field("ArrayTaskId")) {
        (Some(a), Some(t)) => format!("{a}_{t}"),
        _ => field("JobId")?.to_string(),
    };
    let (code, signal) = field("ExitCode")
        .and_then(|c| c.split_once(':'))
        .map_or((0, 0), |(c, s)| {
            (c.parse().unwrap_or(0), s.parse().unwrap_or(0))
        });
    Some(JobState {
        id,
        state: field("JobState")?.to_string(),
        reason: field("Reason").unwrap_or("None").to_string(),
        exit_code: code,
        signal,
        restarts: field("Restarts").and_then(|r| r.parse().ok()).unwrap_or(0),
    })
}

/// Polls a job until Slurm is done with it; returns its last state.
pub fn wait_for(job: &str, poll: Duration) -> Result<JobState, SlurmError> {
    loop {
        let states = job_states(job)?;
        let Some(s) = states.first() else {
            // Slurm keeps an ended job's record for MinJobAge (300 s by default); polled
            // every half second, a missing record was removed some other way.
            return Err(SlurmError::Failed {
                command: format!("scontrol show job -o {job}"),
                status: "no record".into(),
                stderr: format!("Slurm has no record of job {job}"),
            });
        };
        if s.ended() {
            return Ok(s.clone());
        }
        std::thread::sleep(poll);
    }
}

/// `squeue` lines of the given jobs (id, state, reason), or None when squeue is not here.
pub fn queue(jobs: &[&str]) -> Option<String> {
    let list = jobs.join(",");
    slurm(
        "squeue",
        &["-h", "-t", "all", "-j", &list, "-o", "%i %T %r"],
    )
    .ok()
}

/// Writes `text` to `path` through a temporary name (a half-written script is never run).
pub fn write_file(path: &Path, text: &str) -> Result<(), SlurmError> {
    let io = |source| SlurmError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_keeps_plain_words_and_protects_the_rest() {
        assert_eq!(quote("seeds=6"), "seeds=6");
        assert_eq!(quote("/a/b.toml"), "/a/b.toml");
        assert_eq!(quote("a b"), "'a b'");
        assert_eq!(quote("it's"), "'it'\\''s'");
        assert_eq!(quote("$HOME"), "'$HOME'");
        assert_eq!(quote(""), "''");
    }

    #[test]
    fn scontrol_lines_parse() {
        let line = "JobId=12 ArrayJobId=10 ArrayTaskId=2 JobName=x JobState=FAILED Reason=NonZeroExitCode Dependency=(null) Requeue=1 Restarts=1 BatchFlag=1 ExitCode=3:0";
        let s = parse_job_line(line).unwrap();
        assert_eq!(s.id, "10_2");
        assert_eq!(
            (s.state.as_str(), s.exit_code, s.signal, s.restarts),
            ("FAILED", 3, 0, 1)
        );
        assert!(s.ended());
        let s = parse_job_line("JobId=7 JobName=m JobState=PENDING Reason=Dependency ExitCode=0:0")
            .unwrap();
        assert_eq!(s.id, "7");
        assert!(!s.ended());
    }

    #[test]
    fn run_folder_is_beside_the_store() {
        assert_eq!(
            run_dir(Path::new("runs/quick.sqlite")),
            PathBuf::from("runs/quick.slurm")
        );
    }
}
