//! Noise injection: δ-environments (SPEC 4).
//!
//! For a row (s, a) with standard successor probabilities p(s'|s,a) over the |S| = n states,
//!
//!   T_δ(s'|s,a) = ( n·p(s'|s,a) + |δ(s,a,s')| ) / ( n + Σ_j |δ(s,a,j)| ),  δ ~ Normal(0, σ).
//!
//! The n·|rows| noise values (41 M for Pong p2) are never stored. Each value is regenerated
//! on demand from a counter-based seed: the values of row r, block b (states
//! b·BLOCK .. b·BLOCK+BLOCK) come from a generator seeded with (MDP identity, seed, r, b). At
//! build time we keep only, per row, the running sum of |δ| at the end of each block. A
//! sample then is exact: draw u uniform on [0, n + Σ|δ|); below n it picks a standard
//! successor by p; above, binary search finds the block and one regenerated block finds the
//! state. Everything is a pure function of (MDP identity, σ, seed); δ = σ·z with one unit
//! draw z per (MDP, seed).

use std::sync::Arc;

use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};

use crate::mdp::Mdp;
use crate::seed::{self, stream};

/// Number of states whose noise values are regenerated together.
pub const BLOCK: usize = 32;

/// One draw of |z|, z ~ Normal(0, 1), for every (row, state) of an MDP, kept as sums only.
/// δ = σ·z, so one unit draw serves every σ of the same (MDP, seed): the σ levels of a
/// target are common-random-number variants of each other.
#[derive(Debug, Clone)]
pub struct UnitNoise {
    pub seed: u64,
    key: u64,
    n_states: usize,
    n_blocks: usize,
    /// Σ_j |z(r, j)| per row.
    row_sum: Vec<f64>,
    /// Per row, the sum of |z| up to the end of each block (`n_blocks` values a row).
    block_cum: Vec<f64>,
}

impl UnitNoise {
    /// Draws the unit noise of `mdp` for `seed`: one normal variate per (row, state).
    pub fn new(mdp: &Mdp, seed: u64) -> UnitNoise {
        let n_states = mdp.n_states();
        let n_blocks = n_states.div_ceil(BLOCK);
        let mut unit = UnitNoise {
            seed,
            key: seed::derive(&[stream::NOISE, mdp.identity, seed]),
            n_states,
            n_blocks,
            row_sum: Vec::with_capacity(mdp.n_rows()),
            block_cum: Vec::with_capacity(mdp.n_rows() * n_blocks),
        };
        let mut values = [0.0; BLOCK];
        for r in 0..mdp.n_rows() {
            let mut total = 0.0;
            for b in 0..n_blocks {
                let len = unit.block_values(r, b, &mut values);
                total += values[..len].iter().sum::<f64>();
                unit.block_cum.push(total);
            }
            unit.row_sum.push(total);
        }
        unit
    }

    /// Fills `out` with |z(r, j)| for the states j of block `b`; returns how many.
    fn block_values(&self, r: usize, b: usize, out: &mut [f64; BLOCK]) -> usize {
        let len = BLOCK.min(self.n_states - b * BLOCK);
        let mut rng = seed::rng(&[self.key, r as u64, b as u64]);
        for v in out[..len].iter_mut() {
            let z: f64 = StandardNormal.sample(&mut rng);
            *v = z.abs();
        }
        len
    }

    /// The state j with Σ_{i<j} |z_i| ≤ v < Σ_{i≤j} |z_i| in row r, for v in [0, row sum).
    /// The block's values are drawn one by one and the scan stops at the state: on average
    /// half a block is regenerated.
    fn locate(&self, r: usize, v: f64) -> usize {
        let cum = &self.block_cum[r * self.n_blocks..(r + 1) * self.n_blocks];
        let b = cum.partition_point(|&c| c <= v).min(self.n_blocks - 1);
        let mut rest = v - if b == 0 { 0.0 } else { cum[b - 1] };
        let len = BLOCK.min(self.n_states - b * BLOCK);
        let mut rng = seed::rng(&[self.key, r as u64, b as u64]);
        let mut last_with_mass = 0;
        for j in 0..len {
            let z: f64 = StandardNormal.sample(&mut rng);
            let x = z.abs();
            if rest < x {
                return b * BLOCK + j;
            }
            rest -= x;
            if x > 0.0 {
                last_with_mass = j;
            }
        }
        // Rounding put v at the very end of the block: the last state with noise mass.
        b * BLOCK + last_with_mass
    }
}

/// The noise of one δ-environment: δ = σ·z for the unit draw z of (MDP, seed).
#[derive(Debug, Clone)]
pub struct DeltaEnv {
    pub sigma: f64,
    unit: Arc<UnitNoise>,
}

/// Why a δ-environment cannot be made.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum NoiseError {
    #[error("sigma must be a finite number >= 0, got {0}")]
    BadSigma(f64),
}

impl DeltaEnv {
    /// Draws the δ-environment of `mdp` for `(sigma, seed)`. Cost: one normal variate per
    /// (row, state).
    pub fn new(mdp: &Mdp, sigma: f64, seed: u64) -> Result<DeltaEnv, NoiseError> {
        DeltaEnv::scaled(Arc::new(UnitNoise::new(mdp, seed)), sigma)
    }

    /// The δ-environment σ·z of an existing unit draw (no new variates).
    pub fn scaled(unit: Arc<UnitNoise>, sigma: f64) -> Result<DeltaEnv, NoiseError> {
        if !(sigma.is_finite() && sigma >= 0.0) {
            return Err(NoiseError::BadSigma(sigma));
        }
        Ok(DeltaEnv { sigma, unit })
    }

    pub fn seed(&self) -> u64 {
        self.unit.seed
    }

    /// Σ_j |δ(r, j)|.
    pub fn row_noise(&self, r: usize) -> f64 {
        self.sigma * self.unit.row_sum[r]
    }

    /// All |δ(r, j)| of a row, j = 0 .. n (for brute-force checks and dynamic programming).
    pub fn abs_delta_row(&self, r: usize, out: &mut Vec<f64>) {
        out.clear();
        let mut values = [0.0; BLOCK];
        for b in 0..self.unit.n_blocks {
            let len = self.unit.block_values(r, b, &mut values);
            out.extend(values[..len].iter().map(|z| self.sigma * z));
        }
    }

    /// The whole distribution T_δ(.|r) as a dense vector (brute force, for tests).
    pub fn dense_row(&self, mdp: &Mdp, r: usize) -> Vec<f64> {
        let mut row = Vec::new();
        self.abs_delta_row(r, &mut row);
        let n = self.unit.n_states as f64;
        for e in mdp.entries(r) {
            row[mdp.next[e] as usize] += n * mdp.prob[e];
        }
        let z = n + self.row_noise(r);
        row.iter_mut().for_each(|x| *x /= z);
        row
    }

    /// Samples the next state of row `r` from T_δ exactly: u uniform on [0, n + σΣ|z|);
    /// below n a standard successor by p, above it the state whose |z| interval holds
    /// (u - n)/σ.
    #[inline]
    pub fn sample(&self, mdp: &Mdp, r: usize, rng: &mut seed::Rng) -> usize {
        let n = self.unit.n_states as f64;
        let u = rng.random::<f64>() * (n + self.row_noise(r));
        if u < n {
            return sample_standard(mdp, r, u / n);
        }
        self.unit
            .locate(r, ((u - n) / self.sigma).min(self.unit.row_sum[r]))
    }
}

/// Picks a standard successor of row `r` for a uniform `x` in [0, 1).
pub fn sample_standard(mdp: &Mdp, r: usize, mut x: f64) -> usize {
    let entries = mdp.entries(r);
    let last = entries.end - 1;
    for e in entries {
        if x < mdp.prob[e] || e == last {
            return mdp.next[e] as usize;
        }
        x -= mdp.prob[e];
    }
    unreachable!("a live row has at least one successor")
}

/// A training or test world: an MDP and, if noisy, its δ draw.
#[derive(Debug, Clone, Copy)]
pub struct World<'a> {
    pub mdp: &'a Mdp,
    pub noise: Option<&'a DeltaEnv>,
}

impl World<'_> {
    /// One step from row `r`: the next state and its reward r(s, s').
    #[inline]
    pub fn step(&self, s: usize, r: usize, rng: &mut seed::Rng) -> (usize, f64) {
        let next = match self.noise {
            None => sample_standard(self.mdp, r, rng.random::<f64>()),
            Some(env) => env.sample(self.mdp, r, rng),
        };
        (next, self.mdp.reward_of(s, next))
    }
}

/// The exact expected share of a row's probability that the noise puts outside the row's k
/// standard successors, for n states and noise level σ:
/// E[A / (n + A + B)] with A the sum of n-k and B of k half-normal |δ|. Computed from
/// 1/c = ∫₀^∞ e^{-ct} dt, which factorises over the independent |δ|:
/// E = (n-k) ∫₀^∞ e^{-nt} M'(t) M(t)^{n-1} dt, with M(t) = E[e^{-t|δ|}] and
/// M'(t) = E[|δ| e^{-t|δ|}] in closed form through erfc.
pub fn expected_off_support_share(n: usize, k: usize, sigma: f64) -> f64 {
    if sigma == 0.0 {
        return 0.0;
    }
    let sqrt2 = std::f64::consts::SQRT_2;
    // For |δ| half-normal with scale σ: M(t) = exp(σ²t²/2)·erfc(σt/√2).
    let m = |t: f64| {
        let a = sigma * t / sqrt2;
        (a * a).exp() * libm::erfc(a)
    };
    let dm = |t: f64| sigma * (2.0 / std::f64::consts::PI).sqrt() - sigma * sigma * t * m(t);
    // The integrand decays like e^{-n t}; integrate in u = n t on [0, 60] (Simpson).
    let nf = n as f64;
    let steps = 20_000;
    let h = 60.0 / steps as f64;
    let f = |u: f64| {
        let t = u / nf;
        (-u).exp() * dm(t) * m(t).powi(n as i32 - 1) / nf
    };
    let mut sum = f(0.0) + f(60.0);
    for i in 1..steps {
        sum += f(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    (n - k) as f64 * sum * h / 3.0
}
