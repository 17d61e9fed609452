//! Grid PacMan with one ghost (SPEC 2.1). These rules reproduce the authors' state counts.
//!
//! State: (PacMan cell, ghost cell, remaining food). One step with action a:
//! 1. PacMan moves; food on his new cell is eaten.
//! 2. No food left: win (the ghost does not move; win beats lose).
//! 3. Else PacMan on the ghost's cell: lose.
//! 4. Else the ghost moves by its distribution, seeing PacMan at his new cell; landing on
//!    PacMan loses. Swapping cells does not kill.

use crate::games::{Dynamics, StateCode, StateKind, chase_distribution};
use crate::layout::{Layout, LayoutError, Pos};

pub const ACTIONS: &[&str] = &["North", "South", "East", "West"];
const MOVES: [(i32, i32); 4] = [(0, -1), (0, 1), (1, 0), (-1, 0)];
/// Food is a bitmask in the state code.
const MAX_FOOD: usize = 64;

#[derive(Debug, Clone)]
pub struct Pacman {
    width: usize,
    /// Cell index of every non-wall cell, in reading order.
    open_cells: Vec<u16>,
    /// For each cell, the neighbour cell in each of the four directions, if not a wall.
    neighbours: Vec<[Option<u16>; 4]>,
    /// For each cell, its bit in the food mask.
    food_bit: Vec<Option<u8>>,
    food_cells: Vec<u16>,
    start: StateCode,
    ghost: Dynamics,
}

/// Packs (pac, ghost, food) into a code: bits 0-15 PacMan, 16-31 ghost, 32-95 food.
pub fn pack(pac: u16, ghost: u16, food: u64) -> StateCode {
    pac as u128 | (ghost as u128) << 16 | (food as u128) << 32
}

/// (PacMan cell, ghost cell, food mask) of a code.
pub fn unpack(s: StateCode) -> (u16, u16, u64) {
    (s as u16, (s >> 16) as u16, (s >> 32) as u64)
}

impl Pacman {
    pub fn from_layout(layout: &Layout, ghost: Dynamics) -> Result<Pacman, LayoutError> {
        let one = |c: u8, what: &str| -> Result<Pos, LayoutError> {
            match layout.find(c).as_slice() {
                [p] => Ok(*p),
                [] => Err(layout.error(format!("no {what} ('{}') in the layout", c as char))),
                [_, second, ..] => Err(layout.error_at(
                    *second,
                    format!(
                        "a second {what} ('{}'): exactly one is supported",
                        c as char
                    ),
                )),
            }
        };
        let pac = one(b'P', "PacMan")?;
        let ghost_pos = one(b'G', "ghost")?;
        let food = layout.find(b'.');
        if food.is_empty() {
            return Err(layout.error("no food ('.') in the layout: the game could never be won"));
        }
        if food.len() > MAX_FOOD {
            return Err(layout.error_at(food[MAX_FOOD], format!("more than {MAX_FOOD} food cells")));
        }
        for p in layout.positions() {
            let c = layout.at(p);
            if matches!(c, b'|' | b'B' | b'_') {
                return Err(layout.error_at(p, format!("{:?} is not a PacMan piece", c as char)));
            }
        }
        let w = layout.width;
        let idx = |p: Pos| (p.row as usize * w + p.col as usize) as u16;
        let mut neighbours = vec![[None; 4]; w * layout.height];
        let mut open_cells = Vec::new();
        for p in layout.positions().filter(|&p| !layout.is_wall(p)) {
            open_cells.push(idx(p));
            for (d, (dc, dr)) in MOVES.iter().enumerate() {
                // The border is all wall, so a neighbour of an open cell is inside the grid.
                let q = Pos {
                    col: (p.col as i32 + dc) as u8,
                    row: (p.row as i32 + dr) as u8,
                };
                if !layout.is_wall(q) {
                    neighbours[idx(p) as usize][d] = Some(idx(q));
                }
            }
        }
        let mut food_bit = vec![None; w * layout.height];
        for (bit, &p) in food.iter().enumerate() {
            food_bit[idx(p) as usize] = Some(bit as u8);
        }
        let all_food = if food.len() == 64 {
            u64::MAX
        } else {
            (1u64 << food.len()) - 1
        };
        Ok(Pacman {
            width: w,
            open_cells,
            neighbours,
            food_bit,
            food_cells: food.iter().map(|&p| idx(p)).collect(),
            start: pack(idx(pac), idx(ghost_pos), all_food),
            ghost,
        })
    }

    pub fn start(&self) -> StateCode {
        self.start
    }

    /// Why the grid alone makes the game unwinnable, with the cell to blame: PacMan walled in
    /// (no open cell beside his), or a food cell he cannot reach over open cells (winning
    /// needs every food eaten). The ghost is not considered here (see
    /// [`food_never_eaten`](Self::food_never_eaten)).
    pub fn unreachable_food(&self) -> Option<(Pos, String)> {
        let pac = unpack(self.start).0;
        if self.neighbours[pac as usize].iter().all(Option::is_none) {
            return Some((
                self.pos(pac),
                "PacMan is walled in: no open cell is next to his, so he can never move".into(),
            ));
        }
        let mut reached = vec![false; self.neighbours.len()];
        let mut frontier = vec![pac];
        reached[pac as usize] = true;
        while let Some(cell) = frontier.pop() {
            for &n in self.neighbours[cell as usize].iter().flatten() {
                if !std::mem::replace(&mut reached[n as usize], true) {
                    frontier.push(n);
                }
            }
        }
        let food = self.food_cells.iter().find(|&&f| !reached[f as usize])?;
        let p = self.pos(pac);
        Some((
            self.pos(*food),
            format!(
                "this food cannot be reached from PacMan (line {}, column {}) over open cells",
                p.row as usize + 1,
                p.col as usize + 1
            ),
        ))
    }

    /// The ghost's dynamics.
    pub fn ghost(&self) -> Dynamics {
        self.ghost
    }

    /// The first food cell (in reading order) uneaten in every one of `states`, if any.
    pub fn food_never_eaten(&self, states: &[StateCode]) -> Option<Pos> {
        let always = states.iter().fold(u64::MAX, |m, &s| m & unpack(s).2);
        (0..self.food_cells.len())
            .find(|&b| always >> b & 1 == 1)
            .map(|b| self.pos(self.food_cells[b]))
    }

    /// Whether the food mask `food` has food on `cell`.
    pub fn food_at(&self, food: u64, cell: u16) -> bool {
        self.food_bit[cell as usize].is_some_and(|bit| food >> bit & 1 == 1)
    }

    pub fn state_kind(&self, s: StateCode) -> StateKind {
        let (pac, ghost, food) = unpack(s);
        if food == 0 {
            StateKind::Win
        } else if pac == ghost {
            StateKind::Lose
        } else {
            StateKind::Live
        }
    }

    pub fn items(&self, s: StateCode) -> u32 {
        unpack(s).2.count_ones()
    }

    pub fn legal_actions(&self, s: StateCode, out: &mut Vec<u8>) {
        let (pac, _, _) = unpack(s);
        out.extend((0..4u8).filter(|&a| self.neighbours[pac as usize][a as usize].is_some()));
    }

    pub fn successors(&self, s: StateCode, action: u8, out: &mut Vec<(StateCode, f64)>) {
        let (pac, ghost, mut food) = unpack(s);
        let pac = self.neighbours[pac as usize][action as usize]
            .expect("successors of an illegal action");
        if let Some(bit) = self.food_bit[pac as usize] {
            food &= !(1u64 << bit);
        }
        if food == 0 || pac == ghost {
            out.push((pack(pac, ghost, food), 1.0));
            return;
        }
        for (g, p) in self.ghost_moves(ghost, pac) {
            out.push((pack(pac, g, food), p));
        }
    }

    /// Where the ghost at `ghost` goes, with PacMan already at `pac`.
    fn ghost_moves(&self, ghost: u16, pac: u16) -> Vec<(u16, f64)> {
        let legal: Vec<u16> = self.neighbours[ghost as usize]
            .iter()
            .flatten()
            .copied()
            .collect();
        let uniform = |cells: &[u16], weight: f64| -> Vec<(u16, f64)> {
            cells
                .iter()
                .map(|&c| (c, weight / cells.len() as f64))
                .collect()
        };
        match self.ghost {
            Dynamics::Random => uniform(&legal, 1.0),
            Dynamics::Directional(p) => chase_distribution(&legal, p, |c| self.manhattan(c, pac)),
            Dynamics::Teleporting(p) => {
                let elsewhere: Vec<u16> = self
                    .open_cells
                    .iter()
                    .copied()
                    .filter(|&c| c != ghost)
                    .collect();
                let mut moves = uniform(&legal, 1.0 - p);
                moves.extend(uniform(&elsewhere, p));
                moves
            }
            Dynamics::Following(_) | Dynamics::Deterministic => {
                unreachable!("checked by Game::new")
            }
        }
    }

    fn manhattan(&self, a: u16, b: u16) -> u32 {
        let (a, b) = (self.pos(a), self.pos(b));
        a.col.abs_diff(b.col) as u32 + a.row.abs_diff(b.row) as u32
    }

    fn pos(&self, cell: u16) -> Pos {
        Pos {
            col: (cell as usize % self.width) as u8,
            row: (cell as usize / self.width) as u8,
        }
    }

    /// The pieces of a state as cell indices of the layout grid (row · width + col): PacMan's
    /// cell, the ghost's, and the cells whose food remains. For observers such as DQN's
    /// grid input, which must not depend on how a `StateCode` is packed.
    pub fn pieces(&self, s: StateCode) -> (usize, usize, impl Iterator<Item = usize> + '_) {
        let (pac, ghost, food) = unpack(s);
        let left = (0..self.food_cells.len())
            .filter(move |b| food >> b & 1 == 1)
            .map(|b| self.food_cells[b] as usize);
        (pac as usize, ghost as usize, left)
    }

    pub fn describe(&self, s: StateCode) -> String {
        let (pac, ghost, food) = unpack(s);
        let left: Vec<String> = (0..self.food_cells.len())
            .filter(|b| food >> b & 1 == 1)
            .map(|b| self.pos(self.food_cells[b]).to_string())
            .collect();
        format!(
            "pacman={} ghost={} food={}",
            self.pos(pac),
            self.pos(ghost),
            left.join(";")
        )
    }
}
