//! The authors' Pong and Breakout physics, as their enumerator builds it (SPEC 8 item 5;
//! the specification is `authors/pong_breakout.md`, "their code" below is Bono et al.'s
//! `serenabono/Pong`). This module holds what both games share: the field's walls and the
//! `wall_bounce` routine with its quirks; `pong` and `breakout` hold the steps.
//!
//! Both games keep our exact games' state encoding, pieces, actions and terminal test (they
//! wrap the exact game and replace only its step), so a state has the same code under both
//! physics and the agents' actions mean the same screen moves. Coordinates are the layout
//! text's `col,row` (row grows downwards); their internal frames are translated once, here.
//!
//! **Dead ends.** When, at the ball's turn, the ball sits in a paddle's column (Pong) or on
//! the paddle row (Breakout) and that paddle has just moved off it, their ball has no legal
//! move: the step ends with the paddles moved and the ball where it was. That state always
//! has the identity of a terminal state (the ball on an uncovered row of a paddle column, or
//! on the paddle row off the paddle), and their game loop ends the episode there with ±500
//! (a lose, or a win when the computer's paddle moved away). We do the same: the successor
//! is that state, classified by the exact game's terminal test (lose, or win at the
//! computer's column), rewarded by SPEC 3's rule (-501 or +499), and enumerated as a state
//! of the MDP like any other. In Pong p1/p2 every such state is also reached by a real ball
//! move, so it is one of their table's keys anyway. In Breakout b3 two are not (their
//! noise build fails on them): we keep them as two more terminal lose states, so our b3 has
//! 59 states, the 57 of their table plus these two (the ids 57 and 58 their table points
//! to). Every successor is then an enumerated state, and a noisy step may jump there too.
//! `Step::dead_end` marks these successors, so their table's figures (keys, dead-end
//! entries, non-key successors) can be recounted from ours.

pub mod breakout;
pub mod pong;

use crate::games::StateCode;
use crate::layout::{Layout, Pos};

pub use breakout::AuthorsBreakout;
pub use pong::AuthorsPong;

/// A ball direction `(dc, dr)` in text coordinates: `dr = -1` is up the screen.
pub type Dir = (i8, i8);

/// One successor of a step under the authors' physics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub next: StateCode,
    pub prob: f64,
    /// The ball had no legal move (see the module doc): `next` is the intermediate state
    /// with the paddles moved and the ball unchanged.
    pub dead_end: bool,
}

/// Which cells are walls. Outside the grid counts as wall, so that a ball their rules put
/// into a wall cell on the border (possible only in unusual user layouts) is still handled.
#[derive(Debug, Clone)]
pub(crate) struct Field {
    width: usize,
    height: usize,
    wall: Vec<bool>,
}

impl Field {
    pub(crate) fn of(layout: &Layout) -> Field {
        Field {
            width: layout.width,
            height: layout.height,
            wall: layout.positions().map(|p| layout.is_wall(p)).collect(),
        }
    }

    /// Their `free(cell)`: not a wall. Paddle cells and bricks are free; nothing else blocks.
    pub(crate) fn free(&self, col: i32, row: i32) -> bool {
        col >= 0
            && row >= 0
            && (col as usize) < self.width
            && (row as usize) < self.height
            && !self.wall[row as usize * self.width + col as usize]
    }

    fn free_at(&self, (col, row): (i32, i32), (dc, dr): Dir) -> bool {
        self.free(col + dc as i32, row + dr as i32)
    }
}

/// The per-game constants of `wall_bounce`, translated from their frames.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BounceRules {
    /// Their fixed direction order, tried when the reflection is blocked too.
    fallback: [Dir; 6],
    /// The `dr` of their "Up*" diagonals: Pong's frame does not flip y, so its "Up" is
    /// down the screen (+1); Breakout's is up the screen (-1).
    up_dr: i8,
}

/// Pong: their Upleft, Upright, DownLeft, DownRight, West, East in text coordinates.
pub(crate) const PONG_BOUNCE: BounceRules = BounceRules {
    fallback: [(1, 1), (-1, 1), (1, -1), (-1, -1), (1, 0), (-1, 0)],
    up_dr: 1,
};

/// Breakout: their Upleft, Upright, DownLeft, DownRight, Up, Down in text coordinates.
pub(crate) const BREAKOUT_BOUNCE: BounceRules = BounceRules {
    fallback: [(-1, -1), (1, -1), (-1, 1), (1, 1), (0, -1), (0, 1)],
    up_dr: -1,
};

/// Their `wall_bounce`: the ball at `cell` moving `v` keeps `v` if the cell ahead is free;
/// else it reflects off the one adjacent wall (or, with none or several, by the quirky
/// rules of `reflect`), and if that is blocked too, takes the first free direction of the
/// fallback order. `None` if no direction at all is free: their ball then has no legal
/// move (a dead end); no cell of the paper's layouts is like that.
pub(crate) fn wall_bounce(field: &Field, rules: &BounceRules, cell: Pos, v: Dir) -> Option<Dir> {
    let at = (cell.col as i32, cell.row as i32);
    if field.free_at(at, v) {
        return Some(v);
    }
    // Inward normals of the adjacent walls; only a single one counts as a normal.
    let normals: Vec<Dir> = [(0, -1), (0, 1), (-1, 0), (1, 0)]
        .into_iter()
        .filter(|&o| !field.free_at(at, o))
        .map(|(dc, dr)| (-dc, -dr))
        .collect();
    let n = match normals.as_slice() {
        [one] => Some(*one),
        _ => None,
    };
    let rv = reflect(v, n, rules.up_dr);
    if field.free_at(at, rv) {
        return Some(rv);
    }
    rules.fallback.into_iter().find(|&d| field.free_at(at, d))
}

/// Their `reverseDirection`, branch for branch. The last branch ("unchanged") stands for two
/// cases of theirs that compute a value but do not return it: the ball stays blocked and
/// the fallback order decides. This is why a Breakout ball at an outside corner flips only
/// its vertical component (pong_breakout.md 3.6).
fn reflect((dc, dr): Dir, n: Option<Dir>, up_dr: i8) -> Dir {
    if dc == 0 || dr == 0 {
        return (-dc, -dr);
    }
    if n == Some((0, -dr)) {
        return (dc, -dr);
    }
    if n == Some((-dc, 0)) {
        return (-dc, dr);
    }
    if dr == up_dr {
        return (-dc, -dr);
    }
    if n == Some((dc, 0)) {
        return (-dc, -dr);
    }
    (dc, dr)
}

/// `cell + d`, for a move the rules have already checked lands inside the grid.
pub(crate) fn offset(cell: Pos, (dc, dr): Dir) -> Pos {
    Pos {
        col: (cell.col as i32 + dc as i32) as u8,
        row: (cell.row as i32 + dr as i32) as u8,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(text: &str) -> Field {
        Field::of(&Layout::parse("t", text).unwrap())
    }

    #[test]
    fn reflect_branches() {
        // Plain reversal of a horizontal (Pong) or vertical (Breakout) ball.
        assert_eq!(reflect((1, 0), Some((-1, 0)), 1), (-1, 0));
        assert_eq!(reflect((0, -1), None, -1), (0, 1));
        // A wall ahead above/below flips dr, beside flips dc.
        assert_eq!(reflect((1, -1), Some((0, 1)), -1), (1, 1));
        assert_eq!(reflect((1, 1), Some((-1, 0)), -1), (-1, 1));
        // No single normal: an "Up*" diagonal flips both, any other stays unchanged.
        assert_eq!(reflect((1, -1), None, -1), (-1, 1));
        assert_eq!(reflect((-1, 1), None, -1), (-1, 1));
    }

    #[test]
    fn breakout_outside_corner_uses_the_fallback() {
        // b1's shelf end: the ball at (5,2) moving (-1,+1) with only (4,3) walled.
        let f = field(include_str!("../../../configs/layouts/b1.lay"));
        let d = wall_bounce(&f, &BREAKOUT_BOUNCE, Pos { col: 5, row: 2 }, (-1, 1));
        assert_eq!(d, Some((-1, -1)));
    }
}
