//! The throughput bench returns consistent figures (run with --nocapture to see them).

use indoor_dqn::net::flops_per_agent_step;
use indoor_dqn::obs::Grid;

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
        println!("{row:?}");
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
