//! Breakout (SPEC 2.3; physics in docs/games.md). Noise-free Breakout is deterministic.
//!
//! State: paddle's left cell, ball cell and direction (dx ∈ {-1, 0, 1}, dy = ±1), remaining
//! bricks. A step: the paddle moves (West, East, Stop), then the ball:
//! 1. side: if dx ≠ 0 and the cell beside the ball (x+dx, y) is blocked, it is hit, dx flips;
//! 2. vertical: if the cell above/below (x, y+dy) is blocked, it is hit, dy flips;
//! 3. corner: if neither was hit and the diagonal cell (x+dx, y+dy) is blocked, it is hit,
//!    both flip;
//! 4. every brick hit is destroyed (+10 each); the ball moves to (x+dx, y+dy) with its new
//!    direction, unless that cell is still blocked, in which case it stays this step;
//! 5. on the paddle row, a ball over the paddle bounces up: off the left cell it goes
//!    up-left (dx = -1), off the right cell up-right (dx = +1), off the centre it keeps its
//!    dx (a mirror); a ball on the paddle row off the paddle is lost (terminal).
//!
//! "Blocked" = wall or a remaining brick. No bricks left: win (beats a lost ball).

use crate::games::{StateCode, StateKind};
use crate::layout::{Layout, LayoutError, Pos};

pub const ACTIONS: &[&str] = &["West", "East", "Stop"];
pub(crate) const WEST: u8 = 0;
pub(crate) const EAST: u8 = 1;
pub const BRICK_WIDTH: usize = 3;
const MAX_BRICKS: usize = 64;

#[derive(Debug, Clone)]
pub struct Breakout {
    width: usize,
    walls: Vec<bool>,
    /// For each cell, the brick covering it.
    pub(crate) brick_at: Vec<Option<u8>>,
    /// Each brick's leftmost cell.
    pub(crate) bricks: Vec<Pos>,
    pub(crate) paddle_row: u8,
    start: StateCode,
}

/// The state encoding, shared with the authors' Breakout (`games::authors::breakout`), so
/// that the same paddle, ball and bricks have the same code under both physics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct State {
    pub(crate) paddle_left: u8,
    pub(crate) x: u8,
    pub(crate) y: u8,
    pub(crate) dx: i8,
    pub(crate) dy: i8,
    pub(crate) bricks: u64,
}

impl State {
    pub(crate) fn pack(self) -> StateCode {
        self.paddle_left as u128
            | (self.x as u128) << 8
            | (self.y as u128) << 16
            | ((self.dx + 1) as u128) << 24
            | ((self.dy + 1) as u128) << 32
            | (self.bricks as u128) << 40
    }
    pub(crate) fn unpack(s: StateCode) -> State {
        State {
            paddle_left: s as u8,
            x: (s >> 8) as u8,
            y: (s >> 16) as u8,
            dx: (s >> 24) as u8 as i8 - 1,
            dy: (s >> 32) as u8 as i8 - 1,
            bricks: (s >> 40) as u64,
        }
    }
}

impl Breakout {
    pub fn from_layout(layout: &Layout) -> Result<Breakout, LayoutError> {
        let w = layout.width;
        for p in layout.positions() {
            let c = layout.at(p);
            if matches!(c, b'P' | b'G' | b'|') {
                return Err(layout.error_at(p, format!("{:?} is not a Breakout piece", c as char)));
            }
        }
        let paddles = layout.find(b'_');
        let left = match paddles.as_slice() {
            [l, r]
                if r.row == l.row
                    && r.col == l.col + 2
                    && layout.at(Pos {
                        col: l.col + 1,
                        row: l.row,
                    }) == b'.' =>
            {
                *l
            }
            [] => {
                return Err(layout.error(
                    "no paddle: a Breakout layout needs '_._' (the ball on the paddle centre)",
                ));
            }
            [first, ..] => {
                return Err(layout.error_at(
                    *first,
                    "the paddle must be written '_._' once: 3 cells, the ball on its centre",
                ));
            }
        };
        if left.row as usize != layout.height - 2 {
            return Err(layout.error_at(
                left,
                "the paddle must be on the bottom row of the field (just above the bottom wall)",
            ));
        }
        let balls = layout.find(b'.');
        if balls.len() != 1 {
            return Err(layout.error_at(
                balls[1.min(balls.len() - 1)],
                "exactly one ball ('.') is allowed, on the paddle centre",
            ));
        }
        let mut bricks = Vec::new();
        let mut brick_at = vec![None; w * layout.height];
        for row in 0..layout.height as u8 {
            let mut col = 0u8;
            while (col as usize) < w {
                if layout.at(Pos { col, row }) != b'B' {
                    col += 1;
                    continue;
                }
                let start = col;
                while (col as usize) < w && layout.at(Pos { col, row }) == b'B' {
                    col += 1;
                }
                let run = (col - start) as usize;
                if !run.is_multiple_of(BRICK_WIDTH) {
                    return Err(layout.error_at(
                        Pos { col: start, row },
                        format!("a brick run is {run} cells wide: bricks are {BRICK_WIDTH} cells wide, so runs must be a multiple of {BRICK_WIDTH}"),
                    ));
                }
                if row == left.row {
                    return Err(
                        layout.error_at(Pos { col: start, row }, "no bricks on the paddle row")
                    );
                }
                for b in 0..run / BRICK_WIDTH {
                    let first = start + (b * BRICK_WIDTH) as u8;
                    if bricks.len() == MAX_BRICKS {
                        return Err(layout.error_at(
                            Pos { col: first, row },
                            format!("more than {MAX_BRICKS} bricks"),
                        ));
                    }
                    for c in first..first + BRICK_WIDTH as u8 {
                        brick_at[row as usize * w + c as usize] = Some(bricks.len() as u8);
                    }
                    bricks.push(Pos { col: first, row });
                }
            }
        }
        if bricks.is_empty() {
            return Err(layout.error("no bricks ('BBB'): the game could never be won"));
        }
        let all = if bricks.len() == 64 {
            u64::MAX
        } else {
            (1u64 << bricks.len()) - 1
        };
        let start = State {
            paddle_left: left.col,
            x: left.col + 1,
            y: left.row,
            dx: 0,
            dy: -1,
            bricks: all,
        };
        Ok(Breakout {
            width: w,
            walls: layout.positions().map(|p| layout.is_wall(p)).collect(),
            brick_at,
            bricks,
            paddle_row: left.row,
            start: start.pack(),
        })
    }

    pub fn start(&self) -> StateCode {
        self.start
    }

    /// The first brick (its leftmost cell, in reading order) standing in every one of
    /// `states`, if any.
    pub fn brick_never_hit(&self, states: &[StateCode]) -> Option<Pos> {
        let always = states
            .iter()
            .fold(u64::MAX, |m, &s| m & State::unpack(s).bricks);
        (0..self.bricks.len())
            .find(|&b| always >> b & 1 == 1)
            .map(|b| self.bricks[b])
    }

    fn covers(paddle_left: u8, col: u8) -> bool {
        (paddle_left..paddle_left + 3).contains(&col)
    }

    pub fn state_kind(&self, s: StateCode) -> StateKind {
        let st = State::unpack(s);
        if st.bricks == 0 {
            StateKind::Win
        } else if st.y == self.paddle_row && !Self::covers(st.paddle_left, st.x) {
            StateKind::Lose
        } else {
            StateKind::Live
        }
    }

    pub fn items(&self, s: StateCode) -> u32 {
        State::unpack(s).bricks.count_ones()
    }

    fn wall(&self, col: i32, row: i32) -> bool {
        self.walls[row as usize * self.width + col as usize]
    }

    pub fn legal_actions(&self, s: StateCode, out: &mut Vec<u8>) {
        let left = State::unpack(s).paddle_left as i32;
        let row = self.paddle_row as i32;
        if !self.wall(left - 1, row) {
            out.push(WEST);
        }
        if !self.wall(left + 3, row) {
            out.push(EAST);
        }
        out.push(2);
    }

    pub fn successors(&self, s: StateCode, action: u8, out: &mut Vec<(StateCode, f64)>) {
        let mut st = State::unpack(s);
        st.paddle_left = match action {
            WEST => st.paddle_left - 1,
            EAST => st.paddle_left + 1,
            _ => st.paddle_left,
        };
        out.push((self.move_ball(st).pack(), 1.0));
    }

    fn move_ball(&self, mut st: State) -> State {
        let (x, y) = (st.x as i32, st.y as i32);
        let mut hit = 0u64;
        // The brick covering a cell, as a mask bit, if it still stands.
        let brick = |bricks: u64, c: i32, r: i32| -> u64 {
            match self.brick_at[r as usize * self.width + c as usize] {
                Some(b) if bricks >> b & 1 == 1 => 1u64 << b,
                _ => 0,
            }
        };
        let blocked = |bricks: u64, c: i32, r: i32| self.wall(c, r) || brick(bricks, c, r) != 0;
        let mut reflected = false;
        if st.dx != 0 && blocked(st.bricks, x + st.dx as i32, y) {
            hit |= brick(st.bricks, x + st.dx as i32, y);
            st.dx = -st.dx;
            reflected = true;
        }
        if blocked(st.bricks, x, y + st.dy as i32) {
            hit |= brick(st.bricks, x, y + st.dy as i32);
            st.dy = -st.dy;
            reflected = true;
        }
        if !reflected && st.dx != 0 && blocked(st.bricks, x + st.dx as i32, y + st.dy as i32) {
            hit |= brick(st.bricks, x + st.dx as i32, y + st.dy as i32);
            st.dx = -st.dx;
            st.dy = -st.dy;
        }
        st.bricks &= !hit;
        let (nx, ny) = (x + st.dx as i32, y + st.dy as i32);
        if !blocked(st.bricks, nx, ny) {
            st.x = nx as u8;
            st.y = ny as u8;
        }
        if st.y == self.paddle_row && Self::covers(st.paddle_left, st.x) {
            st.dy = -1;
            let offset = st.x as i8 - st.paddle_left as i8 - 1;
            if offset != 0 {
                st.dx = offset;
            }
        }
        st
    }

    pub fn describe(&self, s: StateCode) -> String {
        let st = State::unpack(s);
        let left: Vec<String> = (0..self.bricks.len())
            .filter(|&b| st.bricks >> b & 1 == 1)
            .map(|b| self.bricks[b].to_string())
            .collect();
        format!(
            "paddle={},{}..{},{} ball={},{} dir={:+},{:+} bricks={}",
            st.paddle_left,
            self.paddle_row,
            st.paddle_left + 2,
            self.paddle_row,
            st.x,
            st.y,
            st.dx,
            st.dy,
            left.join(";")
        )
    }
}
