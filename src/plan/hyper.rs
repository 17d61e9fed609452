//! Hyper-parameter sets (docs/sweeps.md): a sweep may run every comparison under several
//! settings of the `[hyper]` keys and `protocol.blocks`, named one by one (`[[hyper_set]]`)
//! or as a grid (`[hyper_grid]`, the Cartesian product of lists per key).
//!
//! A set writes some keys; the rest come from `[hyper]` and `[protocol]`. A key acts only on
//! the agents that use it (the temperature on Boltzmann agents, ε on ε-greedy ones, α and γ on
//! tabular agents, `blocks` on every agent): a training is identified by the values of the
//! keys that act on its agent ([`HyperSet::acting`]), so a grid over τ and ε does not cross
//! τ with an ε-greedy agent's runs (they are the same runs under every τ).

use serde::{Deserialize, Serialize};

use crate::agents::{AgentSpec, Algorithm};
use crate::explore::{Boltzmann, EpsilonGreedy, Exploration};
use crate::run::Protocol;

use super::HyperFile;

/// A key a hyper-parameter set may write, in the order names and grids list them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HyperKey {
    Alpha,
    Gamma,
    Temperature,
    EpsilonFirst,
    EpsilonLater,
    Blocks,
}

impl HyperKey {
    pub const ALL: [HyperKey; 6] = [
        HyperKey::Alpha,
        HyperKey::Gamma,
        HyperKey::Temperature,
        HyperKey::EpsilonFirst,
        HyperKey::EpsilonLater,
        HyperKey::Blocks,
    ];

    /// The key as a set or a grid writes it (`protocol.blocks` is `blocks` there).
    pub fn name(self) -> &'static str {
        match self {
            HyperKey::Alpha => "alpha",
            HyperKey::Gamma => "gamma",
            HyperKey::Temperature => "temperature",
            HyperKey::EpsilonFirst => "epsilon_first",
            HyperKey::EpsilonLater => "epsilon_later",
            HyperKey::Blocks => "blocks",
        }
    }

    /// Whether the key changes how an agent of type `agent` trains. The DQN has its own
    /// hyper-parameters (`[dqn]`): only the training length acts on it.
    pub fn acts_on(self, agent: &AgentSpec) -> bool {
        let tabular = !matches!(agent.algorithm, Algorithm::Dqn(_));
        match self {
            HyperKey::Blocks => true,
            HyperKey::Alpha | HyperKey::Gamma => tabular,
            HyperKey::Temperature => {
                tabular && matches!(agent.exploration, Exploration::Boltzmann(_))
            }
            HyperKey::EpsilonFirst | HyperKey::EpsilonLater => {
                tabular && matches!(agent.exploration, Exploration::EpsilonGreedy(_))
            }
        }
    }

    /// Whether `value` is allowed for the key; else what it must be.
    pub fn check(self, value: f64) -> Result<(), String> {
        let ok = match self {
            HyperKey::Alpha => value > 0.0 && value <= 1.0,
            HyperKey::Gamma => (0.0..1.0).contains(&value),
            HyperKey::Temperature => value > 0.0 && value.is_finite(),
            HyperKey::EpsilonFirst | HyperKey::EpsilonLater => (0.0..=1.0).contains(&value),
            HyperKey::Blocks => value >= 1.0,
        };
        if ok {
            return Ok(());
        }
        let range = match self {
            HyperKey::Alpha => "in (0, 1]",
            HyperKey::Gamma => "in [0, 1)",
            HyperKey::Temperature => "a positive number",
            HyperKey::EpsilonFirst | HyperKey::EpsilonLater => "in [0, 1]",
            HyperKey::Blocks => "at least 1",
        };
        Err(format!("must be {range}, got {value}"))
    }
}

/// One `[[hyper_set]]` as written.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HyperSetFile {
    pub name: String,
    pub alpha: Option<f64>,
    pub gamma: Option<f64>,
    pub temperature: Option<f64>,
    pub epsilon_first: Option<f64>,
    pub epsilon_later: Option<f64>,
    pub blocks: Option<usize>,
}

/// The `[hyper_grid]` table as written: a list of values per key it varies.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HyperGridFile {
    pub alpha: Option<Vec<f64>>,
    pub gamma: Option<Vec<f64>>,
    pub temperature: Option<Vec<f64>>,
    pub epsilon_first: Option<Vec<f64>>,
    pub epsilon_later: Option<Vec<f64>>,
    pub blocks: Option<Vec<usize>>,
}

/// A resolved hyper-parameter set: its name, every value (the set's own and the sweep's
/// defaults for the rest) and which keys the set itself writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HyperSet {
    pub name: String,
    pub alpha: f64,
    pub gamma: f64,
    pub temperature: f64,
    pub epsilon_first: f64,
    pub epsilon_later: f64,
    pub blocks: usize,
    /// The keys the set writes, in [`HyperKey::ALL`]'s order.
    pub written: Vec<HyperKey>,
}

/// A value of a set that cannot be used: the key as the file names it (`hyper_set[1].alpha`,
/// `hyper_grid.alpha`) and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct HyperError {
    pub key: String,
    pub message: String,
}

impl HyperSet {
    /// The values of `[hyper]` and `protocol.blocks`: what a set does not write.
    pub fn defaults(base: &HyperFile, blocks: usize) -> HyperSet {
        HyperSet {
            name: String::new(),
            alpha: base.alpha,
            gamma: base.gamma,
            temperature: base.temperature,
            epsilon_first: base.epsilon_first,
            epsilon_later: base.epsilon_later,
            blocks,
            written: Vec::new(),
        }
    }

    /// The value of `key` in this set.
    pub fn value(&self, key: HyperKey) -> f64 {
        match key {
            HyperKey::Alpha => self.alpha,
            HyperKey::Gamma => self.gamma,
            HyperKey::Temperature => self.temperature,
            HyperKey::EpsilonFirst => self.epsilon_first,
            HyperKey::EpsilonLater => self.epsilon_later,
            HyperKey::Blocks => self.blocks as f64,
        }
    }

    /// The agent type `base` (resolved from `[hyper]`) with this set's values.
    pub fn agent(&self, base: &AgentSpec) -> AgentSpec {
        if let Algorithm::Dqn(_) = base.algorithm {
            return *base;
        }
        let mut a = *base;
        a.alpha = self.alpha;
        a.gamma = self.gamma;
        a.exploration = match a.exploration {
            Exploration::Boltzmann(_) => Exploration::Boltzmann(Boltzmann {
                temperature: self.temperature,
            }),
            Exploration::EpsilonGreedy(_) => Exploration::EpsilonGreedy(EpsilonGreedy {
                first_episode: self.epsilon_first,
                later: self.epsilon_later,
            }),
        };
        a
    }

    /// The sweep's protocol with this set's training length.
    pub fn protocol(&self, base: Protocol) -> Protocol {
        Protocol {
            blocks: self.blocks,
            ..base
        }
    }

    /// What identifies the set's trainings of agent type `agent`: the values of every key
    /// that acts on it, `alpha=0.05,gamma=0.9,temperature=1.5,blocks=12`. Two sets with the
    /// same text for an agent train it identically (Rust prints an f64 so that it reads back
    /// to the same number, so equal texts are equal values).
    pub fn acting(&self, agent: &AgentSpec) -> String {
        HyperKey::ALL
            .into_iter()
            .filter(|k| k.acts_on(agent))
            .map(|k| format!("{}={}", k.name(), self.value(k)))
            .collect::<Vec<_>>()
            .join(",")
    }
}

/// The sets of a sweep file: its `[[hyper_set]]`s, or the grid's product; none when it names
/// neither (its runs are those of `[hyper]` alone, identified as before sets existed).
pub fn resolve_hyper_sets(
    base: &HyperFile,
    blocks: usize,
    sets: &[HyperSetFile],
    grid: Option<&HyperGridFile>,
) -> Result<Vec<HyperSet>, HyperError> {
    let defaults = HyperSet::defaults(base, blocks);
    match (sets.is_empty(), grid) {
        (false, Some(_)) => Err(HyperError {
            key: "hyper_grid".into(),
            message: "a sweep names its hyper-parameter sets one by one (`[[hyper_set]]`) or as a grid (`[hyper_grid]`), not both".into(),
        }),
        (true, None) => Ok(Vec::new()),
        (false, None) => named_sets(&defaults, sets),
        (true, Some(grid)) => grid_sets(&defaults, grid),
    }
}

fn named_sets(defaults: &HyperSet, sets: &[HyperSetFile]) -> Result<Vec<HyperSet>, HyperError> {
    let mut out: Vec<HyperSet> = Vec::new();
    for (i, file) in sets.iter().enumerate() {
        let at = |key: &str, message: String| HyperError {
            key: format!("hyper_set[{i}].{key}"),
            message,
        };
        if file.name.trim().is_empty() {
            return Err(at("name", "must not be empty".into()));
        }
        if out.iter().any(|s| s.name == file.name) {
            return Err(at(
                "name",
                format!("{:?} names two hyper-parameter sets", file.name),
            ));
        }
        let mut set = HyperSet {
            name: file.name.clone(),
            ..defaults.clone()
        };
        let written = [
            (HyperKey::Alpha, file.alpha),
            (HyperKey::Gamma, file.gamma),
            (HyperKey::Temperature, file.temperature),
            (HyperKey::EpsilonFirst, file.epsilon_first),
            (HyperKey::EpsilonLater, file.epsilon_later),
            (HyperKey::Blocks, file.blocks.map(|b| b as f64)),
        ];
        for (key, value) in written {
            if let Some(v) = value {
                key.check(v).map_err(|m| at(key.name(), m))?;
                set.write(key, v);
            }
        }
        out.push(set);
    }
    Ok(out)
}

/// The grid's product, the last key varying fastest, in [`HyperKey::ALL`]'s order; each set
/// named from its values (`alpha=0.2,temperature=5`).
fn grid_sets(defaults: &HyperSet, grid: &HyperGridFile) -> Result<Vec<HyperSet>, HyperError> {
    let as_f64 = |v: &Option<Vec<usize>>| v.as_ref().map(|v| v.iter().map(|&b| b as f64).collect());
    let axes: Vec<(HyperKey, Vec<f64>)> = [
        (HyperKey::Alpha, grid.alpha.clone()),
        (HyperKey::Gamma, grid.gamma.clone()),
        (HyperKey::Temperature, grid.temperature.clone()),
        (HyperKey::EpsilonFirst, grid.epsilon_first.clone()),
        (HyperKey::EpsilonLater, grid.epsilon_later.clone()),
        (HyperKey::Blocks, as_f64(&grid.blocks)),
    ]
    .into_iter()
    .filter_map(|(k, v)| v.map(|v| (k, v)))
    .collect();
    if axes.is_empty() {
        return Err(HyperError {
            key: "hyper_grid".into(),
            message: format!(
                "give a list of values for at least one of {}",
                HyperKey::ALL.map(HyperKey::name).join(", ")
            ),
        });
    }
    for (key, values) in &axes {
        let at = |message: String| HyperError {
            key: format!("hyper_grid.{}", key.name()),
            message,
        };
        if values.is_empty() {
            return Err(at("the list is empty: give at least one value".into()));
        }
        for (j, &v) in values.iter().enumerate() {
            key.check(v).map_err(&at)?;
            if values[..j].contains(&v) {
                return Err(at(format!("{v} is listed twice")));
            }
        }
    }
    let mut out = vec![defaults.clone()];
    for (key, values) in &axes {
        out = out
            .into_iter()
            .flat_map(|set| {
                values.iter().map(move |&v| {
                    let mut s = set.clone();
                    s.write(*key, v);
                    s
                })
            })
            .collect();
    }
    for set in &mut out {
        set.name = set
            .written
            .iter()
            .map(|&k| format!("{}={}", k.name(), set.value(k)))
            .collect::<Vec<_>>()
            .join(",");
    }
    Ok(out)
}

impl HyperSet {
    fn write(&mut self, key: HyperKey, value: f64) {
        match key {
            HyperKey::Alpha => self.alpha = value,
            HyperKey::Gamma => self.gamma = value,
            HyperKey::Temperature => self.temperature = value,
            HyperKey::EpsilonFirst => self.epsilon_first = value,
            HyperKey::EpsilonLater => self.epsilon_later = value,
            // Checked to be a count (it came from a usize) of at least 1.
            HyperKey::Blocks => self.blocks = value as usize,
        }
        if !self.written.contains(&key) {
            self.written.push(key);
            self.written
                .sort_by_key(|k| HyperKey::ALL.iter().position(|x| x == k));
        }
    }
}
