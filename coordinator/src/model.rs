//! Which model a command means: loading a layout (by built-in name or file), parsing the
//! dynamics and σ of the command line, building the MDP and its δ-environment. Shared by the
//! commands that take a model (`mdp`, `export`, `train`, `bench`).

use std::fs;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;

use indoor_core::agents::Algorithm;
use indoor_core::fidelity::{Fidelity, Variant};
use indoor_core::games::{Dynamics, GameError};
use indoor_core::layout::{BUILTIN, GameKind, Layout, LayoutError, builtin};
use indoor_core::mdp::Mdp;
use indoor_core::noise::DeltaEnv;
use indoor_core::run::{build_mdp, noise_sign};
use indoor_core::seed::stable_hash;

/// Rows whose δ values enter the noise digest.
const DIGEST_ROWS: usize = 8;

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
    /// The authors' implementation variants (docs/fidelity.md). On a model only `physics`
    /// (Pong, Breakout), `teleport-noop` (a teleporting ghost) and `signed-noise` (with
    /// --sigma) act; the others change how agents play or learn, and are named in a note.
    #[arg(long, value_name = "NAME[,NAME...]", default_value = "exact")]
    pub fidelity: String,
}

/// "bad.lay:3:5: malformed layout: what is wrong".
pub fn layout_error(e: &LayoutError) -> anyhow::Error {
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

/// `--fidelity` for a run of `algorithm` on `game`: the set named, reduced to the variants that
/// act there (those that do not are named in a note on stderr, not an error: `authors` is
/// meant for every game and agent).
pub fn parse_fidelity(text: &str, game: GameKind, algorithm: Algorithm) -> Result<Fidelity> {
    let asked: Fidelity = text.parse().map_err(|e| anyhow!("--fidelity: {e}"))?;
    let inert = asked.inert(game, algorithm);
    if !inert.is_exact() {
        eprintln!("note: --fidelity {asked}: no effect on {game} {algorithm} agents: {inert}");
    }
    Ok(asked.effective(game, algorithm))
}

/// Checks --sigma: absent means 0.
pub fn parse_sigma(sigma: Option<f64>) -> Result<f64> {
    let s = sigma.unwrap_or(0.0);
    if !(s.is_finite() && s >= 0.0) {
        bail!("--sigma must be a finite number >= 0 (the standard deviation of δ), got {s}");
    }
    Ok(s)
}

/// `--fidelity` for a model: the variants of the set that act on the explicit MDP of `game`
/// under `dynamics` at `sigma` (the others are named in a note on stderr).
pub fn model_fidelity(
    text: &str,
    game: GameKind,
    dynamics: Dynamics,
    sigma: f64,
) -> Result<Fidelity> {
    let asked: Fidelity = text.parse().map_err(|e| anyhow!("--fidelity: {e}"))?;
    let acts = |v: Variant| match v {
        Variant::Physics => game != GameKind::Pacman,
        Variant::TeleportNoop => matches!(dynamics, Dynamics::Teleporting(_)),
        Variant::SignedNoise => sigma > 0.0,
        _ => false,
    };
    let acting = asked
        .variants()
        .filter(|&v| acts(v))
        .fold(Fidelity::EXACT, Fidelity::with);
    let inert: Vec<&str> = asked
        .variants()
        .filter(|&v| !acts(v))
        .map(Variant::name)
        .collect();
    if !inert.is_empty() {
        eprintln!(
            "note: --fidelity {asked}: no effect on this model ({game}, {dynamics}, sigma {sigma}): {}",
            inert.join(", ")
        );
    }
    Ok(acting)
}

/// An MDP built from command-line arguments, with its δ-environment if σ > 0.
pub struct Built {
    pub layout: Layout,
    /// The variants that acted on the model.
    pub fidelity: Fidelity,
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
    let fidelity = model_fidelity(&args.fidelity, layout.game, dynamics, sigma)?;
    let started = Instant::now();
    let mdp = build_mdp(&layout, dynamics, fidelity).map_err(|e| match e {
        GameError::Layout(e) => layout_error(&e),
        GameError::Dynamics(e) => anyhow!("--dynamics: {e} (layout {})", layout.name),
        other => anyhow!(other),
    })?;
    let build_seconds = started.elapsed().as_secs_f64();
    let started = Instant::now();
    let env = if sigma > 0.0 {
        Some(
            DeltaEnv::with_sign(&mdp, sigma, seed, noise_sign(fidelity))
                .map_err(|e| anyhow!("--sigma: {e}"))?,
        )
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
        fidelity,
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
