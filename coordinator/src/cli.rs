//! The command-line grammar (clap derive).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "indoor",
    version,
    about = "The Indoor-Training Effect: explicit-MDP games, noise injection, experiments",
    propagate_version = true
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Build the explicit MDP of a game variant and solve it: counts, build time, V*, R*.
    Mdp(MdpArgs),
    /// Write an MDP (states, transition table, metadata) as CSV + JSON files.
    Export(ExportArgs),
    /// List the built-in layouts with their game and size.
    Layouts,
    /// Train seeds of one agent type in-process and print their final test scores.
    Train(crate::train::TrainArgs),
    /// Show what a sweep file expands to (comparisons, runs, jobs) and an estimated time.
    Plan(crate::plan_cmd::PlanArgs),
    /// Run a sweep: a coordinator and N worker processes; resumes where an earlier run
    /// stopped. Ends by writing the report.
    Run(crate::sweep_cmd::RunArgs),
    /// Show a sweep's progress from its store (while it runs or after).
    Status(crate::sweep_cmd::StatusArgs),
    /// One hash over all results of a store, in canonical order (its last line).
    Digest(crate::sweep_cmd::StoreArgs),
    /// Write the browsable report (HTML, CSV, JSON) of a sweep's store.
    Report(crate::report_cmd::ReportArgs),
    /// Measure performance.
    #[command(subcommand)]
    Bench(BenchCommand),
}

/// Which MDP: a layout, its dynamics and optionally a δ-environment.
#[derive(Debug, Args, Clone)]
pub struct ModelArgs {
    /// A built-in layout name (see `indoor layouts`) or a path to a .lay file.
    #[arg(value_name = "LAYOUT")]
    pub layout: String,
    /// The ghost or computer paddle: random, directional:P, teleporting:P (PacMan),
    /// following:P (Pong), deterministic (Breakout). Default: random, or deterministic for
    /// Breakout.
    #[arg(long, value_name = "SPEC")]
    pub dynamics: Option<String>,
    /// Noise level σ of the δ-environment (standard deviation of δ). 0 or absent: no noise.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub sigma: Option<f64>,
    /// Seed of the δ draw (with --sigma).
    #[arg(long, value_name = "K", requires = "sigma")]
    pub seed: Option<u64>,
}

#[derive(Debug, Args)]
pub struct MdpArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Step cap of the undiscounted return R* (the episode's max_steps).
    #[arg(long, value_name = "STEPS", default_value_t = 1000)]
    pub horizon: usize,
    /// Print one JSON object instead of the readable summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Directory to write states.csv, transitions.csv and meta.json into (created if needed).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Largest noisy (dense) table to write, in entries (rows × states).
    #[arg(long, value_name = "N", default_value_t = crate::export::DEFAULT_MAX_DENSE)]
    pub max_entries: u64,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Model timings: enumeration per MDP, δ-environment build rate, noisy step cost.
    Model(BenchModelArgs),
    /// Agent steps per second for each agent type on v2, p2, b2, noise-free and at σ = 0.5.
    Train(crate::bench_run::BenchTrainArgs),
    /// A sweep through the workers and the same jobs in-process: wall times and ratio.
    Sweep(crate::bench_run::BenchSweepArgs),
}

#[derive(Debug, Args)]
pub struct BenchModelArgs {
    /// Fewer repetitions and samples (a smoke run; the figures are rougher).
    #[arg(long)]
    pub quick: bool,
}
