//! Action choice of the lockstep engine over a state's 4 Q slots (legal actions first, the
//! rest −∞): Boltzmann, ε-greedy and the greedy test rule. Each is a pure function of the
//! slots and the decision's two words, so a lane and the scalar reference choose alike.
//!
//! Every decision takes two words (u1, u2) of the agent's stream, whatever the rule:
//! Boltzmann picks with u1; ε-greedy explores when u1 < ε and then picks the action with
//! u2, else it is greedy; greedy breaks ties (uniformly) with u2. A greedy test decision is
//! ε-greedy with ε = 0.

use super::generator::{below, unit_f32};
use super::sampler::ACTIONS;
use crate::math32::exp_nonpositive;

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

/// [`decide`] for L lanes at once: lane l's choice from its slots `q[k][l]`, `n[l]` legal
/// actions, its rule and its words, the same bits as [`decide`] on that lane's inputs (the
/// same float operations in the same order). Each step is a loop over the lanes with a
/// branch-free body, so that the compiler makes it a few vector instructions. (Loops, not
/// `std::array::from_fn`: a closure that the compiler does not inline is compiled without
/// the caller's SIMD level.)
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn decide_lanes<const L: usize>(
    q: &[[f32; L]; ACTIONS],
    n: &[u32; L],
    boltzmann: &[bool; L],
    inv_temperature: &[f32; L],
    epsilon: &[f32; L],
    u1: &[u32; L],
    u2: &[u32; L],
) -> [u32; L] {
    let mut best = [0.0f32; L];
    let mut unit = [0.0f32; L];
    for l in 0..L {
        best[l] = q[0][l].max(q[1][l]).max(q[2][l].max(q[3][l]));
        unit[l] = unit_f32(u1[l]);
    }
    // Boltzmann: the running sums of the legal weights, the last legal one's bound +∞
    // (skipped when no lane is Boltzmann: ε-greedy training and every test).
    let mut picked = [0u32; L];
    if boltzmann.contains(&true) {
        picked = boltzmann_lanes(q, n, &best, inv_temperature, &unit);
        if !boltzmann.contains(&false) {
            // Every lane explores by Boltzmann (the lanes' training half of a job).
            return picked;
        }
    }
    // Greedy: the j-th of the slots equal to the largest, j uniform among them; the rank
    // of a tied slot is the number of tied slots before it.
    let mut tied = [[0u32; L]; ACTIONS];
    let mut ties = [0u32; L];
    for k in 0..ACTIONS {
        for l in 0..L {
            tied[k][l] = (q[k][l] == best[l]) as u32;
            ties[l] += tied[k][l];
        }
    }
    let j = below_lanes(u2, &ties);
    let mut rank = [0u32; L];
    let mut greedy = [0u32; L];
    for (k, t) in tied.iter().enumerate() {
        for l in 0..L {
            greedy[l] += (t[l] & (rank[l] == j[l]) as u32) * k as u32;
            rank[l] += t[l];
        }
    }
    let explore = below_lanes(u2, n);
    let mut choice = [0u32; L];
    for l in 0..L {
        // Selects by masks (which vectorise), not branches.
        let boltzmann = (boltzmann[l] as u32).wrapping_neg();
        let explores = ((unit[l] < epsilon[l]) as u32).wrapping_neg();
        let other = (explore[l] & explores) | (greedy[l] & !explores);
        choice[l] = (picked[l] & boltzmann) | (other & !boltzmann);
    }
    choice
}

/// [`below`] for L lanes in 32-bit arithmetic (which vectorises; the 64-bit product does
/// not): for n < 2¹⁶, ⌊x·n / 2³²⌋ = ⌊(a·n + ⌊b·n / 2¹⁶⌋) / 2¹⁶⌋ with x = a·2¹⁶ + b, exactly.
#[inline(always)]
fn below_lanes<const L: usize>(x: &[u32; L], n: &[u32; L]) -> [u32; L] {
    let mut out = [0u32; L];
    for l in 0..L {
        debug_assert!(n[l] <= ACTIONS as u32);
        let (a, b) = (x[l] >> 16, x[l] & 0xffff);
        out[l] = (a * n[l] + ((b * n[l]) >> 16)) >> 16;
    }
    out
}

/// The Boltzmann choices of [`decide_lanes`], lane by lane [`decide`]'s.
#[inline(always)]
fn boltzmann_lanes<const L: usize>(
    q: &[[f32; L]; ACTIONS],
    n: &[u32; L],
    best: &[f32; L],
    inv_temperature: &[f32; L],
    unit: &[f32; L],
) -> [u32; L] {
    let mut sum = [0.0f32; L];
    let mut bound = [[0.0f32; L]; ACTIONS];
    for k in 0..ACTIONS {
        for l in 0..L {
            let w = exp_nonpositive((q[k][l] - best[l]) * inv_temperature[l]);
            sum[l] += if (k as u32) < n[l] { w } else { 0.0 };
            bound[k][l] = if k as u32 + 1 >= n[l] {
                f32::INFINITY
            } else {
                sum[l]
            };
        }
    }
    let mut picked = [0u32; L];
    for l in 0..L {
        let x = unit[l] * sum[l];
        for b in &bound {
            picked[l] += (b[l] <= x) as u32;
        }
    }
    picked
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Lane by lane, [`decide_lanes`] is [`decide`]: random slots (with −∞ past the legal
    /// ones, ties, large gaps), legal counts, rules and words.
    #[test]
    fn the_lanes_decide_as_the_scalar_rule() {
        let mut g = super::super::generator::Xoshiro128pp::seeded(9);
        for _ in 0..20_000 {
            const L: usize = 8;
            let mut q = [[0.0f32; L]; ACTIONS];
            let (mut n, mut boltzmann) = ([0u32; L], [false; L]);
            let (mut inv, mut eps, mut u1, mut u2) = ([0.0; L], [0.0; L], [0; L], [0; L]);
            for l in 0..L {
                n[l] = 1 + below(g.next_u32(), 4);
                for k in 0..ACTIONS {
                    q[k][l] = if k as u32 >= n[l] {
                        f32::NEG_INFINITY
                    } else {
                        // Few distinct values, so that ties are common.
                        (below(g.next_u32(), 5) as f32 - 2.0) * [0.5, 40.0][k % 2]
                    };
                }
                boltzmann[l] = g.next_u32() & 1 == 1;
                inv[l] = if boltzmann[l] { 1.0 / 1.5 } else { 0.0 };
                eps[l] = if boltzmann[l] {
                    0.0
                } else {
                    unit_f32(g.next_u32())
                };
                (u1[l], u2[l]) = g.pair();
            }
            let lanes = decide_lanes(&q, &n, &boltzmann, &inv, &eps, &u1, &u2);
            for l in 0..L {
                let rule = Rule {
                    boltzmann: boltzmann[l],
                    inv_temperature: inv[l],
                    epsilon: eps[l],
                };
                let slots = std::array::from_fn(|k| q[k][l]);
                assert_eq!(
                    lanes[l],
                    decide(slots, n[l], rule, (u1[l], u2[l])),
                    "lane {l}"
                );
            }
        }
    }

    /// The lanes' 32-bit form of [`below`] is the 64-bit one, for every count of actions
    /// and words at the edges of every interval.
    #[test]
    fn the_lanes_pick_below_n_as_the_scalar_rule() {
        let mut g = super::super::generator::Xoshiro128pp::seeded(3);
        let mut words: Vec<u32> = (0..100_000).map(|_| g.next_u32()).collect();
        for n in 1..=4u64 {
            for k in 0..=n {
                let edge = ((k << 32) / n) as u32;
                words.extend([edge.wrapping_sub(1), edge, edge.wrapping_add(1)]);
            }
        }
        words.extend([0, 1, u32::MAX, u32::MAX - 1]);
        for x in words.chunks_exact(8) {
            let x: [u32; 8] = x.try_into().unwrap();
            for n in 0..=4 {
                let lanes = below_lanes(&x, &[n; 8]);
                for l in 0..8 {
                    assert_eq!(lanes[l], below(x[l], n), "x {} n {n}", x[l]);
                }
            }
        }
    }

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
