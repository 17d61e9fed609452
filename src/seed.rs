//! Stable hashing and seed derivation: every random stream of the engine is seeded from
//! these, so that results are the same bytes on every machine and in any order.
//!
//! The generator is PCG64-MCG (`rand_pcg::Pcg64Mcg`): its output is specified by the PCG
//! paper and fixed by the crate, unlike `StdRng`/`SmallRng`.

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// The random generator used for every stream.
pub type Rng = Pcg64Mcg;

/// SplitMix64's finaliser: a bijective mix with good avalanche.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a over the bytes, then SplitMix64: a stable 64-bit hash (not `DefaultHasher`,
/// whose output may change between Rust releases).
pub fn stable_hash(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    splitmix64(h)
}

/// Combines an ordered list of words into one seed.
pub fn derive(parts: &[u64]) -> u64 {
    Prefix::EMPTY.derive(parts)
}

/// A generator seeded from an ordered list of words.
pub fn rng(parts: &[u64]) -> Rng {
    Rng::seed_from_u64(derive(parts))
}

/// The first words of a derivation, mixed once: `Prefix::of(&[a]).rng(&[b, c])` is
/// `rng(&[a, b, c])`. For hot loops that derive many seeds with the same first words (the
/// noise blocks of one draw).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Prefix(u64);

impl Prefix {
    const EMPTY: Prefix = Prefix(0x1D00_5EED);

    pub fn of(parts: &[u64]) -> Prefix {
        Prefix(Prefix::EMPTY.derive(parts))
    }

    /// `derive` of the prefix's words followed by `parts`.
    #[inline]
    pub fn derive(self, parts: &[u64]) -> u64 {
        parts
            .iter()
            .fold(self.0, |acc, &p| splitmix64(acc ^ splitmix64(p)))
    }

    /// `rng` of the prefix's words followed by `parts`.
    #[inline]
    pub fn rng(self, parts: &[u64]) -> Rng {
        Rng::seed_from_u64(self.derive(parts))
    }
}

/// Stream labels, so that streams drawn from the same identity never coincide.
pub mod stream {
    // The ASCII bytes of the names.
    pub const NOISE: u64 = 0x6e_6f69_7365;
    pub const AGENT: u64 = 0x61_6765_6e74;
    pub const ENV: u64 = 0x65_6e76;
    pub const EPISODE: u64 = 0x65_7069_736f_6465;
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    const PINNED_HASH: u64 = 17_417_461_296_136_423_259;
    const PINNED_DERIVE: u64 = 12_060_850_816_066_526_012;
    const PINNED_FIRST_DRAW: u64 = 4_949_367_266_405_134_984;

    #[test]
    fn hash_and_generator_are_pinned() {
        // Changing these values changes every published result: do it on purpose only.
        assert_eq!(stable_hash(b"indoor"), PINNED_HASH);
        assert_eq!(derive(&[1, 2]), PINNED_DERIVE);
        assert_ne!(derive(&[1, 2]), derive(&[2, 1]));
        assert_eq!(Prefix::of(&[1]).derive(&[2]), PINNED_DERIVE);
        assert_eq!(Prefix::of(&[]).rng(&[42]).next_u64(), PINNED_FIRST_DRAW);
        assert_eq!(rng(&[42]).next_u64(), PINNED_FIRST_DRAW);
    }
}
