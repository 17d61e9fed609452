//! Which model a command means: loading a layout (by built-in name or file: the one bounded
//! reader of layout files, for the command line and sweep files alike), the world of the
//! command line's dynamics and σ, building the MDP and its δ-environment. Shared by the
//! commands that take a model (`mdp`, `export`, `train`, `bench`).

use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;

use indoor_core::agents::Algorithm;
use indoor_core::fidelity::{Fidelity, Variant};
use indoor_core::games::GameError;
use indoor_core::layout::{
    GameKind, Layout, LayoutError, LayoutSource, MAX_LAYOUT_BYTES, looks_like_path, unknown_layout,
};
use indoor_core::mdp::Mdp;
use indoor_core::noise::DeltaEnv;
use indoor_core::run::noise_sign;
use indoor_core::seed::stable_hash;
use indoor_core::sigma::Sigma;
use indoor_core::world::WorldSpec;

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

/// A layout by built-in name, or from a file (relative to the working directory).
pub fn load_layout(arg: &str) -> Result<Layout> {
    load_layout_in(arg, &[Path::new("")])
}

/// A layout by built-in name, or from a file found in the first of `folders` that has it:
/// the one lookup rule ([`LayoutSource`]) and the one reader of layout files.
pub fn load_layout_in(arg: &str, folders: &[&Path]) -> Result<Layout> {
    let name = match LayoutSource::of(arg) {
        LayoutSource::Builtin(text) => {
            return Layout::parse(arg, text).map_err(|e| layout_error(&e));
        }
        LayoutSource::File(name) => name,
    };
    let found = folders
        .iter()
        .map(|folder| folder.join(name))
        .find(|candidate| candidate.symlink_metadata().is_ok());
    let path = match found {
        Some(path) => path,
        None if looks_like_path(name, false) => folders
            .first()
            .map_or_else(|| PathBuf::from(name), |f| f.join(name)),
        None => bail!("{}", unknown_layout(name)),
    };
    let text = read_layout_file(&path)?;
    Layout::parse(arg, &text).map_err(|e| layout_error(&e))
}

/// The text of a layout file: a regular file (not a device, a FIFO or a folder, which could
/// block or never end) of at most [`MAX_LAYOUT_BYTES`], in UTF-8.
fn read_layout_file(path: &Path) -> Result<String> {
    let shown = path.display();
    let meta = fs::metadata(path).with_context(|| format!("cannot read layout file {shown}"))?;
    if !meta.is_file() {
        bail!("cannot read layout file {shown}: not a regular file");
    }
    let too_large = || {
        anyhow!(
            "cannot read layout file {shown}: larger than {} KiB, far more than any layout",
            MAX_LAYOUT_BYTES / 1024
        )
    };
    if meta.len() > MAX_LAYOUT_BYTES {
        return Err(too_large());
    }
    let file = fs::File::open(path).with_context(|| format!("cannot read layout file {shown}"))?;
    // The file may have grown since its size was read: read one byte past the bound to know.
    let mut bytes = Vec::new();
    file.take(MAX_LAYOUT_BYTES + 1)
        .read_to_end(&mut bytes)
        .with_context(|| format!("cannot read layout file {shown}"))?;
    if bytes.len() as u64 > MAX_LAYOUT_BYTES {
        return Err(too_large());
    }
    String::from_utf8(bytes).map_err(|e| {
        let offset = e.utf8_error().valid_up_to();
        let before = &e.as_bytes()[..offset];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let column = offset
            - before
                .iter()
                .rposition(|&b| b == b'\n')
                .map_or(0, |i| i + 1)
            + 1;
        anyhow!("{shown}:{line}:{column}: malformed layout: the file is not UTF-8 text")
    })
}

/// The world named on the command line: `layout` under `dynamics` (absent: the game's
/// default) at `sigma`, through the core's one function; errors name the option.
pub fn world(layout: &Arc<Layout>, dynamics: Option<&str>, sigma: Sigma) -> Result<WorldSpec> {
    WorldSpec::build(layout, dynamics, sigma).map_err(|e| match e {
        GameError::Layout(e) => layout_error(&e),
        GameError::Dynamics(e) => anyhow!("--dynamics: {e} (layout {})", layout.name),
        other => anyhow!(other),
    })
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
pub fn parse_sigma(sigma: Option<f64>) -> Result<Sigma> {
    Sigma::new(sigma.unwrap_or(0.0)).map_err(|e| anyhow!("--sigma: {e}"))
}

/// `--fidelity` for a model: the variants of the set that act on the world's explicit MDP
/// (the others are named in a note on stderr).
pub fn model_fidelity(text: &str, world: &WorldSpec) -> Result<Fidelity> {
    let asked: Fidelity = text.parse().map_err(|e| anyhow!("--fidelity: {e}"))?;
    let acting = world.model_fidelity(asked);
    let inert: Vec<&str> = asked
        .variants()
        .filter(|&v| !acting.contains(v))
        .map(Variant::name)
        .collect();
    if !inert.is_empty() {
        eprintln!(
            "note: --fidelity {asked}: no effect on this model ({}, {}, sigma {}): {}",
            world.game(),
            world.dynamics(),
            world.sigma(),
            inert.join(", ")
        );
    }
    Ok(acting)
}

/// An MDP built from command-line arguments, with its δ-environment if σ > 0.
pub struct Built {
    pub layout: Arc<Layout>,
    /// The variants that acted on the model.
    pub fidelity: Fidelity,
    pub mdp: Mdp,
    pub env: Option<DeltaEnv>,
    pub sigma: Sigma,
    pub seed: u64,
    pub build_seconds: f64,
    pub noise_seconds: f64,
}

pub fn build(args: &ModelArgs) -> Result<Built> {
    let sigma = parse_sigma(args.sigma)?;
    let seed = args.seed.unwrap_or(0);
    let layout = Arc::new(load_layout(&args.layout)?);
    let world = world(&layout, args.dynamics.as_deref(), sigma)?;
    let fidelity = model_fidelity(&args.fidelity, &world)?;
    let started = Instant::now();
    let mdp = world.build_mdp(fidelity).map_err(|e| match e {
        GameError::Layout(e) => layout_error(&e),
        GameError::Dynamics(e) => anyhow!("--dynamics: {e} (layout {})", layout.name),
        other => anyhow!(other),
    })?;
    let build_seconds = started.elapsed().as_secs_f64();
    let started = Instant::now();
    let env = if sigma.is_zero() {
        None
    } else {
        Some(DeltaEnv::with_sign(&mdp, sigma, seed, noise_sign(fidelity)))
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
