//! The authors' Breakout step (pong_breakout.md section 3), on our Breakout's state encoding.
//! Deterministic. A step from (paddle, ball cell (c, r), direction v, bricks) with action a:
//! 1. the paddle moves by a (centre p');
//! 2. the ball's direction d:
//!    - on the paddle row, the paddle rule alone (v is ignored): k = c - p'; |k| >= 2 is a
//!      dead end (the parent module: the state reached is a lose); k = 0 straight up;
//!      k = ±1 the up-diagonal on that side, or the other one if that diagonal cell is a
//!      wall (not checked again: their ball may then enter a wall cell for a step);
//!    - elsewhere `wall_bounce(v)`, which looks at walls only;
//! 3. the ball moves one cell along d; if it lands on a standing brick, that brick goes
//!    (+10). Bricks are not obstacles: the ball flies through them and keeps d;
//! 4. the terminal test is our Breakout's: no brick left wins, else the ball on the paddle
//!    row off the paddle loses.
//!
//! Their code removes the 3 cells of the group aligned to column 1 (cols 1-3, 4-6, ...)
//! around the landing cell; on a layout whose bricks start at those columns that group is
//! exactly one of our bricks, and we require such layouts.

use crate::games::authors::{BREAKOUT_BOUNCE, Field, Step, offset, wall_bounce};
use crate::games::breakout::{BRICK_WIDTH, Breakout, EAST, State, WEST};
use crate::games::{StateCode, StateKind};
use crate::layout::{Layout, LayoutError, Pos};

#[derive(Debug, Clone)]
pub struct AuthorsBreakout {
    /// Our Breakout of the same layout: pieces, encoding, bricks, actions, terminal test.
    exact: Breakout,
    field: Field,
    width: usize,
}

impl AuthorsBreakout {
    /// Our Breakout of the same layout (same pieces and state encoding).
    pub(crate) fn exact(&self) -> &Breakout {
        &self.exact
    }

    pub fn from_layout(layout: &Layout) -> Result<AuthorsBreakout, LayoutError> {
        let exact = Breakout::from_layout(layout)?;
        if let Some(b) = exact
            .bricks
            .iter()
            .find(|b| !(b.col as usize - 1).is_multiple_of(BRICK_WIDTH))
        {
            return Err(layout.error_at(
                *b,
                format!(
                    "the authors' Breakout physics removes bricks in groups of {BRICK_WIDTH} cells \
                     aligned to the first column inside the border (layout columns 2-4, 5-7, ...); \
                     this brick starts at column {}",
                    b.col + 1
                ),
            ));
        }
        Ok(AuthorsBreakout {
            exact,
            field: Field::of(layout),
            width: layout.width,
        })
    }

    pub fn start(&self) -> StateCode {
        self.exact.start()
    }

    pub fn state_kind(&self, s: StateCode) -> StateKind {
        self.exact.state_kind(s)
    }

    pub fn items(&self, s: StateCode) -> u32 {
        self.exact.items(s)
    }

    pub fn legal_actions(&self, s: StateCode, out: &mut Vec<u8>) {
        self.exact.legal_actions(s, out)
    }

    pub fn describe(&self, s: StateCode) -> String {
        self.exact.describe(s)
    }

    pub fn successors(&self, s: StateCode, action: u8, out: &mut Vec<(StateCode, f64)>) {
        let t = self.step(s, action);
        out.push((t.next, t.prob));
    }

    /// The one successor of a live state under a legal action, marked whether it is a dead
    /// end.
    pub fn step(&self, s: StateCode, action: u8) -> Step {
        let mut st = State::unpack(s);
        st.paddle_left = match action {
            WEST => st.paddle_left - 1,
            EAST => st.paddle_left + 1,
            _ => st.paddle_left,
        };
        let centre = st.paddle_left as i32 + 1;
        let ball = Pos {
            col: st.x,
            row: st.y,
        };
        let (c, r) = (ball.col as i32, ball.row as i32);
        let d = if ball.row == self.exact.paddle_row {
            match c - centre {
                k if k.abs() >= 2 => None,
                0 => Some((0, -1)),
                k if self.field.free(c + k, r - 1) => Some((k as i8, -1)),
                k => Some((-k as i8, -1)),
            }
        } else {
            wall_bounce(&self.field, &BREAKOUT_BOUNCE, ball, (st.dx, st.dy))
        };
        let Some(d) = d else {
            return Step {
                next: st.pack(),
                prob: 1.0,
                dead_end: true,
            };
        };
        let to = offset(ball, d);
        (st.x, st.y, st.dx, st.dy) = (to.col, to.row, d.0, d.1);
        if let Some(b) = self.exact.brick_at[to.row as usize * self.width + to.col as usize] {
            st.bricks &= !(1u64 << b);
        }
        Step {
            next: st.pack(),
            prob: 1.0,
            dead_end: false,
        }
    }
}
