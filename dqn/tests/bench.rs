//! The throughput bench returns consistent figures (run with --nocapture to see them),
//! and its bytes per seed are those of the buffers.

use indoor_dqn::net::{flops_per_agent_step, parameter_count};
use indoor_dqn::obs::Grid;
use indoor_dqn::replay::{Replay, Transition};

#[test]
fn bench_measures_throughput_and_time_shares() {
    let report = indoor_dqn::bench(&["v3"], &[1, 4], 30).unwrap();
    assert_eq!(report.rows.len(), 2);
    assert!(report.peak.gflops > 0.0 && report.peak.threads >= 1);
    let flops = flops_per_agent_step(
        Grid {
            height: 7,
            width: 7,
        },
        32,
    );
    for row in &report.rows {
        let shares = row.network_share + row.replay_share + row.env_share;
        assert!((shares - 1.0).abs() < 1e-9, "{row:?}");
        assert!(
            row.steps_per_second > 0.0 && row.network_share > row.env_share,
            "{row:?}"
        );
        // Every measured tick takes one gradient step per seed.
        assert_eq!(row.adam_steps_per_second, row.steps_per_second, "{row:?}");
        let per_seed = row.steps_per_second / row.seeds as f64;
        assert!(
            (row.steps_per_second_per_seed - per_seed).abs() < 1e-9,
            "{row:?}"
        );
        assert!(
            (row.gflops - flops * row.steps_per_second / 1e9).abs() < 1e-9,
            "{row:?}"
        );
        assert!((row.peak_share - row.gflops / report.peak.gflops).abs() < 1e-12);
        check_memory_of_v3(&row.memory);
        println!("{row:?}");
    }
}

/// The bytes per seed on v3 (7×7, 4 channels: 196 floats an observation) at SPEC 7's
/// minibatch (32) and replay capacity (100,000), counted here from the buffers' shapes.
fn check_memory_of_v3(m: &indoor_dqn::Memory) {
    let grid = Grid {
        height: 7,
        width: 7,
    };
    let (f32s, batch, cells) = (4, 32, 49);
    assert_eq!(m.replay_at_capacity, 16 * 100_000);
    let net = m.network.expect("the native network is in memory");
    let params = parameter_count(grid) * f32s;
    assert_eq!(parameter_count(grid), 407_924);
    assert_eq!(
        (net.weights, net.target, net.gradient),
        (params, params, params)
    );
    assert_eq!(net.adam_moments, 2 * params);
    // A forward pass per row: im2col of the input (9·4) and of conv1 (9·16), conv1 (16),
    // conv2 (32) per cell; dense (256) and Q (4). Two passes (online, target; the backward
    // pass reuses the target's) at the minibatch size, and the targets y.
    let pass = cells * (36 + 16 + 144 + 32) + 256 + 4;
    assert_eq!(net.activations, (2 * batch * pass + batch) * f32s);
    assert_eq!(net.activations, 2_926_720);
    // o(s) and o(s') of the minibatch, its actions (1 byte), rewards, discounts and legal
    // masks (4 floats), the acting observation and Q values.
    let minibatch =
        2 * batch * 196 * f32s + batch + 2 * batch * f32s + batch * 16 + 196 * f32s + 16;
    assert_eq!(m.minibatch, minibatch);
    assert!(m.trace > 0);
    assert_eq!(
        m.per_seed,
        m.replay_at_capacity + net.total() + m.minibatch + m.trace
    );
    assert_eq!(
        net.total(),
        net.weights + net.target + net.adam_moments + net.gradient + net.activations
    );
    assert!(m.shared > 0);
}

/// The replay memory's allocation ends at its capacity, not at the next power of two (a
/// Vec's own doubling took 100,000 transitions to 131,072: 2,097,152 bytes).
#[test]
fn replay_memory_allocates_exactly_its_capacity() {
    for capacity in [1, 300, 65_536, 100_000, 150_001] {
        let mut replay = Replay::new(capacity);
        for i in 0..capacity + 7 {
            replay.push(Transition {
                s: i as u32,
                action: 0,
                reward: 0.0,
                next: 0,
                terminal: false,
            });
        }
        assert_eq!(replay.len(), capacity);
        assert_eq!(replay.allocated_bytes(), replay.bytes_at_capacity());
        assert_eq!(replay.bytes_at_capacity(), 16 * capacity);
    }
}

/// The count written out for 7×7 (SPEC 7's shapes, minibatch 32): forward of one
/// observation 49·36·16 + 49·144·32 + 1568·256 + 256·4 multiply-adds.
#[test]
fn flop_count_of_the_7x7_network() {
    let forward = 2.0 * (49.0 * 36.0 * 16.0 + 49.0 * 144.0 * 32.0 + 1568.0 * 256.0 + 256.0 * 4.0);
    let conv1 = 2.0 * 49.0 * 36.0 * 16.0;
    let step = forward + 32.0 * (2.0 * forward + 2.0 * forward - conv1);
    assert_eq!(
        flops_per_agent_step(
            Grid {
                height: 7,
                width: 7
            },
            32
        ),
        step
    );
    assert_eq!(step, 167_557_248.0);
}
