//! A sweep's distinct trainings: (world, agent type, effective variant set), each with the
//! targets it is tested on, found through a hash map.

use std::collections::{HashMap, HashSet};

use super::{Comparison, Sweep};
use crate::agents::AgentSpec;
use crate::fidelity::{Fidelity, Variant};
use crate::world::WorldSpec;

/// One training of a sweep: a world, an agent type and the variants that act on it, tested
/// on `targets`.
#[derive(Debug, Clone, PartialEq)]
pub struct Training {
    pub world: WorldSpec,
    pub agent: AgentSpec,
    /// The effective variant set (only the variants that act on this game and agent).
    pub fidelity: Fidelity,
    pub targets: Vec<WorldSpec>,
}

/// What identifies a training: its world, agent type (index in the sweep's list), effective
/// variant set and, under `sarsa-test-learning`, its one target.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct TrainingKey {
    pub world: WorldSpec,
    pub agent: usize,
    pub fidelity: Fidelity,
    pub alone_on: Option<WorldSpec>,
}

/// The distinct trainings of comparisons added one by one, numbered in the order they are
/// first met: a hash map, so a sweep's trainings are found in time linear in its cells.
/// Shared by [`Sweep::trainings`] and the run limit, which counts them while the sweep is
/// resolved, before anything is planned.
#[derive(Debug, Default)]
pub struct TrainingIndex {
    ids: HashMap<TrainingKey, usize>,
}

impl TrainingIndex {
    /// Adds the two trainings (L, then G) of comparison `c` for agent type number `agent`
    /// (`spec`) under the variant set `requested`, calling `each(number, key)` for both,
    /// new or not.
    pub fn add(
        &mut self,
        c: &Comparison,
        (agent, spec): (usize, &AgentSpec),
        requested: Fidelity,
        mut each: impl FnMut(usize, &TrainingKey),
    ) {
        let fidelity = requested.effective(c.target.game(), spec.algorithm);
        let alone = fidelity.contains(Variant::SarsaTestLearning);
        for train in [&c.l_train, &c.g_train] {
            let key = TrainingKey {
                world: train.clone(),
                agent,
                fidelity,
                alone_on: alone.then(|| c.target.clone()),
            };
            let next = self.ids.len();
            let i = *self.ids.entry(key.clone()).or_insert(next);
            each(i, &key);
        }
    }

    /// The number of distinct trainings so far.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }
}

impl Sweep {
    /// Every distinct training, with the targets it must be tested on, in a deterministic
    /// order. A training is (world, agent type, effective variant set): a variant set that
    /// does not act on a cell adds no runs (its runs are the exact ones, or another set's).
    /// Under `sarsa-test-learning` the tests change the training, so each target is a
    /// training of its own.
    pub fn trainings(&self) -> Vec<Training> {
        let mut index = TrainingIndex::default();
        let mut out: Vec<Training> = Vec::new();
        // Per training, the targets it already has.
        let mut tested: Vec<HashSet<&WorldSpec>> = Vec::new();
        for &requested in &self.fidelities {
            for agent in self.agents.iter().enumerate() {
                for c in &self.comparisons {
                    index.add(c, agent, requested, |i, key| {
                        if i == out.len() {
                            out.push(Training {
                                world: key.world.clone(),
                                agent: *agent.1,
                                fidelity: key.fidelity,
                                targets: Vec::new(),
                            });
                            tested.push(HashSet::new());
                        }
                        if tested[i].insert(&c.target) {
                            out[i].targets.push(c.target.clone());
                        }
                    });
                }
            }
        }
        out
    }
}
