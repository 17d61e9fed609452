//! The protocol loop: a run's blocks of training and tests, and a job's runs seed by seed.

use crate::agents::{
    AgentSpec, Algorithm, BitSet, Episode, EpisodeOutcome, Keyed, Streams, Trace, qlearning, sarsa,
    sarsa_authors,
};
use crate::explore::greedy;
use crate::fidelity::{Fidelity, NO_STEP_CAP, Variant};
use crate::mdp::Mdp;
use crate::noise::{EpisodeNoise, Phase, World};
use crate::seed::{self, stream};

use super::{Engine, RunError, RunResult, RunSpec, TargetCurve, Worlds, lockstep, validate};

/// The training episode function of a run, chosen once per run.
#[derive(Clone, Copy)]
enum Learner {
    QLearning,
    Sarsa,
    /// `sarsa-update`: the authors' second draw (SPEC 8.2).
    SarsaAuthors,
}

impl Learner {
    fn of(agent: &AgentSpec, fidelity: Fidelity) -> Result<Learner, RunError> {
        Ok(match agent.algorithm {
            Algorithm::QLearning => Learner::QLearning,
            Algorithm::Sarsa if fidelity.contains(Variant::SarsaUpdate) => Learner::SarsaAuthors,
            Algorithm::Sarsa => Learner::Sarsa,
            Algorithm::Dqn(_) => return Err(RunError::NotTabular(agent.name())),
        })
    }

    /// One episode, with the Q values of a state in its own rows or found through `keys`.
    fn episode(
        self,
        keys: Option<&Keyed>,
        q: &mut [f64],
        ep: &Episode,
        rng: &mut Streams,
        trace: &mut Trace,
    ) -> EpisodeOutcome {
        match (self, keys) {
            (Learner::QLearning, None) => qlearning::train_episode(q, ep, rng, trace),
            (Learner::QLearning, Some(k)) => qlearning::train_episode_keyed(q, ep, k, rng, trace),
            (Learner::Sarsa, None) => sarsa::train_episode(q, ep, rng, trace),
            (Learner::Sarsa, Some(k)) => sarsa::train_episode_keyed(q, ep, k, rng, trace),
            (Learner::SarsaAuthors, None) => sarsa_authors::train_episode(q, ep, rng, trace),
            (Learner::SarsaAuthors, Some(k)) => {
                sarsa_authors::train_episode_keyed(q, ep, k, rng, trace)
            }
        }
    }
}

/// Where a SARSA agent that learns during its tests (`sarsa-test-learning`, SPEC 8.3) keeps
/// the Q values of each target state: the training entries of the matching state (by
/// identity, or by picture for an aliased learner), and for a target state the training
/// MDP does not have, entries of its own appended after the training table, starting at 0.
/// The authors key Q by state in a dictionary, so such a state gets an entry the first time
/// it is met and keeps what it learns; that is what these extra entries are (and, since the
/// training MDP never reaches such a state, they are used only on this target). Returns
/// the start of every target state's entries and the number of extra entries.
pub fn test_learning_starts(
    target: &Mdp,
    train_rows: usize,
    row_map: Option<&[Option<u32>]>,
) -> (Vec<u32>, usize) {
    let mut extra = 0;
    let starts = (0..target.n_states())
        .map(|s| {
            let rows = target.rows(s);
            let Some(map) = row_map else {
                return rows.start as u32;
            };
            match rows.clone().next().and_then(|r| map[r]) {
                Some(first) => {
                    // The matching state has the same actions in the same order.
                    debug_assert!(
                        rows.clone()
                            .enumerate()
                            .all(|(i, r)| map[r] == Some(first + i as u32))
                    );
                    first
                }
                None => {
                    let start = (train_rows + extra) as u32;
                    extra += rows.len();
                    start
                }
            }
        })
        .collect();
    (starts, extra)
}

/// Runs the protocol: `blocks` × (train `train_episodes_per_block` episodes, then test
/// `test_episodes` greedy episodes on every target), under the run's effective fidelity.
pub fn run(spec: &RunSpec, worlds: &Worlds) -> Result<RunResult, RunError> {
    let fidelity = spec.effective_fidelity();
    validate(spec, fidelity)?;
    let p = spec.protocol;
    let max_steps = if fidelity.contains(Variant::NoStepCap) {
        NO_STEP_CAP
    } else {
        p.max_steps
    };
    let learner = Learner::of(&spec.agent, fidelity)?;
    let test_learning = fidelity.contains(Variant::SarsaTestLearning);
    let aliased = fidelity.contains(Variant::AliasedBall);
    let id = spec.identity();
    let generator = spec.noise_generator();
    let train_noise = worlds.episode_noise(&spec.train, spec.noise_seed(), fidelity, generator)?;
    let train = worlds.world(
        &spec.train,
        spec.noise_seed(),
        fidelity,
        generator,
        train_noise.as_ref(),
    )?;
    let train_key = spec.train.mdp_key(fidelity);
    let mdp = train.mdp;
    let alias = if aliased {
        Some(Keyed {
            start: worlds
                .aliases
                .get(&train_key)
                .ok_or_else(|| RunError::NotPrepared(spec.train.name()))?,
        })
    } else {
        None
    };
    let mut streams = Streams {
        agent: seed::rng(&[spec.sweep_seed, stream::AGENT, id]),
        env: seed::rng(&[spec.sweep_seed, stream::ENV, id]),
    };
    let mut trace = Trace {
        visited_states: BitSet::new(mdp.n_states()),
        taken_rows: BitSet::new(mdp.n_rows()),
    };

    struct Target<'a> {
        world: World<'a>,
        noise: Option<&'a EpisodeNoise>,
        row_map: Option<&'a [Option<u32>]>,
        /// Under `sarsa-test-learning`: the Q entries of each target state.
        learning: Option<Vec<u32>>,
        streams: Streams,
        curve: TargetCurve,
    }
    let target_noise = spec
        .targets
        .iter()
        .map(|t| worlds.episode_noise(t, spec.noise_seed(), fidelity, generator))
        .collect::<Result<Vec<_>, _>>()?;
    let mut extra_rows = 0;
    let mut targets = Vec::with_capacity(spec.targets.len());
    for (t, noise) in spec.targets.iter().zip(&target_noise) {
        let row_map = if !aliased && t.mdp_key(fidelity) == train_key {
            None
        } else {
            let pair = (train_key.clone(), t.mdp_key(fidelity), aliased);
            Some(
                worlds
                    .row_maps
                    .get(&pair)
                    .ok_or_else(|| RunError::NotPrepared(t.name()))?
                    .as_slice(),
            )
        };
        let world = worlds.world(t, spec.noise_seed(), fidelity, generator, noise.as_ref())?;
        let learning = if test_learning {
            let (starts, extra) =
                test_learning_starts(world.mdp, mdp.n_rows() + extra_rows, row_map);
            extra_rows += extra;
            Some(starts)
        } else {
            None
        };
        let tid = seed::stable_hash(t.name().as_bytes());
        targets.push(Target {
            world,
            noise: noise.as_ref(),
            row_map,
            learning,
            streams: Streams {
                agent: seed::rng(&[spec.sweep_seed, stream::AGENT, id, tid]),
                env: seed::rng(&[spec.sweep_seed, stream::ENV, id, tid]),
            },
            curve: TargetCurve {
                target: t.name(),
                scores: Vec::with_capacity(p.blocks),
                truncated: 0,
            },
        });
    }
    // Training uses the first n_rows entries; a test-learning target's own states follow.
    let mut q = vec![0.0; mdp.n_rows() + extra_rows];

    // Where learning tests go: not part of the result (the trace is the training's).
    let largest = |size: fn(&Mdp) -> usize| targets.iter().map(|t| size(t.world.mdp)).max();
    let mut test_trace = Trace {
        visited_states: BitSet::new(largest(Mdp::n_states).unwrap_or(0)),
        taken_rows: BitSet::new(largest(Mdp::n_rows).unwrap_or(0)),
    };
    let mut train_returns = Vec::with_capacity(p.blocks * p.train_episodes_per_block);
    let mut train_truncated = 0;
    let mut steps = 0u64;
    for block in 0..p.blocks {
        for e in 0..p.train_episodes_per_block {
            let index = block * p.train_episodes_per_block + e;
            if let Some(noise) = &train_noise {
                noise.begin(Phase::Train, index as u64);
            }
            let ep = Episode {
                world: train,
                agent: &spec.agent,
                index,
                max_steps,
            };
            let out = learner.episode(alias.as_ref(), &mut q, &ep, &mut streams, &mut trace);
            train_returns.push(out.ret);
            train_truncated += out.truncated as u32;
            steps += out.steps as u64;
        }
        for t in &mut targets {
            let mut total = 0.0;
            for j in 0..p.test_episodes {
                if let Some(noise) = t.noise {
                    noise.begin(Phase::Test, (block * p.test_episodes + j) as u64);
                }
                let (ret, n, truncated) = match &t.learning {
                    None => test_episode(&q, t.row_map, t.world, max_steps, &mut t.streams),
                    Some(starts) => {
                        // Exploring as in training after the first episode (ε-greedy's ε
                        // is that of any later episode).
                        let ep = Episode {
                            world: t.world,
                            agent: &spec.agent,
                            index: (block + 1) * p.train_episodes_per_block,
                            max_steps,
                        };
                        let keys = Keyed { start: starts };
                        let out = learner.episode(
                            Some(&keys),
                            &mut q,
                            &ep,
                            &mut t.streams,
                            &mut test_trace,
                        );
                        (out.ret, out.steps, out.truncated)
                    }
                };
                total += ret;
                steps += n as u64;
                t.curve.truncated += truncated as u32;
            }
            t.curve.scores.push(total / p.test_episodes as f64);
        }
    }
    Ok(RunResult {
        targets: targets.into_iter().map(|t| t.curve).collect(),
        train_returns,
        train_truncated,
        visited_states: trace.visited_states,
        taken_rows: trace.taken_rows,
        steps,
    })
}

/// One greedy episode on a target: no learning, no exploration. `row_map` maps the target's
/// rows to the training Q table's; a row with no match (a state never in the training MDP)
/// has Q = 0. Returns (return, steps, truncated).
fn test_episode(
    q: &[f64],
    row_map: Option<&[Option<u32>]>,
    world: World,
    max_steps: usize,
    rng: &mut Streams,
) -> (f64, usize, bool) {
    let mdp = world.mdp;
    let mut s = 0;
    let mut ret = 0.0;
    let mut values = [0.0; 8];
    for step in 1..=max_steps {
        let rows = mdp.rows(s);
        let n = rows.len();
        let a = match row_map {
            None => rows.start + greedy(&q[rows], &mut rng.agent),
            Some(map) => {
                for (v, r) in values.iter_mut().zip(rows.clone()) {
                    *v = map[r].map_or(0.0, |tr| q[tr as usize]);
                }
                rows.start + greedy(&values[..n], &mut rng.agent)
            }
        };
        let (s_next, r, done) = world.play(s, a, &mut rng.env);
        ret += r;
        s = s_next;
        if done {
            return (ret, step, false);
        }
    }
    (ret, max_steps, true)
}

/// Runs a job's runs, each on its engine ([`Engine::of`]): the lockstep engine's in lanes,
/// the others seed by seed so that each seed's δ-environments are built once and shared by
/// its runs (L and G of a seed face the same draw). Results come back in the job's order. `should_stop` is polled between runs; `Ok(None)` means it said stop.
pub fn run_tabular_job(
    runs: &[RunSpec],
    should_stop: &dyn Fn() -> bool,
) -> Result<Option<Vec<RunResult>>, RunError> {
    let (lanes, sequential): (Vec<usize>, Vec<usize>) =
        (0..runs.len()).partition(|&i| Engine::of(&runs[i]) == Engine::Lockstep);
    if lanes.is_empty() {
        return run_sequential_job(runs, should_stop);
    }
    let pick = |idx: &[usize]| -> Vec<RunSpec> { idx.iter().map(|&i| runs[i].clone()).collect() };
    let Some(from_lanes) = lockstep::run_job(&pick(&lanes), should_stop)? else {
        return Ok(None);
    };
    let Some(from_sequential) = run_sequential_job(&pick(&sequential), should_stop)? else {
        return Ok(None);
    };
    let mut out: Vec<Option<RunResult>> = vec![None; runs.len()];
    for (i, r) in lanes
        .into_iter()
        .chain(sequential)
        .zip(from_lanes.into_iter().chain(from_sequential))
    {
        out[i] = Some(r);
    }
    Ok(Some(
        out.into_iter()
            .map(|r| r.expect("every run was run"))
            .collect(),
    ))
}

/// [`run_tabular_job`] on the sequential engine, whatever the runs ask for.
fn run_sequential_job(
    runs: &[RunSpec],
    should_stop: &dyn Fn() -> bool,
) -> Result<Option<Vec<RunResult>>, RunError> {
    let mut seeds: Vec<u64> = Vec::new();
    for r in runs {
        if !seeds.contains(&r.seed) {
            seeds.push(r.seed);
        }
    }
    let mut results: Vec<Option<RunResult>> = vec![None; runs.len()];
    let mut worlds = Worlds::new();
    for seed in seeds {
        worlds.clear_noise();
        let mine: Vec<usize> = (0..runs.len()).filter(|&i| runs[i].seed == seed).collect();
        for &i in &mine {
            worlds.prepare(&runs[i])?;
        }
        for &i in &mine {
            if should_stop() {
                return Ok(None);
            }
            results[i] = Some(run(&runs[i], &worlds)?);
        }
    }
    Ok(Some(
        results
            .into_iter()
            .map(|r| r.expect("every run was run"))
            .collect(),
    ))
}

#[cfg(test)]
mod tests {
    use super::super::tests::{spec, world};
    use super::*;

    #[test]
    fn a_run_is_the_same_alone_or_in_a_job_and_a_job_keeps_its_order() {
        let clean = world("v2", "random", 0.0);
        let noisy = world("v2", "random", 0.5);
        let runs = vec![
            spec(noisy.clone(), vec![noisy.clone()], 1),
            spec(clean.clone(), vec![noisy.clone(), clean.clone()], 0),
            spec(clean.clone(), vec![noisy.clone(), clean.clone()], 1),
        ];
        let together = run_tabular_job(&runs, &|| false).unwrap().unwrap();
        assert_eq!(together.len(), 3);
        for (r, result) in runs.iter().zip(&together) {
            let alone = run_tabular_job(std::slice::from_ref(r), &|| false)
                .unwrap()
                .unwrap();
            assert_eq!(&alone[0], result);
            assert_eq!(result.targets.len(), r.targets.len());
            assert_eq!(result.train_returns.len(), 6);
            assert!(result.targets.iter().all(|t| t.scores.len() == 2));
        }
        // Seeds differ, so do their runs.
        assert_ne!(together[1].train_returns, together[2].train_returns);
    }

    #[test]
    fn a_job_told_to_stop_returns_none() {
        let clean = world("v2", "random", 0.0);
        let runs = vec![spec(clean.clone(), vec![clean], 0)];
        assert_eq!(run_tabular_job(&runs, &|| true).unwrap(), None);
    }
}
