//! The authors' Pong and Breakout physics (SPEC 8 item 5, authors/pong_breakout.md): their
//! nine tables' figures recounted from our enumeration, the SPEC 3 invariants, every worked
//! example of pong_breakout.md as a transition, noise and DP on these MDPs, and that the
//! exact physics is untouched.

use std::collections::{BTreeSet, HashMap, HashSet};

use indoor_core::dp;
use indoor_core::games::authors::Step;
use indoor_core::games::{Dynamics, Game, Physics, StateCode, StateKind, pong};
use indoor_core::layout::{BUILTIN, Layout, builtin};
use indoor_core::mdp::{Mdp, mdp_identity};
use indoor_core::noise::{DeltaEnv, Noise, World};
use indoor_core::seed;
use indoor_core::sigma::Sigma;

fn layout(name: &str) -> Layout {
    Layout::parse(name, builtin(name).unwrap()).unwrap()
}

fn authors(name: &str, dynamics: &str) -> Mdp {
    Mdp::build_with_physics(&layout(name), dynamics.parse().unwrap(), Physics::Authors).unwrap()
}

/// The successors of (s, a) with their dead-end marks.
fn steps(game: &Game, s: StateCode, a: u8) -> Vec<Step> {
    match game {
        Game::AuthorsPong(g) => {
            let mut out = Vec::new();
            g.step(s, a, &mut out);
            out
        }
        Game::AuthorsBreakout(g) => vec![g.step(s, a)],
        _ => panic!("not an authors' game"),
    }
}

/// A table's figures as pong_breakout.md counts them.
#[derive(Debug, PartialEq)]
struct TheirFigures {
    /// The start plus every state reached by a step that ends with a real ball move.
    keys: usize,
    key_win: usize,
    key_lose: usize,
    rows: usize,
    nonzeros: usize,
    /// (s, a, s') entries whose s' is a dead end.
    dead_end_entries: usize,
    /// Successors that are not keys.
    non_keys: usize,
}

fn their_figures(m: &Mdp) -> TheirFigures {
    let mut keys: HashSet<StateCode> = HashSet::from([m.game.start()]);
    let mut dead_ends: HashSet<(usize, StateCode)> = HashSet::new();
    for s in 0..m.n_states() {
        for r in m.rows(s) {
            for t in steps(&m.game, m.code[s], m.row_action[r]) {
                if t.dead_end {
                    dead_ends.insert((r, t.next));
                } else {
                    keys.insert(t.next);
                }
            }
        }
    }
    let index: HashMap<StateCode, usize> =
        m.code.iter().enumerate().map(|(i, &c)| (c, i)).collect();
    let kind_of = |c: &StateCode| m.kind[index[c]];
    TheirFigures {
        keys: keys.len(),
        key_win: keys.iter().filter(|c| kind_of(c) == StateKind::Win).count(),
        key_lose: keys
            .iter()
            .filter(|c| kind_of(c) == StateKind::Lose)
            .count(),
        rows: m.n_rows(),
        nonzeros: m.n_entries(),
        dead_end_entries: dead_ends.len(),
        non_keys: m.code.iter().filter(|c| !keys.contains(c)).count(),
    }
}

/// pong_breakout.md's counts table: (layout, dynamics, keys, win, lose, rows, nonzeros,
/// dead-end entries, successors that are not keys).
const THEIR_TABLES: &[(&str, &str, [usize; 7])] = &[
    ("p1", "random", [1469, 48, 40, 3470, 8916, 130, 0]),
    ("p1", "following:0.3", [1469, 48, 40, 3470, 8916, 130, 0]),
    ("p1", "following:0.6", [1469, 48, 40, 3470, 8916, 130, 0]),
    ("p2", "random", [4153, 96, 88, 9946, 25286, 260, 0]),
    ("p2", "following:0.3", [4153, 96, 88, 9946, 25286, 260, 0]),
    ("p2", "following:0.6", [4153, 96, 88, 9946, 25286, 260, 0]),
    ("b1", "deterministic", [221, 11, 10, 543, 543, 2, 0]),
    ("b2", "deterministic", [478, 8, 45, 1154, 1154, 9, 0]),
    ("b3", "deterministic", [57, 5, 4, 136, 136, 4, 2]),
];

#[test]
fn their_nine_tables_are_reproduced() {
    for &(name, dynamics, [keys, win, lose, rows, nnz, dead, non_keys]) in THEIR_TABLES {
        let m = authors(name, dynamics);
        let want = TheirFigures {
            keys,
            key_win: win,
            key_lose: lose,
            rows,
            nonzeros: nnz,
            dead_end_entries: dead,
            non_keys,
        };
        assert_eq!(their_figures(&m), want, "{name}/{dynamics}");
        // Our MDP: their keys plus the non-key dead-end states, which are lose states.
        assert_eq!(
            (
                m.n_states(),
                m.count(StateKind::Win),
                m.count(StateKind::Lose)
            ),
            (keys + non_keys, win, lose + non_keys),
            "{name}/{dynamics}"
        );
    }
}

/// Every (state, action) of the table: its successors are the support of a distribution.
fn check_invariants(m: &Mdp) {
    assert_eq!(m.code[0], m.game.start(), "{}: start is state 0", m.name);
    assert_eq!(m.kind[0], StateKind::Live);
    let unique: HashSet<StateCode> = m.code.iter().copied().collect();
    assert_eq!(unique.len(), m.n_states(), "{}: codes are distinct", m.name);
    for s in 0..m.n_states() {
        assert_eq!(m.kind[s], m.game.state_kind(m.code[s]));
        assert_eq!(
            m.kind[s].is_terminal(),
            m.rows(s).is_empty(),
            "{}: {s}",
            m.name
        );
        for r in m.rows(s) {
            let total: f64 = m.entries(r).map(|e| m.prob[e]).sum();
            assert!(
                (total - 1.0).abs() < 1e-12,
                "{}: row {r} sums to {total}",
                m.name
            );
            let mut seen = HashSet::new();
            for e in m.entries(r) {
                let t = m.next[e] as usize;
                assert!(t < m.n_states() && m.prob[e] > 0.0 && seen.insert(t));
                assert_eq!(m.reward[e], m.reward_of(s, t));
            }
        }
    }
    // r(s, s') is defined for every pair, as noisy jumps need.
    for s in (0..m.n_states()).step_by(7) {
        for t in (0..m.n_states()).step_by(5) {
            assert!(m.reward_of(s, t).is_finite());
        }
    }
}

#[test]
fn every_authors_table_is_a_proper_mdp() {
    for &(name, dynamics, _) in THEIR_TABLES {
        let m = authors(name, dynamics);
        check_invariants(&m);
        assert_eq!(m.physics(), Physics::Authors);
        assert_eq!(m.name, format!("{name}/{dynamics}/authors"));
        // Enumeration is deterministic.
        let again = authors(name, dynamics);
        assert_eq!(
            (&m.code, &m.next, &m.prob),
            (&again.code, &again.next, &again.prob)
        );
    }
}

#[test]
fn rewards_are_spec_3s() {
    let rewards = |m: &Mdp| -> Vec<i64> {
        let set: BTreeSet<i64> = m.reward.iter().map(|&r| r as i64).collect();
        set.into_iter().collect()
    };
    assert_eq!(rewards(&authors("p1", "random")), vec![-501, -1, 499]);
    // A brick step is -1 + 10, the last brick -1 + 10 + 500.
    assert_eq!(
        rewards(&authors("b1", "deterministic")),
        vec![-501, -1, 9, 509]
    );
}

/// The state with these fields (`describe` form) and its index.
fn find(m: &Mdp, describe: &str) -> usize {
    m.code
        .iter()
        .position(|&c| m.game.describe(c) == describe)
        .unwrap_or_else(|| panic!("{}: no state {describe:?}", m.name))
}

fn action(m: &Mdp, name: &str) -> u8 {
    m.game
        .action_names()
        .iter()
        .position(|&a| a == name)
        .unwrap() as u8
}

/// The successors of (state, action) as (describe, probability, kind), sorted.
fn outcomes(m: &Mdp, s: usize, a: &str) -> Vec<(String, f64, StateKind)> {
    let a = action(m, a);
    let r = m
        .rows(s)
        .find(|&r| m.row_action[r] == a)
        .unwrap_or_else(|| panic!("{}: action {a} illegal in {s}", m.name));
    let mut out: Vec<_> = m
        .entries(r)
        .map(|e| {
            let t = m.next[e] as usize;
            (m.game.describe(m.code[t]), m.prob[e], m.kind[t])
        })
        .collect();
    out.sort_by(|x, y| x.0.cmp(&y.0));
    out
}

fn assert_outcomes(m: &Mdp, s: usize, a: &str, want: &[(&str, f64, StateKind)]) {
    let got = outcomes(m, s, a);
    let mut want: Vec<_> = want
        .iter()
        .map(|&(d, p, k)| (d.to_string(), p, k))
        .collect();
    want.sort_by(|x, y| x.0.cmp(&y.0));
    assert_eq!(got.len(), want.len(), "{}: {a}: {got:?}", m.name);
    for (g, w) in got.iter().zip(&want) {
        assert_eq!((&g.0, g.2), (&w.0, w.2), "{}: {a}", m.name);
        assert!(
            (g.1 - w.1).abs() < 1e-12,
            "{}: {a}: {} vs {}",
            m.name,
            g.1,
            w.1
        );
    }
}

/// A Pong state in `describe` form from paddle centres, ball and direction.
fn pong_state(pa: u8, pc: u8, ball: (u8, u8), dir: (i8, i8)) -> String {
    format!(
        "agent_paddle={a},{}..{a},{} computer_paddle=1,{}..1,{} ball={},{} dir={:+},{:+}",
        pa - 1,
        pa + 1,
        pc - 1,
        pc + 1,
        ball.0,
        ball.1,
        dir.0,
        dir.1,
        a = 9
    )
}

const LIVE: StateKind = StateKind::Live;

// Pong actions keep our screen meaning: their `Up` (row + 1) is our "Down".

#[test]
fn pong_start() {
    let m = authors("p1", "random");
    let start = find(&m, &pong_state(2, 2, (9, 2), (-1, 0)));
    assert_eq!(start, 0);
    // Their Down (up the screen) is illegal: the paddle is at the top.
    let legal: Vec<&str> = m
        .rows(0)
        .map(|r| m.game.action_names()[m.row_action[r] as usize])
        .collect();
    assert_eq!(legal, vec!["Down", "Stop"]);
    // Stop: k = 0, one ball direction; the computer goes their Up (our Down) or stops.
    assert_outcomes(
        &m,
        0,
        "Stop",
        &[
            (&pong_state(2, 2, (8, 2), (-1, 0)), 0.5, LIVE),
            (&pong_state(2, 3, (8, 2), (-1, 0)), 0.5, LIVE),
        ],
    );
    // Their Up (pa' = 3): k = -1, the paddle candidate (-1,-1) and v itself, 1/4 each.
    assert_outcomes(
        &m,
        0,
        "Down",
        &[
            (&pong_state(3, 2, (8, 1), (-1, -1)), 0.25, LIVE),
            (&pong_state(3, 2, (8, 2), (-1, 0)), 0.25, LIVE),
            (&pong_state(3, 3, (8, 1), (-1, -1)), 0.25, LIVE),
            (&pong_state(3, 3, (8, 2), (-1, 0)), 0.25, LIVE),
        ],
    );
}

#[test]
fn pong_ball_on_the_agents_paddle_takes_the_mirror_half_the_time() {
    // Their id 401: the ball arrived at (9,2) with v = (+1,+1); pa = 2, pc = 3.
    let m = authors("p1", "random");
    let s = find(&m, &pong_state(2, 3, (9, 2), (1, 1)));
    let six = 1.0 / 6.0;
    let mut want = Vec::new();
    for pc in [2, 3, 4] {
        // k = 0: paddle candidate (-1,0); wall bounce of (+1,+1) off the back wall: (-1,+1).
        want.push(pong_state(2, pc, (8, 2), (-1, 0)));
        want.push(pong_state(2, pc, (8, 3), (-1, 1)));
    }
    let want_stop: Vec<_> = want.iter().map(|d| (d.as_str(), six, LIVE)).collect();
    assert_outcomes(&m, s, "Stop", &want_stop);
    // Their Up (our Down, pa' = 3): k = -1, paddle candidate (-1,-1); wall bounce (-1,+1).
    let mut want = Vec::new();
    for pc in [2, 3, 4] {
        want.push(pong_state(3, pc, (8, 1), (-1, -1)));
        want.push(pong_state(3, pc, (8, 3), (-1, 1)));
    }
    let want_down: Vec<_> = want.iter().map(|d| (d.as_str(), six, LIVE)).collect();
    assert_outcomes(&m, s, "Down", &want_down);
}

#[test]
fn pong_ball_on_the_computers_paddle_and_its_dead_end() {
    // Their id 112: ball (1,2), v = (-1,0), pc = 3; the agent's move does not matter.
    for (dynamics, up, stop, down) in [
        ("random", 1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0),
        // Distances after the moves: our Up (pc' = 2) 0, Stop 1, our Down 2.
        ("following:0.6", 0.6 + 0.4 / 3.0, 0.4 / 3.0, 0.4 / 3.0),
    ] {
        let m = authors("p1", dynamics);
        let s = find(&m, &pong_state(2, 3, (1, 2), (-1, 0)));
        assert_outcomes(
            &m,
            s,
            "Stop",
            &[
                // Our Up (their Down, pc' = 2): k = 0, straight back.
                (&pong_state(2, 2, (2, 2), (1, 0)), up, LIVE),
                // Stop: k = -1, off the upper cell, up the screen.
                (&pong_state(2, 3, (2, 1), (1, -1)), stop, LIVE),
                // Our Down (their Up, pc' = 4): k = -2, a dead end: the ball stays, a win.
                (&pong_state(2, 4, (1, 2), (-1, 0)), down, StateKind::Win),
            ],
        );
        let r = m
            .rows(s)
            .find(|&r| m.row_action[r] == action(&m, "Stop"))
            .unwrap();
        let rewards: BTreeSet<i64> = m.entries(r).map(|e| m.reward[e] as i64).collect();
        assert_eq!(rewards.into_iter().collect::<Vec<_>>(), vec![-1, 499]);
        let marked: Vec<bool> = steps(&m.game, m.code[s], action(&m, "Stop"))
            .iter()
            .map(|t| t.dead_end)
            .collect();
        assert_eq!(marked.iter().filter(|&&d| d).count(), 1);
    }
}

#[test]
fn pong_agent_dead_end_is_a_loss() {
    // The ball sits on the agent's lower cell (pa = 3, ball row 4); moving up the screen
    // (their Down) uncovers it: no ball move, a lose with the ball where it was.
    let m = authors("p1", "random");
    let s = find(&m, &pong_state(3, 3, (9, 4), (1, 1)));
    assert_eq!(outcomes(&m, s, "Up").len(), 3, "one per computer move");
    for (_, p, kind) in outcomes(&m, s, "Up") {
        assert_eq!(kind, StateKind::Lose);
        assert!((p - 1.0 / 3.0).abs() < 1e-12);
    }
    for t in steps(&m.game, m.code[s], action(&m, "Up")) {
        assert!(t.dead_end);
        assert!(m.game.describe(t.next).contains("ball=9,4 dir=+1,+1"));
    }
}

/// A Breakout state in `describe` form (b1/b2 brick lists are long: give them as text).
fn breakout_state(centre: u8, ball: (u8, u8), dir: (i8, i8), bricks: &str) -> String {
    format!(
        "paddle={},5..{},5 ball={},{} dir={:+},{:+} bricks={bricks}",
        centre - 1,
        centre + 1,
        ball.0,
        ball.1,
        dir.0,
        dir.1
    )
}

const B1_ALL: &str = "1,1;4,1;7,1;1,2;4,2;7,2";

#[test]
fn breakout_start_depends_on_the_paddle() {
    let m = authors("b1", "deterministic");
    assert_eq!(
        m.game.describe(m.code[0]),
        breakout_state(8, (8, 5), (0, -1), B1_ALL)
    );
    let legal: Vec<&str> = m
        .rows(0)
        .map(|r| m.game.action_names()[m.row_action[r] as usize])
        .collect();
    assert_eq!(
        legal,
        vec!["West", "Stop"],
        "East is illegal: (10,5) is a wall"
    );
    assert_outcomes(
        &m,
        0,
        "Stop",
        &[(&breakout_state(8, (8, 4), (0, -1), B1_ALL), 1.0, LIVE)],
    );
    // West (p' = 7): k = +1, up-right.
    assert_outcomes(
        &m,
        0,
        "West",
        &[(&breakout_state(7, (9, 4), (1, -1), B1_ALL), 1.0, LIVE)],
    );
}

#[test]
fn breakout_ball_passes_through_bricks() {
    let m = authors("b1", "deterministic");
    let index: HashMap<StateCode, usize> =
        m.code.iter().enumerate().map(|(i, &c)| (c, i)).collect();
    let stop = action(&m, "Stop");
    let after_row2 = "1,1;4,1;7,1;1,2;4,2";
    let after_row1 = "1,1;4,1;1,2;4,2";
    let path = [
        ((8, 4), (0, -1), B1_ALL, -1.0),
        ((8, 3), (0, -1), B1_ALL, -1.0),
        // Lands on a brick: group cols 7-9 of row 2 goes, the ball flies on.
        ((8, 2), (0, -1), after_row2, 9.0),
        ((8, 1), (0, -1), after_row1, 9.0),
        // (8,0) is the top wall: a plain reversal, back down through the cleared cells.
        ((8, 2), (0, 1), after_row1, -1.0),
        ((8, 3), (0, 1), after_row1, -1.0),
        ((8, 4), (0, 1), after_row1, -1.0),
        ((8, 5), (0, 1), after_row1, -1.0),
        // On the paddle centre: straight up again.
        ((8, 4), (0, -1), after_row1, -1.0),
    ];
    let mut s = 0;
    for (ball, dir, bricks, reward) in path {
        let r = m.rows(s).find(|&r| m.row_action[r] == stop).unwrap();
        let e = m.entries(r).start;
        assert_eq!(m.entries(r).len(), 1);
        let t = m.next[e] as usize;
        assert_eq!(
            m.game.describe(m.code[t]),
            breakout_state(8, ball, dir, bricks)
        );
        assert_eq!(m.reward[e], reward);
        assert_eq!(index[&m.code[t]], t);
        s = t;
    }
}

/// Every state of `m` with the ball at `ball` moving `dir` steps the ball to `to`, turning
/// to `out`, whatever the action; returns how many such states there are.
fn all_bounce(m: &Mdp, ball: (u8, u8), dir: (i8, i8), to: (u8, u8), out: (i8, i8)) -> usize {
    let at = format!("ball={},{} dir={:+},{:+}", ball.0, ball.1, dir.0, dir.1);
    let want = format!("ball={},{} dir={:+},{:+}", to.0, to.1, out.0, out.1);
    let mut n = 0;
    for s in 0..m.n_states() {
        if !m.game.describe(m.code[s]).contains(&at) || m.kind[s].is_terminal() {
            continue;
        }
        n += 1;
        for r in m.rows(s) {
            for e in m.entries(r) {
                let next = m.game.describe(m.code[m.next[e] as usize]);
                assert!(next.contains(&want), "{}: {at} -> {next}", m.name);
            }
        }
    }
    n
}

#[test]
fn breakout_outside_corner_flips_only_the_vertical() {
    // b1 id 55: ball (5,2) moving (-1,+1), the shelf end (4,3) diagonally ahead: FALLBACK
    // gives (-1,-1), not the physical (+1,-1).
    let m = authors("b1", "deterministic");
    assert!(all_bounce(&m, (5, 2), (-1, 1), (4, 1), (-1, -1)) > 0);
}

#[test]
fn breakout_inside_corner() {
    // b1 id 99: ball (1,2) moving (-1,+1), walls (0,2) and (1,3): two normals, FALLBACK
    // gives (+1,-1).
    let m = authors("b1", "deterministic");
    assert!(all_bounce(&m, (1, 2), (-1, 1), (2, 1), (1, -1)) > 0);
}

#[test]
fn breakout_b3_non_key_successors() {
    let m = authors("b3", "deterministic");
    let bricks = "1,2";
    for (centre, act, moved) in [(4, "West", 3), (6, "East", 7)] {
        let s = find(&m, &breakout_state(centre, (5, 5), (0, 1), bricks));
        // The paddle moves off the ball: a dead end, the ball stays, a lose.
        let dead = breakout_state(moved, (5, 5), (0, 1), bricks);
        assert_outcomes(&m, s, act, &[(&dead, 1.0, StateKind::Lose)]);
        let t = steps(&m.game, m.code[s], action(&m, act));
        assert!(t[0].dead_end);
        // No real ball move reaches it: it is not one of their keys, but it is ours.
        let reached_by_a_move = (0..m.n_states()).any(|s| {
            m.rows(s).any(|r| {
                steps(&m.game, m.code[s], m.row_action[r])
                    .iter()
                    .any(|t| !t.dead_end && m.game.describe(t.next) == dead)
            })
        });
        assert!(!reached_by_a_move);
        let r = m
            .rows(s)
            .find(|&r| m.row_action[r] == action(&m, act))
            .unwrap();
        assert_eq!(m.reward[m.entries(r).start], -501.0);
    }
}

#[test]
fn following_changes_probabilities_not_supports() {
    for name in ["p1", "p2"] {
        let random = authors(name, "random");
        for d in ["following:0.3", "following:0.6"] {
            let f = authors(name, d);
            assert_eq!(
                (&random.code, &random.next),
                (&f.code, &f.next),
                "{name}/{d}"
            );
            assert_ne!(random.prob, f.prob);
        }
    }
}

#[test]
fn exact_physics_is_untouched() {
    for (name, text) in BUILTIN {
        let l = Layout::parse(name, text).unwrap();
        let d = Dynamics::default_for(l.game);
        let plain = Mdp::build(&l, d).unwrap();
        let exact = Mdp::build_with_physics(&l, d, Physics::Exact).unwrap();
        assert_eq!(plain.physics(), Physics::Exact);
        assert_eq!(plain.name, exact.name);
        assert_eq!(plain.identity, mdp_identity(&l, d));
        assert_eq!(plain.identity, exact.identity);
        assert_eq!(
            (&plain.code, &plain.next, &plain.prob),
            (&exact.code, &exact.next, &exact.prob)
        );
        assert_eq!(plain.reward, exact.reward);
        let theirs = Mdp::build_with_physics(&l, d, Physics::Authors).unwrap();
        if l.game == indoor_core::layout::GameKind::Pacman {
            // The physics does not apply to PacMan: same game, same MDP, same identity.
            assert_eq!(theirs.physics(), Physics::Exact);
            assert_eq!(theirs.identity, plain.identity);
            assert_eq!((&theirs.code, &theirs.next), (&plain.code, &plain.next));
            assert_eq!(theirs.name, plain.name);
        } else {
            assert_eq!(theirs.physics(), Physics::Authors);
            assert_ne!(theirs.identity, plain.identity, "{name}: its own noise");
            assert_ne!(theirs.n_states(), plain.n_states());
            // The same encoding: the start state has the same code under both.
            assert_eq!(theirs.code[0], plain.code[0]);
        }
    }
}

#[test]
fn picture_drops_only_the_ball_direction() {
    for physics in [Physics::Exact, Physics::Authors] {
        let m = Mdp::build_with_physics(&layout("p1"), Dynamics::Random, physics).unwrap();
        let mut by_picture: HashMap<StateCode, Vec<usize>> = HashMap::new();
        for (s, &c) in m.code.iter().enumerate() {
            assert_eq!(m.game.observation_key(c), pong::picture(c));
            by_picture.entry(pong::picture(c)).or_default().push(s);
        }
        assert!(
            by_picture.len() < m.n_states(),
            "{physics}: some states alias"
        );
        for group in by_picture.values() {
            // States sharing a picture differ in the direction only.
            let strip = |s: usize| {
                let d = m.game.describe(m.code[s]);
                d[..d.find(" dir=").unwrap()].to_string()
            };
            assert!(group.iter().all(|&s| strip(s) == strip(group[0])));
            let dirs: HashSet<String> = group.iter().map(|&s| m.game.describe(m.code[s])).collect();
            assert_eq!(dirs.len(), group.len());
        }
    }
    // Other games key by the state itself.
    let b = authors("b1", "deterministic");
    assert_eq!(b.game.observation_key(b.code[3]), b.code[3]);
}

#[test]
fn noise_and_dp_work_on_the_authors_mdps() {
    let p1 = authors("p1", "random");
    let env = DeltaEnv::new(&p1, Sigma::new(0.5).unwrap(), 7);
    let world = World {
        mdp: &p1,
        noise: Some(Noise::fixed(&env)),
    };
    let mut rng = seed::rng(&[1, 2, 3]);
    let r = p1.rows(0).start;
    let (next, reward) = world.step(0, r, &mut rng);
    assert!(next < p1.n_states());
    assert_eq!(reward, p1.reward_of(0, next));
    let dense = env.dense_row(&p1, r);
    assert!((dense.iter().sum::<f64>() - 1.0).abs() < 1e-12);

    let b1 = authors("b1", "deterministic");
    let sol = dp::discounted(&b1, None, 0.9, 1e-10);
    assert!(sol.v.iter().all(|v| v.is_finite()));
    // Terminal states have value 0, and a win is within reach of the start.
    assert!(
        sol.v[0].is_finite() && sol.v[0] > 0.0,
        "V*(start) = {}",
        sol.v[0]
    );
    let noisy = DeltaEnv::new(&b1, Sigma::new(0.1).unwrap(), 3);
    assert!(dp::discounted(&b1, Some(&noisy), 0.9, 1e-8).v[0].is_finite());
}

#[test]
fn layouts_their_physics_cannot_take_are_refused() {
    // The agent's paddle (the ball's) on the left.
    let left = "%%%%%%%%\n%|    |%\n%.    |%\n%|    |%\n%      %\n%%%%%%%%\n";
    let l = Layout::parse("left.lay", left).unwrap();
    assert!(Game::new(&l, Dynamics::Random).is_ok());
    let e = Game::with_physics(&l, Dynamics::Random, Physics::Authors).unwrap_err();
    assert!(e.to_string().starts_with("left.lay:3:2:"), "{e}");
    assert!(e.to_string().contains("right-hand"), "{e}");
    // Bricks not aligned to their groups (cols 1-3, 4-6, ...).
    let shifted = "%%%%%%%%%\n% BBB   %\n%       %\n%  _._  %\n%%%%%%%%%\n";
    let l = Layout::parse("shifted.lay", shifted).unwrap();
    assert!(Game::new(&l, Dynamics::Deterministic).is_ok());
    let e = Mdp::build_with_physics(&l, Dynamics::Deterministic, Physics::Authors).unwrap_err();
    assert!(e.to_string().starts_with("shifted.lay:2:3:"), "{e}");
    assert!(e.to_string().contains("groups of 3"), "{e}");
    // The exact game's own checks still apply, and dynamics must fit.
    let l = layout("p1");
    assert!(Game::with_physics(&l, Dynamics::Deterministic, Physics::Authors).is_err());
}

#[test]
fn physics_names_round_trip() {
    for p in [Physics::Exact, Physics::Authors] {
        assert_eq!(p.to_string().parse::<Physics>().unwrap(), p);
        let json = serde_json::to_string(&p).unwrap();
        assert_eq!(serde_json::from_str::<Physics>(&json).unwrap(), p);
    }
    assert_eq!(Physics::default(), Physics::Exact);
    assert!("natural".parse::<Physics>().is_err());
}
