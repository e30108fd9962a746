//! Composite adaptation against mathematics and physics: the per-tick filter equals the
//! reference 3×12 filtered regressor, the sampled step is the formula, the Lyapunov identity
//! V̇₂ = −eᵀαe − rᵀK_r r − k_s y_s² − κ‖Y_fφ̃‖² along the exact continuous closed loop (which a
//! wrong sign of the prediction term breaks), and convergence of φ̂ on exciting motion.

mod common;

use common::*;
use controller_core::identification::compact_filter::CompactFilter;
use controller_core::identification::composite::prediction_error_term;
use controller_core::identification::filtered_regressor::{FilterState, FilteredRegressor, TorqueInput};
use controller_core::identification::momentum_regressor::RegressorMatrix;
use controller_core::model::dynamics::inertia;
use controller_core::model::trig::JointTrig;
use controller_core::*;
use nalgebra::{SMatrix, SVector, Vector3};
use proptest::prelude::*;

const LAMBDA: f64 = 2.0;
const KAPPA: f64 = 0.1;

fn composite_config() -> CompositeConfig<f64> {
    CompositeConfig {
        filter_bandwidth: LAMBDA,
        prediction_weight: KAPPA,
        least_squares_gain: None,
        background_ticks: None,
    }
}

/// The paper's controller (set 2 or set 1) with composite adaptation, wide torque limits.
fn composite_spec(null_space: NullSpaceChoice<f64>, period: f64) -> ControllerSpec<f64> {
    let mut s = ControllerSpec::paper_adaptive(period);
    s.model = ModelKnowledge::Composite {
        adaptation: AdaptationConfig::paper(),
        prediction: composite_config(),
    };
    s.null_space = null_space;
    s.config.torque_limit = [1e9; 3];
    s
}

#[test]
fn per_tick_filter_equals_the_reference_filtered_regressor_along_the_plant() {
    // Closed loop at 5 kHz (plain adaptive law, exciting trajectory). The compact filter's
    // signals move every second tick: its Y_f on those ticks is the 3×12 filter's at period
    // 2T fed the same ticks; its W[τ] moves every tick: the 3×12 filter's at period T fed the
    // torque held over the period that just ended.
    let period = 2e-4;
    let mut ctl = AnyController::new({
        let mut s = ControllerSpec::paper_adaptive(period);
        s.null_space = NullSpaceChoice::None;
        s
    })
    .expect("valid");
    let trajectory = exciting();
    let mut compact = CompactFilter::<f64>::new(9.81, LAMBDA, period).expect("valid");
    let mut compact32 = CompactFilter::<f32>::new(9.81, LAMBDA as f32, period as f32).expect("valid");
    let reference = |p: f64| {
        FilteredRegressor::new(geometry(), LAMBDA, p, TorqueInput::HeldOverLastPeriod).expect("valid")
    };
    let (mut per_tick, mut per_filter_tick) = (reference(period), reference(2.0 * period));
    let mut x = SVector::<f64, 6>::from([EXCITE_START[0], EXCITE_START[1], EXCITE_START[2], 0.0, 0.0, 0.0]);
    let mut held = Vector3::zeros();
    let (mut worst, mut worst32, mut scale, mut identity) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    // The filter starts at rest (W[x] = x), so W[τ] − Y_f φ starts at τ₀ − Y_q φ = ṗ(0) and, in
    // continuous time, decays exactly as e^{−λt}; what is left after removing that is the
    // discretisation's.
    let (mut start_mismatch, mut start_norm) = (Vector3::zeros(), 0.0f64);
    for k in 0..50_000 {
        let t = k as f64 * period;
        let (q, qd) = split(&x);
        let tau = ctl.step_at(&q, &qd, t, &trajectory).expect("step").torque;
        assert_eq!(compact.is_filter_tick(), k % 2 == 0);
        compact.stage(&JointTrig::new(&q), &qd, &tau);
        compact32.stage(
            &JointTrig::new(&q.map(|v| v as f32)),
            &qd.map(|v| v as f32),
            &tau.map(|v| v as f32),
        );
        // The reference takes τₖ₋₁ with each tick and starts W[τ] at the torque given with
        // its first sample: τ₀, as the compact filter does (it takes τₖ).
        per_tick
            .update(&q, &qd, if k == 0 { &tau } else { &held })
            .expect("finite");
        if k % 2 == 0 {
            per_filter_tick.update(&q, &qd, &tau).expect("finite");
            let (s, s32) = (compact.latest(), compact32.latest());
            let y = per_filter_tick.regressor();
            scale = scale.max(y.amax());
            worst = worst.max((s.regressor.matrix() - y).amax());
            worst = worst.max((s.torque - per_tick.filtered_torque()).amax());
            worst32 = worst32.max((s32.regressor.matrix().map(f64::from) - y).amax());
            let mismatch = s.torque - s.regressor.times(&params().to_vector());
            if k == 0 {
                (start_mismatch, start_norm) = (mismatch, mismatch.norm());
            }
            identity = identity.max((mismatch - start_mismatch * (-LAMBDA * t).exp()).norm());
        }
        compact.commit();
        compact32.commit();
        held = tau;
        x = rk4(&|_t, s: &SVector<f64, 6>| plant_rhs(s, &tau), t, &x, period);
    }
    println!(
        "compact vs 3×12 filter: max |ΔY_f|, |ΔW[τ]| = {worst:.2e} (max |Y_f| = {scale:.1}); f32: {worst32:.2e}; \
         ‖W[τ] − Y_f φ‖ at the start {start_norm:.2e} N·m, max ‖W[τ] − Y_f φ − e^(−λt)(W[τ] − Y_f φ)(0)‖ = \
         {identity:.2e} N·m"
    );
    assert!(worst < 1e-11 * scale, "{worst:e}");
    assert!(worst32 < 1e-4 * scale, "{worst32:e}");
    assert!(scale > 1.0, "the motion must excite the filter: {scale}");
    assert!(start_norm > 1.0, "the start must test the decay: {start_norm}");
    // The O((2T)²) of the first-order hold.
    assert!(identity < 1e-4, "{identity:e}");
}

#[test]
fn compact_regressor_products_are_the_matrix_products() {
    let mut f = CompactFilter::<f64>::new(9.81, 3.0, 1e-3).expect("valid");
    let phi = params().to_vector();
    let e = Vector3::new(0.7, -1.3, 2.1);
    for i in 0..50 {
        let a = i as f64;
        let q = Vector3::new((0.7 * a).sin() * 2.0, (1.3 * a).cos() * 2.0, (0.4 * a).sin());
        let qd = Vector3::new((2.1 * a).cos(), (0.3 * a).sin() * 2.0, (1.7 * a).cos());
        f.stage(&JointTrig::new(&q), &qd, &Vector3::new(1.0, 2.0, 3.0));
        let s = f.latest();
        let y = s.regressor.matrix();
        assert!((s.regressor.times(&phi) - y * phi).amax() < 1e-12);
        assert!((s.regressor.transpose_times(&e) - y.transpose() * e).amax() < 1e-12);
        f.commit();
    }
}

#[test]
fn sampled_step_is_the_composite_formula_once_the_filter_has_settled() {
    // On a prediction tick k (odd) of a settled filter
    // φ̂ₖ₊₁ = φ̂ₖ + T_sΓ(Yᵀr + 2·prediction_error_term(Y_f, W[τ], φ̂ₖ, κ)) with Y_f, W[τ] of tick
    // k − 1 from the reference 3×12 filters (as in the test above); on every other tick the
    // plain update φ̂ₖ₊₁ = φ̂ₖ + T_sΓYᵀr.
    let period = 1e-3;
    let mut ctl = AnyController::new(composite_spec(asymptotic(), period)).expect("valid");
    let gamma = AdaptationConfig::<f64>::paper().gamma;
    let reference = |p: f64| {
        FilteredRegressor::new(geometry(), LAMBDA, p, TorqueInput::HeldOverLastPeriod).expect("valid")
    };
    let (mut per_tick, mut per_filter_tick) = (reference(period), reference(2.0 * period));
    let circle = Circle::paper();
    let mut x = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.0, 0.0, 0.0]);
    let mut held = Vector3::zeros();
    let mut last = (RegressorMatrix::zeros(), Vector3::zeros());
    let settle = (7.0 / (LAMBDA * period)).ceil() as usize;
    let mut checked = 0;
    let mut largest_term: f64 = 0.0;
    for k in 0..settle + 400 {
        let t = k as f64 * period;
        let (q, qd) = split(&x);
        let phi = *ctl.parameters();
        let desired = circle.sample(t);
        let ev = ctl.evaluate_with(&phi, &q, &qd, &desired).expect("evaluates");
        let tau = ctl.step(&q, &qd, &desired).expect("step").torque;
        assert_eq!(
            ctl.composite().map(|c| c.filter().settled()),
            Some(k + 1 >= settle)
        );
        per_tick
            .update(&q, &qd, if k == 0 { &tau } else { &held })
            .expect("finite");
        let plain = gamma.component_mul(&ev.regressor.transpose_times(&ev.filtered_error));
        let expected = if k >= settle && k % 2 == 1 {
            let term = prediction_error_term(&last.0, &last.1, &phi, KAPPA) * 2.0;
            largest_term = largest_term.max((gamma.component_mul(&term) * period).amax());
            checked += 1;
            phi + (plain + gamma.component_mul(&term)) * period
        } else {
            phi + plain * period
        };
        if k % 2 == 0 {
            per_filter_tick.update(&q, &qd, &tau).expect("finite");
            last = (*per_filter_tick.regressor(), *per_tick.filtered_torque());
        }
        let d = (ctl.parameters() - expected).amax();
        assert!(d <= 1e-12 * (1.0 + expected.amax()), "tick {k}: {d:e}");
        held = tau;
        x = rk4(&|_t, s: &SVector<f64, 6>| plant_rhs(s, &tau), t, &x, period);
    }
    assert!(checked >= 200);
    // The term moves φ̂ by far more than the tolerance: the check sees it.
    assert!(
        largest_term > 1e-5,
        "the prediction term must matter here: {largest_term}"
    );
}

/// The composite closed loop in continuous time: y = [θ, θ̇, φ̂, Z (column-major), W[τ]].
type State = SVector<f64, 57>;

fn pack(x: &SVector<f64, 6>, phi: &ParameterVector<f64>, s: &FilterState<f64>) -> State {
    let mut y = State::zeros();
    y.fixed_rows_mut::<6>(0).copy_from(x);
    y.fixed_rows_mut::<12>(6).copy_from(phi);
    y.fixed_rows_mut::<36>(18)
        .copy_from_slice(s.regressor_state.as_slice());
    y.fixed_rows_mut::<3>(54).copy_from(&s.torque);
    y
}

fn unpack(y: &State) -> (SVector<f64, 6>, ParameterVector<f64>, FilterState<f64>) {
    (
        y.fixed_rows::<6>(0).into_owned(),
        y.fixed_rows::<12>(6).into_owned(),
        FilterState {
            regressor_state: RegressorMatrix::from_column_slice(y.fixed_rows::<36>(18).as_slice()),
            torque: y.fixed_rows::<3>(54).into_owned(),
        },
    )
}

/// dy/dt of the composite closed loop with the true plant; `sign` multiplies the prediction
/// part of φ̂̇ (1 for the law, −1 for the wrong sign the test must catch).
fn closed_loop(ctl: &AnyController<f64>, t: f64, y: &State, sign: f64) -> State {
    let (x, phi, s) = unpack(y);
    let (q, qd) = split(&x);
    let ev = ctl
        .evaluate_with(&phi, &q, &qd, &Circle::paper().sample(t))
        .expect("evaluates");
    let rate = ctl.parameter_rate(&ev) + ctl.prediction_rate(&s, &q, &qd, &phi) * sign;
    let filter = s.rates(&geometry(), LAMBDA, &q, &qd, &ev.torque);
    pack(&plant_rhs(&x, &ev.torque), &rate, &filter)
}

/// V₂ = ½eᵀe + ½rᵀMr + ½y_s² + ½φ̃ᵀΓ⁻¹φ̃, and the claimed V̇₂.
fn lyapunov(ctl: &AnyController<f64>, y: &State, t: f64) -> (f64, f64) {
    let (x, phi, s) = unpack(y);
    let (q, qd) = split(&x);
    let ev = ctl
        .evaluate_with(&phi, &q, &qd, &Circle::paper().sample(t))
        .expect("evaluates");
    let m = inertia(&params(), &JointTrig::new(&q));
    let (e, r, ys) = (ev.task_error, ev.filtered_error, ev.reference.subtask_value);
    let gamma = AdaptationConfig::<f64>::paper().gamma;
    let tilde = phi - params().to_vector();
    let v = 0.5 * e.dot(&e)
        + 0.5 * r.dot(&(m * r))
        + 0.5 * ys * ys
        + 0.5 * tilde.component_div(&gamma).dot(&tilde);
    let y_f = s.regressor(&geometry(), LAMBDA, &q, &qd);
    let k_s = ctl.config().gains.k_s;
    let claimed = -10.0 * e.dot(&e) - 20.0 * r.dot(&r) - k_s * ys * ys - KAPPA * (y_f * tilde).norm_squared();
    (v, claimed)
}

/// dV₂/dt by central differences of V₂ along the integrated closed loop (h and h/2,
/// Richardson-extrapolated), at state y and time t.
fn v_dot(ctl: &AnyController<f64>, y: &State, t: f64, sign: f64) -> f64 {
    let rhs = |t: f64, y: &State| closed_loop(ctl, t, y, sign);
    let diff = |h: f64| {
        let fwd = rk4(&rhs, t, y, h);
        let bwd = rk4(&rhs, t, y, -h);
        (lyapunov(ctl, &fwd, t + h).0 - lyapunov(ctl, &bwd, t - h).0) / (2.0 * h)
    };
    // Smaller than closed_loop.rs's 2e-6: with φ̂ ≠ φ the loop is stiffer still (checked: the
    // extrapolated difference converges to the identity as h shrinks).
    let h = 5e-7;
    (4.0 * diff(h / 2.0) - diff(h)) / 3.0
}

/// A consistent closed-loop state: θ, θ̇, φ̂ and the filter's Z as given, W[τ] = Y_f φ (what
/// the filter holds once its start-up has decayed; the identity is then invariant).
fn consistent(
    q: Vector3<f64>,
    qd: Vector3<f64>,
    phi: ParameterVector<f64>,
    z_at: (Vector3<f64>, Vector3<f64>),
) -> State {
    let mut s = FilterState::start(&geometry(), LAMBDA, &z_at.0, &z_at.1, &Vector3::zeros());
    s.torque = s.regressor(&geometry(), LAMBDA, &q, &qd) * params().to_vector();
    let x = SVector::<f64, 6>::from([q.x, q.y, q.z, qd.x, qd.y, qd.z]);
    pack(&x, &phi, &s)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn composite_closed_loop_satisfies_the_lyapunov_identity(
        q in (-3.0..3.0f64, 0.2..2.9f64, 0.2..2.9f64), qd in (-1.5..1.5f64, -1.5..1.5f64, -1.5..1.5f64),
        zq in (-3.0..3.0f64, 0.2..2.9f64, 0.2..2.9f64), zqd in (-1.5..1.5f64, -1.5..1.5f64, -1.5..1.5f64),
        scale in proptest::collection::vec(0.0..2.0f64, 12), t in 0.0..50.0f64,
        law in prop_oneof![Just(NullSpaceChoice::None), Just(asymptotic())]) {
        let ctl = AnyController::new(composite_spec(law, 1e-4)).expect("valid");
        let phi = params().to_vector().component_mul(&ParameterVector::from_column_slice(&scale));
        let y = consistent(
            Vector3::new(q.0, q.1, q.2), Vector3::new(qd.0, qd.1, qd.2), phi,
            (Vector3::new(zq.0, zq.1, zq.2), Vector3::new(zqd.0, zqd.1, zqd.2)),
        );
        let (x, _, _) = unpack(&y);
        let (qv, qdv) = split(&x);
        let ev = ctl.evaluate_with(&phi, &qv, &qdv, &Circle::paper().sample(t)).expect("evaluates");
        prop_assume!(!ev.flags().singular && !ev.flags().subtask_degenerate);
        let (_, claimed) = lyapunov(&ctl, &y, t);
        // As in tests/closed_loop.rs: where |V̇| is huge (near a degenerate sub-task, with φ̂
        // far from φ) the loop is so stiff that the ±h difference loses digits (seen: 10⁻⁵
        // relative at |V̇| ~ 2·10⁵, converging to the identity as h shrinks).
        prop_assume!(claimed.abs() < 1e5);
        let measured = v_dot(&ctl, &y, t, 1.0);
        prop_assert!(claimed <= 0.0);
        prop_assert!((measured - claimed).abs() < 1e-6 * (1.0 + claimed.abs()),
            "dV₂/dt = {measured}, −eᵀαe − rᵀK_r r − k_s y_s² − κ‖Y_fφ̃‖² = {claimed}");
    }
}

/// The state both wrong-sign tests use: r = 0 (θ̇ = r_a, which depends on θ and t only),
/// y_s = 0, φ̂ = φ/2, a consistent filter.
struct WrongSignState {
    q: Vector3<f64>,
    qd: Vector3<f64>,
    t: f64,
    phi: ParameterVector<f64>,
    state: State,
}

fn wrong_sign_state(ctl: &AnyController<f64>) -> WrongSignState {
    let (q, t) = (Vector3::new(0.1, 1.0, 1.5), 3.0);
    let phi = params().to_vector() * 0.5;
    let qd = ctl
        .evaluate_with(&phi, &q, &Vector3::zeros(), &Circle::paper().sample(t))
        .expect("evaluates")
        .reference
        .velocity;
    let state = consistent(
        q,
        qd,
        phi,
        (Vector3::new(-0.4, 1.1, 0.9), Vector3::new(0.8, -0.5, 0.2)),
    );
    WrongSignState { q, qd, t, phi, state }
}

#[test]
fn lyapunov_identity_fails_for_the_wrong_sign_of_the_prediction_term() {
    // The identity above must be able to fail: with +κY_fᵀ(Y_fφ̂ − W[τ]) the loop gains
    // 2κ‖Y_fφ̃‖² over the claim. At a state with r = 0 (θ̇ = r_a, which depends on θ and t
    // only) and y_s = 0 the claim is −eᵀαe − κ‖Y_fφ̃‖², and the wrong sign makes V₂ grow.
    let ctl = AnyController::new(composite_spec(asymptotic(), 1e-4)).expect("valid");
    let WrongSignState {
        q,
        qd,
        t,
        phi,
        state: y,
    } = wrong_sign_state(&ctl);
    let (_, claimed) = lyapunov(&ctl, &y, t);
    let (_, _, s) = unpack(&y);
    let y_f = s.regressor(&geometry(), LAMBDA, &q, &qd);
    let prediction = KAPPA * (y_f * (phi - params().to_vector())).norm_squared();
    let right = v_dot(&ctl, &y, t, 1.0);
    let wrong = v_dot(&ctl, &y, t, -1.0);
    println!("V̇₂ claimed {claimed:.4}, law {right:.4}, wrong sign {wrong:.4}; κ‖Y_fφ̃‖² = {prediction:.4}");
    assert!((right - claimed).abs() < 1e-6 * (1.0 + claimed.abs()));
    assert!(
        prediction > 1.0,
        "the state must make the term count: {prediction}"
    );
    assert!(
        (wrong - (claimed + 2.0 * prediction)).abs() < 1e-6 * (1.0 + wrong.abs()),
        "{wrong}"
    );
    assert!(wrong > 0.0, "with the wrong sign V₂ grows here: {wrong}");
}

/// The exciting trajectory's closed loop at 5 kHz (plain law, no sub-task, τ within ±100 N·m)
/// from rest at its start: `visit(k, t, θ, θ̇, τ, controller)` after every step.
fn run_exciting(
    spec: ControllerSpec<f64>,
    seconds: usize,
    mut visit: impl FnMut(usize, f64, &Vector3<f64>, &Vector3<f64>, &Vector3<f64>, &AnyController<f64>),
) {
    let period = spec.config.sample_period;
    let mut ctl = AnyController::new(spec).expect("valid");
    let trajectory = exciting();
    let mut x = SVector::<f64, 6>::from([EXCITE_START[0], EXCITE_START[1], EXCITE_START[2], 0.0, 0.0, 0.0]);
    let ticks = (seconds as f64 / period).round() as usize;
    for k in 0..ticks {
        let t = k as f64 * period;
        let (q, qd) = split(&x);
        let tau = ctl.step_at(&q, &qd, t, &trajectory).expect("step").torque;
        visit(k, t, &q, &qd, &tau, &ctl);
        x = rk4(&|_t, s: &SVector<f64, 6>| plant_rhs(s, &tau), t, &x, period);
    }
}

const EXCITE_PERIOD: f64 = 2e-4;

fn exciting_spec(model: ModelKnowledge<f64>) -> ControllerSpec<f64> {
    let mut s = ControllerSpec::paper_adaptive(EXCITE_PERIOD);
    s.null_space = NullSpaceChoice::None;
    s.config.torque_limit = [100.0; 3];
    s.model = model;
    s
}

/// Γᵢ = max(Γ_paper,ᵢ, c / mean(‖Y_f column i‖²)): the paper's gains raised where the
/// prediction error alone would move a parameter slowly. The mean is over 4 to 20 s of the
/// plain law on the exciting trajectory (the motion barely depends on φ̂: it tracks).
fn normalised_gamma(c: f64) -> ParameterVector<f64> {
    let mut filter = CompactFilter::<f64>::new(9.81, LAMBDA, EXCITE_PERIOD).expect("valid");
    let (mut sum, mut n) = (ParameterVector::<f64>::zeros(), 0.0);
    run_exciting(
        exciting_spec(ModelKnowledge::Adaptive(AdaptationConfig::paper())),
        20,
        |k, t, q, qd, tau, _| {
            filter.stage(&JointTrig::new(q), qd, tau);
            if k % 2 == 0 && t > 4.0 {
                let y = filter.latest().regressor.matrix();
                sum += y.transpose().map(|v| v * v) * Vector3::repeat(1.0);
                n += 1.0;
            }
            filter.commit();
        },
    );
    let paper = AdaptationConfig::<f64>::paper().gamma;
    paper.sup(&(sum / n).map(|d| c / d))
}

/// ‖φ̂ − φ‖/‖φ‖ at the end of every second on the exciting trajectory, noise-free, with gains Γ
/// and (if given) composite adaptation of weight κ.
fn convergence(gamma: ParameterVector<f64>, kappa: Option<f64>, seconds: usize) -> Vec<f64> {
    let mut adaptation = AdaptationConfig::paper();
    adaptation.gamma = gamma;
    let model = match kappa {
        Some(k) => ModelKnowledge::Composite {
            adaptation,
            prediction: CompositeConfig {
                filter_bandwidth: LAMBDA,
                prediction_weight: k,
                least_squares_gain: None,
                background_ticks: None,
            },
        },
        None => ModelKnowledge::Adaptive(adaptation),
    };
    let truth = params().to_vector();
    let per_second = (1.0 / EXCITE_PERIOD).round() as usize;
    let mut out = Vec::new();
    run_exciting(exciting_spec(model), seconds, |k, _, _, _, _, ctl| {
        if (k + 1) % per_second == 0 {
            out.push((ctl.parameters() - truth).norm() / truth.norm());
        }
    });
    out
}

#[test]
fn composite_estimate_converges_on_exciting_motion_where_the_plain_one_does_not() {
    // The target: ‖φ̂ − φ‖/‖φ‖ < 5 % within 30 s on the exciting trajectory. The same
    // gains with the prediction term dropped (the plain law) must not get there: the tracking
    // error alone does not carry the information.
    let gamma = normalised_gamma(5.0);
    let composite = convergence(gamma, Some(1.0), 40);
    let plain = convergence(gamma, None, 40);
    let paper = convergence(AdaptationConfig::paper().gamma, None, 40);
    let show = |v: &[f64]| {
        [5, 10, 20, 30, 40]
            .map(|s| format!("{s} s {:.4}", v[s - 1]))
            .join(", ")
    };
    println!("Γ = {:.3e}", gamma.transpose());
    println!("‖φ̂ − φ‖/‖φ‖ composite (κ = 1): {}", show(&composite));
    println!("‖φ̂ − φ‖/‖φ‖ plain, same Γ:     {}", show(&plain));
    println!("‖φ̂ − φ‖/‖φ‖ plain, paper's Γ:  {}", show(&paper));
    let first = composite.iter().position(|&e| e < 0.05).expect("reaches 5 %");
    println!("below 5 % from {} s on", first + 1);
    assert!(first < 30, "{composite:?}");
    assert!(
        composite[first..].iter().all(|&e| e < 0.05),
        "stays below 5 %: {composite:?}"
    );
    assert!(plain[29] > 0.2 && paper[29] > 0.2, "{plain:?} {paper:?}");
}

// ---- Composite adaptation with the least-squares gain -------------------------------------

/// The least-squares gain's settings of the committed scenarios (`composite-set2`,
/// `excite-composite`) in the per-tick form (`Composite`: these tests are about it; the
/// scenarios' split form is `tests/split_composite.rs`'s).
fn least_squares_model<T: controller_core::scalar::Real>() -> ModelKnowledge<T> {
    ModelKnowledge::Composite {
        adaptation: AdaptationConfig::composite_prior(),
        prediction: CompositeConfig {
            background_ticks: None,
            ..CompositeConfig::least_squares()
        },
    }
}

/// y = [θ, θ̇, φ̂, Z, W[τ], P (column-major)]: the closed loop of the gain form in continuous time.
type LsState = SVector<f64, 201>;

fn ls_pack(base: &State, p: &SMatrix<f64, 12, 12>) -> LsState {
    let mut y = LsState::zeros();
    y.fixed_rows_mut::<57>(0).copy_from(base);
    y.fixed_rows_mut::<144>(57).copy_from_slice(p.as_slice());
    y
}

fn ls_unpack(y: &LsState) -> (State, SMatrix<f64, 12, 12>) {
    (
        y.fixed_rows::<57>(0).into_owned(),
        SMatrix::<f64, 12, 12>::from_column_slice(y.fixed_rows::<144>(57).as_slice()),
    )
}

/// dy/dt with φ̂̇ = P(Yᵀr − κY_fᵀ(Y_fφ̂ − W[τ])) and Ṗ = μP − κPY_fᵀY_fP (that is,
/// d(P⁻¹)/dt = −μP⁻¹ + κY_fᵀY_f) at a constant forgetting rate μ.
fn ls_closed_loop(ctl: &AnyController<f64>, t: f64, y: &LsState, mu: f64) -> LsState {
    let (base, p) = ls_unpack(y);
    let (x, phi, s) = unpack(&base);
    let (q, qd) = split(&x);
    let ev = ctl
        .evaluate_with(&phi, &q, &qd, &Circle::paper().sample(t))
        .expect("evaluates");
    let y_f = s.regressor(&geometry(), LAMBDA, &q, &qd);
    let error = y_f * phi - s.torque;
    let tracking = ev.regressor.transpose_times(&ev.filtered_error);
    let rate = p * (tracking - y_f.transpose() * error * KAPPA);
    let p_rate = p * mu - p * y_f.transpose() * y_f * p * KAPPA;
    let filter = s.rates(&geometry(), LAMBDA, &q, &qd, &ev.torque);
    ls_pack(&pack(&plant_rhs(&x, &ev.torque), &rate, &filter), &p_rate)
}

/// V₂ = ½eᵀe + ½rᵀMr + ½y_s² + ½φ̃ᵀP⁻¹φ̃, and the claimed
/// V̇₂ = −eᵀαe − rᵀK_r r − k_s y_s² − ½κ‖Y_fφ̃‖² − ½μφ̃ᵀP⁻¹φ̃.
fn ls_lyapunov(ctl: &AnyController<f64>, y: &LsState, t: f64, mu: f64) -> (f64, f64) {
    let (base, p) = ls_unpack(y);
    let (x, phi, s) = unpack(&base);
    let (q, qd) = split(&x);
    let ev = ctl
        .evaluate_with(&phi, &q, &qd, &Circle::paper().sample(t))
        .expect("evaluates");
    let m = inertia(&params(), &JointTrig::new(&q));
    let (e, r, ys) = (ev.task_error, ev.filtered_error, ev.reference.subtask_value);
    let tilde = phi - params().to_vector();
    let information = p.try_inverse().expect("P is positive definite");
    let weighted = tilde.dot(&(information * tilde));
    let v = 0.5 * e.dot(&e) + 0.5 * r.dot(&(m * r)) + 0.5 * ys * ys + 0.5 * weighted;
    let y_f = s.regressor(&geometry(), LAMBDA, &q, &qd);
    let k_s = ctl.config().gains.k_s;
    let claimed = -10.0 * e.dot(&e)
        - 20.0 * r.dot(&r)
        - k_s * ys * ys
        - 0.5 * KAPPA * (y_f * tilde).norm_squared()
        - 0.5 * mu * weighted;
    (v, claimed)
}

fn ls_v_dot(ctl: &AnyController<f64>, y: &LsState, t: f64, mu: f64) -> f64 {
    let rhs = |t: f64, y: &LsState| ls_closed_loop(ctl, t, y, mu);
    let diff = |h: f64| {
        let fwd = rk4(&rhs, t, y, h);
        let bwd = rk4(&rhs, t, y, -h);
        (ls_lyapunov(ctl, &fwd, t + h, mu).0 - ls_lyapunov(ctl, &bwd, t - h, mu).0) / (2.0 * h)
    };
    let h = 5e-7;
    (4.0 * diff(h / 2.0) - diff(h)) / 3.0
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(60))]

    #[test]
    fn least_squares_gain_closed_loop_satisfies_its_lyapunov_identity(
        q in (-3.0..3.0f64, 0.2..2.9f64, 0.2..2.9f64), qd in (-1.5..1.5f64, -1.5..1.5f64, -1.5..1.5f64),
        zq in (-3.0..3.0f64, 0.2..2.9f64, 0.2..2.9f64), zqd in (-1.5..1.5f64, -1.5..1.5f64, -1.5..1.5f64),
        scale in proptest::collection::vec(0.0..2.0f64, 12),
        factor in proptest::collection::vec(-1.0..1.0f64, 144),
        mu in 0.0..1.0f64, t in 0.0..50.0f64,
        law in prop_oneof![Just(NullSpaceChoice::None), Just(asymptotic())]) {
        // The README's claim for the gain form, V₂ = V₁ + ½φ̃ᵀP⁻¹φ̃, along the exact loop; P a
        // random symmetric positive definite matrix (AAᵀ + 0.05·I, A with entries in ±1).
        let ctl = AnyController::new(composite_spec(law, 1e-4)).expect("valid");
        let phi = params().to_vector().component_mul(&ParameterVector::from_column_slice(&scale));
        let base = consistent(
            Vector3::new(q.0, q.1, q.2), Vector3::new(qd.0, qd.1, qd.2), phi,
            (Vector3::new(zq.0, zq.1, zq.2), Vector3::new(zqd.0, zqd.1, zqd.2)),
        );
        let a = SMatrix::<f64, 12, 12>::from_column_slice(&factor);
        let p = a * a.transpose() + SMatrix::<f64, 12, 12>::identity() * 0.05;
        let y = ls_pack(&base, &p);
        let (x, _, _) = unpack(&base);
        let (qv, qdv) = split(&x);
        let ev = ctl.evaluate_with(&phi, &qv, &qdv, &Circle::paper().sample(t)).expect("evaluates");
        prop_assume!(!ev.flags().singular && !ev.flags().subtask_degenerate);
        let (_, claimed) = ls_lyapunov(&ctl, &y, t, mu);
        prop_assume!(claimed.abs() < 1e5);
        let measured = ls_v_dot(&ctl, &y, t, mu);
        prop_assert!(claimed <= 0.0);
        prop_assert!((measured - claimed).abs() < 1e-6 * (1.0 + claimed.abs()),
            "dV₂/dt = {measured}, claimed {claimed}");
    }
}

#[test]
fn least_squares_gain_lyapunov_identity_fails_for_the_wrong_sign_of_the_prediction_term() {
    // The identity must be able to fail: with φ̂̇ = P(Yᵀr + κY_fᵀ(Y_fφ̂ − W[τ])) V̇₂ gains
    // 2κ‖Y_fφ̃‖² over the claim, and here V₂ grows.
    let ctl = AnyController::new(composite_spec(asymptotic(), 1e-4)).expect("valid");
    let WrongSignState {
        q,
        qd,
        t,
        phi,
        state: base,
    } = wrong_sign_state(&ctl);
    let p = SMatrix::<f64, 12, 12>::from_diagonal(&AdaptationConfig::<f64>::paper().gamma);
    let (mu, y) = (0.5, ls_pack(&base, &p));
    let (_, claimed) = ls_lyapunov(&ctl, &y, t, mu);
    let right = ls_v_dot(&ctl, &y, t, mu);
    let flipped = |t: f64, y: &LsState| {
        let mut d = ls_closed_loop(&ctl, t, y, mu);
        let (base, p) = ls_unpack(y);
        let (x, phi, s) = unpack(&base);
        let (q, qd) = split(&x);
        let y_f = s.regressor(&geometry(), LAMBDA, &q, &qd);
        let twice = p * y_f.transpose() * (y_f * phi - s.torque) * (2.0 * KAPPA);
        let rate = d.fixed_rows::<12>(6) + twice;
        d.fixed_rows_mut::<12>(6).copy_from(&rate);
        d
    };
    let diff = |h: f64| {
        let fwd = rk4(&flipped, t, &y, h);
        let bwd = rk4(&flipped, t, &y, -h);
        (ls_lyapunov(&ctl, &fwd, t + h, mu).0 - ls_lyapunov(&ctl, &bwd, t - h, mu).0) / (2.0 * h)
    };
    let wrong = (4.0 * diff(2.5e-7) - diff(5e-7)) / 3.0;
    let (_, _, s) = unpack(&base);
    let y_f = s.regressor(&geometry(), LAMBDA, &q, &qd);
    let prediction = KAPPA * (y_f * (phi - params().to_vector())).norm_squared();
    println!("V̇₂ claimed {claimed:.4}, law {right:.4}, wrong sign {wrong:.4}; κ‖Y_fφ̃‖² = {prediction:.4}");
    assert!((right - claimed).abs() < 1e-6 * (1.0 + claimed.abs()));
    assert!(
        prediction > 1.0,
        "the state must make the term count: {prediction}"
    );
    assert!(
        (wrong - (claimed + 2.0 * prediction)).abs() < 1e-6 * (1.0 + wrong.abs()),
        "{wrong}"
    );
    assert!(wrong > 0.0, "with the wrong sign V₂ grows here: {wrong}");
}

#[test]
fn least_squares_gain_step_is_the_information_form_update() {
    // On a prediction tick of a settled filter the sampled law must give, with
    // φ₀ = φ̂ₖ + T_sPₖYₖᵀrₖ, μ the bounded-gain forgetting and 1/σ² = 2T_sκ:
    // Pₖ₊₁⁻¹ = μPₖ⁻¹ + 2T_sκY_fᵀY_f and φ̂ₖ₊₁ = Pₖ₊₁(μPₖ⁻¹φ₀ + 2T_sκY_fᵀW[τ]) (the batch
    // least-squares form of the three sequential rank-one updates it runs); on every other
    // tick φ̂ₖ₊₁ = φ₀ and P unchanged.
    let period = 1e-4;
    let mut spec = composite_spec(asymptotic(), period);
    spec.model = least_squares_model();
    let lambda = 5.0;
    let mut ctl = AnyController::new(spec).expect("valid");
    let circle = Circle::paper();
    let mut x = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.0, 0.0, 0.0]);
    let settle = (7.0 / (lambda * period)).ceil() as usize;
    let (memory, max_trace, kappa) = (2.0, 1e4, 1.0);
    let min_forgetting = (-2.0 * period / memory).exp();
    let (mut checked, mut largest) = (0, 0.0f64);
    for k in 0..settle + 300 {
        let t = k as f64 * period;
        let (q, qd) = split(&x);
        let phi = *ctl.parameters();
        let law = ctl.composite().expect("composite");
        let p = *law.gain();
        let filter_tick = law.filter().is_filter_tick();
        let latest = *law.filter().latest();
        let desired = circle.sample(t);
        let ev = ctl.evaluate_with(&phi, &q, &qd, &desired).expect("evaluates");
        let tau = ctl.step(&q, &qd, &desired).expect("step").torque;
        let phi0 = phi + p * ev.regressor.transpose_times(&ev.filtered_error) * period;
        let law = ctl.composite().expect("composite");
        let (phi1, p1) = (*ctl.parameters(), *law.gain());
        // The filter's sample this tick's update used: staged on the filter tick before.
        let sample = if filter_tick {
            latest
        } else {
            *law.filter().latest()
        };
        if k >= settle && !filter_tick {
            let mu =
                (1.0 - (1.0 - min_forgetting) * (1.0 - p.trace() / max_trace)).clamp(min_forgetting, 1.0);
            let y_f = sample.regressor.matrix();
            let weight = 2.0 * period * kappa;
            let info0 = p.try_inverse().expect("invertible") * mu;
            let info1 = info0 + y_f.transpose() * y_f * weight;
            let p_expected = info1.try_inverse().expect("invertible");
            let phi_expected = p_expected * (info0 * phi0 + y_f.transpose() * sample.torque * weight);
            let dp = (p1 - p_expected).amax() / p_expected.amax();
            let dphi = (phi1 - phi_expected).amax() / (1.0 + phi_expected.amax());
            assert!(dp < 1e-9 && dphi < 1e-9, "tick {k}: ΔP {dp:e}, Δφ̂ {dphi:e}");
            largest = largest.max((phi_expected - phi0).amax());
            checked += 1;
        } else {
            assert!((phi1 - phi0).amax() <= 1e-12 * (1.0 + phi0.amax()), "tick {k}");
            assert_eq!(p1, p, "tick {k}: P moves only on prediction ticks");
        }
        x = rk4(&|_t, s: &SVector<f64, 6>| plant_rhs(s, &tau), t, &x, period);
    }
    assert!(checked >= 150);
    assert!(
        largest > 1e-6,
        "the measurement update must move φ̂ here: {largest:e}"
    );
}

#[test]
fn least_squares_composite_tracks_set_2_better_than_the_plain_law() {
    // The target: tracking no worse than the plain law on the paper's scenario. The
    // Γ-gain composite law fails it (README "Composite adaptation": its prediction term
    // penalises the fast φ̂ variation by which the plain law tracks here); the least-squares
    // gain meets it, in f64 and in the firmware's f32.
    let plain = set2_run::<f64>(ModelKnowledge::Adaptive(AdaptationConfig::paper()));
    let gradient = set2_run::<f64>(ModelKnowledge::Composite {
        adaptation: AdaptationConfig::paper(),
        prediction: CompositeConfig {
            filter_bandwidth: 2.0,
            prediction_weight: 1.0,
            least_squares_gain: None,
            background_ticks: None,
        },
    });
    let least_squares = set2_run::<f64>(least_squares_model());
    let least_squares32 = set2_run::<f32>(least_squares_model());
    println!(
        "set 2, max ‖e‖ after 10 s / ‖φ̂ − φ‖/‖φ‖ without f_d2 at 50 s: plain {:.3e} m / {:.3}, \
         Γ-gain composite {:.3e} m / {:.3}, least-squares composite {:.3e} m / {:.4} (f32: {:.3e} m / {:.4})",
        plain.0,
        plain.1,
        gradient.0,
        gradient.1,
        least_squares.0,
        least_squares.1,
        least_squares32.0,
        least_squares32.1
    );
    assert!(least_squares.0 < plain.0 && least_squares32.0 < plain.0);
    assert!(
        gradient.0 > plain.0,
        "the Γ-gain form's failure this test documents"
    );
    // The estimate converges too (the plain law's does not: it tracks by moving φ̂).
    assert!(least_squares.1 < 0.02 && least_squares32.1 < 0.02 && plain.1 > 0.5);
}

#[test]
fn least_squares_gain_settings_are_checked_and_named() {
    let with = |memory: f64, max_trace: f64| {
        let mut spec = composite_spec(asymptotic(), 1e-4);
        if let ModelKnowledge::Composite { prediction, .. } = &mut spec.model {
            prediction.least_squares_gain = Some(LeastSquaresGain { memory, max_trace });
        }
        AnyController::new(spec).err()
    };
    assert_eq!(with(2.0, 1e4), None);
    assert_eq!(
        with(0.0, 1e4),
        Some(ConfigError::NotPositive(
            "model.composite.prediction.least_squares_gain.memory"
        ))
    );
    assert_eq!(
        with(2.0, f64::NAN),
        Some(ConfigError::NotPositive(
            "model.composite.prediction.least_squares_gain.max_trace"
        ))
    );
    // P(0) = Γ (trace 132.5 for the paper's Γ) must lie inside the bound.
    assert_eq!(
        with(2.0, 100.0),
        Some(ConfigError::Inconsistent(
            "model.composite.prediction.least_squares_gain.max_trace"
        ))
    );
}

#[test]
fn least_squares_gain_continuous_rates_use_p() {
    // The continuous-time rates of a law with the least-squares gain are P·(…) at its current
    // P, not Γ·(…): after some ticks P is no longer diagonal, so the two differ.
    let mut spec = composite_spec(asymptotic(), 1e-4);
    spec.model = least_squares_model();
    let mut ctl = AnyController::new(spec).expect("valid");
    let circle = Circle::paper();
    let mut x = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.0, 0.0, 0.0]);
    for k in 0..20_000 {
        let t = k as f64 * 1e-4;
        let (q, qd) = split(&x);
        let tau = ctl.step(&q, &qd, &circle.sample(t)).expect("step").torque;
        x = rk4(&|_t, s: &SVector<f64, 6>| plant_rhs(s, &tau), t, &x, 1e-4);
    }
    let (q, qd) = split(&x);
    let phi = *ctl.parameters();
    let ev = ctl
        .evaluate_with(&phi, &q, &qd, &circle.sample(2.0))
        .expect("evaluates");
    let p = *ctl.composite().expect("composite").gain();
    let direction = ev.regressor.transpose_times(&ev.filtered_error);
    let off_diagonal = (p - SMatrix::<f64, 12, 12>::from_diagonal(&p.diagonal())).amax();
    assert!(
        off_diagonal > 1e-6,
        "P must have left its diagonal start: {off_diagonal:e}"
    );
    let expected = p * direction;
    let rate = ctl.parameter_rate(&ev);
    assert!(
        (rate - expected).amax() <= 1e-12 * (1.0 + expected.amax()),
        "{rate} vs {expected}"
    );
    let gamma_form = least_squares_gamma().component_mul(&direction);
    assert!(
        (rate - gamma_form).amax() > 1e-9,
        "P·Yᵀr must differ from Γ∘Yᵀr here"
    );
}

fn least_squares_gamma() -> ParameterVector<f64> {
    AdaptationConfig::composite_prior().gamma
}
