//! `indoor status [STORE]`: a sweep's progress from its store (while it runs or after): jobs by
//! state, leases, failures; `--check` also checks the database file for damage, every done
//! job's results against their checksum (naming the damaged jobs; exit 2 if there are any),
//! their values against what the sweep implies, and the kept R* against its checksum and the
//! rewards' bounds (exit 2, naming what does not fit).

use anyhow::Result;
use clap::Args;

use crate::commands::StoreArgs;
use indoor_store::{Access, Store, StoreError};

#[derive(Debug, Args)]
pub struct StatusArgs {
    #[command(flatten)]
    pub store: StoreArgs,
    /// Also check the whole database file for damage (SQLite integrity check) and every done
    /// job's results against their checksum.
    #[arg(long)]
    pub check: bool,
}

pub fn execute(args: &StatusArgs) -> Result<()> {
    let path = args.store.path()?;
    let store = Store::open_read_only(&path)?;
    if store.access() == Access::Immutable {
        say!(
            "opened   read-only medium: the store's folder cannot be written, so it was read immutable (nothing written beside it)"
        );
    }
    if store.schema_version() < 2 {
        say!(
            "schema   version {} (made by an older indoor, before result checksums): its results cannot be verified",
            store.schema_version()
        );
    }
    if args.check {
        store.check_integrity()?;
        say!("integrity ok");
        let check = store.verify_results()?;
        if !check.checksums {
            say!(
                "checksums none in a version {} store: results not verified",
                store.schema_version()
            );
        } else if check.damaged.is_empty() {
            say!(
                "checksums ok: the results of {} done jobs match",
                check.verified
            );
        } else {
            for d in &check.damaged {
                say!(
                    "  damaged {}{}: {}",
                    d.job_id,
                    if d.layout.is_empty() {
                        String::new()
                    } else {
                        format!(" ({})", d.layout)
                    },
                    d.reason
                );
            }
            return Err(StoreError::Damaged {
                path,
                jobs: check.damaged.into_iter().map(|d| d.job_id).collect(),
                shard: store.shard_info()?.map(|i| i.shard),
            }
            .into());
        }
        let runs = store.check_values()?;
        say!("values   ok: the {runs} stored runs fit their jobs and the sweep");
        match store.optimal_returns(&store.sweep_info()?.fingerprint) {
            Ok(Some(kept)) => say!(
                "optimal  ok: {} kept R* values match their checksum and bounds",
                kept.entries().len()
            ),
            Ok(None) => say!("optimal  none kept for this sweep (the report solves R*)"),
            Err(e) => {
                say!("  damaged meta.optimal_returns");
                return Err(e.into());
            }
        }
    }
    let info = store.sweep_info()?;
    let counts = store.counts()?;
    say!("store    {}", path.display());
    say!(
        "sweep    {} from {} (fingerprint {})",
        info.sweep_id,
        info.config_path,
        info.fingerprint
    );
    let sets: Vec<&str> = info
        .flat
        .iter()
        .filter(|(k, _)| k.starts_with("fidelities["))
        .map(|(_, v)| v.trim_matches('"'))
        .collect();
    say!(
        "variants {}",
        if sets.is_empty() {
            "exact".to_string()
        } else {
            sets.join(" | ")
        }
    );
    // The hyper-parameter sets, in the file's order (the flat keys sort `[10]` before `[2]`).
    let mut hyper: Vec<(usize, &str)> = info
        .flat
        .iter()
        .filter_map(|(k, v)| {
            let index = k.strip_prefix("hyper_sets[")?.strip_suffix("].name")?;
            Some((index.parse().ok()?, v.trim_matches('"')))
        })
        .collect();
    hyper.sort_unstable();
    if !hyper.is_empty() {
        const SHOWN: usize = 6;
        let names: Vec<&str> = hyper.iter().take(SHOWN).map(|(_, n)| *n).collect();
        say!(
            "hyper    {} sets: {}{}",
            hyper.len(),
            names.join(" | "),
            if hyper.len() > SHOWN {
                format!(" | ... {} more", hyper.len() - SHOWN)
            } else {
                String::new()
            }
        );
    }
    if let Some(shard) = store.shard_info()? {
        say!(
            "shard    {} ({} of the sweep's {} jobs)",
            shard.shard,
            shard.shard_jobs,
            shard.plan_jobs
        );
    }
    if let Some(merged) = store.meta("merged_from")? {
        let shards: Vec<serde_json::Value> = serde_json::from_str(&merged).unwrap_or_default();
        let parts: Vec<String> = shards
            .iter()
            .map(|s| {
                let mut hosts: Vec<&str> = s["sessions"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(|x| x["host"].as_str())
                    .collect();
                hosts.dedup();
                format!(
                    "{} ({} sessions on {})",
                    s["shard"].as_str().unwrap_or("?"),
                    s["sessions"].as_array().map_or(0, Vec::len),
                    hosts.join(", ")
                )
            })
            .collect();
        say!(
            "merged   from {} shards: {}",
            shards.len(),
            parts.join("; ")
        );
    }
    say!(
        "state    {}",
        match info.finished_at_ms {
            Some(_) => "finished",
            None if counts.leased > 0 => "running (or interrupted with jobs out)",
            None => "not finished",
        }
    );
    say!(
        "jobs     {} in all: {} done, {} leased, {} pending, {} failed",
        counts.total(),
        counts.done,
        counts.leased,
        counts.pending,
        counts.failed
    );
    for lease in store.leases()? {
        say!(
            "  leased {} to {} (attempts before: {})",
            lease.job_id,
            lease.worker,
            lease.attempts
        );
    }
    for f in store.failed_jobs()? {
        say!(
            "  failed {} ({}, {} attempts): {}",
            f.job_id,
            f.layout,
            f.attempts,
            f.error.as_deref().unwrap_or("no error recorded")
        );
    }
    Ok(())
}
