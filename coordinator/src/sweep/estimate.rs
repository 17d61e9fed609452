//! How long a sweep will take here: a timing sample of its first seeds, scaled to all its jobs.

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::Result;

use indoor_core::agents::{AgentSpec, Algorithm, DqnParams};
use indoor_core::plan::{Job, Plan};
use indoor_core::run::{Protocol, RunSpec};
use indoor_runner::run_job;

/// Seconds one job takes on one core, from the per-layout seconds a seed of
/// [`estimate_per_seed`].
pub fn job_seconds(per_seed: &BTreeMap<String, f64>, job: &Job) -> f64 {
    let seeds = job.runs.iter().map(|r| r.seed).max().unwrap_or(0) - job.runs[0].seed + 1;
    per_seed
        .get(job.runs[0].train.layout_name())
        .copied()
        .unwrap_or(0.0)
        * seeds as f64
}

/// Times, per layout, the first job's first seeds at two short protocols, fits (per training
/// length) time as setup plus blocks × per-block cost, and returns the seconds a seed of each
/// layout takes on one core (to scale to every job of the layout), and the runs timed.
pub fn estimate_per_seed(plan: &Plan) -> Result<(BTreeMap<String, f64>, usize)> {
    const SEEDS: u64 = 2;
    let mut layouts: Vec<&str> = Vec::new();
    for job in &plan.jobs {
        let l = job.runs[0].train.layout_name();
        if !layouts.contains(&l) {
            layouts.push(l);
        }
    }
    let (mut out, mut timed) = (BTreeMap::new(), 0);
    for layout in layouts {
        let jobs: Vec<_> = plan
            .jobs
            .iter()
            .filter(|j| j.runs[0].train.layout_name() == layout)
            .collect();
        let first_seed = jobs[0].runs[0].seed;
        let (dqn, tabular): (Vec<RunSpec>, Vec<RunSpec>) = jobs[0]
            .runs
            .iter()
            .filter(|r| r.seed < first_seed + SEEDS)
            .cloned()
            .partition(|r| matches!(r.agent.algorithm, Algorithm::Dqn(_)));
        // On one thread: the estimate is of one core's seconds, and the DQN network would
        // run a job's seeds on every thread of rayon's pool.
        let one_thread = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
        let time = |runs: &[RunSpec]| -> Result<f64> {
            let start = Instant::now();
            one_thread.install(|| run_job(runs, &|| false))?;
            Ok(start.elapsed().as_secs_f64())
        };
        let mut seconds = 0.0;
        // Per training length (hyper-parameter sets may change it), fitted on its own runs.
        let mut lengths: Vec<usize> = tabular.iter().map(|r| r.protocol.blocks).collect();
        lengths.sort_unstable();
        lengths.dedup();
        for blocks in lengths {
            let runs: Vec<&RunSpec> = tabular
                .iter()
                .filter(|r| r.protocol.blocks == blocks)
                .collect();
            // Later blocks cost more (agents that survive longer play longer episodes): fit
            // over a span that reaches past the first blocks.
            let (short, long) = (2usize.min(blocks), 12usize.min(blocks.max(3)));
            let with_blocks = |blocks: usize| -> Vec<RunSpec> {
                runs.iter()
                    .map(|r| RunSpec {
                        protocol: Protocol {
                            blocks,
                            ..r.protocol
                        },
                        ..(*r).clone()
                    })
                    .collect()
            };
            let (t_short, t_long) = (time(&with_blocks(short))?, time(&with_blocks(long))?);
            let per_block = ((t_long - t_short) / (long - short) as f64).max(0.0);
            let setup = (t_short - per_block * short as f64).max(0.0);
            seconds += setup + per_block * blocks as f64;
            timed += 2 * runs.len();
        }
        if !dqn.is_empty() {
            seconds += dqn_seconds(&dqn, &time)?;
            timed += dqn.len();
        }
        let sampled_seeds = jobs[0]
            .runs
            .iter()
            .map(|r| r.seed)
            .filter(|&k| k < first_seed + SEEDS)
            .max()
            .unwrap_or(0)
            - first_seed
            + 1;
        let per_seed = seconds / sampled_seeds as f64;
        out.insert(layout.to_string(), per_seed);
        eprintln!(
            "  {layout}: {} jobs, about {:.2} s a seed on one core",
            jobs.len(),
            per_seed
        );
    }
    Ok((out, timed))
}

/// Seconds DQN runs take with their own protocols, from their first steps. A DQN run costs
/// its network's work per agent step, so it is timed over a few episodes with learning from
/// the first minibatch on (as most of a run learns), and scaled by the episodes of the
/// whole protocol at the length the timed episodes had. Timing the tabular way (2 and 12
/// blocks of the protocol) would itself take hours: the supplement's blocks are 100
/// episodes of tens of agent steps a second.
fn dqn_seconds(runs: &[RunSpec], time: &dyn Fn(&[RunSpec]) -> Result<f64>) -> Result<f64> {
    const EPISODES: usize = 3;
    let episodes = |p: &Protocol, targets: usize| {
        (p.blocks * (p.train_episodes_per_block + p.test_episodes * targets)) as f64
    };
    let short: Vec<RunSpec> = runs
        .iter()
        .map(|r| {
            let agent = match r.agent.algorithm {
                Algorithm::Dqn(p) => AgentSpec::dqn(DqnParams {
                    learning_starts: p.batch_size,
                    ..p
                }),
                _ => r.agent,
            };
            RunSpec {
                protocol: Protocol {
                    blocks: 1,
                    train_episodes_per_block: EPISODES,
                    test_episodes: 1,
                    ..r.protocol
                },
                agent,
                ..r.clone()
            }
        })
        .collect();
    let seconds = time(&short)?;
    let (timed, whole): (f64, f64) = runs.iter().zip(&short).fold((0.0, 0.0), |(t, w), (r, s)| {
        (
            t + episodes(&s.protocol, s.targets.len()),
            w + episodes(&r.protocol, r.targets.len()),
        )
    });
    Ok(seconds * whole / timed)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A DQN run is timed over 3 training and 1 test episode per target, learning from its
    /// first minibatch, and the time is scaled by the episodes of its whole protocol.
    #[test]
    fn dqn_runs_are_timed_briefly_and_scaled_to_their_protocol() {
        let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/dqn.toml");
        let text = std::fs::read_to_string(file).unwrap();
        let sweep = indoor_core::plan::parse_sweep(
            "dqn.toml",
            &text,
            &[],
            &indoor_core::layout::builtin_layout,
        )
        .unwrap();
        let plan = sweep.plan();
        let runs: Vec<RunSpec> = plan.jobs[0].runs.iter().take(3).cloned().collect();
        let timed = std::cell::RefCell::new(Vec::new());
        let seconds = dqn_seconds(&runs, &|short| {
            timed.borrow_mut().extend_from_slice(short);
            Ok(2.0)
        })
        .unwrap();
        let timed = timed.into_inner();
        assert_eq!(timed.len(), runs.len());
        let (mut whole, mut short) = (0, 0);
        for (t, r) in timed.iter().zip(&runs) {
            let Algorithm::Dqn(p) = t.agent.algorithm else {
                panic!("a DQN run")
            };
            assert_eq!(p.learning_starts, p.batch_size);
            let (pt, pr) = (t.protocol, r.protocol);
            assert_eq!(
                (pt.blocks, pt.train_episodes_per_block, pt.test_episodes),
                (1, 3, 1)
            );
            assert_eq!(pt.max_steps, pr.max_steps);
            // The supplement's protocol: 100 blocks of 100 training episodes, 10 tests each.
            assert_eq!(
                (pr.blocks, pr.train_episodes_per_block, pr.test_episodes),
                (100, 100, 10)
            );
            short += 3 + t.targets.len();
            whole += 100 * (100 + 10 * r.targets.len());
        }
        assert!(
            (seconds - 2.0 * whole as f64 / short as f64).abs() < 1e-9,
            "{seconds}"
        );
    }
}
