//! What identifies a sweep's results and a job: the fingerprint, the flat view of a sweep
//! (to name what differs between two), and job ids.

use std::collections::BTreeMap;

use super::{Sweep, TrainReturns};
use crate::fidelity::Fidelity;
use crate::run::RunSpec;

impl Sweep {
    /// A hash of everything that determines the results (not where they are stored, nor
    /// the claims, which only say how to read them), and what the store keeps of them. A
    /// sweep run under the exact model alone, keeping block means, hashes as it did before
    /// sweeps had variant sets and that choice.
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
        let bytes = match (self.fidelities == [Fidelity::EXACT], self.train_returns) {
            (true, TrainReturns::BlockMeans) => bincode::serde::encode_to_vec(core, config),
            (false, TrainReturns::BlockMeans) => {
                bincode::serde::encode_to_vec((core, sets), config)
            }
            (_, TrainReturns::Episodes) => {
                bincode::serde::encode_to_vec((core, sets, "train_returns=episodes"), config)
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

    /// The sweep as flat `key = value` pairs, to name what differs between two configs.
    pub fn flat(&self) -> BTreeMap<String, String> {
        let mut out = BTreeMap::new();
        let mut copy = self.clone();
        copy.store.clear();
        copy.claims.clear();
        let value = serde_json::to_value(&copy).expect("plain data");
        flatten("", &value, &mut out);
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
    // Exact runs hash as they did before runs had a fidelity (the same bytes as the struct
    // without that field), so the job ids, and so the stores, of exact sweeps stay as they were.
    let bytes = if runs.iter().all(|r| r.fidelity.is_exact()) {
        let legacy: Vec<_> = runs
            .iter()
            .map(|r| {
                (
                    &r.train,
                    &r.targets,
                    &r.agent,
                    &r.protocol,
                    r.sweep_seed,
                    r.seed,
                )
            })
            .collect();
        bincode::serde::encode_to_vec(legacy, config)
    } else {
        // The runs as encoded before they had an engine (the same bytes as the struct
        // without that field).
        let before_engines: Vec<_> = runs
            .iter()
            .map(|r| {
                (
                    &r.train,
                    &r.targets,
                    &r.agent,
                    &r.protocol,
                    r.sweep_seed,
                    r.seed,
                    r.fidelity,
                )
            })
            .collect();
        bincode::serde::encode_to_vec(before_engines, config)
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
