//! The native network's gradient against central finite differences.

use indoor_core::agents::DqnParams;
use indoor_core::games::Dynamics;
use indoor_core::layout::{Layout, builtin};
use indoor_core::mdp::Mdp;
use indoor_core::seed;
use indoor_dqn::net::{Minibatch, Native, QNetwork, shapes};
use indoor_dqn::obs::Observations;
use indoor_dqn::trainer::Legal;
use rand::RngExt;

/// A minibatch of `rows` random transitions of v3 per seed: real observations, random
/// actions, rewards in [−1, 1], some terminal.
fn minibatch(seeds: usize, rows: usize, rng: &mut indoor_dqn::Rng) -> (Observations, Minibatch) {
    let l = Layout::parse("v3", builtin("v3").unwrap()).unwrap();
    let mdp = Mdp::build(&l, Dynamics::Random).unwrap();
    let (obs, legal) = (Observations::new(&l, &mdp).unwrap(), Legal::new(&mdp));
    let mut b = Minibatch::default();
    for _ in 0..seeds * rows {
        let (s, next) = (
            rng.random_range(0..mdp.n_states()),
            rng.random_range(0..mdp.n_states()),
        );
        b.x.extend_from_slice(obs.get(s));
        b.x_next.extend_from_slice(obs.get(next));
        b.actions.push(rng.random_range(0..4));
        b.rewards.push(rng.random_range(-1.0..1.0));
        b.discount
            .push(if rng.random_bool(0.2) { 0.0 } else { 0.95 });
        b.legal_next.push(*legal.mask(next));
    }
    (obs, b)
}

fn params(batch: usize) -> DqnParams {
    DqnParams {
        batch_size: batch,
        ..DqnParams::default()
    }
}

#[test]
fn gradient_equals_finite_differences() {
    let mut rng = seed::rng(&[7]);
    let (obs, batch) = minibatch(1, 8, &mut rng);
    let mut net = Native::new(obs.grid, &params(8), &mut [seed::rng(&[8])]);
    // A few Adam steps first, so that θ and θ⁻ differ and the gradient is not the first one.
    for _ in 0..3 {
        net.learn(&batch).unwrap();
    }
    let b = batch.seed(0, 8, obs.grid.len());
    let seed = &mut net.seeds[0];
    let gradient = seed.loss_and_gradient(&b).1.to_vec();
    // Each of the eight parameter tensors (w1, b1, ..., w4, b4) on its own: the directional
    // derivative g·u against (L(θ + h u) − L(θ − h u)) / 2h.
    let mut at = 0;
    for (l, (fan_in, fan_out)) in shapes(obs.grid).into_iter().enumerate() {
        for (part, len) in [("w", fan_in * fan_out), ("b", fan_out)] {
            let range = at..at + len;
            at += len;
            // The unit vector along the tensor's analytic gradient g: (L(θ + h u) − L(θ − h u))
            // / 2h is then |g| if g is the gradient, and ∇L·g / |g| ≠ |g| if it is not.
            let norm = range
                .clone()
                .map(|i| (gradient[i] as f64).powi(2))
                .sum::<f64>()
                .sqrt();
            let u: Vec<f32> = range
                .clone()
                .map(|i| (gradient[i] as f64 / norm) as f32)
                .collect();
            let analytic: f64 = range
                .clone()
                .zip(&u)
                .map(|(i, &u)| (gradient[i] * u) as f64)
                .sum();
            let h = 1e-3;
            let mut loss_at = |sign: f32| {
                let theta = seed.parameters_mut();
                for (i, &u) in range.clone().zip(&u) {
                    theta[i] += sign * h * u;
                }
                let loss = seed.loss_and_gradient(&b).0 as f64;
                let theta = seed.parameters_mut();
                for (i, &u) in range.clone().zip(&u) {
                    theta[i] -= sign * h * u;
                }
                loss
            };
            let numeric = (loss_at(1.0) - loss_at(-1.0)) / (2.0 * h as f64);
            // f32 arithmetic and the ReLUs' kinks: measured within 0.2 % at this h.
            let tolerance = 1e-2 * analytic.abs();
            assert!(
                (analytic - numeric).abs() <= tolerance,
                "layer {} {part}: analytic {analytic}, finite differences {numeric}",
                l + 1
            );
            assert!(
                analytic.abs() > 1e-3,
                "layer {} {part}: a gradient to test",
                l + 1
            );
        }
    }
}
