//! Dynamic programming on the explicit model (SPEC 6): the optimal discounted Q/V that the
//! agents approximate, and the optimal expected undiscounted return within the episode step
//! cap (R*, for regret). Works on a noise-free MDP and on a δ-environment.
//!
//! For a δ-environment the expectation over T_δ of a row splits into the standard part and
//! the noise part: E[f(s')] = (n Σ_e p_e f(next_e) + Σ_j |δ_j| f(j)) / (n + Σ_j |δ_j|).
//! The noise part is a dense row; we regenerate the |δ| once into a dense f32 matrix
//! (|rows| × |S|, 9 MB for PacMan v2) and take its products with V in f32 (vectorised).

use crate::mdp::Mdp;
use crate::noise::DeltaEnv;

/// Optimal values: `q` per row, `v` per state (0 on terminal states).
#[derive(Debug, Clone)]
pub struct Solution {
    pub q: Vec<f64>,
    pub v: Vec<f64>,
    /// Sweeps until convergence (or the horizon).
    pub iterations: usize,
}

/// The expectation operator of a world, prepared once: per row the expected reward, and
/// (if noisy) the dense noise weights.
struct Backup<'a> {
    mdp: &'a Mdp,
    expected_reward: Vec<f64>,
    noise: Option<NoiseRows>,
}

struct NoiseRows {
    /// |δ(r, j)| row by row, f32.
    abs_delta: Vec<f32>,
    /// n / (n + Σ|δ|) and 1 / (n + Σ|δ|) per row.
    standard_weight: Vec<f64>,
    noise_weight: Vec<f64>,
}

impl<'a> Backup<'a> {
    fn new(mdp: &'a Mdp, env: Option<&DeltaEnv>) -> Backup<'a> {
        let n = mdp.n_states();
        let rows = mdp.n_rows();
        let standard_reward = |r: usize| {
            mdp.entries(r)
                .map(|e| mdp.prob[e] * mdp.reward[e])
                .sum::<f64>()
        };
        let Some(env) = env else {
            return Backup {
                mdp,
                expected_reward: (0..rows).map(standard_reward).collect(),
                noise: None,
            };
        };
        let mut abs_delta = Vec::with_capacity(rows * n);
        let (mut standard_weight, mut noise_weight, mut expected_reward) = (vec![], vec![], vec![]);
        let mut row = Vec::new();
        for r in 0..rows {
            env.abs_delta_row(r, &mut row);
            let s = mdp.row_state(r);
            let z = n as f64 + env.row_noise(r);
            let noise_reward: f64 = row
                .iter()
                .enumerate()
                .map(|(j, &d)| d * mdp.reward_of(s, j))
                .sum();
            expected_reward.push((n as f64 * standard_reward(r) + noise_reward) / z);
            standard_weight.push(n as f64 / z);
            noise_weight.push(1.0 / z);
            abs_delta.extend(row.iter().map(|&d| d as f32));
        }
        Backup {
            mdp,
            expected_reward,
            noise: Some(NoiseRows {
                abs_delta,
                standard_weight,
                noise_weight,
            }),
        }
    }

    /// The smallest change worth iterating for: the f32 noise products cannot resolve less.
    fn floor(&self, tol: f64) -> f64 {
        if self.noise.is_some() {
            tol.max(1e-5)
        } else {
            tol
        }
    }

    /// E[v(s')] under row r; `v32` is `v` in f32 for the dense noise part.
    fn expected_next(&self, r: usize, v: &[f64], v32: &[f32]) -> f64 {
        let standard: f64 = self
            .mdp
            .entries(r)
            .map(|e| self.mdp.prob[e] * v[self.mdp.next[e] as usize])
            .sum();
        match &self.noise {
            None => standard,
            Some(nr) => {
                let n = v.len();
                let noisy = dot(&nr.abs_delta[r * n..(r + 1) * n], v32);
                nr.standard_weight[r] * standard + nr.noise_weight[r] * noisy
            }
        }
    }

    /// One Bellman sweep: q from v, then the new v; returns the largest change of v.
    fn sweep(&self, gamma: f64, v: &[f64], q: &mut [f64], v_new: &mut [f64]) -> f64 {
        let v32: Vec<f32> = if self.noise.is_some() {
            v.iter().map(|&x| x as f32).collect()
        } else {
            Vec::new()
        };
        let mut change: f64 = 0.0;
        for s in 0..v.len() {
            let rows = self.mdp.rows(s);
            if rows.is_empty() {
                v_new[s] = 0.0;
                continue;
            }
            let mut best = f64::NEG_INFINITY;
            for r in rows {
                q[r] = self.expected_reward[r] + gamma * self.expected_next(r, v, &v32);
                best = best.max(q[r]);
            }
            change = change.max((best - v[s]).abs());
            v_new[s] = best;
        }
        change
    }
}

/// Optimal discounted Q and V by value iteration, to a sup-norm change below `tol`.
pub fn discounted(mdp: &Mdp, env: Option<&DeltaEnv>, gamma: f64, tol: f64) -> Solution {
    let backup = Backup::new(mdp, env);
    let (mut v, mut v_new) = (vec![0.0; mdp.n_states()], vec![0.0; mdp.n_states()]);
    let mut q = vec![0.0; mdp.n_rows()];
    let mut iterations = 0;
    loop {
        iterations += 1;
        let change = backup.sweep(gamma, &v, &mut q, &mut v_new);
        std::mem::swap(&mut v, &mut v_new);
        // Contraction bound: the remaining error is at most change·γ/(1-γ).
        if change * gamma / (1.0 - gamma) < backup.floor(tol) || iterations >= 100_000 {
            break;
        }
    }
    Solution { q, v, iterations }
}

/// Optimal expected undiscounted return from each state with at most `horizon` steps left
/// (finite-horizon DP); stops early once another step changes no value by more than 1e-10
/// (1e-5 on a δ-environment, where the f32 noise products set the precision).
pub fn undiscounted(mdp: &Mdp, env: Option<&DeltaEnv>, horizon: usize) -> Solution {
    let backup = Backup::new(mdp, env);
    let (mut v, mut v_new) = (vec![0.0; mdp.n_states()], vec![0.0; mdp.n_states()]);
    let mut q = vec![0.0; mdp.n_rows()];
    let mut iterations = 0;
    while iterations < horizon {
        iterations += 1;
        let change = backup.sweep(1.0, &v, &mut q, &mut v_new);
        std::mem::swap(&mut v, &mut v_new);
        if change < backup.floor(1e-10) {
            break;
        }
    }
    Solution { q, v, iterations }
}

/// Σ a_i b_i in f32 with eight independent partial sums (so that it vectorises), then f64.
/// Relative error about 1e-6: plenty for values that the agents' scores are compared to.
fn dot(a: &[f32], b: &[f32]) -> f64 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    acc.iter().map(|&x| x as f64).sum::<f64>() + tail as f64
}
