//! The lockstep engine gives its scalar reference's results bit for bit, whatever the lane
//! count, the lane a run lands in, or the other runs of its job.

use std::sync::Arc;

use super::sampler::ACTIONS;
use super::*;
use crate::agents::AGENT_NAMES;
use crate::fidelity::{Fidelity, Variant};
use crate::layout::{Layout, builtin};
use crate::run::{Engine, Protocol};
use crate::sigma::Sigma;
use crate::world::WorldSpec;

fn world(layout: &str, dynamics: Option<&str>, sigma: f64) -> WorldSpec {
    let l = Layout::parse(layout, builtin(layout).unwrap()).unwrap();
    WorldSpec::build(&Arc::new(l), dynamics, Sigma::new(sigma).unwrap()).unwrap()
}

fn runs(
    train: &WorldSpec,
    targets: &[WorldSpec],
    agent: &str,
    fidelity: Fidelity,
    seeds: u64,
) -> Vec<RunSpec> {
    (0..seeds)
        .map(|seed| RunSpec {
            train: train.clone(),
            targets: targets.to_vec(),
            agent: agent.parse().unwrap(),
            protocol: Protocol {
                blocks: 3,
                train_episodes_per_block: 4,
                test_episodes: 3,
                max_steps: 70,
            },
            sweep_seed: 11,
            seed,
            fidelity,
            engine: Engine::Lockstep,
            hyper: None,
        })
        .collect()
}

/// Lanes of 8, 3 and 16, and each run alone, against the scalar reference.
fn check(job: &[RunSpec]) {
    let reference = run_job_scalar(job).unwrap();
    let prepared = protocol::Prepared::new(job).unwrap();
    let setups = prepared.setups(job).unwrap();
    let in8 = lanes::run_lanes::<8>(&setups, &|| false).unwrap();
    let in3 = lanes::run_lanes::<3>(&setups, &|| false).unwrap();
    let in16 = lanes::run_lanes::<16>(&setups, &|| false).unwrap();
    for (i, want) in reference.iter().enumerate() {
        let what = format!("run {i} of {} ({})", job[i].train.name(), job[i].agent);
        assert_eq!(&in8[i], want, "8 lanes, {what}");
        assert_eq!(&in3[i], want, "3 lanes, {what}");
        assert_eq!(&in16[i], want, "16 lanes, {what}");
        let alone = run_job(std::slice::from_ref(&job[i]), &|| false)
            .unwrap()
            .unwrap();
        assert_eq!(&alone[0], want, "alone, {what}");
        assert!(want.steps > 0 && want.visited_states.count() > 1);
    }
    // Seeds differ, so do their runs.
    assert_ne!(reference[0].train_returns, reference[1].train_returns);
}

#[test]
fn every_agent_on_every_game_is_its_scalar_reference_noise_free_and_noisy() {
    for (layout, dynamics) in [
        ("v2", Some("random")),
        ("p1", Some("following:0.3")),
        ("b1", None),
    ] {
        let clean = world(layout, dynamics, 0.0);
        let noisy = world(layout, dynamics, 0.5);
        for agent in AGENT_NAMES {
            let mut job = runs(
                &clean,
                &[clean.clone(), noisy.clone()],
                agent,
                Fidelity::EXACT,
                3,
            );
            job.extend(runs(
                &noisy,
                std::slice::from_ref(&noisy),
                agent,
                Fidelity::EXACT,
                3,
            ));
            check(&job);
        }
    }
}

#[test]
fn a_target_with_other_states_is_tested_through_its_matched_slots() {
    // G trained on the random ghost, tested on the teleporting one (SPEC 5.2), whose rows
    // are wider than 4 successors.
    let random = world("v2", Some("random"), 0.0);
    let teleporting = world("v2", Some("teleporting:0.5"), 0.0);
    for agent in ["qlearning-egreedy", "sarsa-boltzmann"] {
        check(&runs(
            &random,
            &[teleporting.clone(), random.clone()],
            agent,
            Fidelity::EXACT,
            3,
        ));
    }
}

#[test]
fn every_covered_variant_is_its_scalar_reference() {
    let pacman = world("v2", Some("random"), 0.5);
    let pong = world("p1", Some("random"), 0.1);
    let cases: [(&WorldSpec, &str, &[Variant]); 7] = [
        (&pacman, "qlearning-boltzmann", &[Variant::Jump]),
        (&pacman, "sarsa-egreedy", &[Variant::SarsaUpdate]),
        (
            &pong,
            "sarsa-boltzmann",
            &[Variant::SarsaUpdate, Variant::AliasedBall],
        ),
        (&pong, "qlearning-egreedy", &[Variant::AliasedBall]),
        (&pacman, "qlearning-egreedy", &[Variant::NoStepCap]),
        (&pacman, "sarsa-boltzmann", &[Variant::NoisePerEpisode]),
        (
            &pong,
            "qlearning-boltzmann",
            &[Variant::SignedNoise, Variant::NoisePerEpisode],
        ),
    ];
    for (w, agent, variants) in cases {
        let fidelity = Fidelity::of(variants);
        assert!(
            !fidelity
                .effective(
                    w.game(),
                    agent.parse::<crate::agents::AgentSpec>().unwrap().algorithm
                )
                .is_exact()
        );
        let clean = w.at_sigma(Sigma::new(0.0).unwrap());
        check(&runs(w, &[w.clone(), clean], agent, fidelity, 3));
    }
}

/// `sarsa-test-learning` (SPEC 8.3): the tests learn by SARSA in the training table, a
/// target state the training MDP lacks in slots of its own; on the same MDP, and on a
/// row-matched target with states of its own (the teleporting ghost), with and without
/// `sarsa-update`.
#[test]
fn learning_tests_are_their_scalar_reference() {
    let random = world("v2", Some("random"), 0.5);
    let teleporting = world("v2", Some("teleporting:0.5"), 0.0);
    for (agent, variants) in [
        ("sarsa-boltzmann", &[Variant::SarsaTestLearning][..]),
        (
            "sarsa-egreedy",
            &[Variant::SarsaTestLearning, Variant::SarsaUpdate][..],
        ),
    ] {
        for target in [&random, &teleporting] {
            let fidelity = Fidelity::of(variants);
            let mut job = runs(&random, std::slice::from_ref(target), agent, fidelity, 3);
            for r in &mut job {
                // Tests long enough to learn what the next block's training meets.
                (r.protocol.blocks, r.protocol.test_episodes) = (6, 8);
            }
            assert_eq!(uncovered(&job[0]), None);
            check(&job);
            // The tests learned: the same runs with greedy tests train alike until the
            // first test, and (in some run) differ after it.
            let prepared = protocol::Prepared::new(&job).unwrap();
            let mut setups = prepared.setups(&job).unwrap();
            // The teleporting ghost reaches states the random one does not: they learn in
            // slots of their own, after the training states' and the 0 and −∞ slots.
            let own = setups[0].q_len - (ACTIONS * setups[0].train_mdp.n_states() + 2);
            assert_eq!(own > 0, std::ptr::eq(target, &teleporting), "{own}");
            let block = job[0].protocol.train_episodes_per_block;
            let mut later_differ = false;
            for setup in &mut setups {
                let learning = protocol::run_scalar(setup);
                setup.targets[0].learn = None;
                let greedy = protocol::run_scalar(setup);
                assert_eq!(
                    learning.train_returns[..block],
                    greedy.train_returns[..block]
                );
                assert_ne!(learning.targets, greedy.targets);
                later_differ |= learning.train_returns[block..] != greedy.train_returns[block..];
            }
            assert!(later_differ, "{agent} on {}", target.name());
        }
    }
}

#[test]
fn what_the_engine_does_not_cover_is_named() {
    let w = world("v2", Some("random"), 0.0);
    let mut spec = runs(
        &w,
        std::slice::from_ref(&w),
        "sarsa-egreedy",
        Fidelity::EXACT,
        1,
    )
    .remove(0);
    assert_eq!(uncovered(&spec), None);
    spec.fidelity = Fidelity::of(&[Variant::SarsaTestLearning]);
    assert_eq!(uncovered(&spec), None);
    spec.agent = "dqn-egreedy".parse().unwrap();
    assert_eq!(uncovered(&spec), Some("a DQN agent"));
}

#[test]
fn a_job_told_to_stop_returns_none() {
    let w = world("b1", None, 0.0);
    let job = runs(
        &w,
        std::slice::from_ref(&w),
        "qlearning-boltzmann",
        Fidelity::EXACT,
        2,
    );
    assert_eq!(run_job(&job, &|| true).unwrap(), None);
}

/// The rule of [`Engine::of`]: a job's lockstep runs go to the lanes, a sequential one to
/// the sequential engine, each result in its place; the engine enters a run's identity only
/// when it is the lockstep one.
#[test]
fn a_job_sends_each_run_to_its_engine() {
    let w = world("v2", Some("random"), 0.5);
    let mut job = runs(
        &w,
        std::slice::from_ref(&w),
        "sarsa-egreedy",
        Fidelity::EXACT,
        3,
    );
    let mut sequential = job[1].clone();
    sequential.engine = Engine::Sequential;
    job.insert(1, sequential.clone());
    assert_eq!(Engine::of(&job[0]), Engine::Lockstep);
    assert_eq!(Engine::of(&job[1]), Engine::Sequential);
    let results = crate::run::run_tabular_job(&job, &|| false)
        .unwrap()
        .unwrap();
    let lanes = run_job_scalar(&[job[0].clone(), job[2].clone(), job[3].clone()]).unwrap();
    assert_eq!((&results[0], &results[2..]), (&lanes[0], &lanes[1..]));
    let today = crate::run::run_tabular_job(std::slice::from_ref(&sequential), &|| false)
        .unwrap()
        .unwrap();
    assert_eq!(results[1], today[0]);
    // The same seed on the two engines: two runs, two identities.
    assert_ne!(job[2].identity(), sequential.identity());
    assert_ne!(results[1], results[2]);
}
