//! Cᵀ for the momentum observer: Ṁ = C + Cᵀ with Ṁ by central differences (what makes the
//! observer's ṙ_o = K_O(τ_ext − r_o) true), and Cᵀθ̇ = ½∂(θ̇ᵀMθ̇)/∂θ, at random states.

mod common;

use common::*;
use controller_core::model::dynamics::{
    coriolis, coriolis_transpose_times, coriolis_transpose_times_velocity, inertia, inertia_rate_times,
    kinetic_energy, CoriolisForm,
};
use controller_core::model::trig::JointTrig;
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;

fn vec3(r: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-r..r, -r..r, -r..r).prop_map(|(a, b, c)| Vector3::new(a, b, c))
}

fn forms() -> impl Strategy<Value = CoriolisForm> {
    prop_oneof![Just(CoriolisForm::Christoffel), Just(CoriolisForm::Paper)]
}

/// Ṁ along θ̇ by a central difference of M(θ ± θ̇h) (error O(h²) ≈ 10⁻¹⁰ here).
fn m_dot_numeric(q: &Vector3<f64>, qd: &Vector3<f64>) -> Matrix3<f64> {
    let h = 1e-5;
    let m = |q: Vector3<f64>| inertia(&params(), &JointTrig::new(&q));
    (m(q + qd * h) - m(q - qd * h)) / (2.0 * h)
}

/// Cᵀ as a matrix, column j = Cᵀ eⱼ from `coriolis_transpose_times` (never from C).
fn c_transpose(q: &Vector3<f64>, qd: &Vector3<f64>, form: CoriolisForm) -> Matrix3<f64> {
    let trig = JointTrig::new(q);
    let col = |w: Vector3<f64>| coriolis_transpose_times(&params(), &trig, qd, &w, form);
    Matrix3::from_columns(&[col(Vector3::x()), col(Vector3::y()), col(Vector3::z())])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    #[test]
    fn m_dot_equals_c_plus_c_transpose(q in vec3(3.2), qd in vec3(3.0), form in forms()) {
        let c = coriolis(&params(), &JointTrig::new(&q), &qd, form);
        let sum = c + c_transpose(&q, &qd, form);
        let m_dot = m_dot_numeric(&q, &qd);
        prop_assert!((sum - m_dot).abs().max() < 1e-8, "C + Cᵀ = {sum}, Ṁ = {m_dot}");
    }

    #[test]
    fn transpose_times_is_the_transpose_of_c(q in vec3(3.2), qd in vec3(3.0), w in vec3(3.0), form in forms()) {
        let trig = JointTrig::new(&q);
        let want = coriolis(&params(), &trig, &qd, form).transpose() * w;
        let got = coriolis_transpose_times(&params(), &trig, &qd, &w, form);
        prop_assert!((got - want).norm() < 1e-12 * (1.0 + want.norm()), "{got} vs {want}");
    }

    #[test]
    fn inertia_rate_times_is_m_dot(q in vec3(3.2), qd in vec3(3.0), w in vec3(3.0)) {
        let got = inertia_rate_times(&params(), &JointTrig::new(&q), &qd, &w);
        let want = m_dot_numeric(&q, &qd) * w;
        prop_assert!((got - want).norm() < 1e-8, "{got} vs {want}");
    }

    #[test]
    fn c_transpose_times_velocity_is_the_kinetic_energy_gradient(q in vec3(3.2), qd in vec3(3.0), form in forms()) {
        let trig = JointTrig::new(&q);
        let fast = coriolis_transpose_times_velocity(&params(), &trig, &qd);
        let general = coriolis_transpose_times(&params(), &trig, &qd, &qd, form);
        prop_assert!((fast - general).norm() < 1e-12 * (1.0 + general.norm()), "{fast} vs {general}");
        // ∂T/∂θⱼ by central differences of T = ½θ̇ᵀM(θ)θ̇ at fixed θ̇.
        let h = 1e-6;
        let energy = |q: Vector3<f64>| kinetic_energy(&params(), &JointTrig::new(&q), &qd);
        let gradient = Vector3::from_fn(|j, _| {
            let e = Vector3::ith(j, h);
            (energy(q + e) - energy(q - e)) / (2.0 * h)
        });
        prop_assert!((fast - gradient).norm() < 1e-8, "{fast} vs ∂T/∂θ = {gradient}");
    }
}

#[test]
fn a_wrong_transpose_fails_the_identity() {
    // The identity must be able to fail: C itself in place of Cᵀ (the two differ by a
    // non-zero skew part away from θ̇ = 0) does not sum to Ṁ.
    let (q, qd) = (Vector3::new(0.1, 0.5, 1.5), Vector3::new(0.7, -1.2, 0.9));
    let c = coriolis(&params(), &JointTrig::new(&q), &qd, CoriolisForm::Christoffel);
    let wrong = (c + c) - m_dot_numeric(&q, &qd);
    let right = (c + c_transpose(&q, &qd, CoriolisForm::Christoffel)) - m_dot_numeric(&q, &qd);
    println!(
        "‖C + C − Ṁ‖ = {:e}, ‖C + Cᵀ − Ṁ‖ = {:e}",
        wrong.abs().max(),
        right.abs().max()
    );
    assert!(wrong.abs().max() > 0.1);
    assert!(right.abs().max() < 1e-8);
}
