//! The dynamics (1) in momentum form: p = M(θ)θ̇ = Y_p φ and τ − ṗ = Y_q φ, both needing
//! only θ and θ̇ (no θ̈), both linear in φ = [β₁ β₂ β₃ p₁ p₂ p₃ f_d1 f_d2 f_d3 a₁ a₂ a₃].
//!
//! M = B + Σₖ pₖ cos(qₖ) Aₖ with q = (θ₂, θ₂+θ₃, θ₃) (see `model::dynamics`), so
//! Cᵀθ̇ = ½∂(θ̇ᵀMθ̇)/∂θ = −½ Σₖ pₖ sin(qₖ) (θ̇ᵀAₖθ̇) ∂qₖ/∂θ, with θ̇ᵀA₁θ̇ = 2ω₁(ω₁+ω₂),
//! θ̇ᵀA₂θ̇ = 2ω₁(ω₁+ω₂+ω₃), θ̇ᵀA₃θ̇ = 2(ω₁+ω₂)(ω₁+ω₂+ω₃).

use crate::model::dynamics::{shape1, shape2, shape3};
use crate::model::params::{ArmGeometry, PARAMETER_COUNT};
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use nalgebra::{SMatrix, Vector3};

/// A 3×12 regressor matrix, columns in the order of φ.
pub type RegressorMatrix<T> = SMatrix<T, 3, PARAMETER_COUNT>;

/// Y_p and Y_q at one state (θ, θ̇).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MomentumRegressor<T: Real> {
    /// Y_p: Y_p φ = M(θ)θ̇, the generalised momentum. Columns β and p only.
    pub momentum: RegressorMatrix<T>,
    /// Y_q: Y_q φ = −C(θ, θ̇)ᵀθ̇ + G(θ) + F_dθ̇. Columns p, f_d and a.
    pub remainder: RegressorMatrix<T>,
}

impl<T: Real> MomentumRegressor<T> {
    /// Y_p and Y_q at (θ, θ̇); `trig` holds the sines and cosines of θ.
    pub fn new(geometry: &ArmGeometry<T>, trig: &JointTrig<T>, velocity: &Vector3<T>) -> Self {
        let w = velocity;
        let zero = Vector3::zeros();
        let w12 = w.x + w.y;
        let w123 = w12 + w.z;
        let momentum = RegressorMatrix::from_columns(&[
            Vector3::new(w.x, T::zero(), T::zero()),
            Vector3::new(w.y, w12, T::zero()),
            Vector3::new(w.z, w.z, w123),
            shape1(w) * trig.c2,
            shape2(w) * trig.c23,
            shape3(w) * trig.c3,
            zero,
            zero,
            zero,
            zero,
            zero,
            zero,
        ]);
        // −Cᵀθ̇ = ½ Σ pₖ sₖ (θ̇ᵀAₖθ̇) ∂qₖ/∂θ, ∂q/∂θ = (e₂, e₂ + e₃, e₃).
        let k1 = trig.s2 * w.x * w12;
        let k2 = trig.s23 * w.x * w123;
        let k3 = trig.s3 * w12 * w123;
        let g = geometry.gravity;
        let (g1, g12, g123) = (g * trig.c1, g * trig.c12, g * trig.c123);
        let remainder = RegressorMatrix::from_columns(&[
            zero,
            zero,
            zero,
            Vector3::new(T::zero(), k1, T::zero()),
            Vector3::new(T::zero(), k2, k2),
            Vector3::new(T::zero(), T::zero(), k3),
            Vector3::new(w.x, T::zero(), T::zero()),
            Vector3::new(T::zero(), w.y, T::zero()),
            Vector3::new(T::zero(), T::zero(), w.z),
            Vector3::new(g1, T::zero(), T::zero()),
            Vector3::new(g12, g12, T::zero()),
            Vector3::new(g123, g123, g123),
        ]);
        Self { momentum, remainder }
    }
}
