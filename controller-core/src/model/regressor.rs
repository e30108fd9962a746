//! The regressor Y(θ, θ̇, r_a, ṙ_a) ∈ R³ˣ¹² of eq. (16): Yφ = M ṙ_a + C r_a + G + F_d θ̇.
//!
//! Y is kept in a compact form that stores only its structurally non-zero data (21 of 36
//! entries are determined by 18 numbers), so that Yφ̂ and Yᵀr — the two products the
//! adaptive law needs — cost ~30 multiply-adds each instead of 72.

use super::dynamics::{coriolis_terms, shape1, shape2, shape3, CoriolisForm};
use super::params::{ArmGeometry, ParameterVector, PARAMETER_COUNT};
use super::trig::JointTrig;
use crate::scalar::Real;
use nalgebra::{SMatrix, Vector3};

/// Y(θ, θ̇, r_a, ṙ_a) of eq. (16) in compact form; [`Regressor::to_matrix`] gives the 3×12.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Regressor<T: Real> {
    /// ṙ_a: columns β₁..β₃ are built from it.
    reference_acceleration: Vector3<T>,
    /// Columns p₁, p₂, p₃: cₖ Aₖ ṙ_a + Cₖ(θ, θ̇) r_a.
    inertia_columns: [Vector3<T>; 3],
    /// θ̇: columns f_d1..f_d3 are θ̇ᵢ eᵢ.
    velocity: Vector3<T>,
    /// g c₁, g c₁₂, g c₁₂₃: columns a₁..a₃ are these times (1,0,0), (1,1,0), (1,1,1).
    gravity: Vector3<T>,
}

impl<T: Real> Regressor<T> {
    /// Y at (θ, θ̇) with reference velocity `r_a` and its exact derivative `r_a_dot`.
    #[inline(always)]
    pub fn new(
        geometry: &ArmGeometry<T>,
        trig: &JointTrig<T>,
        velocity: &Vector3<T>,
        reference_velocity: &Vector3<T>,
        reference_acceleration: &Vector3<T>,
        form: CoriolisForm,
    ) -> Self {
        let [k1, k2, k3] = coriolis_terms(trig, velocity, reference_velocity, form);
        let v = reference_acceleration;
        let g = geometry.gravity;
        Self {
            reference_acceleration: *v,
            inertia_columns: [
                shape1(v) * trig.c2 + k1,
                shape2(v) * trig.c23 + k2,
                shape3(v) * trig.c3 + k3,
            ],
            velocity: *velocity,
            gravity: Vector3::new(g * trig.c1, g * trig.c12, g * trig.c123),
        }
    }

    /// Y φ (the model torque of eq. 16 for parameters φ).
    #[inline(always)]
    pub fn times(&self, phi: &ParameterVector<T>) -> Vector3<T> {
        let [b1, b2, b3, p1, p2, p3, f1, f2, f3, a1, a2, a3]: [T; PARAMETER_COUNT] = (*phi).into();
        let v = &self.reference_acceleration;
        let w = &self.velocity;
        let g = &self.gravity;
        let [k1, k2, k3] = &self.inertia_columns;
        let g3 = a3 * g.z;
        let g2 = a2 * g.y + g3;
        Vector3::new(
            b1 * v.x + b2 * v.y + b3 * v.z + f1 * w.x + a1 * g.x + g2,
            b2 * (v.x + v.y) + b3 * v.z + f2 * w.y + g2,
            b3 * (v.x + v.y + v.z) + f3 * w.z + g3,
        ) + k1 * p1
            + k2 * p2
            + k3 * p3
    }

    /// Yᵀ r (the direction of the update law 35).
    #[inline(always)]
    pub fn transpose_times(&self, r: &Vector3<T>) -> ParameterVector<T> {
        let v = &self.reference_acceleration;
        let w = &self.velocity;
        let g = &self.gravity;
        let [k1, k2, k3] = &self.inertia_columns;
        let r12 = r.x + r.y;
        let r123 = r12 + r.z;
        ParameterVector::from([
            v.x * r.x,
            v.y * r.x + (v.x + v.y) * r.y,
            v.z * r12 + (v.x + v.y + v.z) * r.z,
            k1.dot(r),
            k2.dot(r),
            k3.dot(r),
            w.x * r.x,
            w.y * r.y,
            w.z * r.z,
            g.x * r.x,
            g.y * r12,
            g.z * r123,
        ])
    }

    /// The full 3×12 matrix (for analysis and tests).
    pub fn to_matrix(&self) -> SMatrix<T, 3, PARAMETER_COUNT> {
        let mut y = SMatrix::<T, 3, PARAMETER_COUNT>::zeros();
        for (j, column) in y.column_iter_mut().enumerate() {
            let mut unit = ParameterVector::<T>::zeros();
            if let Some(u) = unit.get_mut(j) {
                *u = T::one();
            }
            let mut column = column;
            column.copy_from(&self.times(&unit));
        }
        y
    }
}
