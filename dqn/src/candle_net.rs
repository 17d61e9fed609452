//! The same Q-network on candle (feature `candle`): the reference the native network is
//! tested against (`tests/candle_reference.rs`), and with the `cuda` feature the network
//! trained on a GPU where there is one (see the crate's docs for what is tested).
//!
//! Every layer is one *batched* matrix product with a leading seed dimension: weights are
//! (S, fan_in, fan_out), activations (S, rows, fan_in), with the native network's layout
//! (channels last, im2col patches in reading order), so seed k's parameter vector is the
//! concatenation of its slices of w1, b1, ..., w4, b4.

use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use indoor_core::agents::DqnParams;

use crate::DqnError;
use crate::net::{ACTIONS, Minibatch, QNetwork, init_parameters, shapes};
use crate::obs::{CHANNELS, Grid};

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

impl QNet {
    /// The network of S seeds whose parameter vectors (the native layout) are `thetas`.
    pub fn from_parameters(
        grid: Grid,
        thetas: &[Vec<f32>],
        device: &Device,
    ) -> candle_core::Result<QNet> {
        let seeds = thetas.len();
        let mut layers = Vec::with_capacity(4);
        let mut at = 0;
        for (fan_in, fan_out) in shapes(grid) {
            let (mut w, mut b) = (Vec::new(), Vec::new());
            for theta in thetas {
                w.extend_from_slice(&theta[at..at + fan_in * fan_out]);
                b.extend_from_slice(&theta[at + fan_in * fan_out..at + fan_in * fan_out + fan_out]);
            }
            at += fan_in * fan_out + fan_out;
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

/// The network of S seeds on a candle device, trained with candle's autograd and AdamW.
pub struct CandleNet {
    pub device: Device,
    pub online: QNet,
    pub target: QNet,
    vars: Vec<Var>,
    adam: AdamW,
    batch: usize,
}

impl CandleNet {
    /// The network on `device`, seed k's θ (= θ⁻) drawn from `init_rngs[k]` as the native
    /// network draws it.
    pub fn new(
        grid: Grid,
        params: &DqnParams,
        init_rngs: &mut [crate::Rng],
        device: Device,
    ) -> Result<CandleNet, DqnError> {
        let thetas: Vec<Vec<f32>> = init_rngs
            .iter_mut()
            .map(|rng| init_parameters(grid, rng))
            .collect();
        let (online, vars) = QNet::from_parameters(grid, &thetas, &device)?.into_vars()?;
        let target = online.snapshot()?;
        // Adam = AdamW without weight decay; candle's defaults β = (0.9, 0.999), ε = 1e-8.
        let adam = AdamW::new(
            vars.clone(),
            ParamsAdamW {
                lr: params.learning_rate,
                weight_decay: 0.0,
                ..Default::default()
            },
        )?;
        Ok(CandleNet {
            device,
            online,
            target,
            vars,
            adam,
            batch: params.batch_size,
        })
    }

    /// The network on the first CUDA GPU, or None when there is none.
    #[cfg(feature = "cuda")]
    pub fn on_cuda(
        grid: Grid,
        params: &DqnParams,
        init_rngs: &mut [crate::Rng],
    ) -> Result<Option<CandleNet>, DqnError> {
        match Device::cuda_if_available(0)? {
            Device::Cpu => Ok(None),
            device => Ok(Some(CandleNet::new(grid, params, init_rngs, device)?)),
        }
    }

    fn observations(&self, x: &[f32], seeds: usize, rows: usize) -> candle_core::Result<Tensor> {
        let g = self.online.grid;
        Tensor::from_slice(x, (seeds, rows, g.height, g.width, CHANNELS), &self.device)
    }

    /// The loss Σ_seeds mean_B (y − Q(o(s), a; θ))² of a minibatch, as a graph.
    pub fn loss(&self, batch: &Minibatch) -> candle_core::Result<Tensor> {
        let (seeds, rows) = (self.online.seeds, self.batch);
        let dev = &self.device;
        let x = self.observations(&batch.x, seeds, rows)?;
        let x_next = self.observations(&batch.x_next, seeds, rows)?;
        let actions: Vec<u32> = batch.actions.iter().map(|&a| a as u32).collect();
        let actions = Tensor::from_vec(actions, (seeds, rows, 1), dev)?;
        let rewards = Tensor::from_slice(&batch.rewards, (seeds, rows), dev)?;
        let discount = Tensor::from_slice(&batch.discount, (seeds, rows), dev)?;
        let legal: Vec<f32> = batch.legal_next.iter().flatten().copied().collect();
        let legal_next = Tensor::from_vec(legal, (seeds, rows, ACTIONS), dev)?;
        // y = r + γ (1 − terminal) max_{a' legal} Q(o(s'), a'; θ⁻); θ⁻ is detached.
        let best_next = masked_max(&self.target.forward(&x_next)?, &legal_next)?;
        let y = (rewards + (discount * best_next)?)?.detach();
        let q_taken = self
            .online
            .forward(&x)?
            .gather(&actions, D::Minus1)?
            .squeeze(D::Minus1)?;
        // Each seed's mean over its minibatch; summed over seeds, each gradient is its own.
        (q_taken - y)?.sqr()?.mean(D::Minus1)?.sum_all()
    }

    /// Every seed's parameters, or with `grads` their gradients, as vectors in the native
    /// layout.
    pub fn parameters(
        &self,
        grads: Option<&candle_core::backprop::GradStore>,
    ) -> candle_core::Result<Vec<Vec<f32>>> {
        let mut out = vec![Vec::new(); self.online.seeds];
        for var in &self.vars {
            let t = match grads {
                Some(g) => g.get(var).expect("every parameter has a gradient").clone(),
                None => var.as_tensor().clone(),
            };
            for (k, theta) in out.iter_mut().enumerate() {
                theta.extend(t.get(k)?.flatten_all()?.to_vec1::<f32>()?);
            }
        }
        Ok(out)
    }
}

impl QNetwork for CandleNet {
    fn name(&self) -> &'static str {
        if self.device.is_cuda() {
            "candle (CUDA)"
        } else {
            "candle (CPU)"
        }
    }

    fn q_values(&mut self, x: &[f32], rows: usize, out: &mut [f32]) -> Result<(), DqnError> {
        let q = self
            .online
            .forward(&self.observations(x, self.online.seeds, rows)?)?;
        out.copy_from_slice(&q.flatten_all()?.to_vec1::<f32>()?);
        Ok(())
    }

    fn seed_q_values(&mut self, k: usize, x: &[f32]) -> Result<[f32; ACTIONS], DqnError> {
        let q = self.online.seed(k)?.forward(&self.observations(x, 1, 1)?)?;
        let v = q.flatten_all()?.to_vec1::<f32>()?;
        Ok([v[0], v[1], v[2], v[3]])
    }

    fn learn(&mut self, batch: &Minibatch) -> Result<(), DqnError> {
        let loss = self.loss(batch)?;
        self.adam.backward_step(&loss)?;
        Ok(())
    }

    fn sync_target(&mut self) -> Result<(), DqnError> {
        self.target = self.online.snapshot()?;
        Ok(())
    }
}
