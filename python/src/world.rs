//! The one place where the bindings call the core to make a world: a layout by built-in name
//! or file, the dynamics and fidelity in the command line's words, the MDP under that
//! fidelity and its δ draw, exactly as `indoor export` and a sweep's targets build them; and
//! one episode's step on top of the core's [`World::play`] (the core plays whole episodes
//! inside its learners; a gymnasium environment needs them one step at a time).

use std::fs;
use std::io::Read;
use std::path::Path;
use std::sync::{Arc, Mutex, PoisonError};

use indoor_core::fidelity::{Fidelity, NO_STEP_CAP, Variant};
use indoor_core::games::{Dynamics, GameError};
use indoor_core::jump::PacmanJump;
use indoor_core::layout::{
    BUILTIN, GameKind, Layout, LayoutError, LayoutSource, MAX_LAYOUT_BYTES, looks_like_path,
    unknown_layout,
};
use indoor_core::mdp::Mdp;
use indoor_core::noise::{
    DeltaEnv, Draw, EpisodeNoise, Generator, Noise, Phase, Sign, UnitNoise, World,
};
use indoor_core::run::noise_sign;
use indoor_core::seed;
use indoor_core::sigma::Sigma;
use indoor_core::world::build_mdp;

/// The step cap of an episode when none is named (the protocol's `max_steps`).
pub const DEFAULT_MAX_STEPS: usize = 1000;

/// "bad.lay:3:5: malformed layout: what is wrong", as the command line says it.
pub fn layout_error(e: &LayoutError) -> String {
    format!(
        "{}:{}:{}: malformed layout: {}",
        e.source_name, e.line, e.column, e.message
    )
}

/// A layout by built-in name, or from a file (built-in names win; write `./v2` for a file
/// called `v2`), by the core's rule ([`LayoutSource`]) and with the command line's messages.
/// Only a regular file of at most [`MAX_LAYOUT_BYTES`] is read (a device or a FIFO could never
/// end or block).
pub fn load_layout(arg: &str) -> Result<Layout, String> {
    let name = match LayoutSource::of(arg) {
        LayoutSource::Builtin(text) => {
            return Layout::parse(arg, text).map_err(|e| layout_error(&e));
        }
        LayoutSource::File(name) => name,
    };
    let path = Path::new(name);
    let meta = match fs::metadata(path) {
        Ok(meta) => meta,
        Err(_) if !looks_like_path(name, false) => return Err(unknown_layout(name)),
        Err(e) => return Err(format!("cannot read layout file {arg}: {e}")),
    };
    if !meta.is_file() {
        return Err(format!("cannot read layout file {arg}: not a regular file"));
    }
    let mut bytes = Vec::new();
    fs::File::open(path)
        .and_then(|f| f.take(MAX_LAYOUT_BYTES + 1).read_to_end(&mut bytes))
        .map_err(|e| format!("cannot read layout file {arg}: {e}"))?;
    if bytes.len() as u64 > MAX_LAYOUT_BYTES {
        return Err(format!(
            "cannot read layout file {arg}: larger than {} KiB, far more than any layout",
            MAX_LAYOUT_BYTES / 1024
        ));
    }
    let text = String::from_utf8(bytes)
        .map_err(|_| format!("{arg}: malformed layout: the file is not UTF-8 text"))?;
    Layout::parse(arg, &text).map_err(|e| layout_error(&e))
}

/// The built-in layouts' names, in the core's order.
pub fn builtin_names() -> Vec<&'static str> {
    BUILTIN.iter().map(|(n, _)| *n).collect()
}

/// The dynamics in the command line's words, or the game's default.
pub fn parse_dynamics(text: Option<&str>, game: GameKind) -> Result<Dynamics, String> {
    match text {
        None => Ok(Dynamics::default_for(game)),
        Some(t) => t.parse().map_err(|e| format!("dynamics: {e}")),
    }
}

/// σ, checked by the core's [`Sigma`] (a finite number ≥ 0).
pub fn check_sigma(sigma: f64) -> Result<Sigma, String> {
    Sigma::new(sigma).map_err(|e| e.to_string())
}

/// What a caller asks for: the arguments of `indoor.make` and `indoor.mdp`.
#[derive(Debug, Clone)]
pub struct WorldArgs {
    pub layout: String,
    pub dynamics: Option<String>,
    pub sigma: f64,
    pub noise_seed: u64,
    pub fidelity: String,
    pub max_steps: Option<usize>,
}

/// How a world's δ is drawn.
#[derive(Debug, Clone)]
pub enum NoiseSpec {
    None,
    /// One draw for every episode (SPEC 4), shared by whoever holds the `Arc`.
    Fixed(Arc<DeltaEnv>),
    /// A fresh draw for every episode (`noise-per-episode`, SPEC 8.8); each player makes its
    /// own [`EpisodeNoise`] (it caches rows as they are taken).
    PerEpisode {
        sigma: Sigma,
        sign: Sign,
    },
}

/// A world built: its MDP, its noise, the variants that act on it and those that do not.
#[derive(Debug, Clone)]
pub struct Built {
    pub layout: Layout,
    pub mdp: Arc<Mdp>,
    pub noise: NoiseSpec,
    pub jump: Option<Arc<PacmanJump>>,
    /// The variants that act on this world.
    pub fidelity: Fidelity,
    /// The variants asked for that change nothing here (agent variants, or none of this game).
    pub inert: Vec<&'static str>,
    pub sigma: Sigma,
    pub noise_seed: u64,
    pub max_steps: usize,
}

/// Whether a variant acts on a world (rather than on how agents learn in it).
fn acts_on_world(v: Variant, game: GameKind, dynamics: Dynamics, sigma: Sigma) -> bool {
    match v {
        Variant::Physics => game != GameKind::Pacman,
        Variant::TeleportNoop => matches!(dynamics, Dynamics::Teleporting(_)),
        Variant::SignedNoise | Variant::NoisePerEpisode => !sigma.is_zero(),
        Variant::Jump => !sigma.is_zero() && game == GameKind::Pacman,
        Variant::NoStepCap => true,
        Variant::SarsaUpdate | Variant::SarsaTestLearning | Variant::AliasedBall => false,
    }
}

pub fn build(args: &WorldArgs) -> Result<Built, String> {
    let sigma = check_sigma(args.sigma)?;
    let layout = load_layout(&args.layout)?;
    let dynamics = parse_dynamics(args.dynamics.as_deref(), layout.game)?;
    let asked: Fidelity = args
        .fidelity
        .parse()
        .map_err(|e| format!("fidelity: {e}"))?;
    let acting = asked
        .variants()
        .filter(|&v| acts_on_world(v, layout.game, dynamics, sigma))
        .fold(Fidelity::EXACT, Fidelity::with);
    let inert = asked
        .variants()
        .filter(|&v| !acts_on_world(v, layout.game, dynamics, sigma))
        .map(Variant::name)
        .collect();
    let max_steps = match args.max_steps {
        Some(0) => return Err("max_steps must be at least 1".into()),
        _ if acting.contains(Variant::NoStepCap) => NO_STEP_CAP,
        Some(n) => n,
        None => DEFAULT_MAX_STEPS,
    };
    let mdp = build_mdp(&layout, dynamics, acting).map_err(|e| match e {
        GameError::Layout(e) => layout_error(&e),
        GameError::Dynamics(e) => format!("dynamics: {e} (layout {})", layout.name),
        other => other.to_string(),
    })?;
    let sign = noise_sign(acting);
    let noise = if sigma.is_zero() {
        NoiseSpec::None
    } else if acting.contains(Variant::NoisePerEpisode) {
        NoiseSpec::PerEpisode { sigma, sign }
    } else {
        let unit = Arc::new(UnitNoise::with_sign(
            &mdp,
            args.noise_seed,
            sign,
            Generator::Blocks,
        ));
        NoiseSpec::Fixed(Arc::new(DeltaEnv::scaled(unit, sigma)))
    };
    let jump = if acting.contains(Variant::Jump) {
        PacmanJump::new(&mdp).map(Arc::new)
    } else {
        None
    };
    Ok(Built {
        layout,
        mdp: Arc::new(mdp),
        noise,
        jump,
        fidelity: acting,
        inert,
        sigma,
        noise_seed: args.noise_seed,
        max_steps,
    })
}

impl Built {
    /// The same world with the δ draw of another noise seed (a vector environment's
    /// sub-environments with draws of their own); the MDP is shared.
    pub fn with_noise_seed(&self, noise_seed: u64) -> Result<Built, String> {
        let mut out = self.clone();
        out.noise_seed = noise_seed;
        if let NoiseSpec::Fixed(env) = &self.noise {
            let unit = Arc::new(UnitNoise::with_sign(
                &self.mdp,
                noise_seed,
                env.sign(),
                Generator::Blocks,
            ));
            out.noise = NoiseSpec::Fixed(Arc::new(DeltaEnv::scaled(unit, self.sigma)));
        }
        Ok(out)
    }

    /// Why the explicit model of this world is not one fixed table, if it is not: a fresh
    /// draw every episode, or jumps played by PacMan's rules rather than as a teleport.
    pub fn model_problem(&self) -> Option<String> {
        if matches!(self.noise, NoiseSpec::PerEpisode { .. }) {
            return Some(
                "noise-per-episode: every episode has a δ draw of its own, so the world has no single transition table; build the model without that variant for the table of one draw".into(),
            );
        }
        if self.jump.is_some() {
            return Some(
                "jump: a noisy jump is played by PacMan's moving rules, not by the table; build the model without that variant for the δ-environment's table".into(),
            );
        }
        None
    }

    /// The fixed δ-environment, if the world has one.
    pub fn delta_env(&self) -> Option<&DeltaEnv> {
        match &self.noise {
            NoiseSpec::Fixed(env) => Some(env),
            _ => None,
        }
    }

    /// Player state for one episode stream of this world.
    pub fn player(&self) -> Result<Player, String> {
        let episode_noise = match self.noise {
            NoiseSpec::PerEpisode { sigma, sign } => Some(
                EpisodeNoise::new(&self.mdp, sigma, sign, self.noise_seed, Generator::Blocks)
                    .into(),
            ),
            _ => None,
        };
        Ok(Player {
            state: 0,
            steps: 0,
            episodes: 0,
            ended: true,
            rng: seed::rng(&[0]),
            episode_noise,
        })
    }

    /// The row of action `action` in state `s`, or why there is none.
    #[inline]
    pub fn row_of(&self, s: usize, action: i64) -> Result<usize, String> {
        let m = &self.mdp;
        if let Ok(a) = u8::try_from(action) {
            for r in m.rows(s) {
                if m.row_action[r] == a {
                    return Ok(r);
                }
            }
        }
        Err(self.illegal(s, action))
    }

    #[cold]
    fn illegal(&self, s: usize, action: i64) -> String {
        let m = &self.mdp;
        let names = m.game.action_names();
        let legal: Vec<String> = m
            .rows(s)
            .map(|r| {
                let a = m.row_action[r] as usize;
                format!("{a} ({})", names[a])
            })
            .collect();
        let what = match usize::try_from(action).ok().and_then(|a| names.get(a)) {
            Some(name) => format!("action {action} ({name})"),
            None => format!(
                "action {action} (not an action of {}: 0 .. {})",
                m.game_kind(),
                names.len() - 1
            ),
        };
        if legal.is_empty() {
            format!(
                "{what} in state {s} ({}): the state is terminal, it has no legal actions",
                m.game.describe(m.code[s])
            )
        } else {
            format!(
                "{what} is not legal in state {s} ({}); legal actions: {}",
                m.game.describe(m.code[s]),
                legal.join(", ")
            )
        }
    }
}

/// One episode stream of a world: the state, the step count, the episodes' random stream.
#[derive(Debug)]
pub struct Player {
    pub state: usize,
    pub steps: usize,
    /// Episodes begun (the index of a per-episode draw).
    pub episodes: u64,
    /// The episode ended (terminated or truncated): the next call must be a reset.
    pub ended: bool,
    rng: seed::Rng,
    /// In a mutex only so that a player can live in a Python object (which must be `Sync`):
    /// it is reached through `&mut self`, never locked.
    episode_noise: Option<Mutex<EpisodeNoise>>,
}

/// What a step gives.
#[derive(Debug, Clone, Copy)]
pub struct Outcome {
    pub state: usize,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}

impl Player {
    /// Seeds the episodes' random stream (gymnasium's `reset(seed=...)`).
    pub fn seed(&mut self, seed: u64) {
        self.rng = seed::rng(&[seed::stream::ENV, seed]);
    }

    /// Starts an episode in the start state (state 0: every episode starts there).
    pub fn reset(&mut self) {
        if let Some(noise) = &mut self.episode_noise {
            let noise = noise.get_mut().unwrap_or_else(PoisonError::into_inner);
            noise.begin(Phase::Train, self.episodes);
        }
        self.episodes += 1;
        self.state = 0;
        self.steps = 0;
        self.ended = false;
    }

    /// One step from the current state by row `r` (a row of the current state).
    #[inline]
    pub fn step(&mut self, world: &Built, r: usize) -> Outcome {
        let episode_noise = self
            .episode_noise
            .as_mut()
            .map(|m| &*m.get_mut().unwrap_or_else(PoisonError::into_inner));
        let noise = match (&world.noise, episode_noise) {
            (NoiseSpec::None, _) => None,
            (NoiseSpec::Fixed(env), _) => Some(Noise {
                draw: Draw::Fixed(env),
                jump: world.jump.as_deref(),
            }),
            (NoiseSpec::PerEpisode { .. }, Some(env)) => Some(Noise {
                draw: Draw::PerEpisode(env),
                jump: world.jump.as_deref(),
            }),
            (NoiseSpec::PerEpisode { .. }, None) => unreachable!("made by Built::player"),
        };
        let play = World {
            mdp: &world.mdp,
            noise,
        };
        let (next, reward, terminated) = play.play(self.state, r, &mut self.rng);
        self.state = next;
        self.steps += 1;
        let truncated = !terminated && self.steps >= world.max_steps;
        self.ended = terminated || truncated;
        Outcome {
            state: next,
            reward,
            terminated,
            truncated,
        }
    }
}

/// The seed of the δ draws of seed k in a sweep of `sweep_seed` (what a sweep's target
/// worlds of seed k are drawn with).
pub fn sweep_noise_seed(sweep_seed: u64, k: u64) -> u64 {
    indoor_core::run::noise_seed(sweep_seed, k)
}
