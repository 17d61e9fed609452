//! The DQN agent: masked max, observation encoding, batched = one by one, determinism, and
//! learning on v3.

use indoor_core::agents::{AgentSpec, DqnParams};
use indoor_core::games::Dynamics;
use indoor_core::layout::{Layout, builtin};
use indoor_core::mdp::Mdp;
use std::sync::Arc;

use indoor_core::run::{Protocol, RunResult, RunSpec};
use indoor_core::sigma::Sigma;
use indoor_core::world::WorldSpec;
use indoor_dqn::net::masked_max;
use indoor_dqn::obs::{CHANNELS, FOOD, GHOST, Observations, PACMAN, WALL};
use indoor_dqn::run_dqn_job;

fn world(layout: &str, dynamics: Dynamics, sigma: f64) -> WorldSpec {
    let parsed = Layout::parse(layout, builtin(layout).unwrap()).unwrap();
    WorldSpec::new(Arc::new(parsed), dynamics, Sigma::new(sigma).unwrap()).unwrap()
}

/// A short schedule: learning from step 20, ε down to 0.1 over 100 steps.
fn small_params() -> DqnParams {
    DqnParams {
        batch_size: 8,
        replay_capacity: 300,
        learning_starts: 20,
        epsilon_decay_steps: 100,
        target_update_period: 10,
        ..DqnParams::default()
    }
}

fn runs(seeds: std::ops::Range<u64>, params: DqnParams, protocol: Protocol) -> Vec<RunSpec> {
    seeds
        .map(|k| RunSpec {
            train: world("v2", Dynamics::Random, 0.1),
            targets: vec![
                world("v2", Dynamics::Random, 0.1),
                world("v2", Dynamics::Teleporting(0.5), 0.0),
            ],
            agent: AgentSpec::dqn(params),
            protocol,
            sweep_seed: 5,
            seed: k,
            fidelity: indoor_core::fidelity::Fidelity::EXACT,
            engine: Default::default(),
            hyper: None,
        })
        .collect()
}

const SMALL: Protocol = Protocol {
    blocks: 2,
    train_episodes_per_block: 3,
    test_episodes: 2,
    max_steps: 60,
};

#[test]
fn masked_max_ignores_illegal_actions() {
    // Row 0: the largest value (9) is illegal. Row 1: only the smallest is legal.
    // Row 2: a terminal state, nothing legal: 0, never bootstrapped on.
    let q = [[5f32, 1., 9., 2.], [-7., -3., -4., -8.], [3., 4., 5., 6.]];
    let legal = [[1f32, 1., 0., 1.], [0., 0., 0., 1.], [0., 0., 0., 0.]];
    let m: Vec<f32> = q
        .iter()
        .zip(&legal)
        .map(|(q, l)| masked_max(q, l))
        .collect();
    assert_eq!(m, vec![5.0, -8.0, 0.0]);
}

#[test]
fn observation_of_v3_start_state() {
    let l = Layout::parse("v3", builtin("v3").unwrap()).unwrap();
    let mdp = Mdp::build(&l, Dynamics::Random).unwrap();
    let obs = Observations::new(&l, &mdp).unwrap();
    let o = obs.get(0);
    assert_eq!(o.len(), 7 * 7 * CHANNELS);
    let cells = |c: usize| -> Vec<(usize, usize)> {
        (0..49)
            .filter(|i| o[i * CHANNELS + c] == 1.0)
            .map(|i| (i / 7, i % 7))
            .collect()
    };
    // (row, col) of the v3 text: P at (1,2), food at (3,3) and (5,1), G at (4,5).
    assert_eq!(cells(PACMAN), vec![(1, 2)]);
    assert_eq!(cells(GHOST), vec![(4, 5)]);
    assert_eq!(cells(FOOD), vec![(3, 3), (5, 1)]);
    let walls = cells(WALL);
    assert_eq!(walls.len(), 24 + 3 + 1 + 3);
    for w in [
        (0, 0),
        (2, 2),
        (2, 3),
        (2, 4),
        (3, 2),
        (4, 2),
        (4, 3),
        (4, 4),
        (6, 6),
    ] {
        assert!(walls.contains(&w), "{w:?} is a wall");
    }
    assert!(o.iter().all(|&v| v == 0.0 || v == 1.0));
    assert_eq!(o.iter().filter(|&&v| v == 1.0).count(), 31 + 2 + 1 + 1);
}

fn bits(r: &RunResult) -> Vec<u64> {
    r.train_returns
        .iter()
        .chain(r.targets.iter().flat_map(|t| t.scores.iter()))
        .map(|x| x.to_bits())
        .collect()
}

#[test]
fn batched_seeds_equal_seeds_trained_alone() {
    // Seed k's numbers only meet seed k's weights (each layer is a batched product over the
    // seed dimension), so batching can change a result only through the summation order
    // inside the products. On one CPU the per-seed products use the same kernel and
    // blocking, and we see identical bits; the test allows what a different order could
    // give: every recorded return is a sum of game rewards (integers), so it must match
    // exactly unless a greedy choice flipped, which would take a Q gap below f32 rounding
    // (~1e-7 relative) — not the case over this short run.
    let specs = runs(0..3, small_params(), SMALL);
    let together = run_dqn_job(&specs, &|| false).unwrap().unwrap();
    for (k, spec) in specs.iter().enumerate() {
        let alone = run_dqn_job(std::slice::from_ref(spec), &|| false)
            .unwrap()
            .unwrap();
        assert_eq!(alone[0], together[k], "seed {k}");
    }
    // And the seeds are really different agents.
    assert_ne!(bits(&together[0]), bits(&together[1]));
    let r = &together[0];
    assert_eq!(r.train_returns.len(), 6);
    assert_eq!(r.targets.len(), 2);
    assert!(r.targets.iter().all(|t| t.scores.len() == 2));
    assert!(r.taken_rows.count() > 0 && r.visited_states.contains(0));
}

#[test]
fn same_spec_same_bits() {
    let specs = runs(3..5, small_params(), SMALL);
    let a = run_dqn_job(&specs, &|| false).unwrap().unwrap();
    let b = run_dqn_job(&specs, &|| false).unwrap().unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(bits(x), bits(y));
        assert_eq!(x, y);
    }
}

#[test]
fn tabular_agents_are_refused() {
    let mut specs = runs(0..1, small_params(), SMALL);
    specs[0].agent = "qlearning-egreedy".parse().unwrap();
    let err = run_dqn_job(&specs, &|| false).unwrap_err().to_string();
    assert!(err.contains("qlearning-egreedy"), "{err}");
    let dqn = runs(0..1, small_params(), SMALL);
    let err = indoor_core::run::run_tabular_job(&dqn, &|| false)
        .unwrap_err()
        .to_string();
    assert!(err.contains("indoor-dqn"), "{err}");
    let mut bad = small_params();
    bad.batch_size = 0;
    let err = run_dqn_job(&runs(0..1, bad, SMALL), &|| false)
        .unwrap_err()
        .to_string();
    assert!(err.contains("batch_size"), "{err}");
}

#[test]
fn stops_when_told() {
    let specs = runs(0..1, small_params(), SMALL);
    assert_eq!(run_dqn_job(&specs, &|| true).unwrap(), None);
}

#[test]
fn authors_rewards_remap_what_the_network_learns_from() {
    use indoor_core::games::StateKind;
    use indoor_dqn::trainer::learned_reward;
    let l = Layout::parse("v3", builtin("v3").unwrap()).unwrap();
    let mdp = Mdp::build(&l, Dynamics::Random).unwrap();
    let authors = DqnParams {
        authors_rewards: true,
        ..DqnParams::default()
    };
    // Every standard transition of v3, by the kind of step it is.
    let mut seen = std::collections::BTreeMap::new();
    for s in 0..mdp.n_states() {
        for row in mdp.rows(s) {
            for e in mdp.entries(row) {
                let next = mdp.next[e] as usize;
                let r = mdp.reward_of(s, next);
                assert_eq!(learned_reward(&DqnParams::default(), &mdp, next, r), r);
                let kind = match mdp.kind[next] {
                    StateKind::Win => "win",
                    StateKind::Lose => "lose",
                    StateKind::Live if r > 0.0 => "food",
                    StateKind::Live => "step",
                };
                let game = seen
                    .entry(kind)
                    .or_insert((r, learned_reward(&authors, &mdp, next, r)));
                assert_eq!(game.1, learned_reward(&authors, &mdp, next, r), "{kind}");
            }
        }
    }
    // The game's rewards (SPEC 3) and the authors' remap (SPEC 7) of each kind of step. A
    // win eats the last food (-1 + 10 + 500), a loss may or may not eat food.
    assert_eq!(seen["win"], (509.0, 500.0));
    assert_eq!(seen["food"], (9.0, 10.0));
    assert_eq!(seen["step"], (-1.0, -1.0));
    assert_eq!(seen["lose"].1, -500.0);
}
