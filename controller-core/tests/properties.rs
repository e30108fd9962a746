//! Mathematical identities of the model and the law at thousands of random states.

mod common;

use common::*;
use controller_core::linalg::pseudo_inverse::{PseudoInverse, SingularityThresholds};
use controller_core::model::dynamics::{coriolis, friction, gravity, inertia, inertia_times, CoriolisForm};
use controller_core::model::kinematics::Kinematics;
use controller_core::model::regressor::Regressor;
use controller_core::model::trig::JointTrig;
use controller_core::*;
use nalgebra::{Matrix3, Vector2, Vector3};
use proptest::prelude::*;

const CASES: u32 = 3000;

fn angle() -> impl Strategy<Value = f64> + Clone {
    -std::f64::consts::PI..std::f64::consts::PI
}
fn rate() -> impl Strategy<Value = f64> + Clone {
    -3.0..3.0f64
}
fn vec3(s: impl Strategy<Value = f64> + Clone) -> impl Strategy<Value = Vector3<f64>> {
    (s.clone(), s.clone(), s).prop_map(|(a, b, c)| Vector3::new(a, b, c))
}
/// Joint angles away from the kinematic singularities (|sin θ₂|, |sin θ₃| not tiny).
fn regular_pose() -> impl Strategy<Value = Vector3<f64>> {
    vec3(angle()).prop_filter("regular pose", |q| {
        let trig = JointTrig::new(q);
        let kin = Kinematics::new(&geometry(), &trig, &Vector3::zeros());
        let j = kin.jacobian;
        (j * j.transpose()).determinant() > 1.5 * thresholds().det_threshold
    })
}

/// The default singularity thresholds for the paper's arm.
fn thresholds() -> SingularityThresholds<f64> {
    SingularityConfig::default().for_arm(&geometry())
}

fn kin_at(q: &Vector3<f64>, qd: &Vector3<f64>) -> Kinematics<f64> {
    Kinematics::new(&geometry(), &JointTrig::new(q), qd)
}

fn max_abs(m: impl IntoIterator<Item = f64>) -> f64 {
    m.into_iter().fold(0.0, |a, b| a.max(b.abs()))
}

/// Central difference of f along θ(t) = θ + θ̇ t (and time t₀ + t).
fn central<const R: usize, const C: usize>(
    f: impl Fn(&Vector3<f64>, f64) -> nalgebra::SMatrix<f64, R, C>,
    q: &Vector3<f64>,
    qd: &Vector3<f64>,
    t0: f64,
) -> nalgebra::SMatrix<f64, R, C> {
    let h = 1e-6;
    (f(&(q + qd * h), t0 + h) - f(&(q - qd * h), t0 - h)) / (2.0 * h)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(CASES))]

    #[test]
    fn inertia_symmetric_positive_definite(q in vec3(angle())) {
        let m = inertia(&params(), &JointTrig::new(&q));
        prop_assert!((m - m.transpose()).abs().max() == 0.0);
        let eig = m.symmetric_eigen();
        prop_assert!(eig.eigenvalues.min() > 1e-3, "λ_min = {}", eig.eigenvalues.min());
        // M w without forming M agrees with the matrix.
        let w = Vector3::new(0.3, -1.1, 2.0);
        prop_assert!((m * w - inertia_times(&params(), &JointTrig::new(&q), &w)).norm() < 1e-14);
    }

    #[test]
    fn m_dot_minus_2c_is_skew(q in vec3(angle()), qd in vec3(rate()), form in prop_oneof![Just(CoriolisForm::Christoffel), Just(CoriolisForm::Paper)]) {
        let m_dot = central(|q, _| inertia(&params(), &JointTrig::new(q)), &q, &qd, 0.0);
        let c = coriolis(&params(), &JointTrig::new(&q), &qd, form);
        let n = m_dot - c * 2.0;
        prop_assert!(max_abs((n + n.transpose()).iter().copied()) < 1e-8, "Ṁ − 2C not skew: {}", n + n.transpose());
    }

    #[test]
    fn regressor_reproduces_the_dynamics(q in vec3(angle()), qd in vec3(rate()), ra in vec3(rate()), rad in vec3(rate()),
                                        form in prop_oneof![Just(CoriolisForm::Christoffel), Just(CoriolisForm::Paper)]) {
        let trig = JointTrig::new(&q);
        let p = params();
        let y = Regressor::new(&geometry(), &trig, &qd, &ra, &rad, form);
        let lhs = y.times(&p.to_vector());
        let rhs = inertia(&p, &trig) * rad + coriolis(&p, &trig, &qd, form) * ra + gravity(&geometry(), &p, &trig) + friction(&p, &qd);
        prop_assert!((lhs - rhs).norm() < 1e-12, "Yφ − (Mṙa + Cra + G + Fθ̇) = {}", lhs - rhs);
        // The compact products agree with the full 3×12 matrix.
        let full = y.to_matrix();
        prop_assert!((full * p.to_vector() - lhs).norm() < 1e-12);
        let r = Vector3::new(0.7, -0.2, 1.3);
        prop_assert!((full.transpose() * r - y.transpose_times(&r)).norm() < 1e-12);
    }

    #[test]
    fn pseudo_inverse_identities(q in regular_pose(), qd in vec3(rate())) {
        let kin = kin_at(&q, &qd);
        let pinv = PseudoInverse::new(&kin, &thresholds());
        prop_assert!(!pinv.is_damped());
        let j = kin.jacobian;
        prop_assert!((j * pinv.matrix - nalgebra::Matrix2::identity()).abs().max() < 1e-12);
        let p = pinv.projector(&kin);
        prop_assert!((j * p).abs().max() < 1e-12);
        prop_assert!((p * p - p).abs().max() < 1e-12);
        // Moore–Penrose: J⁺ equals the SVD pseudo-inverse.
        let svd = j.svd(true, true).pseudo_inverse(1e-14).expect("svd");
        prop_assert!((svd - pinv.matrix).abs().max() < 1e-10);
    }

    #[test]
    fn time_derivatives_match_central_differences(q in regular_pose(), qd in vec3(rate())) {
        let kin = kin_at(&q, &qd);
        let cfg = thresholds();
        let jd = central(|q, _| kin_at(q, &qd).jacobian, &q, &qd, 0.0);
        prop_assert!((jd - kin.jacobian_dot).abs().max() < 1e-7, "J̇");
        let pinv_dot = central(|q, _| PseudoInverse::new(&kin_at(q, &qd), &cfg).matrix, &q, &qd, 0.0);
        let pinv = PseudoInverse::new(&kin, &cfg);
        let analytic = pinv.derivative(&kin);
        prop_assert!((pinv_dot - analytic).abs().max() < 1e-5 * (1.0 + analytic.abs().max()), "d(J⁺)/dt");
        let p_dot = central(|q, _| { let k = kin_at(q, &qd); PseudoInverse::new(&k, &cfg).projector(&k) }, &q, &qd, 0.0);
        let v = Vector3::new(0.2, 1.0, -0.5);
        prop_assert!((p_dot * v - pinv.projector_derivative_times(&kin, &v)).norm() < 1e-5, "Ṗ");
    }

    #[test]
    fn subtask_jacobians_match_differences(q in vec3(angle()), qd in vec3(rate())) {
        let tasks = [
            paper_subtask(),
            AnySubTask::ToolOrientation(ToolOrientation { target: 0.3 }),
            AnySubTask::JointLimitBand(JointLimitBand { lower: [-1.0, -0.5, -0.2], upper: [1.0, 0.5, 0.2] }),
        ];
        for task in tasks {
            let at = |q: &Vector3<f64>| task.evaluate(q, &qd, &JointTrig::new(q));
            let v = at(&q);
            // J_s = ∂y_s/∂θ by central differences per joint.
            for (i, e) in [Vector3::x(), Vector3::y(), Vector3::z()].iter().enumerate() {
                let h = 1e-6;
                let fd = (at(&(q + e * h)).value - at(&(q - e * h)).value) / (2.0 * h);
                prop_assert!((fd - v.jacobian[i]).abs() < 1e-6, "{task:?}: J_s[{i}]");
            }
            let jsd = central(|q, _| at(q).jacobian, &q, &qd, 0.0);
            prop_assert!((jsd - v.jacobian_dot).norm() < 1e-5, "{task:?}: J̇_s");
        }
    }

    #[test]
    fn reference_velocity_derivative_is_exact(q in regular_pose(), qd in vec3(rate()), t in 0.0..50.0f64,
        law in 0..3usize,
        task in prop_oneof![Just(paper_subtask()), Just(AnySubTask::ToolOrientation(ToolOrientation { target: 0.3 }))]) {
        let law = [
            NullSpaceChoice::None,
            NullSpaceChoice::Asymptotic { subtask: task },
            NullSpaceChoice::Remark4 { subtask: task },
        ][law];
        let ctl = exact(law);
        let phi = params().to_vector();
        let circle = Circle::paper();
        let ev = |q: &Vector3<f64>, t: f64| ctl.evaluate_with(&phi, q, &qd, &circle.sample(t)).expect("evaluates");
        let now = ev(&q, t);
        prop_assume!(!now.flags().singular && !now.flags().subtask_degenerate);
        let fd = central(|q, t| ev(q, t).reference.velocity, &q, &qd, t);
        let exact = now.reference.acceleration;
        prop_assert!((fd - exact).norm() < 1e-5 * (1.0 + exact.norm()), "ṙ_a {exact} vs FD {fd}");
    }

    #[test]
    fn null_space_input_is_in_the_null_space(q in regular_pose(), qd in vec3(rate()), t in 0.0..50.0f64) {
        // J h = 0 (the claim under eq. 23): J r_a = ẋ_d + αe exactly.
        let ctl = exact(asymptotic());
        let phi = params().to_vector();
        let d = Circle::paper().sample(t);
        let ev = ctl.evaluate_with(&phi, &q, &qd, &d).expect("evaluates");
        let kin = kin_at(&q, &qd);
        let u = d.velocity + (d.position - kin.position) * 10.0;
        let r_a = ev.reference.velocity;
        prop_assert!((kin.jacobian * r_a - u).norm() < 1e-9 * (1.0 + r_a.norm()));
        // J h = 0 for the h the step reports, and P h = h.
        let h = ev.reference.null_space_input;
        prop_assert!((kin.jacobian * h).norm() < 1e-9 * (1.0 + h.norm()));
        // and the sub-task closed loop: J_s r_a = J_s J⁺u + J_s h = −k_s y_s when non-degenerate.
        prop_assume!(!ev.flags().subtask_degenerate);
        prop_assert!((r_a.y + 5.0 * ev.reference.subtask_value).abs() < 1e-8 * (1.0 + r_a.norm()));
    }
}

#[test]
fn damped_pseudo_inverse_is_bounded_and_continuous_at_the_threshold() {
    let cfg = thresholds();
    let mut prev: Option<nalgebra::Matrix3x2<f64>> = None;
    let mut saw_damped = false;
    // Walk θ₂ through 0 (stretched arm; θ₃ = 0): det JJᵀ → 0.
    for i in 0..=20_000 {
        let t2 = -0.2 + 0.4 * i as f64 / 20_000.0;
        let kin = kin_at(&Vector3::new(0.3, t2, 0.0), &Vector3::new(0.1, 0.5, -0.2));
        let pinv = PseudoInverse::new(&kin, &cfg);
        saw_damped |= pinv.is_damped();
        assert!(pinv.matrix.iter().all(|v| v.is_finite()));
        assert!(pinv.matrix.abs().max() < 50.0, "J⁺ unbounded: {}", pinv.matrix);
        if let Some(p) = prev {
            assert!((p - pinv.matrix).abs().max() < 0.05, "J⁺ jumps at θ₂ = {t2}");
        }
        prev = Some(pinv.matrix);
    }
    assert!(saw_damped);
    // Exactly singular: finite, damped.
    let kin = kin_at(&Vector3::new(0.3, 0.0, 0.0), &Vector3::zeros());
    let pinv = PseudoInverse::new(&kin, &cfg);
    assert!(pinv.is_damped() && pinv.matrix.iter().all(|v| v.is_finite()));
}

#[test]
fn damped_derivative_matches_differences_inside_the_damped_region() {
    let cfg = thresholds();
    let q = Vector3::new(0.3, 0.004, 0.003);
    let qd = Vector3::new(0.2, 0.5, -0.3);
    let kin = kin_at(&q, &qd);
    let pinv = PseudoInverse::new(&kin, &cfg);
    assert!(pinv.is_damped());
    let fd = central(
        |q, _| PseudoInverse::new(&kin_at(q, &qd), &cfg).matrix,
        &q,
        &qd,
        0.0,
    );
    let an = pinv.derivative(&kin);
    assert!(
        (fd - an).abs().max() < 1e-4 * (1.0 + an.abs().max()),
        "{fd} vs {an}"
    );
}

#[test]
fn smallest_inertia_eigenvalue_by_bisection_matches_eigen_decomposition() {
    use controller_core::stability::{min_inertia_eigenvalue, smallest_eigenvalue, JointRange};
    let p = params();
    let mut lowest = f64::MAX;
    for i in 0..64 {
        for j in 0..64 {
            let t2 = -std::f64::consts::PI + 2.0 * std::f64::consts::PI * i as f64 / 63.0;
            let t3 = -std::f64::consts::PI + 2.0 * std::f64::consts::PI * j as f64 / 63.0;
            let m: Matrix3<f64> = inertia(&p, &JointTrig::new(&Vector3::new(0.0, t2, t3)));
            let exact = m.symmetric_eigen().eigenvalues.min();
            assert!((smallest_eigenvalue(&m) - exact).abs() < 1e-12);
            lowest = lowest.min(exact);
        }
    }
    assert!((min_inertia_eigenvalue(&p, &JointRange::full()) - lowest).abs() < 1e-12);
    // The notes: ≈ 0.0015 kg·m² over the joint space for the paper's parameters.
    assert!((lowest - 0.0015).abs() < 0.0003, "λ_min = {lowest}");
    let _ = Vector2::<f64>::zeros();
}
