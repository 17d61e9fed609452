//! `indoor bench model`: plain wall-clock timings of the exact model (no harness).
//!
//! - enumeration time of every structural variant (layouts × dynamics);
//! - δ-draw build rate (noise values per second) for v2, p2, b1, by the block generator
//!   (the sequential engine's) and the hashed one (the lockstep engine's);
//! - ns per noisy step (`DeltaEnv::sample`) at σ = 0.1 and 0.5 by each generator, against
//!   the noise-free sampler.
//!
//! Each figure is the median over repetitions that together take at least a fixed time.

use std::hint::black_box;
use std::io::Write;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use rand::RngExt;

use indoor_core::games::{Dynamics, experiment_dynamics};
use indoor_core::layout::{BUILTIN, Layout, builtin};
use indoor_core::mdp::Mdp;
use indoor_core::noise::{DeltaEnv, Generator, Sign, UnitNoise, sample_standard};
use indoor_core::seed;
use indoor_core::sigma::Sigma;

use clap::Args;

#[derive(Debug, Args)]
pub struct BenchModelArgs {
    /// Fewer repetitions and samples (a smoke run; the figures are rougher).
    #[arg(long)]
    pub quick: bool,
}

struct Budget {
    min_time: Duration,
    min_reps: usize,
    samples: usize,
}

/// Median seconds of one call of `f`, repeated until `budget` is spent.
fn time<T>(budget: &Budget, mut f: impl FnMut() -> T) -> f64 {
    let mut times = Vec::new();
    let started = Instant::now();
    while times.len() < budget.min_reps || started.elapsed() < budget.min_time {
        let t = Instant::now();
        black_box(f());
        times.push(t.elapsed().as_secs_f64());
        if times.len() >= 10_000 {
            break;
        }
    }
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

fn load(name: &str, dynamics: &str) -> Result<(Layout, Dynamics)> {
    let layout = Layout::parse(name, builtin(name).expect("built-in")).map_err(|e| anyhow!(e))?;
    let d: Dynamics = dynamics.parse().map_err(|e| anyhow!("{e}"))?;
    Ok((layout, d))
}

fn build(name: &str, dynamics: &str) -> Result<Mdp> {
    let (layout, d) = load(name, dynamics)?;
    Mdp::build(&layout, d).map_err(|e| anyhow!(e))
}

pub fn execute(args: &BenchModelArgs) -> Result<()> {
    let budget = if args.quick {
        Budget {
            min_time: Duration::from_millis(20),
            min_reps: 1,
            samples: 200_000,
        }
    } else {
        Budget {
            min_time: Duration::from_millis(300),
            min_reps: 5,
            samples: 4_000_000,
        }
    };
    let mut out = std::io::stdout().lock();
    if cfg!(debug_assertions) {
        writeln!(
            out,
            "note: a debug build; run `cargo run --release -p indoor-coordinator -- bench model` for real figures\n"
        )?;
    }

    writeln!(out, "Enumeration (Mdp::build, median)")?;
    writeln!(
        out,
        "{:<20} {:>7} {:>7} {:>9} {:>10} {:>13}",
        "mdp", "states", "rows", "non-zeros", "time ms", "states/s"
    )?;
    for (name, text) in BUILTIN {
        let layout = Layout::parse(name, text).map_err(|e| anyhow!(e))?;
        for d in experiment_dynamics(layout.game) {
            let dynamics: Dynamics = d.parse().map_err(|e| anyhow!("{e}"))?;
            let mdp = Mdp::build(&layout, dynamics).map_err(|e| anyhow!(e))?;
            let secs = time(&budget, || {
                Mdp::build(&layout, dynamics).map(|m| m.n_entries())
            });
            writeln!(
                out,
                "{:<20} {:>7} {:>7} {:>9} {:>10.3} {:>13.0}",
                format!("{name}/{d}"),
                mdp.n_states(),
                mdp.n_rows(),
                mdp.n_entries(),
                secs * 1e3,
                mdp.n_states() as f64 / secs
            )?;
        }
    }

    const GENERATORS: [Generator; 2] = [Generator::Blocks, Generator::Hashed];
    let noisy = [("v2", "random"), ("p2", "random"), ("b1", "deterministic")];
    writeln!(
        out,
        "\nδ-environment build (a unit draw by each generator, median)"
    )?;
    writeln!(
        out,
        "{:<20} {:>12} {:>10} {:>14} {:>10} {:>14}",
        "mdp", "values", "blocks ms", "M values/s", "hashed ms", "M values/s"
    )?;
    let mut mdps = Vec::new();
    for (name, d) in noisy {
        let mdp = build(name, d)?;
        let values = mdp.n_rows() * mdp.n_states();
        let secs = GENERATORS.map(|g| {
            time(&budget, || {
                UnitNoise::with_sign(&mdp, 1, Sign::Abs, g).generator()
            })
        });
        writeln!(
            out,
            "{:<20} {:>12} {:>10.3} {:>14.1} {:>10.3} {:>14.1}",
            mdp.name,
            values,
            secs[0] * 1e3,
            values as f64 / secs[0] / 1e6,
            secs[1] * 1e3,
            values as f64 / secs[1] / 1e6
        )?;
        mdps.push(mdp);
    }

    writeln!(
        out,
        "\nNoisy step (DeltaEnv::sample on uniformly drawn rows, {} samples; blocks and hashed generators)",
        budget.samples
    )?;
    writeln!(
        out,
        "{:<20} {:>14} {:>12} {:>12} {:>12} {:>12}",
        "mdp", "noise-free ns", "σ=0.1 blocks", "σ=0.1 hashed", "σ=0.5 blocks", "σ=0.5 hashed"
    )?;
    for mdp in &mdps {
        let mut rng = seed::rng(&[0xbe_4c4, mdp.identity]);
        let rows: Vec<usize> = (0..4096)
            .map(|_| rng.random_range(0..mdp.n_rows()))
            .collect();
        let n = budget.samples;
        let per_step = |f: &mut dyn FnMut(usize, &mut seed::Rng) -> usize| {
            let mut rng = seed::rng(&[7]);
            let started = Instant::now();
            let mut acc = 0usize;
            for i in 0..n {
                acc = acc.wrapping_add(f(rows[i & 4095], &mut rng));
            }
            black_box(acc);
            started.elapsed().as_secs_f64() * 1e9 / n as f64
        };
        let plain = per_step(&mut |r, rng| sample_standard(mdp, r, rng.random::<f64>()));
        let mut noisy_ns = Vec::new();
        for sigma in [0.1, 0.5] {
            for g in GENERATORS {
                let unit = Arc::new(UnitNoise::with_sign(mdp, 1, Sign::Abs, g));
                let env = DeltaEnv::scaled(unit, Sigma::new(sigma).expect("a noise level"));
                noisy_ns.push(per_step(&mut |r, rng| env.sample(mdp, r, rng)));
            }
        }
        writeln!(
            out,
            "{:<20} {:>14.1} {:>12.1} {:>12.1} {:>12.1} {:>12.1}",
            mdp.name, plain, noisy_ns[0], noisy_ns[1], noisy_ns[2], noisy_ns[3]
        )?;
    }
    Ok(())
}
