//! `indoor plan CONFIG`: what a sweep will do, and about how long it will take here.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;

use indoor::plan::{ComparisonKind, Plan, Sweep};
use indoor::run::{Protocol, run_job};

use crate::config::{load_sweep, sweep_id, sweep_path};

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

pub fn plan_command(args: &PlanArgs) -> Result<()> {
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
    println!(
        "sweep      {} (id {}, fingerprint {})",
        path.display(),
        sweep_id(sweep),
        sweep.fingerprint()
    );
    println!("store      {}", sweep.store);
    println!(
        "worlds     {} ({} MDP structures; a world is an MDP at one noise level)",
        worlds.len(),
        mdps.len()
    );
    println!(
        "comparisons {} (noise {}, semantic {}, explicit {}; {} trivial with L = G) x {} agent types",
        sweep.comparisons.len(),
        count(ComparisonKind::Noise),
        count(ComparisonKind::Semantic),
        count(ComparisonKind::Explicit),
        trivial,
        sweep.agents.len()
    );
    println!(
        "runs       {} trainings x {} seeds = {} runs",
        sweep.trainings().len(),
        sweep.seeds,
        plan.runs()
    );
    println!(
        "jobs       {} (up to {} seeds each)",
        plan.jobs.len(),
        sweep.seeds_per_job
    );
    println!("episodes   {} (training and test)", plan.episodes());
    if !args.no_estimate {
        let (seconds, sampled) = estimate_seconds(sweep, &plan)?;
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        println!(
            "estimate   {:.0} s on one core, about {:.0} s with {cores} workers (from {sampled} sample runs)",
            seconds,
            seconds / cores as f64
        );
    }
    Ok(())
}

/// Times, per layout, the first job's first seeds at two short protocols, fits
/// time = setup + blocks × per-block cost, and scales that to every job of the layout.
/// Returns (seconds on one core, runs timed).
pub fn estimate_seconds(sweep: &Sweep, plan: &Plan) -> Result<(f64, usize)> {
    const SEEDS: u64 = 2;
    // Later blocks cost more (agents that survive longer play longer episodes): fit over a
    // span that reaches past the first blocks.
    let (short, long) = (
        2usize.min(sweep.protocol.blocks),
        12usize.min(sweep.protocol.blocks.max(3)),
    );
    let mut layouts: Vec<&str> = Vec::new();
    for job in &plan.jobs {
        let l = job.runs[0].train.layout.as_str();
        if !layouts.contains(&l) {
            layouts.push(l);
        }
    }
    let (mut total, mut timed) = (0.0, 0);
    for layout in layouts {
        let jobs: Vec<_> = plan
            .jobs
            .iter()
            .filter(|j| j.runs[0].train.layout == layout)
            .collect();
        let first_seed = jobs[0].runs[0].seed;
        let sample: Vec<_> = jobs[0]
            .runs
            .iter()
            .filter(|r| r.seed < first_seed + SEEDS)
            .cloned()
            .collect();
        let time = |blocks: usize| -> Result<f64> {
            let runs: Vec<_> = sample
                .iter()
                .map(|r| indoor::run::RunSpec {
                    protocol: Protocol {
                        blocks,
                        ..r.protocol
                    },
                    ..r.clone()
                })
                .collect();
            let start = Instant::now();
            run_job(&runs, &|| false)?;
            Ok(start.elapsed().as_secs_f64())
        };
        let (t_short, t_long) = (time(short)?, time(long)?);
        let per_block = ((t_long - t_short) / (long - short) as f64).max(0.0);
        let setup = (t_short - per_block * short as f64).max(0.0);
        let sampled_seeds = sample.iter().map(|r| r.seed).max().unwrap_or(0) - first_seed + 1;
        let per_seed = (setup + per_block * sweep.protocol.blocks as f64) / sampled_seeds as f64;
        let seeds: u64 = jobs
            .iter()
            .map(|j| j.runs.iter().map(|r| r.seed).max().unwrap_or(0) - j.runs[0].seed + 1)
            .sum();
        total += per_seed * seeds as f64;
        timed += 2 * sample.len();
        eprintln!(
            "  {layout}: {} jobs, about {:.2} s a seed on one core",
            jobs.len(),
            per_seed
        );
    }
    Ok((total, timed))
}
