//! Dynamic programming on the explicit model (SPEC 6): the optimal discounted Q/V that the
//! agents approximate, and the optimal expected undiscounted return within the episode step
//! cap (R*, for regret). Works on a noise-free MDP and on a δ-environment.
//!
//! For a δ-environment δ = σ·x of a unit draw x, the expectation over T_δ of a row splits
//! into the standard part and the noise part:
//! E[f(s')] = (n Σ_e p_e f(next_e) + σ Σ_j x_j f(j)) / (n + σ Σ_j x_j).
//! The noise part is a dense row; we regenerate the x once into a dense f32 matrix
//! (|rows| × |S|, 11 MB for PacMan v2, 18 MB for Pong p1) and take its products with V in
//! f32. Reading that matrix is most of a sweep's time (it streams from memory every sweep),
//! so the δ-environments of one draw at several σ (a sweep's targets at σ 0.1, 0.5 and 1)
//! are solved together: one pass over the matrix per sweep serves all of them, and each
//! comes out exactly as it does alone.

use crate::mdp::Mdp;
use crate::noise::DeltaEnv;

/// The version of the values this module computes. A store keeps the R* of its sweep
/// (`meta.optimal_returns`) with this number and a report uses them only under the same
/// one: raise it with any change that moves an R* value, even in its last digit.
pub const SOLVER_VERSION: u32 = 1;

/// Optimal values: `q` per row, `v` per state (0 on terminal states).
#[derive(Debug, Clone)]
pub struct Solution {
    pub q: Vec<f64>,
    pub v: Vec<f64>,
    /// Sweeps until convergence (or the horizon).
    pub iterations: usize,
}

/// The expectation operator of one world (one σ of the backup's draw, or no noise): per row
/// the expected reward and the weights of the standard and the noise part.
struct Scale {
    expected_reward: Vec<f64>,
    /// n / (n + σΣx) and σ / (n + σΣx) per row (empty without noise).
    standard_weight: Vec<f64>,
    noise_weight: Vec<f64>,
}

/// The expectation operators of the worlds solved together, prepared once: a noise-free MDP,
/// or the δ-environments of one unit draw, its values x in one dense f32 matrix.
struct Backup<'a> {
    mdp: &'a Mdp,
    scales: Vec<Scale>,
    /// x(r, j) row by row, f32 (empty without noise).
    unit: Vec<f32>,
}

impl<'a> Backup<'a> {
    /// `envs`: none (the noise-free MDP), or δ-environments of `mdp` sharing one unit draw.
    fn new(mdp: &'a Mdp, envs: &[&DeltaEnv]) -> Backup<'a> {
        let n = mdp.n_states();
        let rows = mdp.n_rows();
        let standard_reward = |r: usize| {
            mdp.entries(r)
                .map(|e| mdp.prob[e] * mdp.reward[e])
                .sum::<f64>()
        };
        let Some(first) = envs.first() else {
            return Backup {
                mdp,
                scales: vec![Scale {
                    expected_reward: (0..rows).map(standard_reward).collect(),
                    standard_weight: Vec::new(),
                    noise_weight: Vec::new(),
                }],
                unit: Vec::new(),
            };
        };
        assert!(
            envs.iter().all(|e| e.shares_draw(first)),
            "dp: worlds solved together must share one unit draw"
        );
        let mut unit = Vec::with_capacity(rows * n);
        let mut scales: Vec<Scale> = envs
            .iter()
            .map(|_| Scale {
                expected_reward: Vec::with_capacity(rows),
                standard_weight: Vec::with_capacity(rows),
                noise_weight: Vec::with_capacity(rows),
            })
            .collect();
        let mut row = Vec::new();
        for r in 0..rows {
            first.unit_row(r, &mut row);
            let s = mdp.row_state(r);
            let unit_reward: f64 = row
                .iter()
                .enumerate()
                .map(|(j, &x)| x * mdp.reward_of(s, j))
                .sum();
            let standard = n as f64 * standard_reward(r);
            for (scale, env) in scales.iter_mut().zip(envs) {
                let z = n as f64 + env.row_noise(r);
                scale
                    .expected_reward
                    .push((standard + env.sigma().get() * unit_reward) / z);
                scale.standard_weight.push(n as f64 / z);
                scale.noise_weight.push(env.sigma().get() / z);
            }
            unit.extend(row.iter().map(|&x| x as f32));
        }
        Backup { mdp, scales, unit }
    }

    /// The smallest change worth iterating for: the f32 noise products cannot resolve less.
    fn floor(&self, tol: f64) -> f64 {
        if self.unit.is_empty() {
            tol
        } else {
            tol.max(1e-5)
        }
    }

    /// One Bellman sweep of the worlds `active` (indices into the scales): q from v, then
    /// the new v; `change[i]` is the largest change of world `active[i]`'s v. Compiled for
    /// the CPU's widest SIMD, chosen once a sweep (see [`dots`] and [`Sweep`]).
    fn sweep(&self, gamma: f64, active: &[usize], worlds: &mut [World], change: &mut [f64]) {
        pulp::Arch::new().dispatch(Sweep {
            backup: self,
            gamma,
            active,
            worlds,
            change,
        });
    }

    #[inline(always)]
    fn sweep_rows(&self, gamma: f64, active: &[usize], worlds: &mut [World], change: &mut [f64]) {
        let n = self.mdp.n_states();
        let v32: Vec<Vec<f32>> = if self.unit.is_empty() {
            Vec::new()
        } else {
            active
                .iter()
                .map(|&w| worlds[w].v.iter().map(|&x| x as f32).collect())
                .collect()
        };
        let mut noisy = vec![0.0; active.len()];
        let mut best = vec![0.0; active.len()];
        change.iter_mut().for_each(|c| *c = 0.0);
        for s in 0..n {
            let rows = self.mdp.rows(s);
            if rows.is_empty() {
                for &w in active {
                    worlds[w].v_new[s] = 0.0;
                }
                continue;
            }
            best.iter_mut().for_each(|b| *b = f64::NEG_INFINITY);
            for r in rows {
                if !self.unit.is_empty() {
                    dots(&self.unit[r * n..(r + 1) * n], &v32, &mut noisy);
                }
                for (i, &w) in active.iter().enumerate() {
                    let (scale, world) = (&self.scales[w], &mut worlds[w]);
                    let standard: f64 = self
                        .mdp
                        .entries(r)
                        .map(|e| self.mdp.prob[e] * world.v[self.mdp.next[e] as usize])
                        .sum();
                    let next = if self.unit.is_empty() {
                        standard
                    } else {
                        scale.standard_weight[r] * standard + scale.noise_weight[r] * noisy[i]
                    };
                    world.q[r] = scale.expected_reward[r] + gamma * next;
                    best[i] = best[i].max(world.q[r]);
                }
            }
            for (i, &w) in active.iter().enumerate() {
                let world = &mut worlds[w];
                change[i] = change[i].max((best[i] - world.v[s]).abs());
                world.v_new[s] = best[i];
            }
        }
    }

    /// Value iteration of every world until `stop(change, iterations)` says it is done
    /// (checked after each of its sweeps); each world stops on its own, its values those of
    /// its last sweep, exactly as if it were solved alone.
    fn iterate(&self, gamma: f64, stop: impl Fn(f64, usize) -> bool) -> Vec<Solution> {
        let (states, rows) = (self.mdp.n_states(), self.mdp.n_rows());
        let mut worlds: Vec<World> = self
            .scales
            .iter()
            .map(|_| World {
                v: vec![0.0; states],
                v_new: vec![0.0; states],
                q: vec![0.0; rows],
                iterations: 0,
            })
            .collect();
        let mut active: Vec<usize> = (0..worlds.len()).collect();
        let mut change = vec![0.0; active.len()];
        while !active.is_empty() {
            change.resize(active.len(), 0.0);
            self.sweep(gamma, &active, &mut worlds, &mut change);
            let mut still = Vec::with_capacity(active.len());
            for (&w, &c) in active.iter().zip(&change) {
                let world = &mut worlds[w];
                world.iterations += 1;
                std::mem::swap(&mut world.v, &mut world.v_new);
                if !stop(c, world.iterations) {
                    still.push(w);
                }
            }
            active = still;
        }
        worlds
            .into_iter()
            .map(|w| Solution {
                q: w.q,
                v: w.v,
                iterations: w.iterations,
            })
            .collect()
    }
}

/// One world's values while it is iterated.
struct World {
    v: Vec<f64>,
    v_new: Vec<f64>,
    q: Vec<f64>,
    iterations: usize,
}

/// Optimal discounted Q and V by value iteration, to a sup-norm change below `tol`.
pub fn discounted(mdp: &Mdp, env: Option<&DeltaEnv>, gamma: f64, tol: f64) -> Solution {
    let backup = Backup::new(mdp, env.as_slice());
    let floor = backup.floor(tol);
    // Contraction bound: the remaining error is at most change·γ/(1-γ).
    let mut out = backup.iterate(gamma, |change, iterations| {
        change * gamma / (1.0 - gamma) < floor || iterations >= 100_000
    });
    out.pop().expect("one world")
}

/// Optimal expected undiscounted return from each state with at most `horizon` steps left
/// (finite-horizon DP); stops early once another step changes no value by more than 1e-10
/// (1e-5 on a δ-environment, where the f32 noise products set the precision).
pub fn undiscounted(mdp: &Mdp, env: Option<&DeltaEnv>, horizon: usize) -> Solution {
    undiscounted_together(mdp, env.as_slice(), horizon)
        .pop()
        .expect("one world")
}

/// [`undiscounted`] of several δ-environments of `mdp` that share one unit draw (σ·x at
/// several σ; `DeltaEnv::scaled` of one `UnitNoise`), or of the noise-free MDP if `envs` is
/// empty: one solution per world (one for none), each equal to its [`undiscounted`] alone,
/// with one pass over the draw's matrix per sweep for all of them.
pub fn undiscounted_together(mdp: &Mdp, envs: &[&DeltaEnv], horizon: usize) -> Vec<Solution> {
    let backup = Backup::new(mdp, envs);
    let floor = backup.floor(1e-10);
    if horizon == 0 {
        return (0..backup.scales.len())
            .map(|_| Solution {
                q: vec![0.0; mdp.n_rows()],
                v: vec![0.0; mdp.n_states()],
                iterations: 0,
            })
            .collect();
    }
    backup.iterate(1.0, |change, iterations| {
        change < floor || iterations >= horizon
    })
}

/// Lanes of partial sums per vector in [`dots`]: several independent chains of adds, so that
/// the products are bound by the loads rather than by the latency of one add after another.
const LANES: usize = 16;

/// [`Backup::sweep_rows`] as a `pulp` operation. Its body is inlined into the function that
/// `pulp` compiles for the CPU's SIMD level; a closure's body is not (until 0.5.1 the sweep
/// was passed as a closure, and a profile showed its products in SSE2 only).
struct Sweep<'b, 'a> {
    backup: &'b Backup<'a>,
    gamma: f64,
    active: &'b [usize],
    worlds: &'b mut [World],
    change: &'b mut [f64],
}

impl pulp::WithSimd for Sweep<'_, '_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        self.backup
            .sweep_rows(self.gamma, self.active, self.worlds, self.change)
    }
}

/// Σ_j a_j b_j in f32 for every `b` of `bs` (into `out`, in f64), reading `a` once for all
/// of them: three at a time, each with [`LANES`] partial sums, so that every b's sum is the
/// same whichever others it is computed with. Relative error about 1e-6: plenty for values
/// that the agents' scores are compared to.
///
/// It is compiled inside [`Backup::sweep`]'s dispatch: the same operations in the same order
/// on every CPU (no fused multiply-adds: Rust never contracts), so the sums are the same
/// whichever instructions carry them.
#[inline(always)]
fn dots(a: &[f32], bs: &[Vec<f32>], out: &mut [f64]) {
    let mut start = 0;
    while start < bs.len() {
        match bs.len() - start {
            1 => out[start] = dots_k::<1>(a, [&bs[start]])[0],
            2 => {
                out[start..start + 2].copy_from_slice(&dots_k::<2>(a, [&bs[start], &bs[start + 1]]))
            }
            _ => out[start..start + 3].copy_from_slice(&dots_k::<3>(
                a,
                [&bs[start], &bs[start + 1], &bs[start + 2]],
            )),
        }
        start += 3;
    }
}

#[inline(always)]
fn dots_k<const K: usize>(a: &[f32], bs: [&[f32]; K]) -> [f64; K] {
    let mut acc = [[0.0f32; LANES]; K];
    let whole = a.len() / LANES * LANES;
    for (i, x) in a[..whole].chunks_exact(LANES).enumerate() {
        for k in 0..K {
            let y = &bs[k][i * LANES..(i + 1) * LANES];
            for l in 0..LANES {
                acc[k][l] += x[l] * y[l];
            }
        }
    }
    let mut out = [0.0; K];
    for k in 0..K {
        let tail: f32 = a[whole..]
            .iter()
            .zip(&bs[k][whole..])
            .map(|(x, y)| x * y)
            .sum();
        out[k] = acc[k].iter().map(|&x| x as f64).sum::<f64>() + tail as f64;
    }
    out
}
