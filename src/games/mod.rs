//! The three grid games as exact rules: from a state and an action, the distribution of next
//! states (SPEC 2). Each game encodes its whole state in one `StateCode` (a u128), which
//! doubles as the state's identity: two variants of one layout (other ghost, other noise)
//! give the same code to the same positions and contents, so agents can be matched across
//! them (SPEC 5.3).

pub mod authors;
pub mod breakout;
pub mod pacman;
pub mod pong;

use std::fmt;
use std::str::FromStr;

use thiserror::Error;

use crate::layout::{GameKind, Layout, LayoutError, Pos};

pub use authors::{AuthorsBreakout, AuthorsPong};
pub use breakout::Breakout;
pub use pacman::Pacman;
pub use pong::Pong;

/// A whole game state packed into 128 bits; also its canonical identity.
pub type StateCode = u128;

/// Live states have actions; win and lose states are terminal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StateKind {
    Live,
    Win,
    Lose,
}

impl StateKind {
    #[inline]
    pub fn is_terminal(self) -> bool {
        self != StateKind::Live
    }
    pub fn name(self) -> &'static str {
        match self {
            StateKind::Live => "live",
            StateKind::Win => "win",
            StateKind::Lose => "lose",
        }
    }
}

/// How the game's own stochastic element (ghost, computer paddle) behaves.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Dynamics {
    /// Uniform over the legal moves (ghost or computer paddle).
    Random,
    /// PacMan ghost: probability `p` shared by the moves that get closest to PacMan.
    Directional(f64),
    /// PacMan ghost: with probability `p` a jump to another open cell, else `Random`.
    Teleporting(f64),
    /// Pong computer paddle: like `Directional`, chasing the ball.
    Following(f64),
    /// Breakout has no stochastic element.
    Deterministic,
}

/// A dynamics string that does not parse, or does not fit the game.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum DynamicsError {
    #[error(
        "unknown dynamics {0:?}: expected random, directional:P, teleporting:P (PacMan), following:P (Pong) or deterministic (Breakout)"
    )]
    Unknown(String),
    #[error("dynamics {text:?}: the probability must be a number in [0, 1], got {value:?}")]
    BadProbability { text: String, value: String },
    #[error("dynamics {dynamics} does not fit {game}: {game} allows {allowed}")]
    WrongGame {
        dynamics: String,
        game: GameKind,
        allowed: &'static str,
    },
}

impl FromStr for Dynamics {
    type Err = DynamicsError;
    fn from_str(text: &str) -> Result<Self, DynamicsError> {
        let (name, arg) = match text.split_once(':') {
            Some((n, a)) => (n, Some(a)),
            None => (text, None),
        };
        let prob = |arg: Option<&str>| -> Result<f64, DynamicsError> {
            let a = arg.unwrap_or("");
            match a.trim().parse::<f64>() {
                Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
                _ => Err(DynamicsError::BadProbability {
                    text: text.into(),
                    value: a.into(),
                }),
            }
        };
        match (name, arg) {
            ("random", None) => Ok(Dynamics::Random),
            ("deterministic", None) => Ok(Dynamics::Deterministic),
            ("directional", _) => Ok(Dynamics::Directional(prob(arg)?)),
            ("teleporting", _) => Ok(Dynamics::Teleporting(prob(arg)?)),
            ("following", _) => Ok(Dynamics::Following(prob(arg)?)),
            _ => Err(DynamicsError::Unknown(text.into())),
        }
    }
}

impl fmt::Display for Dynamics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Dynamics::Random => write!(f, "random"),
            Dynamics::Deterministic => write!(f, "deterministic"),
            Dynamics::Directional(p) => write!(f, "directional:{p}"),
            Dynamics::Teleporting(p) => write!(f, "teleporting:{p}"),
            Dynamics::Following(p) => write!(f, "following:{p}"),
        }
    }
}

impl Dynamics {
    /// The dynamics a game gets when none is named.
    pub fn default_for(game: GameKind) -> Dynamics {
        match game {
            GameKind::Pacman | GameKind::Pong => Dynamics::Random,
            GameKind::Breakout => Dynamics::Deterministic,
        }
    }

    fn check_fits(self, game: GameKind) -> Result<(), DynamicsError> {
        let (fits, allowed) = match game {
            GameKind::Pacman => (
                matches!(
                    self,
                    Dynamics::Random | Dynamics::Directional(_) | Dynamics::Teleporting(_)
                ),
                "random, directional:P, teleporting:P",
            ),
            GameKind::Pong => (
                matches!(self, Dynamics::Random | Dynamics::Following(_)),
                "random, following:P",
            ),
            GameKind::Breakout => (self == Dynamics::Deterministic, "deterministic"),
        };
        if fits {
            Ok(())
        } else {
            Err(DynamicsError::WrongGame {
                dynamics: self.to_string(),
                game,
                allowed,
            })
        }
    }
}

/// Every dynamics a game is run with in the paper's experiments (SPEC 5.1).
pub fn experiment_dynamics(game: GameKind) -> &'static [&'static str] {
    match game {
        GameKind::Pacman => &[
            "random",
            "directional:0.3",
            "directional:0.6",
            "teleporting:0.5",
            "teleporting:0.2",
        ],
        GameKind::Pong => &["random", "following:0.3", "following:0.6"],
        GameKind::Breakout => &["deterministic"],
    }
}

/// Whose ball physics Pong and Breakout follow (SPEC 8 item 5). PacMan is the same under
/// both: `Authors` on a PacMan layout has no effect (the game, its MDP and its identity are
/// those of `Exact`).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Physics {
    /// Our documented physics (docs/games.md), the default.
    #[default]
    Exact,
    /// The authors' physics as their enumerator builds it (`games::authors`).
    Authors,
}

/// A physics name that is neither `exact` nor `authors`.
#[derive(Debug, Clone, Error, PartialEq)]
#[error("unknown physics {0:?}: expected exact or authors")]
pub struct PhysicsError(pub String);

impl FromStr for Physics {
    type Err = PhysicsError;
    fn from_str(text: &str) -> Result<Self, PhysicsError> {
        match text {
            "exact" => Ok(Physics::Exact),
            "authors" => Ok(Physics::Authors),
            _ => Err(PhysicsError(text.into())),
        }
    }
}

impl fmt::Display for Physics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Physics::Exact => "exact",
            Physics::Authors => "authors",
        })
    }
}

/// Why a game could not be built from a layout and a dynamics.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum GameError {
    #[error(transparent)]
    Layout(#[from] LayoutError),
    #[error(transparent)]
    Dynamics(#[from] DynamicsError),
    #[error(
        "{layout}: more than {limit} reachable states; the explicit MDP would not fit in memory"
    )]
    TooManyStates { layout: String, limit: usize },
    #[error(
        "{layout}: more than {limit} transition entries after {states} states; the explicit MDP would not fit in memory"
    )]
    TooManyEntries {
        layout: String,
        limit: usize,
        states: usize,
    },
    /// No play can win: `layout` is the layout's name, with `:line:column` of the cell to
    /// blame when one is (a food cell out of reach, a brick the ball never hits).
    #[error("{layout}: the layout cannot be won: {reason}")]
    Unwinnable { layout: String, reason: String },
}

/// One game variant: a layout with its rules and dynamics.
#[derive(Debug, Clone)]
pub enum Game {
    Pacman(Pacman),
    Pong(Pong),
    Breakout(Breakout),
    /// Pong under the authors' physics (`Physics::Authors`).
    AuthorsPong(AuthorsPong),
    /// Breakout under the authors' physics (`Physics::Authors`).
    AuthorsBreakout(AuthorsBreakout),
}

/// Calls the same method on whichever game this is.
macro_rules! each_game {
    ($self:expr, $g:ident => $body:expr) => {
        match $self {
            Game::Pacman($g) => $body,
            Game::Pong($g) => $body,
            Game::Breakout($g) => $body,
            Game::AuthorsPong($g) => $body,
            Game::AuthorsBreakout($g) => $body,
        }
    };
}

impl Game {
    /// The game of `layout` under `dynamics` with our exact physics (`Physics::Exact`).
    pub fn new(layout: &Layout, dynamics: Dynamics) -> Result<Game, GameError> {
        Game::with_physics(layout, dynamics, Physics::Exact)
    }

    /// The game of `layout` under `dynamics` with the given ball physics. `Physics::Authors`
    /// gives `AuthorsPong` / `AuthorsBreakout` for Pong and Breakout layouts, and has no
    /// effect on PacMan layouts (PacMan is the same in both). A layout the authors' physics
    /// cannot take (e.g. the agent's Pong paddle on the left, Breakout bricks not aligned to
    /// their groups of 3) is a `GameError::Layout` saying why.
    pub fn with_physics(
        layout: &Layout,
        dynamics: Dynamics,
        physics: Physics,
    ) -> Result<Game, GameError> {
        dynamics.check_fits(layout.game)?;
        Ok(match (layout.game, physics) {
            (GameKind::Pacman, _) => {
                let game = Pacman::from_layout(layout, dynamics)?;
                // Refused here, from the grid, rather than after enumerating every state.
                if let Some((cell, reason)) = game.unreachable_food() {
                    return Err(GameError::Unwinnable {
                        layout: at(layout, cell),
                        reason,
                    });
                }
                Game::Pacman(game)
            }
            (GameKind::Pong, Physics::Exact) => Game::Pong(Pong::from_layout(layout, dynamics)?),
            (GameKind::Pong, Physics::Authors) => {
                Game::AuthorsPong(AuthorsPong::from_layout(layout, dynamics)?)
            }
            (GameKind::Breakout, Physics::Exact) => Game::Breakout(Breakout::from_layout(layout)?),
            (GameKind::Breakout, Physics::Authors) => {
                Game::AuthorsBreakout(AuthorsBreakout::from_layout(layout)?)
            }
        })
    }

    /// Why no state of `states` (all the reachable ones, none a win) wins, by the game's rules,
    /// naming the item cell to blame when one stands in every state.
    pub fn unwinnable(&self, layout: &Layout, states: &[StateCode]) -> GameError {
        let (cell, reason) = match self {
            Game::Pacman(g) => match g.food_never_eaten(states) {
                Some(cell) => (
                    Some(cell),
                    format!(
                        "no reachable state has this food eaten: with a {} ghost PacMan always loses before he gets to it (moving onto the ghost, or the ghost onto him, loses)",
                        g.ghost()
                    ),
                ),
                None => (
                    None,
                    "no reachable state has all the food eaten: the ghost always catches PacMan first".into(),
                ),
            },
            Game::Breakout(_) | Game::AuthorsBreakout(_) => {
                let exact = match self {
                    Game::Breakout(g) => g,
                    Game::AuthorsBreakout(g) => g.exact(),
                    _ => unreachable!("matched above"),
                };
                match exact.brick_never_hit(states) {
                    Some(cell) => (
                        Some(cell),
                        "no reachable state has this brick destroyed: the ball's paths never touch it (walls around it, or the ball's angles)".to_string(),
                    ),
                    None => (
                        None,
                        "no reachable state has every brick destroyed: the ball is always lost first".into(),
                    ),
                }
            }
            Game::Pong(_) | Game::AuthorsPong(_) => (
                None,
                "no reachable state has the ball past the computer's paddle: it returns every ball".into(),
            ),
        };
        GameError::Unwinnable {
            layout: match cell {
                Some(cell) => at(layout, cell),
                None => layout.name.clone(),
            },
            reason,
        }
    }

    pub fn kind(&self) -> GameKind {
        match self {
            Game::Pacman(_) => GameKind::Pacman,
            Game::Pong(_) | Game::AuthorsPong(_) => GameKind::Pong,
            Game::Breakout(_) | Game::AuthorsBreakout(_) => GameKind::Breakout,
        }
    }

    /// The physics this game follows: `Exact` for PacMan whatever was asked for.
    pub fn physics(&self) -> Physics {
        match self {
            Game::AuthorsPong(_) | Game::AuthorsBreakout(_) => Physics::Authors,
            _ => Physics::Exact,
        }
    }

    /// Names of all actions of the game; an action is an index into this list. The
    /// authors' variants keep our names and meanings (see `games::authors`).
    pub fn action_names(&self) -> &'static [&'static str] {
        match self.kind() {
            GameKind::Pacman => pacman::ACTIONS,
            GameKind::Pong => pong::ACTIONS,
            GameKind::Breakout => breakout::ACTIONS,
        }
    }

    /// What a learner that sees only the picture keys its values by: for Pong (either
    /// physics) the state without the ball's direction (`pong::picture`), for the other
    /// games the state itself.
    pub fn observation_key(&self, s: StateCode) -> StateCode {
        match self.kind() {
            GameKind::Pong => pong::picture(s),
            _ => s,
        }
    }

    pub fn start(&self) -> StateCode {
        each_game!(self, g => g.start())
    }

    pub fn state_kind(&self, s: StateCode) -> StateKind {
        each_game!(self, g => g.state_kind(s))
    }

    /// Food left (PacMan) or bricks left (Breakout); 0 for Pong.
    pub fn items(&self, s: StateCode) -> u32 {
        each_game!(self, g => g.items(s))
    }

    /// The legal actions of a live state, in increasing action order.
    pub fn legal_actions(&self, s: StateCode, out: &mut Vec<u8>) {
        out.clear();
        each_game!(self, g => g.legal_actions(s, out))
    }

    /// The successor distribution of a live state under a legal action. Entries may repeat a
    /// state; the MDP builder merges them.
    pub fn successors(&self, s: StateCode, action: u8, out: &mut Vec<(StateCode, f64)>) {
        out.clear();
        each_game!(self, g => g.successors(s, action, out))
    }

    /// The state in readable form: positions as col,row of the layout text, remaining items.
    pub fn describe(&self, s: StateCode) -> String {
        each_game!(self, g => g.describe(s))
    }
}

/// `name:line:column` of a cell of the layout (1-based, as the text is read).
fn at(layout: &Layout, cell: Pos) -> String {
    format!(
        "{}:{}:{}",
        layout.name,
        cell.row as usize + 1,
        cell.col as usize + 1
    )
}

/// The move distribution of a chasing opponent (directional ghost, following paddle):
/// each legal move gets (1-p)/|legal|, and the moves that minimise `distance` share p.
pub(crate) fn chase_distribution<M: Copy>(
    legal: &[M],
    p: f64,
    distance: impl Fn(M) -> u32,
) -> Vec<(M, f64)> {
    let best = legal.iter().map(|&m| distance(m)).min().unwrap_or(0);
    let n_best = legal.iter().filter(|&&m| distance(m) == best).count() as f64;
    let n = legal.len() as f64;
    legal
        .iter()
        .map(|&m| {
            let chase = if distance(m) == best { p / n_best } else { 0.0 };
            (m, chase + (1.0 - p) / n)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dynamics_round_trip_and_errors() {
        for s in [
            "random",
            "directional:0.3",
            "teleporting:0.5",
            "following:0.6",
            "deterministic",
        ] {
            assert_eq!(s.parse::<Dynamics>().unwrap().to_string(), s);
        }
        assert!(matches!(
            "directional:1.5".parse::<Dynamics>(),
            Err(DynamicsError::BadProbability { .. })
        ));
        assert!(matches!(
            "directional".parse::<Dynamics>(),
            Err(DynamicsError::BadProbability { .. })
        ));
        assert!(matches!(
            "ghostly".parse::<Dynamics>(),
            Err(DynamicsError::Unknown(_))
        ));
        assert!(
            Dynamics::Teleporting(0.5)
                .check_fits(GameKind::Pong)
                .is_err()
        );
        assert!(
            Dynamics::Following(0.5)
                .check_fits(GameKind::Pacman)
                .is_err()
        );
        assert!(Dynamics::Random.check_fits(GameKind::Breakout).is_err());
    }

    #[test]
    fn chase_distribution_sums_to_one() {
        let d = chase_distribution(&[0u8, 1, 2, 3], 0.3, |m| [2, 1, 1, 3][m as usize]);
        let total: f64 = d.iter().map(|x| x.1).sum();
        assert!((total - 1.0).abs() < 1e-12);
        assert!((d[1].1 - (0.15 + 0.175)).abs() < 1e-12);
        assert!((d[0].1 - 0.175).abs() < 1e-12);
    }
}
