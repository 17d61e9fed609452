//! The plan: jobs of runs, per layout and block of seeds.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::{Sweep, Training, job_id};
use crate::run::{RunResult, RunSpec};

/// A batch of runs that one worker does in one go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Job {
    /// Stable hash of the job's content (hex).
    pub id: String,
    pub runs: Vec<RunSpec>,
}

impl Job {
    /// The layout the job trains on (a job holds one layout's trainings, [`Sweep::plan`]);
    /// "" for a job without runs.
    pub fn layout_name(&self) -> &str {
        self.runs.first().map_or("", |r| r.train.layout_name())
    }
}

/// What a worker sends back for a job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobOutcome {
    pub job_id: String,
    /// One result per run, in the job's order; or why the job failed.
    pub results: Result<Vec<RunResult>, String>,
    pub seconds: f64,
    /// The version of the lockstep engine the worker was built with
    /// ([`crate::run::lockstep::ENGINE_VERSION`]): the coordinator takes a job's lockstep
    /// results only from a worker of its own version (a stale worker binary would compute
    /// another engine's results under this sweep's name).
    pub engine_version: String,
}

/// The jobs of a sweep, in a deterministic order.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub jobs: Vec<Job>,
}

impl Sweep {
    /// The jobs: per layout and block of seeds, every training of that layout.
    pub fn plan(&self) -> Plan {
        // The trainings of each layout, layouts in the order first met.
        let mut by_layout: Vec<Vec<Training>> = Vec::new();
        let mut position: HashMap<String, usize> = HashMap::new();
        for t in self.trainings() {
            let next = by_layout.len();
            let i = *position
                .entry(t.world.layout_name().to_string())
                .or_insert(next);
            if i == next {
                by_layout.push(Vec::new());
            }
            by_layout[i].push(t);
        }
        let mut jobs = Vec::new();
        for trainings in &by_layout {
            let mut first = 0;
            while first < self.seeds {
                let last = (first + self.seeds_per_job).min(self.seeds);
                let mut runs = Vec::new();
                for t in trainings {
                    for seed in first..last {
                        runs.push(RunSpec {
                            train: t.world.clone(),
                            targets: t.targets.clone(),
                            agent: t.agent,
                            protocol: t.protocol,
                            sweep_seed: self.sweep_seed,
                            seed,
                            fidelity: t.fidelity,
                            engine: self.engine,
                            hyper: t.hyper.clone(),
                        });
                    }
                }
                jobs.push(Job {
                    id: job_id(&runs),
                    runs,
                });
                first = last;
            }
        }
        Plan { jobs }
    }
}

impl Plan {
    pub fn runs(&self) -> usize {
        self.jobs.iter().map(|j| j.runs.len()).sum()
    }

    /// Training and test episodes of the whole plan.
    pub fn episodes(&self) -> u64 {
        self.jobs
            .iter()
            .flat_map(|j| &j.runs)
            .map(|r| {
                let p = r.protocol;
                (p.blocks * (p.train_episodes_per_block + p.test_episodes * r.targets.len())) as u64
            })
            .sum()
    }
}
