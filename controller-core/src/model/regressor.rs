//! The regressor Y(θ, θ̇, r_a, ṙ_a) ∈ R³ˣ¹² of eq. (16): Yφ = M ṙ_a + C r_a + G + F_d θ̇.
//!
//! Y is kept in a compact form that stores only its structurally non-zero data (21 of 36
//! entries are determined by 18 numbers), so that Yφ̂ and Yᵀr — the two products the
//! adaptive law needs — cost ~30 multiply-adds each instead of 72.

use super::dynamics::{coriolis_components, CoriolisForm};
use super::params::{ArmGeometry, ParameterVector, PARAMETER_COUNT};
use super::trig::JointTrig;
use crate::scalar::Real;
use nalgebra::{SMatrix, Vector3};

/// Y(θ, θ̇, r_a, ṙ_a) of eq. (16) in compact form; [`Regressor::to_matrix`] gives the 3×12.
///
/// Columns, with v = ṙ_a: β₁ (v₁, 0, 0), β₂ (v₂, v₁+v₂, 0), β₃ (v₃, v₃, v₁+v₂+v₃);
/// p₁ (x₁, y₁, 0) and p₂ (x₂, y₂, y₂) from cₖAₖv + Cₖr_a, p₃ a full column (its Christoffel
/// part has the shape (x, x, y), the paper's C adds p₃s₃ θ̇×r_a); f_dᵢ θ̇ᵢeᵢ;
/// a₁ g(c₁, 0, 0), a₂ g(c₁₂, c₁₂, 0), a₃ g(c₁₂₃, c₁₂₃, c₁₂₃). Structural zeros are never
/// multiplied (the compiler may not fold x·0, which is NaN for x = ∞).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Regressor<T: Real> {
    /// ṙ_a: columns β₁..β₃ are built from it.
    reference_acceleration: Vector3<T>,
    /// (x, y) of columns p₁ and p₂.
    inertia_columns: [[T; 2]; 2],
    /// Column p₃.
    inertia_column3: Vector3<T>,
    /// θ̇: columns f_d1..f_d3 are θ̇ᵢ eᵢ.
    velocity: Vector3<T>,
    /// g c₁, g c₁₂, g c₁₂₃.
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
        let [k1, k2, k3] = coriolis_components(trig, velocity, reference_velocity);
        let v = reference_acceleration;
        let v12 = v.x + v.y;
        let twice = v.x + v12;
        // cₖAₖv with A₁v = (2v₁+v₂, v₁, 0), A₂v = (2v₁+v₂+v₃, v₁, v₁),
        // A₃v = (2(v₁+v₂)+v₃, 2(v₁+v₂)+v₃, v₁+v₂).
        let x3 = (v12 + v12 + v.z) * trig.c3 + k3[0];
        let mut column3 = Vector3::new(x3, x3, v12 * trig.c3 + k3[1]);
        if form == CoriolisForm::Paper {
            column3 += velocity.cross(reference_velocity) * trig.s3;
        }
        let g = geometry.gravity;
        Self {
            reference_acceleration: *v,
            inertia_columns: [
                [twice * trig.c2 + k1[0], v.x * trig.c2 + k1[1]],
                [(twice + v.z) * trig.c23 + k2[0], v.x * trig.c23 + k2[1]],
            ],
            inertia_column3: column3,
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
        let [[x1, y1], [x2, y2]] = self.inertia_columns;
        let k3 = &self.inertia_column3;
        let g3 = a3 * g.z;
        let g2 = a2 * g.y + g3;
        let v12 = v.x + v.y;
        let b3v3 = b3 * v.z;
        let p2y2 = p2 * y2;
        Vector3::new(
            b1 * v.x + b2 * v.y + b3v3 + p1 * x1 + p2 * x2 + p3 * k3.x + f1 * w.x + a1 * g.x + g2,
            b2 * v12 + b3v3 + p1 * y1 + p2y2 + p3 * k3.y + f2 * w.y + g2,
            b3 * (v12 + v.z) + p2y2 + p3 * k3.z + f3 * w.z + g3,
        )
    }

    /// Yᵀ r (the direction of the update law 35).
    #[inline(always)]
    pub fn transpose_times(&self, r: &Vector3<T>) -> ParameterVector<T> {
        let v = &self.reference_acceleration;
        let w = &self.velocity;
        let g = &self.gravity;
        let [[x1, y1], [x2, y2]] = self.inertia_columns;
        let k3 = &self.inertia_column3;
        let r12 = r.x + r.y;
        let r23 = r.y + r.z;
        let r123 = r12 + r.z;
        let v12 = v.x + v.y;
        ParameterVector::from([
            v.x * r.x,
            v.y * r.x + v12 * r.y,
            v.z * r12 + (v12 + v.z) * r.z,
            x1 * r.x + y1 * r.y,
            x2 * r.x + y2 * r23,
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
