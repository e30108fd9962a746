//! Identification against the plant: the momentum form of the dynamics, the filtered
//! regressor identity W[τ] = Y_f φ along simulated motion (discrete and continuous time),
//! recursive least squares, the conditioning report, the composite term, the excitation.

mod common;

use common::*;
use controller_core::identification::composite::prediction_error_term;
use controller_core::identification::conditioning::InformationMatrix;
use controller_core::identification::excitation::{FourierTrajectory, HARMONICS};
use controller_core::identification::filtered_regressor::{FilterState, FilteredRegressor, TorqueInput};
use controller_core::identification::momentum_regressor::{MomentumRegressor, RegressorMatrix};
use controller_core::identification::recursive_least_squares::{RecursiveLeastSquares, RlsConfig};
use controller_core::model::dynamics::{coriolis, gravity, inertia, inertia_times, CoriolisForm};
use controller_core::model::trig::JointTrig;
use controller_core::*;
use nalgebra::{SMatrix, SVector, Vector3};

const LAMBDA: f64 = 20.0;

/// A stabilising torque that moves every joint: PD (with gravity compensation) to a sum of
/// sines around θ(0) = (0.1, 0.5, 1.5).
fn exciting_torque(t: f64, q: &Vector3<f64>, qd: &Vector3<f64>) -> Vector3<f64> {
    let reference = |t: f64| {
        Vector3::new(
            0.1 + 0.6 * (0.9 * t).sin() + 0.2 * (2.3 * t).sin(),
            0.5 + 0.5 * (1.3 * t).sin() + 0.2 * (3.1 * t).cos() - 0.2,
            1.5 + 0.6 * (1.7 * t).sin() - 0.3 * (2.9 * t).sin(),
        )
    };
    let r = reference(t);
    let h = 1e-5;
    let rd = (reference(t + h) - reference(t - h)) / (2.0 * h);
    let g = gravity(&geometry(), &params(), &JointTrig::new(q));
    g + (r - q) * 15.0 + (rd - qd) * 1.5
}

/// The plant under `exciting_torque` held over each period T (RK4 sub-steps of T/`sub`):
/// per tick (θₖ, θ̇ₖ, τₖ₋₁), the torque that was held over the period ending at tₖ.
fn simulate(period: f64, sub: usize, duration: f64) -> Vec<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> {
    let n = (duration / period).round() as usize;
    let mut x = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.0, 0.0, 0.0]);
    let mut held = gravity(
        &geometry(),
        &params(),
        &JointTrig::new(&Vector3::new(0.1, 0.5, 1.5)),
    );
    let mut out = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let (q, qd) = split(&x);
        out.push((q, qd, held));
        let tau = exciting_torque(k as f64 * period, &q, &qd);
        let h = period / sub as f64;
        for j in 0..sub {
            x = rk4(&|_t, s| plant_rhs(s, &tau), (k * sub + j) as f64 * h, &x, h);
        }
        held = tau;
    }
    out
}

fn filter(period: f64, input: TorqueInput) -> FilteredRegressor<f64> {
    FilteredRegressor::new(geometry(), LAMBDA, period, input).unwrap_or_else(|e| panic!("{e}"))
}

/// max ‖W[τ] − Y_f φ‖ over t ≥ 1.5 s (the start-up transient is e^{−30} by then) and the
/// RMS of ‖W[τ]‖ for scale.
fn identity_error(period: f64) -> (f64, f64) {
    let phi = params().to_vector();
    let mut f = filter(period, TorqueInput::HeldOverLastPeriod);
    let (mut worst, mut power, mut n) = (0.0f64, 0.0, 0.0);
    for (k, (q, qd, tau)) in simulate(period, 4, 3.0).iter().enumerate() {
        f.update(q, qd, tau).unwrap_or_else(|e| panic!("{e}"));
        if k as f64 * period >= 1.5 {
            worst = worst.max(f.prediction_error(&phi).norm());
            power += f.filtered_torque().norm_squared();
            n += 1.0;
        }
    }
    (worst, (power / n).sqrt())
}

#[test]
fn momentum_form_reproduces_mass_matrix_coriolis_transpose_and_the_dynamics() {
    let phi = params().to_vector();
    let geo = geometry();
    let mut worst: f64 = 0.0;
    for i in 0..200 {
        let a = i as f64;
        let q = Vector3::new(
            (0.7 * a).sin() * 3.0,
            (1.3 * a).cos() * 3.0,
            (0.4 * a).sin() * 3.0,
        );
        let qd = Vector3::new(
            (2.1 * a).cos() * 2.0,
            (0.3 * a).sin() * 2.0,
            (1.7 * a).cos() * 2.0,
        );
        let qdd = Vector3::new(
            (0.9 * a).sin() * 5.0,
            (1.1 * a).cos() * 5.0,
            (2.7 * a).sin() * 5.0,
        );
        let trig = JointTrig::new(&q);
        let m = MomentumRegressor::new(&geo, &trig, &qd);
        // Y_p φ = M θ̇.
        worst = worst.max((m.momentum * phi - inertia_times(&params(), &trig, &qd)).norm());
        // Y_q φ = −Cᵀθ̇ + G + F_dθ̇, for both factorisations of C.
        for form in [CoriolisForm::Christoffel, CoriolisForm::Paper] {
            let c = coriolis(&params(), &trig, &qd, form);
            let want = -c.transpose() * qd
                + gravity(&geo, &params(), &trig)
                + Vector3::new(5.3 * qd.x, 2.4 * qd.y, 1.1 * qd.z);
            worst = worst.max((m.remainder * phi - want).norm());
        }
        // d/dt(Y_p φ) + Y_q φ = Mθ̈ + Cθ̇ + G + F_dθ̇ along θ(s) = θ + θ̇s + ½θ̈s², by a
        // central difference of the momentum.
        let p_at = |s: f64| {
            let qs = q + qd * s + qdd * (0.5 * s * s);
            let qds = qd + qdd * s;
            MomentumRegressor::new(&geo, &JointTrig::new(&qs), &qds).momentum * phi
        };
        let h = 1e-5;
        let p_dot = (p_at(h) - p_at(-h)) / (2.0 * h);
        let c = coriolis(&params(), &trig, &qd, CoriolisForm::Christoffel);
        let tau = inertia(&params(), &trig) * qdd
            + c * qd
            + gravity(&geo, &params(), &trig)
            + Vector3::new(5.3 * qd.x, 2.4 * qd.y, 1.1 * qd.z);
        let mismatch = (p_dot + m.remainder * phi - tau).norm() / tau.norm().max(1.0);
        assert!(mismatch < 1e-7, "state {i}: {mismatch:e}");
    }
    assert!(worst < 1e-12, "{worst:e}");
}

#[test]
fn filtered_identity_holds_along_the_plant_to_second_order_in_the_sample_period() {
    let (coarse, scale) = identity_error(2e-3);
    let (fine, _) = identity_error(1e-3);
    println!(
        "max ‖W[τ] − Y_f φ‖ over 1.5–3 s: {coarse:.3e} N·m at T = 2 ms, {fine:.3e} N·m at 1 ms \
         (RMS ‖W[τ]‖ = {scale:.2} N·m)"
    );
    assert!(coarse / fine > 3.5, "not second order: {coarse:e} → {fine:e}");
    assert!(fine < 1e-4 * scale, "{fine:e} vs {scale}");
}

#[test]
fn sampled_torque_input_filters_a_smooth_torque_to_second_order() {
    // A log records τ at its own rate while the drive applies it continuously: W[τ] from the
    // first-order hold must match the continuous filter to O(T²).
    let torque = |t: f64| {
        Vector3::new(
            25.0 + 3.0 * (2.0 * t).sin(),
            11.0 * (1.0 + 0.2 * (3.0 * t).cos()),
            2.0,
        )
    };
    let error = |period: f64| {
        let n = (2.0 / period).round() as usize;
        let mut x = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.0, 0.0, 0.0]);
        let mut f = filter(period, TorqueInput::Sampled);
        let phi = params().to_vector();
        let mut worst: f64 = 0.0;
        for k in 0..=n {
            let t = k as f64 * period;
            let (q, qd) = split(&x);
            f.update(&q, &qd, &torque(t)).unwrap_or_else(|e| panic!("{e}"));
            if t >= 1.5 {
                worst = worst.max(f.prediction_error(&phi).norm());
            }
            let h = period / 8.0;
            for j in 0..8 {
                x = rk4(&|s, y| plant_rhs(y, &torque(s)), t + j as f64 * h, &x, h);
            }
        }
        worst
    };
    let (coarse, fine) = (error(2e-3), error(1e-3));
    println!("sampled torque: {coarse:.3e} → {fine:.3e} N·m");
    assert!(coarse / fine > 3.5 && fine < 1e-4, "{coarse:e} → {fine:e}");
}

#[test]
fn continuous_time_filter_keeps_the_identity_along_the_plant() {
    // State [θ, θ̇, Z (36, column-major), W[τ]] integrated with RK4; started consistent
    // (W[τ] = Y_f φ), the identity is invariant: d/dt(W[τ] − Y_fφ) = −λ(W[τ] − Y_fφ).
    let geo = geometry();
    let phi = params().to_vector();
    let pack = |x: &SVector<f64, 6>, s: &FilterState<f64>| {
        let mut y = SVector::<f64, 45>::zeros();
        y.fixed_rows_mut::<6>(0).copy_from(x);
        y.fixed_rows_mut::<36>(6)
            .copy_from_slice(s.regressor_state.as_slice());
        y.fixed_rows_mut::<3>(42).copy_from(&s.torque);
        y
    };
    let unpack = |y: &SVector<f64, 45>| {
        let x: SVector<f64, 6> = y.fixed_rows::<6>(0).into_owned();
        let z = RegressorMatrix::from_column_slice(y.fixed_rows::<36>(6).as_slice());
        let torque = y.fixed_rows::<3>(42).into_owned();
        (
            x,
            FilterState {
                regressor_state: z,
                torque,
            },
        )
    };
    let rhs = |t: f64, y: &SVector<f64, 45>| {
        let (x, s) = unpack(y);
        let (q, qd) = split(&x);
        let tau = exciting_torque(t, &q, &qd);
        pack(&plant_rhs(&x, &tau), &s.rates(&geo, LAMBDA, &q, &qd, &tau))
    };
    let x0 = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.2, -0.4, 0.3]);
    let (q0, qd0) = split(&x0);
    let mut s0 = FilterState::start(&geo, LAMBDA, &q0, &qd0, &Vector3::zeros());
    s0.torque = s0.regressor(&geo, LAMBDA, &q0, &qd0) * phi;
    let mut y = pack(&x0, &s0);
    let (h, mut worst) = (5e-4, 0.0f64);
    for k in 0..4000 {
        y = rk4(&rhs, k as f64 * h, &y, h);
        let (x, s) = unpack(&y);
        let (q, qd) = split(&x);
        worst = worst.max((s.regressor(&geo, LAMBDA, &q, &qd) * phi - s.torque).norm());
    }
    println!("continuous time: max ‖W[τ] − Y_f φ‖ over 2 s = {worst:.3e} N·m");
    assert!(worst < 1e-7, "{worst:e}");
}

#[test]
fn filtered_regressor_refuses_bad_input_and_settles_after_seven_time_constants() {
    let mut f = filter(1e-3, TorqueInput::HeldOverLastPeriod);
    let good = Vector3::new(0.1, 0.5, 1.5);
    assert!(f.update(&good, &Vector3::zeros(), &Vector3::zeros()).is_ok());
    let before = f;
    for (q, qd, tau) in [
        (
            Vector3::new(f64::NAN, 0.0, 0.0),
            Vector3::zeros(),
            Vector3::zeros(),
        ),
        (good, Vector3::new(0.0, f64::INFINITY, 0.0), Vector3::zeros()),
        (good, Vector3::zeros(), Vector3::new(0.0, 0.0, f64::NAN)),
        (good, Vector3::repeat(1e300), Vector3::zeros()),
    ] {
        assert!(f.update(&q, &qd, &tau).is_err());
        assert_eq!(f, before, "a refused update changed the state");
    }
    // 7/(λT) = 350 samples.
    for _ in 0..348 {
        f.update(&good, &Vector3::zeros(), &Vector3::zeros())
            .unwrap_or_else(|e| panic!("{e}"));
    }
    assert!(!f.settled());
    f.update(&good, &Vector3::zeros(), &Vector3::zeros())
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(f.settled());
    assert!(FilteredRegressor::new(geometry(), -1.0, 1e-3, TorqueInput::Sampled).is_err());
}

/// (Y_f, W[τ]) every `every`-th tick of the simulated motion at 1 kHz, after 0.5 s.
fn filtered_samples(every: usize, duration: f64) -> Vec<(RegressorMatrix<f64>, Vector3<f64>)> {
    let mut f = filter(1e-3, TorqueInput::HeldOverLastPeriod);
    let mut out = Vec::new();
    for (k, (q, qd, tau)) in simulate(1e-3, 2, duration).iter().enumerate() {
        f.update(q, qd, tau).unwrap_or_else(|e| panic!("{e}"));
        if k >= 500 && k % every == 0 {
            out.push((*f.regressor(), *f.filtered_torque()));
        }
    }
    out
}

fn rls_config() -> RlsConfig<f64> {
    RlsConfig {
        forgetting: 0.999,
        max_trace: 1e4,
        initial_covariance: ParameterVector::repeat(100.0),
        noise_variance: [1e-2; 3],
    }
}

#[test]
fn recursive_least_squares_recovers_phi_from_the_plant_at_a_tenth_of_the_tick_rate() {
    let phi = params().to_vector();
    let data = filtered_samples(10, 20.0);
    let mut rls =
        RecursiveLeastSquares::new(rls_config(), ParameterVector::zeros()).unwrap_or_else(|e| panic!("{e}"));
    for (y, w) in &data {
        rls.update(y, w).unwrap_or_else(|e| panic!("{e}"));
    }
    let rel = (rls.estimate() - phi).norm() / phi.norm();
    println!("RLS (100 Hz, 20 s of motion): ‖φ̂ − φ‖/‖φ‖ = {rel:.2e}");
    assert!(rel < 1e-3, "{rel:e}: {:?}", rls.estimate());
    // The same in f32 (what the MCU runs), to f32 accuracy.
    let mut rls32 = RecursiveLeastSquares::<f32>::new(
        RlsConfig {
            forgetting: 0.999,
            max_trace: 1e4,
            initial_covariance: ParameterVector::repeat(100.0),
            noise_variance: [1e-2; 3],
        },
        ParameterVector::zeros(),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    for (y, w) in &data {
        rls32
            .update(&y.map(|v| v as f32), &w.map(|v| v as f32))
            .unwrap_or_else(|e| panic!("{e}"));
    }
    let rel32 = (rls32.estimate().map(f64::from) - phi).norm() / phi.norm();
    println!("RLS in f32: ‖φ̂ − φ‖/‖φ‖ = {rel32:.2e}");
    assert!(rel32 < 2e-2, "{rel32:e}");
    let p = rls32.covariance();
    assert_eq!(*p, p.transpose(), "P must stay exactly symmetric");
}

#[test]
fn covariance_stays_bounded_when_excitation_stops_and_forgetting_tracks_a_change() {
    // A memory of 100 updates (1 s at 100 Hz).
    let cfg = RlsConfig {
        forgetting: 0.99,
        ..rls_config()
    };
    let data = filtered_samples(10, 10.0);
    let phi = params().to_vector();
    let mut rls = RecursiveLeastSquares::new(cfg, ParameterVector::zeros()).unwrap_or_else(|e| panic!("{e}"));
    for (y, w) in &data {
        rls.update(y, w).unwrap_or_else(|e| panic!("{e}"));
    }
    // The arm stops: only gravity columns are excited, at one pose, for 10⁵ updates.
    let still = data.last().map(|d| d.0).unwrap_or_else(RegressorMatrix::zeros);
    let mut parked = RegressorMatrix::zeros();
    for j in 9..12 {
        parked.set_column(j, &still.column(j));
    }
    let mut worst: f64 = 0.0;
    for _ in 0..100_000 {
        rls.update(&parked, &(parked * phi))
            .unwrap_or_else(|e| panic!("{e}"));
        worst = worst.max(rls.covariance().trace());
    }
    // Plain forgetting at 0.99 would have multiplied the unexcited part of P by e^1000.
    println!(
        "tr P without excitation: max {worst:.1} (bound {})",
        cfg.max_trace
    );
    assert!(worst <= cfg.max_trace * (1.0 + 1e-12), "{worst}");
    assert!(
        worst > 0.5 * cfg.max_trace,
        "forgetting must still act until near the bound: {worst}"
    );
    assert!((rls.estimate() - phi).norm() / phi.norm() < 1e-3);
    // A 1 kg tip payload changes φ; the forgetting lets the estimate follow.
    let new_phi = {
        let mut p = phi;
        let (l1, l2, l3) = (0.4, 0.36, 0.3);
        for (i, v) in [
            l1 * l1 + l2 * l2 + l3 * l3,
            l2 * l2 + l3 * l3,
            l3 * l3,
            l1 * l2,
            l1 * l3,
            l2 * l3,
        ]
        .into_iter()
        .enumerate()
        {
            p[i] += v;
        }
        p[9] += l1;
        p[10] += l2;
        p[11] += l3;
        p
    };
    for (y, _) in data.iter().chain(&data) {
        rls.update(y, &(y * new_phi)).unwrap_or_else(|e| panic!("{e}"));
    }
    let rel = (rls.estimate() - new_phi).norm() / new_phi.norm();
    println!("after a payload step, 2 × 9.5 s of motion at 100 Hz: ‖φ̂ − φ_new‖/‖φ_new‖ = {rel:.2e}");
    assert!(rel < 1e-2, "{rel:e}");
}

#[test]
fn recursive_least_squares_refuses_bad_input_and_bad_settings() {
    let mut rls =
        RecursiveLeastSquares::new(rls_config(), ParameterVector::zeros()).unwrap_or_else(|e| panic!("{e}"));
    let before = rls;
    let mut y = RegressorMatrix::repeat(1.0);
    y[(1, 3)] = f64::NAN;
    assert!(rls.update(&y, &Vector3::zeros()).is_err());
    assert!(rls
        .update(&RegressorMatrix::repeat(1e200), &Vector3::zeros())
        .is_err());
    assert_eq!(rls, before);
    let mut bad = rls_config();
    bad.forgetting = 1.5;
    assert!(RecursiveLeastSquares::new(bad, ParameterVector::zeros())
        .is_err_and(|e| e.field() == "rls.forgetting"));
    let mut bad = rls_config();
    bad.max_trace = 10.0;
    assert!(RecursiveLeastSquares::new(bad, ParameterVector::zeros())
        .is_err_and(|e| e.field() == "rls.initial_covariance"));
}

#[test]
fn conditioning_matches_the_svd_and_finds_what_a_motion_cannot_identify() {
    // Four samples stacked are a 12×12 A: compare with its SVD.
    let data = filtered_samples(700, 4.0);
    let mut info = InformationMatrix::default();
    let mut a = SMatrix::<f64, 12, 12>::zeros();
    for (i, (y, _)) in data.iter().take(4).enumerate() {
        info.add(y);
        a.fixed_rows_mut::<3>(3 * i).copy_from(y);
    }
    let c = info
        .analyse(1e-9, 1000)
        .unwrap_or_else(|| panic!("no convergence"));
    let mut svd: Vec<f64> = a.svd(false, false).singular_values.iter().copied().collect();
    svd.sort_by(|x, y| y.total_cmp(x));
    for (x, y) in c.singular_values.iter().zip(&svd) {
        assert!((x - y).abs() < 1e-6 * svd[0], "{x} vs {y}");
    }
    // A whole motion: every parameter identifiable in the vertical plane.
    let mut info = InformationMatrix::default();
    for (y, _) in &filtered_samples(10, 10.0) {
        info.add(y);
    }
    let c = info
        .analyse(1e-8, 1000)
        .unwrap_or_else(|| panic!("no convergence"));
    println!(
        "PD motion, 10 s: rank {}, cond {:.1}, scaled cond {:.1}",
        c.rank, c.condition_number, c.scaled_condition_number
    );
    assert_eq!(c.rank, 12);
    // In the horizontal plane the gravity columns vanish: rank 9, a₁..a₃ undetermined.
    let mut horizontal = geometry();
    horizontal.gravity = 0.0;
    let mut f = FilteredRegressor::new(horizontal, LAMBDA, 1e-3, TorqueInput::HeldOverLastPeriod)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut info = InformationMatrix::default();
    for (q, qd, tau) in simulate(1e-3, 1, 5.0) {
        f.update(&q, &qd, &tau).unwrap_or_else(|e| panic!("{e}"));
        info.add(f.regressor());
    }
    let c = info
        .analyse(1e-8, 1000)
        .unwrap_or_else(|| panic!("no convergence"));
    assert_eq!(c.rank, 9);
    assert!(c.scaled_condition_number.is_infinite());
    let gravity_part = c.weakest_direction.rows(9, 3).norm();
    assert!(gravity_part > 0.999, "{:?}", c.weakest_direction);
}

#[test]
fn composite_term_is_the_descent_direction_of_the_prediction_error() {
    let phi = params().to_vector();
    let kappa = 0.5;
    let data = filtered_samples(1, 5.0);
    let (y, w) = data.last().copied().unwrap_or_else(|| panic!("no data"));
    // On the simulated plant W[τ] = Y_f φ to the filter's O(T²): the term nearly vanishes at φ.
    let estimate = phi.map(|v| 0.7 * v + 0.05);
    let at_truth = prediction_error_term(&y, &w, &phi, kappa).norm();
    let away = prediction_error_term(&y, &w, &estimate, kappa).norm();
    assert!(at_truth < 1e-4 * away, "{at_truth:e} vs {away:e}");
    // The algebra, with W[τ] = Y_f φ exactly: φ̃ᵀ·term = −κ‖Y_f φ̃‖², the term that makes
    // V̇₂ negative.
    let w = y * phi;
    let tilde = estimate - phi;
    let term = prediction_error_term(&y, &w, &estimate, kappa);
    let claimed = -kappa * (y * tilde).norm_squared();
    assert!(
        (tilde.dot(&term) - claimed).abs() < 1e-9 * claimed.abs(),
        "{} vs {claimed}",
        tilde.dot(&term)
    );
    // It is −∇ of ½κ‖Y_f φ̂ − W[τ]‖² (central differences).
    let cost = |p: &ParameterVector<f64>| 0.5 * kappa * (y * p - w).norm_squared();
    for i in 0..12 {
        let mut e = ParameterVector::zeros();
        e[i] = 1e-6;
        let grad = (cost(&(estimate + e)) - cost(&(estimate - e))) / 2e-6;
        assert!(
            (grad + term[i]).abs() < 1e-5 * (1.0 + grad.abs()),
            "{i}: {grad} vs {}",
            term[i]
        );
    }
    // Used alone as the update φ̂̇ = Γ·term along the motion (Euler at 1 ms, W[τ] from the
    // filter), ½φ̃ᵀΓ⁻¹φ̃ falls at every step (as fast as the weakest excited direction allows).
    let gamma = ParameterVector::repeat(1.0);
    let kappa = 0.3;
    let v = |p: &ParameterVector<f64>| 0.5 * (p - phi).component_div(&gamma).dot(&(p - phi));
    let mut est = ParameterVector::zeros();
    let (start, mut last) = (v(&est), v(&est));
    for (y, w) in &data {
        est += gamma.component_mul(&prediction_error_term(y, w, &est, kappa)) * 1e-3;
        let now = v(&est);
        assert!(now <= last, "{now} > {last}");
        last = now;
    }
    println!("gradient flow, 4.5 s: ½φ̃ᵀΓ⁻¹φ̃ {start:.3} → {last:.3e}");
    assert!(last < 0.8 * start);
}

#[test]
fn fourier_trajectory_starts_at_rest_and_has_consistent_derivatives() {
    let mut f = FourierTrajectory {
        center: [0.54, 0.5],
        base_frequency: 0.6,
        sine: [[0.0; 2]; HARMONICS],
        cosine: [[0.0; 2]; HARMONICS],
        ramp_rate: 0.3,
    };
    for n in 0..HARMONICS {
        f.sine[n] = [0.03 / (n + 1) as f64, -0.02 * n as f64];
        f.cosine[n] = [0.01 * n as f64, 0.025 / (n + 1) as f64];
    }
    let s0 = f.sample(0.0);
    assert_eq!(s0.position, nalgebra::Vector2::new(0.54, 0.5));
    assert_eq!(s0.velocity.norm() + s0.acceleration.norm(), 0.0);
    let h = 1e-5;
    for i in 0..300 {
        let t = 0.05 * i as f64;
        let (a, b, c) = (f.sample(t - h), f.sample(t), f.sample(t + h));
        let v = (c.position - a.position) / (2.0 * h);
        let acc = (c.velocity - a.velocity) / (2.0 * h);
        assert!((v - b.velocity).norm() < 1e-8, "t = {t}");
        assert!((acc - b.acceleration).norm() < 1e-7, "t = {t}");
    }
    // Periodic once the ramp has risen.
    let period = std::f64::consts::TAU / 0.6;
    let (p, q) = (f.sample(40.0), f.sample(40.0 + period));
    assert!((p.position - q.position).norm() < 1e-12);
    // And the same through the run-time enum.
    assert_eq!(AnyTrajectory::Fourier(f).sample(3.3), f.sample(3.3));
    // In f32 (the firmware's type) over a 60 s run: the phase ωt and the harmonic recurrence
    // stay accurate to far below an encoder count at the tip (0.1 mm).
    let g = FourierTrajectory::<f32> {
        center: f.center.map(|v| v as f32),
        base_frequency: 0.6,
        sine: f.sine.map(|p| p.map(|v| v as f32)),
        cosine: f.cosine.map(|p| p.map(|v| v as f32)),
        ramp_rate: 0.3,
    };
    let (mut dp, mut dv, mut da) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..=60_000 {
        let t = i as f64 * 1e-3;
        let (a, b) = (f.sample(t), g.sample(t as f32));
        dp = dp.max((a.position - b.position.map(f64::from)).norm());
        dv = dv.max((a.velocity - b.velocity.map(f64::from)).norm());
        da = da.max((a.acceleration - b.acceleration.map(f64::from)).norm());
    }
    println!("Fourier x_d, f32 against f64 over 60 s: {dp:.1e} m, {dv:.1e} m/s, {da:.1e} m/s²");
    assert!(dp < 1e-5 && dv < 1e-4 && da < 1e-3, "{dp:e} {dv:e} {da:e}");
}
