//! Forward kinematics (47), Jacobian (48) and its time derivative for the planar 3R arm.

use super::params::ArmGeometry;
use super::trig::JointTrig;
use crate::scalar::Real;
use nalgebra::{Matrix2x3, Vector2, Vector3};

/// Task-space quantities at one joint state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kinematics<T: Real> {
    /// End-effector position x = f(θ) = [X, Z] in m (eq. 47).
    pub position: Vector2<T>,
    /// J = ∂f/∂θ (eq. 48), 2×3.
    pub jacobian: Matrix2x3<T>,
    /// dJ/dt along θ̇.
    pub jacobian_dot: Matrix2x3<T>,
    /// ẋ = J θ̇ (eq. 6), m/s.
    pub velocity: Vector2<T>,
}

impl<T: Real> Kinematics<T> {
    /// x, J and J̇ at (θ, θ̇).
    ///
    /// With uₖ = lₖ(cos θ₁..ₖ, sin θ₁..ₖ) the link vectors and ωₖ = θ̇₁+…+θ̇ₖ, column i of J
    /// is the perpendicular of Σ_{k≥i} uₖ, and column i of J̇ is −Σ_{k≥i} ωₖ uₖ; so
    /// ẋ = J θ̇ = Σᵢ θ̇ᵢ perp(Σ_{k≥i} uₖ) = perp(Σₖ ωₖ uₖ), the perpendicular of −(column 1 of J̇).
    #[inline(always)]
    pub fn new(geometry: &ArmGeometry<T>, trig: &JointTrig<T>, joint_velocity: &Vector3<T>) -> Self {
        let [l1, l2, l3] = geometry.link_lengths;
        let u1 = Vector2::new(l1 * trig.c1, l1 * trig.s1);
        let u2 = Vector2::new(l2 * trig.c12, l2 * trig.s12);
        let u3 = Vector2::new(l3 * trig.c123, l3 * trig.s123);
        let tip3 = u3;
        let tip2 = u2 + tip3;
        let tip1 = u1 + tip2;
        let perp = |v: Vector2<T>| Vector2::new(-v.y, v.x);
        let jacobian = Matrix2x3::from_columns(&[perp(tip1), perp(tip2), perp(tip3)]);
        let w1 = joint_velocity.x;
        let w2 = w1 + joint_velocity.y;
        let w3 = w2 + joint_velocity.z;
        let d3 = u3 * w3;
        let d2 = u2 * w2 + d3;
        let d1 = u1 * w1 + d2;
        let jacobian_dot = Matrix2x3::from_columns(&[-d1, -d2, -d3]);
        Self {
            position: tip1,
            jacobian,
            jacobian_dot,
            velocity: perp(d1),
        }
    }
}
