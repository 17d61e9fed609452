//! A sweep's distinct trainings: (world, agent type, effective variant set, acting
//! hyper-parameters), each with the targets it is tested on, found through a hash map.

use std::collections::{HashMap, HashSet};

use super::{Comparison, Sweep};
use crate::agents::AgentSpec;
use crate::fidelity::{Fidelity, Variant};
use crate::run::Protocol;
use crate::world::WorldSpec;

/// An agent type as one hyper-parameter set trains it: what a sweep crosses with its
/// comparisons and variant sets. Without sets, one per agent type with the sweep's values.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentSetting {
    /// The agent type's number in the sweep's list.
    pub agent: usize,
    pub spec: AgentSpec,
    pub protocol: Protocol,
    /// The first set (in the file's order) that trains the agent so; None without sets.
    pub set: Option<String>,
    /// The values of the set's keys that act on the agent ([`super::HyperSet::acting`]).
    pub acting: Option<String>,
}

impl Sweep {
    /// Every agent type under every hyper-parameter set, a set that trains an agent type as an
    /// earlier set does left out (a τ set does not multiply ε-greedy runs): sets in the file's
    /// order, agent types in the sweep's within each.
    pub fn agent_settings(&self) -> Vec<AgentSetting> {
        if self.hyper_sets.is_empty() {
            return self
                .agents
                .iter()
                .enumerate()
                .map(|(agent, &spec)| AgentSetting {
                    agent,
                    spec,
                    protocol: self.protocol,
                    set: None,
                    acting: None,
                })
                .collect();
        }
        let mut out: Vec<AgentSetting> = Vec::new();
        for set in &self.hyper_sets {
            for (agent, base) in self.agents.iter().enumerate() {
                let acting = set.acting(base);
                if out
                    .iter()
                    .any(|s| s.agent == agent && s.acting.as_deref() == Some(&acting))
                {
                    continue;
                }
                out.push(AgentSetting {
                    agent,
                    spec: set.agent(base),
                    protocol: set.protocol(self.protocol),
                    set: Some(set.name.clone()),
                    acting: Some(acting),
                });
            }
        }
        out
    }
}

impl Sweep {
    /// The hyper-parameter set that trains as the sweep's own values do (`[hyper]` and
    /// `protocol.blocks`): the first set that leaves every agent type and the training length
    /// as they are, or the first set when none does; None without sets. The report shows its
    /// cells in full and the other sets' beside it (the robustness map).
    pub fn reference_hyper_set(&self) -> Option<usize> {
        if self.hyper_sets.is_empty() {
            return None;
        }
        let own = |set: &super::HyperSet| {
            set.blocks == self.protocol.blocks && self.agents.iter().all(|a| set.agent(a) == *a)
        };
        Some(self.hyper_sets.iter().position(own).unwrap_or(0))
    }

    /// Per hyper-parameter set (one entry without sets) and agent type, the set the runs
    /// are stored under ([`AgentSetting::set`]): a set that trains an agent type as an earlier
    /// set does shares that set's runs.
    pub fn stored_hyper_sets(&self) -> Vec<Vec<Option<String>>> {
        if self.hyper_sets.is_empty() {
            return vec![vec![None; self.agents.len()]];
        }
        let settings = self.agent_settings();
        self.hyper_sets
            .iter()
            .map(|set| {
                self.agents
                    .iter()
                    .enumerate()
                    .map(|(agent, base)| {
                        let acting = set.acting(base);
                        settings
                            .iter()
                            .find(|s| s.agent == agent && s.acting.as_deref() == Some(&acting))
                            .and_then(|s| s.set.clone())
                    })
                    .collect()
            })
            .collect()
    }
}

/// One training of a sweep: a world, an agent type and the variants that act on it, tested
/// on `targets`.
#[derive(Debug, Clone, PartialEq)]
pub struct Training {
    pub world: WorldSpec,
    pub agent: AgentSpec,
    /// The effective variant set (only the variants that act on this game and agent).
    pub fidelity: Fidelity,
    pub protocol: Protocol,
    /// The hyper-parameter set the training is stored under (None without sets).
    pub hyper: Option<String>,
    pub targets: Vec<WorldSpec>,
}

/// What identifies a training: its world, agent type (index in the sweep's list), effective
/// variant set, the hyper-parameter values that act on it (with sets) and, under
/// `sarsa-test-learning`, its one target.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct TrainingKey {
    pub world: WorldSpec,
    pub agent: usize,
    pub fidelity: Fidelity,
    pub acting: Option<String>,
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
    /// Adds the two trainings (L, then G) of comparison `c` for the agent `setting` under
    /// the variant set `requested`, calling `each(number, key)` for both, new or not.
    pub fn add(
        &mut self,
        c: &Comparison,
        setting: &AgentSetting,
        requested: Fidelity,
        mut each: impl FnMut(usize, &TrainingKey),
    ) {
        let fidelity = requested.effective(c.target.game(), setting.spec.algorithm);
        let alone = fidelity.contains(Variant::SarsaTestLearning);
        for train in [&c.l_train, &c.g_train] {
            let key = TrainingKey {
                world: train.clone(),
                agent: setting.agent,
                fidelity,
                acting: setting.acting.clone(),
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
    /// order. A training is (world, agent type, effective variant set, acting hyper-parameter
    /// values): a variant set that does not act on a cell adds no runs (its runs are the exact
    /// ones, or another set's), and no more does a hyper-parameter key on an agent it does not
    /// act on.
    /// Under `sarsa-test-learning` the tests change the training, so each target is a
    /// training of its own.
    pub fn trainings(&self) -> Vec<Training> {
        let mut index = TrainingIndex::default();
        let mut out: Vec<Training> = Vec::new();
        // Per training, the targets it already has.
        let mut tested: Vec<HashSet<&WorldSpec>> = Vec::new();
        let settings = self.agent_settings();
        for &requested in &self.fidelities {
            for setting in &settings {
                for c in &self.comparisons {
                    index.add(c, setting, requested, |i, key| {
                        if i == out.len() {
                            out.push(Training {
                                world: key.world.clone(),
                                agent: setting.spec,
                                fidelity: key.fidelity,
                                protocol: setting.protocol,
                                hyper: setting.set.clone(),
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
