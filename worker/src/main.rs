//! `indoor-worker`: pulls jobs from a sweep's coordinator over iceoryx2 and returns results.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;

use indoor_bus::{
    BusError, PROTOCOL_VERSION, WorkerBus, WorkerOptions, decode_payload, encode_payload,
};
use indoor_core::exit::Exit;
use indoor_core::plan::{Job, JobOutcome};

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
    #[arg(long, default_value_t = 30.0, value_parser = seconds)]
    connect_timeout: f64,
    /// Seconds to sleep after a `Wait` answer before asking again (a coordinator wake-up ends
    /// the sleep early).
    #[arg(long, default_value_t = 1.0, value_parser = seconds)]
    wait: f64,
    /// Transport tests only: answer every job with its bytes reversed (no training).
    #[arg(long, hide = true)]
    demo_echo: bool,
    /// Transport tests only: milliseconds each echoed job takes.
    #[arg(long, default_value_t = 0, hide = true)]
    demo_delay_ms: u64,
    /// Test only: a job holding a run of this seed fails with an injected error.
    #[arg(long, hide = true)]
    test_fail_seed: Option<u64>,
    /// Test only: a job holding a run of this seed hangs (until a second signal), sending no
    /// heartbeats.
    #[arg(long, hide = true)]
    test_hang_seed: Option<u64>,
    /// Test only: spoil the first result sent: `garbage` (random bytes) or `truncated` (cut
    /// in half); the coordinator must refuse it and requeue the job.
    #[arg(long, hide = true)]
    test_spoil_first_result: Option<String>,
    /// Test only: the protocol version to claim in requests.
    #[arg(long, default_value_t = PROTOCOL_VERSION, hide = true)]
    demo_wire_version: u32,
    /// Test only: the lockstep engine version to claim in job outcomes (a stale binary).
    #[arg(long, default_value = indoor_core::run::lockstep::ENGINE_VERSION, hide = true)]
    test_engine_version: String,
}

fn main() -> ExitCode {
    let args = Args::parse();
    indoor_bus::quiet_iceoryx2_logs();
    let worker_id = args
        .worker_id
        .clone()
        .unwrap_or_else(|| format!("pid{}", std::process::id()));
    let options = WorkerOptions {
        connect_timeout: Duration::from_secs_f64(args.connect_timeout),
        wire_version: args.demo_wire_version,
        ..WorkerOptions::default()
    };
    // The bus (and its node) is gone when this returns, also after a panic; the files of a
    // sweep left with no node are then removed here (iceoryx2 would keep the namespace's
    // management segment forever).
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        WorkerBus::connect(&args.sweep, &worker_id, &options)
            .and_then(|bus| work(&bus, &args, Duration::from_secs_f64(args.wait)))
    }));
    if !matches!(&result, Ok(Err(BusError::Id(_)))) {
        let _ = indoor_bus::release_sweep_files(&args.sweep);
    }
    match result {
        Ok(Ok(())) => Exit::Success.into(),
        Ok(Err(e)) => {
            eprintln!("indoor-worker {worker_id}: {e}");
            exit_status(&e).into()
        }
        // The panic message is printed already; exit as a panic does (101).
        Err(panic) => std::panic::resume_unwind(panic),
    }
}

/// A number of seconds: finite, from 0 to a day (a `Duration` of NaN, a negative or a huge
/// number would panic).
fn seconds(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(s) if (0.0..=86_400.0).contains(&s) => Ok(s),
        _ => Err(format!("expected seconds from 0 to 86400, got {text:?}")),
    }
}

/// The exit status of a bus error (the table of [`indoor_core::exit`]).
fn exit_status(e: &BusError) -> Exit {
    match e {
        BusError::NoCoordinator { .. } | BusError::CoordinatorGone { .. } => Exit::NoCoordinator,
        BusError::Refused { .. } | BusError::Protocol(_) => Exit::Refused,
        BusError::Interrupted => Exit::Interrupted,
        BusError::Id(_) => Exit::BadInput,
        BusError::CoordinatorAlreadyRunning { .. } | BusError::Encode(_) | BusError::Ipc { .. } => {
            Exit::Transport
        }
    }
}

/// Pulls jobs until the coordinator says shut down ([`WorkerBus::run`] is the loop and handles
/// the signals: the first lets the job in hand finish and be delivered, a second abandons it).
fn work(bus: &WorkerBus, args: &Args, wait: Duration) -> Result<(), BusError> {
    let mut spoil = args.test_spoil_first_result.clone();
    bus.run(wait, |bytes, bus| {
        if args.demo_echo {
            return Some(echo(bytes, bus, args.demo_delay_ms));
        }
        let outcome = execute(bytes, bus, args)?;
        Some(match spoil.take().as_deref() {
            None => outcome,
            Some("truncated") => outcome[..outcome.len() / 2].to_vec(),
            Some(_) => (0..outcome.len().min(64))
                .map(|i| (i * 37 % 251) as u8)
                .collect(),
        })
    })?;
    Ok(())
}

/// Runs one job; the encoded outcome, or None if a second signal or a failed heartbeat
/// stopped it.
fn execute(bytes: &[u8], bus: &WorkerBus, args: &Args) -> Option<Vec<u8>> {
    let start = Instant::now();
    let (job_id, results) = match decode_payload::<Job>("job", bytes) {
        Err(e) => (
            String::new(),
            Err(format!("the worker could not decode the job: {e}")),
        ),
        Ok(job) => {
            let has_seed = |k: Option<u64>| k.is_some_and(|k| job.runs.iter().any(|r| r.seed == k));
            // Polled between runs (tabular jobs) and every 256 ticks (DQN): it sends the
            // job's heartbeats when they are due (`keep_alive` throttles them to the job's
            // interval). One run takes at most tens of seconds, so a heartbeat is late by
            // that much at worst: far within the default lease of 900 s (heartbeats every
            // 30 s), and the lease of a long job is renewed on time. It stops the job on a
            // second signal, or when a heartbeat failed (the coordinator is gone or refused
            // it).
            let stop = || !bus.keep_alive(&job.id) || bus.termination_signals() >= 2;
            let results = if has_seed(args.test_fail_seed) {
                Err("injected failure (--test-fail-seed)".to_string())
            } else if has_seed(args.test_hang_seed) {
                // A hung worker: no heartbeats, so its lease runs out.
                while bus.termination_signals() < 2 {
                    std::thread::sleep(Duration::from_millis(20));
                }
                return None;
            } else {
                match indoor_runner::run_job(&job.runs, &stop) {
                    Ok(Some(results)) => Ok(results),
                    Ok(None) => return None,
                    Err(e) => Err(e.to_string()),
                }
            };
            (job.id, results)
        }
    };
    let outcome = JobOutcome {
        job_id,
        results,
        seconds: start.elapsed().as_secs_f64(),
        engine_version: args.test_engine_version.clone(),
    };
    Some(encode_payload("job outcome", &outcome).expect("a job outcome always encodes"))
}

/// The transport tests' job: the payload reversed, after a delay (cut short by a signal).
fn echo(bytes: &[u8], bus: &WorkerBus, delay_ms: u64) -> Vec<u8> {
    let until = Instant::now() + Duration::from_millis(delay_ms);
    while Instant::now() < until && bus.termination_signals() == 0 {
        std::thread::sleep(
            Duration::from_millis(5).min(until.saturating_duration_since(Instant::now())),
        );
    }
    bytes.iter().rev().copied().collect()
}
