//! The authors' implementation as switchable variants (SPEC 8).
//!
//! Our default model is the exact one of SPEC 2-6 ([`Fidelity::EXACT`]). Each difference of
//! the authors' published code, and each reading of the paper's text that their code does not
//! follow, is a [`Variant`] that can be switched on by itself; a [`Fidelity`] is a set of them.
//!
//! | name                  | SPEC | acts on                    | what it does                                       |
//! |-----------------------|------|----------------------------|----------------------------------------------------|
//! | `jump`                | 8.1  | PacMan                     | a noisy jump plays through the game loop           |
//! | `sarsa-update`        | 8.2  | SARSA                      | a second, independent draw a2 for target and memory|
//! | `sarsa-test-learning` | 8.3  | SARSA                      | test episodes keep learning and exploring          |
//! | `teleport-noop`       | 8.4  | PacMan                     | the teleporting ghost is the random ghost          |
//! | `physics`             | 8.5  | Pong, Breakout             | the authors' ball physics                          |
//! | `aliased-ball`        | 8.6  | Pong                       | Q keyed by the picture (no ball direction)         |
//! | `no-step-cap`         | 8.7  | every game                 | a cap of [`NO_STEP_CAP`] steps (never binds)       |
//! | `noise-per-episode`   | 8.8  | every game                 | a fresh δ draw for every episode                   |
//! | `signed-noise`        | 8.9  | every game                 | signed δ clipped at 0 instead of \|δ\|             |
//!
//! Aliases: `authors` = the first seven, `paper-text` = the last two, `exact` = none.
//!
//! **Policy for variants that do not apply.** A sweep may run a set in which some variants do
//! not apply to some of its cells (say `authors` on Breakout Q-learning, where only `physics`
//! and `no-step-cap` act). They simply have no effect there: [`Fidelity::effective`] gives the
//! subset that acts on a (game, algorithm), and that subset, not the requested set, is what
//! a run uses and what enters its identity. So `authors` and `physics,no-step-cap` on
//! Breakout Q-learning are the same runs (same identity, same results, stored once), and a
//! cell whose effective set is empty is the exact run. The command line can name what is
//! dropped with [`Fidelity::inert`] (a warning), or refuse a set that acts nowhere in a sweep.
//!
//! Applicability is decided per (game, algorithm), not per world: `jump`, `noise-per-episode`
//! and `signed-noise` act only where a world is noisy, and `teleport-noop` only where a world
//! is teleporting, but a run trained on a noise-free random world may be tested on a noisy or
//! teleporting target, so they stay in the identity of every PacMan (resp. every) run.
//!
//! **Where each variant lives, and the decisions it needed.**
//! - `jump`: [`crate::jump::PacmanJump`], called by [`crate::noise::World::play`] on a
//!   noisy PacMan step. A jump that ends the episode in steps 3-4 of SPEC 8.1 records the
//!   enumerated state (p', g, F') when the table has it, else the sampled s'; the episode
//!   ends either way (`play` returns an end flag, so a recorded s' that the table has as live
//!   still ends it, and the learner bootstraps on nothing).
//! - `sarsa-update`: [`crate::agents::sarsa_authors`], its own episode function.
//! - `sarsa-test-learning`: the run's tests call the SARSA episode function on the target.
//!   A target state the training MDP lacks gets Q entries of its own, appended after the
//!   training table, starting at 0 and kept for the run (the authors' Q is a dictionary
//!   keyed by state). Since tests then change the training, such a run has exactly one
//!   target (the authors train one agent per target; more is
//!   [`crate::run::RunError::TestLearningTargets`]) and its target enters its identity.
//!   Test episodes explore with the ε of a later training episode; their visits are not
//!   part of the run's (training) exploration counts.
//! - `teleport-noop`: `run::build_mdp` builds `random` for a `teleporting:P` world; it is
//!   the same MDP (and MDP identity, so the same δ draws) as the random ghost's, while the
//!   world keeps its name in the run identity and the curves.
//! - `physics`: `run::build_mdp` builds the MDP with [`crate::games::Physics::Authors`] (the
//!   authors' Pong and Breakout enumerator, `games/authors/`); its MDP identity differs from
//!   the exact one's, so its δ draws differ too.
//! - `aliased-ball`: Q entries shared by the states of one [`crate::games::pong::picture`]
//!   (`run::alias_starts`); a target's rows are matched by picture too.
//! - `no-step-cap`: the cap becomes [`NO_STEP_CAP`]; truncations are counted as ever, and
//!   the requested `max_steps` leaves the identity (it does not act).
//! - `noise-per-episode`: [`crate::noise::EpisodeNoise`]: the draw of an episode is keyed by
//!   (MDP identity, noise seed, training/test, episode index; test episodes are numbered
//!   block × test episodes + j), so L and G of seed k face the same draw in the same test
//!   episode of the same target. Exact and lazy: one normal variate per state for each
//!   distinct row an episode takes, instead of one per (row, state) per episode.
//! - `signed-noise`: [`crate::noise::Sign::Clipped`], max(z, 0) instead of |z| from the same
//!   z, sampled exactly as |δ| is.

use std::fmt;
use std::str::FromStr;

use crate::agents::Algorithm;
use crate::echo::quoted;
use crate::games::Dynamics;
use crate::layout::GameKind;
use crate::sigma::Sigma;

/// The step cap of `no-step-cap`: the authors' loop has none, and a cap is still needed so
/// that an endless greedy loop ends. One million steps is about a thousand times the longest
/// episode a learning agent plays on the paper's layouts (a few hundred steps); a greedy loop
/// that reaches it costs tens of milliseconds. Truncations are still counted.
pub const NO_STEP_CAP: usize = 1_000_000;

/// One switchable difference (SPEC 8), in the canonical order of the names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Variant {
    Jump,
    SarsaUpdate,
    SarsaTestLearning,
    TeleportNoop,
    Physics,
    AliasedBall,
    NoStepCap,
    NoisePerEpisode,
    SignedNoise,
}

impl Variant {
    /// Every variant, in the canonical order.
    pub const ALL: [Variant; 9] = [
        Variant::Jump,
        Variant::SarsaUpdate,
        Variant::SarsaTestLearning,
        Variant::TeleportNoop,
        Variant::Physics,
        Variant::AliasedBall,
        Variant::NoStepCap,
        Variant::NoisePerEpisode,
        Variant::SignedNoise,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Variant::Jump => "jump",
            Variant::SarsaUpdate => "sarsa-update",
            Variant::SarsaTestLearning => "sarsa-test-learning",
            Variant::TeleportNoop => "teleport-noop",
            Variant::Physics => "physics",
            Variant::AliasedBall => "aliased-ball",
            Variant::NoStepCap => "no-step-cap",
            Variant::NoisePerEpisode => "noise-per-episode",
            Variant::SignedNoise => "signed-noise",
        }
    }

    const fn bit(self) -> u16 {
        1 << self as u16
    }

    /// Whether the variant changes anything for this game and learning rule. The DQN agent
    /// runs in the exact model only (its crate plays the exact worlds): no variant acts on it.
    pub fn applies_to(self, game: GameKind, algorithm: Algorithm) -> bool {
        if matches!(algorithm, Algorithm::Dqn(_)) {
            return false;
        }
        match self {
            Variant::Jump | Variant::TeleportNoop => game == GameKind::Pacman,
            Variant::SarsaUpdate | Variant::SarsaTestLearning => algorithm == Algorithm::Sarsa,
            Variant::Physics => matches!(game, GameKind::Pong | GameKind::Breakout),
            Variant::AliasedBall => game == GameKind::Pong,
            Variant::NoStepCap | Variant::NoisePerEpisode | Variant::SignedNoise => true,
        }
    }

    /// Whether the variant changes a model on its own, with no agent (`indoor mdp`,
    /// `export`): the explicit MDP of `game` under `dynamics` and its δ draw at `sigma`.
    /// Only the variants that build the MDP or draw δ do, and only where they act on the
    /// game for a tabular agent ([`Variant::applies_to`]; none acts on the DQN agent's).
    pub fn acts_on_model(self, game: GameKind, dynamics: Dynamics, sigma: Sigma) -> bool {
        let on_model = match self {
            Variant::Physics => true,
            Variant::TeleportNoop => matches!(dynamics, Dynamics::Teleporting(_)),
            Variant::SignedNoise => !sigma.is_zero(),
            _ => false,
        };
        on_model && self.applies_to(game, Algorithm::QLearning)
    }
}

impl fmt::Display for Variant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A set of [`Variant`]s; the default is [`Fidelity::EXACT`] (none).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Fidelity {
    bits: u16,
}

/// A fidelity string that does not parse. The text it quotes is cut to its start (a value of
/// any length may come from the command line; the error stays one readable line).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FidelityError {
    #[error(
        "unknown fidelity variant {}: expected exact, authors, paper-text or a comma list of jump, sarsa-update, sarsa-test-learning, teleport-noop, physics, aliased-ball, no-step-cap, noise-per-episode, signed-noise",
        quoted(.0)
    )]
    Unknown(String),
    #[error(
        "fidelity {}: exact means no variant and cannot be combined with others",
        quoted(.0)
    )]
    ExactCombined(String),
    #[error("fidelity {}: an empty entry in the list", quoted(.0))]
    Empty(String),
}

impl Fidelity {
    /// The exact model of SPEC 2-6.
    pub const EXACT: Fidelity = Fidelity { bits: 0 };
    /// What the authors' code does: SPEC 8.1-8.7.
    pub const AUTHORS: Fidelity = Fidelity {
        bits: Variant::Jump.bit()
            | Variant::SarsaUpdate.bit()
            | Variant::SarsaTestLearning.bit()
            | Variant::TeleportNoop.bit()
            | Variant::Physics.bit()
            | Variant::AliasedBall.bit()
            | Variant::NoStepCap.bit(),
    };
    /// Readings of the paper's text: SPEC 8.8-8.9.
    pub const PAPER_TEXT: Fidelity = Fidelity {
        bits: Variant::NoisePerEpisode.bit() | Variant::SignedNoise.bit(),
    };

    pub fn of(variants: &[Variant]) -> Fidelity {
        variants.iter().fold(Fidelity::EXACT, |f, &v| f.with(v))
    }

    pub fn with(self, v: Variant) -> Fidelity {
        Fidelity {
            bits: self.bits | v.bit(),
        }
    }

    pub fn contains(self, v: Variant) -> bool {
        self.bits & v.bit() != 0
    }

    pub fn is_exact(self) -> bool {
        self.bits == 0
    }

    /// The variants of the set, in the canonical order.
    pub fn variants(self) -> impl Iterator<Item = Variant> {
        Variant::ALL.into_iter().filter(move |&v| self.contains(v))
    }

    /// The variants that act on runs of this game and learning rule (see the module doc):
    /// what a run uses and what enters its identity.
    pub fn effective(self, game: GameKind, algorithm: Algorithm) -> Fidelity {
        self.variants()
            .filter(|v| v.applies_to(game, algorithm))
            .fold(Fidelity::EXACT, Fidelity::with)
    }

    /// The variants of the set that have no effect on this game and learning rule.
    pub fn inert(self, game: GameKind, algorithm: Algorithm) -> Fidelity {
        Fidelity {
            bits: self.bits & !self.effective(game, algorithm).bits,
        }
    }
}

impl fmt::Display for Fidelity {
    /// `exact`, `authors`, `paper-text`, or the variant names in the canonical order joined
    /// by `,` (so equal sets print equal).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Fidelity::EXACT => f.write_str("exact"),
            Fidelity::AUTHORS => f.write_str("authors"),
            Fidelity::PAPER_TEXT => f.write_str("paper-text"),
            set => {
                let names: Vec<&str> = set.variants().map(Variant::name).collect();
                f.write_str(&names.join(","))
            }
        }
    }
}

impl FromStr for Fidelity {
    type Err = FidelityError;
    /// A comma list of variant names and the aliases `authors`, `paper-text` (in any order,
    /// repeats allowed, spaces around names ignored); `exact` alone means none.
    fn from_str(text: &str) -> Result<Fidelity, FidelityError> {
        let mut set = Fidelity::EXACT;
        let mut exact = false;
        let parts: Vec<&str> = text.split(',').map(str::trim).collect();
        for part in &parts {
            set = match *part {
                "" => return Err(FidelityError::Empty(text.into())),
                "exact" => {
                    exact = true;
                    set
                }
                "authors" => Fidelity {
                    bits: set.bits | Fidelity::AUTHORS.bits,
                },
                "paper-text" => Fidelity {
                    bits: set.bits | Fidelity::PAPER_TEXT.bits,
                },
                name => match Variant::ALL.iter().find(|v| v.name() == name) {
                    Some(&v) => set.with(v),
                    None => return Err(FidelityError::Unknown(name.into())),
                },
            };
        }
        if exact && parts.len() > 1 {
            return Err(FidelityError::ExactCombined(text.into()));
        }
        Ok(set)
    }
}

impl serde::Serialize for Fidelity {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for Fidelity {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Fidelity, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}
