//! The momentum observer on the simulated arm: its residual follows an external joint torque
//! as a first-order response with gain K_O, exactly at the samples, and stays near zero
//! without one.

mod common;

use common::*;
use controller_core::model::trig::JointTrig;
use controller_core::supervision::{MomentumObserver, ObserverConfig};
use controller_core::*;
use nalgebra::{SVector, Vector3};

const DT: f64 = 1e-4;

/// Today's controller API in one place: the exact-model law with the paper's sub-task.
fn paper_controller() -> AnyController<f64> {
    exact(asymptotic())
}

/// Runs the paper's circle at 10 kHz for `seconds` with `external` added to the applied torque
/// from `onset` on; returns (t, r_o, τ_ext) at every tick.
fn run(
    gain: [f64; 3],
    external: Vector3<f64>,
    onset: f64,
    seconds: f64,
) -> Vec<(f64, Vector3<f64>, Vector3<f64>)> {
    run_at(DT, gain, external, onset, seconds)
}

/// [`run`] at servo period `dt`.
fn run_at(
    dt: f64,
    gain: [f64; 3],
    external: Vector3<f64>,
    onset: f64,
    seconds: f64,
) -> Vec<(f64, Vector3<f64>, Vector3<f64>)> {
    let mut controller = paper_controller();
    let mut observer = MomentumObserver::new(
        &ObserverConfig {
            gain,
            sample_period: dt,
        },
        geometry(),
    )
    .expect("valid observer");
    let phi = params().to_vector();
    let circle = Circle::paper();
    let mut x = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.0, 0.0, 0.0]);
    let mut out = Vec::new();
    for k in 0..(seconds / dt).round() as usize {
        let t = k as f64 * dt;
        let (q, qd) = split(&x);
        let tau = controller.step(&q, &qd, &circle.sample(t)).expect("step").torque;
        let r = observer.update(&JointTrig::new(&q), &qd, &tau, &phi);
        let tau_ext = if t >= onset - 1e-12 {
            external
        } else {
            Vector3::zeros()
        };
        out.push((t, r, tau_ext));
        let applied = tau + tau_ext;
        x = rk4(&|_t, s: &SVector<f64, 6>| plant_rhs(s, &applied), t, &x, dt);
    }
    out
}

/// max |r_o| over the samples in `window`.
fn max_residual(samples: &[(f64, Vector3<f64>, Vector3<f64>)], window: std::ops::Range<f64>) -> f64 {
    samples
        .iter()
        .filter(|(t, ..)| window.contains(t))
        .map(|(_, r, _)| r.abs().max())
        .fold(0.0, f64::max)
}

#[test]
fn residual_is_the_first_order_response_to_an_external_torque() {
    let gain = [40.0, 60.0, 80.0];
    let external = Vector3::new(2.0, -1.5, 0.5);
    let onset = 1.0;
    let samples = run(gain, external, onset, 1.3);
    // After the torque: r_k = τ_ext (1 − e^{−K_O (t − t₀)}) per joint, at every sample (the
    // discretisation makes the sampled response exact; what is left is the Euler bias of the
    // smooth terms, see the next test).
    let mut worst: f64 = 0.0;
    for (t, r, _) in samples.iter().filter(|(t, ..)| *t >= onset) {
        let want = Vector3::from_fn(|i, _| external[i] * (1.0 - (-gain[i] * (t - onset)).exp()));
        worst = worst.max((r - want).abs().max());
    }
    println!("observer: max |r_o − first-order response| {worst:.2e} N·m");
    assert!(
        worst < 1e-3,
        "residual off the first-order response by {worst:e} N·m"
    );
    // The time constant is 1/K_O on each joint: 63.2 % of the step at t₀ + 1/K_O.
    for i in 0..3 {
        let t_tau = onset + 1.0 / gain[i];
        let (_, r, _) = samples.iter().find(|(t, ..)| *t >= t_tau - 1e-9).expect("sample");
        let fraction = r[i] / external[i];
        assert!(
            (fraction - 0.632).abs() < 0.01,
            "joint {}: {fraction} of the step at 1/K_O",
            i + 1
        );
    }
}

#[test]
fn without_external_torque_the_residual_is_only_the_euler_bias_which_falls_with_the_period() {
    // Forward Euler leaves (T/2)·d/dt(Cᵀθ̇ − G − F_dθ̇) in r_o: largest in the start-up
    // transient (e(0) = 4.4 cm, |F_d θ̈| up to a few hundred N·m/s), small on the circle. A
    // modelling error would not shrink with T; this bias halves when T halves.
    let fine = run_at(DT / 2.0, [100.0; 3], Vector3::zeros(), f64::INFINITY, 8.0);
    let coarse = run([100.0; 3], Vector3::zeros(), f64::INFINITY, 8.0);
    let (start, circle) = (max_residual(&coarse, 0.0..2.0), max_residual(&coarse, 2.0..8.0));
    let (start_fine, circle_fine) = (max_residual(&fine, 0.0..2.0), max_residual(&fine, 2.0..8.0));
    println!(
        "observer without external torque, max |r_o|: start-up {start:.2e} N·m, circle {circle:.2e} N·m at \
         10 kHz; {start_fine:.2e} / {circle_fine:.2e} N·m at 20 kHz"
    );
    assert!(start < 2e-2 && circle < 5e-3, "{start:e}, {circle:e} N·m");
    let ratio = start / start_fine;
    assert!(
        (1.8..2.2).contains(&ratio),
        "bias ratio {ratio} when T halves (Euler: 2)"
    );
}

#[test]
fn a_wrong_model_shows_in_the_residual() {
    // The checks above must be able to fail: with a₁ 20 % too small (a model the arm does not
    // have) the residual is not near zero.
    let mut controller = paper_controller();
    let mut observer = MomentumObserver::new(
        &ObserverConfig {
            gain: [100.0; 3],
            sample_period: DT,
        },
        geometry(),
    )
    .expect("valid observer");
    let mut wrong = params();
    wrong.gravity_moment[0] *= 0.8;
    let circle = Circle::paper();
    let mut x = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.0, 0.0, 0.0]);
    let mut worst: f64 = 0.0;
    for k in 0..10_000 {
        let t = k as f64 * DT;
        let (q, qd) = split(&x);
        let tau = controller.step(&q, &qd, &circle.sample(t)).expect("step").torque;
        let r = observer.update(&JointTrig::new(&q), &qd, &tau, &wrong.to_vector());
        worst = worst.max(r.abs().max());
        x = rk4(&|_t, s: &SVector<f64, 6>| plant_rhs(s, &tau), t, &x, DT);
    }
    println!("observer with a₁ 20 % low: max |r_o| = {worst:.2} N·m");
    assert!(worst > 1.0);
}

#[test]
fn a_non_finite_input_restarts_the_observer_without_poisoning_it() {
    let mut observer = MomentumObserver::new(
        &ObserverConfig {
            gain: [50.0f32; 3],
            sample_period: 1e-4,
        },
        ArmGeometry::paper(),
    )
    .expect("valid observer");
    let phi = DynamicParameters::<f32>::paper().to_vector();
    let trig = JointTrig::new(&Vector3::new(0.1f32, 0.5, 1.5));
    let v = Vector3::new(0.2f32, -0.1, 0.3);
    let tau = Vector3::new(30.0f32, 8.0, 1.0);
    observer.update(&trig, &v, &tau, &phi);
    let bad = observer.update(&trig, &Vector3::new(f32::NAN, 0.0, 0.0), &tau, &phi);
    assert_eq!(bad, Vector3::zeros());
    let restarted = observer.update(&trig, &v, &tau, &phi);
    assert_eq!(
        restarted,
        Vector3::zeros(),
        "the first update after a restart gives r_o = 0"
    );
    let next = observer.update(&trig, &v, &tau, &phi);
    assert!(next.iter().all(|x| x.is_finite()));
}

#[test]
fn invalid_gains_are_rejected_by_name() {
    for gain in [[0.0, 1.0, 1.0], [1.0, f64::NAN, 1.0], [1.0, 1.0, -5.0]] {
        let e = MomentumObserver::new(
            &ObserverConfig {
                gain,
                sample_period: DT,
            },
            geometry(),
        )
        .expect_err("invalid");
        assert_eq!(e.field(), "observer.gain");
    }
    let e = MomentumObserver::new(
        &ObserverConfig {
            gain: [1.0; 3],
            sample_period: 0.0,
        },
        geometry(),
    )
    .expect_err("invalid");
    assert_eq!(e.field(), "observer.sample_period");
}
