//! The counter-based δ generator (the lockstep engine's): every unit value x(r, j) is a pure
//! function of (draw key, row r, state j), computed on its own, so that a landing on the
//! noise needs a handful of values instead of the scan of a block.
//!
//! - **A value.** The row's two 32-bit keys are SplitMix64 of (draw key, r); the state's word
//!   is two rounds of Wellons' `lowbias32` integer hash, h = H(H(j ⊕ k₁) ⊕ k₂). |z| is drawn
//!   from it by the ziggurat of the half-normal (Marsaglia and Tsang 2000, 256 layers): the
//!   layer in the word's low 8 bits, the point across the layer in its top 23, accepted at
//!   once in 99 % of the words; otherwise (the wedge test, or the tail beyond r = 3.654) with
//!   further words of the same state under attempt-keyed streams. Bit 8 is the sign of z
//!   (clipped noise is 0 there). f32, the tables written out, the exp and the logarithm
//!   from [`crate::math32`], separate multiplies and adds: the same bits on every CPU and
//!   at every SIMD width, and a value does not depend on the values computed beside it.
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

use crate::math32::{exp_nonpositive, ln_unit};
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

/// The ziggurat of the half-normal density f(x) = e^(−x²/2) (unnormalised) in 256 layers
/// of equal area v = 0.004928673233974658 (Marsaglia and Tsang 2000): layer i ≥ 1 is the
/// box [0, xᵢ] × [f(xᵢ), f(xᵢ₊₁)], layer 0 the box [0, r] × [0, f(r)] with the tail beyond
/// r. Computed in f64 (the `v`, `r` and recurrence of the paper) and written here as f32, so
/// that no platform's libm enters the values; a test checks the recurrence.
const R: f32 = 3.654_152_9;
/// The layers' right edges x₀ > x₁ = r > … > x₂₅₆ = 0 (x₀ = v / f(r), the base layer's
/// width with its tail).
const X: [f32; 257] = [
    3.910758, 3.6541529, 3.4492784, 3.3202448, 3.224575, 3.1478894, 3.0835261, 3.0278378,
    2.9786034, 2.934367, 2.8941212, 2.8571386, 2.8228774, 2.7909212, 2.760944, 2.7326853,
    2.7059336, 2.6805146, 2.6562831, 2.6331165, 2.6109104, 2.589576, 2.5690355, 2.5492215,
    2.5300753, 2.5115445, 2.493583, 2.47615, 2.4592085, 2.4427254, 2.426671, 2.4110184, 2.3957431,
    2.380823, 2.3662372, 2.3519673, 2.3379962, 2.324308, 2.3108883, 2.2977233, 2.2848008, 2.272109,
    2.259637, 2.247375, 2.2353134, 2.2234433, 2.2117567, 2.2002456, 2.1889029, 2.1777215, 2.166695,
    2.1558177, 2.1450837, 2.1344872, 2.1240232, 2.113687, 2.1034741, 2.0933797, 2.0833998,
    2.0735302, 2.0637674, 2.054108, 2.044548, 2.0350842, 2.025714, 2.0164337, 2.0072408, 1.9981325,
    1.989106, 1.9801589, 1.9712887, 1.9624931, 1.9537697, 1.9451165, 1.9365314, 1.9280124,
    1.9195573, 1.9111645, 1.9028322, 1.8945585, 1.8863418, 1.8781805, 1.870073, 1.8620176,
    1.8540131, 1.8460579, 1.8381506, 1.83029, 1.8224746, 1.8147032, 1.8069746, 1.7992876, 1.791641,
    1.7840337, 1.7764645, 1.7689325, 1.7614363, 1.7539753, 1.7465483, 1.7391542, 1.7317923,
    1.7244616, 1.7171609, 1.7098897, 1.7026469, 1.6954317, 1.6882432, 1.6810807, 1.6739433,
    1.6668303, 1.6597408, 1.6526742, 1.6456295, 1.6386062, 1.6316035, 1.6246206, 1.6176568,
    1.6107116, 1.6037842, 1.5968738, 1.5899799, 1.5831017, 1.5762388, 1.5693902, 1.5625554,
    1.555734, 1.548925, 1.5421282, 1.5353426, 1.5285677, 1.521803, 1.5150478, 1.5083016, 1.5015637,
    1.4948335, 1.4881105, 1.481394, 1.4746835, 1.4679785, 1.4612782, 1.4545821, 1.4478897,
    1.4412003, 1.4345133, 1.4278282, 1.4211444, 1.4144613, 1.4077783, 1.4010948, 1.3944101,
    1.3877238, 1.3810352, 1.3743436, 1.3676486, 1.3609494, 1.3542453, 1.3475358, 1.3408203,
    1.3340981, 1.3273686, 1.320631, 1.3138846, 1.307129, 1.3003632, 1.2935867, 1.2867987,
    1.2799984, 1.2731853, 1.2663583, 1.2595168, 1.2526603, 1.2457875, 1.2388979, 1.2319906,
    1.2250646, 1.2181194, 1.2111537, 1.2041669, 1.1971577, 1.1901255, 1.1830691, 1.1759876,
    1.1688799, 1.1617448, 1.1545814, 1.1473885, 1.1401649, 1.1329093, 1.1256205, 1.1182972,
    1.1109381, 1.1035417, 1.0961066, 1.0886314, 1.0811144, 1.073554, 1.0659487, 1.0582964,
    1.0505956, 1.0428443, 1.0350405, 1.027182, 1.0192667, 1.0112925, 1.0032567, 0.995157,
    0.98699075, 0.9787552, 0.9704473, 0.96206415, 0.95360243, 0.9450587, 0.9364293, 0.92771053,
    0.91889817, 0.9099879, 0.9009752, 0.89185506, 0.88262224, 0.87327105, 0.8637955, 0.85418916,
    0.84444493, 0.8345553, 0.8245122, 0.8143067, 0.8039291, 0.79336905, 0.782615, 0.7716544,
    0.76047343, 0.74905664, 0.73738724, 0.72544616, 0.7132123, 0.70066184, 0.68776786, 0.6744998,
    0.6608226, 0.64669573, 0.6320722, 0.616897, 0.6011046, 0.5846168, 0.5673382, 0.5491517,
    0.52990973, 0.5094233, 0.48744395, 0.46363434, 0.4375184, 0.40838912, 0.37512133, 0.33573753,
    0.2861746, 0.2152419, 0.0,
];

/// f(xᵢ) = e^(−xᵢ²/2) (F[0] = f(r)).
const F: [f32; 257] = [
    0.001260286,
    0.001260286,
    0.0026090727,
    0.0040379725,
    0.0055224034,
    0.0070508756,
    0.0086165825,
    0.010214971,
    0.011842757,
    0.01349745,
    0.015177088,
    0.016880084,
    0.01860512,
    0.020351097,
    0.022117063,
    0.023902204,
    0.025705803,
    0.027527235,
    0.02936594,
    0.031221418,
    0.033093218,
    0.03498094,
    0.036884215,
    0.038802706,
    0.04073611,
    0.042684145,
    0.044646554,
    0.046623096,
    0.048613552,
    0.050617725,
    0.05263542,
    0.05466646,
    0.05671069,
    0.058767952,
    0.060838107,
    0.062921025,
    0.065016575,
    0.06712466,
    0.069245145,
    0.07137795,
    0.07352297,
    0.07568013,
    0.077849336,
    0.080030516,
    0.082223594,
    0.08442851,
    0.08664519,
    0.088873595,
    0.09111365,
    0.09336531,
    0.09562854,
    0.09790328,
    0.1001895,
    0.10248716,
    0.10479622,
    0.10711667,
    0.109448455,
    0.111791566,
    0.11414598,
    0.116511665,
    0.11888862,
    0.1212768,
    0.123676226,
    0.12608688,
    0.12850872,
    0.13094178,
    0.13338603,
    0.13584147,
    0.13830812,
    0.14078595,
    0.14327498,
    0.14577521,
    0.14828664,
    0.15080929,
    0.15334316,
    0.15588826,
    0.15844461,
    0.16101222,
    0.1635911,
    0.16618128,
    0.16878277,
    0.1713956,
    0.17401977,
    0.17665532,
    0.17930228,
    0.18196066,
    0.1846305,
    0.18731181,
    0.19000465,
    0.19270904,
    0.195425,
    0.19815259,
    0.20089182,
    0.20364276,
    0.2064054,
    0.20917983,
    0.21196608,
    0.21476418,
    0.21757418,
    0.22039613,
    0.22323008,
    0.22607607,
    0.22893417,
    0.23180442,
    0.23468687,
    0.23758158,
    0.2404886,
    0.24340801,
    0.24633986,
    0.24928421,
    0.25224113,
    0.25521067,
    0.2581929,
    0.2611879,
    0.26419577,
    0.2672165,
    0.27025026,
    0.27329704,
    0.276357,
    0.27943015,
    0.2825166,
    0.28561643,
    0.28872973,
    0.2918566,
    0.2949971,
    0.2981513,
    0.3013194,
    0.30450138,
    0.30769742,
    0.31090757,
    0.31413195,
    0.31737062,
    0.3206238,
    0.3238915,
    0.32717383,
    0.33047098,
    0.33378303,
    0.33711007,
    0.34045225,
    0.34380972,
    0.34718257,
    0.35057095,
    0.35397497,
    0.3573948,
    0.3608306,
    0.36428246,
    0.36775056,
    0.37123504,
    0.3747361,
    0.37825382,
    0.3817884,
    0.38534003,
    0.38890886,
    0.39249507,
    0.39609882,
    0.3997203,
    0.40335974,
    0.4070173,
    0.41069314,
    0.41438752,
    0.41810066,
    0.4218327,
    0.42558393,
    0.42935455,
    0.43314478,
    0.43695486,
    0.44078502,
    0.44463557,
    0.4485067,
    0.45239872,
    0.45631185,
    0.4602464,
    0.4642027,
    0.46818095,
    0.47218153,
    0.47620472,
    0.48025087,
    0.48432028,
    0.48841327,
    0.49253026,
    0.49667156,
    0.50083756,
    0.50502867,
    0.5092452,
    0.5134877,
    0.5177565,
    0.52205205,
    0.5263749,
    0.5307253,
    0.5351039,
    0.53951126,
    0.54394776,
    0.548414,
    0.5529105,
    0.5574379,
    0.56199676,
    0.56658775,
    0.5712115,
    0.57586867,
    0.58055997,
    0.5852862,
    0.590048,
    0.59484625,
    0.59968174,
    0.60455537,
    0.60946804,
    0.6144207,
    0.6194144,
    0.62445,
    0.62952876,
    0.6346518,
    0.6398203,
    0.6450355,
    0.6502987,
    0.65561146,
    0.66097516,
    0.6663914,
    0.6718617,
    0.677388,
    0.68297213,
    0.6886161,
    0.69432193,
    0.7000919,
    0.7059285,
    0.71183425,
    0.71781194,
    0.72386456,
    0.72999525,
    0.7362076,
    0.7425053,
    0.7488924,
    0.7553735,
    0.76195335,
    0.7686373,
    0.7754313,
    0.78234184,
    0.78937614,
    0.79654235,
    0.80384946,
    0.81130785,
    0.8189292,
    0.82672685,
    0.8347163,
    0.84291565,
    0.85134625,
    0.86003363,
    0.86900866,
    0.87830967,
    0.88798463,
    0.8980959,
    0.90872645,
    0.9199915,
    0.93206006,
    0.94519895,
    0.9598791,
    0.9771017,
    1.0,
];

/// The uniform in [0, 1) of a word's top 23 bits (a multiple of 2⁻²³).
#[inline(always)]
fn unit23(h: u32) -> f32 {
    // (Through i32: below 2²³, and AVX2 converts signed integers only.)
    ((h >> 9) as i32) as f32 * (1.0 / 8_388_608.0)
}

/// A uniform in (0, 1] from a word's top 24 bits, for a logarithm.
#[inline(always)]
fn unit_open(h: u32) -> f32 {
    (((h >> 8) + 1) as i32) as f32 * (1.0 / 16_777_216.0)
}

/// The ziggurat's first try on a word: the layer in its low 8 bits, the point x across the
/// layer's box in its top 23; (x, true) when x lies in the part of the box under the curve
/// (all but about 1 % of the words).
#[inline(always)]
fn first_try(h: u32) -> (f32, bool) {
    let layer = (h & 0xff) as usize;
    let x = unit23(h) * X[layer];
    (x, x < X[layer + 1])
}

/// The value of a word whose first try missed: the wedge test of its layer, or the tail
/// beyond r for the base layer, and new tries with the words of attempts 1, 2, … of the same
/// state, under the keys (k₁ ⊕ attempt·φ, k₂). They are the first words of "states"
/// j ⊕ attempt·φ, which for the first 16 attempts (more are never needed in practice) are at
/// least 2²⁴, beyond any MDP's states: no state's value shares them.
#[inline(never)]
fn slow_value(j: u32, (k1, k2): (u32, u32), mut h: u32) -> f32 {
    let mut attempt = 0u32;
    let mut next = || {
        attempt += 1;
        word(j, (k1 ^ attempt.wrapping_mul(0x9e37_79b9), k2))
    };
    loop {
        let (x, inside) = first_try(h);
        if inside {
            return x;
        }
        let layer = (h & 0xff) as usize;
        if layer == 0 {
            // The tail: r + a for a exponential of rate r, accepted with e^(−a²/2).
            loop {
                let a = -ln_unit(unit_open(next())) * (1.0 / R);
                let b = -ln_unit(unit_open(next()));
                if b + b > a * a {
                    return R + a;
                }
            }
        }
        let y = F[layer] + unit23(next()) * (F[layer + 1] - F[layer]);
        if y < exp_nonpositive(-0.5 * x * x) {
            return x;
        }
        h = next();
    }
}

/// The unit values of N states of a row: |z| or, for clipped noise, 0 when z < 0 (bit 8 of
/// the state's word is the sign).
#[inline(always)]
fn values_of<const N: usize>(j: [u32; N], keys: (u32, u32), sign: Sign) -> [f32; N] {
    let mut h = [0u32; N];
    for i in 0..N {
        h[i] = word(j[i], keys);
    }
    let mut x = [0.0f32; N];
    let mut inside = [true; N];
    let mut missed = false;
    for i in 0..N {
        (x[i], inside[i]) = first_try(h[i]);
        missed |= !inside[i];
    }
    if missed {
        for i in 0..N {
            if !inside[i] {
                x[i] = slow_value(j[i], keys, h[i]);
            }
        }
    }
    let clipped = sign == Sign::Clipped;
    for i in 0..N {
        x[i] = if clipped && (h[i] >> 8) & 1 == 1 {
            0.0
        } else {
            x[i]
        };
    }
    x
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
        let mut j = [0u32; CHUNK];
        for (i, j) in j.iter_mut().enumerate() {
            *j = (j0 + i) as u32;
        }
        let mut x = values_of(j, keys, self.sign);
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

    /// σ times the unit values of row r, all states (for dynamic programming's dense rows:
    /// compiled for the CPU's SIMD level, as the summaries are).
    pub(super) fn row(&self, r: usize, sigma: f64, out: &mut Vec<f64>) {
        struct Row<'a> {
            h: &'a Hashed,
            r: usize,
            sigma: f64,
            out: &'a mut Vec<f64>,
        }
        impl pulp::WithSimd for Row<'_> {
            type Output = ();
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _: S) {
                let h = self.h;
                self.out.clear();
                let keys = h.row_keys(self.r);
                for j0 in (0..h.n_states).step_by(CHUNK) {
                    let x = h.chunk(keys, j0);
                    let len = CHUNK.min(h.n_states - j0);
                    self.out
                        .extend(x[..len].iter().map(|&x| self.sigma * x as f64));
                }
            }
        }
        pulp::Arch::new().dispatch(Row {
            h: self,
            r,
            sigma,
            out,
        });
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
                let x = values_of(state, keys, self.sign);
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

    /// The written-out tables are the ziggurat of the paper: every layer of area v, the
    /// base layer with its tail too, and F = f(X).
    #[test]
    fn the_ziggurat_tables_have_layers_of_equal_area() {
        let f = |x: f64| (-0.5 * x * x).exp();
        let v = 0.004_928_673_233_974_658;
        let r = R as f64;
        let tail = (std::f64::consts::PI / 2.0).sqrt() * libm::erfc(r / std::f64::consts::SQRT_2);
        assert!(((r * f(r) + tail) - v).abs() < 1e-8);
        assert!((X[0] as f64 * f(r) - v).abs() < 1e-8);
        assert_eq!((X[1], X[256]), (R, 0.0));
        for i in 1..256 {
            let (a, b) = (X[i] as f64, X[i + 1] as f64);
            assert!(a > b);
            let area = a * (f(b) - f(a));
            assert!((area - v).abs() < 2e-4 * v, "layer {i}: {area}");
            assert!((F[i] as f64 - f(a)).abs() < 1e-7, "F[{i}]");
        }
    }

    /// A state's value does not depend on the other states computed beside it (the slow
    /// path is taken lane by lane); the values pass a Kolmogorov–Smirnov test against the
    /// half-normal law, tail beyond r included; bit 8 is the sign of clipped noise.
    #[test]
    fn the_values_are_half_normal() {
        let keys = (0x1234_5678, 0x9abc_def0);
        let n = 100_000u32;
        let mut values = Vec::with_capacity(n as usize);
        for j0 in (0..n).step_by(8) {
            let j: [u32; 8] = std::array::from_fn(|i| j0 + i as u32);
            let x = values_of(j, keys, Sign::Abs);
            for i in 0..8 {
                let alone = values_of([j[i]; 1], keys, Sign::Abs)[0];
                assert_eq!(x[i], alone, "state {}", j[i]);
            }
            values.extend(x.iter().map(|&x| x as f64));
        }
        values.sort_by(f64::total_cmp);
        let cdf = |x: f64| libm::erf(x / std::f64::consts::SQRT_2);
        let d = values
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                let c = cdf(x);
                (c - i as f64 / n as f64).max((i + 1) as f64 / n as f64 - c)
            })
            .fold(0.0, f64::max);
        // P(D·√n > 1.95) ≈ 0.001 under the law.
        assert!(d * (n as f64).sqrt() < 1.95, "D = {d}");
        // P(|z| > r) = 2.6e-4: about 26 values of the tail.
        let beyond = values.iter().filter(|&&x| x > R as f64).count();
        assert!((8..60).contains(&beyond), "{beyond} beyond r");
        let mut signs = [0; 2];
        for j in 0..64 {
            let negative = (word(j, keys) >> 8) & 1 == 1;
            let abs = values_of([j; 1], keys, Sign::Abs)[0];
            let clipped = values_of([j; 1], keys, Sign::Clipped)[0];
            assert_eq!(clipped, if negative { 0.0 } else { abs }, "state {j}");
            assert!(abs > 0.0);
            signs[negative as usize] += 1;
        }
        assert!(signs[0] > 10 && signs[1] > 10, "{signs:?}");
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
