//! `indoor`: the user-facing command line of the Indoor-Training Effect engine.
//!
//! Every failure the user can cause (a bad layout, dynamics, σ, an unwritable directory) is
//! reported as one line `error: ...` on stderr with exit status 2; clap's usage errors exit
//! with 2 as well.

mod bench;
mod bench_run;
mod cli;
mod config;
mod dispatch;
mod export;
mod model;
mod plan_cmd;
mod progress;
mod report_cmd;
mod store;
mod sweep_cmd;
mod train;

use std::io::Write;
use std::process::ExitCode;

use clap::Parser;

use cli::{BenchCommand, Cli, Command};

fn main() -> ExitCode {
    let cli = Cli::parse();
    indoor_bus::quiet_iceoryx2_logs();
    let result = match cli.command {
        Command::Mdp(args) => model::mdp_command(&args),
        Command::Export(args) => export::export_command(&args),
        Command::Layouts => model::layouts_command(),
        Command::Train(args) => train::train_command(&args),
        Command::Plan(args) => plan_cmd::plan_command(&args),
        Command::Run(args) => sweep_cmd::run_command(&args),
        Command::Status(args) => sweep_cmd::status_command(&args),
        Command::Digest(args) => sweep_cmd::digest_command(&args),
        Command::Report(args) => report_cmd::report_command(&args),
        Command::Bench(BenchCommand::Model(args)) => bench::bench_model(&args),
        Command::Bench(BenchCommand::Train(args)) => bench_run::bench_train(&args),
        Command::Bench(BenchCommand::Sweep(args)) => bench_run::bench_sweep(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // `indoor ... | head` closing the pipe early is not an error of ours.
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<sweep_cmd::ExitWith>().is_some() => {
            let exit = e
                .downcast_ref::<sweep_cmd::ExitWith>()
                .expect("just checked");
            let _ = writeln!(std::io::stderr(), "{}", exit.1);
            ExitCode::from(exit.0)
        }
        Err(e) => {
            // `{:#}` joins the context chain on one line: "what: why".
            let message = format!("{e:#}").replace('\n', " ");
            let _ = writeln!(std::io::stderr(), "error: {message}");
            ExitCode::from(2)
        }
    }
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
