//! The sweep file as written: the TOML's tables and their defaults.

use serde::{Deserialize, Serialize};

use super::{ClaimFile, HyperGridFile, HyperSetFile};
use crate::run::Protocol;
use crate::sigma::Sigma;

/// The sweep file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Where the results live (an SQLite file path).
    pub store: String,
    #[serde(default = "default_sweep_seed")]
    pub sweep_seed: u64,
    /// Seeds per (comparison, agent type): 0 .. seeds.
    pub seeds: u64,
    /// Seeds per job.
    #[serde(default = "default_seeds_per_job")]
    pub seeds_per_job: u64,
    pub agents: Vec<String>,
    #[serde(default)]
    pub protocol: ProtocolFile,
    #[serde(default)]
    pub hyper: HyperFile,
    /// The DQN agent's hyper-parameters (SPEC 7 defaults), for `dqn-egreedy`.
    #[serde(default)]
    pub dqn: crate::agents::DqnParams,
    /// SPEC 5.2 noise comparisons: target = dynamics at σ, L on it, G on σ = 0.
    #[serde(default)]
    pub noise: Vec<NoiseGroup>,
    /// SPEC 5.2 semantic comparisons: target = one dynamics, G on another.
    #[serde(default)]
    pub semantic: Vec<SemanticGroup>,
    /// Single comparisons written out.
    #[serde(default)]
    pub comparison: Vec<ComparisonFile>,
    /// The variant sets (SPEC 8) every comparison is run under, e.g. `["exact", "authors"]`.
    #[serde(default = "default_fidelity")]
    pub fidelity: Vec<String>,
    /// Named hyper-parameter sets every comparison is run under (docs/sweeps.md).
    #[serde(default)]
    pub hyper_set: Vec<HyperSetFile>,
    /// Or a grid of them: the Cartesian product of a list per key.
    #[serde(default)]
    pub hyper_grid: Option<HyperGridFile>,
    /// The paper's claims, checked against the results in the report.
    #[serde(default)]
    pub claim: Vec<ClaimFile>,
    /// What the store keeps of the training returns (docs/store.md).
    #[serde(default)]
    pub train_returns: TrainReturns,
}

/// What a store keeps of each run's training returns: the mean of every block (the
/// default: a tenth of the bytes of the paper's protocol, all a training curve needs), or
/// also the return of every episode (`train_returns = "episodes"`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrainReturns {
    #[default]
    BlockMeans,
    Episodes,
}

impl TrainReturns {
    pub fn is_block_means(&self) -> bool {
        *self == TrainReturns::BlockMeans
    }
}

/// The most runs a sweep may have: 32 times the paper's protocol (156,000 runs). A run's spec
/// is held in memory while the plan is made and stored (about 1 KB each, 2 KB for a run
/// tested on many targets), so this keeps the plan within a few GB instead of the machine's
/// memory; a larger study is several sweeps (or `--shard`ed stores of one).
pub const MAX_RUNS: u64 = 5_000_000;

fn default_fidelity() -> Vec<String> {
    vec!["exact".to_string()]
}

fn default_sweep_seed() -> u64 {
    1
}
fn default_seeds_per_job() -> u64 {
    5
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProtocolFile {
    pub blocks: usize,
    pub train_episodes_per_block: usize,
    pub test_episodes: usize,
    pub max_steps: usize,
    /// `engine = "lockstep"`: the tabular runs on the lockstep engine (opt-in; its numbers
    /// are its own, statistically equivalent to the sequential engine's).
    pub engine: crate::run::Engine,
}

impl Default for ProtocolFile {
    fn default() -> Self {
        let p = Protocol::default();
        ProtocolFile {
            blocks: p.blocks,
            train_episodes_per_block: p.train_episodes_per_block,
            test_episodes: p.test_episodes,
            max_steps: p.max_steps,
            engine: crate::run::Engine::Sequential,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HyperFile {
    pub alpha: f64,
    pub gamma: f64,
    pub temperature: f64,
    pub epsilon_first: f64,
    pub epsilon_later: f64,
}

impl Default for HyperFile {
    fn default() -> Self {
        use crate::agents::*;
        HyperFile {
            alpha: DEFAULT_ALPHA,
            gamma: DEFAULT_GAMMA,
            temperature: DEFAULT_TEMPERATURE,
            epsilon_first: DEFAULT_EPSILON_FIRST,
            epsilon_later: DEFAULT_EPSILON_LATER,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseGroup {
    pub layouts: Vec<String>,
    /// Default: the game's default dynamics.
    #[serde(default)]
    pub dynamics: Vec<String>,
    pub sigmas: Vec<Sigma>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SemanticGroup {
    pub layouts: Vec<String>,
    /// The target's dynamics (L trains on it).
    pub target: String,
    /// The dynamics G trains on.
    pub g_train: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComparisonFile {
    /// `layout/dynamics/sigma`, e.g. `v2/random/0.5`.
    pub target: String,
    pub g_train: String,
    /// Default: the target itself.
    #[serde(default)]
    pub l_train: Option<String>,
}
