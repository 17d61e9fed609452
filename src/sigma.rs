//! The noise level σ of a δ-environment (SPEC 4): the standard deviation of δ, a finite
//! number ≥ 0, checked once when it is made; 0 is the noise-free MDP.

use std::fmt;
use std::hash::{Hash, Hasher};
use std::str::FromStr;

/// A noise level: finite and ≥ 0. Serialized as the bare number (the bytes of an `f64`), so
/// that run identities, the sweeps recorded in stores and wire specs read as they did when σ
/// was a plain `f64`; deserializing checks it.
#[derive(Debug, Clone, Copy, Default, PartialEq, PartialOrd, serde::Serialize)]
#[serde(transparent)]
pub struct Sigma(f64);

/// A σ that is not a finite number ≥ 0, or text that is not a number.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SigmaError {
    #[error("sigma must be a finite number >= 0 (the standard deviation of δ), got {0}")]
    Out(f64),
    #[error("sigma {0:?} is not a number")]
    NotANumber(String),
}

impl Sigma {
    /// The noise-free MDP.
    pub const ZERO: Sigma = Sigma(0.0);

    pub fn new(sigma: f64) -> Result<Sigma, SigmaError> {
        if sigma.is_finite() && sigma >= 0.0 {
            Ok(Sigma(sigma))
        } else {
            Err(SigmaError::Out(sigma))
        }
    }

    pub fn get(self) -> f64 {
        self.0
    }

    /// σ = 0: the noise-free MDP, no δ draw.
    pub fn is_zero(self) -> bool {
        self.0 == 0.0
    }

    /// The value's bits, with −0 as 0 (they are equal σ), for keys of maps.
    pub fn key(self) -> u64 {
        if self.is_zero() { 0 } else { self.0.to_bits() }
    }
}

// Never NaN, so equality is an equivalence.
impl Eq for Sigma {}

impl Hash for Sigma {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.key().hash(state);
    }
}

impl fmt::Display for Sigma {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&self.0, f)
    }
}

impl FromStr for Sigma {
    type Err = SigmaError;

    fn from_str(text: &str) -> Result<Sigma, SigmaError> {
        let value: f64 = text
            .trim()
            .parse()
            .map_err(|_| SigmaError::NotANumber(text.to_string()))?;
        Sigma::new(value)
    }
}

impl TryFrom<f64> for Sigma {
    type Error = SigmaError;

    fn try_from(sigma: f64) -> Result<Sigma, SigmaError> {
        Sigma::new(sigma)
    }
}

impl<'de> serde::Deserialize<'de> for Sigma {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Sigma, D::Error> {
        let value = f64::deserialize(d)?;
        Sigma::new(value).map_err(serde::de::Error::custom)
    }
}

/// `DYNAMICS[/SIGMA]`, the tail of a world's name (`random/0.5`, `directional:0.3`): the
/// dynamics as written and σ (0 when absent). Shared by the sweep file's comparisons and
/// `indoor train --test-on`, which differ only in what may come before it.
pub fn dynamics_and_sigma(text: &str) -> Result<(&str, Sigma), SigmaError> {
    match text.split_once('/') {
        None => Ok((text, Sigma::ZERO)),
        Some((dynamics, sigma)) => Ok((dynamics, sigma.parse()?)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_finite_non_negative_values_are_noise_levels() {
        for ok in [0.0, -0.0, 0.5, 1e300] {
            assert_eq!(Sigma::new(ok).unwrap().get(), ok);
        }
        for bad in [-0.5, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1e-300] {
            let e = Sigma::new(bad).unwrap_err().to_string();
            assert!(e.starts_with("sigma must be a finite number >= 0"), "{e}");
        }
        assert_eq!("0.25".parse::<Sigma>().unwrap().get(), 0.25);
        assert_eq!(
            "x".parse::<Sigma>().unwrap_err().to_string(),
            "sigma \"x\" is not a number"
        );
        assert!("-1".parse::<Sigma>().is_err());
        assert!("NaN".parse::<Sigma>().is_err());
    }

    #[test]
    fn serialized_bytes_are_those_of_the_bare_number() {
        let config = bincode::config::standard();
        for x in [0.0, 0.5, 0.1 + 0.2] {
            let s = Sigma::new(x).unwrap();
            assert_eq!(
                bincode::serde::encode_to_vec(s, config).unwrap(),
                bincode::serde::encode_to_vec(x, config).unwrap()
            );
            assert_eq!(
                serde_json::to_string(&s).unwrap(),
                serde_json::to_string(&x).unwrap()
            );
            assert_eq!(serde_json::from_str::<Sigma>(&x.to_string()).unwrap(), s);
        }
        let e = serde_json::from_str::<Sigma>("-2").unwrap_err().to_string();
        assert!(e.contains("sigma must be a finite number >= 0"), "{e}");
    }

    #[test]
    fn equal_sigmas_hash_alike() {
        let set: std::collections::HashSet<Sigma> = [0.0, -0.0, 0.5, 0.5]
            .into_iter()
            .map(|x| Sigma::new(x).unwrap())
            .collect();
        assert_eq!(set.len(), 2);
    }

    #[test]
    fn the_tail_of_a_world_name_reads_dynamics_and_sigma() {
        assert_eq!(
            dynamics_and_sigma("random/0.5").unwrap(),
            ("random", Sigma::new(0.5).unwrap())
        );
        assert_eq!(
            dynamics_and_sigma("directional:0.3").unwrap(),
            ("directional:0.3", Sigma::ZERO)
        );
        assert!(dynamics_and_sigma("random/many").is_err());
        assert!(dynamics_and_sigma("random/-1").is_err());
    }
}
