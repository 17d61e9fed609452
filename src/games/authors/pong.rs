//! The authors' Pong step (pong_breakout.md section 2), on our Pong's state encoding.
//!
//! A step from (agent paddle, computer paddle, ball cell (c, r), direction v) with action a:
//! 1. the agent's paddle moves by a;
//! 2. the computer's paddle draws its move, seeing the ball at (c, r) (as in our Pong);
//! 3. the ball's candidate directions are computed from (c, r), v and the *moved* paddles:
//!    - in the computer's column: only the paddle-cell direction, away from it;
//!    - in the agent's column: the paddle-cell direction and `wall_bounce(v)`, 1/2 each when
//!      they differ (their asymmetric "mirror");
//!    - elsewhere: `wall_bounce(v)`;
//!    - in a paddle column the moved paddle no longer covers: no move, a dead end (see the
//!      parent module: the state reached is a win at the computer's column, a lose at the
//!      agent's);
//! 4. the ball moves one cell in the drawn direction; the terminal test is our Pong's (the
//!    ball in a paddle's column on a row that paddle does not cover).
//!
//! The paddle-cell direction off a paddle whose centre is `k` rows above the ball (k = ball
//! row - centre row, -1, 0 or +1): horizontal for k = 0, else diagonal with `dr = k` unless
//! that diagonal cell is a wall, then `dr = -k`.
//!
//! Actions keep our names and screen meaning (Up = up the screen). Their frame does not flip
//! y, so their `Up` is our `Down` and vice versa; the legal sets are the same.

use crate::games::authors::{Dir, Field, PONG_BOUNCE, Step, offset, wall_bounce};
use crate::games::pong::{DOWN, Pong, STOP, State, UP};
use crate::games::{Dynamics, StateCode, StateKind, chase_distribution};
use crate::layout::{Layout, LayoutError, Pos};

#[derive(Debug, Clone)]
pub struct AuthorsPong {
    /// Our Pong of the same layout: pieces, encoding, actions and terminal test.
    exact: Pong,
    field: Field,
}

impl AuthorsPong {
    pub fn from_layout(layout: &Layout, computer: Dynamics) -> Result<AuthorsPong, LayoutError> {
        let exact = Pong::from_layout(layout, computer)?;
        // Their agent is always the rightmost paddle and the ball starts moving left
        // (their `East`); a layout the other way round is not a game their code can play.
        if exact.agent_col < exact.computer_col {
            let ball = layout.find(b'.')[0];
            return Err(layout.error_at(
                ball,
                "the authors' Pong physics needs the agent's paddle (the one the ball starts on) \
                 to be the right-hand one: their code takes the rightmost paddle as the agent's \
                 and starts the ball moving left",
            ));
        }
        Ok(AuthorsPong {
            exact,
            field: Field::of(layout),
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
        let mut steps = Vec::new();
        self.step(s, action, &mut steps);
        out.extend(steps.iter().map(|t| (t.next, t.prob)));
    }

    /// The successors of a live state under a legal action, each marked whether it is a
    /// dead end. Entries may repeat a state (merged by the MDP builder).
    pub fn step(&self, s: StateCode, action: u8, out: &mut Vec<Step>) {
        let st = State::unpack(s);
        let agent_top = Pong::moved(st.agent_top, action);
        for (m, q) in self.computer_moves(st) {
            let computer_top = Pong::moved(st.computer_top, m);
            let paddles = State {
                agent_top,
                computer_top,
                ..st
            };
            let ball = Pos {
                col: st.x,
                row: st.y,
            };
            match self.candidates(ball, (st.dx, st.dy), agent_top + 1, computer_top + 1) {
                None => out.push(Step {
                    next: paddles.pack(),
                    prob: q,
                    dead_end: true,
                }),
                Some(dirs) => {
                    let each = q / dirs.len() as f64;
                    for d in dirs {
                        let to = offset(ball, d);
                        let next = State {
                            x: to.col,
                            y: to.row,
                            dx: d.0,
                            dy: d.1,
                            ..paddles
                        };
                        out.push(Step {
                            next: next.pack(),
                            prob: each,
                            dead_end: false,
                        });
                    }
                }
            }
        }
    }

    /// The computer paddle's moves with their probabilities. Their following paddle
    /// normalises its weights by their sum, accumulated best moves first, then the others,
    /// each group in their legal order (their Up, Down, Stop = our Down, Up, Stop); we add in
    /// the same order so that the probabilities agree to the last bit.
    fn computer_moves(&self, st: State) -> Vec<(u8, f64)> {
        let legal: Vec<u8> = self.exact.paddle_moves(st.computer_top).collect();
        match self.exact.computer {
            Dynamics::Following(p) => {
                let dist = |m: u8| {
                    (Pong::moved(st.computer_top, m) + 1).abs_diff(st.y) as u32
                        + self.exact.computer_col.abs_diff(st.x) as u32
                };
                let weights = chase_distribution(&legal, p, dist);
                let best = legal.iter().map(|&m| dist(m)).min().unwrap_or(0);
                let weight = |m: u8| weights.iter().find(|w| w.0 == m).map_or(0.0, |w| w.1);
                let their_order = [DOWN, UP, STOP].into_iter().filter(|m| legal.contains(m));
                let (near, far): (Vec<u8>, Vec<u8>) = their_order.partition(|&m| dist(m) == best);
                let total: f64 = near.iter().chain(&far).map(|&m| weight(m)).sum();
                weights.into_iter().map(|(m, w)| (m, w / total)).collect()
            }
            // Random (the only other dynamics Game::with_physics lets through for Pong).
            _ => legal
                .iter()
                .map(|&m| (m, 1.0 / legal.len() as f64))
                .collect(),
        }
    }

    /// The ball's candidate directions (equally likely), or `None` for a dead end.
    /// `agent` and `computer` are the paddles' centre rows after this step's moves.
    fn candidates(&self, ball: Pos, v: Dir, agent: u8, computer: u8) -> Option<Vec<Dir>> {
        let k = |centre: u8| ball.row as i32 - centre as i32;
        if ball.col == self.exact.computer_col {
            let k = k(computer);
            return (k.abs() < 2).then(|| vec![self.paddle_dir(ball, 1, k as i8)]);
        }
        let mut dirs = Vec::with_capacity(2);
        if ball.col == self.exact.agent_col {
            let k = k(agent);
            if k.abs() >= 2 {
                return None;
            }
            dirs.push(self.paddle_dir(ball, -1, k as i8));
        }
        // Their wall bounce of the incoming direction runs in the agent's column too.
        if let Some(d) = wall_bounce(&self.field, &PONG_BOUNCE, ball, v)
            && !dirs.contains(&d)
        {
            dirs.push(d);
        }
        (!dirs.is_empty()).then_some(dirs)
    }

    /// The direction off a paddle cell: `h` away from the paddle, `k` the ball's row
    /// relative to the paddle's centre.
    fn paddle_dir(&self, ball: Pos, h: i8, k: i8) -> Dir {
        if k == 0 {
            (h, 0)
        } else if self
            .field
            .free(ball.col as i32 + h as i32, ball.row as i32 + k as i32)
        {
            (h, k)
        } else {
            (h, -k)
        }
    }
}
