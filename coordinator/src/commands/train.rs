//! `indoor train`: seeds of one agent type trained in-process (rayon) on one world and
//! tested on one or more targets of the same layout; prints the final scores.

use std::sync::Arc;

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use rayon::prelude::*;
use serde::Serialize;

use indoor_core::agents::{AgentSpec, Algorithm};
use indoor_core::run::{Protocol, RunSpec};
use indoor_core::sigma::{Sigma, dynamics_and_sigma};
use indoor_core::stats;
use indoor_core::world::WorldSpec;
use indoor_runner::run_job;

use crate::model::{load_layout, parse_fidelity};

/// The most seeds one `indoor train` runs: 200 times the paper's 500 per cell. Every seed's
/// run spec and result (its learning curve per target, its visited-state sets) are held in
/// memory until the summary is printed, so an unbounded count is an unbounded allocation.
pub const MAX_TRAIN_SEEDS: u64 = 100_000;

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// A built-in layout name or a path to a .lay file.
    #[arg(value_name = "LAYOUT")]
    pub layout: String,
    /// The training world's dynamics (default: the game's default).
    #[arg(long, value_name = "SPEC")]
    pub dynamics: Option<String>,
    /// The training world's noise σ (0: noise-free).
    #[arg(
        long,
        value_name = "S",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    pub sigma: f64,
    /// Agent type: qlearning-boltzmann, qlearning-egreedy, sarsa-boltzmann, sarsa-egreedy,
    /// dqn-egreedy.
    #[arg(long, value_name = "NAME")]
    pub agent: String,
    /// A DQN hyper-parameter, KEY=VALUE with the keys of a sweep file's `[dqn]` table
    /// (docs/sweeps.md), e.g. --dqn learning_starts=500; repeat for several. The others keep
    /// their SPEC 7 values. For dqn-egreedy only.
    #[arg(long = "dqn", value_name = "KEY=VALUE")]
    pub dqn: Vec<String>,
    /// Number of seeds (runs), 0 .. N.
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub seeds: u64,
    /// A target to test on, written DYNAMICS/SIGMA (e.g. random/0.5, teleporting:0.5/0);
    /// repeat for several. Default: the training world itself.
    #[arg(long = "test-on", value_name = "DYNAMICS/SIGMA")]
    pub test_on: Vec<String>,
    /// Training episodes in all.
    #[arg(long, default_value_t = 1000)]
    pub episodes: usize,
    /// Training episodes per block; a test follows every block.
    #[arg(long, default_value_t = 10)]
    pub block_size: usize,
    /// Greedy test episodes per target after each block.
    #[arg(long, default_value_t = 10)]
    pub test_episodes: usize,
    /// Step cap of every episode.
    #[arg(long, default_value_t = 1000)]
    pub max_steps: usize,
    /// The sweep seed all random streams derive from.
    #[arg(long, default_value_t = 1)]
    pub sweep_seed: u64,
    /// The authors' implementation variants to switch on (docs/fidelity.md): exact (none),
    /// authors, paper-text, or a comma list of jump, sarsa-update, sarsa-test-learning,
    /// teleport-noop, physics, aliased-ball, no-step-cap, noise-per-episode, signed-noise.
    #[arg(long, value_name = "NAME[,NAME...]", default_value = "exact")]
    pub fidelity: String,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct TargetSummary {
    target: String,
    final_mean: Option<f64>,
    final_sem: Option<f64>,
    curve_mean: Vec<f64>,
    curve_sem: Vec<Option<f64>>,
    per_seed_final: Vec<f64>,
    truncated_test_episodes: u64,
}

#[derive(Serialize)]
struct TrainSummary {
    layout: String,
    train: String,
    agent: String,
    /// The DQN agent's hyper-parameters, for dqn-egreedy.
    #[serde(skip_serializing_if = "Option::is_none")]
    dqn: Option<indoor_core::agents::DqnParams>,
    seeds: u64,
    protocol: Protocol,
    seconds: f64,
    steps: u64,
    steps_per_second: f64,
    truncated_train_episodes: u64,
    targets: Vec<TargetSummary>,
}

/// Agent steps per second, in M for the tabular agents and as they are for DQN (tens a
/// second on a CPU).
fn rate(steps_per_second: f64) -> String {
    if steps_per_second >= 1e5 {
        format!("{:.1} M steps/s", steps_per_second / 1e6)
    } else {
        format!("{steps_per_second:.1} steps/s")
    }
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

pub fn execute(args: &TrainArgs) -> Result<()> {
    let layout = load_layout(&args.layout)?;
    let mut agent: AgentSpec = args
        .agent
        .parse()
        .map_err(|e| anyhow::anyhow!("--agent: {e}"))?;
    if let Algorithm::Dqn(_) = agent.algorithm {
        let params =
            indoor_core::plan::dqn_params(&args.dqn).map_err(|e| anyhow::anyhow!("--dqn {e}"))?;
        agent = AgentSpec::dqn(params);
    } else if let Some(first) = args.dqn.first() {
        bail!(
            "--dqn {first:?}: DQN hyper-parameters are for --agent dqn-egreedy, not {}",
            agent.name()
        );
    }
    if args.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    if args.seeds > MAX_TRAIN_SEEDS {
        bail!(
            "--seeds {}: at most {} seeds in one `indoor train` (each seed's results are held in memory); run a sweep for more",
            args.seeds,
            indoor_core::plan::thousands(MAX_TRAIN_SEEDS.into())
        );
    }
    if args.episodes == 0 || args.block_size == 0 || args.test_episodes == 0 || args.max_steps == 0
    {
        bail!("--episodes, --block-size, --test-episodes and --max-steps must be at least 1");
    }
    if !args.episodes.is_multiple_of(args.block_size) {
        bail!(
            "--block-size {} does not divide --episodes {}",
            args.block_size,
            args.episodes
        );
    }
    // Worlds on the layout's canonical text: what `indoor train` has always identified it by.
    let layout = Arc::new(layout.canonical());
    let world = |dynamics: Option<&str>, sigma: Sigma, what: &str| -> Result<WorldSpec> {
        crate::model::world(&layout, dynamics, sigma).with_context(|| what.to_string())
    };
    let sigma = Sigma::new(args.sigma).map_err(|e| anyhow!("--sigma: {e}"))?;
    let train = world(args.dynamics.as_deref(), sigma, "--dynamics")?;
    let mut targets = Vec::new();
    for t in &args.test_on {
        let what = format!("--test-on {t:?}");
        // DYNAMICS[/SIGMA], or LAYOUT/DYNAMICS/SIGMA with the training layout.
        let tail = match t.split('/').collect::<Vec<_>>().as_slice() {
            [_] | [_, _] => t.as_str(),
            [l, _, _] if *l == layout.name => &t[l.len() + 1..],
            [l, _, _] => bail!(
                "{what}: the target is on layout {l} but the agent trains on {}: targets must share the training layout",
                layout.name
            ),
            _ => bail!("{what}: write DYNAMICS/SIGMA, e.g. random/0.5"),
        };
        let (dynamics, sigma) = dynamics_and_sigma(tail).map_err(|e| anyhow!("{what}: {e}"))?;
        targets.push(world(Some(dynamics), sigma, &what)?);
    }
    if targets.is_empty() {
        targets.push(train.clone());
    }
    let fidelity = parse_fidelity(&args.fidelity, layout.game, agent.algorithm)?;
    let protocol = Protocol {
        blocks: args.episodes / args.block_size,
        train_episodes_per_block: args.block_size,
        test_episodes: args.test_episodes,
        max_steps: args.max_steps,
    };
    let runs: Vec<RunSpec> = (0..args.seeds)
        .map(|seed| RunSpec {
            train: train.clone(),
            targets: targets.clone(),
            agent,
            protocol,
            sweep_seed: args.sweep_seed,
            seed,
            fidelity,
            engine: Default::default(),
            hyper: None,
        })
        .collect();
    let start = std::time::Instant::now();
    let results = if let Algorithm::Dqn(_) = agent.algorithm {
        // All seeds in one job: they train in lockstep, batched (indoor-dqn).
        run_job(&runs, &|| false)?.expect("never stopped")
    } else {
        // One seed a task: each builds its own δ-environments, rayon spreads them over cores.
        runs.par_iter()
            .map(|r| {
                run_job(std::slice::from_ref(r), &|| false)
                    .map(|x| x.expect("never stopped").remove(0))
            })
            .collect::<Result<Vec<_>, _>>()?
    };
    let seconds = start.elapsed().as_secs_f64();
    let steps: u64 = results.iter().map(|r| r.steps).sum();
    let mut summaries = Vec::new();
    for (i, t) in targets.iter().enumerate() {
        let curves: Vec<&[f64]> = results
            .iter()
            .map(|r| r.targets[i].scores.as_slice())
            .collect();
        let per_block = stats::curve_mean_sem(&curves)?;
        let last = per_block.last().expect("at least one block");
        summaries.push(TargetSummary {
            target: t.name(),
            final_mean: finite(last.mean),
            final_sem: finite(last.sem),
            curve_mean: per_block.iter().map(|b| b.mean).collect(),
            curve_sem: per_block.iter().map(|b| finite(b.sem)).collect(),
            per_seed_final: curves.iter().map(|c| *c.last().expect("a block")).collect(),
            truncated_test_episodes: results.iter().map(|r| r.targets[i].truncated as u64).sum(),
        });
    }
    let summary = TrainSummary {
        layout: layout.name.clone(),
        train: train.name(),
        agent: agent.name().into(),
        dqn: match agent.algorithm {
            Algorithm::Dqn(p) => Some(p),
            _ => None,
        },
        seeds: args.seeds,
        protocol,
        seconds,
        steps,
        steps_per_second: steps as f64 / seconds,
        truncated_train_episodes: results.iter().map(|r| r.train_truncated as u64).sum(),
        targets: summaries,
    };
    if args.json {
        say!("{}", serde_json::to_string(&summary)?);
        return Ok(());
    }
    say!(
        "{} trained on {} ({} seeds, {} blocks of {} episodes): {:.2} s, {}",
        summary.agent,
        summary.train,
        args.seeds,
        protocol.blocks,
        protocol.train_episodes_per_block,
        seconds,
        rate(summary.steps_per_second)
    );
    for t in &summary.targets {
        let fmt = |x: Option<f64>| x.map_or("n/a".to_string(), |v| format!("{v:.2}"));
        say!(
            "  on {:<32} final score {} ± {} (SEM){}",
            t.target,
            fmt(t.final_mean),
            fmt(t.final_sem),
            if t.truncated_test_episodes > 0 {
                format!(
                    ", {} test episodes cut at {} steps",
                    t.truncated_test_episodes, args.max_steps
                )
            } else {
                String::new()
            }
        );
    }
    Ok(())
}
