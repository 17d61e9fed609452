//! Action selection over the legal actions of one state. `q` is the slice of the Q table
//! for that state's rows; each rule returns an offset into it.

pub mod boltzmann;
pub mod egreedy;

use rand::RngExt;

use crate::seed::Rng;

pub use boltzmann::Boltzmann;
pub use egreedy::EpsilonGreedy;

/// How a learner explores during training.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Exploration {
    Boltzmann(Boltzmann),
    EpsilonGreedy(EpsilonGreedy),
}

impl Exploration {
    /// The action for training episode `episode` (0-based) from the Q values of a state.
    #[inline]
    pub fn choose(&self, q: &[f64], episode: usize, rng: &mut Rng) -> usize {
        match self {
            Exploration::Boltzmann(b) => b.choose(q, rng),
            Exploration::EpsilonGreedy(e) => e.choose(q, episode, rng),
        }
    }
}

/// argmax of `q`, ties broken uniformly at random (SPEC 5.3).
#[inline]
pub fn greedy(q: &[f64], rng: &mut Rng) -> usize {
    let mut best = 0;
    let mut ties = 1;
    for i in 1..q.len() {
        if q[i] > q[best] {
            best = i;
            ties = 1;
        } else if q[i] == q[best] {
            ties += 1;
        }
    }
    if ties == 1 {
        return best;
    }
    let pick = rng.random_range(0..ties);
    let top = q[best];
    q.iter()
        .enumerate()
        .filter(|&(_, &x)| x == top)
        .nth(pick)
        .map(|(i, _)| i)
        .unwrap_or(best)
}
