//! Agents and the protocol: convergence to the DP optimum, the SARSA/Q-learning cliff
//! difference, Boltzmann frequencies, determinism across threads, learning on PacMan.

use indoor_core::agents::{
    AgentSpec, Algorithm, BitSet, Episode, Streams, Trace, qlearning, sarsa,
};
use indoor_core::dp;
use indoor_core::explore::{Boltzmann, EpsilonGreedy, Exploration};
use indoor_core::fidelity::Fidelity;
use indoor_core::games::{Dynamics, Game, StateKind};
use indoor_core::layout::{Layout, builtin};
use indoor_core::mdp::Mdp;
use indoor_core::noise::World;
use indoor_core::run::{Protocol, RunSpec, Worlds, run};
use indoor_core::seed;
use indoor_core::world::WorldSpec;
use indoor_tests::world;
use rand::RngExt;
use rayon::prelude::*;

fn layout(name: &str) -> Layout {
    Layout::parse(name, builtin(name).unwrap()).unwrap()
}

fn agent(algorithm: Algorithm, epsilon: f64, alpha: f64) -> AgentSpec {
    AgentSpec {
        algorithm,
        exploration: Exploration::EpsilonGreedy(EpsilonGreedy {
            first_episode: epsilon,
            later: epsilon,
        }),
        alpha,
        gamma: 0.9,
    }
}

fn train(
    mdp: &Mdp,
    spec: &AgentSpec,
    episodes: usize,
    max_steps: usize,
    seed_word: u64,
) -> Vec<f64> {
    let mut q = vec![0.0; mdp.n_rows()];
    let mut streams = Streams {
        agent: seed::rng(&[seed_word, 1]),
        env: seed::rng(&[seed_word, 2]),
    };
    let mut trace = Trace {
        visited_states: BitSet::new(mdp.n_states()),
        taken_rows: BitSet::new(mdp.n_rows()),
    };
    let world = World { mdp, noise: None };
    for index in 0..episodes {
        let ep = Episode {
            world,
            agent: spec,
            index,
            max_steps,
        };
        match spec.algorithm {
            Algorithm::QLearning => qlearning::train_episode(&mut q, &ep, &mut streams, &mut trace),
            Algorithm::Sarsa => sarsa::train_episode(&mut q, &ep, &mut streams, &mut trace),
            Algorithm::Dqn(_) => unreachable!("these tests train tabular agents only"),
        };
    }
    q
}

#[test]
fn q_learning_converges_to_the_dp_optimum() {
    // A deterministic PacMan: the ghost is shut in its own two-cell pocket.
    let l = Layout::parse("pocket", "%%%%%%%%%%%%\n%P   .  %G %\n%%%%%%%%%%%%\n").unwrap();
    let mdp = Mdp::build(&l, Dynamics::Random).unwrap();
    let optimum = dp::discounted(&mdp, None, 0.9, 1e-12);
    let q = train(&mdp, &agent(Algorithm::QLearning, 0.5, 0.1), 3000, 200, 7);
    assert_eq!(q.len(), mdp.n_rows());
    for (r, (learned, optimal)) in q.iter().zip(&optimum.q).enumerate() {
        assert!(
            (learned - optimal).abs() < 0.5,
            "row {r}: learned {learned} vs optimal {optimal}"
        );
    }
}

/// The cliff walk of Sutton & Barto as an explicit MDP: a 4 × 8 grid, start bottom-left,
/// goal bottom-right, the bottom row between them a cliff (a lose state).
fn cliff() -> Mdp {
    let (w, h) = (8usize, 4usize);
    let game = Game::new(&layout("v3"), Dynamics::Random).unwrap();
    let cell = |c: usize, r: usize| r * w + c;
    let (start, goal) = (cell(0, h - 1), cell(w - 1, h - 1));
    let is_cliff = |c: usize, r: usize| r == h - 1 && c > 0 && c < w - 1;
    // State 0 must be the start: renumber so that start is first.
    let mut order: Vec<usize> = (0..w * h).collect();
    order.swap(0, start);
    let index = |cell: usize| order.iter().position(|&x| x == cell).unwrap() as u32;
    let (mut kind, mut row_start, mut row_action, mut entry_start, mut next) =
        (vec![], vec![0u32], vec![], vec![0u32], vec![]);
    for &c in &order {
        let (x, y) = (c % w, c / w);
        let k = if c == goal {
            StateKind::Win
        } else if is_cliff(x, y) {
            StateKind::Lose
        } else {
            StateKind::Live
        };
        kind.push(k);
        if k == StateKind::Live {
            for (a, (dx, dy)) in [(0i32, -1i32), (0, 1), (1, 0), (-1, 0)]
                .into_iter()
                .enumerate()
            {
                let nx = (x as i32 + dx).clamp(0, w as i32 - 1) as usize;
                let ny = (y as i32 + dy).clamp(0, h as i32 - 1) as usize;
                next.push(index(cell(nx, ny)));
                row_action.push(a as u8);
                entry_start.push(next.len() as u32);
            }
        }
        row_start.push(row_action.len() as u32);
    }
    let n = kind.len();
    let mut mdp = Mdp {
        name: "cliff".into(),
        game,
        dynamics: Dynamics::Random,
        identity: 1,
        kind,
        items: vec![0; n],
        code: (0..n as u128).collect(),
        row_start,
        row_action,
        entry_start,
        prob: vec![1.0; next.len()],
        next,
        reward: vec![],
    };
    mdp.reward = (0..mdp.n_rows())
        .map(|r| mdp.reward_of(mdp.row_state(r), mdp.next[r] as usize))
        .collect();
    mdp
}

/// The greedy path from the start: the number of steps to the goal, or None.
fn greedy_path_length(mdp: &Mdp, q: &[f64]) -> Option<usize> {
    let mut s = 0;
    for step in 1..100 {
        let rows = mdp.rows(s);
        let best = rows.clone().max_by(|&a, &b| q[a].total_cmp(&q[b])).unwrap();
        s = mdp.next[best] as usize;
        match mdp.kind[s] {
            StateKind::Win => return Some(step),
            StateKind::Lose => return None,
            StateKind::Live => {}
        }
    }
    None
}

#[test]
fn sarsa_takes_the_safe_path_where_q_learning_takes_the_risky_one() {
    let mdp = cliff();
    // Shortest path: up, 7 steps right along the cliff edge, down = 9 steps.
    let q = train(&mdp, &agent(Algorithm::QLearning, 0.1, 0.1), 3000, 200, 1);
    assert_eq!(
        greedy_path_length(&mdp, &q),
        Some(9),
        "Q-learning walks the edge"
    );
    let s = train(&mdp, &agent(Algorithm::Sarsa, 0.1, 0.1), 3000, 200, 1);
    let len = greedy_path_length(&mdp, &s).expect("SARSA reaches the goal");
    assert!(len >= 11, "SARSA keeps away from the edge, path {len}");
}

#[test]
fn boltzmann_frequencies_follow_the_softmax() {
    let rule = Boltzmann { temperature: 1.5 };
    let q = [1.0, 2.0, 0.5, 3.0];
    let weights: Vec<f64> = q.iter().map(|x| (x / 1.5f64).exp()).collect();
    let total: f64 = weights.iter().sum();
    let draws = 100_000;
    let mut counts = [0usize; 4];
    let mut rng = seed::rng(&[5]);
    for _ in 0..draws {
        counts[rule.choose(&q, &mut rng)] += 1;
    }
    let chi2: f64 = (0..4)
        .map(|i| {
            let e = weights[i] / total * draws as f64;
            (counts[i] as f64 - e).powi(2) / e
        })
        .sum();
    assert!(
        chi2 < 16.27,
        "chi-square {chi2} with 3 degrees of freedom (p = 0.001 at 16.27)"
    );
}

#[test]
fn greedy_breaks_ties_uniformly() {
    let mut rng = seed::rng(&[6]);
    let mut counts = [0usize; 4];
    for _ in 0..40_000 {
        counts[indoor_core::explore::greedy(&[0.0, 1.0, 1.0, 1.0], &mut rng)] += 1;
    }
    assert_eq!(counts[0], 0);
    for &c in &counts[1..] {
        assert!((c as f64 - 40_000.0 / 3.0).abs() < 400.0, "{counts:?}");
    }
}

fn specs(agent: &str, seeds: u64) -> Vec<RunSpec> {
    let target = world("v3", "random", 0.5);
    let mut out = Vec::new();
    for k in 0..seeds {
        for train in [target.clone(), world("v3", "random", 0.0)] {
            out.push(RunSpec {
                train,
                targets: vec![target.clone(), world("v3", "teleporting:0.5", 0.0)],
                agent: agent.parse().unwrap(),
                protocol: Protocol {
                    blocks: 20,
                    ..Protocol::default()
                },
                sweep_seed: 2024,
                seed: k,
                fidelity: Fidelity::EXACT,
                engine: Default::default(),
                hyper: None,
            });
        }
    }
    out
}

fn run_all(specs: &[RunSpec], threads: usize) -> Vec<Vec<u8>> {
    let mut worlds = Worlds::new();
    for s in specs {
        worlds.prepare(s).unwrap();
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        specs
            .par_iter()
            .map(|s| {
                bincode::serde::encode_to_vec(run(s, &worlds).unwrap(), bincode::config::standard())
                    .unwrap()
            })
            .collect()
    })
}

#[test]
fn runs_are_bit_identical_across_invocations_and_threads() {
    for agent in ["qlearning-boltzmann", "sarsa-egreedy"] {
        let specs = specs(agent, 3);
        let one = run_all(&specs, 1);
        assert_eq!(one, run_all(&specs, 1));
        assert_eq!(one, run_all(&specs, 2));
        // Runs of other seeds differ.
        assert_ne!(one[0], one[2]);
    }
}

#[test]
fn a_run_trains_the_same_whatever_it_is_tested_on() {
    let mut spec = specs("qlearning-egreedy", 1).remove(1);
    let mut worlds = Worlds::new();
    worlds.prepare(&spec).unwrap();
    let both = run(&spec, &worlds).unwrap();
    spec.targets.truncate(1);
    let one = run(&spec, &worlds).unwrap();
    assert_eq!(both.targets[0], one.targets[0]);
    assert_eq!(both.train_returns, one.train_returns);
}

#[test]
fn learning_beats_the_random_policy_on_pacman_v3() {
    let mdp = Mdp::build(&layout("v3"), Dynamics::Random).unwrap();
    // The uniformly random policy's mean return, by simulation.
    let mut rng = seed::rng(&[8]);
    let world = World {
        mdp: &mdp,
        noise: None,
    };
    let mut total = 0.0;
    let episodes = 4000;
    for _ in 0..episodes {
        let mut s = 0;
        for _ in 0..1000 {
            let rows = mdp.rows(s);
            let a = rows.start + rng.random_range(0..rows.len());
            let (next, r) = world.step(s, a, &mut rng);
            total += r;
            s = next;
            if mdp.kind[s].is_terminal() {
                break;
            }
        }
    }
    let random = total / episodes as f64;
    for agent in indoor_core::agents::AGENT_NAMES {
        let runs: Vec<RunSpec> = (0..20)
            .map(|k| RunSpec {
                train: world_spec_v3(),
                targets: vec![world_spec_v3()],
                agent: agent.parse().unwrap(),
                protocol: Protocol::default(),
                sweep_seed: 1,
                seed: k,
                fidelity: Fidelity::EXACT,
                engine: Default::default(),
                hyper: None,
            })
            .collect();
        let mut worlds = Worlds::new();
        worlds.prepare(&runs[0]).unwrap();
        let finals: Vec<f64> = runs
            .par_iter()
            .map(|s| *run(s, &worlds).unwrap().targets[0].scores.last().unwrap())
            .collect();
        let mean = finals.iter().sum::<f64>() / finals.len() as f64;
        assert!(
            mean > random + 200.0,
            "{agent}: final score {mean} vs random policy {random}"
        );
    }
}

fn world_spec_v3() -> WorldSpec {
    world("v3", "random", 0.0)
}

#[test]
fn bad_runs_are_refused() {
    let mut spec = specs("qlearning-egreedy", 1).remove(0);
    spec.targets.push(world("v2", "random", 0.0));
    assert!(
        Worlds::new()
            .prepare(&spec)
            .unwrap_err()
            .to_string()
            .contains("targets must share the training layout")
    );
    let mut spec = specs("qlearning-egreedy", 1).remove(0);
    spec.protocol.blocks = 0;
    assert!(Worlds::new().prepare(&spec).is_err());
    assert!("qlearning-softmax".parse::<AgentSpec>().is_err());
}
