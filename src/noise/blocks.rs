//! The δ generator of the sequential engine (and of every world outside the lockstep engine):
//! the values of row r, block b (states b·BLOCK .. b·BLOCK+BLOCK) are a PCG stream's normal
//! variates (ziggurat), the stream seeded with (draw key, r, b). A draw keeps, per row, the
//! running sum at the end of each block; a landing on the noise finds its block from those
//! and regenerates the block's values up to the state (half a block on average).

use rand_distr::{Distribution, StandardNormal};

use crate::seed;

use super::Sign;

/// Number of states whose noise values are regenerated together.
pub const BLOCK: usize = 32;

/// The counter-based generator of one draw: the values of row r, block b come from a
/// generator seeded with (key, r, b), so any block can be regenerated on its own.
#[derive(Debug, Clone, Copy)]
pub(super) struct Blocks {
    /// The key, mixed once: every block's seed starts with it.
    pub(super) key: seed::Prefix,
    pub(super) n_states: usize,
    pub(super) n_blocks: usize,
    pub(super) sign: Sign,
}

impl Blocks {
    pub(super) fn new(key: u64, n_states: usize, sign: Sign) -> Blocks {
        Blocks {
            key: seed::Prefix::of(&[key]),
            n_states,
            n_blocks: n_states.div_ceil(BLOCK),
            sign,
        }
    }

    /// The generator of row r, block b.
    #[inline]
    fn rng(&self, r: usize, b: usize) -> seed::Rng {
        self.key.rng(&[r as u64, b as u64])
    }

    /// Fills `out` with the unit noise values of the states of block `b`; returns how many.
    fn values(&self, r: usize, b: usize, out: &mut [f64; BLOCK]) -> usize {
        let len = BLOCK.min(self.n_states - b * BLOCK);
        let mut rng = self.rng(r, b);
        for v in out[..len].iter_mut() {
            let z: f64 = StandardNormal.sample(&mut rng);
            *v = self.sign.apply(z);
        }
        len
    }

    /// The sum of the unit noise values of block `b` of row r, in state order: the sum
    /// [`Blocks::values`] would give, added as the values are drawn (so that the chain of
    /// additions overlaps the drawing instead of following it).
    #[inline]
    fn block_sum(&self, r: usize, b: usize) -> f64 {
        let len = BLOCK.min(self.n_states - b * BLOCK);
        let mut rng = self.rng(r, b);
        let z = (0..len).map(move |_| -> f64 { StandardNormal.sample(&mut rng) });
        // The sign rule chosen once a block, not once a value.
        match self.sign {
            Sign::Abs => z.map(|z| Sign::Abs.apply(z)).sum(),
            Sign::Clipped => z.map(|z| Sign::Clipped.apply(z)).sum(),
        }
    }

    /// Writes the running sum at the end of every block of row r into `cum` (`n_blocks`
    /// values); returns the row's total. Cost: one normal variate per state.
    pub(super) fn cumulate(&self, r: usize, cum: &mut [f64]) -> f64 {
        let mut total = 0.0;
        for (b, c) in cum.iter_mut().enumerate() {
            total += self.block_sum(r, b);
            *c = total;
        }
        total
    }

    /// The state j with Σ_{i<j} x_i ≤ v < Σ_{i≤j} x_i in row r, for v in [0, row sum], given
    /// the row's block sums `cum` and its total (`cum`'s last value, passed from the row sums
    /// the caller has just read, to spare a cache miss). The block's values are drawn one by
    /// one and the scan stops at the state: on average half a block is regenerated.
    pub(super) fn locate(&self, cum: &[f64], total: f64, r: usize, v: f64) -> usize {
        let mut b = first_above(cum, total, v);
        if b == self.n_blocks {
            // v is the row's total (rounding): the last block that has mass. (With |z| that
            // is the last block; clipped noise can leave whole blocks at 0.)
            b = cum.partition_point(|&c| c < cum[self.n_blocks - 1]);
        }
        let mut rest = v - if b == 0 { 0.0 } else { cum[b - 1] };
        let len = BLOCK.min(self.n_states - b * BLOCK);
        let mut rng = self.rng(r, b);
        let mut last_with_mass = 0;
        for j in 0..len {
            let z: f64 = StandardNormal.sample(&mut rng);
            let x = self.sign.apply(z);
            if rest < x {
                return b * BLOCK + j;
            }
            rest -= x;
            if x > 0.0 {
                last_with_mass = j;
            }
        }
        // Rounding put v at the very end of the block: the last state with noise mass.
        b * BLOCK + last_with_mass
    }
}

impl Blocks {
    /// σ times the values of row r, all states (brute force).
    pub(super) fn row(&self, sigma: f64, r: usize, out: &mut Vec<f64>) {
        out.clear();
        let mut values = [0.0; BLOCK];
        for b in 0..self.n_blocks {
            let len = self.values(r, b, &mut values);
            out.extend(values[..len].iter().map(|z| sigma * z));
        }
    }
}

/// `cum.partition_point(|&c| c <= v)` for the non-decreasing block sums `cum` of a row whose
/// last value is `total`: the first block whose running sum exceeds v. Block sums of i.i.d.
/// values grow about linearly, so the search starts where v / total puts it and walks: one
/// or two reads of the row (a binary search reads log2(blocks) scattered ones, each a likely
/// cache miss), the same answer. A walk that runs long (clipped noise can leave whole blocks
/// empty) falls back to the binary search.
#[inline]
fn first_above(cum: &[f64], total: f64, v: f64) -> usize {
    const WALK: usize = 4;
    let n = cum.len();
    debug_assert_eq!(total, cum[n - 1]);
    if !(total > 0.0 && v < total) {
        return cum.partition_point(|&c| c <= v);
    }
    // v / total is in [0, 1); rounding can still put the product at n.
    let mut b = (((v / total) * n as f64) as usize).min(n - 1);
    if cum[b] <= v {
        for _ in 0..WALK {
            b += 1;
            if cum[b] > v {
                return b;
            }
        }
        b + 1 + cum[b + 1..].partition_point(|&c| c <= v)
    } else {
        for _ in 0..WALK {
            if b == 0 || cum[b - 1] <= v {
                return b;
            }
            b -= 1;
        }
        cum[..b].partition_point(|&c| c <= v)
    }
}

#[cfg(test)]
mod tests {
    use rand::RngExt;

    use super::*;

    /// The interpolation search gives the binary search's block for every v: on rows of
    /// i.i.d. sums (the guess lands near), of uneven sums (long walks, the fallbacks), with
    /// runs of empty blocks (clipped noise), at the block boundaries and at the total.
    #[test]
    fn first_above_is_the_partition_point() {
        let mut rng = seed::rng(&[7]);
        let mut rows: Vec<Vec<f64>> = Vec::new();
        for n in [1, 2, 3, 5, 31, 130] {
            rows.push((0..n).map(|_| rng.random::<f64>()).collect());
            // Mass in a few blocks only: the guess is far off.
            rows.push((0..n).map(|i| if i % 7 == 3 { 5.0 } else { 0.0 }).collect());
            rows.push((0..n).map(|i| if i + 1 == n { 1.0 } else { 0.0 }).collect());
            rows.push((0..n).map(|i| if i == 0 { 1.0 } else { 1e-9 }).collect());
        }
        let mut checked = 0;
        for values in rows {
            let mut total = 0.0;
            let cum: Vec<f64> = values
                .iter()
                .map(|x| {
                    total += x;
                    total
                })
                .collect();
            let mut vs: Vec<f64> = (0..200).map(|_| rng.random::<f64>() * total).collect();
            vs.extend(cum.iter().copied());
            vs.extend([0.0, total]);
            for v in vs {
                assert_eq!(
                    first_above(&cum, total, v),
                    cum.partition_point(|&c| c <= v),
                    "v = {v} in {cum:?}"
                );
                checked += 1;
            }
        }
        assert!(checked > 4000);
    }
}
