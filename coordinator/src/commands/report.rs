//! `indoor report [STORE] [--out DIR]`: the browsable report of a sweep's store (also written
//! at the end of `indoor run`): index.html, CSV tables, report.json.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use indoor_core::plan::Claim;
use indoor_report::from_store::write_for_store;
use indoor_store::SweepInfo;

use crate::commands::StoreArgs;
use crate::sweep::config::parse_sweep_file;

#[derive(Debug, Args)]
pub struct ReportArgs {
    #[command(flatten)]
    pub store: StoreArgs,
    /// Output folder (default: next to the store, `<store name>-report`).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Check the claims (`[[claim]]`) of this sweep file instead of the stored sweep's.
    #[arg(long, value_name = "SWEEP_FILE")]
    pub claims: Option<PathBuf>,
}

pub fn execute(args: &ReportArgs) -> Result<()> {
    let claims = args.claims.as_deref().map(claims_of).transpose()?;
    let index = write_for_store(&args.store.path()?, args.out.clone(), claims, reparse)?;
    say!("report: {}", index.display());
    Ok(())
}

/// The `[[claim]]` entries of a sweep file.
fn claims_of(file: &Path) -> Result<Vec<Claim>> {
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("cannot read the claims file {}", file.display()))?;
    Ok(parse_sweep_file(file, &text, &[])
        .with_context(|| format!("reading the claims of {}", file.display()))?
        .claims)
}

/// The sweep of a store made before stores kept it resolved: its sweep file's text and
/// overrides as stored, with the layouts resolved again (relative to the sweep file's folder).
pub fn reparse(info: &SweepInfo) -> Result<indoor_core::plan::Sweep> {
    parse_sweep_file(
        Path::new(&info.config_path),
        &info.config_text,
        &info.overrides,
    )
}
