//! The report of a sweep's store: read the sweep as it was run and its results, analyse them,
//! write the report. Used by `indoor report` and at the end of `indoor run`; works on a partial
//! sweep. The sweep comes from the store itself (`meta.sweep`), so the report needs neither the
//! sweep file nor its layout files, nor a particular working folder; stores made before it was
//! recorded fall back to re-reading the stored config text (layouts resolved again, checked
//! by the fingerprint).

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use indoor_core::analysis::{self, RunRecord};

use indoor_core::plan::Claim;
use indoor_core::plan::Sweep;
use indoor_store::{Store, SweepInfo};

use crate::{ReportInfo, now_utc, write_report};

/// The report's default folder: `runs/quick.sqlite` → `runs/quick-report`.
pub fn default_out(store: &Path) -> PathBuf {
    let stem = store
        .file_stem()
        .map_or("sweep".into(), |s| s.to_string_lossy().to_string());
    store.with_file_name(format!("{stem}-report"))
}

/// Reads the store, analyses it and writes the report; returns the path of index.html.
///
/// `claims`, when given, replace the stored sweep's (claims change no result, only how the
/// report reads them: a store made before its sweep file declared claims can be checked
/// against them). `reparse` gives the sweep of a store made before stores kept it resolved:
/// it parses the sweep file's text and overrides as stored (`SweepInfo::config_text`),
/// resolving its layouts again, which is the caller's business (files); the fingerprint then
/// proves that they did not change.
pub fn write_for_store(
    store_path: &Path,
    out: Option<PathBuf>,
    claims: Option<Vec<Claim>>,
    reparse: impl FnOnce(&SweepInfo) -> Result<Sweep>,
) -> Result<PathBuf> {
    let store = Store::open_read_only(store_path)?;
    let Analysed {
        sweep,
        info,
        analyses,
        claims,
    } = analyse_store(&store, store_path, claims, reparse)?;
    let counts = store.counts()?;
    let out = out.unwrap_or_else(|| default_out(store_path));
    let report_info = ReportInfo {
        sweep_id: info.sweep_id.clone(),
        store: store_path.display().to_string(),
        jobs_done: counts.done,
        jobs_total: counts.total(),
        generated_at: now_utc(),
        provenance: format!(
            "config {}{}; git {}; host {}; {}",
            info.config_path,
            if info.overrides.is_empty() {
                String::new()
            } else {
                format!(" with --set {}", info.overrides.join(" "))
            },
            info.git_commit.as_deref().unwrap_or("unknown"),
            info.host,
            info.versions
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    write_report(&sweep, &analyses, &claims, &report_info, &out)
}

/// A store's sweep analysed: what the report shows, before any of it is written.
pub struct Analysed {
    pub sweep: Sweep,
    pub info: SweepInfo,
    /// One analysis per variant set of the sweep and, with hyper-parameter sets, per set
    /// within each ([`analysis::analyse_all`]'s order).
    pub analyses: Vec<analysis::Analysis>,
    pub claims: Vec<indoor_core::claims::ClaimRow>,
}

/// Reads and analyses an open store as [`write_for_store`] does (`claims` and `reparse` as
/// there), without writing anything: for readers of a store's tables other than the report
/// (the Python package's `Store.summary()`).
pub fn analyse_store(
    store: &Store,
    store_path: &Path,
    claims: Option<Vec<Claim>>,
    reparse: impl FnOnce(&SweepInfo) -> Result<Sweep>,
) -> Result<Analysed> {
    let info = store.sweep_info()?;
    let mut sweep = match store.stored_sweep()? {
        Some(sweep) => sweep,
        None => reparse(&info)
            .with_context(|| format!("re-reading the sweep stored in {}", store_path.display()))?,
    };
    if sweep.fingerprint() != info.fingerprint {
        bail!(
            "the layouts of the sweep in {} changed since it ran (fingerprint {} now, {} then)",
            store_path.display(),
            sweep.fingerprint(),
            info.fingerprint
        );
    }
    if let Some(claims) = claims {
        sweep.claims = claims;
    }
    if store.done_runs()? == 0 {
        bail!(
            "the store {} has no results yet: nothing to report",
            store_path.display()
        );
    }
    // R*, the optimal returns of the targets (regret): the sweep keeps them in the store
    // (`meta.optimal_returns`). A store without them (an older indoor's, an interrupted first
    // `indoor run`'s) has them solved here, on threads of their own while the runs are read and
    // analysed: its dynamic programming is then most of the report's work and needs no run.
    //
    // The runs are read one group of layouts at a time (a store's jobs are by layout; only a
    // few groups' runs are in memory, whatever the size of the sweep), on this thread, which
    // holds the store, while another analyses the group read before: reading is most of the
    // work once R* is kept, and one SQLite connection reads on one thread. Every variant set
    // reads the runs again, from the same verified snapshot of the store, and waits for R*
    // only once its cells are done.
    let options = analysis::Options::default();
    let groups = analysis::layout_groups(&sweep);
    let members: Vec<Vec<usize>> = groups.iter().map(|(_, m)| m.clone()).collect();
    let kept = store.optimal_returns(&info.fingerprint)?;
    let analyses = std::thread::scope(|scope| -> Result<Vec<analysis::Analysis>> {
        // One group read ahead of the analysis, at most.
        let (send, receive) = std::sync::mpsc::sync_channel::<(usize, Vec<RunRecord>)>(1);
        let (sweep, members) = (&sweep, &members);
        let analysing = scope.spawn(move || -> Result<Vec<analysis::Analysis>> {
            let computing =
                std::cell::RefCell::new(kept.is_none().then(|| {
                    scope.spawn(move || analysis::OptimalReturns::of_sweep(sweep, options))
                }));
            let optimal = std::cell::OnceCell::new();
            if let Some(kept) = kept {
                let _ = optimal.set(kept);
            }
            let wait = || -> Result<&analysis::OptimalReturns> {
                if optimal.get().is_none() {
                    let thread = computing.borrow_mut().take().expect("joined once");
                    let stars = thread
                        .join()
                        .unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
                    let _ = optimal.set(stars);
                }
                Ok(optimal.get().expect("set above"))
            };
            let mut analyses = Vec::new();
            for &fidelity in &sweep.fidelities {
                analyses.extend(analysis::analyse_in_groups(
                    sweep,
                    fidelity,
                    options,
                    wait,
                    members,
                    |g| {
                        // The reader sends the groups in the order they are asked for; it
                        // stops early only on an error, which it returns itself.
                        let (read, runs) = receive
                            .recv()
                            .map_err(|_| anyhow::anyhow!("the reading of the store stopped"))?;
                        assert_eq!(read, g, "the groups are read in the analysis' order");
                        Ok::<_, anyhow::Error>(Cow::Owned(runs))
                    },
                )?);
            }
            Ok(analyses)
        });
        let read = store.read_verified(|verified| -> Result<()> {
            for _ in &sweep.fidelities {
                for (g, (layouts, _)) in groups.iter().enumerate() {
                    let mut runs: Vec<RunRecord> = Vec::new();
                    verified.for_each_record(Some(layouts), |r| {
                        runs.push(r);
                        Ok(())
                    })?;
                    if send.send((g, runs)).is_err() {
                        // The analysis stopped: its error says why.
                        return Ok(());
                    }
                }
            }
            Ok(())
        });
        drop(send);
        let analysed = analysing
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        // A reading error first: the analysis then saw only the reading stop.
        read?;
        analysed
    })?;
    let claims = indoor_core::claims::check_all(&sweep, &analyses);
    Ok(Analysed {
        sweep,
        info,
        analyses,
        claims,
    })
}
