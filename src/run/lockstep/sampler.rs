//! The successor sampler of the lockstep engine: an MDP's rows padded to a fixed number of
//! successor slots with cumulative bounds, and the step of a noise-free or noisy world.
//!
//! Row r holds `width` slots (4 for every game but PacMan's teleporting ghost, whose rows are
//! wider): the running sums of the probabilities in f32, the last real one replaced by +∞
//! and the padding +∞ too, with each slot's successor and reward. A uniform u picks the
//! number of bounds ≤ u: no branch, and a zero-probability successor (a bound equal to the
//! one before it) can never be picked. A noisy world's step is the exact f64 sampler
//! ([`World::play_at`]) of the engine's own δ draws ([`super::GENERATOR`]: hashed values,
//! landings by rejection) fed with the lane's 53-bit uniform: the noise of a row is the same
//! function of (draw seed, row) in every lane and in the scalar reference.
//!
//! The lanes read the same rows in one piece where they can: [`Row4`] for a noise-free
//! step, [`EntryRow`] for a noisy step that lands on a standard successor (the f64 sampler's
//! pick, by exact thresholds); each successor's word carries what the next step needs
//! ([`Packed`]). The same steps, fewer dependent loads.

use crate::mdp::Mdp;
use crate::noise::World;

use super::generator::{unit_f32, unit_f64};

/// The Q slots of a state: the legal actions in the MDP's row order, then −∞.
pub const ACTIONS: usize = 4;

/// A row of 4 successor slots in one piece, for the lanes' noise-free step: the bounds, and
/// per slot the successor with what the step after it needs (its legal actions, whether it
/// is terminal) packed into its word ([`Packed`]), and the reward: 48 contiguous bytes a
/// step, where the separate arrays are four loads, two of them waiting on the successor.
#[derive(Debug, Clone, Copy)]
pub struct Row4 {
    pub bound: [f32; 4],
    pub next: [Packed; 4],
    pub reward: [f32; 4],
}

/// A successor state (below 2²⁸), its number of legal actions (bits 28–30) and whether it
/// is terminal (bit 31).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Packed(u32);

impl Packed {
    const STATE_BITS: u32 = 28;

    fn new(state: u32, n_legal: u8, terminal: bool) -> Packed {
        Packed(state | (n_legal as u32) << Packed::STATE_BITS | (terminal as u32) << 31)
    }

    #[inline(always)]
    pub fn state(self) -> u32 {
        self.0 & ((1 << Packed::STATE_BITS) - 1)
    }

    #[inline(always)]
    pub fn n_legal(self) -> u32 {
        (self.0 >> Packed::STATE_BITS) & 7
    }

    #[inline(always)]
    pub fn terminal(self) -> bool {
        self.0 >> 31 == 1
    }
}

/// A row of 4 entries in one piece for a noisy step that lands on a standard successor:
/// the f64 thresholds at which [`crate::noise::sample_standard`]'s walk over the row's
/// probabilities passes each entry (+∞ from the last real one on), and per slot the
/// successor ([`Packed`]) and reward. For x in [0, 1), the entry the walk picks is the
/// number of thresholds ≤ x, exactly: each step of the walk (x − p, rounded) is a
/// non-decreasing function of x, so the x that pass an entry are all those from some
/// double on, which [`EntryRow::threshold`] finds by bisection over the doubles' bits.
/// 64 bytes, aligned: one line of the cache.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
pub struct EntryRow {
    pub threshold: [f64; 4],
    pub next: [Packed; 4],
    pub reward: [f32; 4],
}

impl EntryRow {
    fn new(mdp: &Mdp, r: usize, n_legal: &[u8], terminal: &[bool]) -> EntryRow {
        let entries = mdp.entries(r);
        let probs = &mdp.prob[entries.clone()];
        let last = probs.len() - 1;
        let mut row = EntryRow {
            threshold: [f64::INFINITY; 4],
            next: [Packed(0); 4],
            reward: [0.0; 4],
        };
        for k in 0..4 {
            let e = entries.start + k.min(last);
            let s = mdp.next[e];
            row.next[k] = Packed::new(s, n_legal[s as usize], terminal[s as usize]);
            row.reward[k] = mdp.reward[e] as f32;
            if k < last {
                row.threshold[k] = EntryRow::threshold(probs, k);
            }
        }
        row
    }

    /// Whether the walk from x passes entry k (does not stop at entries 0 ..= k).
    fn passes(probs: &[f64], k: usize, mut x: f64) -> bool {
        for &p in &probs[..=k] {
            if x < p {
                return false;
            }
            x -= p;
        }
        true
    }

    /// The least x in [0, 1) whose walk passes entry k (+∞ if none does).
    fn threshold(probs: &[f64], k: usize) -> f64 {
        // Non-negative doubles are ordered as their bits.
        let (mut lo, mut hi) = (0u64, (1.0f64).to_bits());
        if EntryRow::passes(probs, k, 0.0) {
            return 0.0;
        }
        if !EntryRow::passes(probs, k, f64::from_bits(hi - 1)) {
            return f64::INFINITY;
        }
        // passes(lo) is false, passes(hi - 1) true: narrow to neighbours.
        hi -= 1;
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if EntryRow::passes(probs, k, f64::from_bits(mid)) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        f64::from_bits(hi)
    }

    /// The slot the walk picks for x in [0, 1).
    #[inline(always)]
    pub fn pick(&self, x: f64) -> usize {
        self.threshold.iter().map(|&t| (t <= x) as usize).sum()
    }
}

/// An MDP laid out for the lockstep engine.
#[derive(Debug)]
pub struct Table {
    /// Successor slots per row.
    pub width: usize,
    pub bound: Vec<f32>,
    pub next: Vec<u32>,
    pub reward: Vec<f32>,
    /// Legal actions per state (0 for a terminal state).
    pub n_legal: Vec<u8>,
    pub row_start: Vec<u32>,
    pub terminal: Vec<bool>,
    /// The rows as [`Row4`] when they have 4 slots and the states fit a [`Packed`] word
    /// (every game but the teleporting ghost); else empty.
    pub rows4: Vec<Row4>,
    /// The rows as [`EntryRow`] under the same condition; else empty.
    pub entry_rows: Vec<EntryRow>,
}

/// Why an MDP cannot be laid out so (its runs go to today's engine).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("state {state} of {mdp} has {actions} actions; the lockstep engine keeps at most 4")]
pub struct TooManyActions {
    pub mdp: String,
    pub state: usize,
    pub actions: usize,
}

impl Table {
    pub fn new(mdp: &Mdp) -> Result<Table, TooManyActions> {
        let mut n_legal = Vec::with_capacity(mdp.n_states());
        for s in 0..mdp.n_states() {
            let n = mdp.rows(s).len();
            if n > ACTIONS {
                return Err(TooManyActions {
                    mdp: mdp.name.clone(),
                    state: s,
                    actions: n,
                });
            }
            n_legal.push(n as u8);
        }
        let widest = (0..mdp.n_rows())
            .map(|r| mdp.entries(r).len())
            .max()
            .unwrap_or(1);
        let width = widest.next_multiple_of(4);
        let rows = mdp.n_rows();
        let (mut bound, mut next, mut reward) = (
            vec![f32::INFINITY; rows * width],
            vec![0; rows * width],
            vec![0.0; rows * width],
        );
        for r in 0..rows {
            let entries = mdp.entries(r);
            let last = entries.len() - 1;
            let mut sum = 0.0f64;
            for (k, e) in entries.enumerate() {
                sum += mdp.prob[e];
                let slot = r * width + k;
                if k < last {
                    bound[slot] = sum as f32;
                }
                next[slot] = mdp.next[e];
                reward[slot] = mdp.reward[e] as f32;
            }
            // Padding repeats the last successor (never picked: its bound is +∞ too).
            for k in last + 1..width {
                next[r * width + k] = next[r * width + last];
                reward[r * width + k] = reward[r * width + last];
            }
        }
        let terminal: Vec<bool> = mdp.kind.iter().map(|k| k.is_terminal()).collect();
        let rows4 = if width == 4 && mdp.n_states() < 1 << Packed::STATE_BITS {
            (0..rows)
                .map(|r| {
                    let slots = r * 4..r * 4 + 4;
                    let next: [u32; 4] = next[slots.clone()].try_into().expect("4 slots");
                    Row4 {
                        bound: bound[slots.clone()].try_into().expect("4 slots"),
                        next: next
                            .map(|s| Packed::new(s, n_legal[s as usize], terminal[s as usize])),
                        reward: reward[slots].try_into().expect("4 slots"),
                    }
                })
                .collect()
        } else {
            Vec::new()
        };
        let entry_rows = if rows4.is_empty() {
            Vec::new()
        } else {
            (0..rows)
                .map(|r| EntryRow::new(mdp, r, &n_legal, &terminal))
                .collect()
        };
        Ok(Table {
            width,
            bound,
            next,
            reward,
            n_legal,
            row_start: mdp.row_start.clone(),
            terminal,
            rows4,
            entry_rows,
        })
    }

    /// The successor and reward of a noise-free step from row `r` for the word `u`.
    #[inline(always)]
    pub fn standard(&self, r: usize, u: u32) -> (u32, f32) {
        let x = unit_f32(u);
        let start = r * self.width;
        let k = if self.width == 4 {
            // Every game's rows but the teleporting ghost's: four compares, no loop.
            let b: [f32; 4] = self.bound[start..start + 4]
                .try_into()
                .expect("a row of 4 slots");
            b.iter().map(|&b| (b <= x) as u32).sum::<u32>() as usize
        } else {
            self.bound[start..start + self.width]
                .iter()
                .map(|&b| (b <= x) as usize)
                .sum::<usize>()
        };
        (self.next[start + k], self.reward[start + k])
    }
}

/// Where a lane plays: the table of the world's MDP, and the world itself when it is not
/// plain (noisy, or under `jump`): then a step is the world's exact sampler.
#[derive(Clone, Copy)]
pub struct Ground<'a> {
    pub table: &'a Table,
    pub world: World<'a>,
}

impl Ground<'_> {
    /// One step from row `r` of state `s` with the step's two words: (next state, reward,
    /// whether the episode ends).
    #[inline(always)]
    pub fn step(&self, s: usize, r: usize, (u1, u2): (u32, u32)) -> (u32, f32, bool) {
        if self.world.noise.is_none() {
            let (next, reward) = self.table.standard(r, u1);
            return (next, reward, self.table.terminal[next as usize]);
        }
        let (next, reward, done) = self.world.play_at(s, r, unit_f64(u1, u2));
        (next as u32, reward as f32, done)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::fidelity::Fidelity;
    use crate::layout::{Layout, builtin};
    use crate::sigma::Sigma;
    use crate::world::WorldSpec;

    /// A noisy step's walk over a row's probabilities ([`crate::noise::sample_standard`])
    /// and the thresholds of [`EntryRow`] pick the same entry for every x: at each
    /// threshold and the double below it, and at random x, on rows of 1 to 4 entries whose
    /// probabilities are thirds, fifths and the following ghost's.
    #[test]
    fn entry_rows_pick_as_the_walk_over_the_probabilities() {
        let mut g = super::super::generator::Xoshiro128pp::seeded(11);
        let (mut checked, mut thresholds) = (0, 0);
        for (layout, dynamics) in [
            ("v2", "random"),
            ("v3", "directional:0.3"),
            ("p1", "following:0.6"),
            ("b1", "default"),
        ] {
            let l = Layout::parse(layout, builtin(layout).unwrap()).unwrap();
            let w =
                WorldSpec::build(&Arc::new(l), Some(dynamics), Sigma::new(0.0).unwrap()).unwrap();
            let mdp = w.build_mdp(Fidelity::EXACT).unwrap();
            let t = Table::new(&mdp).unwrap();
            assert_eq!(t.entry_rows.len(), mdp.n_rows(), "{layout}");
            for (r, row) in t.entry_rows.iter().enumerate() {
                let mut xs: Vec<f64> = (0..16)
                    .map(|_| unit_f64(g.next_u32(), g.next_u32()))
                    .collect();
                for &th in row.threshold.iter().filter(|t| t.is_finite()) {
                    xs.extend([th, f64::from_bits(th.to_bits().saturating_sub(1))]);
                    thresholds += 1;
                }
                xs.push(f64::from_bits((1.0f64).to_bits() - 1));
                for x in xs {
                    let k = row.pick(x);
                    assert_eq!(
                        row.next[k].state(),
                        crate::noise::sample_standard(&mdp, r, x) as u32,
                        "{layout} {dynamics} row {r} x {x}"
                    );
                    checked += 1;
                }
            }
        }
        assert!(
            checked > 100_000 && thresholds > 10_000,
            "{checked} {thresholds}"
        );
    }

    /// The padded rows pick each successor with its probability (to the f32 bound), never a
    /// zero-weight slot, and the last real successor for u at the top of [0, 1).
    #[test]
    fn padded_rows_pick_by_their_probabilities() {
        for layout in ["v2", "p1", "b1"] {
            let l = Layout::parse(layout, builtin(layout).unwrap()).unwrap();
            let w = WorldSpec::build(&Arc::new(l), None, Sigma::new(0.0).unwrap()).unwrap();
            let mdp = w.build_mdp(Fidelity::EXACT).unwrap();
            let t = Table::new(&mdp).unwrap();
            assert_eq!(t.width, 4, "{layout}");
            for r in (0..mdp.n_rows()).step_by(7) {
                let mut freq = vec![0.0; t.width];
                let n = 4096u32;
                for i in 0..n {
                    let u = (i << 20) | 0x80;
                    let (next, reward) = t.standard(r, u);
                    let k = (0..t.width)
                        .find(|&k| {
                            t.next[r * t.width + k] == next && t.reward[r * t.width + k] == reward
                        })
                        .unwrap();
                    freq[k] += 1.0 / n as f64;
                }
                for (k, e) in mdp.entries(r).enumerate() {
                    assert!(
                        (freq[k] - mdp.prob[e]).abs() < 2.0 / n as f64 + 1e-6,
                        "{layout} row {r} slot {k}: {} vs {}",
                        freq[k],
                        mdp.prob[e]
                    );
                }
                let last = mdp.entries(r).len() - 1;
                assert_eq!(t.standard(r, u32::MAX).0, mdp.next[mdp.entries(r).end - 1]);
                assert!(freq[last + 1..].iter().all(|&f| f == 0.0));
            }
        }
    }
}
