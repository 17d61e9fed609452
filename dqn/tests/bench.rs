//! The throughput bench returns consistent figures (run with --nocapture to see them).

#[test]
fn bench_measures_throughput_and_time_shares() {
    let report = indoor_dqn::bench("v3", &[1, 4], 60).unwrap();
    assert_eq!(report.rows.len(), 2);
    for row in &report.rows {
        let shares = row.network_share + row.replay_share + row.env_share;
        assert!((shares - 1.0).abs() < 1e-9, "{row:?}");
        assert!(
            row.steps_per_second > 0.0 && row.network_share > row.env_share,
            "{row:?}"
        );
        println!("{row:?}");
    }
}
