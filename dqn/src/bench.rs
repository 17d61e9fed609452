//! The throughput bench: DQN training on a built-in PacMan layout against this machine's
//! f32 GEMM peak, measured in the same run with the GEMM library of the engine's large
//! products (matrixmultiply) on the engine's threads.

use std::sync::Arc;
use std::time::Instant;

use indoor_core::agents::{DqnParams, Streams};
use indoor_core::games::Dynamics;
use indoor_core::layout::{Layout, builtin};
use indoor_core::run::{Protocol, RunError, RunSpec, Worlds};
use indoor_core::seed::{self, stream};
use indoor_core::sigma::Sigma;
use indoor_core::world::WorldSpec;
use serde::Serialize;

use crate::job::{INIT, REPLAY, observe};
use crate::net::flops_per_agent_step;
use crate::trainer::{Memory, Seed, Trainer};
use crate::{DqnError, Timers};

/// Throughput at one layout and number of batched seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchRow {
    pub layout: String,
    pub seeds: usize,
    /// Agent steps (one seed, one environment step, one gradient step) per second, all seeds.
    pub steps_per_second: f64,
    pub steps_per_second_per_seed: f64,
    /// Gradient (Adam) steps per second, all seeds.
    pub adam_steps_per_second: f64,
    /// `net::flops_per_agent_step` times the agent steps per second.
    pub gflops: f64,
    /// `gflops` over the measured peak.
    pub peak_share: f64,
    /// Shares of the measured time.
    pub network_share: f64,
    pub replay_share: f64,
    pub env_share: f64,
    /// Bytes per seed and shared, at the SPEC 7 replay capacity.
    pub memory: Memory,
}

/// The f32 GEMM rate of this machine: square products of `size`, one on every thread of
/// rayon's pool at once (as the engine runs one seed's products per thread).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Peak {
    pub size: usize,
    pub threads: usize,
    pub gflops: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// What computes the network.
    pub network: &'static str,
    /// Ticks measured per row (after a warm-up of `ticks / 10 + 1`).
    pub ticks: usize,
    /// The best of the sizes tried.
    pub peak: Peak,
    pub rows: Vec<BenchRow>,
}

/// Square sizes tried for the peak: the rate of matrixmultiply's kernel levels off from
/// about 256 on (its blocks fit the caches), and falls where they stop fitting.
const PEAK_SIZES: [usize; 3] = [128, 256, 512];

/// The f32 GEMM rate with every thread of rayon's pool multiplying its own n × n matrices,
/// over about `flop_per_thread` operations per thread; the best of two rounds.
pub fn gemm_rate(n: usize, flop_per_thread: f64) -> Peak {
    let per_product = 2.0 * (n * n * n) as f64;
    let reps = (flop_per_thread / per_product).ceil().max(1.0) as usize;
    let threads = rayon::current_num_threads();
    let round = || {
        let start = Instant::now();
        rayon::broadcast(|_| {
            let a: Vec<f32> = (0..n * n).map(|i| (i % 7) as f32 * 0.25).collect();
            let b: Vec<f32> = (0..n * n).map(|i| (i % 5) as f32 * 0.5).collect();
            let mut c = vec![0.0f32; n * n];
            for _ in 0..reps {
                crate::net::gemm(n, n, n, &a, false, &b, false, 0.0, &mut c);
            }
            std::hint::black_box(&c);
        });
        (threads * reps) as f64 * per_product / start.elapsed().as_secs_f64() / 1e9
    };
    let gflops = round().max(round());
    Peak {
        size: n,
        threads,
        gflops,
    }
}

/// Measures DQN training throughput on built-in PacMan layouts (random ghost, σ = 0) for
/// each number of batched seeds: `ticks` lockstep steps with a gradient step every step (the
/// SPEC 7 network and minibatch; learning starts at once so every step is a learning step),
/// and the GEMM peak before the rows.
pub fn bench(
    layouts: &[&str],
    seed_counts: &[usize],
    ticks: usize,
) -> Result<BenchReport, DqnError> {
    let peak = PEAK_SIZES
        .into_iter()
        .map(|n| gemm_rate(n, 2e10))
        .max_by(|a, b| a.gflops.total_cmp(&b.gflops))
        .expect("sizes");
    let params = DqnParams {
        learning_starts: 1,
        train_period: 1,
        ..DqnParams::default()
    };
    // Never finishes within the measured ticks.
    let protocol = Protocol {
        blocks: usize::MAX / 2,
        train_episodes_per_block: 1,
        test_episodes: 1,
        max_steps: 1000,
    };
    let mut rows = Vec::new();
    let mut network = "";
    for &layout in layouts {
        let text = builtin(layout).ok_or_else(|| DqnError::NotPacman(layout.to_string()))?;
        // A built-in PacMan layout: it parses, and the random ghost fits it.
        let parsed = Layout::parse(layout, text).map_err(|e| RunError::Game(e.into()))?;
        let world = WorldSpec::new(Arc::new(parsed), Dynamics::Random, Sigma::ZERO)
            .map_err(RunError::Game)?;
        let spec = RunSpec {
            train: world.clone(),
            targets: vec![world.clone()],
            agent: indoor_core::agents::AgentSpec::dqn(params),
            protocol,
            sweep_seed: 0,
            seed: 0,
            fidelity: indoor_core::fidelity::Fidelity::EXACT,
            engine: Default::default(),
            hyper: None,
        };
        let mut worlds = Worlds::new();
        worlds.prepare(&spec)?;
        let (obs, legal) = observe(&world, &worlds)?;
        let flops = flops_per_agent_step(obs.grid, params.batch_size);
        for &n in seed_counts {
            let seeds = (0..n as u64)
                .map(|k| {
                    Ok(Seed::new(
                        worlds.exact_world(&world, 0)?,
                        Streams {
                            agent: seed::rng(&[k, stream::AGENT]),
                            env: seed::rng(&[k, stream::ENV]),
                        },
                        seed::rng(&[k, REPLAY]),
                        Vec::new(),
                        &params,
                    ))
                })
                .collect::<Result<Vec<_>, DqnError>>()?;
            let mut init: Vec<_> = (0..n as u64).map(|k| seed::rng(&[k, INIT])).collect();
            let mut trainer = Trainer::new(params, protocol, seeds, &mut init, &obs, &legal, &[])?;
            network = trainer.network();
            for _ in 0..ticks / 10 + 1 {
                trainer.tick()?;
            }
            trainer.timers = Timers::default();
            let gradient_steps = trainer.gradient_steps;
            let clock = Instant::now();
            for _ in 0..ticks {
                trainer.tick()?;
            }
            let wall = clock.elapsed().as_secs_f64();
            let t = trainer.timers;
            let total = (t.network + t.replay + t.env).as_secs_f64();
            let steps_per_second = (n * ticks) as f64 / wall;
            let gflops = flops * steps_per_second / 1e9;
            rows.push(BenchRow {
                layout: layout.to_string(),
                seeds: n,
                steps_per_second,
                steps_per_second_per_seed: steps_per_second / n as f64,
                adam_steps_per_second: (n * (trainer.gradient_steps - gradient_steps)) as f64
                    / wall,
                gflops,
                peak_share: gflops / peak.gflops,
                network_share: t.network.as_secs_f64() / total,
                replay_share: t.replay.as_secs_f64() / total,
                env_share: t.env.as_secs_f64() / total,
                memory: trainer.memory(),
            });
        }
    }
    Ok(BenchReport {
        network,
        ticks,
        peak,
        rows,
    })
}
