//! `indoor merge OUT SHARD_STORE...`: one store from the stores of a sweep's shards, read by
//! `status`, `digest` and `report` like a single-machine store (same digest). The rules are
//! in `store/merge.rs`; exit 0, or 1 when the merged sweep has failed jobs (as `indoor run`).

use std::path::PathBuf;

use anyhow::Result;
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
    #[arg(value_name = "SHARD_STORE", required = true)]
    pub shards: Vec<PathBuf>,
    /// Merge even if some shards have pending or leased jobs (a partial result).
    #[arg(long)]
    pub allow_unfinished: bool,
}

pub fn execute(args: &MergeArgs) -> Result<Exit> {
    let out = args.out.clone();
    let summary = merge_shards(
        &args.out,
        &args.shards,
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
