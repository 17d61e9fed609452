//! xoshiro128++ (Blackman and Vigna): the lockstep engine's generator, one per stream.
//!
//! Chosen over today's PCG64-MCG because its state and output are 32-bit words: a step is
//! adds, xors, shifts and rotations only, so eight streams advance together in one AVX2
//! register (AVX2 has no 64-bit multiply, which PCG needs). A stream's seed is the 64-bit
//! seed today's engine derives for it ([`crate::seed::derive`]), expanded by SplitMix64, so a
//! stream depends on its run's identity only, never on the lane that runs it.
//!
//! Every decision and every step draws a fixed number of words (see [`super::policy`] and
//! [`super::sampler`]), so that lanes in different situations stay in step and a lane's
//! stream advances exactly as the scalar reference's does.

use crate::seed::splitmix64;

/// One xoshiro128++ stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Xoshiro128pp {
    pub s: [u32; 4],
}

impl Xoshiro128pp {
    /// The stream of a derived 64-bit seed: the first two outputs of SplitMix64 from it, as
    /// four words (an all-zero state, which xoshiro cannot leave, is replaced).
    pub fn seeded(seed: u64) -> Xoshiro128pp {
        let a = splitmix64(seed);
        let b = splitmix64(seed.wrapping_add(0x9E37_79B9_7F4A_7C15));
        let s = [a as u32, (a >> 32) as u32, b as u32, (b >> 32) as u32];
        if s == [0; 4] {
            return Xoshiro128pp { s: [1, 0, 0, 0] };
        }
        Xoshiro128pp { s }
    }

    #[inline(always)]
    pub fn next_u32(&mut self) -> u32 {
        let s = &mut self.s;
        let out = s[0].wrapping_add(s[3]).rotate_left(7).wrapping_add(s[0]);
        let t = s[1] << 9;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(11);
        out
    }

    /// Two words: what every decision and every step draws.
    #[inline(always)]
    pub fn pair(&mut self) -> (u32, u32) {
        let a = self.next_u32();
        (a, self.next_u32())
    }
}

/// A uniform f32 in [0, 1) from the top 24 bits of a word (every value a multiple of 2⁻²⁴).
#[inline(always)]
pub fn unit_f32(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// A uniform f64 in [0, 1) from 53 bits of two words (for the δ-environments' f64 sampler).
#[inline(always)]
pub fn unit_f64(hi: u32, lo: u32) -> f64 {
    ((((hi as u64) << 32) | lo as u64) >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
}

/// An integer in 0..n from a word by one multiply (Lemire, without the rejection step: the
/// bias is below n / 2³² = 1e-9 for the at most 4 actions it picks among).
#[inline(always)]
pub fn below(x: u32, n: u32) -> u32 {
    ((x as u64 * n as u64) >> 32) as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference implementation's outputs from the state (1, 2, 3, 4) (the test vector
    /// of `rand_xoshiro` and of Vigna's C code).
    #[test]
    fn the_generator_is_xoshiro128_plus_plus() {
        let mut g = Xoshiro128pp { s: [1, 2, 3, 4] };
        let expected = [
            641, 1573767, 3222811527, 3517856514, 836907274, 4247214768, 3867114732, 1355841295,
            495546011, 621204420,
        ];
        for e in expected {
            assert_eq!(g.next_u32(), e);
        }
    }

    #[test]
    fn seeding_is_pinned_and_uniforms_stay_below_one() {
        let g = Xoshiro128pp::seeded(42);
        assert_ne!(g, Xoshiro128pp::seeded(43));
        assert_eq!(g, Xoshiro128pp::seeded(42));
        assert_eq!(unit_f32(u32::MAX), 1.0 - 1.0 / 16_777_216.0);
        assert!(unit_f64(u32::MAX, u32::MAX) < 1.0);
        assert_eq!(unit_f32(0), 0.0);
        assert_eq!(below(u32::MAX, 4), 3);
        assert_eq!(below(0, 4), 0);
        assert_eq!(below(1 << 30, 4), 1);
    }
}
