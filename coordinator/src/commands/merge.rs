//! `indoor merge OUT SHARD_STORE...`: one store from the stores of a sweep's shards, read by
//! `status`, `digest` and `report` like a single-machine store (same digest). The rules are
//! in `store/merge.rs`; exit 0, or 1 when the merged sweep has failed jobs (as `indoor run`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;

use indoor_core::exit::Exit;

use crate::sweep::config::sweep_id_of;
use indoor_store::{MergeOptions, merge_shards};

#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The merged store to write (refused if a file other than an earlier merge of the same
    /// sweep is there).
    #[arg(value_name = "OUT")]
    pub out: PathBuf,
    /// The shard stores, every shard of the sweep once (any order).
    #[arg(value_name = "SHARD_STORE", required_unless_present = "shard_list")]
    pub shards: Vec<PathBuf>,
    /// A file listing shard stores, one path a line (what `indoor slurm submit` writes for
    /// its merge job: more shards than a command line holds); added to SHARD_STORE....
    #[arg(long, value_name = "FILE")]
    pub shard_list: Option<PathBuf>,
    /// Merge even if some shards have pending or leased jobs (a partial result).
    #[arg(long)]
    pub allow_unfinished: bool,
}

/// The longest shard list read: 1,000,000 shards of 200-byte paths, read before any store is.
const MAX_SHARD_LIST_BYTES: u64 = 200 << 20;

/// The paths of a shard list file: one a line, blank lines skipped.
fn read_shard_list(path: &Path) -> Result<Vec<PathBuf>> {
    let meta = std::fs::metadata(path)
        .with_context(|| format!("--shard-list {}: cannot read it", path.display()))?;
    if !meta.is_file() {
        bail!("--shard-list {}: not a regular file", path.display());
    }
    if meta.len() > MAX_SHARD_LIST_BYTES {
        bail!(
            "--shard-list {}: {} bytes, more than the {} a list of shard stores can need",
            path.display(),
            meta.len(),
            MAX_SHARD_LIST_BYTES
        );
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("--shard-list {}: cannot read it as text", path.display()))?;
    let shards: Vec<PathBuf> = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(PathBuf::from)
        .collect();
    if shards.is_empty() {
        bail!("--shard-list {}: names no shard store", path.display());
    }
    Ok(shards)
}

pub fn execute(args: &MergeArgs) -> Result<Exit> {
    let out = args.out.clone();
    let mut shards = args.shards.clone();
    if let Some(list) = &args.shard_list {
        shards.extend(read_shard_list(list)?);
    }
    let summary = merge_shards(
        &args.out,
        &shards,
        &MergeOptions {
            allow_unfinished: args.allow_unfinished,
        },
        &|fingerprint| sweep_id_of(fingerprint, &out),
    )?;
    if !summary.mixed_builds.is_empty() {
        eprintln!(
            "warning: the shards were written by different builds: {}; their results were merged as they are",
            summary.mixed_builds.join("; ")
        );
    }
    let c = summary.counts;
    eprintln!(
        "merged {} shards into {}{}: {} jobs, {} done, {} failed, {} left",
        summary.shards,
        args.out.display(),
        if summary.replaced {
            " (replacing an earlier merge)"
        } else {
            ""
        },
        c.total(),
        c.done,
        c.failed,
        c.pending + c.leased
    );
    say!("{}", summary.digest);
    if c.failed > 0 {
        eprintln!(
            "{} jobs failed; `indoor status {}` shows why",
            c.failed,
            args.out.display()
        );
        return Ok(Exit::JobsFailed);
    }
    Ok(Exit::Success)
}
