//! `indoor bench train`: ns per agent step for each agent type on v2, p2 and b2, noise-free
//! and at σ = 0.5, on one thread and on all cores, against a minimal reference loop on the
//! same worlds.
//!
//! The reference loop (below) is the yardstick of the engine's per-step cost: the same
//! learner and exploration rule, the same protocol (blocks of training episodes, each
//! followed by greedy test episodes with random ties, the step cap) on the same MDP and the
//! same δ-environment (its sampler is the engine's [`DeltaEnv::sample`]), with none of the
//! engine's bookkeeping: an f32 Q table, no visitation traces, no variants, no returns kept.
//! Its random streams are its own, so it takes other steps than the engine; the figure
//! compared is the time per step.
//!
//! The lockstep engine (`indoor_core::run::lockstep`, issue 24) is measured beside them in the
//! same run, on the same worlds: its lanes (one thread, at least two lanes' worth of seeds so
//! that lanes refill) and its scalar reference (the same algorithm one run at a time).

use std::time::Instant;

use super::thread_seconds;

use anyhow::{Result, bail};
use clap::Args;
use rand::RngExt;
use rayon::prelude::*;
use serde::Serialize;

use indoor_core::agents::{AGENT_NAMES, AgentSpec, Algorithm};
use indoor_core::explore::Exploration;
use indoor_core::fidelity::Fidelity;
use indoor_core::layout::builtin;
use indoor_core::mdp::Mdp;
use indoor_core::noise::{DeltaEnv, Draw};
use indoor_core::run::{Protocol, RunSpec, Worlds, lockstep, run};
use indoor_core::seed::{self, Rng};
use indoor_core::sigma::Sigma;
use indoor_core::world::WorldSpec;

#[derive(Debug, Args)]
pub struct BenchTrainArgs {
    /// Seeds per measurement (single thread); the all-core figure runs this many per core.
    #[arg(long, default_value_t = 4)]
    pub seeds: u64,
    /// Single-thread measurements per row, engine and reference alternating; the fastest of
    /// each is reported (the least disturbed by other processes).
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Print one JSON array, one object per row, instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Only these agent types (repeatable; default all four).
    #[arg(long = "agent")]
    pub agents: Vec<String>,
    /// Only these layouts among v2, p2 and b2 (repeatable; default all three).
    #[arg(long = "layout")]
    pub layouts: Vec<String>,
    /// Only these noise levels among 0 and 0.5 (repeatable; default both).
    #[arg(long = "sigma")]
    pub sigmas: Vec<f64>,
}

/// The layouts measured.
const LAYOUTS: [&str; 3] = ["v2", "p2", "b2"];

/// The noise levels measured.
const SIGMAS: [f64; 2] = [0.0, 0.5];

/// One row of the table.
#[derive(Serialize)]
struct Row {
    agent: &'static str,
    layout: &'static str,
    sigma: f64,
    /// The engine on one thread.
    ns_per_step: f64,
    /// The reference loop on one thread, same worlds.
    reference_ns_per_step: f64,
    /// `ns_per_step / reference_ns_per_step`.
    ratio: f64,
    /// The lockstep engine's lanes on one thread (`lockstep_seeds` runs).
    lockstep_ns_per_step: f64,
    /// The lockstep engine's scalar reference on one thread, same runs.
    lockstep_scalar_ns_per_step: f64,
    /// `ns_per_step / lockstep_ns_per_step`: how much faster the lockstep engine is.
    lockstep_speedup: f64,
    lockstep_seeds: u64,
    /// The machine's 1-minute load average when the row was measured.
    load: f64,
    /// The engine on all cores, per step and core.
    all_cores_ns_per_step: f64,
    /// MDP and δ-environment builds per seed (not in the step figures).
    build_ms_per_seed: f64,
}

fn world(layout: &str, sigma: f64) -> WorldSpec {
    // A built-in layout on its canonical text, as the bench has always identified it.
    let l = indoor_core::layout::Layout::parse(layout, builtin(layout).expect("built-in"))
        .expect("valid");
    WorldSpec::build(
        &std::sync::Arc::new(l.canonical()),
        None,
        Sigma::new(sigma).expect("a noise level"),
    )
    .expect("the default dynamics fits")
}

/// The worlds of `runs` (MDPs and δ-environments), built; and the seconds the builds took.
fn prepare(runs: &[RunSpec]) -> Result<(Worlds, f64)> {
    let build = Instant::now();
    let mut worlds = Worlds::new();
    for r in runs {
        worlds.prepare(r)?;
    }
    Ok((worlds, build.elapsed().as_secs_f64()))
}

/// Nanoseconds per step of the engine's `runs`: on one thread (its CPU time), or on all cores
/// (wall time, per core).
fn engine_ns_per_step(runs: &[RunSpec], worlds: &Worlds, parallel: bool) -> Result<f64> {
    let (wall, cpu) = (Instant::now(), thread_seconds());
    let steps: u64 = if parallel {
        runs.par_iter()
            .map(|r| run(r, worlds).map(|x| x.steps))
            .collect::<Result<Vec<_>, _>>()?
            .iter()
            .sum()
    } else {
        let mut total = 0;
        for r in runs {
            total += run(r, worlds)?.steps;
        }
        total
    };
    let seconds = if parallel {
        rayon::current_num_threads() as f64 * wall.elapsed().as_secs_f64()
    } else {
        thread_seconds() - cpu
    };
    Ok(1e9 * seconds / steps as f64)
}

/// Nanoseconds per step (CPU time of this thread) of the lockstep engine's lanes, or of its
/// scalar reference, on `job`.
fn lockstep_ns_per_step(job: &lockstep::Job, scalar: bool) -> Result<f64> {
    let start = thread_seconds();
    let results = if scalar {
        job.run_scalar()?
    } else {
        job.run(&|| false)?.expect("never told to stop")
    };
    let steps: u64 = results.iter().map(|r| r.steps).sum();
    Ok(1e9 * (thread_seconds() - start) / steps as f64)
}

/// The 1-minute load average (`/proc/loadavg`), or NaN where there is none.
fn load() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(f64::NAN)
}

/// Nanoseconds per step (CPU time of this thread) of the reference loop on the training
/// world of each of `runs`.
fn reference_ns_per_step(runs: &[RunSpec], worlds: &Worlds) -> Result<f64> {
    let mut references = Vec::with_capacity(runs.len());
    for r in runs {
        let world = worlds.exact_world(&r.train, r.noise_seed())?;
        let noise = match world.noise.map(|n| n.draw) {
            None => None,
            Some(Draw::Fixed(env)) => Some(env),
            Some(Draw::PerEpisode(_)) => bail!("the reference loop plays one fixed δ draw"),
        };
        references.push(Reference {
            mdp: world.mdp,
            noise,
            agent: r.agent,
            protocol: r.protocol,
        });
    }
    let start = thread_seconds();
    let steps: u64 = references
        .iter()
        .zip(runs)
        .map(|(reference, r)| reference.run(r.seed))
        .sum();
    Ok(1e9 * (thread_seconds() - start) / steps as f64)
}

pub fn execute(args: &BenchTrainArgs) -> Result<()> {
    if args.seeds == 0 || args.rounds == 0 {
        bail!("--seeds and --rounds must be at least 1");
    }
    for a in &args.agents {
        if !AGENT_NAMES.contains(&a.as_str()) {
            bail!("--agent {a}: expected one of {}", AGENT_NAMES.join(", "));
        }
    }
    for l in &args.layouts {
        if !LAYOUTS.contains(&l.as_str()) {
            bail!("--layout {l}: expected one of {}", LAYOUTS.join(", "));
        }
    }
    for &sigma in &args.sigmas {
        if !SIGMAS.contains(&sigma) {
            bail!("--sigma {sigma}: expected 0 or 0.5");
        }
    }
    let chosen = |list: &[String], x: &str| list.is_empty() || list.iter().any(|y| y == x);
    let cores = rayon::current_num_threads();
    if !args.json {
        say!("load average {:.2} (1 minute) at the start", load());
        say!(
            "ns per agent step (training and test episodes; MDP and δ-environment builds timed apart), {cores} cores"
        );
        say!(
            "1 thread: the engine per CPU second, fastest of {} rounds; reference: the bench's minimal loop on the same worlds, likewise",
            args.rounds
        );
        say!(
            "lockstep: the lockstep engine's {} lanes and its scalar reference on one thread, likewise; speedup = engine / lockstep",
            lockstep::LANES
        );
        say!(
            "{:<20} {:<6} {:>5} {:>10} {:>10} {:>10} {:>7} {:>10} {:>10} {:>8} {:>10} {:>10} {:>14} {:>5}",
            "agent",
            "layout",
            "sigma",
            "1 thread",
            "ns/step",
            "reference",
            "ratio",
            "lockstep",
            "ls scalar",
            "speedup",
            "all cores",
            "ns/step",
            "build ms/seed",
            "load"
        );
    }
    let mut rows = Vec::new();
    for &agent in AGENT_NAMES.iter().filter(|a| chosen(&args.agents, a)) {
        for &layout in LAYOUTS.iter().filter(|l| chosen(&args.layouts, l)) {
            for sigma in SIGMAS
                .into_iter()
                .filter(|s| args.sigmas.is_empty() || args.sigmas.contains(s))
            {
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
                            engine: Default::default(),
                            hyper: None,
                        })
                        .collect()
                };
                let runs = make(args.seeds);
                let (worlds, build) = prepare(&runs)?;
                let (mut engine, mut reference) = (f64::INFINITY, f64::INFINITY);
                for _ in 0..args.rounds {
                    engine = engine.min(engine_ns_per_step(&runs, &worlds, false)?);
                    reference = reference.min(reference_ns_per_step(&runs, &worlds)?);
                }
                drop(worlds);
                let lockstep_seeds = args.seeds.max(2 * lockstep::LANES as u64);
                let lanes_runs = make(lockstep_seeds);
                let job = lockstep::Job::prepare(&lanes_runs)?;
                let (mut lanes, mut lanes_scalar) = (f64::INFINITY, f64::INFINITY);
                for _ in 0..args.rounds {
                    lanes = lanes.min(lockstep_ns_per_step(&job, false)?);
                    lanes_scalar = lanes_scalar.min(lockstep_ns_per_step(&job, true)?);
                }
                drop(job);
                let all_runs = make(args.seeds * cores as u64);
                let (all_worlds, _) = prepare(&all_runs)?;
                let all = engine_ns_per_step(&all_runs, &all_worlds, true)?;
                let row = Row {
                    agent,
                    layout,
                    sigma,
                    ns_per_step: engine,
                    reference_ns_per_step: reference,
                    ratio: engine / reference,
                    lockstep_ns_per_step: lanes,
                    lockstep_scalar_ns_per_step: lanes_scalar,
                    lockstep_speedup: engine / lanes,
                    lockstep_seeds,
                    load: load(),
                    all_cores_ns_per_step: all,
                    build_ms_per_seed: 1e3 * build / args.seeds as f64,
                };
                if !args.json {
                    say!(
                        "{agent:<20} {layout:<6} {sigma:>5} {:>8.1} M {:>10.1} {:>10.1} {:>7.2} {:>10.1} {:>10.1} {:>8.2} {:>8.1} M {:>10.1} {:>14.2} {:>5.2}",
                        1e3 / row.ns_per_step,
                        row.ns_per_step,
                        row.reference_ns_per_step,
                        row.ratio,
                        row.lockstep_ns_per_step,
                        row.lockstep_scalar_ns_per_step,
                        row.lockstep_speedup,
                        1e3 * cores as f64 / row.all_cores_ns_per_step,
                        row.all_cores_ns_per_step,
                        row.build_ms_per_seed,
                        row.load
                    );
                }
                rows.push(row);
            }
        }
    }
    if args.json {
        say!("{}", serde_json::to_string_pretty(&rows)?);
    }
    Ok(())
}

/// The reference loop of one run: the learner of `agent` on `mdp` (with `noise`, one fixed
/// δ draw, if any) under `protocol`, tested on the same world.
struct Reference<'a> {
    mdp: &'a Mdp,
    noise: Option<&'a DeltaEnv>,
    agent: AgentSpec,
    protocol: Protocol,
}

impl Reference<'_> {
    /// The whole protocol for one seed; returns the steps taken, training and test.
    fn run(&self, seed: u64) -> u64 {
        let p = &self.protocol;
        let mut q = vec![0.0f32; self.mdp.n_rows()];
        let mut agent_rng = seed::rng(&[seed, seed::stream::AGENT]);
        let mut env_rng = seed::rng(&[seed, seed::stream::ENV]);
        let mut steps = 0;
        for block in 0..p.blocks {
            for e in 0..p.train_episodes_per_block {
                let index = block * p.train_episodes_per_block + e;
                steps += match self.agent.algorithm {
                    Algorithm::QLearning => {
                        self.qlearning(&mut q, index, &mut agent_rng, &mut env_rng)
                    }
                    Algorithm::Sarsa => self.sarsa(&mut q, index, &mut agent_rng, &mut env_rng),
                    Algorithm::Dqn(_) => unreachable!("the bench runs the tabular agent types"),
                };
            }
            for _ in 0..p.test_episodes {
                steps += self.test(&q, &mut agent_rng, &mut env_rng);
            }
        }
        steps as u64
    }

    /// One step from row `r` of state `s`: (next state, reward, whether it is terminal).
    #[inline]
    fn step(&self, s: usize, r: usize, rng: &mut Rng) -> (usize, f32, bool) {
        let mdp = self.mdp;
        let next = match self.noise {
            Some(env) => env.sample(mdp, r, rng),
            None => {
                let mut x: f64 = rng.random();
                let entries = mdp.entries(r);
                let mut e = entries.end - 1;
                for i in entries {
                    if x < mdp.prob[i] {
                        e = i;
                        break;
                    }
                    x -= mdp.prob[i];
                }
                let next = mdp.next[e] as usize;
                return (next, mdp.reward[e] as f32, mdp.kind[next].is_terminal());
            }
        };
        (
            next,
            mdp.reward_of(s, next) as f32,
            mdp.kind[next].is_terminal(),
        )
    }

    /// The exploring choice among the actions whose Q values are `q`.
    #[inline]
    fn choose(&self, q: &[f32], episode: usize, rng: &mut Rng) -> usize {
        match self.agent.exploration {
            Exploration::Boltzmann(b) => {
                let t = b.temperature as f32;
                let top = q.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let mut w = [0.0f32; 8];
                let mut total = 0.0;
                for (w, &x) in w.iter_mut().zip(q) {
                    *w = ((x - top) / t).exp();
                    total += *w;
                }
                let mut u = rng.random::<f32>() * total;
                for (i, &w) in w[..q.len()].iter().enumerate() {
                    if u < w {
                        return i;
                    }
                    u -= w;
                }
                q.len() - 1
            }
            Exploration::EpsilonGreedy(g) => {
                if rng.random::<f64>() < g.epsilon(episode) {
                    rng.random_range(0..q.len())
                } else {
                    greedy(q, rng)
                }
            }
        }
    }

    /// Q-learning: Q(s,a) += α (r + γ max Q(s',·) − Q(s,a)). Returns the steps taken.
    fn qlearning(&self, q: &mut [f32], episode: usize, agent: &mut Rng, env: &mut Rng) -> usize {
        let mdp = self.mdp;
        let (alpha, gamma) = (self.agent.alpha as f32, self.agent.gamma as f32);
        let mut s = 0;
        for step in 1..=self.protocol.max_steps {
            let rows = mdp.rows(s);
            let a = rows.start + self.choose(&q[rows], episode, agent);
            let (s2, r, done) = self.step(s, a, env);
            let next = if done {
                0.0
            } else {
                q[mdp.rows(s2)]
                    .iter()
                    .copied()
                    .fold(f32::NEG_INFINITY, f32::max)
            };
            q[a] += alpha * (r + gamma * next - q[a]);
            if done {
                return step;
            }
            s = s2;
        }
        self.protocol.max_steps
    }

    /// SARSA: Q(s,a) += α (r + γ Q(s',a') − Q(s,a)), a' the action taken next.
    fn sarsa(&self, q: &mut [f32], episode: usize, agent: &mut Rng, env: &mut Rng) -> usize {
        let mdp = self.mdp;
        let (alpha, gamma) = (self.agent.alpha as f32, self.agent.gamma as f32);
        let mut s = 0;
        let mut a = mdp.rows(s).start + self.choose(&q[mdp.rows(s)], episode, agent);
        for step in 1..=self.protocol.max_steps {
            let (s2, r, done) = self.step(s, a, env);
            if done {
                q[a] += alpha * (r - q[a]);
                return step;
            }
            let rows = mdp.rows(s2);
            let a2 = rows.start + self.choose(&q[rows], episode, agent);
            q[a] += alpha * (r + gamma * q[a2] - q[a]);
            (s, a) = (s2, a2);
        }
        self.protocol.max_steps
    }

    /// A greedy test episode (random ties, no learning). Returns the steps taken.
    fn test(&self, q: &[f32], agent: &mut Rng, env: &mut Rng) -> usize {
        let mut s = 0;
        for step in 1..=self.protocol.max_steps {
            let rows = self.mdp.rows(s);
            let a = rows.start + greedy(&q[rows], agent);
            let (s2, _, done) = self.step(s, a, env);
            if done {
                return step;
            }
            s = s2;
        }
        self.protocol.max_steps
    }
}

/// argmax of `q`, ties broken uniformly at random: one pass that counts the ties, and a
/// second only when there are some.
#[inline]
fn greedy(q: &[f32], rng: &mut Rng) -> usize {
    let (mut best, mut ties) = (0, 1);
    for i in 1..q.len() {
        if q[i] > q[best] {
            (best, ties) = (i, 1);
        } else if q[i] == q[best] {
            ties += 1;
        }
    }
    if ties == 1 {
        return best;
    }
    let pick = rng.random_range(0..ties);
    (best..q.len())
        .filter(|&i| q[i] == q[best])
        .nth(pick)
        .unwrap_or(best)
}
