//! Sweeps: a sweep file (TOML) → comparisons → runs → jobs.
//!
//! A *comparison* is (target, L training world, G training world) × every agent type. A
//! *run* is one training (world, agent type, seed) tested on every target that needs it: G
//! trained once on the noise-free MDP serves all its targets. A *job* is a batch of runs
//! of one layout and one block of seeds, so that a worker builds each δ-environment once
//! and L and G of a seed share it. Everything here is pure: the binary reads files and
//! hands this module their text.
//!
//! The steps, one file each: `file` (the sweep file as written), `parse` (TOML, `--set`
//! overrides, the lines errors name), `resolve` (names to worlds, agents, variant sets,
//! hyper-parameter sets and claims, and the run limit), `hyper` (hyper-parameter sets), `comparison`, `claim` (a claim's declaration), `trainings`,
//! `jobs` (the plan), `identity` (fingerprint and job ids) and `shard`.

mod claim;
mod comparison;
mod file;
mod hyper;
#[cfg(test)]
mod hyper_tests;
mod identity;
mod jobs;
mod parse;
mod resolve;
mod shard;
#[cfg(test)]
mod tests;
mod trainings;

pub use claim::{CellFilter, Claim, ClaimFile, Statement};
pub use comparison::{Comparison, ComparisonKind};
pub use file::{
    ComparisonFile, HyperFile, MAX_RUNS, NoiseGroup, ProtocolFile, SemanticGroup, SweepFile,
    TrainReturns,
};
pub use hyper::{HyperError, HyperGridFile, HyperKey, HyperSet, HyperSetFile, resolve_hyper_sets};
pub use identity::job_id;
pub use jobs::{Job, JobOutcome, Plan};
pub use parse::{dqn_params, parse_sweep};
pub use resolve::thousands;
pub use shard::{Shard, ShardError, shard_of};
pub use trainings::{AgentSetting, Training, TrainingIndex, TrainingKey};

use serde::{Deserialize, Serialize};

use crate::agents::AgentSpec;
use crate::echo::{bounded, quoted};
use crate::fidelity::Fidelity;
use crate::run::Protocol;

/// What is wrong with a sweep file: the message names the key (and line, when known).
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum PlanError {
    #[error("{file}: {}", bounded(message))]
    Toml { file: String, message: String },
    #[error("{file}: key `{key}`{}: {}", where_written(*line, *from_set), bounded(message))]
    Value {
        file: String,
        key: String,
        /// The line of the file that sets the key, when it is written there.
        line: Option<usize>,
        /// The value came from a `--set` override.
        from_set: bool,
        message: String,
    },
    #[error("{file}: --set {}: {}", quoted(assignment), bounded(message))]
    Override {
        file: String,
        assignment: String,
        message: String,
    },
}

/// A sweep with every name resolved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    pub store: String,
    pub sweep_seed: u64,
    pub seeds: u64,
    pub seeds_per_job: u64,
    pub agents: Vec<AgentSpec>,
    pub protocol: Protocol,
    pub comparisons: Vec<Comparison>,
    /// The variant sets every comparison is run under, as written (not reduced to what acts
    /// on each cell: [`Sweep::trainings`] does that per run).
    pub fidelities: Vec<Fidelity>,
    /// The hyper-parameter sets every comparison is run under (`[[hyper_set]]` or
    /// `[hyper_grid]`); empty when the file names none, and then absent from the JSON, so
    /// that a sweep without sets is recorded (and fingerprinted) as before sets existed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub hyper_sets: Vec<HyperSet>,
    pub claims: Vec<Claim>,
    /// Absent from the JSON when the default, so that the sweep recorded in a store made
    /// before this key existed re-encodes to the same text.
    #[serde(default, skip_serializing_if = "TrainReturns::is_block_means")]
    pub train_returns: TrainReturns,
    /// The engine of the tabular runs (`[protocol] engine`); absent from the JSON when the
    /// sequential default, for the same reason.
    #[serde(default, skip_serializing_if = "crate::run::Engine::is_sequential")]
    pub engine: crate::run::Engine,
}

fn where_written(line: Option<usize>, from_set: bool) -> String {
    match (line, from_set) {
        (_, true) => " (from --set)".into(),
        (Some(l), false) => format!(" (line {l})"),
        (None, false) => String::new(),
    }
}
