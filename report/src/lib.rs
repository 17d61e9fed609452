//! The report of a sweep (issue 5, SPEC 6): one self-contained HTML page with inline SVG
//! figures, the tables as CSV, and everything as JSON, written from an [`Analysis`] that
//! `indoor_core::analysis::analyse` computed. This module computes no statistics of its own: it
//! lays out the numbers of the analysis (the only arithmetic is the mean and SEM of the
//! final scores it shows next to the tests, and the G - L gap of the scatter plots).
//!
//! See docs/report.md for what each figure and column means.

pub mod csv;
mod figures;
mod fmt;
pub mod from_store;
mod html;
mod png;
mod robustness;
mod svg;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Serialize;

use indoor_core::analysis::Analysis;
use indoor_core::claims::ClaimRow;
use indoor_core::plan::Sweep;

/// Version of report.json's layout (2: one analysis per variant set, and the claims; 3: each
/// analysis in its own file, `analysis-NAME.json`, compact, grids as strings of codes).
pub const REPORT_SCHEMA: u32 = 3;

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

/// What report.json holds: everything but the analyses, which are files of their own (one per
/// variant set, [`analysis_file`]): a sweep of many sets, or many seeds, need not be read (or
/// written) whole to find one number.
#[derive(Serialize)]
struct ReportJson<'a> {
    schema: u32,
    info: &'a ReportInfo,
    sweep: &'a Sweep,
    /// One per variant set, in the sweep's order (of the reference hyper-parameter set, when
    /// the sweep names sets).
    analyses: Vec<AnalysisEntry<'a>>,
    claims: &'a [ClaimRow],
}

#[derive(Serialize)]
struct AnalysisEntry<'a> {
    fidelity: &'a str,
    /// The file (beside report.json) that holds the set's `Analysis`.
    file: String,
    /// The set's page.
    page: String,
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

/// The JSON file of a variant set's analysis: `analysis-NAME.json` (commas become `+`).
pub fn analysis_file(name: &str) -> String {
    format!("analysis-{}.json", name.replace(',', "+"))
}

/// The analyses a report shows in full: every analysis of a sweep without hyper-parameter
/// sets, else those of its reference set ([`Sweep::reference_hyper_set`]), one per variant
/// set. The other sets' cells are in summary.csv and the robustness map.
pub fn shown<'a>(sweep: &Sweep, analyses: &'a [Analysis]) -> Vec<&'a Analysis> {
    let reference = sweep
        .reference_hyper_set()
        .map(|i| sweep.hyper_sets[i].name.as_str());
    analyses
        .iter()
        .filter(|a| a.hyper.as_deref() == reference)
        .collect()
}

/// Writes the report as the folder `out_dir` and returns the path of `index.html`: one page per
/// variant set (the first is `index.html`, which also holds the claims table), `summary.csv`,
/// `curves.csv`, `exploration.csv` (every set, with a `fidelity` column), `claims.csv`,
/// `report.json` and one `analysis-NAME.json` per set. A sweep with hyper-parameter sets shows
/// its reference set so ([`shown`]); summary.csv holds every set's cells (a `hyper` column),
/// `robustness.csv` every claim's status under every set, and the index page the robustness
/// map. All or nothing ([`replace_folder`]): a
/// previous report there stays whole until the new one is complete, and a failure (a full
/// disk) leaves it as it was. Files are written one at a time, each dropped from memory once
/// on disk (the JSON is encoded straight into its file).
pub fn write_report(
    sweep: &Sweep,
    analyses: &[Analysis],
    claims: &[ClaimRow],
    info: &ReportInfo,
    out_dir: &Path,
) -> Result<PathBuf> {
    let shown = shown(sweep, analyses);
    anyhow::ensure!(!shown.is_empty(), "a report needs at least one analysis");
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create the report directory {}", out_dir.display()))?;
    let sets: Vec<(String, String)> = shown
        .iter()
        .enumerate()
        .map(|(i, a)| (a.fidelity.clone(), page_file(i, &a.fidelity)))
        .collect();
    replace_folder(out_dir, |folder| {
        folder.text("summary.csv", &csv::summary(analyses.iter()))?;
        folder.text("curves.csv", &csv::curves(sweep, shown.iter().copied()))?;
        folder.text("exploration.csv", &csv::exploration(shown.iter().copied()))?;
        folder.text("claims.csv", &csv::claims(sweep, claims))?;
        if !sweep.hyper_sets.is_empty() {
            folder.text("robustness.csv", &csv::robustness(sweep, claims))?;
        }
        let entries = shown
            .iter()
            .zip(&sets)
            .map(|(a, (name, page))| AnalysisEntry {
                fidelity: &a.fidelity,
                file: analysis_file(name),
                page: page.clone(),
            })
            .collect();
        folder.json(
            "report.json",
            &ReportJson {
                schema: REPORT_SCHEMA,
                info,
                sweep,
                analyses: entries,
                claims,
            },
        )?;
        for (i, analysis) in shown.iter().enumerate() {
            folder.json(&analysis_file(&analysis.fidelity), analysis)?;
            let ctx = html::PageContext {
                sets: &sets,
                current: i,
                claims: if i == 0 { claims } else { &[] },
                analyses,
            };
            folder.text(&sets[i].1, &html::page(sweep, analysis, info, &ctx))?;
        }
        Ok(())
    })?;
    Ok(out_dir.join("index.html"))
}

/// The new report's folder while it is written: each file goes in whole and fsynced.
struct Folder<'a> {
    tmp: &'a Path,
    out: &'a Path,
}

impl Folder<'_> {
    fn write(
        &self,
        file: &str,
        f: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
    ) -> Result<()> {
        use std::io::Write;
        std::fs::File::create(self.tmp.join(file))
            .and_then(|file| {
                let mut w = std::io::BufWriter::with_capacity(1 << 16, file);
                f(&mut w)?;
                w.flush()?;
                w.get_ref().sync_all()
            })
            .with_context(|| format!("cannot write {}", self.out.join(file).display()))
    }

    fn text(&self, file: &str, text: &str) -> Result<()> {
        self.write(file, |w| std::io::Write::write_all(w, text.as_bytes()))
    }

    /// `value` as compact JSON, encoded into the file as it goes.
    fn json(&self, file: &str, value: &impl Serialize) -> Result<()> {
        self.write(file, |w| {
            serde_json::to_writer(&mut *w, value).map_err(std::io::Error::other)?;
            std::io::Write::write_all(w, b"\n")
        })
    }
}

/// Whether a file name is one a report writes (or an older indoor's `NAME.tmp` leftover of
/// one): only a folder of such files is replaced.
fn is_report_file(name: &str) -> bool {
    let name = name.strip_suffix(".tmp").unwrap_or(name);
    matches!(
        name,
        "index.html"
            | "summary.csv"
            | "curves.csv"
            | "exploration.csv"
            | "claims.csv"
            | "robustness.csv"
            | "report.json"
    ) || (name.starts_with("fidelity-") && name.ends_with(".html"))
        || (name.starts_with("analysis-") && name.ends_with(".json"))
}

/// Makes `out` the folder of the files `fill` writes, all or nothing. They are written (and
/// fsynced) into a fresh folder beside it, `.NAME.report-PID-...`; only when all are there is it renamed to
/// `out`, the previous report first moved aside (`.NAME.replaced-PID-...`) and then removed.
/// A failure while writing (a full disk) removes the new folder and leaves the old report
/// as it was. A kill leaves at worst those two folders, each whole (and between the two
/// renames no `out`): the next report removes them once their writer is dead. An existing
/// `out` that holds anything but a report's files is refused untouched: it is the user's.
fn replace_folder(out: &Path, fill: impl FnOnce(&Folder) -> Result<()>) -> Result<()> {
    use std::fs;
    let exists = match fs::symlink_metadata(out) {
        Ok(m) if m.is_dir() => true,
        Ok(_) => anyhow::bail!(
            "cannot write the report as {}: a file of that name is in the way",
            out.display()
        ),
        // Missing, or a path through a file: the parent's creation below says which.
        Err(_) => false,
    };
    if exists {
        let entries = fs::read_dir(out)
            .with_context(|| format!("cannot read the report directory {}", out.display()))?;
        for e in entries {
            let e =
                e.with_context(|| format!("cannot read the report directory {}", out.display()))?;
            let name = e.file_name().to_string_lossy().into_owned();
            if !(e.file_type().is_ok_and(|t| t.is_file()) && is_report_file(&name)) {
                anyhow::bail!(
                    "the report directory {} holds {name}, which is not part of a report; the folder is replaced whole, so name an empty or new one with --out",
                    out.display()
                );
            }
        }
    }
    let Some(name) = out.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        anyhow::bail!("cannot write a report as {}: name a folder", out.display());
    };
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&parent)
        .with_context(|| format!("cannot create the report directory {}", parent.display()))?;
    indoor_store::leftovers::remove_dead(out, &["report", "replaced"]);
    let tmp = parent.join(indoor_store::leftovers::temp_name(&name, "report"));
    fs::create_dir(&tmp)
        .with_context(|| format!("cannot create the report directory {}", tmp.display()))?;
    let written = fill(&Folder { tmp: &tmp, out });
    let sync = |dir: &Path| fs::File::open(dir).and_then(|d| d.sync_all());
    let moved = written.and_then(|()| {
        sync(&tmp).with_context(|| format!("cannot write {}", out.display()))?;
        if !exists {
            return fs::rename(&tmp, out)
                .with_context(|| format!("cannot move the new report to {}", out.display()));
        }
        let aside = parent.join(indoor_store::leftovers::temp_name(&name, "replaced"));
        fs::rename(out, &aside)
            .with_context(|| format!("cannot move the old report {} aside", out.display()))?;
        if let Err(e) = fs::rename(&tmp, out) {
            // Put the old one back: the user keeps a whole report.
            let _ = fs::rename(&aside, out);
            return Err(e)
                .with_context(|| format!("cannot move the new report to {}", out.display()));
        }
        // The new report is in place; the old one is only a leftover now.
        let _ = fs::remove_dir_all(&aside);
        Ok(())
    });
    if let Err(e) = moved {
        let _ = fs::remove_dir_all(&tmp);
        return Err(e);
    }
    let _ = sync(&parent);
    Ok(())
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
