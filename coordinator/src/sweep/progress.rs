//! Sweep progress on stderr: a progress bar with ETA, jobs by state, episodes per second and
//! what each worker is doing when stderr is a terminal; plain periodic log lines otherwise.

use std::cell::{Cell, RefCell};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

use crate::store::JobCounts;

pub struct Progress {
    bar: Option<ProgressBar>,
    start: Instant,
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

    /// Episodes per second since this session started.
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
                let line = format!(
                    "[{:>6.1}s] jobs {}/{}: {jobs}",
                    self.start.elapsed().as_secs_f64(),
                    counts.done,
                    counts.total()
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
