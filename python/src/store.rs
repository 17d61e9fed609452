//! A sweep's store read from Python: read-only, through the store crate (every store version
//! it reads, checksums verified before any result is used, damage named), its runs and
//! curves as columns for a DataFrame, and the report's summary and claims tables as the
//! report computes them (indoor-report's analysis of a store, its CSV writer).

use std::path::PathBuf;
use std::sync::Mutex;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use indoor_report::csv;
use indoor_report::from_store::{Analysed, analyse_store};
use indoor_store::{Store, StoredRun};

use crate::{StoreError, guard};

fn store_error(e: impl std::fmt::Display) -> PyErr {
    StoreError::new_err(e.to_string())
}

#[pyclass(module = "indoor._native", frozen)]
pub struct NativeStore {
    path: PathBuf,
    /// One SQLite connection, used from one thread at a time.
    store: Mutex<Store>,
}

impl NativeStore {
    fn runs(&self) -> PyResult<Vec<StoredRun>> {
        let store = self.store.lock().expect("no reader panicked holding it");
        store.load_results().map_err(store_error)
    }

    fn analysed(&self) -> PyResult<Analysed> {
        let store = self.store.lock().expect("no reader panicked holding it");
        analyse_store(&store, &self.path, None, |_| {
            anyhow::bail!(
                "the store was made before stores kept their sweep: write its report with `indoor report` and the sweep file"
            )
        })
        .map_err(|e| store_error(format!("{e:#}")))
    }
}

#[pymethods]
impl NativeStore {
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<NativeStore> {
        py.detach(|| {
            guard(|| {
                let store = Store::open_read_only(&path).map_err(store_error)?;
                // Damage is named when the store is opened, not at the first table read.
                store.ensure_undamaged().map_err(store_error)?;
                Ok(NativeStore {
                    path,
                    store: Mutex::new(store),
                })
            })
        })
    }

    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    #[getter]
    fn schema_version(&self) -> u32 {
        self.store.lock().expect("unpoisoned").schema_version()
    }

    /// Sweep id, fingerprint, config path, host, versions.
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let info = {
            let store = self.store.lock().expect("unpoisoned");
            store.sweep_info().map_err(store_error)?
        };
        let d = PyDict::new(py);
        d.set_item("sweep_id", info.sweep_id)?;
        d.set_item("config_path", info.config_path)?;
        d.set_item("fingerprint", info.fingerprint)?;
        d.set_item("overrides", info.overrides)?;
        d.set_item("git_commit", info.git_commit)?;
        d.set_item("host", info.host)?;
        d.set_item("versions", info.versions.into_iter().collect::<Vec<_>>())?;
        Ok(d)
    }

    /// One entry per run: the columns of `Store.runs()` and, per run, its curves.
    fn run_columns<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let runs = py.detach(|| guard(|| self.runs()))?;
        let d = PyDict::new(py);
        let col = |f: &dyn Fn(&StoredRun) -> String| runs.iter().map(f).collect::<Vec<_>>();
        d.set_item(
            "run",
            PyArray1::from_vec(py, (0..runs.len() as i64).collect()),
        )?;
        d.set_item("job", col(&|r| r.job_id.clone()))?;
        d.set_item(
            "run_index",
            PyArray1::from_vec(py, runs.iter().map(|r| r.run_index as i64).collect()),
        )?;
        d.set_item("train", col(&|r| r.train_world.clone()))?;
        d.set_item("layout", col(&|r| r.train_layout.clone()))?;
        d.set_item("dynamics", col(&|r| r.train_dynamics.clone()))?;
        d.set_item(
            "sigma",
            PyArray1::from_vec(py, runs.iter().map(|r| r.train_sigma).collect()),
        )?;
        d.set_item("agent", col(&|r| r.agent.clone()))?;
        d.set_item("fidelity", col(&|r| r.fidelity.to_string()))?;
        d.set_item(
            "hyper",
            runs.iter().map(|r| r.hyper.clone()).collect::<Vec<_>>(),
        )?;
        d.set_item(
            "seed",
            PyArray1::from_vec(py, runs.iter().map(|r| r.seed as i64).collect()),
        )?;
        d.set_item("identity", col(&|r| format!("{:016x}", r.identity)))?;
        d.set_item(
            "steps",
            PyArray1::from_vec(py, runs.iter().map(|r| r.steps as i64).collect()),
        )?;
        d.set_item(
            "train_truncated",
            PyArray1::from_vec(py, runs.iter().map(|r| r.train_truncated as i64).collect()),
        )?;
        d.set_item(
            "states_visited",
            PyArray1::from_vec(
                py,
                runs.iter()
                    .map(|r| r.visited_states.count() as i64)
                    .collect(),
            ),
        )?;
        Ok(d)
    }

    /// Long form: run, side (L where the run trained on the target, else G), target, block
    /// (from 1), score (as stored, f32 widened).
    fn curve_columns<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let runs = py.detach(|| guard(|| self.runs()))?;
        let (mut run, mut side, mut target, mut block, mut score) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (i, r) in runs.iter().enumerate() {
            for c in &r.targets {
                let s = if c.target == r.train_world { "L" } else { "G" };
                for (b, &x) in c.scores.iter().enumerate() {
                    run.push(i as i64);
                    side.push(s);
                    target.push(c.target.clone());
                    block.push(b as i64 + 1);
                    score.push(f64::from(x));
                }
            }
        }
        let d = PyDict::new(py);
        d.set_item("run", PyArray1::from_vec(py, run))?;
        d.set_item("side", side)?;
        d.set_item("target", target)?;
        d.set_item("block", PyArray1::from_vec(py, block))?;
        d.set_item("score", PyArray1::from_vec(py, score))?;
        Ok(d)
    }

    /// The sweep's hyper-parameter sets (empty without sets), in its order: per set its
    /// name, its values, whether it is the reference set, and per agent type the set its runs
    /// are stored under (a set that trains an agent type as an earlier set does shares that
    /// set's runs).
    fn hyper_sets<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let sweep = py.detach(|| {
            guard(|| {
                let store = self.store.lock().expect("no reader panicked holding it");
                store.stored_sweep().map_err(store_error)
            })
        })?;
        let Some(sweep) = sweep else {
            return Ok(Vec::new());
        };
        let reference = sweep.reference_hyper_set();
        let stored = sweep.stored_hyper_sets();
        let mut out = Vec::new();
        for (i, set) in sweep.hyper_sets.iter().enumerate() {
            let d = PyDict::new(py);
            d.set_item("name", &set.name)?;
            for key in indoor_core::plan::HyperKey::ALL {
                d.set_item(key.name(), set.value(key))?;
            }
            d.set_item("reference", reference == Some(i))?;
            let runs = PyDict::new(py);
            for (agent, under) in sweep.agents.iter().zip(&stored[i]) {
                runs.set_item(agent.name(), under)?;
            }
            d.set_item("runs_stored_under", runs)?;
            out.push(d);
        }
        Ok(out)
    }

    /// The report's summary.csv of this store, as text.
    fn summary_csv(&self, py: Python<'_>) -> PyResult<String> {
        py.detach(|| guard(|| Ok(csv::summary(&self.analysed()?.analyses))))
    }

    /// The report's claims.csv of this store, as text.
    fn claims_csv(&self, py: Python<'_>) -> PyResult<String> {
        py.detach(|| {
            guard(|| {
                let analysed = self.analysed()?;
                Ok(csv::claims(&analysed.sweep, &analysed.claims))
            })
        })
    }
}
