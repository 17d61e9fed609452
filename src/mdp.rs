//! The explicit MDP of a game variant (SPEC 3): every state reachable from the start,
//! numbered in breadth-first order (start = 0), and a sparse transition table.
//!
//! Layout of the table: the legal actions of state `s` are the *rows*
//! `row_start[s] .. row_start[s + 1]`; row `r` is action `row_action[r]` and its successors
//! are the *entries* `entry_start[r] .. entry_start[r + 1]` (next state, probability,
//! reward). Agents keep one Q value per row, so a Q table is a flat `Vec<f64>`.

use std::collections::HashMap;
use std::collections::hash_map::Entry;

use crate::games::{Dynamics, Game, GameError, Physics, StateCode, StateKind};
use crate::layout::{GameKind, Layout};
use crate::seed::stable_hash;

/// Reward of every step.
pub const STEP_REWARD: f64 = -1.0;
/// Reward per food eaten or brick destroyed.
pub const ITEM_REWARD: f64 = 10.0;
/// Reward for reaching a win (+) or lose (-) state.
pub const TERMINAL_REWARD: f64 = 500.0;

/// The most states an explicit MDP may have (a user's big layout gets an error, not an
/// exhausted machine): about 0.5 GB at the cap. The paper's largest has 4153 (the authors'
/// Pong p2), so this leaves a factor of 480 for layouts of one's own.
pub const MAX_STATES: usize = 2_000_000;

/// The most transition entries an explicit MDP may have (a teleporting ghost makes every row
/// as wide as the open cells): 24 × this many bytes at the cap, about 1.2 GB.
pub const MAX_ENTRIES: usize = 50_000_000;

/// A finite MDP with its states' identities.
#[derive(Debug, Clone)]
pub struct Mdp {
    /// `layout/dynamics`, e.g. `v2/directional:0.3`; `layout/dynamics/authors` under the
    /// authors' physics.
    pub name: String,
    pub game: Game,
    pub dynamics: Dynamics,
    /// A stable 64-bit identity of (layout cells, dynamics, physics where it applies): the
    /// same on every machine.
    pub identity: u64,
    pub kind: Vec<StateKind>,
    /// Food or bricks left in each state.
    pub items: Vec<u32>,
    /// Each state's canonical identity (positions and contents).
    pub code: Vec<StateCode>,
    pub row_start: Vec<u32>,
    pub row_action: Vec<u8>,
    pub entry_start: Vec<u32>,
    pub next: Vec<u32>,
    pub prob: Vec<f64>,
    pub reward: Vec<f64>,
}

impl Mdp {
    /// Builds the MDP of `layout` under `dynamics` by enumerating all reachable states.
    pub fn build(layout: &Layout, dynamics: Dynamics) -> Result<Mdp, GameError> {
        Mdp::build_with_physics(layout, dynamics, Physics::Exact)
    }

    /// `build` under the given ball physics (`Physics::Authors`: SPEC 8 item 5; no effect on
    /// PacMan). With `Physics::Exact` this is `build`, byte for byte.
    pub fn build_with_physics(
        layout: &Layout,
        dynamics: Dynamics,
        physics: Physics,
    ) -> Result<Mdp, GameError> {
        let game = Game::with_physics(layout, dynamics, physics)?;
        let physics = game.physics();
        let mut index: HashMap<StateCode, u32> = HashMap::new();
        let mut code = vec![game.start()];
        index.insert(game.start(), 0);
        let (mut kind, mut items) = (Vec::new(), Vec::new());
        let (mut row_start, mut row_action, mut entry_start) = (vec![0u32], Vec::new(), vec![0u32]);
        let (mut next, mut prob) = (Vec::new(), Vec::new());
        let (mut actions, mut succ) = (Vec::new(), Vec::new());
        // Successors of one row, merged by state in order of first appearance.
        let mut merged: Vec<(u32, f64)> = Vec::new();
        let mut s = 0;
        while s < code.len() {
            // Checked as the frontier grows, so that the error comes at the cap, not after
            // the whole (possibly astronomically large) state space was allocated.
            if code.len() > MAX_STATES {
                return Err(GameError::TooManyStates {
                    layout: layout.name.clone(),
                    limit: MAX_STATES,
                });
            }
            if next.len() > MAX_ENTRIES {
                return Err(GameError::TooManyEntries {
                    layout: layout.name.clone(),
                    limit: MAX_ENTRIES,
                    states: code.len(),
                });
            }
            let state = code[s];
            let k = game.state_kind(state);
            kind.push(k);
            items.push(game.items(state));
            if k == StateKind::Live {
                game.legal_actions(state, &mut actions);
                for &a in &actions {
                    game.successors(state, a, &mut succ);
                    merged.clear();
                    for &(t, p) in &succ {
                        let id = match index.entry(t) {
                            Entry::Occupied(e) => *e.get(),
                            Entry::Vacant(e) => {
                                code.push(t);
                                *e.insert(code.len() as u32 - 1)
                            }
                        };
                        match merged.iter_mut().find(|(j, _)| *j == id) {
                            Some(m) => m.1 += p,
                            None => merged.push((id, p)),
                        }
                    }
                    for &(j, p) in merged.iter().filter(|(_, p)| *p > 0.0) {
                        next.push(j);
                        prob.push(p);
                    }
                    row_action.push(a);
                    entry_start.push(next.len() as u32);
                }
            }
            row_start.push(row_action.len() as u32);
            s += 1;
        }
        // An MDP with no win is no experiment (its values only measure how long a loss
        // takes); say which rule makes it so instead of training on it.
        if !kind.contains(&StateKind::Win) {
            return Err(game.unwinnable(layout, &code));
        }
        let identity = mdp_identity_with_physics(layout, dynamics, physics);
        let name = match physics {
            Physics::Exact => format!("{}/{}", layout.name, dynamics),
            Physics::Authors => format!("{}/{}/authors", layout.name, dynamics),
        };
        let mut mdp = Mdp {
            name,
            game,
            dynamics,
            identity,
            kind,
            items,
            code,
            row_start,
            row_action,
            entry_start,
            next,
            prob,
            reward: Vec::new(),
        };
        mdp.reward = (0..mdp.n_rows())
            .flat_map(|r| {
                let s = mdp.row_state(r);
                let entries = mdp.entries(r);
                entries.map(move |e| (s, e))
            })
            .map(|(s, e)| mdp.reward_of(s, mdp.next[e] as usize))
            .collect();
        Ok(mdp)
    }

    pub fn game_kind(&self) -> GameKind {
        self.game.kind()
    }

    /// The physics the game follows (`Exact` for PacMan whatever was asked for). Read from
    /// the game rather than stored, so that an `Mdp` written out field by field (a test's
    /// hand-made MDP) needs nothing new.
    pub fn physics(&self) -> Physics {
        self.game.physics()
    }

    #[inline]
    pub fn n_states(&self) -> usize {
        self.kind.len()
    }

    #[inline]
    pub fn n_rows(&self) -> usize {
        self.row_action.len()
    }

    pub fn n_entries(&self) -> usize {
        self.next.len()
    }

    /// The rows (legal actions) of state `s`.
    #[inline]
    pub fn rows(&self, s: usize) -> std::ops::Range<usize> {
        self.row_start[s] as usize..self.row_start[s + 1] as usize
    }

    /// The entries (successors) of row `r`.
    #[inline]
    pub fn entries(&self, r: usize) -> std::ops::Range<usize> {
        self.entry_start[r] as usize..self.entry_start[r + 1] as usize
    }

    /// The state a row belongs to (binary search; for building and export, not hot loops).
    pub fn row_state(&self, r: usize) -> usize {
        self.row_start.partition_point(|&x| x as usize <= r) - 1
    }

    /// r(s, s') = -1 + 10·(items removed) + 500 if s' wins, -500 if s' loses (SPEC 3).
    /// Defined for every pair, so that noise-injected jumps have a reward too.
    #[inline]
    pub fn reward_of(&self, s: usize, s2: usize) -> f64 {
        let removed = self.items[s].saturating_sub(self.items[s2]);
        let terminal = match self.kind[s2] {
            StateKind::Win => TERMINAL_REWARD,
            StateKind::Lose => -TERMINAL_REWARD,
            StateKind::Live => 0.0,
        };
        STEP_REWARD + ITEM_REWARD * removed as f64 + terminal
    }

    pub fn count(&self, k: StateKind) -> usize {
        self.kind.iter().filter(|&&x| x == k).count()
    }

    /// For each state of `self`, the state with the same identity in `other`, if any.
    pub fn match_states(&self, other: &Mdp) -> Vec<Option<u32>> {
        let index: HashMap<StateCode, u32> = other
            .code
            .iter()
            .enumerate()
            .map(|(i, &c)| (c, i as u32))
            .collect();
        self.code.iter().map(|c| index.get(c).copied()).collect()
    }

    /// For each row of `self`, the row of `other` with the same state identity and action.
    /// `None` where `other` never has that state (a G agent's unknown state: Q = 0).
    pub fn match_rows(&self, other: &Mdp) -> Vec<Option<u32>> {
        let states = self.match_states(other);
        let mut out = Vec::with_capacity(self.n_rows());
        for (s, t) in states.iter().enumerate() {
            for r in self.rows(s) {
                let a = self.row_action[r];
                out.push(t.and_then(|t| {
                    other
                        .rows(t as usize)
                        .find(|&r2| other.row_action[r2] == a)
                        .map(|r2| r2 as u32)
                }));
            }
        }
        out
    }
}

/// A stable identity of an MDP: the layout's cells and the dynamics, hashed.
pub fn mdp_identity(layout: &Layout, dynamics: Dynamics) -> u64 {
    let mut bytes = Vec::new();
    for p in layout.positions() {
        bytes.push(layout.at(p));
    }
    bytes.extend_from_slice(format!("|{}x{}|{}", layout.width, layout.height, dynamics).as_bytes());
    stable_hash(&bytes)
}

/// `mdp_identity` with the physics: the same value for `Exact` (and for PacMan, which the
/// physics does not change), another one for the authors' Pong and Breakout, so that their
/// noise draws are their own.
pub fn mdp_identity_with_physics(layout: &Layout, dynamics: Dynamics, physics: Physics) -> u64 {
    let base = mdp_identity(layout, dynamics);
    match (physics, layout.game) {
        (Physics::Exact, _) | (_, GameKind::Pacman) => base,
        (Physics::Authors, _) => {
            let mut bytes = base.to_le_bytes().to_vec();
            bytes.extend_from_slice(b"|physics=authors");
            stable_hash(&bytes)
        }
    }
}
