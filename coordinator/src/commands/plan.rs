//! `indoor plan CONFIG`: what a sweep will do, and about how long it will take here.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;

use indoor_core::plan::{ComparisonKind, Plan, Shard, Sweep};

use crate::sweep::config::{load_sweep, sweep_id, sweep_path};
use crate::sweep::estimate::{estimate_per_seed, job_seconds};

#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The sweep file (default: configs/quick.toml).
    #[arg(value_name = "CONFIG")]
    pub config: Option<PathBuf>,
    /// Override a sweep-file value, e.g. --set seeds=50 --set protocol.blocks=20.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Skip the timing sample (no estimate).
    #[arg(long)]
    pub no_estimate: bool,
    /// Also show how the jobs split into N shards (`indoor run --shard I/N`): each shard's
    /// jobs, runs, episodes and estimated time, and the imbalance.
    #[arg(long, value_name = "N")]
    pub shards: Option<u32>,
}

pub fn execute(args: &PlanArgs) -> Result<()> {
    if args.shards == Some(0) {
        bail!("--shards 0: a sweep splits into at least 1 shard");
    }
    let path = sweep_path(&args.config);
    let loaded = load_sweep(&path, &args.set)?;
    let sweep = &loaded.sweep;
    let plan = sweep.plan();
    let mut worlds = BTreeSet::new();
    let mut mdps = BTreeSet::new();
    for c in &sweep.comparisons {
        for w in [&c.target, &c.l_train, &c.g_train] {
            worlds.insert(w.name());
            mdps.insert(format!("{}/{}", w.layout_name(), w.dynamics()));
        }
    }
    let count = |k: ComparisonKind| sweep.comparisons.iter().filter(|c| c.kind == k).count();
    let trivial = sweep
        .comparisons
        .iter()
        .filter(|c| c.l_train == c.g_train)
        .count();
    say!(
        "sweep      {} (id {}, fingerprint {})",
        path.display(),
        sweep_id(sweep),
        sweep.fingerprint()
    );
    say!("store      {}", sweep.store);
    say!(
        "worlds     {} ({} MDP structures; a world is an MDP at one noise level)",
        worlds.len(),
        mdps.len()
    );
    say!(
        "comparisons {} (noise {}, semantic {}, explicit {}; {} trivial with L = G) x {} agent types",
        sweep.comparisons.len(),
        count(ComparisonKind::Noise),
        count(ComparisonKind::Semantic),
        count(ComparisonKind::Explicit),
        trivial,
        sweep.agents.len()
    );
    let names: Vec<String> = sweep.fidelities.iter().map(|f| f.to_string()).collect();
    let trainings = sweep.trainings();
    let acting = trainings.iter().filter(|t| !t.fidelity.is_exact()).count();
    say!(
        "variants   {} ({} of the trainings run a non-exact variant set; docs/fidelity.md)",
        names.join(" | "),
        acting
    );
    if !sweep.hyper_sets.is_empty() {
        let settings = sweep.agent_settings();
        let per_agent: Vec<String> = sweep
            .agents
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let n = settings.iter().filter(|s| s.agent == i).count();
                format!("{} {n}", a.name())
            })
            .collect();
        say!(
            "hyper      {} sets; distinct settings per agent type: {} (docs/sweeps.md)",
            sweep.hyper_sets.len(),
            per_agent.join(", ")
        );
        // The first sets in full; a grid's names say the rest.
        const SHOWN: usize = 8;
        for set in sweep.hyper_sets.iter().take(SHOWN) {
            let values: Vec<String> = indoor_core::plan::HyperKey::ALL
                .into_iter()
                .map(|k| format!("{}={}", k.name(), set.value(k)))
                .collect();
            say!("  {}: {}", set.name, values.join(" "));
        }
        if sweep.hyper_sets.len() > SHOWN {
            say!("  ... and {} more sets", sweep.hyper_sets.len() - SHOWN);
        }
    }
    say!(
        "runs       {} trainings x {} seeds = {} runs",
        trainings.len(),
        sweep.seeds,
        plan.runs()
    );
    say!(
        "jobs       {} (up to {} seeds each)",
        plan.jobs.len(),
        sweep.seeds_per_job
    );
    say!("episodes   {} (training and test)", plan.episodes());
    let per_seed = if args.no_estimate {
        None
    } else {
        let (per_seed, sampled) = estimate_per_seed(&plan)?;
        let seconds: f64 = plan.jobs.iter().map(|j| job_seconds(&per_seed, j)).sum();
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        say!(
            "estimate   {:.0} s on one core, about {:.0} s with {cores} workers (from {sampled} sample runs)",
            seconds,
            seconds / cores as f64
        );
        Some(per_seed)
    };
    if let Some(count) = args.shards {
        print_shards(sweep, &plan, count, per_seed.as_ref())?;
    }
    Ok(())
}

/// Each shard's share of the plan, and how far the largest is above the mean (by estimated
/// time when there is an estimate, else by episodes).
fn print_shards(
    sweep: &Sweep,
    plan: &Plan,
    count: u32,
    per_seed: Option<&BTreeMap<String, f64>>,
) -> Result<()> {
    say!(
        "shards     {count} (a layout's seed blocks go round-robin over the shards; run each with --shard I/{count})"
    );
    let mut costs = Vec::new();
    for index in 0..count {
        let jobs = sweep.shard_jobs(plan, Shard { index, count });
        let part = Plan {
            jobs: jobs.iter().map(|(_, j)| (*j).clone()).collect(),
        };
        let seconds = per_seed.map(|p| part.jobs.iter().map(|j| job_seconds(p, j)).sum::<f64>());
        let episodes = part.episodes();
        say!(
            "  shard {index}/{count}: {} jobs, {} runs, {} episodes{}",
            part.jobs.len(),
            part.runs(),
            episodes,
            seconds.map_or(String::new(), |s| format!(", about {s:.0} s on one core"))
        );
        costs.push(seconds.unwrap_or(episodes as f64));
    }
    let mean = costs.iter().sum::<f64>() / costs.len() as f64;
    let max = costs.iter().copied().fold(0.0, f64::max);
    if mean > 0.0 {
        say!(
            "  imbalance: the largest shard is {:.0}% above the mean ({})",
            (max / mean - 1.0) * 100.0,
            if per_seed.is_some() {
                "estimated time"
            } else {
                "episodes"
            }
        );
    }
    Ok(())
}
