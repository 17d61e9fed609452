//! ε-greedy exploration: with probability ε a uniformly random legal action (the greedy
//! one included), else the greedy action. ε is 0.99 in the first training episode and
//! 0.025 afterwards (SPEC 5.3).

use rand::RngExt;

use crate::explore::greedy;
use crate::seed::Rng;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpsilonGreedy {
    /// ε during the first training episode.
    pub first_episode: f64,
    /// ε for every later training episode.
    pub later: f64,
}

impl EpsilonGreedy {
    #[inline]
    pub fn epsilon(&self, episode: usize) -> f64 {
        if episode == 0 {
            self.first_episode
        } else {
            self.later
        }
    }

    #[inline]
    pub fn choose(&self, q: &[f64], episode: usize, rng: &mut Rng) -> usize {
        if rng.random::<f64>() < self.epsilon(episode) {
            rng.random_range(0..q.len())
        } else {
            greedy(q, rng)
        }
    }
}
