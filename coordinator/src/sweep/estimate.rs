//! How long a sweep will take here: a timing sample of its first seeds, scaled to all its jobs.

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::Result;

use indoor::plan::{Job, Plan, Sweep};
use indoor::run::{Protocol, RunSpec};
use indoor_dqn::run_any_job as run_job;

/// Times, per layout, the first job's first seeds at two short protocols, fits
/// time = setup + blocks × per-block cost, and scales that to every job of the layout.
/// Returns (seconds on one core, runs timed).
pub fn estimate_seconds(sweep: &Sweep, plan: &Plan) -> Result<(f64, usize)> {
    let (per_seed, timed) = estimate_per_seed(sweep, plan)?;
    let total = plan.jobs.iter().map(|j| job_seconds(&per_seed, j)).sum();
    Ok((total, timed))
}

/// Seconds one job takes on one core, from the per-layout seconds a seed of
/// [`estimate_per_seed`].
pub fn job_seconds(per_seed: &BTreeMap<String, f64>, job: &Job) -> f64 {
    let seeds = job.runs.iter().map(|r| r.seed).max().unwrap_or(0) - job.runs[0].seed + 1;
    per_seed
        .get(&job.runs[0].train.layout)
        .copied()
        .unwrap_or(0.0)
        * seeds as f64
}

/// Times, per layout, the first job's first seeds (as [`estimate_seconds`]); returns the
/// seconds a seed of each layout takes on one core, and the runs timed.
pub fn estimate_per_seed(sweep: &Sweep, plan: &Plan) -> Result<(BTreeMap<String, f64>, usize)> {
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
    let (mut out, mut timed) = (BTreeMap::new(), 0);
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
                .map(|r| RunSpec {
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
        out.insert(layout.to_string(), per_seed);
        timed += 2 * sample.len();
        eprintln!(
            "  {layout}: {} jobs, about {:.2} s a seed on one core",
            jobs.len(),
            per_seed
        );
    }
    Ok((out, timed))
}
