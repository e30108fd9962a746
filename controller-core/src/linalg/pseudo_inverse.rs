//! The explicit 3×2 pseudo-inverse J⁺ = Jᵀ(JJᵀ)⁻¹ (eq. 7), its time derivative and the
//! null-space projector P = I − J⁺J, with a smooth switch to damped least squares.
//!
//! Away from singularities B = JJᵀ and J⁺ is exact (JJ⁺ = I, eq. 8). When w = det(JJᵀ)
//! falls below the threshold ε, B = JJᵀ + λ²I with λ² = λ²_max (1 − w/ε)², which is C¹ in
//! the joint angles, so J⁺ and its derivative stay continuous and bounded. det B ≥
//! max(w, λ⁴) > 0, so the 2×2 inverse never divides by a number near zero.

use crate::model::kinematics::Kinematics;
use crate::model::params::ArmGeometry;
use crate::scalar::Real;
use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector2, Vector3};

/// How the pseudo-inverse behaves near a kinematic singularity (Remark 1), relative to the
/// arm's size so that one setting suits any arm: det(JJᵀ) scales with L⁴ and the damping λ²
/// with L², where L = l₁ + l₂ + l₃ is the reach.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct SingularityConfig<T> {
    /// ε/L⁴: damping starts when det(JJᵀ) < ε.
    pub det_threshold: T,
    /// λ²_max/L²: the damping at det(JJᵀ) = 0.
    pub max_damping: T,
}

impl<T: Real> Default for SingularityConfig<T> {
    /// ε = 10⁻³ L⁴, λ²_max = 10⁻² L². For the paper's arm (L = 1.06 m): ε = 1.26·10⁻³ m⁴,
    /// i.e. the smallest singular value of J is ≈ 2.8 cm at full reach when damping starts
    /// (‖J⁺‖ ≤ 36 rad/m before it), and ‖J⁺‖ ≤ 1/(2λ) = 4.7 rad/m at the singularity itself.
    fn default() -> Self {
        Self {
            det_threshold: T::lit(1e-3),
            max_damping: T::lit(1e-2),
        }
    }
}

impl<T: Real> SingularityConfig<T> {
    /// The absolute thresholds for an arm of this geometry.
    pub fn for_arm(&self, geometry: &ArmGeometry<T>) -> SingularityThresholds<T> {
        let [l1, l2, l3] = geometry.link_lengths;
        let reach = l1 + l2 + l3;
        let reach_sq = reach * reach;
        SingularityThresholds {
            det_threshold: self.det_threshold * reach_sq * reach_sq,
            max_damping: self.max_damping * reach_sq,
        }
    }
}

/// [`SingularityConfig`] in absolute units for one arm.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SingularityThresholds<T> {
    /// ε: damping starts when det(JJᵀ) < ε, m⁴.
    pub det_threshold: T,
    /// λ²_max: the damping at det(JJᵀ) = 0, m².
    pub max_damping: T,
}

/// J⁺ at one state, with what is needed to apply d(J⁺)/dt and P to vectors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PseudoInverse<T: Real> {
    /// J⁺ (3×2).
    pub matrix: Matrix3x2<T>,
    /// B⁻¹ = (JJᵀ + λ²I)⁻¹.
    b_inverse: Matrix2<T>,
    /// dB/dt = J̇Jᵀ + JJ̇ᵀ + (dλ²/dt) I.
    b_dot: Matrix2<T>,
    /// det(JJᵀ) (manipulability squared), m⁴.
    pub manipulability_sq: T,
    /// λ² in use (0 when exact).
    pub damping: T,
}

impl<T: Real> PseudoInverse<T> {
    /// J⁺ from J and J̇ (eq. 7, damped near singularities).
    #[inline(always)]
    pub fn new(kin: &Kinematics<T>, config: &SingularityThresholds<T>) -> Self {
        let j = &kin.jacobian;
        let jd = &kin.jacobian_dot;
        let r0 = j.row(0);
        let r1 = j.row(1);
        let d0 = jd.row(0);
        let d1 = jd.row(1);
        let a = r0.dot(&r0);
        let b = r0.dot(&r1);
        let d = r1.dot(&r1);
        let a_dot = (d0.dot(&r0)) * T::lit(2.0);
        let b_dot = d0.dot(&r1) + r0.dot(&d1);
        let d_dot = (d1.dot(&r1)) * T::lit(2.0);
        let det = a * d - b * b;
        let (damping, damping_rate) = if det < config.det_threshold {
            let det_dot = a_dot * d + a * d_dot - T::lit(2.0) * b * b_dot;
            // det ≥ 0 mathematically; clamp the rounding so the fade stays in [0, 1].
            let det_clamped = if det > T::zero() { det } else { T::zero() };
            let fade = T::one() - det_clamped / config.det_threshold;
            (
                config.max_damping * fade * fade,
                -T::lit(2.0) * config.max_damping * fade * det_dot / config.det_threshold,
            )
        } else {
            (T::zero(), T::zero())
        };
        let ba = a + damping;
        let bd = d + damping;
        let det_b = ba * bd - b * b;
        let inv_det = T::one() / det_b;
        let b_inverse = Matrix2::new(bd * inv_det, -b * inv_det, -b * inv_det, ba * inv_det);
        let b_dot_m = Matrix2::new(a_dot + damping_rate, b_dot, b_dot, d_dot + damping_rate);
        Self {
            matrix: j.transpose() * b_inverse,
            b_inverse,
            b_dot: b_dot_m,
            manipulability_sq: det,
            damping,
        }
    }

    /// `true` when damped least squares is in use (JJ⁺ ≠ I).
    #[inline(always)]
    pub fn is_damped(&self) -> bool {
        self.damping > T::zero()
    }

    /// J⁺ z.
    #[inline(always)]
    pub fn times(&self, z: &Vector2<T>) -> Vector3<T> {
        self.matrix * z
    }

    /// d(J⁺)/dt z = J̇ᵀB⁻¹z − J⁺ Ḃ B⁻¹ z (equals P J̇ᵀ(JJᵀ)⁻¹z − J⁺J̇J⁺z when undamped).
    #[inline(always)]
    pub fn derivative_times(&self, kin: &Kinematics<T>, z: &Vector2<T>) -> Vector3<T> {
        let y = self.b_inverse * z;
        kin.jacobian_dot.tr_mul(&y) - self.matrix * (self.b_dot * y)
    }

    /// d(J⁺z)/dt = d(J⁺)/dt z + J⁺ż = J̇ᵀB⁻¹z + J⁺(ż − Ḃ B⁻¹z): one product with J⁺
    /// instead of two.
    #[inline(always)]
    pub fn rate_times(&self, kin: &Kinematics<T>, z: &Vector2<T>, z_dot: &Vector2<T>) -> Vector3<T> {
        let y = self.b_inverse * z;
        kin.jacobian_dot.tr_mul(&y) + self.matrix * (z_dot - self.b_dot * y)
    }

    /// P v = v − J⁺(J v), without forming P.
    #[inline(always)]
    pub fn project(&self, kin: &Kinematics<T>, v: &Vector3<T>) -> Vector3<T> {
        v - self.matrix * (kin.jacobian * v)
    }

    /// Ṗ v = −(d(J⁺)/dt (J v) + J⁺ (J̇ v)).
    #[inline(always)]
    pub fn projector_derivative_times(&self, kin: &Kinematics<T>, v: &Vector3<T>) -> Vector3<T> {
        -(self.derivative_times(kin, &(kin.jacobian * v)) + self.matrix * (kin.jacobian_dot * v))
    }

    /// P = I₃ − J⁺J as a matrix (for analysis and tests).
    pub fn projector(&self, kin: &Kinematics<T>) -> Matrix3<T> {
        Matrix3::identity() - self.matrix * kin.jacobian
    }

    /// d(J⁺)/dt as a matrix (for analysis and tests).
    pub fn derivative(&self, kin: &Kinematics<T>) -> Matrix3x2<T> {
        Matrix3x2::from_columns(&[
            self.derivative_times(kin, &Vector2::x()),
            self.derivative_times(kin, &Vector2::y()),
        ])
    }
}
