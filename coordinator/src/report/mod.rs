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
mod html;
mod svg;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Serialize;

use indoor::analysis::Analysis;
use indoor::plan::Sweep;

/// Version of report.json's layout.
pub const REPORT_SCHEMA: u32 = 1;

/// What the report says about where its numbers come from; the caller (which knows the
/// store) fills it in.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ReportInfo {
    /// The sweep's identity (e.g. its fingerprint, or a name).
    pub sweep_id: String,
    /// Where the results were read from.
    pub store: String,
    pub jobs_done: usize,
    pub jobs_total: usize,
    /// When the report was made, as the caller wants it shown.
    pub generated_at: String,
    /// Anything else worth citing (program version, git commit, sweep file, command line),
    /// as (what, value) pairs; shown in the page's header table in this order.
    pub provenance: Vec<(String, String)>,
}

/// What report.json holds.
#[derive(Serialize)]
struct ReportJson<'a> {
    schema: u32,
    info: &'a ReportInfo,
    sweep: &'a Sweep,
    analysis: &'a Analysis,
}

/// Writes `index.html`, `summary.csv`, `curves.csv`, `exploration.csv` and `report.json`
/// into `out_dir` (created if missing) and returns the path of `index.html`. Each file is
/// written to a temporary name first and renamed, so a reader never sees half a file.
pub fn write_report(
    sweep: &Sweep,
    analysis: &Analysis,
    info: &ReportInfo,
    out_dir: &Path,
) -> Result<PathBuf> {
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create the report directory {}", out_dir.display()))?;
    let json = serde_json::to_string_pretty(&ReportJson {
        schema: REPORT_SCHEMA,
        info,
        sweep,
        analysis,
    })
    .context("cannot encode report.json")?;
    let files = [
        ("summary.csv", csv::summary(analysis)),
        ("curves.csv", csv::curves(sweep, analysis)),
        ("exploration.csv", csv::exploration(analysis)),
        ("report.json", json),
        ("index.html", html::page(sweep, analysis, info)),
    ];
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
