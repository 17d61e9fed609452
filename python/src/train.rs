//! In-process training, as `indoor train` does it (coordinator/src/commands/train.rs): one
//! run spec per seed, run by the runner's `run_job` without the GIL (tabular seeds one a task
//! on rayon's pool, the DQN's seeds together, batched), the same numbers for the same
//! arguments. The calling thread keeps the GIL only to report
//! progress and to notice Ctrl-C, which stops the runs between seeds.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Duration;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;

use indoor_core::agents::{AgentSpec, Algorithm};
use indoor_core::explore::Exploration;
use indoor_core::fidelity::Fidelity;
use indoor_core::run::{Protocol, RunResult, RunSpec};
use indoor_core::stats;
use indoor_core::world::WorldSpec;
use indoor_runner::run_job;

use crate::world::{check_sigma, load_layout, parse_dynamics};
use crate::{guard, value_error};

/// The most seeds one call runs (as `indoor train`): every seed's results are held in memory.
const MAX_SEEDS: u64 = 100_000;

/// The agent type with the hyper-parameters of `hyper` set (alpha, gamma, temperature for
/// Boltzmann exploration, epsilon_first and epsilon_later for ε-greedy), or for the DQN those
/// of `dqn` (`key=value` assignments with the keys of a sweep file's `[dqn]` table, as
/// `indoor train --dqn`).
fn agent_spec(name: &str, hyper: &[(String, f64)], dqn: &[String]) -> Result<AgentSpec, String> {
    let mut agent: AgentSpec = name.parse().map_err(|e| format!("agent: {e}"))?;
    if let Algorithm::Dqn(_) = agent.algorithm {
        if let Some((key, _)) = hyper.first() {
            return Err(format!(
                "hyper {key:?}: not a hyper-parameter of dqn-egreedy: the keys of a sweep file's [dqn] table (learning_rate, gamma, batch_size, ...)"
            ));
        }
        let params = indoor_core::plan::dqn_params(dqn).map_err(|e| format!("hyper {e}"))?;
        return Ok(AgentSpec::dqn(params));
    }
    if let Some(first) = dqn.first() {
        return Err(format!(
            "hyper {first:?}: DQN hyper-parameters are for dqn-egreedy, not {name}"
        ));
    }
    let keys = match agent.exploration {
        Exploration::Boltzmann(_) => "alpha, gamma, temperature",
        Exploration::EpsilonGreedy(_) => "alpha, gamma, epsilon_first, epsilon_later",
    };
    for (key, value) in hyper {
        let v = *value;
        let unit = (0.0..=1.0).contains(&v);
        let (slot, fits) = match (key.as_str(), &mut agent.exploration) {
            ("alpha", _) => (&mut agent.alpha, v > 0.0 && v <= 1.0),
            ("gamma", _) => (&mut agent.gamma, unit),
            ("temperature", Exploration::Boltzmann(b)) => {
                (&mut b.temperature, v.is_finite() && v > 0.0)
            }
            ("epsilon_first", Exploration::EpsilonGreedy(e)) => (&mut e.first_episode, unit),
            ("epsilon_later", Exploration::EpsilonGreedy(e)) => (&mut e.later, unit),
            _ => {
                return Err(format!(
                    "hyper {key:?}: not a hyper-parameter of {name}: {keys}"
                ));
            }
        };
        if !fits {
            return Err(format!(
                "hyper {key}={v}: out of range (alpha in (0, 1], gamma and the epsilons in [0, 1], temperature > 0)"
            ));
        }
        *slot = v;
    }
    Ok(agent)
}

/// Trains `seeds` agents; returns a dict: per target its name, `scores` (seeds × blocks),
/// `truncated` per seed, and the core's `curve_mean`, `curve_sem` (as `indoor train --json`);
/// `train_returns` (seeds × episodes), `steps`, `seconds`.
#[pyfunction]
#[pyo3(signature = (layout, agent, dynamics=None, sigma=0.0, seeds=20, test_on=Vec::new(), fidelity="exact", blocks=100, block_size=10, test_episodes=10, max_steps=1000, sweep_seed=1, hyper=Vec::new(), progress=None, dqn=Vec::new()))]
#[allow(clippy::too_many_arguments)]
pub fn train<'py>(
    py: Python<'py>,
    layout: &str,
    agent: &str,
    dynamics: Option<&str>,
    sigma: f64,
    seeds: u64,
    test_on: Vec<(String, f64)>,
    fidelity: &str,
    blocks: usize,
    block_size: usize,
    test_episodes: usize,
    max_steps: usize,
    sweep_seed: u64,
    hyper: Vec<(String, f64)>,
    progress: Option<Bound<'py, PyAny>>,
    dqn: Vec<String>,
) -> PyResult<Bound<'py, PyDict>> {
    let layout = load_layout(layout).map_err(value_error)?;
    let agent = agent_spec(agent, &hyper, &dqn).map_err(value_error)?;
    if seeds == 0 || seeds > MAX_SEEDS {
        return Err(value_error(format!(
            "seeds must be in 1 .. {MAX_SEEDS}, got {seeds}"
        )));
    }
    if blocks == 0 || block_size == 0 || test_episodes == 0 || max_steps == 0 {
        return Err(value_error(
            "blocks, block_size, test_episodes and max_steps must be at least 1".into(),
        ));
    }
    let layout = std::sync::Arc::new(layout);
    let world = |dynamics: Option<&str>, sigma: f64, what: &str| -> Result<WorldSpec, String> {
        let sigma = check_sigma(sigma).map_err(|e| format!("{what}: {e}"))?;
        let dynamics = parse_dynamics(dynamics, layout.game).map_err(|e| format!("{what}: {e}"))?;
        WorldSpec::new(layout.clone(), dynamics, sigma).map_err(|e| format!("{what}: {e}"))
    };
    let train_world = world(dynamics, sigma, "dynamics").map_err(value_error)?;
    let mut targets = Vec::new();
    for (d, s) in &test_on {
        targets.push(world(Some(d), *s, &format!("test_on ({d:?}, {s})")).map_err(value_error)?);
    }
    if targets.is_empty() {
        targets.push(train_world.clone());
    }
    let asked: Fidelity = fidelity
        .parse()
        .map_err(|e| value_error(format!("fidelity: {e}")))?;
    let fidelity = asked.effective(layout.game, agent.algorithm);
    let protocol = Protocol {
        blocks,
        train_episodes_per_block: block_size,
        test_episodes,
        max_steps,
    };
    let runs: Vec<RunSpec> = (0..seeds)
        .map(|seed| RunSpec {
            train: train_world.clone(),
            targets: targets.clone(),
            agent,
            protocol,
            sweep_seed,
            seed,
            fidelity,
            engine: Default::default(),
            hyper: None,
        })
        .collect();

    let progress: Option<Py<PyAny>> = progress.map(Bound::unbind);
    let done = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let started = std::time::Instant::now();
    let results: Vec<RunResult> = py.detach(|| -> PyResult<Vec<RunResult>> {
        std::thread::scope(|scope| {
            let work = scope.spawn(|| {
                guard(|| {
                    let should_stop = || stop.load(Ordering::Relaxed);
                    if let Algorithm::Dqn(_) = agent.algorithm {
                        // All seeds in one job, as `indoor train`: they train in lockstep,
                        // batched, each with the numbers it has alone.
                        let out =
                            run_job(&runs, &should_stop).map_err(|e| value_error(e.to_string()))?;
                        done.store(runs.len(), Ordering::Relaxed);
                        return Ok(match out {
                            Some(results) => results.into_iter().map(|r| Some(vec![r])).collect(),
                            None => vec![None],
                        });
                    }
                    // One seed a task: each builds its own δ-environments.
                    runs.par_iter()
                        .map(|r| {
                            let out = run_job(std::slice::from_ref(r), &should_stop)
                                .map_err(|e| value_error(e.to_string()))?;
                            done.fetch_add(1, Ordering::Relaxed);
                            Ok(out)
                        })
                        .collect::<PyResult<Vec<_>>>()
                })
            });
            let mut reported = 0;
            let mut interrupted = None;
            while !work.is_finished() {
                std::thread::sleep(Duration::from_millis(50));
                let now = done.load(Ordering::Relaxed);
                let outcome = Python::attach(|py| -> PyResult<()> {
                    py.check_signals()?;
                    if let Some(p) = &progress
                        && now != reported
                    {
                        p.bind(py).call1((now, runs.len()))?;
                    }
                    Ok(())
                });
                reported = now;
                if let Err(e) = outcome {
                    stop.store(true, Ordering::Relaxed);
                    interrupted.get_or_insert(e);
                }
            }
            let out = work.join().expect("guarded: the runs do not panic through");
            if let Some(e) = interrupted {
                return Err(e);
            }
            let out = out?;
            if let Some(p) = &progress
                && reported != runs.len()
            {
                Python::attach(|py| p.bind(py).call1((runs.len(), runs.len())).map(|_| ()))?;
            }
            out.into_iter()
                .map(|r| {
                    r.map(|mut v| v.remove(0))
                        .ok_or_else(|| value_error("the runs were stopped".into()))
                })
                .collect()
        })
    })?;
    let seconds = started.elapsed().as_secs_f64();

    let out = PyDict::new(py);
    let target_list = PyList::empty(py);
    for (i, t) in targets.iter().enumerate() {
        let curves: Vec<&[f64]> = results
            .iter()
            .map(|r| r.targets[i].scores.as_slice())
            .collect();
        let per_block = stats::curve_mean_sem(&curves).map_err(|e| value_error(e.to_string()))?;
        let mut scores = Array2::zeros((results.len(), blocks));
        for (k, c) in curves.iter().enumerate() {
            for (b, &x) in c.iter().enumerate() {
                scores[(k, b)] = x;
            }
        }
        let d = PyDict::new(py);
        d.set_item("target", t.name())?;
        d.set_item("scores", scores.into_pyarray(py))?;
        d.set_item(
            "truncated",
            PyArray1::from_vec(
                py,
                results
                    .iter()
                    .map(|r| r.targets[i].truncated as i64)
                    .collect(),
            ),
        )?;
        d.set_item(
            "curve_mean",
            PyArray1::from_vec(py, per_block.iter().map(|b| b.mean).collect()),
        )?;
        d.set_item(
            "curve_sem",
            PyArray1::from_vec(py, per_block.iter().map(|b| b.sem).collect()),
        )?;
        target_list.append(d)?;
    }
    let episodes = blocks * block_size;
    let mut train_returns = Array2::zeros((results.len(), episodes));
    for (k, r) in results.iter().enumerate() {
        for (e, &x) in r.train_returns.iter().enumerate() {
            train_returns[(k, e)] = x;
        }
    }
    out.set_item("layout", &layout.name)?;
    out.set_item("train", train_world.name())?;
    out.set_item("agent", agent.name())?;
    out.set_item("fidelity", fidelity.to_string())?;
    out.set_item("seeds", seeds)?;
    out.set_item("targets", target_list)?;
    out.set_item("train_returns", train_returns.into_pyarray(py))?;
    out.set_item(
        "train_truncated",
        PyArray1::from_vec(
            py,
            results.iter().map(|r| r.train_truncated as i64).collect(),
        ),
    )?;
    out.set_item("steps", results.iter().map(|r| r.steps).sum::<u64>())?;
    out.set_item("seconds", seconds)?;
    Ok(out)
}
