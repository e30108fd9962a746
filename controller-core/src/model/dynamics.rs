//! Rigid-body dynamics of the 3R arm (eq. 1 / Section V, with the corrected M of the notes).
//!
//! M(θ) = B + p₁c₂A₁ + p₂c₂₃A₂ + p₃c₃A₃ with constant shape matrices Aₖ; each term depends
//! on one angle combination qₖ (θ₂, θ₂+θ₃, θ₃) whose gradient is the constant vector dₖ.
//! The Christoffel-symbol C of such a term applied to w is
//! −½ sₖ [(dₖ·θ̇) Aₖw + (dₖ·w) Aₖθ̇ − (θ̇ᵀAₖw) dₖ], which is what `coriolis_terms` returns (for each k).

use super::params::{ArmGeometry, DynamicParameters};
use super::trig::JointTrig;
use crate::scalar::Real;
use nalgebra::{Matrix3, Vector3};

/// Which factorisation C(θ, θ̇) of the centripetal–Coriolis forces to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum CoriolisForm {
    /// Christoffel symbols of the corrected M (default; see the notes).
    #[default]
    Christoffel,
    /// The matrix printed in Section V: Christoffel + p₃s₃\[θ̇\]×, the same C θ̇.
    Paper,
}

/// Aₖ w for the shape matrix of the p₁ term: A₁ = [[2,1,0],[1,0,0],[0,0,0]].
#[inline(always)]
pub(crate) fn shape1<T: Real>(w: &Vector3<T>) -> Vector3<T> {
    Vector3::new(w.x + w.x + w.y, w.x, T::zero())
}

/// A₂ w, A₂ = [[2,1,1],[1,0,0],[1,0,0]] (p₂ term).
#[inline(always)]
pub(crate) fn shape2<T: Real>(w: &Vector3<T>) -> Vector3<T> {
    Vector3::new(w.x + w.x + w.y + w.z, w.x, w.x)
}

/// A₃ w, A₃ = [[2,2,1],[2,2,1],[1,1,0]] (p₃ term).
#[inline(always)]
pub(crate) fn shape3<T: Real>(w: &Vector3<T>) -> Vector3<T> {
    let a = w.x + w.y;
    Vector3::new(a + a + w.z, a + a + w.z, a)
}

/// Per-term Coriolis vectors Cₖ(θ, θ̇) w for k = 1, 2, 3 (without the factor pₖ), such that
/// C(θ, θ̇) w = Σ pₖ Cₖ w.
///
/// Expanding −½ sₖ [(dₖ·θ̇) Aₖw + (dₖ·w) Aₖθ̇ − (θ̇ᵀAₖw) dₖ] for the three shape matrices
/// (most terms cancel) gives, with ω = θ̇:
/// C₁w = s₂ (−(ω₂w₁ + (ω₁+ω₂)w₂), ω₁w₁, 0),
/// C₂w = s₂₃ (−((ω₂+ω₃)w₁ + (ω₁+ω₂+ω₃)(w₂+w₃)), ω₁w₁, ω₁w₁),
/// C₃w = s₃ (−(ω₃(w₁+w₂) + (ω₁+ω₂+ω₃)w₃), same, (ω₁+ω₂)(w₁+w₂)) —
/// about 20 flops for all three instead of the 60 of the matrix form (structural zeros
/// cannot be folded away by the compiler, so they are not written).
#[inline(always)]
pub(crate) fn coriolis_terms<T: Real>(
    trig: &JointTrig<T>,
    velocity: &Vector3<T>,
    w: &Vector3<T>,
    form: CoriolisForm,
) -> [Vector3<T>; 3] {
    let [c1, c2, c3] = coriolis_components(trig, velocity, w);
    let t1 = Vector3::new(c1[0], c1[1], T::zero());
    let t2 = Vector3::new(c2[0], c2[1], c2[1]);
    let mut t3 = Vector3::new(c3[0], c3[0], c3[1]);
    if form == CoriolisForm::Paper {
        t3 += velocity.cross(w) * trig.s3;
    }
    [t1, t2, t3]
}

/// The two distinct components of each Cₖw of [`coriolis_terms`] (Christoffel form):
/// C₁w = (a, b, 0), C₂w = (a, b, b), C₃w = (a, a, b).
#[inline(always)]
pub(crate) fn coriolis_components<T: Real>(
    trig: &JointTrig<T>,
    velocity: &Vector3<T>,
    w: &Vector3<T>,
) -> [[T; 2]; 3] {
    let (o1, o2, o3) = (velocity.x, velocity.y, velocity.z);
    let o12 = o1 + o2;
    let o23 = o2 + o3;
    let o123 = o12 + o3;
    let w12 = w.x + w.y;
    let w23 = w.y + w.z;
    let o1w1 = o1 * w.x;
    [
        [-(o2 * w.x + o12 * w.y) * trig.s2, o1w1 * trig.s2],
        [-(o23 * w.x + o123 * w23) * trig.s23, o1w1 * trig.s23],
        [-(o3 * w12 + o123 * w.z) * trig.s3, o12 * w12 * trig.s3],
    ]
}

/// M(θ), the corrected inertia matrix (β₃ in M₁₃ and M₂₃; see the notes).
#[inline(always)]
pub fn inertia<T: Real>(params: &DynamicParameters<T>, trig: &JointTrig<T>) -> Matrix3<T> {
    let [b1, b2, b3] = params.beta;
    let [p1, p2, p3] = params.p;
    let two = T::lit(2.0);
    let k1 = p1 * trig.c2;
    let k2 = p2 * trig.c23;
    let k3 = p3 * trig.c3;
    let m11 = b1 + two * (k1 + k2 + k3);
    let m12 = b2 + k1 + k2 + two * k3;
    let m13 = b3 + k2 + k3;
    let m22 = b2 + two * k3;
    let m23 = b3 + k3;
    Matrix3::new(m11, m12, m13, m12, m22, m23, m13, m23, b3)
}

/// M(θ) w without forming M.
#[inline(always)]
pub fn inertia_times<T: Real>(
    params: &DynamicParameters<T>,
    trig: &JointTrig<T>,
    w: &Vector3<T>,
) -> Vector3<T> {
    let [b1, b2, b3] = params.beta;
    let [p1, p2, p3] = params.p;
    Vector3::new(
        b1 * w.x + b2 * w.y + b3 * w.z,
        b2 * (w.x + w.y) + b3 * w.z,
        b3 * (w.x + w.y + w.z),
    ) + shape1(w) * (p1 * trig.c2)
        + shape2(w) * (p2 * trig.c23)
        + shape3(w) * (p3 * trig.c3)
}

/// C(θ, θ̇) w. Note the regressor (16) needs C r_a, not C θ̇.
#[inline(always)]
pub fn coriolis_times<T: Real>(
    params: &DynamicParameters<T>,
    trig: &JointTrig<T>,
    velocity: &Vector3<T>,
    w: &Vector3<T>,
    form: CoriolisForm,
) -> Vector3<T> {
    let [t1, t2, t3] = coriolis_terms(trig, velocity, w, form);
    let [p1, p2, p3] = params.p;
    t1 * p1 + t2 * p2 + t3 * p3
}

/// Ṁ(θ, θ̇) w = Σ −pₖ sₖ (dₖ·θ̇) Aₖ w, the time derivative of M along θ̇ applied to w.
#[inline(always)]
pub fn inertia_rate_times<T: Real>(
    params: &DynamicParameters<T>,
    trig: &JointTrig<T>,
    velocity: &Vector3<T>,
    w: &Vector3<T>,
) -> Vector3<T> {
    let [p1, p2, p3] = params.p;
    let (o2, o3) = (velocity.y, velocity.z);
    shape1(w) * (-p1 * trig.s2 * o2)
        + shape2(w) * (-p2 * trig.s23 * (o2 + o3))
        + shape3(w) * (-p3 * trig.s3 * o3)
}

/// C(θ, θ̇)ᵀ w, from the Christoffel symbols themselves (not from Ṁ − C): per term,
/// Cₖᵀw = −½ sₖ [(dₖ·θ̇) Aₖw + (θ̇ᵀAₖw) dₖ − (dₖ·w) Aₖθ̇] (the transpose of the term in the
/// module comment). The paper's form adds (p₃s₃\[θ̇\]×)ᵀ w = −p₃s₃ θ̇ × w.
pub fn coriolis_transpose_times<T: Real>(
    params: &DynamicParameters<T>,
    trig: &JointTrig<T>,
    velocity: &Vector3<T>,
    w: &Vector3<T>,
    form: CoriolisForm,
) -> Vector3<T> {
    let [p1, p2, p3] = params.p;
    // One term: (Aₖw, Aₖθ̇, dₖ, pₖsₖ) with q₁ = θ₂, q₂ = θ₂+θ₃, q₃ = θ₃.
    let term = |a_w: Vector3<T>, a_v: Vector3<T>, d: Vector3<T>, weight: T| {
        (a_w * d.dot(velocity) + d * velocity.dot(&a_w) - a_v * d.dot(w)) * (T::lit(-0.5) * weight)
    };
    let d2 = Vector3::new(T::zero(), T::one(), T::one());
    let mut out = term(shape1(w), shape1(velocity), Vector3::y(), p1 * trig.s2)
        + term(shape2(w), shape2(velocity), d2, p2 * trig.s23)
        + term(shape3(w), shape3(velocity), Vector3::z(), p3 * trig.s3);
    if form == CoriolisForm::Paper {
        out -= velocity.cross(w) * (p3 * trig.s3);
    }
    out
}

/// C(θ, θ̇)ᵀ θ̇ = ½ ∂(θ̇ᵀMθ̇)/∂θ, the gradient of the kinetic energy: what the momentum
/// observer needs. The same for both forms (the paper's extra skew term annihilates θ̇);
/// with θ̇ᵀA₁θ̇ = 2ω₁ω₁₂, θ̇ᵀA₂θ̇ = 2ω₁ω₁₂₃, θ̇ᵀA₃θ̇ = 2ω₁₂ω₁₂₃ it is
/// −(0, p₁s₂ω₁ω₁₂ + p₂s₂₃ω₁ω₁₂₃, p₂s₂₃ω₁ω₁₂₃ + p₃s₃ω₁₂ω₁₂₃): 13 flops.
#[inline(always)]
pub fn coriolis_transpose_times_velocity<T: Real>(
    params: &DynamicParameters<T>,
    trig: &JointTrig<T>,
    velocity: &Vector3<T>,
) -> Vector3<T> {
    let [p1, p2, p3] = params.p;
    let o1 = velocity.x;
    let o12 = o1 + velocity.y;
    let o123 = o12 + velocity.z;
    let t2 = p2 * trig.s23 * (o1 * o123);
    Vector3::new(
        T::zero(),
        -(p1 * trig.s2 * (o1 * o12) + t2),
        -(t2 + p3 * trig.s3 * (o12 * o123)),
    )
}

/// The matrix C(θ, θ̇), column by column (for analysis and tests; the step never forms it).
pub fn coriolis<T: Real>(
    params: &DynamicParameters<T>,
    trig: &JointTrig<T>,
    velocity: &Vector3<T>,
    form: CoriolisForm,
) -> Matrix3<T> {
    let col = |w: Vector3<T>| coriolis_times(params, trig, velocity, &w, form);
    Matrix3::from_columns(&[col(Vector3::x()), col(Vector3::y()), col(Vector3::z())])
}

/// G(θ) = g·[a₁c₁ + a₂c₁₂ + a₃c₁₂₃, a₂c₁₂ + a₃c₁₂₃, a₃c₁₂₃] (gravity along −Z).
#[inline(always)]
pub fn gravity<T: Real>(
    geometry: &ArmGeometry<T>,
    params: &DynamicParameters<T>,
    trig: &JointTrig<T>,
) -> Vector3<T> {
    let [a1, a2, a3] = params.gravity_moment;
    let g3 = a3 * trig.c123;
    let g2 = a2 * trig.c12 + g3;
    let g1 = a1 * trig.c1 + g2;
    Vector3::new(g1, g2, g3) * geometry.gravity
}

/// F_d θ̇ with F_d = diag(f_d1, f_d2, f_d3).
#[inline(always)]
pub fn friction<T: Real>(params: &DynamicParameters<T>, velocity: &Vector3<T>) -> Vector3<T> {
    let [f1, f2, f3] = params.friction;
    Vector3::new(f1 * velocity.x, f2 * velocity.y, f3 * velocity.z)
}

/// Kinetic energy ½ θ̇ᵀ M θ̇ in J.
pub fn kinetic_energy<T: Real>(
    params: &DynamicParameters<T>,
    trig: &JointTrig<T>,
    velocity: &Vector3<T>,
) -> T {
    T::lit(0.5) * velocity.dot(&inertia_times(params, trig, velocity))
}

/// Potential energy U(θ) = g(a₁s₁ + a₂s₁₂ + a₃s₁₂₃) in J, so that G = ∂U/∂θ.
pub fn potential_energy<T: Real>(
    geometry: &ArmGeometry<T>,
    params: &DynamicParameters<T>,
    trig: &JointTrig<T>,
) -> T {
    let [a1, a2, a3] = params.gravity_moment;
    geometry.gravity * (a1 * trig.s1 + a2 * trig.s12 + a3 * trig.s123)
}

/// Joint accelerations of eq. (1): θ̈ = M⁻¹(τ − Cθ̇ − G − F_dθ̇), by a 3×3 Cholesky solve.
/// Returns `None` if M is not positive definite (only possible for non-physical parameters).
pub fn forward_dynamics<T: Real>(
    geometry: &ArmGeometry<T>,
    params: &DynamicParameters<T>,
    trig: &JointTrig<T>,
    velocity: &Vector3<T>,
    torque: &Vector3<T>,
) -> Option<Vector3<T>> {
    let rhs = torque
        - coriolis_times(params, trig, velocity, velocity, CoriolisForm::Christoffel)
        - gravity(geometry, params, trig)
        - friction(params, velocity);
    inertia(params, trig).cholesky().map(|c| c.solve(&rhs))
}
