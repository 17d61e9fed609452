//! The SPEC 7 Q-network for S independent seeds at once: conv 3×3×16, conv 3×3×32 (stride 1,
//! zero padding 1, so the grid keeps its size), dense 256, dense 4 (one Q value per PacMan
//! action), ReLU between layers.
//!
//! Every layer is one *batched* matrix product with a leading seed dimension: weights are
//! (S, fan_in, fan_out), activations (S, rows, fan_in). A 3×3 convolution is the product of
//! its im2col patches, channels last: patch (row, col) = the 9 neighbours' channels in
//! reading order. So seed k's numbers only ever meet seed k's weights, and the loss of the S
//! seeds is the sum of their own losses: each seed's gradient is the one it would have alone.

use candle_core::{D, DType, Device, Tensor, Var};
use rand::RngExt;

use crate::obs::{CHANNELS, Grid};

pub const ACTIONS: usize = 4;
const CONV1: usize = 16;
const CONV2: usize = 32;
const HIDDEN: usize = 256;

/// One layer's parameters for every seed: w (S, fan_in, fan_out), b (S, 1, fan_out).
#[derive(Debug, Clone)]
pub struct Layer {
    pub w: Tensor,
    pub b: Tensor,
}

/// The Q-network's parameters (online ones are `Var`s; a target network holds copies).
#[derive(Debug, Clone)]
pub struct QNet {
    pub grid: Grid,
    pub seeds: usize,
    pub layers: [Layer; 4],
}

/// (fan_in, fan_out) of the four layers on `grid`.
fn shapes(grid: Grid) -> [(usize, usize); 4] {
    [
        (9 * CHANNELS, CONV1),
        (9 * CONV1, CONV2),
        (grid.height * grid.width * CONV2, HIDDEN),
        (HIDDEN, ACTIONS),
    ]
}

impl QNet {
    /// Fresh parameters, seed k's drawn from `rngs[k]` alone: PyTorch's default
    /// initialisation of Conv2d and Linear, U(−1/√fan_in, 1/√fan_in) for weights and biases.
    pub fn init(grid: Grid, rngs: &mut [crate::Rng], device: &Device) -> candle_core::Result<QNet> {
        let seeds = rngs.len();
        let mut layers = Vec::with_capacity(4);
        for (fan_in, fan_out) in shapes(grid) {
            let bound = 1.0 / (fan_in as f32).sqrt();
            let (mut w, mut b) = (Vec::new(), Vec::new());
            for rng in rngs.iter_mut() {
                w.extend((0..fan_in * fan_out).map(|_| rng.random_range(-bound..bound)));
                b.extend((0..fan_out).map(|_| rng.random_range(-bound..bound)));
            }
            layers.push(Layer {
                w: Tensor::from_vec(w, (seeds, fan_in, fan_out), device)?,
                b: Tensor::from_vec(b, (seeds, 1, fan_out), device)?,
            });
        }
        let layers: [Layer; 4] = layers.try_into().expect("four layers");
        Ok(QNet {
            grid,
            seeds,
            layers,
        })
    }

    /// The same parameters as trainable variables, in layer order (w, b, w, b, ...).
    pub fn into_vars(self) -> candle_core::Result<(QNet, Vec<Var>)> {
        let mut vars = Vec::with_capacity(8);
        let mut layers = self.layers.clone();
        for l in layers.iter_mut() {
            let (w, b) = (Var::from_tensor(&l.w)?, Var::from_tensor(&l.b)?);
            l.w = w.as_tensor().clone();
            l.b = b.as_tensor().clone();
            vars.push(w);
            vars.push(b);
        }
        Ok((QNet { layers, ..self }, vars))
    }

    /// A detached copy (the target network): later optimiser steps do not reach it.
    pub fn snapshot(&self) -> candle_core::Result<QNet> {
        let mut layers = self.layers.clone();
        for l in layers.iter_mut() {
            l.w = l.w.detach().copy()?;
            l.b = l.b.detach().copy()?;
        }
        Ok(QNet {
            layers,
            ..self.clone()
        })
    }

    /// Seed k's network alone (views, no copy).
    pub fn seed(&self, k: usize) -> candle_core::Result<QNet> {
        let mut layers = self.layers.clone();
        for l in layers.iter_mut() {
            l.w = l.w.narrow(0, k, 1)?;
            l.b = l.b.narrow(0, k, 1)?;
        }
        Ok(QNet {
            layers,
            seeds: 1,
            ..self.clone()
        })
    }

    /// Q values (S, B, 4) of observations x (S, B, H, W, C).
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let [c1, c2, d1, d2] = &self.layers;
        let a = conv3x3(x, c1)?.relu()?;
        let a = conv3x3(&a, c2)?.relu()?;
        let (s, b, h, w, c) = a.dims5()?;
        let a = dense(&a.reshape((s, b, h * w * c))?, d1)?.relu()?;
        dense(&a, d2)
    }
}

/// x (S, N, fan_in) · w + b.
fn dense(x: &Tensor, l: &Layer) -> candle_core::Result<Tensor> {
    x.matmul(&l.w)?.broadcast_add(&l.b)
}

/// 3×3 convolution, stride 1, zero padding 1, channels last: (S, B, H, W, C) → (S, B, H, W, F).
fn conv3x3(x: &Tensor, l: &Layer) -> candle_core::Result<Tensor> {
    let (s, b, h, w, c) = x.dims5()?;
    let padded = x.pad_with_zeros(2, 1, 1)?.pad_with_zeros(3, 1, 1)?;
    let mut shifted = Vec::with_capacity(9);
    for dy in 0..3 {
        for dx in 0..3 {
            shifted.push(padded.narrow(2, dy, h)?.narrow(3, dx, w)?);
        }
    }
    let patches = Tensor::cat(&shifted, 4)?.reshape((s, b * h * w, 9 * c))?;
    let f = l.w.dim(2)?;
    dense(&patches, l)?.reshape((s, b, h, w, f))
}

/// max over the legal actions of q (…, 4), legal (…, 4) being 1 for legal and 0 for illegal.
/// A row with no legal action (a terminal state) gets 0: its value is never bootstrapped on.
pub fn masked_max(q: &Tensor, legal: &Tensor) -> candle_core::Result<Tensor> {
    let floor = Tensor::full(f32::MIN, q.shape(), q.device())?;
    let masked = legal.ne(0f32)?.where_cond(q, &floor)?;
    let any = legal.max(D::Minus1)?;
    (masked.max(D::Minus1)? * any)?.to_dtype(DType::F32)
}
