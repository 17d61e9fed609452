//! The fidelity variants of SPEC 8: names and sets, exact runs unchanged, each variant acting
//! where it should and nowhere else, hand-checked cases of the SARSA update and the PacMan
//! jump, the clipped and per-episode noise samplers against their dense distributions, and
//! determinism.

use indoor_core::agents::{
    AgentSpec, Algorithm, BitSet, Episode, Keyed, Streams, Trace, qlearning, sarsa, sarsa_authors,
};
use indoor_core::explore::{EpsilonGreedy, Exploration};
use indoor_core::fidelity::{Fidelity, FidelityError, Variant};
use indoor_core::games::pacman::{pack, unpack};
use indoor_core::games::pong::picture as pong_picture;
use indoor_core::games::{Dynamics, Game, StateKind};
use indoor_core::jump::PacmanJump;
use indoor_core::layout::{GameKind, Layout, builtin};
use indoor_core::mdp::Mdp;
use indoor_core::noise::{
    DeltaEnv, Draw, EpisodeNoise, Generator, Noise, Phase, Sign, UnitNoise, World,
};
use indoor_core::run::{
    Protocol, RunError, RunResult, RunSpec, Worlds, alias_starts, match_rows_by, run,
    test_learning_starts,
};
use indoor_core::seed;
use indoor_core::sigma::Sigma;
use indoor_core::world::WorldSpec;
use indoor_tests::{chi_square, world};
use std::sync::Arc;

fn layout(name: &str) -> Layout {
    Layout::parse(name, builtin(name).unwrap()).unwrap()
}

fn build(name: &str, dynamics: &str) -> Mdp {
    Mdp::build(&layout(name), dynamics.parse().unwrap()).unwrap()
}

fn spec(agent: &str, train: WorldSpec, targets: Vec<WorldSpec>, fidelity: &str) -> RunSpec {
    RunSpec {
        train,
        targets,
        agent: agent.parse().unwrap(),
        protocol: Protocol {
            blocks: 5,
            ..Protocol::default()
        },
        sweep_seed: 2025,
        seed: 3,
        fidelity: fidelity.parse().unwrap(),
        engine: Default::default(),
        hyper: None,
    }
}

fn run_fresh(s: &RunSpec) -> RunResult {
    let mut w = Worlds::new();
    w.prepare(s).unwrap();
    run(s, &w).unwrap()
}

fn digest(r: &RunResult) -> String {
    let bytes = bincode::serde::encode_to_vec(r, bincode::config::standard()).unwrap();
    blake3::hash(&bytes).to_hex().to_string()
}

// ---------------------------------------------------------------- names and sets

#[test]
fn names_aliases_and_canonical_display() {
    assert_eq!(Fidelity::default(), Fidelity::EXACT);
    assert_eq!("exact".parse::<Fidelity>().unwrap(), Fidelity::EXACT);
    assert_eq!(Fidelity::EXACT.to_string(), "exact");
    let authors: Fidelity = "authors".parse().unwrap();
    assert_eq!(authors, Fidelity::AUTHORS);
    assert_eq!(authors.variants().count(), 7);
    assert!(!authors.contains(Variant::NoisePerEpisode) && !authors.contains(Variant::SignedNoise));
    // The seven by name, in any order, are `authors`.
    let spelled: Fidelity =
        "no-step-cap,aliased-ball,physics,teleport-noop,sarsa-test-learning,sarsa-update,jump"
            .parse()
            .unwrap();
    assert_eq!(spelled.to_string(), "authors");
    let text: Fidelity = "signed-noise, noise-per-episode".parse().unwrap();
    assert_eq!(text, Fidelity::PAPER_TEXT);
    assert_eq!(text.to_string(), "paper-text");
    // Sorted into the fixed order, repeats collapse.
    let f: Fidelity = "no-step-cap,jump,jump".parse().unwrap();
    assert_eq!(f.to_string(), "jump,no-step-cap");
    let all: Fidelity = "paper-text,authors".parse().unwrap();
    assert_eq!(
        all.to_string(),
        "jump,sarsa-update,sarsa-test-learning,teleport-noop,physics,aliased-ball,no-step-cap,noise-per-episode,signed-noise"
    );
    // Every one of the 512 sets prints to a name that parses back to it.
    for bits in 0u32..512 {
        let set = Fidelity::of(
            &Variant::ALL
                .iter()
                .enumerate()
                .filter(|(i, _)| bits >> i & 1 == 1)
                .map(|(_, &v)| v)
                .collect::<Vec<_>>(),
        );
        assert_eq!(set.to_string().parse::<Fidelity>().unwrap(), set, "{set}");
    }
}

#[test]
fn bad_fidelities_are_named() {
    let err = "jump,jmup".parse::<Fidelity>().unwrap_err();
    assert_eq!(err, FidelityError::Unknown("jmup".into()));
    assert!(err.to_string().contains("\"jmup\""), "{err}");
    let err = "exact,jump".parse::<Fidelity>().unwrap_err();
    assert_eq!(err, FidelityError::ExactCombined("exact,jump".into()));
    assert!(err.to_string().contains("exact,jump"));
    assert!(matches!(
        "jump,,physics".parse::<Fidelity>(),
        Err(FidelityError::Empty(_))
    ));
    assert!(matches!(
        "".parse::<Fidelity>(),
        Err(FidelityError::Empty(_))
    ));
}

#[test]
fn serde_is_the_canonical_string() {
    let f: Fidelity = "signed-noise,jump".parse().unwrap();
    assert_eq!(serde_json::to_string(&f).unwrap(), "\"jump,signed-noise\"");
    assert_eq!(
        serde_json::from_str::<Fidelity>("\"authors\"").unwrap(),
        Fidelity::AUTHORS
    );
    let err = serde_json::from_str::<Fidelity>("\"nope\"").unwrap_err();
    assert!(err.to_string().contains("nope"), "{err}");
    // A spec written before the field existed reads as exact.
    let mut v = serde_json::to_value(spec(
        "qlearning-egreedy",
        world("v3", "random", 0.0),
        vec![world("v3", "random", 0.0)],
        "exact",
    ))
    .unwrap();
    v.as_object_mut().unwrap().remove("fidelity");
    let back: RunSpec = serde_json::from_value(v).unwrap();
    assert_eq!(back.fidelity, Fidelity::EXACT);
    // And bincode (the wire) carries it.
    let s = spec(
        "sarsa-egreedy",
        world("v3", "random", 0.5),
        vec![world("v3", "random", 0.5)],
        "paper-text,jump",
    );
    let bytes = bincode::serde::encode_to_vec(&s, bincode::config::standard()).unwrap();
    let (back, _): (RunSpec, usize) =
        bincode::serde::decode_from_slice(&bytes, bincode::config::standard()).unwrap();
    assert_eq!(back, s);
}

#[test]
fn applicability_by_game_and_algorithm() {
    use Algorithm::{QLearning, Sarsa};
    let a = Fidelity::AUTHORS;
    let names = |f: Fidelity| f.to_string();
    assert_eq!(
        names(a.effective(GameKind::Breakout, QLearning)),
        "physics,no-step-cap"
    );
    assert_eq!(
        names(a.effective(GameKind::Breakout, Sarsa)),
        "sarsa-update,sarsa-test-learning,physics,no-step-cap"
    );
    assert_eq!(
        names(a.effective(GameKind::Pong, QLearning)),
        "physics,aliased-ball,no-step-cap"
    );
    assert_eq!(
        names(a.effective(GameKind::Pacman, QLearning)),
        "jump,teleport-noop,no-step-cap"
    );
    assert_eq!(
        names(a.inert(GameKind::Pacman, QLearning)),
        "sarsa-update,sarsa-test-learning,physics,aliased-ball"
    );
    assert_eq!(
        names(a.effective(GameKind::Pacman, Sarsa)),
        "jump,sarsa-update,sarsa-test-learning,teleport-noop,no-step-cap"
    );
    for game in [GameKind::Pacman, GameKind::Pong, GameKind::Breakout] {
        for alg in [QLearning, Sarsa] {
            assert_eq!(
                Fidelity::PAPER_TEXT.effective(game, alg),
                Fidelity::PAPER_TEXT
            );
            assert!(Fidelity::EXACT.effective(game, alg).is_exact());
        }
    }
}

// ---------------------------------------------------------------- exact runs unchanged

/// Identities and result digests of exact runs, recorded before the variants existed.
const PINNED: &[(&str, u64, &str)] = &[
    (
        "qlearning-boltzmann",
        0xa5f2ba52f85d0b8c,
        "805893bf97e668f7268d39a6e24066ca89c6b8ade746da5f081b05d6abb58ccb",
    ),
    (
        "sarsa-egreedy",
        0x003ef910e4db4f3f,
        "20afa819187c27794b9f0a3209de97a83e527082a6bae8cb0b1442c039706524",
    ),
    (
        "qlearning-egreedy",
        0x606be540b7b6b2c8,
        "ee80ce1743b5dd6d464f597049b6cbfba0837b0b211043652ee9a08f6ecc0c2a",
    ),
    (
        "sarsa-boltzmann",
        0x8da20473ae8701a7,
        "2836ad3e6b9471dc1b47499506ad8b1211a629deff0a42983581c52643ff8b2e",
    ),
];

fn pinned_specs(fidelity: &str) -> Vec<RunSpec> {
    vec![
        spec(
            "qlearning-boltzmann",
            world("v3", "random", 0.5),
            vec![world("v3", "random", 0.5)],
            fidelity,
        ),
        spec(
            "sarsa-egreedy",
            world("v3", "random", 0.0),
            vec![
                world("v3", "random", 0.5),
                world("v3", "teleporting:0.5", 0.0),
            ],
            fidelity,
        ),
        spec(
            "qlearning-egreedy",
            world("p1", "following:0.3", 0.1),
            vec![world("p1", "random", 0.1)],
            fidelity,
        ),
        spec(
            "sarsa-boltzmann",
            world("b3", "deterministic", 0.5),
            vec![world("b3", "deterministic", 0.5)],
            fidelity,
        ),
    ]
}

#[test]
fn exact_runs_keep_their_identity_and_results() {
    for (s, &(agent, id, hash)) in pinned_specs("exact").iter().zip(PINNED) {
        assert_eq!(s.agent.name(), agent);
        assert_eq!(s.identity(), id, "{agent}");
        assert_eq!(digest(&run_fresh(s)), hash, "{agent}");
    }
}

#[test]
fn variants_that_do_not_act_leave_the_run_exact() {
    // On each pinned cell, the variants that do not apply to it: the same run.
    let cases = [
        // PacMan Q-learning: the SARSA variants, physics, aliasing.
        (0, "sarsa-update,sarsa-test-learning,physics,aliased-ball"),
        // PacMan SARSA: physics and aliasing.
        (1, "physics,aliased-ball"),
        // Pong Q-learning: the SARSA and PacMan variants.
        (2, "jump,sarsa-update,sarsa-test-learning,teleport-noop"),
        // Breakout SARSA: the PacMan and Pong-only variants.
        (3, "jump,teleport-noop,aliased-ball"),
    ];
    for (i, fidelity) in cases {
        let s = &pinned_specs(fidelity)[i];
        assert!(s.effective_fidelity().is_exact(), "{fidelity}");
        assert_eq!(s.identity(), PINNED[i].1, "{fidelity}");
        assert_eq!(digest(&run_fresh(s)), PINNED[i].2, "{fidelity}");
    }
    // `authors` on Breakout Q-learning is `physics,no-step-cap` there: the same run.
    let b = |f: &str| {
        spec(
            "qlearning-egreedy",
            world("b3", "deterministic", 0.5),
            vec![world("b3", "deterministic", 0.5)],
            f,
        )
    };
    assert_eq!(b("authors").identity(), b("physics,no-step-cap").identity());
    assert_ne!(b("authors").identity(), b("exact").identity());
    assert_eq!(
        digest(&run_fresh(&b("authors"))),
        digest(&run_fresh(&b("physics,no-step-cap")))
    );
}

// ---------------------------------------------------------------- each variant acts

/// A spec on which the variant acts, and the exact spec it is compared with.
fn acting_spec(v: Variant, fidelity: &str) -> RunSpec {
    match v {
        Variant::Jump | Variant::NoisePerEpisode | Variant::SignedNoise => spec(
            "qlearning-egreedy",
            world("v3", "random", 0.5),
            vec![world("v3", "random", 0.5)],
            fidelity,
        ),
        Variant::SarsaUpdate | Variant::SarsaTestLearning => spec(
            "sarsa-egreedy",
            world("v3", "random", 0.0),
            vec![world("v3", "random", 0.5)],
            fidelity,
        ),
        Variant::TeleportNoop => spec(
            "qlearning-egreedy",
            world("v3", "teleporting:0.5", 0.0),
            vec![world("v3", "teleporting:0.5", 0.0)],
            fidelity,
        ),
        Variant::Physics | Variant::AliasedBall => spec(
            "qlearning-egreedy",
            world("p1", "random", 0.0),
            vec![world("p1", "random", 0.0)],
            fidelity,
        ),
        Variant::NoStepCap => {
            let mut s = spec(
                "qlearning-egreedy",
                world("v3", "random", 0.0),
                vec![world("v3", "random", 0.0)],
                fidelity,
            );
            s.protocol.max_steps = 5;
            s
        }
    }
}

#[test]
fn every_variant_is_deterministic_and_acts_where_it_applies() {
    for v in Variant::ALL {
        let on = acting_spec(v, v.name());
        let off = acting_spec(v, "exact");
        assert_eq!(on.effective_fidelity(), Fidelity::of(&[v]));
        assert_ne!(on.identity(), off.identity(), "{v}");
        let (a, b) = (run_fresh(&on), run_fresh(&on));
        assert_eq!(digest(&a), digest(&b), "{v}: same spec, same bits");
        if v == Variant::Physics {
            // Connected when the physics branch lands; until then only the identity moves.
            continue;
        }
        let exact = run_fresh(&off);
        assert_ne!(a.targets, exact.targets, "{v} changes the results");
    }
    for f in ["authors", "paper-text", "authors,paper-text"] {
        for mut s in pinned_specs(f) {
            if s.effective_fidelity().contains(Variant::SarsaTestLearning) {
                // A run that learns during its tests has one target.
                s.targets.truncate(1);
            }
            assert_eq!(digest(&run_fresh(&s)), digest(&run_fresh(&s)), "{f}");
        }
    }
}

#[test]
fn no_step_cap_lifts_the_cap_and_still_counts() {
    let capped = run_fresh(&acting_spec(Variant::NoStepCap, "exact"));
    let free = run_fresh(&acting_spec(Variant::NoStepCap, "no-step-cap"));
    // With 5 steps nearly every episode is cut; without a cap none of these is.
    assert!(capped.train_truncated > 40, "{}", capped.train_truncated);
    assert_eq!(free.train_truncated, 0);
    assert_eq!(free.targets[0].truncated, 0);
    assert!(free.steps > capped.steps);
    // The requested cap does not act, so it is not part of the identity.
    let mut a = acting_spec(Variant::NoStepCap, "no-step-cap");
    let b = a.clone();
    a.protocol.max_steps = 1000;
    assert_eq!(a.identity(), b.identity());
}

#[test]
fn teleport_noop_builds_the_random_ghost_under_the_teleporting_name() {
    let s = acting_spec(Variant::TeleportNoop, "teleport-noop");
    let mut worlds = Worlds::new();
    worlds.prepare(&s).unwrap();
    let random = spec(
        "qlearning-egreedy",
        world("v3", "random", 0.0),
        vec![world("v3", "random", 0.0)],
        "teleport-noop",
    );
    worlds.prepare(&random).unwrap();
    let f = s.effective_fidelity();
    let tele = worlds.mdp_with(&s.train, f).unwrap();
    let rand = worlds.mdp_with(&random.train, f).unwrap();
    assert!(Arc::ptr_eq(tele, rand), "one MDP, the random ghost's");
    assert_eq!(tele.n_states(), 466);
    assert_ne!(s.identity(), random.identity(), "the worlds stay distinct");
    let out = run(&s, &worlds).unwrap();
    assert_eq!(out.targets[0].target, "v3/teleporting:0.5/0");
    // Without the variant, the teleporting MDP is the real one.
    let exact = acting_spec(Variant::TeleportNoop, "exact");
    worlds.prepare(&exact).unwrap();
    assert_eq!(worlds.mdp(&exact.train).unwrap().n_states(), 935);
}

// ---------------------------------------------------------------- sarsa-update

/// s0 --(2 actions)--> s1 --(2 actions)--> s2 (win): rewards −1, then 499.
fn two_step() -> Mdp {
    let game = Game::new(&layout("v3"), Dynamics::Random).unwrap();
    let mut mdp = Mdp {
        name: "two-step".into(),
        game,
        dynamics: Dynamics::Random,
        identity: 2,
        kind: vec![StateKind::Live, StateKind::Live, StateKind::Win],
        items: vec![0; 3],
        code: vec![0, 1, 2],
        row_start: vec![0, 2, 4, 4],
        row_action: vec![0, 1, 0, 1],
        entry_start: vec![0, 1, 2, 3, 4],
        next: vec![1, 1, 2, 2],
        prob: vec![1.0; 4],
        reward: vec![],
    };
    mdp.reward = (0..4)
        .map(|r| mdp.reward_of(mdp.row_state(r), mdp.next[r] as usize))
        .collect();
    mdp
}

fn uniform_agent(algorithm: Algorithm) -> AgentSpec {
    AgentSpec {
        algorithm,
        exploration: Exploration::EpsilonGreedy(EpsilonGreedy {
            first_episode: 1.0,
            later: 1.0,
        }),
        alpha: 0.5,
        gamma: 0.9,
    }
}

fn trace(mdp: &Mdp) -> Trace {
    Trace {
        visited_states: BitSet::new(mdp.n_states()),
        taken_rows: BitSet::new(mdp.n_rows()),
    }
}

#[test]
fn the_authors_sarsa_bootstraps_on_and_remembers_the_second_draw() {
    let mdp = two_step();
    let agent = uniform_agent(Algorithm::Sarsa);
    let world = World {
        mdp: &mdp,
        noise: None,
    };
    let q0 = [0.0, 0.0, 10.0, 20.0];
    // A seed whose two draws in s1 differ, found by replaying the exploration stream.
    let (word, a0, a1, a2) = (0u64..)
        .find_map(|w| {
            let mut replay = seed::rng(&[w, 1]);
            let mut draw = |qs: &[f64]| agent.exploration.choose(qs, 0, &mut replay);
            let (a0, a1, a2) = (draw(&q0[0..2]), draw(&q0[2..4]), draw(&q0[2..4]));
            (a1 != a2).then_some((w, a0, a1, a2))
        })
        .unwrap();
    let streams = || Streams {
        agent: seed::rng(&[word, 1]),
        env: seed::rng(&[word, 2]),
    };
    let ep = Episode {
        world,
        agent: &agent,
        index: 0,
        max_steps: 10,
    };
    let (alpha, gamma) = (0.5, 0.9);

    let mut q = q0.to_vec();
    let mut t = trace(&mdp);
    let out = sarsa_authors::train_episode(&mut q, &ep, &mut streams(), &mut t);
    assert_eq!((out.ret, out.steps, out.truncated), (498.0, 2, false));
    let mut want = q0.to_vec();
    // At s1: Q(s0,a0) += α(−1 + γ Q(s1,a2) − Q(s0,a0)), and (s1, a2) is remembered ...
    want[a0] += alpha * (-1.0 + gamma * q0[2 + a2] - q0[a0]);
    // ... so the win that executing a1 produced updates Q(s1, a2); Q(s1, a1) stays.
    want[2 + a2] += alpha * (499.0 - q0[2 + a2]);
    assert_eq!(q, want);
    assert_eq!(q[2 + a1], q0[2 + a1]);
    // The row taken in s1 is a1's.
    assert!(t.taken_rows.contains(a0) && t.taken_rows.contains(2 + a1));
    assert!(!t.taken_rows.contains(2 + a2));

    // The correct SARSA on the same stream bootstraps on and updates the action taken, a1.
    let mut q = q0.to_vec();
    sarsa::train_episode(&mut q, &ep, &mut streams(), &mut trace(&mdp));
    let mut want = q0.to_vec();
    want[a0] += alpha * (-1.0 + gamma * q0[2 + a1] - q0[a0]);
    want[2 + a1] += alpha * (499.0 - q0[2 + a1]);
    assert_eq!(q, want);
}

#[test]
fn keyed_learners_with_their_own_rows_are_the_plain_learners() {
    let mdp = build("v3", "random");
    let env = DeltaEnv::new(&mdp, Sigma::new(0.5).unwrap(), 4);
    let world = World {
        mdp: &mdp,
        noise: Some(Noise::fixed(&env)),
    };
    let own: Vec<u32> = mdp.row_start[..mdp.n_states()].to_vec();
    let keys = Keyed { start: &own };
    for alg in [Algorithm::QLearning, Algorithm::Sarsa] {
        let agent: AgentSpec = AgentSpec {
            algorithm: alg,
            ..uniform_agent(alg)
        };
        let (mut q1, mut q2) = (vec![0.0; mdp.n_rows()], vec![0.0; mdp.n_rows()]);
        let (mut s1, mut s2) = (
            Streams {
                agent: seed::rng(&[1]),
                env: seed::rng(&[2]),
            },
            Streams {
                agent: seed::rng(&[1]),
                env: seed::rng(&[2]),
            },
        );
        for index in 0..30 {
            let ep = Episode {
                world,
                agent: &agent,
                index,
                max_steps: 200,
            };
            match alg {
                Algorithm::QLearning => {
                    qlearning::train_episode(&mut q1, &ep, &mut s1, &mut trace(&mdp));
                    qlearning::train_episode_keyed(&mut q2, &ep, &keys, &mut s2, &mut trace(&mdp));
                }
                Algorithm::Sarsa => {
                    sarsa_authors::train_episode(&mut q1, &ep, &mut s1, &mut trace(&mdp));
                    sarsa_authors::train_episode_keyed(
                        &mut q2,
                        &ep,
                        &keys,
                        &mut s2,
                        &mut trace(&mdp),
                    );
                }
                Algorithm::Dqn(_) => unreachable!("only tabular learners are listed"),
            }
        }
        assert_eq!(q1, q2);
        assert!(q1.iter().any(|&x| x != 0.0));
    }
}

// ---------------------------------------------------------------- jump

#[test]
fn a_jump_to_a_standard_successor_is_the_normal_step() {
    let mdp = build("v3", "random");
    let jump = PacmanJump::new(&mdp).unwrap();
    // Every standard successor of every row of v3.
    let mut checked = 0;
    for s in 0..mdp.n_states() {
        for r in mdp.rows(s) {
            for e in mdp.entries(r) {
                let s2 = mdp.next[e] as usize;
                assert_eq!(
                    jump.play(&mdp, s, s2),
                    (s2, mdp.reward[e], mdp.kind[s2].is_terminal()),
                    "row {r} to {s2}"
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 1600);
    // And by sampling with noise: wherever the draw is a standard successor, the step with
    // jump gives the same (state, reward) as without.
    let env = DeltaEnv::new(&mdp, Sigma::new(0.5).unwrap(), 9);
    let plain = World {
        mdp: &mdp,
        noise: Some(Noise::fixed(&env)),
    };
    let jumping = World {
        mdp: &mdp,
        noise: Some(Noise {
            draw: Draw::Fixed(&env),
            jump: Some(&jump),
        }),
    };
    let (mut standard, mut other) = (0, 0);
    for r in 0..mdp.n_rows() {
        let s = mdp.row_state(r);
        for k in 0..20u64 {
            let (mut ra, mut rb) = (seed::rng(&[r as u64, k]), seed::rng(&[r as u64, k]));
            let a = plain.play(s, r, &mut ra);
            let b = jumping.play(s, r, &mut rb);
            if mdp.entries(r).any(|e| mdp.next[e] as usize == a.0) {
                assert_eq!(a, b, "row {r}");
                standard += 1;
            } else {
                other += 1;
            }
        }
    }
    assert!(standard > 5000 && other > 1000, "{standard} {other}");
}

#[test]
fn hand_checked_jumps() {
    let mdp = build("v3", "random");
    let Game::Pacman(game) = &mdp.game else {
        unreachable!()
    };
    let jump = PacmanJump::new(&mdp).unwrap();
    let code = |s: usize| unpack(mdp.code[s]);
    let index = |c| mdp.code.iter().position(|&x| x == c);
    let live: Vec<usize> = (0..mdp.n_states())
        .filter(|&s| mdp.kind[s] == StateKind::Live)
        .collect();
    let all_food = code(0).2;
    assert_eq!(all_food.count_ones(), 2);

    // 1. Food elsewhere vanishes without reward: both food left, a jump to a live state on a
    //    non-food cell with one food left. The table's reward would count the lost food.
    let (s, s2) = live
        .iter()
        .flat_map(|&s| live.iter().map(move |&s2| (s, s2)))
        .find(|&(s, s2)| {
            let ((_, g, f), (p2, g2, f2)) = (code(s), code(s2));
            f == all_food && f2.count_ones() == 1 && !game.food_at(f, p2) && p2 != g && g2 != p2
        })
        .unwrap();
    assert_eq!(jump.play(&mdp, s, s2), (s2, -1.0, false));
    assert_eq!(mdp.reward_of(s, s2), 9.0);

    // 2. Landing on the ghost's current cell loses, though the ghost of s' is elsewhere:
    //    s' is live in the table, the jump ends the episode with −501.
    let mut recorded_enumerated = 0;
    let mut recorded_sampled = 0;
    for &s in &live {
        for &s2 in &live {
            let ((_, g, f), (p2, g2, f2)) = (code(s), code(s2));
            if p2 != g || g2 == g || game.food_at(f, p2) {
                continue;
            }
            let (last, reward, done) = jump.play(&mdp, s, s2);
            assert_eq!((reward, done), (-501.0, true));
            match index(pack(p2, g, f2)) {
                // The game stands at (p', g, F'): that state, a lose state, if enumerated.
                Some(i) => {
                    assert_eq!(last, i);
                    assert_eq!(mdp.kind[i], StateKind::Lose);
                    recorded_enumerated += 1;
                }
                // Else s' itself, live in the table, but the episode has ended.
                None => {
                    assert_eq!(last, s2);
                    assert_eq!(mdp.kind[s2], StateKind::Live);
                    recorded_sampled += 1;
                }
            }
        }
    }
    assert!(recorded_enumerated > 0 && recorded_sampled > 0);

    // 3. All food gone in s': a win, +500, the ghost does not move (+10 if PacMan lands on
    //    food of F).
    let win = (0..mdp.n_states())
        .find(|&s2| mdp.kind[s2] == StateKind::Win && code(s2).1 != code(0).1)
        .unwrap();
    let (p2, _, _) = code(win);
    let (last, reward, done) = jump.play(&mdp, 0, win);
    let eaten = if game.food_at(all_food, p2) {
        10.0
    } else {
        0.0
    };
    assert_eq!((reward, done), (499.0 + eaten, true));
    let stands = pack(p2, code(0).1, 0);
    assert_eq!(last, index(stands).unwrap_or(win));
    assert_eq!(mdp.kind[last], StateKind::Win);

    // 4. The ghost of s' on PacMan's new cell: lose, recorded s'.
    let (s, s2) = live
        .iter()
        .flat_map(|&s| (0..mdp.n_states()).map(move |s2| (s, s2)))
        .find(|&(s, s2)| {
            let ((_, g, _), (p2, g2, f2)) = (code(s), code(s2));
            g2 == p2 && p2 != g && f2 != 0
        })
        .unwrap();
    let (last, reward, done) = jump.play(&mdp, s, s2);
    assert_eq!((last, done), (s2, true));
    let eaten = if game.food_at(code(s).2, code(s2).0) {
        10.0
    } else {
        0.0
    };
    assert_eq!(reward, -501.0 + eaten);
    assert!(PacmanJump::new(&build("p1", "random")).is_none());
}

#[test]
fn learners_end_the_episode_where_a_jump_ends_it() {
    // One-step episodes from the start of v3 under σ = 1 with jumps: whatever the recorded
    // state, a jump that ends the game gives the target r alone, even when the table has
    // the recorded state as live.
    let mdp = build("v3", "random");
    let env = DeltaEnv::new(&mdp, Sigma::new(1.0).unwrap(), 21);
    let jump = PacmanJump::new(&mdp).unwrap();
    let world = World {
        mdp: &mdp,
        noise: Some(Noise {
            draw: Draw::Fixed(&env),
            jump: Some(&jump),
        }),
    };
    let (c, alpha, gamma) = (100.0, 0.5, 0.9);
    let mut ended_live = 0;
    for alg in [Algorithm::QLearning, Algorithm::Sarsa] {
        let agent = uniform_agent(alg);
        for k in 0..3000u64 {
            let mut q = vec![c; mdp.n_rows()];
            let mut streams = Streams {
                agent: seed::rng(&[k, 1]),
                env: seed::rng(&[k, 2]),
            };
            // Replay the agent's first draw and the step it leads to.
            let (mut agent_rng, mut env_rng) = (streams.agent.clone(), streams.env.clone());
            let rows = mdp.rows(0);
            let row = rows.start + agent.exploration.choose(&q[rows], 0, &mut agent_rng);
            let (s2, r, done) = world.play(0, row, &mut env_rng);
            let ep = Episode {
                world,
                agent: &agent,
                index: 0,
                max_steps: 1,
            };
            let out = match alg {
                Algorithm::QLearning => {
                    qlearning::train_episode(&mut q, &ep, &mut streams, &mut trace(&mdp))
                }
                Algorithm::Sarsa => {
                    sarsa::train_episode(&mut q, &ep, &mut streams, &mut trace(&mdp))
                }
                Algorithm::Dqn(_) => unreachable!("only tabular learners are listed"),
            };
            assert_eq!((out.ret, out.truncated), (r, !done));
            // Q(s', ·) is c everywhere, so the bootstrap is γc unless the episode ended.
            let next = if done { 0.0 } else { gamma * c };
            assert_eq!(q[row], c + alpha * (r + next - c), "seed {k}");
            if done && mdp.kind[s2] == StateKind::Live {
                ended_live += 1;
            }
        }
    }
    // Whole Q-learning episodes, replayed step by step (ε = 1: the draws do not depend
    // on Q): the learner stops where the jump ends the game, and its last update is r alone.
    let agent = uniform_agent(Algorithm::QLearning);
    for k in 0..2000u64 {
        let mut q = vec![c; mdp.n_rows()];
        let mut streams = Streams {
            agent: seed::rng(&[k, 3]),
            env: seed::rng(&[k, 4]),
        };
        let (mut agent_rng, mut env_rng) = (streams.agent.clone(), streams.env.clone());
        let mut want = q.clone();
        let (mut s, mut ret, mut steps, mut last) = (0, 0.0, 0, (0, false));
        for step in 1..=1000 {
            let rows = mdp.rows(s);
            let row = rows.start + agent.exploration.choose(&want[rows], 0, &mut agent_rng);
            let (s2, r, done) = world.play(s, row, &mut env_rng);
            let best = mdp
                .rows(s2)
                .map(|x| want[x])
                .fold(f64::NEG_INFINITY, f64::max);
            let next = if done { 0.0 } else { gamma * best };
            want[row] += alpha * (r + next - want[row]);
            (s, ret, steps, last) = (s2, ret + r, step, (s2, done));
            if done {
                break;
            }
        }
        let ep = Episode {
            world,
            agent: &agent,
            index: 0,
            max_steps: 1000,
        };
        let out = qlearning::train_episode(&mut q, &ep, &mut streams, &mut trace(&mdp));
        assert_eq!((out.ret, out.steps), (ret, steps), "seed {k}");
        assert_eq!(q, want, "seed {k}");
        if last.1 && mdp.kind[last.0] == StateKind::Live {
            ended_live += 1;
        }
    }
    assert!(ended_live > 0, "no jump ended on a live recorded state");
}

// ---------------------------------------------------------------- noise samplers

#[test]
fn signed_noise_is_clipped_and_sampled_exactly() {
    let m = build("v3", "random");
    let n = m.n_states() as f64;
    for (sigma, seed) in [(0.5, 2u64), (1.0, 3)] {
        let abs = DeltaEnv::new(&m, Sigma::new(sigma).unwrap(), seed);
        let clipped = DeltaEnv::scaled(
            Arc::new(UnitNoise::with_sign(
                &m,
                seed,
                Sign::Clipped,
                Generator::Blocks,
            )),
            Sigma::new(sigma).unwrap(),
        );
        assert_eq!(clipped.sign(), Sign::Clipped);
        let r = 5;
        let (mut a, mut c) = (Vec::new(), Vec::new());
        abs.abs_delta_row(r, &mut a);
        clipped.abs_delta_row(r, &mut c);
        // The same z: each clipped value is 0 (δ < 0) or |δ| (δ > 0); about half are 0.
        assert!(a.iter().zip(&c).all(|(&x, &y)| y == 0.0 || y == x));
        let zeros = c.iter().filter(|&&y| y == 0.0).count();
        assert!(
            (zeros as f64 - n / 2.0).abs() < 4.0 * (n / 4.0).sqrt(),
            "{zeros}"
        );
        // T(s'|s,a) = (|S| p + max(δ,0)) / (|S| + Σ max(δ,0)), by hand.
        let total: f64 = c.iter().sum();
        assert!((clipped.row_noise(r) - total).abs() < 1e-9 * total);
        let dense = clipped.dense_row(&m, r);
        for j in 0..m.n_states() {
            let p: f64 = m
                .entries(r)
                .filter(|&e| m.next[e] as usize == j)
                .map(|e| m.prob[e])
                .sum();
            let want = (n * p + c[j]) / (n + total);
            assert!((dense[j] - want).abs() < 1e-15, "{j}");
        }
        let mut rng = seed::rng(&[77, seed]);
        let (chi2, crit) = chi_square(&dense, || clipped.sample(&m, r, &mut rng), 200_000);
        assert!(
            chi2 < crit,
            "sigma {sigma}: chi2 {chi2:.1}, critical {crit:.1}"
        );
    }
}

#[test]
fn noise_per_episode_draws_afresh_and_exactly() {
    let m = build("v3", "random");
    let per = EpisodeNoise::new(
        &m,
        Sigma::new(0.5).unwrap(),
        Sign::Abs,
        11,
        Generator::Blocks,
    );
    let r = 40;
    per.begin(Phase::Train, 0);
    let train0 = per.dense_row(&m, r);
    per.begin(Phase::Train, 1);
    let train1 = per.dense_row(&m, r);
    per.begin(Phase::Test, 0);
    let test0 = per.dense_row(&m, r);
    assert_ne!(train0, train1, "two episodes, two draws");
    assert_ne!(train0, test0, "training and test episodes are apart");
    // Not the fixed draw of the same (MDP, seed) either.
    assert_ne!(
        train0,
        DeltaEnv::new(&m, Sigma::new(0.5).unwrap(), 11).dense_row(&m, r)
    );
    // Another agent of the same seed on the same target: the same draw, episode by episode.
    let other = EpisodeNoise::new(
        &m,
        Sigma::new(0.5).unwrap(),
        Sign::Abs,
        11,
        Generator::Blocks,
    );
    other.begin(Phase::Train, 1);
    assert_eq!(other.dense_row(&m, r), train1);
    assert_eq!(
        other.episode_key(Phase::Test, 7),
        per.episode_key(Phase::Test, 7)
    );
    // Exact sampling after the row was cached in an earlier episode: sample it in episode 0,
    // then check episode 2's samples against episode 2's distribution.
    let mut rng = seed::rng(&[5]);
    per.begin(Phase::Train, 0);
    for _ in 0..100 {
        per.sample(&m, r, &mut rng);
    }
    per.begin(Phase::Train, 2);
    let dense = per.dense_row(&m, r);
    assert_ne!(dense, train0);
    let (chi2, crit) = chi_square(&dense, || per.sample(&m, r, &mut rng), 200_000);
    assert!(chi2 < crit, "chi2 {chi2:.1}, critical {crit:.1}");
    // With clipped noise too.
    let clipped = EpisodeNoise::new(
        &m,
        Sigma::new(1.0).unwrap(),
        Sign::Clipped,
        11,
        Generator::Blocks,
    );
    clipped.begin(Phase::Test, 3);
    let dense = clipped.dense_row(&m, r);
    assert!(dense.iter().filter(|&&p| p == 0.0).count() > 100);
    let (chi2, crit) = chi_square(&dense, || clipped.sample(&m, r, &mut rng), 200_000);
    assert!(chi2 < crit, "clipped: chi2 {chi2:.1}, critical {crit:.1}");
}

#[test]
fn l_and_g_of_a_seed_face_the_same_draw_per_episode() {
    let target = world("v3", "random", 0.5);
    let l = spec(
        "qlearning-egreedy",
        target.clone(),
        vec![target.clone()],
        "noise-per-episode",
    );
    let g = spec(
        "sarsa-boltzmann",
        world("v3", "random", 0.0),
        vec![target.clone()],
        "noise-per-episode",
    );
    let mut worlds = Worlds::new();
    worlds.prepare(&l).unwrap();
    worlds.prepare(&g).unwrap();
    let of = |s: &RunSpec| {
        worlds
            .episode_noise(
                &target,
                s.noise_seed(),
                s.effective_fidelity(),
                s.noise_generator(),
            )
            .unwrap()
            .unwrap()
    };
    let (nl, ng) = (of(&l), of(&g));
    let m = worlds.mdp(&target).unwrap();
    for (phase, i) in [(Phase::Test, 0), (Phase::Test, 37), (Phase::Train, 5)] {
        nl.begin(phase, i);
        ng.begin(phase, i);
        assert_eq!(nl.dense_row(m, 100), ng.dense_row(m, 100));
    }
    // Seed k + 1 faces other draws.
    let mut l2 = l.clone();
    l2.seed += 1;
    let n2 = of(&l2);
    n2.begin(Phase::Test, 37);
    nl.begin(Phase::Test, 37);
    assert_ne!(nl.dense_row(m, 100), n2.dense_row(m, 100));
    // A noise-free world has none.
    assert!(
        worlds
            .episode_noise(
                &g.train,
                g.noise_seed(),
                g.effective_fidelity(),
                g.noise_generator()
            )
            .unwrap()
            .is_none()
    );
}

// ---------------------------------------------------------------- aliased-ball

#[test]
fn aliased_pong_learners_share_q_across_ball_directions() {
    let m = build("p1", "random");
    let starts = alias_starts(&m);
    // States share entries exactly when their pictures agree; the picture drops dir=.
    let strip = |s: usize| {
        let d = m.game.describe(m.code[s]);
        d[..d.find(" dir=").unwrap()].to_string()
    };
    let mut shared = 0;
    for (s, &start) in starts.iter().enumerate() {
        if m.rows(s).is_empty() {
            continue;
        }
        // The state whose rows the entries are: live states have distinct first rows.
        let c = (0..m.n_states())
            .find(|&c| m.row_start[c] == start && !m.rows(c).is_empty())
            .unwrap();
        assert_eq!(pong_picture(m.code[c]), pong_picture(m.code[s]));
        assert_eq!(strip(c), strip(s));
        shared += (c != s) as usize;
    }
    assert!(shared > 100, "{shared} states share their entries");
    // Training with the aliased keys writes only the shared (first) entries.
    let keys = Keyed { start: &starts };
    let agent: AgentSpec = "qlearning-egreedy".parse().unwrap();
    let world = World {
        mdp: &m,
        noise: None,
    };
    let mut q = vec![0.0; m.n_rows()];
    let mut streams = Streams {
        agent: seed::rng(&[3]),
        env: seed::rng(&[4]),
    };
    for index in 0..50 {
        let ep = Episode {
            world,
            agent: &agent,
            index,
            max_steps: 1000,
        };
        qlearning::train_episode_keyed(&mut q, &ep, &keys, &mut streams, &mut trace(&m));
    }
    let first: std::collections::HashSet<usize> = (0..m.n_states())
        .flat_map(|s| {
            let k = starts[s] as usize;
            k..k + m.rows(s).len()
        })
        .collect();
    assert!(first.len() < m.n_rows());
    for (r, &x) in q.iter().enumerate() {
        if !first.contains(&r) {
            assert_eq!(x, 0.0, "row {r} is aliased to another entry");
        }
    }
    assert!(q.iter().filter(|&&x| x != 0.0).count() > 50);
    // On a target, rows are matched by picture: a state G never met by identity still finds
    // the Q values of its picture.
    let target = build("p1", "following:0.6");
    let by_picture = match_rows_by(&target, &m, pong_picture);
    let by_identity = target.match_rows(&m);
    for s in 0..target.n_states() {
        for r in target.rows(s) {
            if by_identity[r].is_some() {
                assert!(by_picture[r].is_some());
            }
            if let Some(tr) = by_picture[r] {
                let t = m.row_state(tr as usize);
                assert_eq!(pong_picture(m.code[t]), pong_picture(target.code[s]));
                assert_eq!(m.row_action[tr as usize], target.row_action[r]);
            }
        }
    }
}

// ---------------------------------------------------------------- sarsa-test-learning

#[test]
fn test_learning_runs_on_one_target_with_its_own_entries_for_unknown_states() {
    let mut s = acting_spec(Variant::SarsaTestLearning, "sarsa-test-learning");
    s.targets.push(world("v3", "random", 0.1));
    assert_eq!(
        Worlds::new().prepare(&s).unwrap_err(),
        RunError::TestLearningTargets(2)
    );
    // Tests change the training, so the target is part of the identity.
    let a = acting_spec(Variant::SarsaTestLearning, "sarsa-test-learning");
    let mut b = a.clone();
    b.targets = vec![world("v3", "teleporting:0.5", 0.0)];
    assert_ne!(a.identity(), b.identity());
    let exact = acting_spec(Variant::SarsaTestLearning, "exact");
    let mut exact_b = exact.clone();
    exact_b.targets = b.targets.clone();
    assert_eq!(exact.identity(), exact_b.identity());
    let out = run_fresh(&b);
    assert_eq!(out.targets[0].scores.len(), 5);

    // G trained on random, learning on teleporting: matched states use the training rows,
    // each unmatched state gets entries of its own after the training table.
    let (train, target) = (build("v3", "random"), build("v3", "teleporting:0.5"));
    let map = target.match_rows(&train);
    let (starts, extra) = test_learning_starts(&target, train.n_rows(), Some(&map));
    let unmatched: usize = map.iter().filter(|m| m.is_none()).count();
    assert_eq!(extra, unmatched);
    let mut own = std::collections::HashSet::new();
    for (s, &start) in starts.iter().enumerate() {
        for (i, r) in target.rows(s).enumerate() {
            let entry = start as usize + i;
            match map[r] {
                Some(tr) => assert_eq!(entry, tr as usize),
                None => {
                    assert!(entry >= train.n_rows() && entry < train.n_rows() + extra);
                    assert!(own.insert(entry), "entry {entry} used twice");
                }
            }
        }
    }
    // L learning on its own MDP: its own rows.
    let (starts, extra) = test_learning_starts(&train, train.n_rows(), None);
    assert_eq!(extra, 0);
    assert_eq!(starts, train.row_start[..train.n_states()].to_vec());
}

// ---------------------------------------------------------------- cost

#[test]
#[ignore]
fn cost_per_step() {
    let cases: Vec<(&str, RunSpec)> = vec![
        (
            "exact v2 σ0.5 qlearning",
            spec(
                "qlearning-egreedy",
                world("v2", "random", 0.5),
                vec![world("v2", "random", 0.5)],
                "exact",
            ),
        ),
        (
            "jump",
            spec(
                "qlearning-egreedy",
                world("v2", "random", 0.5),
                vec![world("v2", "random", 0.5)],
                "jump",
            ),
        ),
        (
            "signed-noise",
            spec(
                "qlearning-egreedy",
                world("v2", "random", 0.5),
                vec![world("v2", "random", 0.5)],
                "signed-noise",
            ),
        ),
        (
            "noise-per-episode",
            spec(
                "qlearning-egreedy",
                world("v2", "random", 0.5),
                vec![world("v2", "random", 0.5)],
                "noise-per-episode",
            ),
        ),
        (
            "exact v2 σ0 sarsa",
            spec(
                "sarsa-egreedy",
                world("v2", "random", 0.0),
                vec![world("v2", "random", 0.0)],
                "exact",
            ),
        ),
        (
            "sarsa-update",
            spec(
                "sarsa-egreedy",
                world("v2", "random", 0.0),
                vec![world("v2", "random", 0.0)],
                "sarsa-update",
            ),
        ),
        (
            "sarsa-test-learning",
            spec(
                "sarsa-egreedy",
                world("v2", "random", 0.0),
                vec![world("v2", "random", 0.0)],
                "sarsa-test-learning",
            ),
        ),
        (
            "exact p1 σ0 qlearning",
            spec(
                "qlearning-egreedy",
                world("p1", "random", 0.0),
                vec![world("p1", "random", 0.0)],
                "exact",
            ),
        ),
        (
            "aliased-ball",
            spec(
                "qlearning-egreedy",
                world("p1", "random", 0.0),
                vec![world("p1", "random", 0.0)],
                "aliased-ball",
            ),
        ),
    ];
    for (name, mut s) in cases {
        s.protocol = Protocol::default();
        let mut worlds = Worlds::new();
        worlds.prepare(&s).unwrap();
        let (mut el, mut steps) = (0.0, 0);
        for k in 0..3 {
            s.seed = k;
            worlds.prepare(&s).unwrap();
            // The steps only: δ-environments are built by `prepare`, outside the clock.
            let t = std::time::Instant::now();
            steps += run(&s, &worlds).unwrap().steps;
            el += t.elapsed().as_secs_f64();
        }
        println!(
            "COST {name}: {:.1} ns/step over {steps} steps",
            el * 1e9 / steps as f64
        );
    }
}
