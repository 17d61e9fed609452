//! R*: the optimal expected return of each target, by dynamic programming on its explicit
//! model, computed once per (model, draw) and spread over the cores.

use std::collections::HashMap;

use super::models::Models;
use super::{Options, effective};
use rayon::prelude::*;

use crate::agents::AgentSpec;
use crate::dp;
use crate::fidelity::Fidelity;
use crate::games::GameError;
use crate::noise::{DeltaEnv, Sign, UnitNoise};
use crate::plan::{Comparison, Sweep};
use crate::run::{noise_seed, noise_sign};
use crate::world::MdpKey;

/// What R* of a cell's target depends on: the target, its model under the cell's effective
/// variant set, the sign rule of its δ draws and how many draws (the sweep's seeds and step
/// cap are the same for every cell of a sweep).
pub(super) type StarKey = (String, MdpKey, bool, usize);

pub(super) fn star_key(
    fidelity: Fidelity,
    c: &Comparison,
    agent: &AgentSpec,
    draws: usize,
) -> StarKey {
    let eff = effective(fidelity, c, agent);
    (
        c.target.name(),
        c.target.mdp_key(eff),
        noise_sign(eff) == crate::noise::Sign::Clipped,
        draws,
    )
}

/// R* (and its δ draws) of the targets of a sweep's cells, computed before the runs are read:
/// the dynamic programming needs its dense noise rows (up to 40 MB a target for the paper's
/// MDPs) only while the runs are not in memory, and variant sets that leave a target's model
/// alone share its R*. Only values; [`analyse_with`] computes any it is not given.
#[derive(Debug, Clone, Default)]
pub struct OptimalReturns {
    pub(super) values: HashMap<StarKey, (f64, usize)>,
}

impl OptimalReturns {
    /// R* of the target of every cell of every variant set of `sweep`, each computed once, on
    /// every core.
    pub fn of_sweep(sweep: &Sweep, options: Options) -> Result<OptimalReturns, GameError> {
        let mut out = OptimalReturns::default();
        for &fidelity in &sweep.fidelities {
            let models = Models::new(sweep, fidelity)?;
            let mut needed: Vec<(StarKey, (&Comparison, Fidelity))> = Vec::new();
            for c in &sweep.comparisons {
                for agent in &sweep.agents {
                    let key = star_key(fidelity, c, agent, options.regret_noise_draws);
                    if !out.values.contains_key(&key) && !needed.iter().any(|(k, _)| *k == key) {
                        needed.push((key, (c, effective(fidelity, c, agent))));
                    }
                }
            }
            let targets: Vec<(&Comparison, Fidelity)> = needed.iter().map(|(_, t)| *t).collect();
            let stars = r_stars(sweep, &targets, &models, options.regret_noise_draws);
            out.values
                .extend(needed.into_iter().map(|(k, _)| k).zip(stars));
        }
        Ok(out)
    }

    /// Every value, in a stable order (target, model, sign rule, draws): what a store keeps
    /// of R* so that a report need not solve it again.
    pub fn entries(&self) -> Vec<OptimalReturn> {
        let mut keyed: Vec<_> = self.values.iter().collect();
        keyed.sort_by(|a, b| a.0.cmp(b.0));
        keyed
            .into_iter()
            .map(
                |((target, (layout_text, dynamics, physics), clipped, draws), &(r_star, n))| {
                    OptimalReturn {
                        target: target.clone(),
                        layout_text: layout_text.clone(),
                        model_dynamics: dynamics.clone(),
                        physics: *physics,
                        clipped: *clipped,
                        draws: *draws,
                        r_star,
                        noise_draws: n,
                    }
                },
            )
            .collect()
    }

    /// The values of [`OptimalReturns::entries`].
    pub fn from_entries(entries: impl IntoIterator<Item = OptimalReturn>) -> OptimalReturns {
        OptimalReturns {
            values: entries
                .into_iter()
                .map(|e| {
                    (
                        (
                            e.target,
                            (e.layout_text, e.model_dynamics, e.physics),
                            e.clipped,
                            e.draws,
                        ),
                        (e.r_star, e.noise_draws),
                    )
                })
                .collect(),
        }
    }
}

/// One R* of [`OptimalReturns`]: a cell's target under a model and sign rule, over the first
/// `draws` δ draws, and its value.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimalReturn {
    /// The target world's name, e.g. `v2/random/0.5`.
    pub target: String,
    /// The model it is solved in: layout text, dynamics built, authors' physics.
    pub layout_text: String,
    pub model_dynamics: String,
    pub physics: bool,
    /// δ clipped at 0 (`signed-noise`) instead of |δ|.
    pub clipped: bool,
    /// The draws asked for ([`Options::regret_noise_draws`]).
    pub draws: usize,
    pub r_star: f64,
    /// The draws R* is the mean over (0 for a noise-free target).
    pub noise_draws: usize,
}

/// R* of the targets of cells (with their effective sets), each the mean over the δ draws
/// of its first seeds for a noisy one: every (target, draw) is one dynamic programme, all of
/// them spread over every core (a sweep's targets have 1 or `draws` of them, so per target
/// the last ones would leave cores idle).
///
/// R* of a target under its effective set: dynamic programming on its explicit model
/// (as `physics` and `teleport-noop` build it; δ with the sign rule of `signed-noise`). Under
/// `jump`, `noise-per-episode` and `aliased-ball` the agents play something the explicit
/// model does not hold (docs/fidelity.md); R* is then that of the model.
pub(super) fn r_stars(
    sweep: &Sweep,
    targets: &[(&Comparison, Fidelity)],
    models: &Models,
    draws: usize,
) -> Vec<(f64, usize)> {
    let horizon = sweep.protocol.max_steps;
    // The draws the tabular runs face (a DQN run of a lockstep sweep faces the block
    // generator's draws, which estimate the same expectation).
    let generator = sweep.engine.noise_generator();
    let draws = draws.clamp(1, sweep.seeds.max(1) as usize);
    // One programme per model and draw: the targets of one MDP and sign rule at several σ
    // share the draw's unit noise, and are solved together (one pass over it a sweep).
    type Programme = (MdpKey, Sign, Option<u64>);
    let mut programmes: Vec<(Programme, Vec<usize>)> = Vec::new();
    for (t, (c, eff)) in targets.iter().enumerate() {
        let key = c.target.mdp_key(*eff);
        let own: Vec<Option<u64>> = if c.target.sigma().is_zero() {
            vec![None]
        } else {
            (0..draws as u64).map(Some).collect()
        };
        for draw in own {
            // A noise-free target is a programme of its own.
            let programme = (key.clone(), noise_sign(*eff), draw);
            match programmes
                .iter_mut()
                .find(|(p, _)| draw.is_some() && *p == programme)
            {
                Some((_, members)) => members.push(t),
                None => programmes.push((programme, vec![t])),
            }
        }
    }
    // The costliest first (a dense sweep is rows × states products per world; the noise-free
    // ones are cheap), so that the last to finish are short and no core waits on a long one.
    let cost = |i: usize| {
        let ((_, _, draw), members) = &programmes[i];
        let (c, eff) = targets[members[0]];
        let mdp = models.get(&c.target, eff);
        mdp.n_rows() * draw.map_or(1, |_| mdp.n_states() * members.len())
    };
    let mut order: Vec<usize> = (0..programmes.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(cost(i)));
    // Each programme on its own core (rayon keeps the results in `order`'s order).
    let solved: Vec<Vec<f64>> = order
        .par_iter()
        .map(|&i| {
            let ((_, sign, draw), members) = &programmes[i];
            let (c, eff) = targets[members[0]];
            let mdp = models.get(&c.target, eff);
            let Some(k) = *draw else {
                return vec![dp::undiscounted(mdp, None, horizon).v[0]];
            };
            let unit = std::sync::Arc::new(UnitNoise::with_sign(
                mdp,
                noise_seed(sweep.sweep_seed, k),
                *sign,
                generator,
            ));
            let envs: Vec<DeltaEnv> = members
                .iter()
                .map(|&t| DeltaEnv::scaled(unit.clone(), targets[t].0.target.sigma()))
                .collect();
            let envs: Vec<&DeltaEnv> = envs.iter().collect();
            dp::undiscounted_together(mdp, &envs, horizon)
                .iter()
                .map(|s| s.v[0])
                .collect()
        })
        .collect();
    // Each target's R*: its draws' values summed in draw order (as one target's draws
    // always were), over their number.
    let mut values: Vec<Vec<f64>> = vec![Vec::new(); programmes.len()];
    for (&i, v) in order.iter().zip(solved) {
        values[i] = v;
    }
    let mut by_draw: Vec<Vec<(Option<u64>, f64)>> = vec![Vec::new(); targets.len()];
    for (((_, _, draw), members), values) in programmes.iter().zip(values) {
        for (&t, v) in members.iter().zip(values) {
            by_draw[t].push((*draw, v));
        }
    }
    by_draw
        .into_iter()
        .map(|mut values| {
            values.sort_by_key(|(draw, _)| *draw);
            let total = values.iter().fold(0.0, |sum, (_, v)| sum + v);
            match values[0].0 {
                None => (total, 0),
                Some(_) => (total / values.len() as f64, values.len()),
            }
        })
        .collect()
}
