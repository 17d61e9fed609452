//! When a seed won its final block: the threshold on a final-block score that separates a
//! won block from a lost one, per game, from the games' rewards (SPEC 3).
//!
//! The store keeps, per run and target, the block scores: each the mean undiscounted return
//! of the block's 10 greedy test episodes. Nothing finer (which episodes won) is kept, so a
//! win has to be read off that mean. In all three games an episode ends at a win state with
//! +500, at a lose state with −500, and every step costs 1; items (PacMan's food, Breakout's
//! bricks) add 10 each. The layouts of the paper have at most 2 food (PacMan) and 6 bricks
//! (Breakout), and Pong has no items, so:
//! * a won episode returns `500 + 10 k − T` (k items, T steps): positive unless it took more
//!   than `500 + 10 k` steps;
//! * a lost episode returns `−500 + 10 k − T`: negative, since a loss leaves an item
//!   (at most −451, a Breakout loss with 5 of 6 bricks broken);
//! * a truncated episode (the step cap hit, no terminal reward) returns `10 k − cap`:
//!   negative for any cap above 60 (the default cap is 1000).
//!
//! The threshold is therefore the midpoint of the two terminal rewards, `(+500 + −500)/2 =
//! 0`, the same for every game: a block is won when its test episodes won more reward than
//! they lost, which with quick wins and losses means more than half of them won. In a
//! deterministic world (noise-free Breakout) the greedy test episodes differ only where Q
//! values tie, so a block there is usually all won or all lost. The DQN's optional reward remap changes what it learns
//! from, not the recorded returns, so the same threshold holds for it. A layout of one's own
//! with more than 50 items would let a loss score above 0 and need a threshold of its own.

use crate::layout::GameKind;
use crate::mdp::TERMINAL_REWARD;

/// The final-block score above which a seed won its final block, for `game`.
pub fn win_threshold(game: GameKind) -> f64 {
    // Spelled out per game so that a game with asymmetric terminal rewards gets its own.
    let (win, lose) = match game {
        GameKind::Pacman | GameKind::Pong | GameKind::Breakout => {
            (TERMINAL_REWARD, -TERMINAL_REWARD)
        }
    };
    (win + lose) / 2.0
}
