//! `indoor._native`: the engine for Python. A world ([`NativeWorld`]: the MDP, its δ draw,
//! its explicit model as arrays), episodes played one step at a time ([`NativeEnv`]) or N at
//! once without the GIL ([`NativeVecEnv`]), in-process training (`train`) and stores read
//! (`NativeStore`). The typed Python layer around it is `python/indoor/`.
//!
//! Every error is a Python exception with the engine's message (`ValueError`, or
//! `indoor.StoreError` for stores); a panic is caught at the boundary and becomes a
//! `RuntimeError` naming it, never an abort of the interpreter.

mod grid;
mod model;
mod store;
mod train;
mod world;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;

use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use model::NativeWorld;
use world::{Built, Player};

pyo3::create_exception!(
    _native,
    StoreError,
    pyo3::exceptions::PyException,
    "A store that is not an indoor store, is damaged, or is of a newer version."
);

/// Runs `f`, turning a panic into a `RuntimeError` (PyO3 would raise its `PanicException`,
/// which `except Exception` does not catch).
pub(crate) fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            Err(PyRuntimeError::new_err(format!(
                "internal error in the indoor engine (a bug; please report it): {msg}"
            )))
        }
    }
}

pub(crate) fn value_error(msg: String) -> PyErr {
    PyValueError::new_err(msg)
}

/// One environment's episodes, a step at a time.
#[pyclass(module = "indoor._native")]
pub struct NativeEnv {
    world: Arc<Built>,
    player: Player,
}

#[pymethods]
impl NativeEnv {
    #[new]
    fn new(world: &NativeWorld) -> PyResult<NativeEnv> {
        let player = world.built.player().map_err(value_error)?;
        Ok(NativeEnv {
            world: world.built.clone(),
            player,
        })
    }

    /// Seeds the episodes' random stream.
    fn seed(&mut self, seed: u64) {
        self.player.seed(seed);
    }

    /// Starts an episode; returns the start state.
    fn reset(&mut self) -> usize {
        self.player.reset();
        self.player.state
    }

    /// (next state, reward, terminated, truncated).
    fn step(&mut self, action: i64) -> PyResult<(usize, f64, bool, bool)> {
        if self.player.ended {
            return Err(value_error(
                "step() after the episode ended (terminated or truncated): call reset() first"
                    .into(),
            ));
        }
        let r = self
            .world
            .row_of(self.player.state, action)
            .map_err(value_error)?;
        let o = guard(|| Ok(self.player.step(&self.world, r)))?;
        Ok((o.state, o.reward, o.terminated, o.truncated))
    }

    #[getter]
    fn state(&self) -> usize {
        self.player.state
    }

    #[getter]
    fn steps(&self) -> usize {
        self.player.steps
    }
}

/// N environments of one world stepped in one call, without the GIL, with gymnasium's
/// next-step autoreset: the step after an episode's end resets that sub-environment (its
/// action is ignored, its reward 0, its flags false) and returns the start state.
#[pyclass(module = "indoor._native")]
pub struct NativeVecEnv {
    /// One world per sub-environment (the same `Arc` when the δ draw is shared).
    worlds: Vec<Arc<Built>>,
    players: Vec<Player>,
    /// Per state, its legal actions as 0/1 bytes (num_actions a state): the action masks of
    /// the infos, written here rather than gathered by NumPy (a third of a step's time at
    /// N = 256).
    masks: Vec<i8>,
    num_actions: usize,
}

/// States and their action masks.
type States<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray2<i8>>);

/// The outputs of a vector step, filled without the GIL.
struct VecStep {
    obs: Vec<i64>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    masks: Vec<i8>,
}

#[pymethods]
impl NativeVecEnv {
    /// `noise_seeds`: one δ draw's seed per sub-environment, or none for the world's draw in
    /// all of them.
    #[new]
    #[pyo3(signature = (world, num_envs, noise_seeds=None))]
    fn new(
        py: Python<'_>,
        world: &NativeWorld,
        num_envs: usize,
        noise_seeds: Option<Vec<u64>>,
    ) -> PyResult<NativeVecEnv> {
        if num_envs == 0 {
            return Err(value_error("num_envs must be at least 1".into()));
        }
        let base = world.built.clone();
        let worlds: Vec<Arc<Built>> = match noise_seeds {
            None => vec![base; num_envs],
            Some(seeds) => {
                if seeds.len() != num_envs {
                    return Err(value_error(format!(
                        "noise_seeds has {} seeds for {num_envs} sub-environments",
                        seeds.len()
                    )));
                }
                py.detach(|| {
                    guard(|| {
                        seeds
                            .iter()
                            .map(|&k| base.with_noise_seed(k).map(Arc::new))
                            .collect::<Result<Vec<_>, _>>()
                            .map_err(value_error)
                    })
                })?
            }
        };
        let players = worlds
            .iter()
            .map(|w| w.player())
            .collect::<Result<Vec<_>, _>>()
            .map_err(value_error)?;
        let m = &world.built.mdp;
        let num_actions = m.game.action_names().len();
        let mut masks = vec![0i8; m.n_states() * num_actions];
        for st in 0..m.n_states() {
            for r in m.rows(st) {
                masks[st * num_actions + m.row_action[r] as usize] = 1;
            }
        }
        Ok(NativeVecEnv {
            worlds,
            players,
            masks,
            num_actions,
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.players.len()
    }

    /// Seeds each sub-environment's episode stream.
    fn seed(&mut self, seeds: Vec<u64>) -> PyResult<()> {
        if seeds.len() != self.players.len() {
            return Err(value_error(format!(
                "{} seeds for {} sub-environments",
                seeds.len(),
                self.players.len()
            )));
        }
        for (p, s) in self.players.iter_mut().zip(seeds) {
            p.seed(s);
        }
        Ok(())
    }

    /// Starts an episode in every sub-environment; returns their states and action masks.
    fn reset<'py>(&mut self, py: Python<'py>) -> PyResult<States<'py>> {
        let obs: Vec<i64> = self
            .players
            .iter_mut()
            .map(|p| {
                p.reset();
                p.state as i64
            })
            .collect();
        let masks = self.masks_of(&obs);
        Ok((PyArray1::from_vec(py, obs), self.mask_array(py, masks)?))
    }

    /// (states, rewards, terminated, truncated) of one step of every sub-environment.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<(
        Bound<'py, PyArray1<i64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray2<i8>>,
    )> {
        let actions = actions.as_slice()?;
        let n = self.players.len();
        if actions.len() != n {
            return Err(value_error(format!(
                "{} actions for {n} sub-environments",
                actions.len()
            )));
        }
        let out = py.detach(|| guard(|| self.step_all(actions).map_err(value_error)))?;
        Ok((
            PyArray1::from_vec(py, out.obs),
            PyArray1::from_vec(py, out.rewards),
            PyArray1::from_vec(py, out.terminated),
            PyArray1::from_vec(py, out.truncated),
            self.mask_array(py, out.masks)?,
        ))
    }
}

impl NativeVecEnv {
    fn masks_of(&self, states: &[i64]) -> Vec<i8> {
        let a = self.num_actions;
        let mut out = Vec::with_capacity(states.len() * a);
        for &s in states {
            out.extend_from_slice(&self.masks[s as usize * a..(s as usize + 1) * a]);
        }
        out
    }

    fn mask_array<'py>(
        &self,
        py: Python<'py>,
        masks: Vec<i8>,
    ) -> PyResult<Bound<'py, PyArray2<i8>>> {
        let shape = (self.players.len(), self.num_actions);
        let a = numpy::ndarray::Array2::from_shape_vec(shape, masks)
            .map_err(|e| value_error(e.to_string()))?;
        Ok(a.into_pyarray(py))
    }

    fn step_all(&mut self, actions: &[i64]) -> Result<VecStep, String> {
        let n = self.players.len();
        // Every action is checked before any sub-environment moves: an error leaves them all
        // as they were.
        let mut rows = Vec::with_capacity(n);
        for (i, (p, &a)) in self.players.iter().zip(actions).enumerate() {
            if p.ended {
                rows.push(usize::MAX);
            } else {
                let w = &self.worlds[i];
                rows.push(
                    w.row_of(p.state, a)
                        .map_err(|e| format!("sub-environment {i}: {e}"))?,
                );
            }
        }
        let mut out = VecStep {
            obs: Vec::with_capacity(n),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            masks: Vec::new(),
        };
        for ((p, w), r) in self.players.iter_mut().zip(&self.worlds).zip(rows) {
            if r == usize::MAX {
                p.reset();
                out.obs.push(p.state as i64);
                out.rewards.push(0.0);
                out.terminated.push(false);
                out.truncated.push(false);
            } else {
                let o = p.step(w, r);
                out.obs.push(o.state as i64);
                out.rewards.push(o.reward);
                out.terminated.push(o.terminated);
                out.truncated.push(o.truncated);
            }
        }
        out.masks = self.masks_of(&out.obs);
        Ok(out)
    }
}

/// The seed of the δ draws of seed k in a sweep of `sweep_seed`: what a sweep's (and
/// `indoor train`'s) target worlds of seed k are drawn with.
#[pyfunction]
fn sweep_noise_seed(sweep_seed: u64, k: u64) -> u64 {
    world::sweep_noise_seed(sweep_seed, k)
}

/// Panics inside the guard: what a bug in the engine would do, for the test that it becomes a
/// `RuntimeError` and not an abort.
#[pyfunction]
fn _panic_inside(message: &str) -> PyResult<()> {
    guard(|| panic!("{message}"))
}

/// The built-in layouts' names.
#[pyfunction]
fn builtin_layouts() -> Vec<&'static str> {
    world::builtin_names()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<NativeWorld>()?;
    m.add_class::<NativeEnv>()?;
    m.add_class::<NativeVecEnv>()?;
    m.add_class::<store::NativeStore>()?;
    m.add("StoreError", m.py().get_type::<StoreError>())?;
    m.add_function(wrap_pyfunction!(sweep_noise_seed, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_layouts, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_inside, m)?)?;
    m.add_function(wrap_pyfunction!(train::train, m)?)?;
    m.add("VERSION", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
