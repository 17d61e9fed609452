//! `indoor report [STORE] [--out DIR]`: the browsable report of a sweep's store (also written
//! at the end of `indoor run`): index.html, CSV tables, report.json.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::commands::StoreArgs;
use crate::report::from_store::write_for_store;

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
    let index = write_for_store(
        &args.store.path()?,
        args.out.clone(),
        args.claims.as_deref(),
    )?;
    say!("report: {}", index.display());
    Ok(())
}
