//! A world and its explicit model as NumPy arrays: states, actions, the transition table in
//! CSR form over (state, action) rows (noise-free: the sparse standard table; noisy: the
//! dense δ-environment, up to a size limit), any noisy row as a dense vector, and the optimal
//! values by the core's dynamic programming.

use std::sync::{Arc, OnceLock};

use numpy::ndarray::{Array2, Array4};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray4};
use pyo3::prelude::*;

use indoor_core::agents::DEFAULT_GAMMA;
use indoor_core::dp;

use crate::world::{self, Built, WorldArgs};
use crate::{grid, guard, value_error};

/// Convergence tolerance of value iteration (as `indoor mdp`).
const TOLERANCE: f64 = 1e-9;

/// A world: layout, dynamics, σ and its δ draw, fidelity, step cap; built once and shared by
/// its model and its environments.
#[pyclass(module = "indoor._native", frozen)]
pub struct NativeWorld {
    pub(crate) built: Arc<Built>,
    grids: OnceLock<Vec<u8>>,
}

/// CSR arrays over the rows `state * num_actions + action`.
type Csr<'py> = (
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

impl NativeWorld {
    fn check_state(&self, s: i64) -> PyResult<usize> {
        let n = self.built.mdp.n_states();
        usize::try_from(s).ok().filter(|&s| s < n).ok_or_else(|| {
            value_error(format!(
                "state {s} is not a state of this world: 0 .. {}",
                n - 1
            ))
        })
    }

    fn grids(&self) -> PyResult<&[u8]> {
        if let Some(g) = self.grids.get() {
            return Ok(g);
        }
        let g = grid::grids(&self.built.layout, &self.built.mdp).map_err(value_error)?;
        Ok(self.grids.get_or_init(|| g))
    }
}

#[pymethods]
impl NativeWorld {
    #[new]
    #[pyo3(signature = (layout, dynamics=None, sigma=0.0, noise_seed=0, fidelity="exact", max_steps=None))]
    fn new(
        py: Python<'_>,
        layout: &str,
        dynamics: Option<&str>,
        sigma: f64,
        noise_seed: u64,
        fidelity: &str,
        max_steps: Option<usize>,
    ) -> PyResult<NativeWorld> {
        let args = WorldArgs {
            layout: layout.into(),
            dynamics: dynamics.map(String::from),
            sigma,
            noise_seed,
            fidelity: fidelity.into(),
            max_steps,
        };
        let built = py.detach(|| guard(|| world::build(&args).map_err(value_error)))?;
        Ok(NativeWorld {
            built: Arc::new(built),
            grids: OnceLock::new(),
        })
    }

    /// `layout/dynamics` (`/authors` under the authors' physics), the MDP's name.
    #[getter]
    fn name(&self) -> String {
        self.built.mdp.name.clone()
    }
    #[getter]
    fn layout(&self) -> String {
        self.built.layout.name.clone()
    }
    #[getter]
    fn layout_text(&self) -> String {
        self.built.layout.text()
    }
    #[getter]
    fn game(&self) -> String {
        self.built.mdp.game_kind().to_string()
    }
    #[getter]
    fn dynamics(&self) -> String {
        self.built.mdp.dynamics.to_string()
    }
    /// The variants that act on this world.
    #[getter]
    fn fidelity(&self) -> String {
        self.built.fidelity.to_string()
    }
    /// The variants asked for that change nothing in this world.
    #[getter]
    fn inert_variants(&self) -> Vec<&'static str> {
        self.built.inert.clone()
    }
    #[getter]
    fn sigma(&self) -> f64 {
        self.built.sigma.get()
    }
    #[getter]
    fn noise_seed(&self) -> u64 {
        self.built.noise_seed
    }
    #[getter]
    fn max_steps(&self) -> usize {
        self.built.max_steps
    }
    #[getter]
    fn identity(&self) -> String {
        format!("{:016x}", self.built.mdp.identity)
    }
    #[getter]
    fn width(&self) -> usize {
        self.built.layout.width
    }
    #[getter]
    fn height(&self) -> usize {
        self.built.layout.height
    }
    #[getter]
    fn num_states(&self) -> usize {
        self.built.mdp.n_states()
    }
    #[getter]
    fn num_actions(&self) -> usize {
        self.built.mdp.game.action_names().len()
    }
    #[getter]
    fn action_names(&self) -> Vec<&'static str> {
        self.built.mdp.game.action_names().to_vec()
    }
    #[getter]
    fn channels(&self) -> Vec<&'static str> {
        grid::channels(self.built.mdp.game_kind()).to_vec()
    }
    /// Why this world has no single transition table (`None` if it has one).
    #[getter]
    fn model_problem(&self) -> Option<String> {
        self.built.model_problem()
    }

    /// Every state's text, as in states.csv.
    fn state_texts(&self) -> Vec<String> {
        let m = &self.built.mdp;
        m.code.iter().map(|&c| m.game.describe(c)).collect()
    }

    /// Every state's kind: live, win or lose.
    fn state_kinds(&self) -> Vec<&'static str> {
        self.built.mdp.kind.iter().map(|k| k.name()).collect()
    }

    /// Food or bricks left in each state.
    fn items<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        PyArray1::from_slice(py, &self.built.mdp.items)
    }

    /// (num_states, num_actions) bools: the legal actions of each state.
    fn legal_mask<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<bool>> {
        let m = &self.built.mdp;
        let a = self.num_actions();
        let mut mask = Array2::from_elem((m.n_states(), a), false);
        for s in 0..m.n_states() {
            for r in m.rows(s) {
                mask[(s, m.row_action[r] as usize)] = true;
            }
        }
        mask.into_pyarray(py)
    }

    /// (num_states, channels, height, width) uint8: every state's grid observation.
    fn grid_observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray4<u8>>> {
        let g = self.grids()?.to_vec();
        let shape = (
            self.built.mdp.n_states(),
            self.channels().len(),
            self.height(),
            self.width(),
        );
        let a = Array4::from_shape_vec(shape, g).map_err(|e| value_error(e.to_string()))?;
        Ok(a.into_pyarray(py))
    }

    /// The noise-free table: (indptr, next_state, probability, reward), rows
    /// `state * num_actions + action` (empty for illegal actions and terminal states).
    fn standard_table<'py>(&self, py: Python<'py>) -> Csr<'py> {
        let m = &self.built.mdp;
        let a = self.num_actions();
        let mut indptr = Vec::with_capacity(m.n_states() * a + 1);
        let (mut next, mut prob, mut reward) = (Vec::new(), Vec::new(), Vec::new());
        indptr.push(0i64);
        for s in 0..m.n_states() {
            let mut by_action = vec![None; a];
            for r in m.rows(s) {
                by_action[m.row_action[r] as usize] = Some(r);
            }
            for row in by_action {
                if let Some(r) = row {
                    for e in m.entries(r) {
                        next.push(m.next[e] as i64);
                        prob.push(m.prob[e]);
                        reward.push(m.reward[e]);
                    }
                }
                indptr.push(next.len() as i64);
            }
        }
        (
            PyArray1::from_vec(py, indptr),
            PyArray1::from_vec(py, next),
            PyArray1::from_vec(py, prob),
            PyArray1::from_vec(py, reward),
        )
    }

    /// The δ-environment's table, dense (every live row lists every state), as CSR like
    /// [`NativeWorld::standard_table`]; refused above `max_entries` entries.
    fn noisy_table<'py>(&self, py: Python<'py>, max_entries: u64) -> PyResult<Csr<'py>> {
        let b = &self.built;
        let m = &b.mdp;
        let env = match (b.model_problem(), b.delta_env()) {
            (Some(p), _) => return Err(value_error(p)),
            (None, None) => return Ok(self.standard_table(py)),
            (None, Some(env)) => env,
        };
        let entries = m.n_rows() as u64 * m.n_states() as u64;
        if entries > max_entries {
            return Err(value_error(format!(
                "the noisy table of {} is dense, {} rows x {} states = {} entries, more than max_entries {}: raise max_entries, or read rows one at a time with model.row(s, a)",
                m.name,
                m.n_rows(),
                m.n_states(),
                entries,
                max_entries
            )));
        }
        let a = self.num_actions();
        let n = m.n_states();
        let out = py.detach(|| {
            guard(|| {
                let mut indptr = Vec::with_capacity(n * a + 1);
                let mut next = Vec::with_capacity(entries as usize);
                let mut prob = Vec::with_capacity(entries as usize);
                let mut reward = Vec::with_capacity(entries as usize);
                indptr.push(0i64);
                for s in 0..n {
                    let mut by_action = vec![None; a];
                    for r in m.rows(s) {
                        by_action[m.row_action[r] as usize] = Some(r);
                    }
                    for row in by_action {
                        if let Some(r) = row {
                            for (j, p) in env.dense_row(m, r).into_iter().enumerate() {
                                next.push(j as i64);
                                prob.push(p);
                                reward.push(m.reward_of(s, j));
                            }
                        }
                        indptr.push(next.len() as i64);
                    }
                }
                Ok((indptr, next, prob, reward))
            })
        })?;
        Ok((
            PyArray1::from_vec(py, out.0),
            PyArray1::from_vec(py, out.1),
            PyArray1::from_vec(py, out.2),
            PyArray1::from_vec(py, out.3),
        ))
    }

    /// T(.|s, a) as a dense vector over the states (the δ-environment's, if noisy).
    fn row<'py>(
        &self,
        py: Python<'py>,
        state: i64,
        action: i64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let b = &self.built;
        if let Some(p) = b.model_problem() {
            return Err(value_error(p));
        }
        let s = self.check_state(state)?;
        let r = b.row_of(s, action).map_err(value_error)?;
        let m = &b.mdp;
        let row = match b.delta_env() {
            Some(env) => env.dense_row(m, r),
            None => {
                let mut row = vec![0.0; m.n_states()];
                for e in m.entries(r) {
                    row[m.next[e] as usize] += m.prob[e];
                }
                row
            }
        };
        Ok(PyArray1::from_vec(py, row))
    }

    /// r(s, s') for every s': the reward of arriving in s' from `state` (any action).
    fn rewards_from<'py>(
        &self,
        py: Python<'py>,
        state: i64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let s = self.check_state(state)?;
        let m = &self.built.mdp;
        Ok(PyArray1::from_vec(
            py,
            (0..m.n_states()).map(|j| m.reward_of(s, j)).collect(),
        ))
    }

    /// (V*, Q*, R): the optimal discounted values at `gamma` (Q* as (states, actions), NaN
    /// for illegal actions) and the optimal expected undiscounted return within `horizon`
    /// steps from every state (R* is its value at the start state), by the core's dynamic
    /// programming.
    #[pyo3(signature = (gamma=DEFAULT_GAMMA, horizon=None))]
    #[allow(clippy::type_complexity)]
    fn optimal_values<'py>(
        &self,
        py: Python<'py>,
        gamma: f64,
        horizon: Option<usize>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<f64>>,
    )> {
        let b = &self.built;
        if let Some(p) = b.model_problem() {
            return Err(value_error(p));
        }
        if !(gamma.is_finite() && (0.0..1.0).contains(&gamma)) {
            return Err(value_error(format!(
                "gamma must be in [0, 1) (discounted values), got {gamma}"
            )));
        }
        let horizon = horizon.unwrap_or(b.max_steps);
        let a = self.num_actions();
        let (disc, undisc) = py.detach(|| {
            guard(|| {
                let env = b.delta_env();
                Ok((
                    dp::discounted(&b.mdp, env, gamma, TOLERANCE),
                    dp::undiscounted(&b.mdp, env, horizon),
                ))
            })
        })?;
        let m = &b.mdp;
        let mut q = Array2::from_elem((m.n_states(), a), f64::NAN);
        for s in 0..m.n_states() {
            for r in m.rows(s) {
                q[(s, m.row_action[r] as usize)] = disc.q[r];
            }
        }
        Ok((
            PyArray1::from_vec(py, disc.v),
            q.into_pyarray(py),
            PyArray1::from_vec(py, undisc.v),
        ))
    }
}
