//! The counter-based δ generator (the lockstep engine's): every unit value x(r, j) is a pure
//! function of (draw key, row r, state j), computed on its own, so that a landing on the
//! noise needs a handful of values instead of the scan of a block.
//!
//! - **A value.** The row's two 32-bit keys are SplitMix64 of (draw key, r); the state's word
//!   is two rounds of Wellons' `lowbias32` integer hash, h = H(H(j ⊕ k₁) ⊕ k₂). Its top bit is
//!   the sign of z; its low 23 bits m give u = (2m + 1)·2⁻²⁴, the centre of one of 2²³
//!   equal cells of (0, 1); |z| = √2·erfinv(u) by Giles's single-precision erfinv ("Approximating
//!   the erfinv function", 2010) with the logarithm written out. So |z| is the half-normal
//!   quantile of u to within 2e-6 relative (the test measures it), cut at 5.46
//!   (P(|z| > 5.46) ≈ 5e-8). f32, separate multiplies and adds (no fused multiply-add), IEEE
//!   square root and division: the same bits on every CPU and at every SIMD width.
//!   Polynomials by Estrin's scheme (shorter chains of dependent operations than Horner's).
//! - **A row** keeps its sum (f64, 32 running sums over the states j ≡ i mod 32, added
//!   pairwise in a fixed order) and its largest value: 16 bytes a row (159 kB a draw on
//!   Pong p2), where the block generator keeps a sum per block of 32 states (10.4 MB).
//! - **A landing on the noise** is rejection sampling, exact: a candidate state j uniform on
//!   the n states is accepted with probability x(r, j) / max_j x(r, j). Eight candidates are
//!   tried at a time (one vector of each operation); n·max/Σx candidates are needed on
//!   average, about 4 on PacMan's grids and 5 on Pong p2 (the largest of n half-normal
//!   values grows as √(2 ln n)). The candidates' words hash a Weyl sequence keyed by the
//!   landing's own uniform (its 64 bits, through SplitMix64): no stream draws a variable
//!   number of words. A word times n gives the state in its high 32 bits and the acceptance
//!   uniform in the top 24 of its low 32 (the state's probability is off by at most n/2³²).
//!   After [`ROUNDS`] rounds, which only a row with its mass on a few states makes likely
//!   (clipped noise on a small row), the landing falls back to inversion over the row's
//!   values in state order: exact as well, since the rounds' failure does not depend on
//!   where the fallback lands.

use crate::seed::splitmix64;

use super::Sign;

/// States whose values are computed together (four vectors of eight: independent chains,
/// so that the CPU overlaps them).
const CHUNK: usize = 32;
/// Candidates a landing tries together: P(none of them accepted) is about 10 % on PacMan
/// (sixteen were slower: a landing is bound by the instructions of its values).
const WIDTH: usize = 8;
/// Rounds of [`WIDTH`] candidates before a landing falls back to inversion.
const ROUNDS: u32 = 64;

/// The generator of one draw's values.
#[derive(Debug, Clone, Copy)]
pub(super) struct Hashed {
    pub(super) key: u64,
    pub(super) n_states: usize,
    pub(super) sign: Sign,
}

/// Wellons' `lowbias32`: a 32-bit integer hash with near-ideal avalanche (bias 0.17).
#[inline(always)]
fn lowbias32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// The word of counter `c` under the keys `(k1, k2)`.
#[inline(always)]
fn word(c: u32, (k1, k2): (u32, u32)) -> u32 {
    lowbias32(lowbias32(c ^ k1) ^ k2)
}

/// The word of a landing's candidate `c`: one round of the hash over a Weyl sequence (as
/// SplitMix does), which is enough for a choice among states; the values' words, which are
/// the δ draw itself, take two rounds.
#[inline(always)]
fn candidate(c: u32, (t1, t2): (u32, u32)) -> u32 {
    lowbias32(t1.wrapping_add(c.wrapping_mul(0x9e37_79b9)) ^ t2)
}

/// Two 32-bit keys from a 64-bit one.
#[inline(always)]
fn split(k: u64) -> (u32, u32) {
    (k as u32, (k >> 32) as u32)
}

/// ln x for x in (0, 1] in f32: x = 2ᵉ·m with m in [√½, √2), ln m = 2·atanh(s) with
/// s = (m − 1)/(m + 1), |s| ≤ 0.172, by its series to s⁹ (truncation below 3e-9), the
/// series evaluated by Estrin's scheme (a shorter chain of dependent operations than
/// Horner's: a landing waits on it).
#[inline(always)]
fn ln(x: f32) -> f32 {
    let bits = x.to_bits();
    let mut e = ((bits >> 23) & 0xff) as i32 - 127;
    let mut m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let high = m > std::f32::consts::SQRT_2;
    m = if high { m * 0.5 } else { m };
    e += high as i32;
    let s = (m - 1.0) / (m + 1.0);
    let t = s * s;
    let t2 = t * t;
    let series = (1.0 + t * (1.0 / 3.0)) + t2 * ((1.0 / 5.0 + t * (1.0 / 7.0)) + t2 * (1.0 / 9.0));
    e as f32 * std::f32::consts::LN_2 + 2.0 * s * series
}

/// a₀ + a₁x + … + a₈x⁸ by Estrin's scheme.
#[inline(always)]
fn estrin8(a: &[f32; 9], x: f32) -> f32 {
    let x2 = x * x;
    let x4 = x2 * x2;
    let low = (a[0] + a[1] * x) + x2 * (a[2] + a[3] * x);
    let high = (a[4] + a[5] * x) + x2 * (a[6] + a[7] * x);
    (low + x4 * high) + (x4 * x4) * a[8]
}

/// Giles's coefficients, lowest degree first: the central branch (in w − 2.5) and the tail
/// branch (in √w − 3).
const CENTRAL: [f32; 9] = [
    1.501_409_4,
    0.246_640_73,
    -0.004_177_681_6,
    -0.001_253_725,
    0.000_218_580_87,
    -4.391_506_5e-6,
    -3.523_387_7e-6,
    3.432_739_4e-7,
    2.810_226_4e-8,
];
const TAIL: [f32; 9] = [
    2.832_976_8,
    1.001_674,
    0.009_438_870_5,
    -0.007_622_461_3,
    0.005_739_507_7,
    -0.003_673_428_4,
    0.001_349_343_2,
    0.000_100_950_56,
    -0.000_200_214_26,
];

/// erfinv(x) for x in (0, 1), Giles's single-precision approximation ("Approximating the
/// erfinv function", 2010), on N values: the central branch (w < 5, all but 0.34 % of the
/// values) for all, the tail branch only when a value needs it (square roots and a second
/// polynomial saved on most calls; the values are those of computing both and choosing).
#[inline(always)]
fn erfinv<const N: usize>(x: [f32; N]) -> [f32; N] {
    let mut w = [0.0f32; N];
    let mut out = [0.0f32; N];
    for i in 0..N {
        w[i] = -ln((1.0 - x[i]) * (1.0 + x[i]));
        out[i] = estrin8(&CENTRAL, w[i] - 2.5);
    }
    let mut tail = false;
    for &w in &w {
        tail |= w >= 5.0;
    }
    if tail {
        for i in 0..N {
            let q = estrin8(&TAIL, w[i].sqrt() - 3.0);
            out[i] = if w[i] < 5.0 { out[i] } else { q };
        }
    }
    for i in 0..N {
        out[i] *= x[i];
    }
    out
}

/// The unit values of N states' words: |z| or, for clipped noise, 0 when z < 0 (the word's
/// top bit).
#[inline(always)]
fn values_of<const N: usize>(h: [u32; N], sign: Sign) -> [f32; N] {
    let clipped = sign == Sign::Clipped;
    let mut u = [0.0f32; N];
    for i in 0..N {
        // (Through i32: below 2²⁴, and AVX2 converts signed integers only.)
        u[i] = (((h[i] & 0x007f_ffff) * 2 + 1) as i32) as f32 * (1.0 / 16_777_216.0);
    }
    let mut z = erfinv(u);
    for i in 0..N {
        z[i] *= std::f32::consts::SQRT_2;
        z[i] = if clipped && h[i] >> 31 == 1 {
            0.0
        } else {
            z[i]
        };
    }
    z
}

impl Hashed {
    pub(super) fn new(key: u64, n_states: usize, sign: Sign) -> Hashed {
        Hashed {
            key,
            n_states,
            sign,
        }
    }

    /// The two keys of row r.
    #[inline(always)]
    fn row_keys(&self, r: usize) -> (u32, u32) {
        split(splitmix64(self.key ^ splitmix64(r as u64)))
    }

    /// The values of states `j0 .. j0 + CHUNK` of a row (0 past the last state).
    #[inline(always)]
    fn chunk(&self, keys: (u32, u32), j0: usize) -> [f32; CHUNK] {
        let mut h = [0u32; CHUNK];
        for (i, h) in h.iter_mut().enumerate() {
            *h = word((j0 + i) as u32, keys);
        }
        let mut x = values_of(h, self.sign);
        for (i, x) in x.iter_mut().enumerate() {
            *x = if j0 + i < self.n_states { *x } else { 0.0 };
        }
        x
    }

    /// Row r's sum of values and its largest value.
    #[inline(always)]
    fn summarise_row(&self, r: usize) -> (f64, f32) {
        let keys = self.row_keys(r);
        let mut sums = [0.0f64; CHUNK];
        let mut max = [0.0f32; CHUNK];
        for j0 in (0..self.n_states).step_by(CHUNK) {
            let x = self.chunk(keys, j0);
            for i in 0..CHUNK {
                sums[i] += x[i] as f64;
                max[i] = if x[i] > max[i] { x[i] } else { max[i] };
            }
        }
        // The running sums added pairwise, in a fixed order.
        let mut width = CHUNK;
        while width > 1 {
            width /= 2;
            for i in 0..width {
                sums[i] += sums[i + width];
            }
        }
        (
            sums[0],
            max.iter().fold(0.0f32, |m, &x| if x > m { x } else { m }),
        )
    }

    /// The rows' sums and largest values (`max[r]` as f64), rows `first ..` of `sums`.
    pub(super) fn summarise(&self, first: usize, sums: &mut [f64], max: &mut [f64]) {
        struct Rows<'a> {
            h: &'a Hashed,
            first: usize,
            sums: &'a mut [f64],
            max: &'a mut [f64],
        }
        impl pulp::WithSimd for Rows<'_> {
            type Output = ();
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _: S) {
                for (i, (s, m)) in self.sums.iter_mut().zip(self.max.iter_mut()).enumerate() {
                    let (sum, max) = self.h.summarise_row(self.first + i);
                    (*s, *m) = (sum, max as f64);
                }
            }
        }
        pulp::Arch::new().dispatch(Rows {
            h: self,
            first,
            sums,
            max,
        });
    }

    /// The unit values of row r, all states.
    pub(super) fn row(&self, r: usize, sigma: f64, out: &mut Vec<f64>) {
        out.clear();
        let keys = self.row_keys(r);
        for j0 in (0..self.n_states).step_by(CHUNK) {
            let x = self.chunk(keys, j0);
            let len = CHUNK.min(self.n_states - j0);
            out.extend(x[..len].iter().map(|&x| sigma * x as f64));
        }
    }

    /// The state a landing on row r's noise picks, for a row of largest value `max` and sum
    /// `total`, from the landing's 64 random bits.
    pub(super) fn land(&self, r: usize, max: f64, total: f64, bits: u64) -> usize {
        struct Land<'a> {
            h: &'a Hashed,
            r: usize,
            max: f32,
            total: f64,
            bits: u64,
        }
        impl pulp::WithSimd for Land<'_> {
            type Output = usize;
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _: S) -> usize {
                self.h.land_in(self.r, self.max, self.total, self.bits)
            }
        }
        pulp::Arch::new().dispatch(Land {
            h: self,
            r,
            max: max as f32,
            total,
            bits,
        })
    }

    #[inline(always)]
    fn land_in(&self, r: usize, max: f32, total: f64, bits: u64) -> usize {
        let keys = self.row_keys(r);
        let trials = split(splitmix64(bits));
        let n = self.n_states as u64;
        if max > 0.0 {
            for round in 0..ROUNDS {
                // A candidate's word: the state in its high part, after the multiply by n,
                // and the acceptance uniform in the low part (Lemire's split: given the
                // state, the low part is uniform to within n/2³²).
                let mut state = [0u32; WIDTH];
                let mut a = [0.0f32; WIDTH];
                for i in 0..WIDTH {
                    let c = round * WIDTH as u32 + i as u32;
                    let p = candidate(c, trials) as u64 * n;
                    state[i] = (p >> 32) as u32;
                    a[i] = ((p as u32) >> 8) as f32 * (1.0 / 16_777_216.0);
                }
                let mut h = [0u32; WIDTH];
                for i in 0..WIDTH {
                    h[i] = word(state[i], keys);
                }
                let x = values_of(h, self.sign);
                let mut first = WIDTH;
                for i in (0..WIDTH).rev() {
                    if a[i] * max < x[i] {
                        first = i;
                    }
                }
                if first < WIDTH {
                    return state[first] as usize;
                }
            }
        }
        // Inversion: the state whose interval of the running sum holds v uniform on [0, Σx).
        let c = ROUNDS * WIDTH as u32;
        let (hi, lo) = (candidate(c, trials) as u64, candidate(c + 1, trials) as u64);
        let mut rest = ((hi << 21 | lo >> 11) as f64 * (1.0 / (1u64 << 53) as f64)) * total;
        let mut last_with_mass = 0;
        for j0 in (0..self.n_states).step_by(CHUNK) {
            let x = self.chunk(keys, j0);
            for (i, &x) in x.iter().enumerate() {
                let x = x as f64;
                if rest < x {
                    return j0 + i;
                }
                rest -= x;
                if x > 0.0 {
                    last_with_mass = j0 + i;
                }
            }
        }
        // Rounding put v past the row's values: the last state with mass.
        last_with_mass
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// √2·erfinv(u) is the half-normal quantile to within 2e-6 relative over the cells.
    #[test]
    fn the_values_are_half_normal_quantiles() {
        let mut worst = 0.0f64;
        for m in (0..1u32 << 23).step_by(997).chain([(1 << 23) - 1]) {
            let u = (m * 2 + 1) as f64 / 16_777_216.0;
            let want = std::f64::consts::SQRT_2 * statrs::function::erf::erf_inv(u);
            // Alone, and among central values (the tail branch taken for one lane only).
            let alone = values_of([m; WIDTH], Sign::Abs)[3] as f64;
            let mut h = [1 << 22; WIDTH];
            h[5] = m;
            let among = values_of(h, Sign::Abs)[5] as f64;
            assert_eq!(alone, among);
            worst = worst.max(((alone - want) / want).abs());
        }
        assert!(worst < 2e-6, "worst relative error {worst}");
        assert!(
            worst > 1e-9,
            "an f32 approximation, not an accident of the grid"
        );
        // The top bit is the sign: clipped noise is 0 there, the same value elsewhere.
        let v = |h: u32, sign| values_of([h; WIDTH], sign)[0];
        assert_eq!(v(0x8000_1234, Sign::Clipped), 0.0);
        assert_eq!(v(0x1234, Sign::Clipped), v(0x8000_1234, Sign::Abs));
    }

    /// Over a draw's values: the half-normal's mean √(2/π) and second moment 1, rows that
    /// differ, and clipped noise zero on about half the states.
    #[test]
    fn a_draws_values_have_the_half_normal_moments() {
        let h = Hashed::new(0x5eed, 1000, Sign::Abs);
        let (mut n, mut sum, mut sq) = (0.0, 0.0, 0.0);
        let mut row = Vec::new();
        for r in 0..200 {
            h.row(r, 1.0, &mut row);
            assert_eq!(row.len(), 1000);
            n += row.len() as f64;
            sum += row.iter().sum::<f64>();
            sq += row.iter().map(|x| x * x).sum::<f64>();
        }
        let mean = sum / n;
        // SE of the mean: sqrt((1 − 2/π) / 200,000) = 0.0013.
        assert!(
            (mean - (2.0 / std::f64::consts::PI).sqrt()).abs() < 0.005,
            "{mean}"
        );
        assert!((sq / n - 1.0).abs() < 0.01, "{}", sq / n);
        let mut other = Vec::new();
        h.row(1, 1.0, &mut other);
        h.row(0, 1.0, &mut row);
        assert!(row.iter().zip(&other).filter(|(a, b)| a == b).count() < 5);
        let c = Hashed::new(0x5eed, 1000, Sign::Clipped);
        c.row(0, 1.0, &mut other);
        let zeros = other.iter().filter(|&&x| x == 0.0).count();
        assert!((430..570).contains(&zeros), "{zeros}");
        for (a, b) in row.iter().zip(&other) {
            assert!(*b == 0.0 || a == b);
        }
    }

    /// The summaries are the row's values summed and maximised.
    #[test]
    fn the_summaries_are_the_rows_sum_and_max() {
        for n in [1, 7, 8, 9, 466] {
            let h = Hashed::new(42, n, Sign::Abs);
            let (mut sums, mut max) = (vec![0.0; 5], vec![0.0; 5]);
            h.summarise(3, &mut sums, &mut max);
            let mut row = Vec::new();
            for i in 0..5 {
                h.row(3 + i, 1.0, &mut row);
                let want: f64 = row.iter().sum();
                assert!((sums[i] - want).abs() < 1e-9 * want, "n {n} row {i}");
                assert_eq!(max[i], row.iter().cloned().fold(0.0, f64::max));
            }
        }
    }

    /// Landings pick each state with probability x_j / Σx (chi-square over a row's states),
    /// by rejection and by the fallback (forced by a maximum far above the values, which
    /// refuses almost every candidate) alike; never a state without mass.
    #[test]
    fn landings_follow_the_values() {
        for (n, sign, forced) in [
            (40, Sign::Abs, false),
            (40, Sign::Clipped, false),
            (300, Sign::Abs, false),
            (40, Sign::Clipped, true),
        ] {
            let h = Hashed::new(7, n, sign);
            let r = 5;
            let mut row = Vec::new();
            h.row(r, 1.0, &mut row);
            let total: f64 = row.iter().sum();
            let max = if forced {
                1e9
            } else {
                row.iter().cloned().fold(0.0, f64::max)
            };
            let draws = if forced { 20_000 } else { 200_000u64 };
            let mut count = vec![0u64; n];
            for i in 0..draws {
                count[h.land(r, max, total, splitmix64(i))] += 1;
            }
            let chi2: f64 = (0..n)
                .filter(|&j| row[j] > 0.0)
                .map(|j| {
                    let e = draws as f64 * row[j] / total;
                    (count[j] as f64 - e).powi(2) / e
                })
                .sum();
            let df = row.iter().filter(|&&x| x > 0.0).count() as f64 - 1.0;
            // Mean df, SD sqrt(2 df): 5 SD above is a failure.
            assert!(
                chi2 < df + 5.0 * (2.0 * df).sqrt(),
                "n {n} {sign:?} forced {forced}: {chi2} on {df}"
            );
            assert!((0..n).all(|j| row[j] > 0.0 || count[j] == 0));
        }
    }
}
