//! How a noisy jump plays in the authors' PacMan (`jump`, SPEC 8.1).
//!
//! Our default moves the game to the sampled state s' as a whole and pays r(s, s') of
//! SPEC 3. The authors' game loop instead plays the jump through its own rules. With
//! s = (PacMan p, ghost g, food F) and the sampled s' = (p', g', F'):
//!
//! 1. reward −1; PacMan moves to p', +10 if F has food at p' (only that cell counts);
//! 2. the food becomes F' (food elsewhere vanishes or reappears, with no reward);
//! 3. F' empty: win, +500, the ghost does not move, the episode ends;
//! 4. else p' = g (the ghost's *current* cell): lose, −500, the episode ends;
//! 5. else the ghost moves to g'; g' = p': lose, −500, the episode ends; else the new state
//!    is s'.
//!
//! On a standard successor this is the normal step: there p' is a neighbour of p, F' is F
//! less the food at p', and g' = g whenever the step ends before the ghost moves.
//!
//! **The recorded last state.** When the episode ends in step 3 or 4 the game stands at
//! (p', g, F') (the ghost never moved to g'). We record the enumerated state with that
//! identity if the table has it (a win or lose state, since win and lose are read off the
//! positions and food), else s' itself; in step 5 the game stands at s' = (p', p', F'), a lose
//! state of the table. The recorded state is what the learner sees as its next state (for the
//! exploration counts) but the episode ends whatever its kind: the learner's update bootstraps
//! on nothing, as at any terminal state.

use std::collections::HashMap;

use crate::games::pacman::{pack, unpack};
use crate::games::{Game, StateCode};
use crate::mdp::{ITEM_REWARD, Mdp, STEP_REWARD, TERMINAL_REWARD};

/// The jump rules of one PacMan MDP, with the index from state identity to state number
/// that the recorded last state needs.
#[derive(Debug, Clone)]
pub struct PacmanJump {
    index: HashMap<StateCode, u32>,
}

impl PacmanJump {
    /// The jump rules of `mdp`; `None` unless it is a PacMan MDP (Pong and Breakout jumps
    /// move to s' as a whole in the authors' code too).
    pub fn new(mdp: &Mdp) -> Option<PacmanJump> {
        if !matches!(mdp.game, Game::Pacman(_)) {
            return None;
        }
        let index = mdp
            .code
            .iter()
            .enumerate()
            .map(|(i, &c)| (c, i as u32))
            .collect();
        Some(PacmanJump { index })
    }

    /// Plays the jump from state `s` to the sampled state `s2`: (recorded next state,
    /// reward, whether the episode ends).
    pub fn play(&self, mdp: &Mdp, s: usize, s2: usize) -> (usize, f64, bool) {
        let Game::Pacman(game) = &mdp.game else {
            unreachable!("PacmanJump::new accepts PacMan MDPs only")
        };
        let (_, ghost, food) = unpack(mdp.code[s]);
        let (pac2, ghost2, food2) = unpack(mdp.code[s2]);
        let mut reward = STEP_REWARD;
        if game.food_at(food, pac2) {
            reward += ITEM_REWARD;
        }
        if food2 == 0 {
            let last = self.recorded(pack(pac2, ghost, food2), s2);
            return (last, reward + TERMINAL_REWARD, true);
        }
        if pac2 == ghost {
            let last = self.recorded(pack(pac2, ghost, food2), s2);
            return (last, reward - TERMINAL_REWARD, true);
        }
        if ghost2 == pac2 {
            return (s2, reward - TERMINAL_REWARD, true);
        }
        (s2, reward, false)
    }

    /// The enumerated state of `code`, else `fallback` (the sampled s').
    fn recorded(&self, code: StateCode, fallback: usize) -> usize {
        self.index.get(&code).map_or(fallback, |&i| i as usize)
    }
}
