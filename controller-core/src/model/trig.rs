//! Sines and cosines of the joint angles and of their sums, computed once per step.

use crate::scalar::Real;
use nalgebra::Vector3;

/// `sᵢ = sin θᵢ`, `cᵢ = cos θᵢ` and the angle sums of eqs. (45)–(48), from three
/// `sin_cos` calls and the angle-addition identities.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct JointTrig<T> {
    /// sin θ₁
    pub s1: T,
    /// cos θ₁
    pub c1: T,
    /// sin θ₂
    pub s2: T,
    /// cos θ₂
    pub c2: T,
    /// sin θ₃
    pub s3: T,
    /// cos θ₃
    pub c3: T,
    /// sin(θ₁+θ₂)
    pub s12: T,
    /// cos(θ₁+θ₂)
    pub c12: T,
    /// sin(θ₂+θ₃)
    pub s23: T,
    /// cos(θ₂+θ₃)
    pub c23: T,
    /// sin(θ₁+θ₂+θ₃)
    pub s123: T,
    /// cos(θ₁+θ₂+θ₃)
    pub c123: T,
}

impl<T: Real> JointTrig<T> {
    /// Evaluates all twelve values at the joint angles `theta`.
    #[inline(always)]
    pub fn new(theta: &Vector3<T>) -> Self {
        Self::from_sin_cos(
            theta.x.sin_cos_fast(),
            theta.y.sin_cos_fast(),
            theta.z.sin_cos_fast(),
        )
    }

    /// The angle sums from given `(sin θᵢ, cos θᵢ)` pairs, by the addition identities (for
    /// callers with their own sine/cosine, e.g. a hardware CORDIC or a library to compare).
    #[inline(always)]
    pub fn from_sin_cos((s1, c1): (T, T), (s2, c2): (T, T), (s3, c3): (T, T)) -> Self {
        let s12 = s1 * c2 + c1 * s2;
        let c12 = c1 * c2 - s1 * s2;
        let s23 = s2 * c3 + c2 * s3;
        let c23 = c2 * c3 - s2 * s3;
        let s123 = s12 * c3 + c12 * s3;
        let c123 = c12 * c3 - s12 * s3;
        Self {
            s1,
            c1,
            s2,
            c2,
            s3,
            c3,
            s12,
            c12,
            s23,
            c23,
            s123,
            c123,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identities_match_direct_evaluation() {
        let theta = Vector3::new(0.3_f64, -1.2, 2.9);
        let t = JointTrig::new(&theta);
        let (a, b, c) = (theta.x, theta.y, theta.z);
        for (got, want) in [
            (t.s12, (a + b).sin()),
            (t.c12, (a + b).cos()),
            (t.s23, (b + c).sin()),
            (t.c23, (b + c).cos()),
            (t.s123, (a + b + c).sin()),
            (t.c123, (a + b + c).cos()),
        ] {
            assert!((got - want).abs() < 1e-15, "{got} vs {want}");
        }
    }
}
