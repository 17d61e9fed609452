//! `indoor mdp LAYOUT`: build one MDP (optionally a δ-environment of it) and solve it: counts,
//! build time, the optimal discounted value V* and the optimal undiscounted return R*.

use std::io::Write;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use serde::Serialize;

use indoor_core::agents::DEFAULT_GAMMA;
use indoor_core::dp;
use indoor_core::games::StateKind;
use indoor_core::layout::GameKind;

use crate::model::{ModelArgs, build, noise_digest};

/// Convergence tolerance of value iteration.
const TOLERANCE: f64 = 1e-9;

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

/// What `indoor mdp --json` prints.
#[derive(Debug, Serialize)]
struct MdpReport {
    game: GameKind,
    layout: String,
    width: usize,
    height: usize,
    dynamics: String,
    /// The variants that acted on the model (`exact`: none).
    fidelity: String,
    sigma: f64,
    seed: u64,
    noise_digest: Option<String>,
    mdp_identity: String,
    states: usize,
    terminal_win: usize,
    terminal_lose: usize,
    rows: usize,
    nonzeros: usize,
    build_seconds: f64,
    noise_seconds: f64,
    gamma: f64,
    v_star_discounted: f64,
    discounted_sweeps: usize,
    horizon: usize,
    return_star: f64,
    undiscounted_sweeps: usize,
    dp_seconds: f64,
    start_state: String,
}

pub fn execute(args: &MdpArgs) -> Result<()> {
    let b = build(&args.model)?;
    let m = &b.mdp;
    let started = Instant::now();
    let disc = dp::discounted(m, b.env.as_ref(), DEFAULT_GAMMA, TOLERANCE);
    let undisc = dp::undiscounted(m, b.env.as_ref(), args.horizon);
    let dp_seconds = started.elapsed().as_secs_f64();
    let report = MdpReport {
        game: m.game_kind(),
        layout: b.layout.name.clone(),
        width: b.layout.width,
        height: b.layout.height,
        dynamics: m.dynamics.to_string(),
        fidelity: b.fidelity.to_string(),
        sigma: b.sigma.get(),
        seed: b.seed,
        noise_digest: b.env.as_ref().map(|env| noise_digest(m, env)),
        mdp_identity: format!("{:016x}", m.identity),
        states: m.n_states(),
        terminal_win: m.count(StateKind::Win),
        terminal_lose: m.count(StateKind::Lose),
        rows: m.n_rows(),
        nonzeros: m.n_entries(),
        build_seconds: b.build_seconds,
        noise_seconds: b.noise_seconds,
        gamma: DEFAULT_GAMMA,
        v_star_discounted: disc.v[0],
        discounted_sweeps: disc.iterations,
        horizon: args.horizon,
        return_star: undisc.v[0],
        undiscounted_sweeps: undisc.iterations,
        dp_seconds,
        start_state: m.game.describe(m.code[0]),
    };
    let mut out = std::io::stdout().lock();
    if args.json {
        serde_json::to_writer(&mut out, &report)?;
        writeln!(out)?;
        return Ok(());
    }
    let r = &report;
    let noise = match &r.noise_digest {
        None => "none (sigma 0)".to_string(),
        Some(d) => format!(
            "sigma {}, seed {} (digest {d}, drawn in {})",
            r.sigma,
            r.seed,
            millis(r.noise_seconds)
        ),
    };
    let live = r.states - r.terminal_win - r.terminal_lose;
    writeln!(out, "game         {}", r.game)?;
    writeln!(
        out,
        "layout       {} ({} x {})",
        r.layout, r.width, r.height
    )?;
    writeln!(out, "dynamics     {}", r.dynamics)?;
    if r.fidelity != "exact" {
        writeln!(out, "fidelity     {}", r.fidelity)?;
    }
    writeln!(out, "noise        {noise}")?;
    writeln!(
        out,
        "states       {} ({live} live, {} win, {} lose)",
        r.states, r.terminal_win, r.terminal_lose
    )?;
    writeln!(out, "rows         {} (state, action) pairs", r.rows)?;
    writeln!(
        out,
        "non-zeros    {} standard transition entries",
        r.nonzeros
    )?;
    writeln!(out, "build time   {}", millis(r.build_seconds))?;
    writeln!(
        out,
        "V* start     {:.6}  (discounted, gamma {}, {} sweeps)",
        r.v_star_discounted, r.gamma, r.discounted_sweeps
    )?;
    writeln!(
        out,
        "R* start     {:.6}  (undiscounted, at most {} steps, {} sweeps)",
        r.return_star, r.horizon, r.undiscounted_sweeps
    )?;
    writeln!(out, "DP time      {}", millis(r.dp_seconds))?;
    writeln!(out, "start state  {}", r.start_state)?;
    Ok(())
}

pub fn millis(seconds: f64) -> String {
    format!("{:.3} ms", seconds * 1e3)
}
