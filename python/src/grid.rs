//! The grid observation of a state: one 0/1 channel per kind of piece over the layout's
//! cells, channels first (channel, row, col), as uint8. For PacMan the channels are the DQN's
//! input (dqn/src/obs.rs: walls, food, PacMan, ghost; there channels last, as floats).
//!
//! The pieces are read from the state's text (`Game::describe`, the `contents` of
//! states.csv), which names every piece by its cells (`col,row`, ranges `c,r..c,r`), so the
//! grid depends on a state's identity only and not on how the core packs it.

use indoor_core::layout::{GameKind, Layout};
use indoor_core::mdp::Mdp;

/// The channels of a game's grid, in order; channel 0 is always the walls.
pub fn channels(game: GameKind) -> &'static [&'static str] {
    match game {
        GameKind::Pacman => &["wall", "food", "pacman", "ghost"],
        GameKind::Pong => &["wall", "agent_paddle", "computer_paddle", "ball"],
        GameKind::Breakout => &["wall", "brick", "paddle", "ball"],
    }
}

/// Which channel a key of the state's text fills, and how many cells to the right a
/// position covers (a Breakout brick is 3 cells wide, named by its left cell).
fn channel_of(game: GameKind, key: &str) -> Option<(usize, usize)> {
    match (game, key) {
        (GameKind::Pacman, "food") => Some((1, 1)),
        (GameKind::Pacman, "pacman") => Some((2, 1)),
        (GameKind::Pacman, "ghost") => Some((3, 1)),
        (GameKind::Pong, "agent_paddle") => Some((1, 1)),
        (GameKind::Pong, "computer_paddle") => Some((2, 1)),
        (GameKind::Pong, "ball") => Some((3, 1)),
        (GameKind::Breakout, "bricks") => Some((1, indoor_core::games::breakout::BRICK_WIDTH)),
        (GameKind::Breakout, "paddle") => Some((2, 1)),
        (GameKind::Breakout, "ball") => Some((3, 1)),
        _ => None,
    }
}

fn cell(text: &str) -> Result<(usize, usize), String> {
    let (c, r) = text
        .split_once(',')
        .ok_or_else(|| format!("expected col,row, got {text:?}"))?;
    let parse = |x: &str| {
        x.parse::<usize>()
            .map_err(|_| format!("expected col,row, got {text:?}"))
    };
    Ok((parse(c)?, parse(r)?))
}

/// Every state's grid, state after state: `n_states × channels × height × width` bytes.
pub fn grids(layout: &Layout, mdp: &Mdp) -> Result<Vec<u8>, String> {
    let game = mdp.game_kind();
    let (h, w) = (layout.height, layout.width);
    let plane = h * w;
    let size = channels(game).len() * plane;
    let mut walls = vec![0u8; plane];
    for p in layout.positions().filter(|&p| layout.is_wall(p)) {
        walls[p.row as usize * w + p.col as usize] = 1;
    }
    let mut out = vec![0u8; size * mdp.n_states()];
    for (s, grid) in out.chunks_exact_mut(size).enumerate() {
        grid[..plane].copy_from_slice(&walls);
        let text = mdp.game.describe(mdp.code[s]);
        for token in text.split_whitespace() {
            let Some((key, value)) = token.split_once('=') else {
                continue;
            };
            let Some((channel, width)) = channel_of(game, key) else {
                continue;
            };
            for item in value.split(';').filter(|i| !i.is_empty()) {
                let (from, to) = match item.split_once("..") {
                    Some((a, b)) => (cell(a)?, cell(b)?),
                    None => {
                        let (c, r) = cell(item)?;
                        ((c, r), (c + width - 1, r))
                    }
                };
                for r in from.1..=to.1 {
                    for c in from.0..=to.0 {
                        if r >= h || c >= w {
                            return Err(format!(
                                "state {s} ({text}): cell {c},{r} is outside the {w}x{h} layout"
                            ));
                        }
                        grid[channel * plane + r * w + c] = 1;
                    }
                }
            }
        }
    }
    Ok(out)
}
