//! f32 elementary functions written out, so that each is the same function, bit for bit,
//! in a scalar loop and in every SIMD lane, on every CPU (libm's are calls that do not
//! vectorise, and their last bit is the library's business): the lockstep engine's softmax
//! and the hashed δ generator ([`crate::noise`]) use them.
//!
//! [`exp_nonpositive`]: e^x for x ≤ 0. x is clamped to [−87, 0]; x = n·ln 2 + r with
//! n = round(x·log₂e) (rounded by the 1.5·2²³ shift, which is exact and needs no rounding
//! instruction) and |r| ≤ ln 2 / 2 by a two-part ln 2; e^r by its degree-6 Taylor
//! polynomial (truncation ≤ 1.2e-7 relative); then 2ⁿ put in the exponent bits. Separate
//! multiplies and adds, no fused multiply-add, so every CPU gives the same bits. Accuracy (the test measures it): relative error below
//! 4e-7 (about 3 ulp) on [−87, 0]; e^0 = 1 exactly; below −87 the value is e^−87 ≈ 1.6e-38,
//! which beside the softmax's largest weight (1) is nothing.

const LOG2_E: f32 = std::f32::consts::LOG2_E;
/// ln 2 in two parts: the high part has 9 significant bits, so n·LN2_HI is exact.
const LN2_HI: f32 = 0.693_145_75;
const LN2_LO: f32 = 1.428_606_8e-6;
/// 1.5·2²³: adding it rounds a float of magnitude below 2²² to an integer, to nearest.
const SHIFT: f32 = 12_582_912.0;

#[inline(always)]
pub fn exp_nonpositive(x: f32) -> f32 {
    let x = x.clamp(-87.0, 0.0);
    let t = x * LOG2_E + SHIFT;
    let n = t - SHIFT;
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    // t's significand holds SHIFT + n; n ≥ −126, so 2ⁿ is a normal float.
    // (Wrapping: a lane with nothing to decide may feed NaN through here, harmlessly.)
    let e = (t.to_bits() as i32).wrapping_sub(SHIFT.to_bits() as i32);
    f32::from_bits((e.wrapping_add(127) as u32) << 23) * p
}

/// ln x for x in (0, 1]: x = 2ᵉ·m with m in [√½, √2), ln m = 2·atanh(s) with
/// s = (m − 1)/(m + 1), |s| ≤ 0.172, by its series to s⁹ (truncation below 3e-9), evaluated
/// by Estrin's scheme. Relative error below 2e-7 (the test measures it).
#[inline(always)]
pub fn ln_unit(x: f32) -> f32 {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_within_its_stated_accuracy() {
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(f32::NEG_INFINITY), exp_nonpositive(-87.0));
        let mut worst = 0.0f64;
        let mut x = 0.0f32;
        while x > -87.0 {
            let want = (x as f64).exp();
            let got = exp_nonpositive(x) as f64;
            worst = worst.max(((got - want) / want).abs());
            x -= 0.000_37;
        }
        assert!(worst < 4e-7, "worst relative error {worst}");
        // Not an accident of the grid: the error is that of an f32 (well above f64's).
        assert!(worst > 1e-9);
    }

    #[test]
    fn ln_is_within_its_stated_accuracy() {
        assert_eq!(ln_unit(1.0), 0.0);
        let mut worst = 0.0f64;
        let mut x = 1.0f32;
        while x > 1e-30 {
            let want = (x as f64).ln();
            let got = ln_unit(x) as f64;
            if want != 0.0 {
                worst = worst.max(((got - want) / want).abs());
            }
            x *= 0.999_37;
        }
        assert!(worst < 2e-7, "worst relative error {worst}");
        assert!(worst > 1e-10);
    }
}
