//! Prints `indoor_dqn::bench` for 1, 10 and 50 batched seeds: `cargo run -p indoor-dqn
//! --release --example bench [layout] [ticks]`.

fn main() {
    let mut args = std::env::args().skip(1);
    let layout = args.next().unwrap_or_else(|| "v2".into());
    let ticks = args
        .next()
        .map_or(20, |t| t.parse().expect("ticks: a number"));
    match indoor_dqn::bench(&[&layout], &[1, 10, 50], ticks) {
        Ok(report) => {
            let p = report.peak;
            println!(
                "{}; peak {:.1} GFLOP/s ({} threads, {}³)",
                report.network, p.gflops, p.threads, p.size
            );
            for r in report.rows {
                println!(
                    "{layout} seeds {:>2}: {:7.1} agent steps/s, {:5.1} GFLOP/s ({:.0} % of peak); network {:.1} %, replay {:.2} %, env {:.3} %",
                    r.seeds,
                    r.steps_per_second,
                    r.gflops,
                    100.0 * r.peak_share,
                    100.0 * r.network_share,
                    100.0 * r.replay_share,
                    100.0 * r.env_share
                );
            }
        }
        Err(e) => {
            eprintln!("bench: {e}");
            std::process::exit(1);
        }
    }
}
