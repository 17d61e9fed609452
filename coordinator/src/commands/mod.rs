//! One file a command, its clap arguments beside its code. A command reads its arguments, calls
//! the mechanisms (`model`, `sweep`, `store`, `report`) and prints; it returns the exit status
//! ([`indoor_core::exit`]) or an error, which `main` prints as one line and turns into
//! [`Exit::BadInput`].

/// `println!` that hands a failed write back to the caller instead of panicking: a reader that
/// closes the pipe early (`indoor status | head -0`) is then an `io::ErrorKind::BrokenPipe`
/// error, which `main` treats as success.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout(), $($arg)*)?;
    }};
}

pub mod bench;
pub mod clean;
pub mod digest;
pub mod export;
pub mod layouts;
pub mod mdp;
pub mod merge;
pub mod plan;
pub mod report;
pub mod run;
pub mod slurm;
pub mod status;
pub mod train;

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::{Args, Subcommand};

use indoor_core::exit::Exit;

use crate::sweep::config::{DEFAULT_SWEEP, load_sweep};

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Build the explicit MDP of a game variant and solve it: counts, build time, V*, R*.
    Mdp(mdp::MdpArgs),
    /// Write an MDP (states, transition table, metadata) as CSV + JSON files.
    Export(export::ExportArgs),
    /// List the built-in layouts with their game and size.
    Layouts,
    /// Train seeds of one agent type in-process and print their final test scores.
    Train(train::TrainArgs),
    /// Show what a sweep file expands to (comparisons, runs, jobs) and an estimated time.
    Plan(plan::PlanArgs),
    /// Run a sweep: a coordinator and N worker processes; resumes where an earlier run
    /// stopped. Ends by writing the report.
    Run(run::RunArgs),
    /// Show a sweep's progress from its store (while it runs or after).
    Status(status::StatusArgs),
    /// One hash over all results of a store, in canonical order (its last line).
    Digest(StoreArgs),
    /// Write the browsable report (HTML, CSV, JSON) of a sweep's store.
    Report(report::ReportArgs),
    /// Merge the stores of a sweep's shards (`run --shard I/N`) into one store.
    Merge(merge::MergeArgs),
    /// Remove the iceoryx2 files of sweeps on this machine whose processes are all gone.
    Clean(clean::CleanArgs),
    /// Run a sweep on a Slurm cluster: one array task per shard, then a merge.
    #[command(subcommand)]
    Slurm(slurm::SlurmCommand),
    /// Measure performance.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// Runs a command.
pub fn execute(command: &Command) -> Result<Exit> {
    let done = |r: Result<()>| r.map(|()| Exit::Success);
    match command {
        Command::Mdp(args) => done(mdp::execute(args)),
        Command::Export(args) => done(export::execute(args)),
        Command::Layouts => done(layouts::execute()),
        Command::Train(args) => done(train::execute(args)),
        Command::Plan(args) => done(plan::execute(args)),
        Command::Run(args) => run::execute(args),
        Command::Status(args) => done(status::execute(args)),
        Command::Digest(args) => done(digest::execute(args)),
        Command::Report(args) => done(report::execute(args)),
        Command::Merge(args) => merge::execute(args),
        Command::Clean(args) => done(clean::execute(args)),
        Command::Slurm(command) => slurm::execute(command),
        Command::Bench(command) => done(bench::execute(command)),
    }
}

/// The store argument of the commands that read a store.
#[derive(Debug, Args)]
pub struct StoreArgs {
    /// The sweep's store (default: the store of configs/quick.toml).
    #[arg(value_name = "STORE")]
    pub store: Option<PathBuf>,
}

impl StoreArgs {
    /// The store named, or the default sweep's.
    pub fn path(&self) -> Result<PathBuf> {
        match &self.store {
            Some(p) => Ok(p.clone()),
            None => Ok(PathBuf::from(
                load_sweep(Path::new(DEFAULT_SWEEP), &[])?.sweep.store,
            )),
        }
    }
}
