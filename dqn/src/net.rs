//! The SPEC 7 Q-network, written for its four layers: conv 3×3×16, conv 3×3×32 (stride 1,
//! zero padding 1, so the grid keeps its size), dense 256, dense 4 (one Q value per PacMan
//! action), ReLU between layers; its backward pass by hand and Adam in place.
//!
//! Why by hand: the products are a few million multiply-adds each, so a tensor framework's
//! cost per operation (an autograd graph, fresh tensors) was most of the time (candle 0.11
//! reached a few per cent of this machine's f32 GEMM rate; see `bench`). Here every buffer
//! is allocated once, in [`Native::new`], and a gradient step allocates nothing.
//!
//! Layout, channels last: an activation is (rows, channels) row-major, a row being one cell
//! (b, row, col) of one of the minibatch's grids. A 3×3 convolution is the product of its
//! im2col patches with its weights (fan_in = 9 · channels, fan_out = filters): patch
//! (cell, tap · channels + channel) = the channel of the tap-th neighbour in reading order
//! (zero outside the grid). A seed's parameters are one vector, the four layers in order,
//! each w (fan_in × fan_out, row-major) then b (fan_out).
//!
//! Seeds: each seed's numbers only ever meet its own parameters, and each seed is computed
//! start to end by one thread with single-threaded products, so a seed's result does not
//! depend on how many seeds are batched with it nor on the thread count. The seeds of a
//! batch run in parallel on rayon's pool.

use indoor_core::agents::DqnParams;
use rand::RngExt;
use rayon::prelude::*;
use serde::Serialize;

use crate::allocated;
use crate::obs::{CHANNELS, Grid};

pub const ACTIONS: usize = 4;
const CONV1: usize = 16;
const CONV2: usize = 32;
const HIDDEN: usize = 256;
/// Neighbours of a cell in a 3×3 convolution.
const TAPS: usize = 9;

/// (fan_in, fan_out) of the four layers on `grid`.
pub fn shapes(grid: Grid) -> [(usize, usize); 4] {
    [
        (TAPS * CHANNELS, CONV1),
        (TAPS * CONV1, CONV2),
        (grid.height * grid.width * CONV2, HIDDEN),
        (HIDDEN, ACTIONS),
    ]
}

/// Parameters of one seed's network.
pub fn parameter_count(grid: Grid) -> usize {
    shapes(grid).iter().map(|(i, o)| i * o + o).sum()
}

/// Floating-point operations of one agent step of one seed that takes a gradient step
/// (`train_period` = 1), counted from the shapes, a multiply-add being 2:
///
/// - forward of one observation: Σ over layers of 2 · rows · fan_in · fan_out, rows being
///   the grid's cells for the convolutions and 1 for the dense layers;
/// - backward of one observation: the four weight gradients (one product each, of the
///   forward's size) and the input gradients of layers 2 to 4 (the observation needs none):
///   2 · forward − forward of layer 1;
/// - an agent step: the acting forward of one observation, and for each of the minibatch's
///   observations the online forward, the target network's forward and the backward.
///
/// Bias adds, ReLU, im2col, the loss and Adam are linear in the activations and parameters
/// and not counted. On the 7×7 grids at minibatch 32: 167.6 MFLOP.
pub fn flops_per_agent_step(grid: Grid, batch: usize) -> f64 {
    let cells = grid.height * grid.width;
    let layer = |l: usize| {
        let (fan_in, fan_out) = shapes(grid)[l];
        let rows = if l < 2 { cells } else { 1 };
        2.0 * (rows * fan_in * fan_out) as f64
    };
    let forward: f64 = (0..4).map(layer).sum();
    let backward = 2.0 * forward - layer(0);
    forward + batch as f64 * (forward + forward + backward)
}

/// S seeds' minibatches, seed-major: seed k's part of each field is its k-th chunk.
#[derive(Debug, Clone, Default)]
pub struct Minibatch {
    /// Observations o(s), B per seed.
    pub x: Vec<f32>,
    /// Observations o(s').
    pub x_next: Vec<f32>,
    /// The actions taken (0..4).
    pub actions: Vec<u8>,
    pub rewards: Vec<f32>,
    /// γ, or 0 where s' is terminal.
    pub discount: Vec<f32>,
    /// 1 for the actions legal in s', 0 for the others.
    pub legal_next: Vec<[f32; ACTIONS]>,
}

impl Minibatch {
    pub fn clear(&mut self) {
        self.x.clear();
        self.x_next.clear();
        self.actions.clear();
        self.rewards.clear();
        self.discount.clear();
        self.legal_next.clear();
    }
}

/// A Q-network for S seeds: the native one ([`Native`]), or candle's on a GPU
/// (`candle_net`, with the `cuda` feature).
pub trait QNetwork: Send {
    /// What computes it, for the bench.
    fn name(&self) -> &'static str;
    /// The online network's Q values (S × rows × 4) of `x`, `rows` observations per seed.
    fn q_values(&mut self, x: &[f32], rows: usize, out: &mut [f32]) -> Result<(), crate::DqnError>;
    /// Seed k's online Q values of one observation.
    fn seed_q_values(&mut self, k: usize, x: &[f32]) -> Result<[f32; ACTIONS], crate::DqnError>;
    /// One Adam step of every seed on its minibatch (B per seed):
    /// y = r + discount · max_{a' legal} Q(o(s'), a'; θ⁻), loss = mean_B (y − Q(o(s), a; θ))².
    fn learn(&mut self, batch: &Minibatch) -> Result<(), crate::DqnError>;
    /// θ⁻ ← θ for every seed.
    fn sync_target(&mut self) -> Result<(), crate::DqnError>;
    /// Bytes of one seed's network in this process's memory (every seed's are the same);
    /// None where the network lives on a device (candle's CUDA network).
    fn seed_bytes(&self) -> Option<NetBytes> {
        None
    }
}

/// max over the legal actions of q (4 values), `legal` being 1 for legal and 0 for illegal.
/// A state with no legal action (a terminal state) gets 0: its value is never bootstrapped on.
pub fn masked_max(q: &[f32], legal: &[f32; ACTIONS]) -> f32 {
    (0..ACTIONS)
        .filter(|&a| legal[a] != 0.0)
        .map(|a| q[a])
        .reduce(f32::max)
        .unwrap_or(0.0)
}

/// Fresh parameters of one seed, drawn from `rng` alone: PyTorch's default initialisation of
/// Conv2d and Linear, U(−1/√fan_in, 1/√fan_in) for weights and biases, layer by layer,
/// weights then biases.
pub fn init_parameters(grid: Grid, rng: &mut crate::Rng) -> Vec<f32> {
    let mut theta = Vec::with_capacity(parameter_count(grid));
    for (fan_in, fan_out) in shapes(grid) {
        let bound = 1.0 / (fan_in as f32).sqrt();
        theta.extend((0..fan_in * fan_out + fan_out).map(|_| rng.random_range(-bound..bound)));
    }
    theta
}

/// Where layer l's weights and biases start in a parameter vector.
#[derive(Debug, Clone, Copy)]
struct Offsets {
    w: [usize; 4],
    b: [usize; 4],
}

impl Offsets {
    fn of(grid: Grid) -> Offsets {
        let (mut w, mut b, mut at) = ([0; 4], [0; 4], 0);
        for (l, (fan_in, fan_out)) in shapes(grid).into_iter().enumerate() {
            w[l] = at;
            b[l] = at + fan_in * fan_out;
            at = b[l] + fan_out;
        }
        Offsets { w, b }
    }
}

/// One forward pass's activations for up to `rows` observations; or, with the same shapes,
/// the backward pass's gradients with respect to them (see `SeedNet::scratch`).
#[derive(Debug, Clone)]
struct Activations {
    /// im2col patches of the observations (rows · cells × 9 · CHANNELS).
    p1: Vec<f32>,
    /// ReLU of layer 1 (rows · cells × CONV1).
    a1: Vec<f32>,
    /// im2col patches of a1 (rows · cells × 9 · CONV1).
    p2: Vec<f32>,
    /// ReLU of layer 2 (rows · cells × CONV2, that is rows × cells · CONV2).
    a2: Vec<f32>,
    /// ReLU of layer 3 (rows × HIDDEN).
    a3: Vec<f32>,
    /// Q values (rows × ACTIONS).
    q: Vec<f32>,
}

impl Activations {
    fn new(cells: usize, rows: usize) -> Activations {
        let n = rows * cells;
        Activations {
            p1: vec![0.0; n * TAPS * CHANNELS],
            a1: vec![0.0; n * CONV1],
            p2: vec![0.0; n * TAPS * CONV1],
            a2: vec![0.0; n * CONV2],
            a3: vec![0.0; rows * HIDDEN],
            q: vec![0.0; rows * ACTIONS],
        }
    }

    fn bytes(&self) -> usize {
        [&self.p1, &self.a1, &self.p2, &self.a2, &self.a3, &self.q]
            .into_iter()
            .map(allocated)
            .sum()
    }
}

/// Bytes of one seed's network, each figure from the allocations that hold it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct NetBytes {
    /// θ.
    pub weights: usize,
    /// θ⁻.
    pub target: usize,
    /// Adam's first and second moments.
    pub adam_moments: usize,
    /// ∇_θ of the loss.
    pub gradient: usize,
    /// The forward passes' activations and im2col patches (online and target, at the
    /// minibatch size), the backward pass's gradients (held in the target's buffers) and
    /// the targets y.
    pub activations: usize,
}

impl NetBytes {
    pub fn total(&self) -> usize {
        self.weights + self.target + self.adam_moments + self.gradient + self.activations
    }
}

/// Adam's hyper-parameters: candle's and PyTorch's defaults, β = (0.9, 0.999), ε = 1e-8.
const BETA1: f32 = 0.9;
const BETA2: f32 = 0.999;
const ADAM_EPS: f32 = 1e-8;

/// One seed's network: parameters θ, target θ⁻, gradient, Adam moments, and buffers.
#[derive(Debug, Clone)]
pub struct SeedNet {
    grid: Grid,
    at: Offsets,
    theta: Vec<f32>,
    target: Vec<f32>,
    grad: Vec<f32>,
    m: Vec<f32>,
    v: Vec<f32>,
    /// Adam steps taken.
    steps: i32,
    learning_rate: f32,
    /// The online network's pass, sized for a minibatch (acting uses its first row).
    acts: Activations,
    /// The target network's pass (the two run in parallel), then, once the targets y are
    /// drawn from its Q values, the backward pass's gradients with respect to each
    /// activation: a buffer of the same shape that is free by then.
    scratch: Activations,
    /// Targets y of the minibatch.
    y: Vec<f32>,
}

/// Whether a product of these dimensions goes to the `gemm` crate rather than to
/// matrixmultiply: where it measured faster on this network's product shapes (2.4 to 5 times
/// for the convolutions' forward products and the products with 4 or 32 rows; `gemm` packs
/// less; docs/performance.md) and sums in the same order, so the two give the same bits. That is inner
/// dimensions up to 256 (one block of the sum in both) with a short side (m ≤ 64 or
/// n ≤ 32); not one-row products (`gemm` takes another path for them, with another order),
/// nor the dense layer's 1568-long sums or the backward products of 1568 × 144 and
/// 1568 × 256 outputs, where matrixmultiply was faster.
fn gemm_crate_takes(m: usize, k: usize, n: usize) -> bool {
    m > 1 && k <= 256 && (m <= 64 || n <= 32)
}

/// c (m × n) = a (m × k) · b (k × n) + beta · c, all row-major; `a_t` (`b_t`): the slice
/// holds aᵀ (bᵀ), that is a is read transposed. Single-threaded (each seed is one thread's).
///
/// The crate's one `unsafe`: both GEMM crates' APIs take raw pointers and strides. The
/// function is safe: it checks the slices' lengths against the dimensions first.
#[allow(clippy::too_many_arguments, unsafe_code)]
pub(crate) fn gemm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    a_t: bool,
    b: &[f32],
    b_t: bool,
    beta: f32,
    c: &mut [f32],
) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n);
    let (rsa, csa) = if a_t {
        (1, m as isize)
    } else {
        (k as isize, 1)
    };
    let (rsb, csb) = if b_t {
        (1, k as isize)
    } else {
        (n as isize, 1)
    };
    if gemm_crate_takes(m, k, n) {
        // `gemm::gemm` for f32 without the crate's other element types (each a crate of
        // its own to build): it gives the column-major microkernel a row-major destination
        // (c's column stride 1 < its row stride n) transposed, c = a·b as cᵀ = bᵀ·aᵀ, and
        // calls f32's kernel with these arguments, the same bits. `gemm-f32`'s dst := alpha
        // · dst + beta · lhs · rhs, strides given column first; with read_dst false it never
        // reads c.
        let (m, n, lhs, (lhs_cs, lhs_rs), rhs, (rhs_cs, rhs_rs), (dst_cs, dst_rs)) = if 1 < n {
            (n, m, b, (rsb, csb), a, (rsa, csa), (n as isize, 1))
        } else {
            (m, n, a, (csa, rsa), b, (csb, rsb), (1, n as isize))
        };
        // SAFETY: as below: the assert keeps every index inside the slices, for these
        // dimensions and strides; c does not alias a or b (&mut).
        unsafe {
            gemm_f32::gemm::f32::get_gemm_fn()(
                m,
                n,
                k,
                c.as_mut_ptr(),
                dst_cs,
                dst_rs,
                beta != 0.0,
                lhs.as_ptr(),
                lhs_cs,
                lhs_rs,
                rhs.as_ptr(),
                rhs_cs,
                rhs_rs,
                beta,
                1.0,
                false,
                false,
                false,
                gemm_common::Parallelism::None,
            );
        }
        return;
    }
    // SAFETY: the assert above keeps every index matrixmultiply reads or writes, for these
    // dimensions and strides, inside the slices; c does not alias a or b (&mut).
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            rsa,
            csa,
            b.as_ptr(),
            rsb,
            csb,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

/// Every row of c (rows × bias.len()) set to the bias.
fn fill_rows(c: &mut [f32], bias: &[f32]) {
    for row in c.chunks_exact_mut(bias.len()) {
        row.copy_from_slice(bias);
    }
}

fn relu(x: &mut [f32]) {
    for v in x {
        *v = v.max(0.0);
    }
}

/// d ← d where the ReLU's output a is positive, else 0 (the ReLU's derivative, 0 at 0).
fn relu_backward(d: &mut [f32], a: &[f32]) {
    for (d, &a) in d.iter_mut().zip(a) {
        if a <= 0.0 {
            *d = 0.0;
        }
    }
}

/// g (n) ← the column sums of d (rows × n).
fn column_sums(d: &[f32], g: &mut [f32]) {
    g.fill(0.0);
    for row in d.chunks_exact(g.len()) {
        for (g, &v) in g.iter_mut().zip(row) {
            *g += v;
        }
    }
}

/// The cell that `tap` (0..9, reading order) of `cell`'s 3×3 patch reads; None outside the grid.
fn neighbour(grid: Grid, cell: usize, tap: usize) -> Option<usize> {
    let (r, c) = ((cell / grid.width) as isize, (cell % grid.width) as isize);
    let (rr, cc) = (r + (tap / 3) as isize - 1, c + (tap % 3) as isize - 1);
    let inside = (0..grid.height as isize).contains(&rr) && (0..grid.width as isize).contains(&cc);
    inside.then(|| rr as usize * grid.width + cc as usize)
}

/// im2col: patches (n · cells × 9 · ch) of src (n · cells × ch).
fn im2col(grid: Grid, ch: usize, src: &[f32], dst: &mut [f32]) {
    let cells = grid.height * grid.width;
    for (src, dst) in src
        .chunks_exact(cells * ch)
        .zip(dst.chunks_exact_mut(cells * TAPS * ch))
    {
        for cell in 0..cells {
            let patch = &mut dst[cell * TAPS * ch..(cell + 1) * TAPS * ch];
            for tap in 0..TAPS {
                let out = &mut patch[tap * ch..(tap + 1) * ch];
                match neighbour(grid, cell, tap) {
                    Some(nb) => out.copy_from_slice(&src[nb * ch..(nb + 1) * ch]),
                    None => out.fill(0.0),
                }
            }
        }
    }
}

/// col2im, im2col's adjoint: dst (n · cells × ch) = Σ over the patches that read a cell of
/// their gradient (src, n · cells × 9 · ch).
fn col2im(grid: Grid, ch: usize, src: &[f32], dst: &mut [f32]) {
    let cells = grid.height * grid.width;
    dst.fill(0.0);
    for (src, dst) in src
        .chunks_exact(cells * TAPS * ch)
        .zip(dst.chunks_exact_mut(cells * ch))
    {
        for cell in 0..cells {
            let patch = &src[cell * TAPS * ch..(cell + 1) * TAPS * ch];
            for tap in 0..TAPS {
                if let Some(nb) = neighbour(grid, cell, tap) {
                    let out = &mut dst[nb * ch..(nb + 1) * ch];
                    for (o, &v) in out.iter_mut().zip(&patch[tap * ch..(tap + 1) * ch]) {
                        *o += v;
                    }
                }
            }
        }
    }
}

/// The forward pass of `rows` observations x through parameters θ into `acts`.
fn forward(grid: Grid, at: Offsets, theta: &[f32], x: &[f32], rows: usize, acts: &mut Activations) {
    let cells = grid.height * grid.width;
    let n = rows * cells;
    let [s1, s2, s3, s4] = shapes(grid);
    let w = |l: usize, (i, o): (usize, usize)| &theta[at.w[l]..at.w[l] + i * o];
    let b = |l: usize, (_, o): (usize, usize)| &theta[at.b[l]..at.b[l] + o];
    let (p1, a1) = (&mut acts.p1[..n * s1.0], &mut acts.a1[..n * s1.1]);
    im2col(grid, CHANNELS, &x[..rows * grid.len()], p1);
    fill_rows(a1, b(0, s1));
    gemm(n, s1.0, s1.1, p1, false, w(0, s1), false, 1.0, a1);
    relu(a1);
    let (p2, a2) = (&mut acts.p2[..n * s2.0], &mut acts.a2[..n * s2.1]);
    im2col(grid, CONV1, a1, p2);
    fill_rows(a2, b(1, s2));
    gemm(n, s2.0, s2.1, p2, false, w(1, s2), false, 1.0, a2);
    relu(a2);
    let a3 = &mut acts.a3[..rows * s3.1];
    fill_rows(a3, b(2, s3));
    gemm(rows, s3.0, s3.1, a2, false, w(2, s3), false, 1.0, a3);
    relu(a3);
    let q = &mut acts.q[..rows * s4.1];
    fill_rows(q, b(3, s4));
    gemm(rows, s4.0, s4.1, a3, false, w(3, s4), false, 1.0, q);
}

impl SeedNet {
    fn new(grid: Grid, batch: usize, learning_rate: f64, rng: &mut crate::Rng) -> SeedNet {
        let theta = init_parameters(grid, rng);
        let cells = grid.height * grid.width;
        let zeros = vec![0.0; theta.len()];
        SeedNet {
            grid,
            at: Offsets::of(grid),
            target: theta.clone(),
            theta,
            grad: zeros.clone(),
            m: zeros.clone(),
            v: zeros,
            steps: 0,
            learning_rate: learning_rate as f32,
            acts: Activations::new(cells, batch),
            scratch: Activations::new(cells, batch),
            y: vec![0.0; batch],
        }
    }

    /// Bytes of this seed's network.
    pub fn bytes(&self) -> NetBytes {
        NetBytes {
            weights: allocated(&self.theta),
            target: allocated(&self.target),
            adam_moments: allocated(&self.m) + allocated(&self.v),
            gradient: allocated(&self.grad),
            activations: self.acts.bytes() + self.scratch.bytes() + allocated(&self.y),
        }
    }

    pub fn parameters(&self) -> &[f32] {
        &self.theta
    }

    pub fn parameters_mut(&mut self) -> &mut [f32] {
        &mut self.theta
    }

    /// Q values (rows × 4) of `rows` observations under θ.
    pub fn q_values(&mut self, x: &[f32], rows: usize) -> &[f32] {
        forward(self.grid, self.at, &self.theta, x, rows, &mut self.acts);
        &self.acts.q[..rows * ACTIONS]
    }

    /// The minibatch's targets y under θ⁻ (into `y`) and the online forward pass
    /// (into `acts`), the two passes in parallel; returns the loss mean_B (y − Q(o(s), a; θ))².
    fn loss(&mut self, b: &SeedBatch) -> f32 {
        let rows = b.rewards.len();
        let (grid, at) = (self.grid, self.at);
        let (target, target_acts) = (&self.target, &mut self.scratch);
        let (theta, acts) = (&self.theta, &mut self.acts);
        rayon::join(
            || forward(grid, at, target, b.x_next, rows, target_acts),
            || forward(grid, at, theta, b.x, rows, acts),
        );
        for (i, y) in self.y[..rows].iter_mut().enumerate() {
            let q = &self.scratch.q[i * ACTIONS..(i + 1) * ACTIONS];
            *y = b.rewards[i] + b.discount[i] * masked_max(q, &b.legal_next[i]);
        }
        let mut loss = 0.0;
        for i in 0..rows {
            let e = self.acts.q[i * ACTIONS + b.actions[i] as usize] - self.y[i];
            loss += e * e;
        }
        loss / rows as f32
    }

    /// The loss of the minibatch and its gradient with respect to θ (into `grad`).
    pub fn loss_and_gradient(&mut self, b: &SeedBatch) -> (f32, &[f32]) {
        let loss = self.loss(b);
        self.backward(b);
        (loss, &self.grad)
    }

    /// ∇_θ of the loss into `grad`, from the activations `loss` left in `acts` and its
    /// targets in `y`; the gradients with respect to the activations go into `scratch`.
    fn backward(&mut self, b: &SeedBatch) {
        let (grid, at) = (self.grid, self.at);
        let rows = b.rewards.len();
        let n = rows * grid.height * grid.width;
        let [s1, s2, s3, s4] = shapes(grid);
        let (acts, d, y, theta) = (&self.acts, &mut self.scratch, &self.y, &self.theta);
        let w = |l: usize, (i, o): (usize, usize)| &theta[at.w[l]..at.w[l] + i * o];
        let grad = &mut self.grad;

        // dL/dQ(o(s), a) = 2 (Q − y) / B for the taken action, 0 for the others.
        let dq = &mut d.q[..rows * ACTIONS];
        dq.fill(0.0);
        for i in 0..rows {
            let a = b.actions[i] as usize;
            dq[i * ACTIONS + a] = 2.0 * (acts.q[i * ACTIONS + a] - y[i]) / rows as f32;
        }
        let (a1, a2, a3) = (
            &acts.a1[..n * s1.1],
            &acts.a2[..n * s2.1],
            &acts.a3[..rows * s3.1],
        );
        let (p1, p2) = (&acts.p1[..n * s1.0], &acts.p2[..n * s2.0]);

        // Layer 4: dW4 = a3ᵀ dq, db4 = Σ dq, da3 = dq W4ᵀ.
        let (gw, gb) = grad[at.w[3]..at.b[3] + s4.1].split_at_mut(s4.0 * s4.1);
        gemm(s4.0, rows, s4.1, a3, true, dq, false, 0.0, gw);
        column_sums(dq, gb);
        let d3 = &mut d.a3[..rows * s3.1];
        gemm(rows, s4.1, s4.0, dq, false, w(3, s4), true, 0.0, d3);
        relu_backward(d3, a3);

        // Layer 3: dW3 = a2ᵀ d3, db3 = Σ d3, da2 = d3 W3ᵀ.
        let (gw, gb) = grad[at.w[2]..at.b[2] + s3.1].split_at_mut(s3.0 * s3.1);
        gemm(s3.0, rows, s3.1, a2, true, d3, false, 0.0, gw);
        column_sums(d3, gb);
        let d2 = &mut d.a2[..n * s2.1];
        gemm(rows, s3.1, s3.0, d3, false, w(2, s3), true, 0.0, d2);
        relu_backward(d2, a2);

        // Layer 2 (per cell): dW2 = p2ᵀ d2, db2 = Σ d2, dp2 = d2 W2ᵀ, da1 = col2im(dp2).
        let (gw, gb) = grad[at.w[1]..at.b[1] + s2.1].split_at_mut(s2.0 * s2.1);
        gemm(s2.0, n, s2.1, p2, true, d2, false, 0.0, gw);
        column_sums(d2, gb);
        let dp2 = &mut d.p2[..n * s2.0];
        gemm(n, s2.1, s2.0, d2, false, w(1, s2), true, 0.0, dp2);
        let d1 = &mut d.a1[..n * s1.1];
        col2im(grid, CONV1, dp2, d1);
        relu_backward(d1, a1);

        // Layer 1: dW1 = p1ᵀ d1, db1 = Σ d1.
        let (gw, gb) = grad[at.w[0]..at.b[0] + s1.1].split_at_mut(s1.0 * s1.1);
        gemm(s1.0, n, s1.1, p1, true, d1, false, 0.0, gw);
        column_sums(d1, gb);
    }

    /// One Adam step on `grad`, in place (candle's AdamW without weight decay, in the same
    /// order of operations), in chunks on rayon's pool: each element's update is its own,
    /// so the chunking changes no bit.
    fn adam(&mut self) {
        const CHUNK: usize = 1 << 15;
        self.steps += 1;
        let scale_m = 1.0 / (1.0 - (BETA1 as f64).powi(self.steps)) as f32;
        let scale_v = 1.0 / (1.0 - (BETA2 as f64).powi(self.steps)) as f32;
        let lr = self.learning_rate;
        self.theta
            .par_chunks_mut(CHUNK)
            .zip(self.grad.par_chunks(CHUNK))
            .zip(self.m.par_chunks_mut(CHUNK))
            .zip(self.v.par_chunks_mut(CHUNK))
            .for_each(|(((theta, grad), m), v)| {
                for (((theta, &g), m), v) in theta.iter_mut().zip(grad).zip(m).zip(v) {
                    *m = *m * BETA1 + g * (1.0 - BETA1);
                    *v = *v * BETA2 + g * g * (1.0 - BETA2);
                    let (m_hat, v_hat) = (*m * scale_m, *v * scale_v);
                    *theta -= m_hat / (v_hat.sqrt() + ADAM_EPS) * lr;
                }
            });
    }

    fn learn(&mut self, b: &SeedBatch) {
        self.loss(b);
        self.backward(b);
        self.adam();
    }
}

/// One seed's part of a [`Minibatch`].
#[derive(Debug, Clone, Copy)]
pub struct SeedBatch<'a> {
    pub x: &'a [f32],
    pub x_next: &'a [f32],
    pub actions: &'a [u8],
    pub rewards: &'a [f32],
    pub discount: &'a [f32],
    pub legal_next: &'a [[f32; ACTIONS]],
}

impl Minibatch {
    /// Seed k's part, each seed holding `rows` transitions of observations of `obs_len`.
    pub fn seed(&self, k: usize, rows: usize, obs_len: usize) -> SeedBatch<'_> {
        let (r, o) = (
            k * rows..(k + 1) * rows,
            k * rows * obs_len..(k + 1) * rows * obs_len,
        );
        SeedBatch {
            x: &self.x[o.clone()],
            x_next: &self.x_next[o],
            actions: &self.actions[r.clone()],
            rewards: &self.rewards[r.clone()],
            discount: &self.discount[r.clone()],
            legal_next: &self.legal_next[r],
        }
    }
}

/// The native network of S seeds (see the module's docs).
#[derive(Debug, Clone)]
pub struct Native {
    grid: Grid,
    batch: usize,
    pub seeds: Vec<SeedNet>,
}

impl Native {
    /// Seed k's θ (= θ⁻) drawn from `init_rngs[k]` alone; buffers for minibatches of
    /// `params.batch_size`.
    pub fn new(grid: Grid, params: &DqnParams, init_rngs: &mut [crate::Rng]) -> Native {
        Native {
            grid,
            batch: params.batch_size,
            seeds: init_rngs
                .iter_mut()
                .map(|rng| SeedNet::new(grid, params.batch_size, params.learning_rate, rng))
                .collect(),
        }
    }
}

impl QNetwork for Native {
    fn name(&self) -> &'static str {
        "native (im2col + matrixmultiply and gemm, CPU)"
    }

    fn q_values(&mut self, x: &[f32], rows: usize, out: &mut [f32]) -> Result<(), crate::DqnError> {
        let len = rows * self.grid.len();
        self.seeds
            .par_iter_mut()
            .zip(x.par_chunks(len))
            .zip(out.par_chunks_mut(rows * ACTIONS))
            .for_each(|((net, x), out)| out.copy_from_slice(net.q_values(x, rows)));
        Ok(())
    }

    fn seed_q_values(&mut self, k: usize, x: &[f32]) -> Result<[f32; ACTIONS], crate::DqnError> {
        let q = self.seeds[k].q_values(x, 1);
        Ok([q[0], q[1], q[2], q[3]])
    }

    fn learn(&mut self, batch: &Minibatch) -> Result<(), crate::DqnError> {
        let (rows, len) = (self.batch, self.grid.len());
        self.seeds
            .par_iter_mut()
            .enumerate()
            .for_each(|(k, net)| net.learn(&batch.seed(k, rows, len)));
        Ok(())
    }

    fn sync_target(&mut self) -> Result<(), crate::DqnError> {
        for net in &mut self.seeds {
            net.target.copy_from_slice(&net.theta);
        }
        Ok(())
    }

    fn seed_bytes(&self) -> Option<NetBytes> {
        self.seeds.first().map(SeedNet::bytes)
    }
}
