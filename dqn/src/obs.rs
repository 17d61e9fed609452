//! The network's input (SPEC 7): the layout's grid, uncropped, as one 0/1 channel per kind
//! of cell, channels last: value (row, col, channel) is at `(row · width + col) · CHANNELS +
//! channel`. The observation is a pure function of a state's identity (its `StateCode`), so
//! the same state looks the same in every MDP of the layout: a G agent meets a target's
//! states as they are.

use indoor_core::games::Game;
use indoor_core::layout::Layout;
use indoor_core::mdp::Mdp;

use crate::DqnError;

pub const WALL: usize = 0;
pub const FOOD: usize = 1;
pub const PACMAN: usize = 2;
pub const GHOST: usize = 3;
/// Walls, food, PacMan, ghost.
pub const CHANNELS: usize = 4;

/// Grid size of the observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Grid {
    pub height: usize,
    pub width: usize,
}

impl Grid {
    pub fn of(layout: &Layout) -> Grid {
        Grid {
            height: layout.height,
            width: layout.width,
        }
    }

    /// Floats in one observation.
    pub fn len(&self) -> usize {
        self.height * self.width * CHANNELS
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Every state's observation of one MDP, computed once: states are few (≤ a few thousand)
/// and an observation is 196 to 308 floats, while a replay minibatch reads 64 of them a step.
#[derive(Debug, Clone)]
pub struct Observations {
    pub grid: Grid,
    values: Vec<f32>,
}

impl Observations {
    /// The observations of all states of `mdp`, a PacMan MDP on `layout`.
    pub fn new(layout: &Layout, mdp: &Mdp) -> Result<Observations, DqnError> {
        let Game::Pacman(game) = &mdp.game else {
            return Err(DqnError::NotPacman(mdp.name.clone()));
        };
        let grid = Grid::of(layout);
        let mut walls = vec![0.0; grid.len()];
        for p in layout.positions().filter(|&p| layout.is_wall(p)) {
            walls[(p.row as usize * grid.width + p.col as usize) * CHANNELS + WALL] = 1.0;
        }
        let mut values = Vec::with_capacity(grid.len() * mdp.n_states());
        for &code in &mdp.code {
            let at = values.len();
            values.extend_from_slice(&walls);
            let (pac, ghost, food) = game.pieces(code);
            let cell = &mut values[at..];
            for f in food {
                cell[f * CHANNELS + FOOD] = 1.0;
            }
            cell[pac * CHANNELS + PACMAN] = 1.0;
            cell[ghost * CHANNELS + GHOST] = 1.0;
        }
        Ok(Observations { grid, values })
    }

    /// Bytes of the observations.
    pub fn bytes(&self) -> usize {
        crate::allocated(&self.values)
    }

    /// The observation of state `s`.
    pub fn get(&self, s: usize) -> &[f32] {
        let n = self.grid.len();
        &self.values[s * n..(s + 1) * n]
    }
}
