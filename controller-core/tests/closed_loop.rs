//! Closed-loop checks: the Lyapunov identity (32) of the exact-model closed loop, and f32
//! against f64 along the paper's scenario. The plant's own physics: `tests/plant.rs`.

mod common;

use common::*;
use controller_core::model::dynamics::inertia;
use controller_core::model::trig::JointTrig;
use controller_core::*;
use nalgebra::SVector;
use proptest::prelude::*;

/// V₁ = ½eᵀe + ½rᵀMr + ½y_s² (27) at a closed-loop state.
fn lyapunov(ctl: &AnyController<f64>, law: &NullSpaceChoice<f64>, x: &SVector<f64, 6>, t: f64) -> (f64, f64) {
    let ev = evaluate(ctl, x, t);
    let m = inertia(&params(), &JointTrig::new(&split(x).0));
    let e = ev.task_error;
    let r = ev.filtered_error;
    let ys = ev.reference.subtask_value;
    let v = 0.5 * e.dot(&e) + 0.5 * r.dot(&(m * r)) + 0.5 * ys.powi(2);
    let k_s = if *law == NullSpaceChoice::None {
        0.0
    } else {
        ctl.config().gains.k_s
    };
    let v_dot_claimed = -10.0 * e.dot(&e) - 20.0 * r.dot(&r) - k_s * ys.powi(2);
    (v, v_dot_claimed)
}

/// The law at state x = [θ, θ̇] and time t, with the true φ.
fn evaluate(ctl: &AnyController<f64>, x: &SVector<f64, 6>, t: f64) -> Evaluation<f64> {
    let (q, qd) = split(x);
    ctl.evaluate_with(&params().to_vector(), &q, &qd, &Circle::paper().sample(t))
        .expect("evaluates")
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    #[test]
    fn exact_model_closed_loop_satisfies_the_lyapunov_identity(
        q in (-3.0..3.0f64, 0.2..2.9f64, 0.2..2.9f64), qd in (-1.5..1.5f64, -1.5..1.5f64, -1.5..1.5f64), t in 0.0..50.0f64,
        law in prop_oneof![Just(NullSpaceChoice::None), Just(asymptotic())]) {
        let ctl = exact(law);
        let x0 = SVector::<f64, 6>::from([q.0, q.1, q.2, qd.0, qd.1, qd.2]);
        let ev = evaluate(&ctl, &x0, t);
        prop_assume!(!ev.flags().singular && !ev.flags().subtask_degenerate);
        // Independent dV/dt: integrate the closed loop (plant + law) ±h and difference V.
        let rhs = |t: f64, x: &SVector<f64, 6>| plant_rhs(x, &evaluate(&ctl, x, t).torque);
        // Central differences at h and h/2, Richardson-extrapolated (error O(h⁴)). h is
        // small because the loop is stiff: M⁻¹K_r reaches ~10⁴ s⁻¹ at stretched poses.
        let diff = |h: f64| {
            let fwd = rk4(&rhs, t, &x0, h);
            let bwd = rk4(&rhs, t, &x0, -h);
            (lyapunov(&ctl, &law, &fwd, t + h).0 - lyapunov(&ctl, &law, &bwd, t - h).0) / (2.0 * h)
        };
        let h = 2e-6;
        let v_dot = (4.0 * diff(h / 2.0) - diff(h)) / 3.0;
        let (_, claimed) = lyapunov(&ctl, &law, &x0, t);
        // Just outside the fade-out zone h ~ s/‖J_s P‖ is huge and the loop so stiff that the
        // ±h finite difference itself loses ~1e-6 (seen at |V̇| ~ 10⁷); the identity is
        // checked where the difference is accurate.
        prop_assume!(claimed.abs() < 1e6);
        prop_assert!((v_dot - claimed).abs() < 1e-6 * (1.0 + claimed.abs()),
            "dV/dt = {v_dot}, −eᵀαe − rᵀK_r r − k_s y_s² = {claimed}");
    }
}

#[test]
fn lyapunov_identity_fails_for_a_wrong_law() {
    // The check above must be able to fail: the Remark 4 law lacks the y_s J_sᵀ term and
    // does not satisfy (32).
    let law = remark4();
    let ctl = exact(law);
    let x0 = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.3, -0.2, 0.4]);
    let t = 3.0;
    let rhs = |t: f64, x: &SVector<f64, 6>| plant_rhs(x, &evaluate(&ctl, x, t).torque);
    let h = 1e-5;
    let v_dot = (lyapunov(&ctl, &law, &rk4(&rhs, t, &x0, h), t + h).0
        - lyapunov(&ctl, &law, &rk4(&rhs, t, &x0, -h), t - h).0)
        / (2.0 * h);
    let (_, claimed) = lyapunov(&ctl, &law, &x0, t);
    assert!((v_dot - claimed).abs() > 1e-3, "{v_dot} vs {claimed}");
}

/// Worst relative difference |τ_f32 − τ_f64| / max(‖τ_f64‖, 1 N·m) along the paper's
/// adaptive scenario with the sub-task (sampled data at 10 kHz, the f64 loop driving).
#[test]
fn f32_agrees_with_f64_along_the_paper_scenario() {
    const TOLERANCE: f64 = 1e-4;
    let dt = 1e-4;
    let mut c64 = ControllerSpec::<f64>::paper_adaptive(dt);
    c64.config.torque_limit = [1e6; 3];
    let mut ctl64 = AnyController::new(c64).expect("valid");
    let mut c32 = ControllerSpec::<f32>::paper_adaptive(dt as f32);
    c32.config.torque_limit = [1e6; 3];
    let ctl32 = AnyController::new(c32).expect("valid");
    let circle64 = Circle::<f64>::paper();
    let circle32 = Circle::<f32>::paper();
    let mut x = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.0, 0.0, 0.0]);
    let mut worst: f64 = 0.0;
    let steps = 100_000; // 10 s
    for k in 0..steps {
        let t = k as f64 * dt;
        let (q, qd) = split(&x);
        let phi = *ctl64.parameters();
        let out = ctl64.step(&q, &qd, &circle64.sample(t)).expect("step");
        if k % 97 == 0 {
            let ev32 = ctl32
                .evaluate_with(
                    &phi.map(|v| v as f32),
                    &q.map(|v| v as f32),
                    &qd.map(|v| v as f32),
                    &circle32.sample(t as f32),
                )
                .expect("f32 step");
            let ev64 = ctl64
                .evaluate_with(&phi, &q, &qd, &circle64.sample(t))
                .expect("f64");
            let diff = (ev32.torque.map(f64::from) - ev64.torque).norm() / ev64.torque.norm().max(1.0);
            worst = worst.max(diff);
        }
        let tau = out.torque;
        x = rk4(&|_t, s: &SVector<f64, 6>| plant_rhs(s, &tau), t, &x, dt);
    }
    println!("f32 vs f64 worst relative torque difference over 10 s: {worst:e}");
    assert!(worst < TOLERANCE, "f32 differs from f64 by {worst:e} (relative)");
}
