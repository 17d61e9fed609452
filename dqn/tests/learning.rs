//! DQN learns v3 (random ghost, σ = 0) far above the random policy, within a fixed budget.

use indoor_core::agents::{AgentSpec, DqnParams};
use indoor_core::games::Dynamics;
use indoor_core::layout::{Layout, builtin};
use indoor_core::mdp::Mdp;
use indoor_core::noise::World;
use indoor_core::run::{Protocol, RunSpec};
use indoor_core::seed;
use indoor_core::world::WorldSpec;
use rand::RngExt;

/// Mean return of the uniformly random policy on v3 (about −485).
fn random_policy_score(mdp: &Mdp) -> f64 {
    let world = World { mdp, noise: None };
    let mut rng = seed::rng(&[99]);
    let episodes = 4000;
    let mut total = 0.0;
    for _ in 0..episodes {
        let mut s = 0;
        for _ in 0..1000 {
            let rows = mdp.rows(s);
            let (next, r) = world.step(s, rows.start + rng.random_range(0..rows.len()), &mut rng);
            total += r;
            s = next;
            if mdp.kind[s].is_terminal() {
                break;
            }
        }
    }
    total / episodes as f64
}

// ~12,000 training steps, ~6,000 gradient steps: 5.5 min in release on this 2-core
// machine with candle (about 40 ms a gradient step), too long for every `cargo test`.
#[test]
#[ignore = "5 minutes: run with `cargo test -p indoor-dqn --release -- --ignored`"]
fn dqn_learns_v3_far_above_random() {
    let text = builtin("v3").unwrap();
    let mdp = Mdp::build(&Layout::parse("v3", text).unwrap(), Dynamics::Random).unwrap();
    let random = random_policy_score(&mdp);
    assert!((-500.0..-450.0).contains(&random), "random policy {random}");
    let w = WorldSpec::new(
        std::sync::Arc::new(Layout::parse("v3", text).unwrap()),
        Dynamics::Random,
        indoor_core::sigma::Sigma::ZERO,
    )
    .unwrap();
    // SPEC 7's network, minibatch, γ and replay; a shortened schedule: a larger step size,
    // learning from step 200, ε to 0.1 over 1,500 steps, a gradient step every 2
    // environment steps, the target copied every 100 gradient steps. Measured at this seed:
    // curve [-540.1, -396.3, 189.35, 161.85] against a random policy of -489.1. (A budget a
    // quarter of this, 3 blocks with a gradient step every 4 steps, reached only -325.)
    let params = DqnParams {
        learning_rate: 1e-3,
        learning_starts: 200,
        epsilon_decay_steps: 1500,
        target_update_period: 100,
        train_period: 2,
        ..DqnParams::default()
    };
    let spec = RunSpec {
        train: w.clone(),
        targets: vec![w],
        agent: AgentSpec::dqn(params),
        protocol: Protocol {
            blocks: 4,
            train_episodes_per_block: 40,
            test_episodes: 20,
            max_steps: 200,
        },
        sweep_seed: 1,
        seed: 0,
        fidelity: indoor_core::fidelity::Fidelity::EXACT,
        engine: Default::default(),
        hyper: None,
    };
    let clock = std::time::Instant::now();
    let r = indoor_dqn::run_dqn_job(&[spec], &|| false)
        .unwrap()
        .unwrap()
        .remove(0);
    let scores = &r.targets[0].scores;
    let last = *scores.last().unwrap();
    println!(
        "random {random:.1}, curve {scores:?}, {} steps in {:.1} s",
        r.steps,
        clock.elapsed().as_secs_f64()
    );
    assert!(
        last > random + 300.0,
        "final score {last} vs random policy {random}"
    );
}
