//! The native network against the same network on candle's CPU backend (`--features
//! candle`): the same initial parameters bit for bit, and the forward pass, the gradients
//! and one Adam step within a stated float tolerance (the two sum in other orders).

use candle_core::Device;
use indoor_core::agents::DqnParams;
use indoor_core::games::Dynamics;
use indoor_core::layout::{Layout, builtin};
use indoor_core::mdp::Mdp;
use indoor_core::seed;
use indoor_dqn::candle_net::CandleNet;
use indoor_dqn::net::{ACTIONS, Minibatch, Native, QNetwork, shapes};
use indoor_dqn::obs::Observations;
use indoor_dqn::trainer::Legal;
use rand::RngExt;

/// Largest difference over largest magnitude, per tensor: both sum products of up to 1,568
/// terms in f32 in different orders.
const TOLERANCE: f32 = 1e-4;

fn close(name: &str, native: &[f32], candle: &[f32]) {
    assert_eq!(native.len(), candle.len(), "{name}");
    let scale = candle.iter().fold(0f32, |m, v| m.max(v.abs()));
    let diff = native
        .iter()
        .zip(candle)
        .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(scale > 0.0, "{name}: all zero");
    assert!(
        diff <= TOLERANCE * scale,
        "{name}: differs by {diff} at scale {scale}"
    );
}

#[test]
fn native_network_equals_candle() {
    let l = Layout::parse("v2", builtin("v2").unwrap()).unwrap();
    let mdp = Mdp::build(&l, Dynamics::Random).unwrap();
    let (obs, legal) = (Observations::new(&l, &mdp).unwrap(), Legal::new(&mdp));
    let (seeds, rows) = (3, 16);
    let params = DqnParams {
        batch_size: rows,
        learning_rate: 1e-3,
        ..DqnParams::default()
    };
    let mut rng = seed::rng(&[11]);
    let mut b = Minibatch::default();
    for _ in 0..seeds * rows {
        let (s, next) = (
            rng.random_range(0..mdp.n_states()),
            rng.random_range(0..mdp.n_states()),
        );
        b.x.extend_from_slice(obs.get(s));
        b.x_next.extend_from_slice(obs.get(next));
        b.actions.push(rng.random_range(0..4));
        b.rewards.push(rng.random_range(-10.0..10.0));
        b.discount
            .push(if rng.random_bool(0.2) { 0.0 } else { 0.95 });
        b.legal_next.push(*legal.mask(next));
    }
    let init = || -> Vec<_> { (0..seeds as u64).map(|k| seed::rng(&[k, 1])).collect() };
    let mut native = Native::new(obs.grid, &params, &mut init());
    let mut candle = CandleNet::new(obs.grid, &params, &mut init(), Device::Cpu).unwrap();
    let thetas = candle.parameters(None).unwrap();
    for (k, theta) in thetas.iter().enumerate() {
        assert_eq!(
            native.seeds[k].parameters(),
            &theta[..],
            "seed {k}'s initial θ"
        );
    }

    // Forward: the Q values of the minibatch's observations.
    let (mut q_native, mut q_candle) = (
        vec![0.0; seeds * rows * ACTIONS],
        vec![0.0; seeds * rows * ACTIONS],
    );
    native.q_values(&b.x, rows, &mut q_native).unwrap();
    candle.q_values(&b.x, rows, &mut q_candle).unwrap();
    close("Q values", &q_native, &q_candle);

    // Gradients, tensor by tensor.
    let loss = candle.loss(&b).unwrap();
    let grads = candle.parameters(Some(&loss.backward().unwrap())).unwrap();
    let mut native_loss = 0.0;
    for k in 0..seeds {
        let (l, g) = native.seeds[k].loss_and_gradient(&b.seed(k, rows, obs.grid.len()));
        native_loss += l;
        let mut at = 0;
        for (layer, (fan_in, fan_out)) in shapes(obs.grid).into_iter().enumerate() {
            for (part, len) in [("w", fan_in * fan_out), ("b", fan_out)] {
                let name = format!("seed {k} layer {} {part} gradient", layer + 1);
                close(&name, &g[at..at + len], &grads[k][at..at + len]);
                at += len;
            }
        }
    }
    let candle_loss = loss.to_scalar::<f32>().unwrap();
    close("loss", &[native_loss], &[candle_loss]);

    // One Adam step: where the gradient is well above rounding, the same update; elsewhere
    // (its sign may differ between the two) no more than Adam's first-step bound, the
    // learning rate.
    let before = thetas;
    native.learn(&b).unwrap();
    candle.learn(&b).unwrap();
    let after = candle.parameters(None).unwrap();
    let lr = params.learning_rate as f32;
    for k in 0..seeds {
        let theta = native.seeds[k].parameters();
        let scale = grads[k].iter().fold(0f32, |m, v| m.max(v.abs()));
        let mut checked = 0;
        for i in 0..theta.len() {
            let (step_native, step_candle) = (theta[i] - before[k][i], after[k][i] - before[k][i]);
            assert!(
                step_native.abs() <= lr * 1.001,
                "seed {k} θ[{i}] moved {step_native}"
            );
            if grads[k][i].abs() > 1e-3 * scale {
                assert!(
                    (step_native - step_candle).abs() <= 1e-3 * lr,
                    "seed {k} θ[{i}]: native step {step_native}, candle {step_candle}"
                );
                checked += 1;
            }
        }
        assert!(
            checked > theta.len() / 10,
            "seed {k}: {checked} steps compared"
        );
    }
}
