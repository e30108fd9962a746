//! The scalar type the controller is generic over (`f32` on the MCU, `f64` on the host).
//!
//! Everything the control law needs beyond field arithmetic lives here, so that the
//! expensive part of a step on a Cortex-M4F — trigonometry — is chosen per type:
//! `f64` uses `libm` (correctly rounded to < 1 ulp), `f32` uses [`sin_cos_f32`], a
//! single-precision kernel with Cody–Waite range reduction that never touches f64.

use nalgebra::RealField;

/// A real scalar the controller can run on.
pub trait Real: RealField + Copy + PartialOrd {
    /// `(sin x, cos x)` computed together.
    fn sin_cos_fast(self) -> (Self, Self);
    /// Converts a literal; exact for `f64`, rounded to nearest for `f32`.
    fn lit(value: f64) -> Self;
    /// Converts a count (rounded to nearest for `f32` above 2²⁴; one instruction on an FPU).
    fn from_count(count: u32) -> Self;
    /// Widens to `f64` (exact for both types).
    fn to_f64(self) -> f64;
    /// `true` unless the value is NaN or ±∞.
    fn finite(self) -> bool;
    /// e^x.
    fn exp_fast(self) -> Self;
    /// `self` clipped to [−limit, limit], and whether it was clipped; `limit` ≥ 0, `self`
    /// not NaN.
    fn clip(self, limit: Self) -> (Self, bool);
    /// The largest torque overload (demand / limit) whose direction this type still resolves:
    /// 10⁻⁴/ε (839 for f32, 4.5·10¹¹ for f64; see `Controller::saturate`).
    fn resolved_overload() -> Self;
    /// |self| > limit, or self is NaN; `limit` ≥ 0 (f32: one integer compare on the bits, as in
    /// `clip`).
    fn beyond(self, limit: Self) -> bool;
    /// A word whose top bit is set exactly when `self.beyond(limit)`: several OR'd together
    /// and tested once decide "any beyond" (f32: `limit`'s bits minus |self|'s, no compare).
    fn beyond_bit(self, limit: Self) -> u32;
    /// 32 bits that change whenever the value's bits change (f32: its bits; f64: the xor of
    /// its halves): compares readings bit for bit without storing them (frozen-sensor check).
    fn fingerprint(self) -> u32;
}

impl Real for f64 {
    #[inline]
    fn sin_cos_fast(self) -> (f64, f64) {
        libm::sincos(self)
    }
    #[inline]
    fn lit(value: f64) -> f64 {
        value
    }
    #[inline]
    fn from_count(count: u32) -> f64 {
        f64::from(count)
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn finite(self) -> bool {
        self.is_finite()
    }
    #[inline]
    fn exp_fast(self) -> f64 {
        libm::exp(self)
    }
    #[inline]
    fn resolved_overload() -> f64 {
        1e-4 / f64::EPSILON
    }
    #[inline(always)]
    fn clip(self, limit: f64) -> (f64, bool) {
        if self > limit {
            (limit, true)
        } else if self < -limit {
            (-limit, true)
        } else {
            (self, false)
        }
    }
    #[inline(always)]
    fn beyond(self, limit: f64) -> bool {
        let within = self.abs() <= limit;
        !within
    }
    #[inline(always)]
    fn beyond_bit(self, limit: f64) -> u32 {
        u32::from(self.beyond(limit)) << 31
    }
    #[inline(always)]
    fn fingerprint(self) -> u32 {
        let bits = self.to_bits();
        (bits ^ (bits >> 32)) as u32
    }
}

impl Real for f32 {
    #[inline]
    fn sin_cos_fast(self) -> (f32, f32) {
        sin_cos_f32(self)
    }
    #[inline]
    fn lit(value: f64) -> f32 {
        value as f32
    }
    #[inline]
    fn from_count(count: u32) -> f32 {
        count as f32
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline]
    fn finite(self) -> bool {
        self.is_finite()
    }
    #[inline]
    fn exp_fast(self) -> f32 {
        libm::expf(self)
    }
    #[inline]
    fn resolved_overload() -> f32 {
        1e-4 / f32::EPSILON
    }
    /// On the bit patterns: for non-negative floats the order of the magnitudes is the
    /// order of the bits, so one integer compare decides, and the clipped value is the
    /// limit with the sign of `self` (an M4F has no float min/max instruction).
    #[inline(always)]
    fn clip(self, limit: f32) -> (f32, bool) {
        const SIGN: u32 = 0x8000_0000;
        let (bits, limit_bits) = (self.to_bits(), limit.to_bits());
        let over = bits & !SIGN > limit_bits;
        let out = if over { (bits & SIGN) | limit_bits } else { bits };
        (f32::from_bits(out), over)
    }
    /// NaN's magnitude bits are above every finite value's, so NaN is beyond any limit.
    #[inline(always)]
    fn beyond(self, limit: f32) -> bool {
        self.to_bits() & 0x7fff_ffff > limit.to_bits()
    }
    /// Both magnitudes are below 2³¹ as bits, so the difference is negative (top bit set)
    /// exactly when |self|'s bits exceed the limit's, as in [`Real::beyond`].
    #[inline(always)]
    fn beyond_bit(self, limit: f32) -> u32 {
        limit.to_bits().wrapping_sub(self.to_bits() & 0x7fff_ffff)
    }
    #[inline(always)]
    fn fingerprint(self) -> u32 {
        self.to_bits()
    }
}

/// `true` if every value is finite (not NaN, not ±∞).
///
/// x·0 is ±0 for finite x and NaN for NaN and ±∞, so the sum of the x·0 is zero exactly
/// when all are finite: one multiply-add per value and one compare, no early exits — on an
/// M4F about a fifth of the instructions of `iter().all(|x| x.is_finite())`.
#[inline(always)]
pub fn all_finite<T: Real>(values: impl IntoIterator<Item = T>) -> bool {
    values.into_iter().fold(T::zero(), |acc, x| acc + x * T::zero()) == T::zero()
}

/// Largest |x| for which [`sin_cos_f32`] keeps its stated accuracy.
///
/// Beyond it the three-part Cody–Waite reduction loses bits; the controller rejects joint
/// angles this large long before (see `ControllerConfig::max_abs_joint_angle`).
pub const SIN_COS_F32_RANGE: f32 = 8192.0;

/// Bound on the absolute error of [`sin_cos_f32`] against f64 `libm` over
/// |x| ≤ [`SIN_COS_F32_RANGE`], checked by test `sin_cos_f32_accuracy` at 600 000 points
/// (measured maximum 9.2e-8, i.e. below 1 ulp of 1.0 = 1.19e-7).
pub const SIN_COS_F32_MAX_ERROR: f32 = 1.0e-7;

/// Single-precision `(sin x, cos x)`.
///
/// x is reduced by the nearest multiple k of π/2 with π/2 split into three parts
/// (Cody–Waite), then minimax polynomials on [−π/4, π/4] (Cephes' `sinf`/`cosf`
/// coefficients: degree 7 odd / degree 8 even) and a quadrant swap. About 35
/// instructions on an M4F, no branches except the quadrant select, no f64.
/// Non-finite input gives NaN (the controller validates inputs before calling it).
pub fn sin_cos_f32(x: f32) -> (f32, f32) {
    const TWO_OVER_PI: f32 = core::f32::consts::FRAC_2_PI;
    // π/2 = PIO2_HI + PIO2_MID + PIO2_LO; the first two have few mantissa bits so that
    // k·PIO2_HI and k·PIO2_MID are exact for |k| < 2^13.
    const PIO2_HI: f32 = 1.570_312_5;
    const PIO2_MID: f32 = 4.837_513e-4;
    const PIO2_LO: f32 = 7.549_79e-8;
    // k = round(2x/π) by the 1.5·2²³ trick: adding it leaves k in the low mantissa bits
    // (|2x/π| < 2²² over the range), subtracting it again gives k exactly as a float.
    const ROUNDER: f32 = 12_582_912.0;
    let shifted = x * TWO_OVER_PI + ROUNDER;
    let kf = shifted - ROUNDER;
    let quadrant = shifted.to_bits() & 3;
    let y = ((x - kf * PIO2_HI) - kf * PIO2_MID) - kf * PIO2_LO;
    let z = y * y;
    let sin_y = y + y * z * (-1.666_665_5e-1 + z * (8.332_161e-3 + z * -1.951_529_6e-4));
    let cos_y = 1.0 - 0.5 * z + z * z * (4.166_664_6e-2 + z * (-1.388_731_6e-3 + z * 2.443_315_7e-5));
    match quadrant {
        0 => (sin_y, cos_y),
        1 => (cos_y, -sin_y),
        2 => (-sin_y, -cos_y),
        _ => (-cos_y, sin_y),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_finite_flags_nan_and_infinities() {
        assert!(all_finite([1.0f32, -3.0e38, 0.0, -0.0, f32::MIN_POSITIVE]));
        assert!(all_finite::<f64>([]));
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            assert!(!all_finite([1.0, bad, 2.0]));
        }
        assert!(!all_finite([f64::INFINITY, f64::NEG_INFINITY]));
    }

    #[test]
    fn beyond_bit_is_beyond_in_the_top_bit() {
        let values = [
            0.0f32,
            -0.0,
            f32::MIN_POSITIVE,
            1e-45,
            0.2,
            -0.2,
            0.200_000_02,
            -0.199_999_99,
            1.0,
            -7.5,
            3.0e38,
            f32::MAX,
            -f32::MAX,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
        ];
        for limit in [0.0f32, 1e-45, 0.2, 1.0, 1e30, f32::MAX] {
            for v in values {
                assert_eq!(
                    v.beyond_bit(limit) >> 31 == 1,
                    v.beyond(limit),
                    "{v} against {limit}"
                );
                let (w, l) = (f64::from(v), f64::from(limit));
                assert_eq!(w.beyond_bit(l) >> 31 == 1, w.beyond(l), "{w} against {l}");
            }
        }
        assert!(0.3f32.beyond(0.2) && !0.2f32.beyond(0.2) && f32::NAN.beyond(f32::MAX));
    }

    #[test]
    fn sin_cos_f32_accuracy() {
        let mut worst = 0.0f64;
        let n = 400_000;
        for i in 0..=n {
            let x = -SIN_COS_F32_RANGE + 2.0 * SIN_COS_F32_RANGE * (i as f32) / (n as f32);
            let (s, c) = sin_cos_f32(x);
            let xd = x as f64;
            worst = worst
                .max((s as f64 - libm::sin(xd)).abs())
                .max((c as f64 - libm::cos(xd)).abs());
        }
        // And densely where the arm lives.
        for i in 0..=200_000 {
            let x = -7.0 + 14.0 * (i as f32) / 200_000.0;
            let (s, c) = sin_cos_f32(x);
            let xd = x as f64;
            worst = worst
                .max((s as f64 - libm::sin(xd)).abs())
                .max((c as f64 - libm::cos(xd)).abs());
        }
        println!("sin_cos_f32 max abs error: {worst:e}");
        assert!(
            worst <= SIN_COS_F32_MAX_ERROR as f64,
            "max error {worst:e} exceeds the documented {SIN_COS_F32_MAX_ERROR:e}"
        );
    }

    #[test]
    fn sin_cos_f32_non_finite_gives_nan_without_panic() {
        for x in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let (s, c) = sin_cos_f32(x);
            assert!(s.is_nan() && c.is_nan(), "sin_cos({x}) = ({s}, {c})");
        }
    }
}
