//! Loading layouts, building MDPs and δ-environments from command-line arguments, and the
//! `indoor mdp` and `indoor layouts` commands.

use std::fs;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use serde::Serialize;

use indoor::dp;
use indoor::games::{Dynamics, GameError, StateKind};
use indoor::layout::{BUILTIN, GameKind, Layout, LayoutError, builtin};
use indoor::mdp::Mdp;
use indoor::noise::DeltaEnv;
use indoor::seed::stable_hash;

use crate::cli::{MdpArgs, ModelArgs};

/// Discount factor of the agents (SPEC 5.3) and the value-iteration tolerance.
pub const GAMMA: f64 = 0.9;
pub const TOLERANCE: f64 = 1e-9;
/// Rows whose δ values enter the noise digest.
pub const DIGEST_ROWS: usize = 8;

/// "bad.lay:3:5: malformed layout: what is wrong".
fn layout_error(e: &LayoutError) -> anyhow::Error {
    anyhow!(
        "{}:{}:{}: malformed layout: {}",
        e.source_name,
        e.line,
        e.column,
        e.message
    )
}

/// A layout by built-in name, or from a file. Built-in names win over files of the same name;
/// write `./v2` for a file called `v2`.
pub fn load_layout(arg: &str) -> Result<Layout> {
    if let Some(text) = builtin(arg) {
        return Layout::parse(arg, text).map_err(|e| layout_error(&e));
    }
    let path = Path::new(arg);
    let looks_like_path = arg.contains('/')
        || arg.contains(std::path::MAIN_SEPARATOR)
        || arg.ends_with(".lay")
        || path.exists();
    if !looks_like_path {
        let names: Vec<&str> = BUILTIN.iter().map(|(n, _)| *n).collect();
        bail!(
            "unknown layout {arg:?}: not a built-in layout ({}) and no such file",
            names.join(", ")
        );
    }
    let bytes = fs::read(path).with_context(|| format!("cannot read layout file {arg}"))?;
    let text = String::from_utf8(bytes).map_err(|e| {
        let offset = e.utf8_error().valid_up_to();
        let before = &e.as_bytes()[..offset];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let column = offset
            - before
                .iter()
                .rposition(|&b| b == b'\n')
                .map_or(0, |i| i + 1)
            + 1;
        anyhow!("{arg}:{line}:{column}: malformed layout: the file is not UTF-8 text")
    })?;
    Layout::parse(arg, &text).map_err(|e| layout_error(&e))
}

/// The dynamics named on the command line, or the game's default.
pub fn parse_dynamics(text: Option<&str>, game: GameKind) -> Result<Dynamics> {
    match text {
        None => Ok(Dynamics::default_for(game)),
        Some(t) => t.parse().map_err(|e| anyhow!("--dynamics: {e}")),
    }
}

/// Checks --sigma: absent means 0.
pub fn parse_sigma(sigma: Option<f64>) -> Result<f64> {
    let s = sigma.unwrap_or(0.0);
    if !(s.is_finite() && s >= 0.0) {
        bail!("--sigma must be a finite number >= 0 (the standard deviation of δ), got {s}");
    }
    Ok(s)
}

/// An MDP built from command-line arguments, with its δ-environment if σ > 0.
pub struct Built {
    pub layout: Layout,
    pub mdp: Mdp,
    pub env: Option<DeltaEnv>,
    pub sigma: f64,
    pub seed: u64,
    pub build_seconds: f64,
    pub noise_seconds: f64,
}

pub fn build(args: &ModelArgs) -> Result<Built> {
    let sigma = parse_sigma(args.sigma)?;
    let seed = args.seed.unwrap_or(0);
    let layout = load_layout(&args.layout)?;
    let dynamics = parse_dynamics(args.dynamics.as_deref(), layout.game)?;
    let started = Instant::now();
    let mdp = Mdp::build(&layout, dynamics).map_err(|e| match e {
        GameError::Layout(e) => layout_error(&e),
        GameError::Dynamics(e) => anyhow!("--dynamics: {e} (layout {})", layout.name),
        too_large @ GameError::TooManyStates { .. } => anyhow!(too_large),
    })?;
    let build_seconds = started.elapsed().as_secs_f64();
    let started = Instant::now();
    let env = if sigma > 0.0 {
        Some(DeltaEnv::new(&mdp, sigma, seed).map_err(|e| anyhow!("--sigma: {e}"))?)
    } else {
        None
    };
    let noise_seconds = if env.is_some() {
        started.elapsed().as_secs_f64()
    } else {
        0.0
    };
    Ok(Built {
        layout,
        mdp,
        env,
        sigma,
        seed,
        build_seconds,
        noise_seconds,
    })
}

/// A stable hash of the δ values of the first rows, as 16 hex digits: two processes (or
/// machines) that draw the same δ-environment print the same digest.
pub fn noise_digest(mdp: &Mdp, env: &DeltaEnv) -> String {
    let mut bytes = Vec::new();
    let mut row = Vec::new();
    for r in 0..mdp.n_rows().min(DIGEST_ROWS) {
        env.abs_delta_row(r, &mut row);
        for x in &row {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
    }
    format!("{:016x}", stable_hash(&bytes))
}

/// What `indoor mdp --json` prints.
#[derive(Debug, Serialize)]
struct MdpReport {
    game: GameKind,
    layout: String,
    width: usize,
    height: usize,
    dynamics: String,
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

pub fn mdp_command(args: &MdpArgs) -> Result<()> {
    let b = build(&args.model)?;
    let m = &b.mdp;
    let started = Instant::now();
    let disc = dp::discounted(m, b.env.as_ref(), GAMMA, TOLERANCE);
    let undisc = dp::undiscounted(m, b.env.as_ref(), args.horizon);
    let dp_seconds = started.elapsed().as_secs_f64();
    let report = MdpReport {
        game: m.game_kind(),
        layout: b.layout.name.clone(),
        width: b.layout.width,
        height: b.layout.height,
        dynamics: m.dynamics.to_string(),
        sigma: b.sigma,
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
        gamma: GAMMA,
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

/// `indoor layouts`: name, game, size, pieces, default dynamics and its state count.
pub fn layouts_command() -> Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{:<6} {:<9} {:>7}  {:<18} {:<14} {:>7}",
        "name", "game", "size", "pieces", "default", "states"
    )?;
    for (name, text) in BUILTIN {
        let layout = Layout::parse(name, text).map_err(|e| layout_error(&e))?;
        let count = |c: u8| layout.find(c).len();
        let pieces = match layout.game {
            GameKind::Pacman => format!("{} food, 1 ghost", count(b'.')),
            GameKind::Pong => "2 paddles, 1 ball".to_string(),
            GameKind::Breakout => {
                let n = count(b'B') / 3;
                format!("{n} brick{}", if n == 1 { "" } else { "s" })
            }
        };
        let dynamics = Dynamics::default_for(layout.game);
        let mdp = Mdp::build(&layout, dynamics).map_err(|e| anyhow!("{e}"))?;
        writeln!(
            out,
            "{:<6} {:<9} {:>7}  {:<18} {:<14} {:>7}",
            name,
            layout.game.to_string(),
            format!("{}x{}", layout.width, layout.height),
            pieces,
            dynamics.to_string(),
            mdp.n_states()
        )?;
    }
    writeln!(
        out,
        "(sizes are width x height in cells, walls included; the files are configs/layouts/NAME.lay)"
    )?;
    Ok(())
}
