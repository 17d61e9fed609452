//! Action choice of the lockstep engine over a state's 4 Q slots (legal actions first, the
//! rest −∞): Boltzmann, ε-greedy and the greedy test rule. Each is a pure function of the
//! slots and the decision's two words, so a lane and the scalar reference choose alike.
//!
//! Every decision takes two words (u1, u2) of the agent's stream, whatever the rule:
//! Boltzmann picks with u1; ε-greedy explores when u1 < ε and then picks the action with
//! u2, else it is greedy; greedy breaks ties (uniformly) with u2. A greedy test decision is
//! ε-greedy with ε = 0.

use super::exp::exp_nonpositive;
use super::generator::{below, unit_f32};
use super::sampler::ACTIONS;

/// The rule of one episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rule {
    /// Boltzmann with 1/T = `inv_temperature`; else ε-greedy with `epsilon`.
    pub boltzmann: bool,
    pub inv_temperature: f32,
    pub epsilon: f32,
}

impl Rule {
    /// The greedy test rule.
    pub const GREEDY: Rule = Rule {
        boltzmann: false,
        inv_temperature: 0.0,
        epsilon: 0.0,
    };
}

/// The largest of the slots.
#[inline(always)]
pub fn top(q: [f32; ACTIONS]) -> f32 {
    q[0].max(q[1]).max(q[2].max(q[3]))
}

/// The slot chosen by `rule` among the first `n` (≥ 1) of `q`.
#[inline(always)]
pub fn decide(q: [f32; ACTIONS], n: u32, rule: Rule, (u1, u2): (u32, u32)) -> u32 {
    let best = top(q);
    let boltzmann = {
        // Weights e^((q − max)/T), 0 past the legal ones; pick the number of running sums
        // ≤ u·Σ, the last legal one's bound +∞ so rounding stays among the legal actions.
        let mut sum = 0.0f32;
        let mut bound = [0.0f32; ACTIONS];
        for k in 0..ACTIONS {
            let w = if (k as u32) < n {
                exp_nonpositive((q[k] - best) * rule.inv_temperature)
            } else {
                0.0
            };
            sum += w;
            bound[k] = if k as u32 + 1 >= n {
                f32::INFINITY
            } else {
                sum
            };
        }
        let x = unit_f32(u1) * sum;
        bound.iter().map(|&b| (b <= x) as u32).sum::<u32>()
    };
    let greedy = {
        // The j-th slot equal to the largest, j uniform among them (−∞ is never the largest
        // of a live state).
        let ties = q.iter().map(|&v| (v == best) as u32).sum::<u32>();
        let j = below(u2, ties);
        let mut rank = 0;
        let mut pick = 0;
        for (k, &v) in q.iter().enumerate() {
            let tied = v == best;
            if tied && rank == j {
                pick = k as u32;
            }
            rank += tied as u32;
        }
        pick
    };
    let explores = unit_f32(u1) < rule.epsilon;
    if rule.boltzmann {
        boltzmann
    } else if explores {
        below(u2, n)
    } else {
        greedy
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NEG: f32 = f32::NEG_INFINITY;

    fn freq(q: [f32; 4], n: u32, rule: Rule) -> [f64; 4] {
        let mut count = [0u32; 4];
        let mut g = super::super::generator::Xoshiro128pp::seeded(5);
        let draws = 200_000;
        for _ in 0..draws {
            count[decide(q, n, rule, g.pair()) as usize] += 1;
        }
        count.map(|c| c as f64 / draws as f64)
    }

    #[test]
    fn each_rule_chooses_with_its_probabilities() {
        let boltzmann = Rule {
            boltzmann: true,
            inv_temperature: 1.0 / 1.5,
            epsilon: 0.0,
        };
        let q = [1.0, 0.0, -2.0, NEG];
        let f = freq(q, 3, boltzmann);
        let w: Vec<f64> = q[..3].iter().map(|&x| (x as f64 / 1.5).exp()).collect();
        let total: f64 = w.iter().sum();
        for k in 0..3 {
            assert!((f[k] - w[k] / total).abs() < 0.005, "{f:?}");
        }
        assert_eq!(f[3], 0.0);
        // Greedy: ties uniform, illegal slots never.
        let f = freq([0.0, 0.0, -1.0, NEG], 3, Rule::GREEDY);
        assert!((f[0] - 0.5).abs() < 0.005 && (f[1] - 0.5).abs() < 0.005 && f[2] == 0.0);
        // ε-greedy: ε spread over the legal actions, the rest on the greedy one.
        let eps = Rule {
            boltzmann: false,
            inv_temperature: 0.0,
            epsilon: 0.3,
        };
        let f = freq([0.0, 2.0, -1.0, NEG], 3, eps);
        assert!(
            (f[1] - 0.8).abs() < 0.005 && (f[0] - 0.1).abs() < 0.005,
            "{f:?}"
        );
        assert_eq!(f[3], 0.0);
        // One legal action: always it, whatever the words.
        for rule in [boltzmann, eps, Rule::GREEDY] {
            assert_eq!(freq([-3.0, NEG, NEG, NEG], 1, rule)[0], 1.0);
        }
    }
}
