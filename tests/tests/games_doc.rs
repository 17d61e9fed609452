//! Keeps docs/games.md in step with the code: every worked example of the document is a
//! transition of a built-in MDP, checked here (before state, action, each outcome with its
//! probability, reward and kind), and its ASCII frames are rendered from the real states and
//! must appear verbatim in the document. The golden table of the document is checked against
//! freshly built MDPs too.
//!
//! To regenerate a frame block after a deliberate rule change: run this test, it prints the
//! block it expected.

use std::collections::BTreeMap;

use indoor_core::games::StateKind;
use indoor_core::layout::{Layout, builtin};
use indoor_core::mdp::Mdp;

fn doc() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/games.md");
    std::fs::read_to_string(path).expect("docs/games.md")
}

fn build(layout: &str, dynamics: &str) -> (Layout, Mdp) {
    let l = Layout::parse(layout, builtin(layout).unwrap()).unwrap();
    let m = Mdp::build(&l, dynamics.parse().unwrap()).unwrap();
    (l, m)
}

/// `key=value` pairs of a state description.
fn fields(describe: &str) -> BTreeMap<&str, &str> {
    describe
        .split(' ')
        .map(|kv| kv.split_once('=').expect("key=value"))
        .collect()
}

fn pos(s: &str) -> (usize, usize) {
    let (c, r) = s.split_once(',').unwrap();
    (c.parse().unwrap(), r.parse().unwrap())
}

fn list(s: &str) -> Vec<(usize, usize)> {
    s.split(';').filter(|x| !x.is_empty()).map(pos).collect()
}

/// "c,r..c,r" -> the cells from the first to the last, inclusive.
fn span(s: &str) -> Vec<(usize, usize)> {
    let (a, b) = s.split_once("..").unwrap();
    let ((c0, r0), (c1, r1)) = (pos(a), pos(b));
    let mut out = Vec::new();
    for r in r0..=r1 {
        for c in c0..=c1 {
            out.push((c, r));
        }
    }
    out
}

/// The state drawn on the layout's walls. PacMan: P, G, `.` food (X: PacMan caught);
/// Pong: `|` paddles; Breakout: `BBB` bricks, `_` paddle; `o` the ball.
fn frame(layout: &Layout, describe: &str) -> Vec<String> {
    let mut grid: Vec<Vec<u8>> = (0..layout.height)
        .map(|r| {
            (0..layout.width)
                .map(|c| {
                    let p = indoor_core::layout::Pos {
                        col: c as u8,
                        row: r as u8,
                    };
                    if layout.is_wall(p) { b'%' } else { b' ' }
                })
                .collect()
        })
        .collect();
    let f = fields(describe);
    let mut put = |(c, r): (usize, usize), ch: u8| grid[r][c] = ch;
    if let Some(p) = f.get("pacman") {
        for cell in list(f["food"]) {
            put(cell, b'.');
        }
        put(pos(f["ghost"]), b'G');
        let ch = if pos(p) == pos(f["ghost"]) {
            b'X'
        } else {
            b'P'
        };
        put(pos(p), ch);
    } else if let Some(a) = f.get("agent_paddle") {
        for cell in span(a).into_iter().chain(span(f["computer_paddle"])) {
            put(cell, b'|');
        }
        put(pos(f["ball"]), b'o');
    } else {
        for (c, r) in list(f["bricks"]) {
            for k in 0..3 {
                put((c + k, r), b'B');
            }
        }
        for cell in span(f["paddle"]) {
            put(cell, b'_');
        }
        put(pos(f["ball"]), b'o');
    }
    grid.into_iter()
        .map(|row| String::from_utf8(row).unwrap())
        .collect()
}

/// A probability as a small fraction if it is one, else 4 decimals.
fn show_p(p: f64) -> String {
    for d in 1..=12u32 {
        let n = (p * d as f64).round();
        if (n / d as f64 - p).abs() < 1e-12 {
            return if d == 1 {
                format!("{n}")
            } else {
                format!("{n}/{d}")
            };
        }
    }
    format!("{p:.4}")
}

/// Panels side by side, 3 spaces apart, trailing blanks trimmed.
fn side_by_side(panels: &[Vec<String>]) -> String {
    let height = panels.iter().map(Vec::len).max().unwrap();
    let widths: Vec<usize> = panels
        .iter()
        .map(|p| p.iter().map(|l| l.chars().count()).max().unwrap())
        .collect();
    let mut out = String::new();
    for i in 0..height {
        let mut line = String::new();
        for (p, w) in panels.iter().zip(&widths) {
            let cell = p.get(i).map(String::as_str).unwrap_or("");
            line.push_str(&format!("{cell:<w$}   "));
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
}

fn motion(describe: &str) -> Vec<String> {
    let f = fields(describe);
    match (f.get("ball"), f.get("dir")) {
        (Some(b), Some(d)) => vec![format!("ball {b}"), format!("dir {d}")],
        _ => vec![],
    }
}

/// One worked example: from `before`, take `action`; `outcomes` lists (label, the state
/// reached). With `all`, the outcomes are every successor of that row.
struct Example {
    layout: &'static str,
    dynamics: &'static str,
    before: &'static str,
    action: &'static str,
    outcomes: &'static [(&'static str, &'static str)],
    all: bool,
}

fn check(ex: &Example) -> String {
    let (layout, m) = build(ex.layout, ex.dynamics);
    let names = m.game.action_names();
    let describe: Vec<String> = m.code.iter().map(|&c| m.game.describe(c)).collect();
    let s = describe
        .iter()
        .position(|d| d == ex.before)
        .unwrap_or_else(|| panic!("{}: no state {:?}", m.name, ex.before));
    let row = m
        .rows(s)
        .find(|&r| names[m.row_action[r] as usize] == ex.action)
        .unwrap_or_else(|| panic!("{}: {} is not legal in {:?}", m.name, ex.action, ex.before));
    let successors: Vec<(usize, f64, f64)> = m
        .entries(row)
        .map(|e| (m.next[e] as usize, m.prob[e], m.reward[e]))
        .collect();
    if ex.all {
        assert_eq!(
            successors.len(),
            ex.outcomes.len(),
            "{}: {:?} {} has other outcomes: {:?}",
            m.name,
            ex.before,
            ex.action,
            successors
                .iter()
                .map(|x| &describe[x.0])
                .collect::<Vec<_>>()
        );
    }
    let mut before = vec![format!("before, {}", ex.action)];
    before.extend(frame(&layout, ex.before));
    before.extend(motion(ex.before));
    let mut panels = vec![before];
    for (label, after) in ex.outcomes {
        let &(t, p, reward) = successors
            .iter()
            .find(|x| describe[x.0] == *after)
            .unwrap_or_else(|| {
                panic!(
                    "{}: {:?} {} does not lead to {:?}; it leads to {:?}",
                    m.name,
                    ex.before,
                    ex.action,
                    after,
                    successors
                        .iter()
                        .map(|x| &describe[x.0])
                        .collect::<Vec<_>>()
                )
            });
        let mut panel = vec![label.to_string()];
        panel.extend(frame(&layout, after));
        panel.extend(motion(after));
        let kind = match m.kind[t] {
            StateKind::Live => "live",
            StateKind::Win => "WIN",
            StateKind::Lose => "LOSE",
        };
        panel.push(format!("p {}, r {reward:+}, {kind}", show_p(p)));
        panels.push(panel);
    }
    side_by_side(&panels)
}

const EXAMPLES: &[Example] = &[
    // PacMan: the directional ghost.
    Example {
        layout: "v2",
        dynamics: "directional:0.3",
        before: "pacman=5,1 ghost=1,2 food=5,2;1,5",
        action: "West",
        outcomes: &[
            ("ghost North", "pacman=4,1 ghost=1,1 food=5,2;1,5"),
            ("ghost East", "pacman=4,1 ghost=2,2 food=5,2;1,5"),
            ("ghost South", "pacman=4,1 ghost=1,3 food=5,2;1,5"),
        ],
        all: true,
    },
    // Pong: one step, three computer moves: centre bounce, upper-cell bounce, point won.
    Example {
        layout: "p1",
        dynamics: "random",
        before: "agent_paddle=9,2..9,4 computer_paddle=1,2..1,4 ball=2,2 dir=-1,+0",
        action: "Stop",
        outcomes: &[
            (
                "computer Up",
                "agent_paddle=9,2..9,4 computer_paddle=1,1..1,3 ball=1,2 dir=+1,+0",
            ),
            (
                "computer Stop",
                "agent_paddle=9,2..9,4 computer_paddle=1,2..1,4 ball=1,2 dir=+1,-1",
            ),
            (
                "computer Down",
                "agent_paddle=9,2..9,4 computer_paddle=1,3..1,5 ball=1,2 dir=-1,+0",
            ),
        ],
        all: true,
    },
    // Pong: the same state with the following:0.6 computer paddle.
    Example {
        layout: "p1",
        dynamics: "following:0.6",
        before: "agent_paddle=9,2..9,4 computer_paddle=1,2..1,4 ball=2,2 dir=-1,+0",
        action: "Stop",
        outcomes: &[
            (
                "computer Up",
                "agent_paddle=9,2..9,4 computer_paddle=1,1..1,3 ball=1,2 dir=+1,+0",
            ),
            (
                "computer Stop",
                "agent_paddle=9,2..9,4 computer_paddle=1,2..1,4 ball=1,2 dir=+1,-1",
            ),
            (
                "computer Down",
                "agent_paddle=9,2..9,4 computer_paddle=1,3..1,5 ball=1,2 dir=-1,+0",
            ),
        ],
        all: true,
    },
    // Pong: reflection off the top wall.
    Example {
        layout: "p1",
        dynamics: "random",
        before: "agent_paddle=9,1..9,3 computer_paddle=1,1..1,3 ball=6,1 dir=-1,-1",
        action: "Stop",
        outcomes: &[(
            "computer Stop",
            "agent_paddle=9,1..9,3 computer_paddle=1,1..1,3 ball=5,2 dir=-1,+1",
        )],
        all: false,
    },
    // Pong: the agent moves away first and misses the ball.
    Example {
        layout: "p1",
        dynamics: "random",
        before: "agent_paddle=9,2..9,4 computer_paddle=1,2..1,4 ball=8,2 dir=+1,+0",
        action: "Down",
        outcomes: &[(
            "computer Stop",
            "agent_paddle=9,3..9,5 computer_paddle=1,2..1,4 ball=9,2 dir=+1,+0",
        )],
        all: false,
    },
    // Pong: the first step from the start.
    Example {
        layout: "p1",
        dynamics: "random",
        before: "agent_paddle=9,1..9,3 computer_paddle=1,1..1,3 ball=9,2 dir=-1,+0",
        action: "Down",
        outcomes: &[(
            "computer Down",
            "agent_paddle=9,2..9,4 computer_paddle=1,2..1,4 ball=8,2 dir=-1,+0",
        )],
        all: false,
    },
    // Breakout: the first step from the start.
    Example {
        layout: "b1",
        dynamics: "deterministic",
        before: "paddle=7,5..9,5 ball=8,5 dir=+0,-1 bricks=1,1;4,1;7,1;1,2;4,2;7,2",
        action: "West",
        outcomes: &[(
            "after",
            "paddle=6,5..8,5 ball=8,4 dir=+0,-1 bricks=1,1;4,1;7,1;1,2;4,2;7,2",
        )],
        all: true,
    },
    // Breakout: a brick hit from below.
    Example {
        layout: "b1",
        dynamics: "deterministic",
        before: "paddle=7,5..9,5 ball=8,3 dir=+0,-1 bricks=1,1;4,1;7,1;1,2;4,2;7,2",
        action: "Stop",
        outcomes: &[(
            "after",
            "paddle=7,5..9,5 ball=8,4 dir=+0,+1 bricks=1,1;4,1;7,1;1,2;4,2",
        )],
        all: true,
    },
    // Breakout: a corner hit.
    Example {
        layout: "b1",
        dynamics: "deterministic",
        before: "paddle=3,5..5,5 ball=7,2 dir=-1,-1 bricks=1,1;4,1;1,2",
        action: "Stop",
        outcomes: &[("after", "paddle=3,5..5,5 ball=8,3 dir=+1,+1 bricks=1,1;1,2")],
        all: true,
    },
    // Breakout: side and vertical contact at once: two bricks.
    Example {
        layout: "b1",
        dynamics: "deterministic",
        before: "paddle=3,5..5,5 ball=7,2 dir=-1,-1 bricks=1,1;4,1;7,1;1,2;4,2",
        action: "Stop",
        outcomes: &[(
            "after",
            "paddle=3,5..5,5 ball=8,3 dir=+1,+1 bricks=1,1;4,1;1,2",
        )],
        all: true,
    },
    // Breakout: the reflected move is blocked, the ball stays.
    Example {
        layout: "b1",
        dynamics: "deterministic",
        before: "paddle=4,5..6,5 ball=5,2 dir=-1,-1 bricks=1,1;4,1;1,2",
        action: "Stop",
        outcomes: &[("after", "paddle=4,5..6,5 ball=5,2 dir=-1,+1 bricks=1,1;1,2")],
        all: true,
    },
    // Breakout: the centre of the paddle mirrors.
    Example {
        layout: "b1",
        dynamics: "deterministic",
        before: "paddle=5,5..7,5 ball=7,4 dir=-1,+1 bricks=1,1;4,1;1,2",
        action: "Stop",
        outcomes: &[(
            "after",
            "paddle=5,5..7,5 ball=6,5 dir=-1,-1 bricks=1,1;4,1;1,2",
        )],
        all: true,
    },
    // Breakout: an edge of the paddle sets the direction.
    Example {
        layout: "b1",
        dynamics: "deterministic",
        before: "paddle=5,5..7,5 ball=7,4 dir=-1,+1 bricks=1,1;4,1;1,2",
        action: "West",
        outcomes: &[(
            "after",
            "paddle=4,5..6,5 ball=6,5 dir=+1,-1 bricks=1,1;4,1;1,2",
        )],
        all: true,
    },
    // Breakout: a vertical ball on the right edge goes up-right.
    Example {
        layout: "b1",
        dynamics: "deterministic",
        before: "paddle=6,5..8,5 ball=8,4 dir=+0,+1 bricks=1,1;4,1;7,1;1,2;4,2",
        action: "Stop",
        outcomes: &[(
            "after",
            "paddle=6,5..8,5 ball=8,5 dir=+1,-1 bricks=1,1;4,1;7,1;1,2;4,2",
        )],
        all: true,
    },
    // Breakout: a lost ball.
    Example {
        layout: "b1",
        dynamics: "deterministic",
        before: "paddle=4,5..6,5 ball=8,4 dir=+0,+1 bricks=1,1;4,1;7,1;1,2;4,2",
        action: "East",
        outcomes: &[(
            "after",
            "paddle=5,5..7,5 ball=8,5 dir=+0,+1 bricks=1,1;4,1;7,1;1,2;4,2",
        )],
        all: true,
    },
];

#[test]
fn worked_examples_are_real_transitions_and_appear_in_the_doc() {
    let text = doc();
    let mut missing = Vec::new();
    for ex in EXAMPLES {
        let block = check(ex);
        if !text.contains(&block) {
            missing.push(format!(
                "{}/{} {:?} {}:\n```\n{block}```",
                ex.layout, ex.dynamics, ex.before, ex.action
            ));
        }
    }
    assert!(
        missing.is_empty(),
        "docs/games.md lacks these frame blocks (rendered from the code):\n\n{}",
        missing.join("\n\n")
    );
}

#[test]
fn the_golden_table_of_the_doc_holds() {
    // Rows `| layout | dynamics, dynamics | states | rows | non-zeros | win | lose |`.
    let mut checked = 0;
    for line in doc().lines() {
        let cells: Vec<&str> = line
            .trim()
            .trim_matches('|')
            .split('|')
            .map(str::trim)
            .collect();
        if !line.starts_with('|') || cells.len() != 7 || builtin(cells[0]).is_none() {
            continue;
        }
        let want: Vec<usize> = cells[2..].iter().map(|c| c.parse().unwrap()).collect();
        for dynamics in cells[1].split(',').map(str::trim) {
            let (_, m) = build(cells[0], dynamics);
            let got = vec![
                m.n_states(),
                m.n_rows(),
                m.n_entries(),
                m.count(StateKind::Win),
                m.count(StateKind::Lose),
            ];
            assert_eq!(got, want, "{}/{dynamics}", cells[0]);
            checked += 1;
        }
    }
    // Every structural variant of SPEC 5.1: PacMan 3 x 5, Pong 2 x 3, Breakout 3.
    assert_eq!(checked, 24, "the golden table should list all 24 variants");
}
