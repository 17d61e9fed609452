//! `indoor bench train`: agent steps per second for each agent type on v2, p2 and b2,
//! noise-free and at σ = 0.5, on one thread and on all cores.

use std::time::Instant;

use anyhow::Result;
use clap::Args;
use rayon::prelude::*;

use indoor::agents::AGENT_NAMES;
use indoor::fidelity::Fidelity;
use indoor::layout::builtin;
use indoor::run::{Protocol, RunSpec, WorldSpec, Worlds, run};

#[derive(Debug, Args)]
pub struct BenchTrainArgs {
    /// Seeds per measurement (single thread); the all-core figure runs this many per core.
    #[arg(long, default_value_t = 4)]
    pub seeds: u64,
}

fn world(layout: &str, sigma: f64) -> WorldSpec {
    let l =
        indoor::layout::Layout::parse(layout, builtin(layout).expect("built-in")).expect("valid");
    WorldSpec {
        layout: layout.into(),
        layout_text: l.text(),
        dynamics: indoor::games::Dynamics::default_for(l.game),
        sigma,
    }
}

/// Steps per second of `runs` (their MDPs and δ-environments built beforehand, not timed),
/// on one thread or on all cores; and the seconds the builds took.
fn steps_per_second(runs: &[RunSpec], parallel: bool) -> Result<(f64, f64)> {
    let build = Instant::now();
    let mut worlds = Worlds::new();
    for r in runs {
        worlds.prepare(r)?;
    }
    let build_seconds = build.elapsed().as_secs_f64();
    let start = Instant::now();
    let steps: u64 = if parallel {
        runs.par_iter()
            .map(|r| run(r, &worlds).map(|x| x.steps))
            .collect::<Result<Vec<_>, _>>()?
            .iter()
            .sum()
    } else {
        let mut total = 0;
        for r in runs {
            total += run(r, &worlds)?.steps;
        }
        total
    };
    Ok((steps as f64 / start.elapsed().as_secs_f64(), build_seconds))
}

pub fn execute(args: &BenchTrainArgs) -> Result<()> {
    let cores = rayon::current_num_threads();
    say!(
        "agent steps per second (training and test episodes; MDP and δ-environment builds timed apart), {cores} cores"
    );
    say!(
        "{:<20} {:<8} {:>6} {:>14} {:>10} {:>14} {:>10} {:>16}",
        "agent",
        "layout",
        "sigma",
        "1 thread",
        "ns/step",
        "all cores",
        "ns/step",
        "build ms/seed"
    );
    for agent in AGENT_NAMES {
        for layout in ["v2", "p2", "b2"] {
            for sigma in [0.0, 0.5] {
                let make = |n: u64| -> Vec<RunSpec> {
                    (0..n)
                        .map(|seed| RunSpec {
                            train: world(layout, sigma),
                            targets: vec![world(layout, sigma)],
                            agent: agent.parse().expect("a known agent"),
                            protocol: Protocol::default(),
                            sweep_seed: 1,
                            seed,
                            fidelity: Fidelity::EXACT,
                        })
                        .collect()
                };
                let (one, build) = steps_per_second(&make(args.seeds), false)?;
                let (all, _) = steps_per_second(&make(args.seeds * cores as u64), true)?;
                say!(
                    "{agent:<20} {layout:<8} {sigma:>6} {:>12.1} M {:>10.1} {:>12.1} M {:>10.1} {:>16.2}",
                    one / 1e6,
                    1e9 / one,
                    all / 1e6,
                    1e9 * cores as f64 / all,
                    1e3 * build / args.seeds as f64
                );
            }
        }
    }
    Ok(())
}
