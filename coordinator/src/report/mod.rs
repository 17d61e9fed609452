//! The report of a sweep (issue 5, SPEC 6): one self-contained HTML page with inline SVG
//! figures, the tables as CSV, and everything as JSON, written from an [`Analysis`] that
//! `indoor::analysis::analyse` computed. This module computes no statistics of its own: it
//! lays out the numbers of the analysis (the only arithmetic is the mean and SEM of the
//! final scores it shows next to the tests, and the G - L gap of the scatter plots).
//!
//! See docs/report.md for what each figure and column means.

mod csv;
mod figures;
mod fmt;
pub mod from_store;
mod html;
mod svg;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Serialize;

use indoor::analysis::Analysis;
use indoor::claims::ClaimRow;
use indoor::plan::Sweep;

/// Version of report.json's layout (2: one analysis per variant set, and the claims).
pub const REPORT_SCHEMA: u32 = 2;

/// What the report says about where its numbers come from; the caller (which knows the
/// store) fills it in.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ReportInfo {
    /// The sweep's identity (e.g. its fingerprint, or a name).
    pub sweep_id: String,
    /// Where the results were read from.
    pub store: String,
    pub jobs_done: u64,
    pub jobs_total: u64,
    /// When the report was made, as the caller wants it shown (e.g. [`now_utc`]).
    pub generated_at: String,
    /// Anything else worth citing (sweep file and overrides, git commit, host, versions),
    /// shown as given in the page's header.
    pub provenance: String,
}

/// The current time as `YYYY-MM-DD HH:MM:SS UTC`.
pub fn now_utc() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    utc(secs)
}

/// Seconds since the Unix epoch as `YYYY-MM-DD HH:MM:SS UTC` (proleptic Gregorian).
fn utc(secs: u64) -> String {
    let (days, rest) = (secs / 86_400, secs % 86_400);
    // Howard Hinnant's civil_from_days.
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02} UTC",
        rest / 3600,
        rest % 3600 / 60,
        rest % 60
    )
}

/// What report.json holds.
#[derive(Serialize)]
struct ReportJson<'a> {
    schema: u32,
    info: &'a ReportInfo,
    sweep: &'a Sweep,
    /// One per variant set, in the sweep's order.
    analyses: &'a [Analysis],
    claims: &'a [ClaimRow],
}

/// The page of a variant set: `index.html` for the first, `fidelity-NAME.html` for the others
/// (commas of a variant list become `+`).
pub fn page_file(set: usize, name: &str) -> String {
    if set == 0 {
        "index.html".into()
    } else {
        format!("fidelity-{}.html", name.replace(',', "+"))
    }
}

/// Writes the report into `out_dir` (created if missing) and returns the path of
/// `index.html`: one page per variant set (the first is `index.html`, which also holds the
/// claims table), `summary.csv`, `curves.csv`, `exploration.csv` (every set, with a
/// `fidelity` column), `claims.csv` and `report.json`. Each file is written to a temporary
/// name first and renamed, so a reader never sees half a file.
pub fn write_report(
    sweep: &Sweep,
    analyses: &[Analysis],
    claims: &[ClaimRow],
    info: &ReportInfo,
    out_dir: &Path,
) -> Result<PathBuf> {
    anyhow::ensure!(!analyses.is_empty(), "a report needs at least one analysis");
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create the report directory {}", out_dir.display()))?;
    let json = serde_json::to_string_pretty(&ReportJson {
        schema: REPORT_SCHEMA,
        info,
        sweep,
        analyses,
        claims,
    })
    .context("cannot encode report.json")?;
    let mut files = vec![
        ("summary.csv".to_string(), csv::summary(analyses)),
        ("curves.csv".to_string(), csv::curves(sweep, analyses)),
        ("exploration.csv".to_string(), csv::exploration(analyses)),
        ("claims.csv".to_string(), csv::claims(claims)),
        ("report.json".to_string(), json),
    ];
    let sets: Vec<(String, String)> = analyses
        .iter()
        .enumerate()
        .map(|(i, a)| (a.fidelity.clone(), page_file(i, &a.fidelity)))
        .collect();
    for (i, analysis) in analyses.iter().enumerate() {
        let ctx = html::PageContext {
            sets: &sets,
            current: i,
            claims: if i == 0 { claims } else { &[] },
        };
        files.push((sets[i].1.clone(), html::page(sweep, analysis, info, &ctx)));
    }
    for (name, text) in &files {
        write_atomically(&out_dir.join(name), text.as_bytes())?;
    }
    Ok(out_dir.join("index.html"))
}

fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| {
        let _ = std::fs::remove_file(&tmp);
        format!("cannot move {} to {}", tmp.display(), path.display())
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_dates() {
        assert_eq!(super::utc(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(super::utc(951_782_400), "2000-02-29 00:00:00 UTC");
        assert_eq!(super::utc(1_735_689_599), "2024-12-31 23:59:59 UTC");
        assert_eq!(super::utc(4_107_542_400), "2100-03-01 00:00:00 UTC");
        assert!(super::now_utc().ends_with(" UTC"));
    }
}
