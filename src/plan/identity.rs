//! What identifies a sweep's results and a job: the fingerprint, the flat view of a sweep
//! (to name what differs between two), and job ids.

use std::collections::BTreeMap;

use super::{Sweep, TrainReturns};
use crate::agents::AgentSpec;
use crate::fidelity::Fidelity;
use crate::run::{Protocol, RunSpec};
use crate::world::WorldSpec;

impl Sweep {
    /// A hash of everything that determines the results (not where they are stored, nor
    /// the claims, which only say how to read them), and what the store keeps of them. A
    /// sweep run under the exact model alone, keeping block means, hashes as it did before
    /// sweeps had variant sets and that choice; a sweep without hyper-parameter sets as it
    /// did before those.
    pub fn fingerprint(&self) -> String {
        let config = bincode::config::standard();
        let core = (
            "",
            self.sweep_seed,
            self.seeds,
            self.seeds_per_job,
            &self.agents,
            &self.protocol,
            &self.comparisons,
        );
        let sets: Vec<String> = self.fidelities.iter().map(Fidelity::to_string).collect();
        let bytes = match (
            self.hyper_sets.is_empty(),
            self.fidelities == [Fidelity::EXACT],
            self.train_returns,
        ) {
            (true, true, TrainReturns::BlockMeans) => bincode::serde::encode_to_vec(core, config),
            (true, false, TrainReturns::BlockMeans) => {
                bincode::serde::encode_to_vec((core, sets), config)
            }
            (true, _, TrainReturns::Episodes) => {
                bincode::serde::encode_to_vec((core, sets, "train_returns=episodes"), config)
            }
            // With hyper-parameter sets: everything, the sets' names and values included.
            (false, _, train_returns) => {
                bincode::serde::encode_to_vec((core, sets, train_returns, &self.hyper_sets), config)
            }
        }
        .expect("plain data");
        let mut bytes = bytes;
        if !self.engine.is_sequential() {
            // With the engine's version: a store begun by another version is another sweep.
            bytes.extend_from_slice(b"engine=");
            bytes.extend_from_slice(crate::run::lockstep::ENGINE_VERSION.as_bytes());
        }
        blake3::hash(&bytes).to_hex()[..32].to_string()
    }

    /// The sweep as flat `key = value` pairs, to name what differs between two configs. A
    /// lockstep sweep has `engine_version` too (the fingerprint's engine version), so that a
    /// store begun by another version is refused naming both.
    pub fn flat(&self) -> BTreeMap<String, String> {
        let mut out = BTreeMap::new();
        let mut copy = self.clone();
        copy.store.clear();
        copy.claims.clear();
        let value = serde_json::to_value(&copy).expect("plain data");
        flatten("", &value, &mut out);
        if !self.engine.is_sequential() {
            out.insert(
                "engine_version".into(),
                crate::run::lockstep::ENGINE_VERSION.into(),
            );
        }
        out
    }
}

fn flatten(prefix: &str, v: &serde_json::Value, out: &mut BTreeMap<String, String>) {
    match v {
        serde_json::Value::Object(map) => {
            for (k, x) in map {
                flatten(
                    &if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    },
                    x,
                    out,
                );
            }
        }
        serde_json::Value::Array(items) => {
            for (i, x) in items.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), x, out);
            }
            if items.is_empty() {
                out.insert(prefix.to_string(), "[]".into());
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// A job's identity: blake3 of its runs' canonical encoding (first 128 bits, hex).
pub fn job_id(runs: &[RunSpec]) -> String {
    let config = bincode::config::standard();
    // Runs hash as they did before runs had a fidelity (the same bytes as the struct without
    // that field) when they are exact, and before they had a hyper-parameter set (the struct
    // without that one) when they have none, so the job ids, and so the stores, of sweeps
    // that use neither stay as they were.
    fn legacy(r: &RunSpec) -> (&WorldSpec, &Vec<WorldSpec>, &AgentSpec, &Protocol, u64, u64) {
        (
            &r.train,
            &r.targets,
            &r.agent,
            &r.protocol,
            r.sweep_seed,
            r.seed,
        )
    }
    let bytes = if runs.iter().any(|r| r.hyper.is_some()) {
        bincode::serde::encode_to_vec(runs, config)
    } else if runs.iter().all(|r| r.fidelity.is_exact()) {
        bincode::serde::encode_to_vec(runs.iter().map(legacy).collect::<Vec<_>>(), config)
    } else {
        let with_fidelity: Vec<_> = runs.iter().map(|r| (legacy(r), r.fidelity)).collect();
        bincode::serde::encode_to_vec(with_fidelity, config)
    }
    .expect("plain data");
    let mut bytes = bytes;
    if runs.iter().any(|r| !r.engine.is_sequential()) {
        let engines: Vec<_> = runs.iter().map(|r| r.engine).collect();
        bytes.extend(bincode::serde::encode_to_vec(engines, config).expect("plain data"));
        bytes.extend_from_slice(crate::run::lockstep::ENGINE_VERSION.as_bytes());
    }
    blake3::hash(&bytes).to_hex()[..32].to_string()
}
