//! The log of refused requests, rate-limited. A client that sends bad frames can send
//! thousands a second; each refusal is answered, but only the first few of each client are
//! logged in full, the rest are counted and summed up every [`SUMMARY_EVERY`], and the total
//! is logged at the end.

use std::collections::{BTreeSet, HashMap};
use std::time::{Duration, Instant};

/// Refusals of one client logged in full; later ones are only counted.
pub const LOGGED_PER_CLIENT: u32 = 3;

/// How often the count of refusals not logged is logged.
pub const SUMMARY_EVERY: Duration = Duration::from_secs(10);

/// What to log about refused requests (the lines are returned; the caller prints them).
#[derive(Debug)]
pub struct RefusalLog {
    logged: HashMap<String, u32>,
    /// Refusals not logged since the last summary, and from which clients.
    quiet: u64,
    quiet_clients: BTreeSet<String>,
    last_summary: Instant,
    total: u64,
    total_logged: u64,
}

impl RefusalLog {
    pub fn new(now: Instant) -> RefusalLog {
        RefusalLog {
            logged: HashMap::new(),
            quiet: 0,
            quiet_clients: BTreeSet::new(),
            last_summary: now,
            total: 0,
            total_logged: 0,
        }
    }

    /// One refused request from `client`: the line to log, if it is among the client's first
    /// [`LOGGED_PER_CLIENT`] (the text is only made then).
    pub fn refused(&mut self, client: &str, line: impl FnOnce() -> String) -> Option<String> {
        self.total += 1;
        let n = self.logged.entry(client.to_string()).or_insert(0);
        *n += 1;
        if *n <= LOGGED_PER_CLIENT {
            self.total_logged += 1;
            let mut line = line();
            if *n == LOGGED_PER_CLIENT {
                line.push_str(" (further refusals of this client are counted, not logged)");
            }
            Some(line)
        } else {
            self.quiet += 1;
            self.quiet_clients.insert(client.to_string());
            None
        }
    }

    /// The count of refusals not logged since the last summary, once [`SUMMARY_EVERY`] has
    /// passed and there are any.
    pub fn summary(&mut self, now: Instant) -> Option<String> {
        if self.quiet == 0 || now.duration_since(self.last_summary) < SUMMARY_EVERY {
            return None;
        }
        let line = format!(
            "{} more requests refused from {} client(s) in the last {:.0} s",
            self.quiet,
            self.quiet_clients.len(),
            now.duration_since(self.last_summary).as_secs_f64()
        );
        self.quiet = 0;
        self.quiet_clients.clear();
        self.last_summary = now;
        Some(line)
    }

    /// The total at the end, if anything was refused.
    pub fn total(&self) -> Option<String> {
        (self.total > 0).then(|| {
            format!(
                "{} requests refused in all ({} logged)",
                self.total, self.total_logged
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flood_is_logged_a_few_times_then_counted() {
        let t0 = Instant::now();
        let mut log = RefusalLog::new(t0);
        let lines: Vec<String> = (0..1000)
            .filter_map(|i| log.refused("a", || format!("bad frame {i}")))
            .collect();
        assert_eq!(lines.len(), LOGGED_PER_CLIENT as usize);
        assert!(lines[2].ends_with("counted, not logged)"), "{lines:?}");
        // Another client gets its own first lines.
        assert!(log.refused("b", || "b's frame".into()).is_some());
        assert_eq!(log.summary(t0 + Duration::from_secs(1)), None, "not yet");
        let summary = log.summary(t0 + SUMMARY_EVERY).unwrap();
        assert!(
            summary.starts_with("997 more requests refused from 1 client(s)"),
            "{summary}"
        );
        assert_eq!(log.summary(t0 + SUMMARY_EVERY * 3), None, "nothing new");
        assert_eq!(
            log.total().unwrap(),
            "1001 requests refused in all (4 logged)"
        );
    }

    #[test]
    fn nothing_refused_logs_nothing() {
        let t0 = Instant::now();
        let mut log = RefusalLog::new(t0);
        assert_eq!(log.summary(t0 + SUMMARY_EVERY * 2), None);
        assert_eq!(log.total(), None);
    }
}
