//! Jobs: runs grouped by everything but their seed, each group trained in lockstep.

use indoor_core::agents::{Algorithm, DqnParams, Streams};
use indoor_core::run::{RunResult, RunSpec, TargetCurve, Worlds};
use indoor_core::seed::{self, stream};
use indoor_core::world::WorldSpec;

use crate::DqnError;
use crate::obs::Observations;
use crate::trainer::{Legal, Seed, Target, Trainer};

/// Labels of the DQN's own streams, next to the core's `agent` and `env` ones.
pub(crate) const INIT: u64 = 0x696e_6974; // "init"
pub(crate) const REPLAY: u64 = 0x7265_706c_6179; // "replay"

/// How often (in ticks) `should_stop` is polled.
const POLL_TICKS: usize = 256;

/// Runs a job's DQN runs, the same contract as `indoor_core::run::run_tabular_job`: results in the job's
/// order, `Ok(None)` if `should_stop` said stop. Runs that differ only by their seed are
/// trained together, batched; each run's result is the same as if it were trained alone (up
/// to the summation order of the batched products, see `net`).
pub fn run_dqn_job(
    runs: &[RunSpec],
    should_stop: &dyn Fn() -> bool,
) -> Result<Option<Vec<RunResult>>, DqnError> {
    let mut params = Vec::with_capacity(runs.len());
    for (index, r) in runs.iter().enumerate() {
        match r.agent.algorithm {
            Algorithm::Dqn(p) => {
                p.check()?;
                params.push(p);
            }
            _ => {
                return Err(DqnError::NotDqn {
                    index,
                    agent: r.agent.name(),
                });
            }
        }
    }
    // Group by the spec with its seed blanked.
    let key = |r: &RunSpec| RunSpec {
        seed: 0,
        ..r.clone()
    };
    let mut groups: Vec<(RunSpec, Vec<usize>)> = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        let k = key(r);
        match groups.iter_mut().find(|(g, _)| *g == k) {
            Some((_, members)) => members.push(i),
            None => groups.push((k, vec![i])),
        }
    }
    let mut results: Vec<Option<RunResult>> = vec![None; runs.len()];
    for (_, members) in groups {
        let specs: Vec<&RunSpec> = members.iter().map(|&i| &runs[i]).collect();
        let Some(out) = run_group(&specs, params[members[0]], should_stop)? else {
            return Ok(None);
        };
        for (i, r) in members.into_iter().zip(out) {
            results[i] = Some(r);
        }
    }
    Ok(Some(
        results
            .into_iter()
            .map(|r| r.expect("every run was run"))
            .collect(),
    ))
}

/// Observations and legal actions of a world's MDP.
pub(crate) fn observe(w: &WorldSpec, worlds: &Worlds) -> Result<(Observations, Legal), DqnError> {
    let mdp = worlds.mdp(w)?;
    Ok((Observations::new(w.layout(), mdp)?, Legal::new(mdp)))
}

/// Trains runs that differ only by their seed, in lockstep.
fn run_group(
    specs: &[&RunSpec],
    params: DqnParams,
    should_stop: &dyn Fn() -> bool,
) -> Result<Option<Vec<RunResult>>, DqnError> {
    let mut worlds = Worlds::new();
    for s in specs {
        worlds.prepare(s)?;
    }
    let first = specs[0];
    let (train_obs, train_legal) = observe(&first.train, &worlds)?;
    let target_obs = first
        .targets
        .iter()
        .map(|t| observe(t, &worlds))
        .collect::<Result<Vec<_>, _>>()?;
    let mut seeds = Vec::with_capacity(specs.len());
    let mut init_rngs = Vec::with_capacity(specs.len());
    for spec in specs {
        let id = spec.identity();
        let ns = spec.noise_seed();
        let mut targets = Vec::with_capacity(spec.targets.len());
        for (j, t) in spec.targets.iter().enumerate() {
            let tid = seed::stable_hash(t.name().as_bytes());
            targets.push(Target {
                world: worlds.exact_world(t, ns)?,
                obs: j,
                streams: Streams {
                    agent: seed::rng(&[spec.sweep_seed, stream::AGENT, id, tid]),
                    env: seed::rng(&[spec.sweep_seed, stream::ENV, id, tid]),
                },
                curve: TargetCurve {
                    target: t.name(),
                    scores: Vec::with_capacity(spec.protocol.blocks),
                    truncated: 0,
                },
            });
        }
        seeds.push(Seed::new(
            worlds.exact_world(&spec.train, ns)?,
            Streams {
                agent: seed::rng(&[spec.sweep_seed, stream::AGENT, id]),
                env: seed::rng(&[spec.sweep_seed, stream::ENV, id]),
            },
            seed::rng(&[spec.sweep_seed, stream::AGENT, id, REPLAY]),
            targets,
            &params,
        ));
        init_rngs.push(seed::rng(&[spec.sweep_seed, stream::AGENT, id, INIT]));
    }
    let mut trainer = Trainer::new(
        params,
        first.protocol,
        seeds,
        &mut init_rngs,
        &train_obs,
        &train_legal,
        &target_obs,
    )?;
    while !trainer.done() {
        if trainer.t.is_multiple_of(POLL_TICKS) && should_stop() {
            return Ok(None);
        }
        trainer.tick()?;
    }
    Ok(Some(
        trainer
            .seeds
            .into_iter()
            .map(|s| RunResult {
                targets: s.targets.into_iter().map(|t| t.curve).collect(),
                train_returns: s.train_returns,
                train_truncated: s.train_truncated,
                visited_states: s.trace.visited_states,
                taken_rows: s.trace.taken_rows,
                steps: s.steps,
            })
            .collect(),
    ))
}
