//! The softmax's exp: e^x for x ≤ 0 in f32, written out so that it is the same function,
//! bit for bit, in the scalar reference and in every lane (libm's `expf` is a call that does
//! not vectorise, and its last bit is the library's business).
//!
//! x is clamped to [−87, 0]; x = n·ln 2 + r with n = round(x·log₂e) (rounded by the
//! 1.5·2²³ shift, which is exact and needs no rounding instruction) and |r| ≤ ln 2 / 2 by a
//! two-part ln 2; e^r by its degree-6 Taylor polynomial (truncation ≤ 1.2e-7 relative);
//! then 2ⁿ put in the exponent bits. Separate multiplies and adds, no fused multiply-add,
//! so every CPU gives the same bits. Accuracy (the test measures it): relative error below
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
}
