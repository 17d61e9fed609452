//! `indoor-worker`: pulls jobs from a sweep's coordinator over iceoryx2 and returns results.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;

use indoor_worker::bus::{BusError, WorkerBus, WorkerOptions};

/// A sweep worker: connects to the coordinator of `--sweep`, pulls jobs until told to stop.
#[derive(Debug, Parser)]
#[command(name = "indoor-worker", version)]
struct Args {
    /// The sweep to work for (the id the coordinator was started with).
    #[arg(long)]
    sweep: String,
    /// This worker's id, unique within the sweep [default: pid<process id>].
    #[arg(long)]
    worker_id: Option<String>,
    /// Seconds to wait for the coordinator to appear.
    #[arg(long, default_value_t = 30.0)]
    connect_timeout: f64,
    /// Seconds to sleep after a `Wait` answer before asking again (a coordinator wake-up ends
    /// the sleep early).
    #[arg(long, default_value_t = 1.0)]
    wait: f64,
    /// Demo/test only: milliseconds each job takes.
    #[arg(long, default_value_t = 0, hide = true)]
    demo_delay_ms: u64,
    /// Test only: the protocol version to claim in requests.
    #[arg(long, default_value_t = indoor::protocol::PROTOCOL_VERSION, hide = true)]
    demo_wire_version: u32,
}

/// Exit codes.
const EXIT_COORDINATOR_GONE: u8 = 2;
const EXIT_REFUSED: u8 = 3;
const EXIT_INTERRUPTED: u8 = 130;

fn main() -> ExitCode {
    let args = Args::parse();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let worker_id = args
        .worker_id
        .clone()
        .unwrap_or_else(|| format!("pid{}", std::process::id()));
    let options = WorkerOptions {
        connect_timeout: Duration::from_secs_f64(args.connect_timeout),
        wire_version: args.demo_wire_version,
        ..WorkerOptions::default()
    };
    let result = WorkerBus::connect(&args.sweep, &worker_id, &options).and_then(|bus| {
        // Placeholder job runner until the sweep's job types land: the result of a job is its
        // bytes reversed.
        let delay = Duration::from_millis(args.demo_delay_ms);
        bus.run(Duration::from_secs_f64(args.wait), |job, bus| {
            let until = Instant::now() + delay;
            while Instant::now() < until && bus.termination_signals() == 0 {
                std::thread::sleep(Duration::from_millis(5).min(delay));
            }
            job.iter().rev().copied().collect()
        })
    });
    match result {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("indoor-worker {worker_id}: {e}");
            ExitCode::from(match e {
                BusError::NoCoordinator { .. } | BusError::CoordinatorGone { .. } => {
                    EXIT_COORDINATOR_GONE
                }
                BusError::Refused { .. } | BusError::Protocol(_) => EXIT_REFUSED,
                BusError::Interrupted => EXIT_INTERRUPTED,
                _ => 1,
            })
        }
    }
}
