//! `indoor`: the user-facing command line of the Indoor-Training Effect engine.
//!
//! Every failure the user can cause (a bad layout, dynamics, σ, an unwritable directory) is
//! reported as one line `error: ...` on stderr with [`Exit::BadInput`]; clap's usage errors
//! exit with the same status. A failure of the medium (disk full, quota, an I/O error: see
//! [`indoor_core::exit::is_io_failure`]) is [`Exit::Io`] instead. The exit statuses are the table
//! of [`indoor_core::exit`].

use std::io::Write;
use std::process::ExitCode;

use clap::Parser;

use indoor_coordinator::commands::{self, Command};
use indoor_core::exit::Exit;

#[derive(Debug, Parser)]
#[command(
    name = "indoor",
    version,
    about = "The Indoor-Training Effect: explicit-MDP games, noise injection, experiments",
    propagate_version = true
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    indoor_bus::quiet_iceoryx2_logs();
    match commands::execute(&cli.command) {
        Ok(exit) => exit.into(),
        // `indoor ... | head` closing the pipe early is not an error of ours.
        Err(e) if is_broken_pipe(&e) => Exit::Success.into(),
        Err(e) => {
            let message = one_line(&e);
            let _ = writeln!(std::io::stderr(), "error: {message}");
            if is_io_failure(&e) {
                Exit::Io.into()
            } else {
                Exit::BadInput.into()
            }
        }
    }
}

/// The error and its causes on one line, "what: why", as `{:#}` joins them, but without a
/// cause whose text the message before already holds (errors that show their source in their
/// own message, as SQLite's and the store's do, would otherwise say it two or three times).
fn one_line(e: &anyhow::Error) -> String {
    let mut message = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if message.contains(&text) {
            continue;
        }
        if !message.is_empty() {
            message.push_str(": ");
        }
        message.push_str(&text);
    }
    message.replace('\n', " ")
}

/// Whether the error's cause is the medium failing (the disk filled up, a quota, an I/O
/// error), from `std::io` or from SQLite (which reports a full disk as `SQLITE_FULL`).
fn is_io_failure(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(indoor_core::exit::is_io_failure)
            || indoor_store::is_sqlite_io_failure(c)
    })
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
