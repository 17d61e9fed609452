//! `indoor plan CONFIG`: what a sweep will do, and about how long it will take here.

use std::collections::BTreeSet;
use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use indoor::plan::ComparisonKind;

use crate::sweep::config::{load_sweep, sweep_id, sweep_path};
use crate::sweep::estimate::estimate_seconds;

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
}

pub fn execute(args: &PlanArgs) -> Result<()> {
    let path = sweep_path(&args.config);
    let loaded = load_sweep(&path, &args.set)?;
    let sweep = &loaded.sweep;
    let plan = sweep.plan();
    let mut worlds = BTreeSet::new();
    let mut mdps = BTreeSet::new();
    for c in &sweep.comparisons {
        for w in [&c.target, &c.l_train, &c.g_train] {
            worlds.insert(w.name());
            mdps.insert(format!("{}/{}", w.layout, w.dynamics));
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
    if !args.no_estimate {
        let (seconds, sampled) = estimate_seconds(sweep, &plan)?;
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        say!(
            "estimate   {:.0} s on one core, about {:.0} s with {cores} workers (from {sampled} sample runs)",
            seconds,
            seconds / cores as f64
        );
    }
    Ok(())
}
