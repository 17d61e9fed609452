//! Tabular learners (SPEC 5.3). A Q table is one value per row of the training MDP (a row
//! is a legal (state, action) pair), so the Q values of state s are `q[mdp.rows(s)]`.
//! Each learner is one file with its episode loop written out in full.
//!
//! A learner finds the Q values of a state through [`QKeys`]: by default ([`OwnRows`]) the
//! state's own rows; an aliased Pong learner (SPEC 8.6) or a SARSA agent learning on a target
//! during its tests (SPEC 8.3) looks them up elsewhere ([`Keyed`]). The learners are generic
//! over it, so the default loop compiles to the plain row lookup.

pub mod qlearning;
pub mod sarsa;
pub mod sarsa_authors;

use std::fmt;
use std::str::FromStr;

use crate::explore::{Boltzmann, EpsilonGreedy, Exploration};
use crate::mdp::Mdp;
use crate::noise::World;
use crate::seed::Rng;

/// The learning rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Algorithm {
    QLearning,
    Sarsa,
}

/// An agent type: learning rule, exploration and step sizes.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AgentSpec {
    pub algorithm: Algorithm,
    pub exploration: Exploration,
    /// Learning rate α (0.05).
    pub alpha: f64,
    /// Discount γ (0.9).
    pub gamma: f64,
}

/// The four agent types of the paper by name, with the paper's hyper-parameters.
pub const AGENT_NAMES: &[&str] = &[
    "qlearning-boltzmann",
    "qlearning-egreedy",
    "sarsa-boltzmann",
    "sarsa-egreedy",
];

pub const DEFAULT_ALPHA: f64 = 0.05;
pub const DEFAULT_GAMMA: f64 = 0.9;
pub const DEFAULT_TEMPERATURE: f64 = 1.5;
pub const DEFAULT_EPSILON_FIRST: f64 = 0.99;
pub const DEFAULT_EPSILON_LATER: f64 = 0.025;

#[derive(Debug, Clone, thiserror::Error, PartialEq)]
#[error(
    "unknown agent {0:?}: expected one of qlearning-boltzmann, qlearning-egreedy, sarsa-boltzmann, sarsa-egreedy"
)]
pub struct UnknownAgent(pub String);

impl FromStr for AgentSpec {
    type Err = UnknownAgent;
    fn from_str(name: &str) -> Result<AgentSpec, UnknownAgent> {
        let (algorithm, exploration) = name
            .split_once('-')
            .ok_or_else(|| UnknownAgent(name.into()))?;
        let algorithm = match algorithm {
            "qlearning" => Algorithm::QLearning,
            "sarsa" => Algorithm::Sarsa,
            _ => return Err(UnknownAgent(name.into())),
        };
        let exploration = match exploration {
            "boltzmann" => Exploration::Boltzmann(Boltzmann {
                temperature: DEFAULT_TEMPERATURE,
            }),
            "egreedy" => Exploration::EpsilonGreedy(EpsilonGreedy {
                first_episode: DEFAULT_EPSILON_FIRST,
                later: DEFAULT_EPSILON_LATER,
            }),
            _ => return Err(UnknownAgent(name.into())),
        };
        Ok(AgentSpec {
            algorithm,
            exploration,
            alpha: DEFAULT_ALPHA,
            gamma: DEFAULT_GAMMA,
        })
    }
}

impl AgentSpec {
    /// The agent type's name, e.g. `sarsa-egreedy` (hyper-parameters not included).
    pub fn name(&self) -> &'static str {
        match (self.algorithm, self.exploration) {
            (Algorithm::QLearning, Exploration::Boltzmann(_)) => "qlearning-boltzmann",
            (Algorithm::QLearning, Exploration::EpsilonGreedy(_)) => "qlearning-egreedy",
            (Algorithm::Sarsa, Exploration::Boltzmann(_)) => "sarsa-boltzmann",
            (Algorithm::Sarsa, Exploration::EpsilonGreedy(_)) => "sarsa-egreedy",
        }
    }
}

impl fmt::Display for AgentSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What one training episode needs besides the Q table.
pub struct Episode<'a> {
    pub world: World<'a>,
    pub agent: &'a AgentSpec,
    /// 0-based index of this training episode (ε depends on it).
    pub index: usize,
    pub max_steps: usize,
}

/// The agent's and the environment's random streams, kept apart.
pub struct Streams {
    pub agent: Rng,
    pub env: Rng,
}

/// Where training went: states visited and rows (state, action) taken.
pub struct Trace {
    pub visited_states: BitSet,
    pub taken_rows: BitSet,
}

/// How a training episode ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeOutcome {
    /// Undiscounted return.
    pub ret: f64,
    pub steps: usize,
    /// Cut by the step cap.
    pub truncated: bool,
}

/// Where a learner keeps the Q values of a state's legal actions.
pub trait QKeys {
    /// The Q-table entries of the legal actions of state `s`, one per action in the MDP's
    /// order (so offset i is the action of row `mdp.rows(s).start + i`).
    fn rows(&self, mdp: &Mdp, s: usize) -> std::ops::Range<usize>;
}

/// Every (state, action) has its own entry: the MDP's row (the default learner).
pub struct OwnRows;

impl QKeys for OwnRows {
    #[inline]
    fn rows(&self, mdp: &Mdp, s: usize) -> std::ops::Range<usize> {
        mdp.rows(s)
    }
}

/// The entries of state s start at `start[s]`, one per legal action in the MDP's order.
/// Several states may share entries (an aliased learner: states with one picture), and the
/// entries may lie outside the MDP's rows (a table that extends the training one).
pub struct Keyed<'a> {
    pub start: &'a [u32],
}

impl QKeys for Keyed<'_> {
    #[inline]
    fn rows(&self, mdp: &Mdp, s: usize) -> std::ops::Range<usize> {
        let start = self.start[s] as usize;
        start..start + mdp.rows(s).len()
    }
}

/// max_a Q(s, a), or 0 if s is terminal (no rows).
#[inline]
pub fn max_q(q: &[f64], rows: std::ops::Range<usize>) -> f64 {
    if rows.is_empty() {
        return 0.0;
    }
    q[rows].iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// A fixed-size set of small integers, stored as 64-bit words.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct BitSet {
    pub len: usize,
    pub words: Vec<u64>,
}

impl BitSet {
    pub fn new(len: usize) -> BitSet {
        BitSet {
            len,
            words: vec![0; len.div_ceil(64)],
        }
    }
    #[inline]
    pub fn insert(&mut self, i: usize) {
        self.words[i / 64] |= 1 << (i % 64);
    }
    pub fn contains(&self, i: usize) -> bool {
        self.words[i / 64] >> (i % 64) & 1 == 1
    }
    pub fn count(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }
    pub fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.len).filter(|&i| self.contains(i))
    }
}
