//! Sweep progress on stderr: a progress bar with ETA, jobs by state, episodes per second and
//! what each worker is doing when stderr is a terminal; otherwise (a Slurm or CI log) plain
//! periodic lines with the same elapsed time and ETA.

use std::cell::{Cell, RefCell};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

use indoor_store::JobCounts;

pub struct Progress {
    bar: Option<ProgressBar>,
    start: Instant,
    /// Jobs finished (done or failed) before this start of the coordinator: the ETA
    /// counts only this start's pace, as the bar's does.
    finished_before: u64,
    episodes: Cell<u64>,
    last_line: Cell<Instant>,
    last: RefCell<String>,
}

/// Seconds between log lines when stderr is not a terminal.
const LOG_EVERY: Duration = Duration::from_secs(5);

impl Progress {
    pub fn new(total_jobs: u64, done_before: u64) -> Progress {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = ProgressBar::new(total_jobs);
            bar.set_style(
                ProgressStyle::with_template(
                    "{bar:30} {pos}/{len} jobs  {elapsed_precise} (ETA {eta})  {msg}",
                )
                .expect("a valid template"),
            );
            bar.set_position(done_before);
            bar.reset_eta();
            bar
        });
        Progress {
            bar,
            start: Instant::now(),
            finished_before: done_before,
            episodes: Cell::new(0),
            last_line: Cell::new(Instant::now() - LOG_EVERY),
            last: RefCell::new(String::new()),
        }
    }

    /// A line that stays (above the bar, or on its own).
    pub fn log(&self, line: &str) {
        match &self.bar {
            Some(bar) => bar.println(line),
            None => eprintln!("{line}"),
        }
    }

    pub fn job_done(&self, episodes: u64, _seconds: f64) {
        self.episodes.set(self.episodes.get() + episodes);
    }

    /// Episodes per second since this start of the coordinator.
    pub fn rate(&self) -> f64 {
        self.episodes.get() as f64 / self.start.elapsed().as_secs_f64().max(1e-9)
    }

    /// Redraws with the current counts and (worker, layout, seconds on the job) activity.
    pub fn update(&self, counts: JobCounts, activity: &[(String, String, f64)]) {
        let jobs = format!(
            "done {} leased {} pending {} failed {} | {:.0} episodes/s",
            counts.done,
            counts.leased,
            counts.pending,
            counts.failed,
            self.rate()
        );
        let workers: Vec<String> = activity
            .iter()
            .map(|(w, l, s)| format!("{w}:{l} {s:.0}s"))
            .collect();
        match &self.bar {
            Some(bar) => {
                bar.set_position(counts.done + counts.failed);
                bar.set_message(format!("{jobs} | {}", workers.join(" ")));
            }
            None => {
                let line = log_line(
                    self.start.elapsed().as_secs_f64(),
                    counts,
                    self.finished_before,
                    &jobs,
                );
                if self.last_line.get().elapsed() >= LOG_EVERY && *self.last.borrow() != line {
                    eprintln!("{line}");
                    self.last_line.set(Instant::now());
                    *self.last.borrow_mut() = line;
                }
            }
        }
    }

    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// A non-terminal progress line: `[elapsed] jobs D/T (P %), ETA E: <jobs>`. The ETA is the
/// time the remaining jobs take at this start's pace so far (jobs finished per second since
/// the coordinator started); unknown (`?`) until a job finished since then.
fn log_line(elapsed: f64, counts: JobCounts, finished_before: u64, jobs: &str) -> String {
    let total = counts.total();
    let finished = counts.done + counts.failed;
    let this_session = finished.saturating_sub(finished_before);
    let eta = if finished == total {
        clock(0.0)
    } else if this_session == 0 {
        "?".to_string()
    } else {
        clock(elapsed * (total - finished) as f64 / this_session as f64)
    };
    let percent = if total == 0 {
        100.0
    } else {
        100.0 * finished as f64 / total as f64
    };
    format!(
        "[{}] jobs {}/{} ({percent:.0} %), ETA {eta}: {jobs}",
        clock(elapsed),
        counts.done,
        total
    )
}

/// Seconds as h:mm:ss.
fn clock(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts(done: u64, failed: u64, leased: u64, pending: u64) -> JobCounts {
        JobCounts {
            pending,
            leased,
            done,
            failed,
        }
    }

    #[test]
    fn log_lines_carry_elapsed_time_and_eta_at_this_sessions_pace() {
        // 100 jobs, 40 finished before a resume, 20 more in this start's 600 s: the other
        // 40 take 1,200 s more.
        assert_eq!(
            log_line(600.0, counts(58, 2, 2, 38), 40, "x"),
            "[0:10:00] jobs 58/100 (60 %), ETA 0:20:00: x"
        );
        assert_eq!(
            log_line(3.4, counts(40, 0, 2, 58), 40, "x"),
            "[0:00:03] jobs 40/100 (40 %), ETA ?: x"
        );
        assert_eq!(
            log_line(7265.0, counts(100, 0, 0, 0), 0, "x"),
            "[2:01:05] jobs 100/100 (100 %), ETA 0:00:00: x"
        );
    }
}
