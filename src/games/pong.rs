//! One-player Pong against a computer paddle (SPEC 2.2; physics in docs/games.md).
//!
//! State: agent paddle top row, computer paddle top row, ball cell and direction
//! (dx = ±1, dy ∈ {-1, 0, 1}). A step: the agent paddle moves, then the computer paddle
//! (seeing the ball where it is), then the ball; then the terminal check.
//!
//! Ball move from (x, y) with direction (dx, dy):
//! 1. if row y+dy is a wall, dy flips (reflection off the top or bottom wall);
//! 2. the ball goes to (x+dx, y+dy);
//! 3. if that is a paddle's column and the paddle covers that row, the ball bounces: dx flips
//!    and dy becomes -1, 0 or +1 for a hit on the paddle's upper, centre or lower cell.
//!
//! Terminal: the ball in a paddle's column that the paddle does not cover: past the
//! computer's paddle the agent wins, past its own it loses.

use crate::games::{Dynamics, StateCode, StateKind, chase_distribution};
use crate::layout::{Layout, LayoutError, Pos};

pub const ACTIONS: &[&str] = &["Up", "Down", "Stop"];
pub(crate) const UP: u8 = 0;
pub(crate) const DOWN: u8 = 1;
pub(crate) const STOP: u8 = 2;
pub const PADDLE_HEIGHT: u8 = 3;

#[derive(Debug, Clone)]
pub struct Pong {
    pub(crate) agent_col: u8,
    pub(crate) computer_col: u8,
    /// Rows the ball and paddles may use: first and last non-wall row.
    top_row: u8,
    bottom_row: u8,
    start: StateCode,
    pub(crate) computer: Dynamics,
}

/// The state encoding, shared with the authors' Pong (`games::authors::pong`), so that the
/// same paddles, ball cell and direction have the same code under both physics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct State {
    pub(crate) agent_top: u8,
    pub(crate) computer_top: u8,
    pub(crate) x: u8,
    pub(crate) y: u8,
    pub(crate) dx: i8,
    pub(crate) dy: i8,
}

/// Bits of a code that hold the ball's direction (dx at bit 32, dy at bit 40).
const DIRECTION_BITS: StateCode = 0xFFFF << 32;

/// The state's picture: its code with the ball's direction removed (set to zero bits), so
/// that states which differ only in the ball's direction share one key. The authors' Pong
/// learners key their Q values this way (SPEC 8 item 6). Valid for both physics, which
/// share the encoding.
pub fn picture(code: StateCode) -> StateCode {
    code & !DIRECTION_BITS
}

impl State {
    pub(crate) fn pack(self) -> StateCode {
        self.agent_top as u128
            | (self.computer_top as u128) << 8
            | (self.x as u128) << 16
            | (self.y as u128) << 24
            | ((self.dx + 1) as u128) << 32
            | ((self.dy + 1) as u128) << 40
    }
    pub(crate) fn unpack(s: StateCode) -> State {
        State {
            agent_top: s as u8,
            computer_top: (s >> 8) as u8,
            x: (s >> 16) as u8,
            y: (s >> 24) as u8,
            dx: (s >> 32) as u8 as i8 - 1,
            dy: (s >> 40) as u8 as i8 - 1,
        }
    }
}

fn covers(top: u8, row: u8) -> bool {
    (top..top + PADDLE_HEIGHT).contains(&row)
}

impl Pong {
    pub fn from_layout(layout: &Layout, computer: Dynamics) -> Result<Pong, LayoutError> {
        let balls = layout.find(b'.');
        let ball = match balls.as_slice() {
            [b] => *b,
            [] => return Err(layout.error("no ball ('.') in the Pong layout")),
            [_, second, ..] => {
                return Err(layout.error_at(*second, "a second ball ('.'): exactly one is allowed"));
            }
        };
        // The field is an open rectangle inside the border.
        for p in layout.positions() {
            let border = p.row == 0
                || p.col == 0
                || p.row as usize == layout.height - 1
                || p.col as usize == layout.width - 1;
            let c = layout.at(p);
            if !border && c == b'%' {
                return Err(layout.error_at(p, "Pong layouts have no interior walls"));
            }
            if matches!(c, b'P' | b'G' | b'B' | b'_') {
                return Err(layout.error_at(p, format!("{:?} is not a Pong piece", c as char)));
            }
        }
        let (top_row, bottom_row) = (1u8, (layout.height - 2) as u8);
        // Paddles: the columns holding '|' (the ball stands in for its paddle's centre cell).
        let mut columns: Vec<u8> = layout.find(b'|').iter().map(|p| p.col).collect();
        columns.dedup();
        columns.sort();
        columns.dedup();
        if columns.len() != 2 {
            return Err(layout.error(format!(
                "a Pong layout needs exactly two paddle columns of '|', found {}",
                columns.len()
            )));
        }
        let mut tops = [0u8; 2];
        for (k, &col) in columns.iter().enumerate() {
            let rows: Vec<u8> = (0..layout.height as u8)
                .filter(|&r| {
                    let p = Pos { col, row: r };
                    layout.at(p) == b'|' || p == ball
                })
                .collect();
            let contiguous = rows.windows(2).all(|w| w[1] == w[0] + 1);
            if rows.len() != PADDLE_HEIGHT as usize || !contiguous {
                return Err(layout.error_at(
                    Pos { col, row: rows[0] },
                    format!("the paddle in column {} must be {PADDLE_HEIGHT} contiguous cells, found {} cells", col + 1, rows.len()),
                ));
            }
            tops[k] = rows[0];
        }
        let agent = match columns.iter().position(|&c| c == ball.col) {
            Some(k) if ball.row == tops[k] + 1 => k,
            _ => {
                return Err(layout.error_at(
                    ball,
                    "the ball must start on the centre cell of the agent's paddle",
                ));
            }
        };
        let (agent_col, computer_col) = (columns[agent], columns[1 - agent]);
        let dx = if computer_col < agent_col { -1 } else { 1 };
        let start = State {
            agent_top: tops[agent],
            computer_top: tops[1 - agent],
            x: ball.col,
            y: ball.row,
            dx,
            dy: 0,
        };
        Ok(Pong {
            agent_col,
            computer_col,
            top_row,
            bottom_row,
            start: start.pack(),
            computer,
        })
    }

    pub fn start(&self) -> StateCode {
        self.start
    }

    pub fn state_kind(&self, s: StateCode) -> StateKind {
        let st = State::unpack(s);
        if st.x == self.computer_col && !covers(st.computer_top, st.y) {
            StateKind::Win
        } else if st.x == self.agent_col && !covers(st.agent_top, st.y) {
            StateKind::Lose
        } else {
            StateKind::Live
        }
    }

    pub fn items(&self, _s: StateCode) -> u32 {
        0
    }

    /// Up, Down or Stop for a paddle whose top is at `top`, in action order.
    pub(crate) fn paddle_moves(&self, top: u8) -> impl Iterator<Item = u8> + '_ {
        [UP, DOWN, STOP].into_iter().filter(move |&m| match m {
            UP => top > self.top_row,
            DOWN => top + PADDLE_HEIGHT - 1 < self.bottom_row,
            _ => true,
        })
    }

    pub(crate) fn moved(top: u8, m: u8) -> u8 {
        match m {
            UP => top - 1,
            DOWN => top + 1,
            _ => top,
        }
    }

    pub fn legal_actions(&self, s: StateCode, out: &mut Vec<u8>) {
        out.extend(self.paddle_moves(State::unpack(s).agent_top));
    }

    pub fn successors(&self, s: StateCode, action: u8, out: &mut Vec<(StateCode, f64)>) {
        let st = State::unpack(s);
        let agent_top = Self::moved(st.agent_top, action);
        let legal: Vec<u8> = self.paddle_moves(st.computer_top).collect();
        let moves: Vec<(u8, f64)> = match self.computer {
            Dynamics::Random => legal
                .iter()
                .map(|&m| (m, 1.0 / legal.len() as f64))
                .collect(),
            Dynamics::Following(p) => chase_distribution(&legal, p, |m| {
                (Self::moved(st.computer_top, m) + 1).abs_diff(st.y) as u32
                    + self.computer_col.abs_diff(st.x) as u32
            }),
            _ => unreachable!("checked by Game::new"),
        };
        for (m, p) in moves {
            let computer_top = Self::moved(st.computer_top, m);
            let next = self.move_ball(State {
                agent_top,
                computer_top,
                ..st
            });
            out.push((next.pack(), p));
        }
    }

    /// The ball's step, with both paddles already moved.
    fn move_ball(&self, mut st: State) -> State {
        let next_row = st.y as i32 + st.dy as i32;
        if next_row < self.top_row as i32 || next_row > self.bottom_row as i32 {
            st.dy = -st.dy;
        }
        st.x = (st.x as i32 + st.dx as i32) as u8;
        st.y = (st.y as i32 + st.dy as i32) as u8;
        let paddle_top = if st.x == self.computer_col {
            Some(st.computer_top)
        } else if st.x == self.agent_col {
            Some(st.agent_top)
        } else {
            None
        };
        if let Some(top) = paddle_top
            && covers(top, st.y)
        {
            st.dx = -st.dx;
            st.dy = (st.y - top) as i8 - 1;
        }
        st
    }

    pub fn describe(&self, s: StateCode) -> String {
        let st = State::unpack(s);
        format!(
            "agent_paddle={c},{}..{c},{} computer_paddle={k},{}..{k},{} ball={},{} dir={:+},{:+}",
            st.agent_top,
            st.agent_top + PADDLE_HEIGHT - 1,
            st.computer_top,
            st.computer_top + PADDLE_HEIGHT - 1,
            st.x,
            st.y,
            st.dx,
            st.dy,
            c = self.agent_col,
            k = self.computer_col,
        )
    }
}
