//! Boltzmann (softmax) exploration: P(a) = exp(Q(s,a)/T) / Σ_b exp(Q(s,b)/T).

use rand::RngExt;

use crate::seed::Rng;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Boltzmann {
    /// T; the paper uses 1.5.
    pub temperature: f64,
}

impl Boltzmann {
    #[inline]
    pub fn choose(&self, q: &[f64], rng: &mut Rng) -> usize {
        // Subtracting the largest Q keeps exp() finite; the probabilities are unchanged.
        debug_assert!(q.len() <= 8, "the games have at most 4 actions");
        let top = q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut weights = [0.0; 8];
        let mut total = 0.0;
        for (w, &x) in weights.iter_mut().zip(q) {
            // exp(0) = 1 exactly: the largest Q values (every one, in a state not yet
            // learned) skip the call (exp was a quarter of a noise-free step).
            *w = if x == top {
                1.0
            } else {
                ((x - top) / self.temperature).exp()
            };
            total += *w;
        }
        let mut u = rng.random::<f64>() * total;
        for (i, &w) in weights[..q.len()].iter().enumerate() {
            if u < w {
                return i;
            }
            u -= w;
        }
        q.len() - 1
    }
}
