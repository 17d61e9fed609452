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
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Algorithm {
    QLearning,
    Sarsa,
    /// The supplement's deep Q-network (SPEC 7), run by the `indoor-dqn` crate, not by
    /// [`crate::run::run`]. Appended last so that the encoding, and so the identity, of
    /// every tabular spec is unchanged.
    Dqn(DqnParams),
}

impl fmt::Display for Algorithm {
    /// The rule's name: `Q-learning`, `SARSA` or `DQN` (hyper-parameters not included).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Algorithm::QLearning => "Q-learning",
            Algorithm::Sarsa => "SARSA",
            Algorithm::Dqn(_) => "DQN",
        })
    }
}

/// Every hyper-parameter of the DQN agent (SPEC 7 defaults). For a DQN [`AgentSpec`] these
/// are the values that count: its `alpha`, `gamma` and `exploration` only mirror
/// `learning_rate`, `gamma` and the ε schedule's ends, for displays.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnParams {
    /// Adam's step size (2e-4).
    pub learning_rate: f64,
    /// Discount γ (0.95).
    pub gamma: f64,
    /// Transitions per gradient step's minibatch (32).
    pub batch_size: usize,
    /// Replay memory capacity in transitions; the oldest is overwritten (100,000).
    pub replay_capacity: usize,
    /// Transitions stored before the first gradient step (5,000).
    pub learning_starts: usize,
    /// ε at the agent's first training step (1.0).
    pub epsilon_start: f64,
    /// ε after `epsilon_decay_steps` training steps, and from then on (0.1).
    pub epsilon_end: f64,
    /// Training steps over which ε falls linearly from start to end (10,000).
    pub epsilon_decay_steps: usize,
    /// Gradient steps between copies of the online network into the target network.
    /// SPEC 7 is silent; the authors' PacmanDQN bootstraps on the online network itself
    /// (period 1, in effect). We keep a real target network and copy every 1,000 gradient
    /// steps (the order of CleanRL's and Nature-DQN-scaled defaults for a 10^5-step run).
    pub target_update_period: usize,
    /// Environment steps between gradient steps (1: PacmanDQN trains every step).
    pub train_period: usize,
    /// Learn from the game's rewards (SPEC 3, the default); `true` learns from the authors'
    /// PacmanDQN remap of them (SPEC 7): win +500, death −500, a step that eats food +10, any
    /// other step −1. The recorded returns stay the game's either way.
    pub authors_rewards: bool,
}

pub const DQN_DEFAULTS: DqnParams = DqnParams {
    learning_rate: 2e-4,
    gamma: 0.95,
    batch_size: 32,
    replay_capacity: 100_000,
    learning_starts: 5_000,
    epsilon_start: 1.0,
    epsilon_end: 0.1,
    epsilon_decay_steps: 10_000,
    target_update_period: 1_000,
    train_period: 1,
    authors_rewards: false,
};

impl Default for DqnParams {
    fn default() -> DqnParams {
        DQN_DEFAULTS
    }
}

/// An impossible DQN hyper-parameter: its name (a key of the sweep file's `[dqn]` table),
/// its value and what it must be.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{name} = {value}: must be {expected}")]
pub struct DqnParamError {
    pub name: &'static str,
    pub value: String,
    pub expected: &'static str,
}

impl DqnParams {
    /// Checks that the hyper-parameters make a trainable agent: the one rule, used where a
    /// sweep file or the command line is read and again where a worker trains.
    pub fn check(&self) -> Result<(), DqnParamError> {
        let bad = |name, value: &dyn std::fmt::Display, expected| {
            Err(DqnParamError {
                name,
                value: value.to_string(),
                expected,
            })
        };
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad("learning_rate", &self.learning_rate, "a positive number");
        }
        for (name, v) in [
            ("gamma", self.gamma),
            ("epsilon_start", self.epsilon_start),
            ("epsilon_end", self.epsilon_end),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(name, &v, "in [0, 1]");
            }
        }
        for (name, v) in [
            ("batch_size", self.batch_size),
            ("replay_capacity", self.replay_capacity),
            ("target_update_period", self.target_update_period),
            ("train_period", self.train_period),
        ] {
            if v == 0 {
                return bad(name, &v, "at least 1");
            }
        }
        if self.learning_starts == 0 {
            return bad(
                "learning_starts",
                &0,
                "at least 1 (a minibatch is drawn from stored transitions)",
            );
        }
        if self.replay_capacity < self.batch_size {
            return bad(
                "replay_capacity",
                &self.replay_capacity,
                "at least batch_size",
            );
        }
        Ok(())
    }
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

/// The DQN agent types by name (run by `indoor-dqn`; kept apart from [`AGENT_NAMES`], whose
/// agents the tabular protocol runs).
pub const DQN_AGENT_NAMES: &[&str] = &["dqn-egreedy"];

pub const DEFAULT_ALPHA: f64 = 0.05;
pub const DEFAULT_GAMMA: f64 = 0.9;
pub const DEFAULT_TEMPERATURE: f64 = 1.5;
pub const DEFAULT_EPSILON_FIRST: f64 = 0.99;
pub const DEFAULT_EPSILON_LATER: f64 = 0.025;

#[derive(Debug, Clone, thiserror::Error, PartialEq)]
#[error(
    "unknown agent {0:?}: expected one of qlearning-boltzmann, qlearning-egreedy, sarsa-boltzmann, sarsa-egreedy, dqn-egreedy"
)]
pub struct UnknownAgent(pub String);

impl FromStr for AgentSpec {
    type Err = UnknownAgent;
    fn from_str(name: &str) -> Result<AgentSpec, UnknownAgent> {
        if name == "dqn-egreedy" {
            return Ok(AgentSpec::dqn(DQN_DEFAULTS));
        }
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
    /// The DQN agent with these hyper-parameters; `alpha`, `gamma` and `exploration` mirror
    /// them (see [`DqnParams`]).
    pub fn dqn(params: DqnParams) -> AgentSpec {
        AgentSpec {
            algorithm: Algorithm::Dqn(params),
            exploration: Exploration::EpsilonGreedy(EpsilonGreedy {
                first_episode: params.epsilon_start,
                later: params.epsilon_end,
            }),
            alpha: params.learning_rate,
            gamma: params.gamma,
        }
    }

    /// The agent type's name, e.g. `sarsa-egreedy` (hyper-parameters not included).
    pub fn name(&self) -> &'static str {
        match (self.algorithm, self.exploration) {
            (Algorithm::QLearning, Exploration::Boltzmann(_)) => "qlearning-boltzmann",
            (Algorithm::QLearning, Exploration::EpsilonGreedy(_)) => "qlearning-egreedy",
            (Algorithm::Sarsa, Exploration::Boltzmann(_)) => "sarsa-boltzmann",
            (Algorithm::Sarsa, Exploration::EpsilonGreedy(_)) => "sarsa-egreedy",
            (Algorithm::Dqn(_), _) => "dqn-egreedy",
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
