//! Composite adaptation split between the servo tick and a background task
//! (`controller_core::control::split_composite`): the block filter's identity along the plant,
//! the set-2 target (tracking no worse than the plain law) with the update once per block, the
//! overrun and hand-over rules, and the settings' errors by name.

mod common;

use common::*;
use controller_core::identification::block_filter::BlockFilter;
use controller_core::*;
use nalgebra::{SVector, Vector3};

const PERIOD: f64 = 1e-4;
const N: u32 = 10;

/// The split law with the gain Γ (the paper's) and weight κ, on the exciting trajectory's
/// controller (no sub-task, wide torque limits).
fn gamma_split(kappa: f64) -> AnyController<f64> {
    let mut spec = ControllerSpec::paper_adaptive(PERIOD);
    spec.null_space = NullSpaceChoice::None;
    spec.config.torque_limit = [1e9; 3];
    spec.model = ModelKnowledge::Composite {
        adaptation: AdaptationConfig::paper(),
        prediction: CompositeConfig {
            filter_bandwidth: 5.0,
            prediction_weight: kappa,
            least_squares_gain: None,
            background_ticks: Some(N),
        },
    };
    AnyController::new(spec).expect("valid")
}

fn start() -> SVector<f64, 6> {
    SVector::<f64, 6>::from([EXCITE_START[0], EXCITE_START[1], EXCITE_START[2], 0.0, 0.0, 0.0])
}

#[test]
fn block_filter_identity_holds_along_the_plant_and_needs_the_half_torques() {
    // The exciting trajectory at 10 kHz for 10 s; the blocks the servo half builds, averaged
    // and filtered, against the true φ: W[B[τ]] − Y_f φ over t ≥ 4 s (the filter starts at rest: its start-up mismatch decays as e^{−λt}).
    // The same blocks with the torque summed over the blocks' own ticks (no half torques)
    // must do visibly worse: the check can fail.
    let lambda = 5.0;
    let h = PERIOD * f64::from(N);
    let mut ctl = gamma_split(0.0);
    let trajectory = exciting();
    let (mut filter, mut naive_filter) = (
        BlockFilter::new(lambda, h).expect("valid"),
        BlockFilter::new(lambda, h).expect("valid"),
    );
    let phi = params().to_vector();
    let mut x = start();
    let mut naive = Vector3::zeros();
    let (mut worst, mut worst_naive, mut scale) = (0.0f64, 0.0f64, 0.0f64);
    let mut blocks = 0;
    for k in 0..100_000usize {
        let t = k as f64 * PERIOD;
        let (q, qd) = split(&x);
        let tau = ctl.step_at(&q, &qd, t, &trajectory).expect("step").torque;
        naive += tau;
        if let Some(law) = ctl.split_composite() {
            assert_eq!(law.block_waiting(), (k + 1) % N as usize == 0, "tick {k}");
        }
        let block = match &mut ctl {
            AnyController::SplitNone(c) => c.take_composite_block(),
            _ => panic!("the split law"),
        };
        if let Some(b) = block {
            assert_eq!(b.ticks, N);
            let scale_by = 1.0 / f64::from(b.ticks);
            let means = b.signals.map(|v| v * scale_by);
            let s = filter.step(&means, &(b.torque * scale_by));
            let n = naive_filter.step(&means, &(naive * scale_by));
            naive = Vector3::zeros();
            let (m, mn) = (
                s.torque - s.regressor.times(&phi),
                n.torque - n.regressor.times(&phi),
            );
            // After 20 filter time constants the start-up term is below 1e-8 of its size.
            if t >= 4.0 {
                worst = worst.max(m.norm());
                worst_naive = worst_naive.max(mn.norm());
            }
            scale = scale.max(s.torque.norm());
            blocks += 1;
        }
        x = rk4(&|_t, s: &SVector<f64, 6>| plant_rhs(s, &tau), t, &x, PERIOD);
    }
    println!(
        "{blocks} blocks of {N} ticks: max ‖W[B[τ]] − Y_f φ‖ after 4 s {worst:.2e} N·m with the half \
         torques, {worst_naive:.2e} N·m without (max ‖W[B[τ]]‖ {scale:.1} N·m)"
    );
    assert_eq!(blocks, 10_000);
    assert!(scale > 1.0, "the motion must load the filter: {scale}");
    assert!(worst < 1e-4, "{worst:e}");
    assert!(worst_naive > 10.0 * worst, "{worst_naive:e} vs {worst:e}");
}

#[test]
fn an_overrun_grows_the_block_and_keeps_every_tracking_term() {
    // The background first runs after tick 2N − 1: block A (ticks 0..N−1) has waited, so block
    // B could not close at its N-th tick and grows; it closes at tick 2N with N + 1 ticks.
    // With the gain Γ and κ = 0, φ̂ must end at φ̂(0) + Σₖ T_s Γ Yₖᵀrₖ over all 2N + 1 ticks
    // (each with the φ̂ in force at its tick), and the background must count one restart.
    let mut ctl = gamma_split(0.0);
    let mut background = ctl.composite_background().expect("split law");
    let trajectory = exciting();
    let phi0 = *ctl.parameters();
    let mut x = start();
    let mut expected = ParameterVector::zeros();
    let ticks = 2 * N as usize + 1;
    for k in 0..ticks {
        let t = k as f64 * PERIOD;
        let (q, qd) = split(&x);
        let desired = trajectory.sample(t);
        let phi = *ctl.parameters();
        let ev = ctl.evaluate_with(&phi, &q, &qd, &desired).expect("evaluate");
        expected += ctl.parameter_rate(&ev) * PERIOD;
        let tau = ctl.step(&q, &qd, &desired).expect("step").torque;
        if k == ticks - 2 {
            let law = ctl.split_composite().expect("split law");
            assert!(law.block_waiting());
            assert_eq!(
                law.ticks_in_block(),
                N,
                "B has reached N ticks and could not close"
            );
            assert!(ctl.serve_background(&mut background).expect("A served"));
            assert_eq!(background.restarts(), 0);
        }
        x = rk4(&|_t, s: &SVector<f64, 6>| plant_rhs(s, &tau), t, &x, PERIOD);
    }
    assert_eq!(ctl.split_composite().map(SplitComposite::ticks_in_block), Some(0));
    assert!(ctl.serve_background(&mut background).expect("B served"));
    assert_eq!(background.restarts(), 1, "the grown block restarts the filter");
    let moved = *ctl.parameters() - phi0;
    let error = (moved - expected).amax();
    println!(
        "φ̂ moved by {:.3e} (max entry), against Σ T_s Γ Yᵀr: {error:.1e}",
        moved.amax()
    );
    assert!(moved.amax() > 1e-6, "the test must move φ̂: {moved:?}");
    assert!(error < 1e-12 * moved.amax().max(1.0), "{error:e}");
    assert!(!ctl.serve_background(&mut background).expect("nothing waiting"));
}

#[test]
fn an_increment_from_before_set_parameters_is_ignored_and_a_bad_one_refused() {
    let mut ctl = gamma_split(0.0);
    let mut background = ctl.composite_background().expect("split law");
    let trajectory = exciting();
    let x = start();
    let (q, qd) = split(&x);
    for k in 0..N {
        ctl.step_at(&q, &qd, f64::from(k) * PERIOD, &trajectory)
            .expect("step");
    }
    let AnyController::SplitNone(c) = &mut ctl else {
        panic!("the split law")
    };
    let block = c.take_composite_block().expect("a closed block");
    let increment = background.process(&block).expect("processed");
    assert!(increment.delta.amax() > 0.0);
    let replaced = params().to_vector();
    c.set_parameters(replaced).expect("valid φ̂");
    assert_eq!(c.apply_composite_increment(&increment), Ok(false));
    assert_eq!(*c.parameters(), replaced, "the stale increment must be ignored");
    let mut fresh = increment;
    fresh.generation = block.generation.wrapping_add(1);
    fresh.delta[3] = f64::NAN;
    assert_eq!(c.apply_composite_increment(&fresh), Err(StepError::Numerical));
    assert_eq!(*c.parameters(), replaced, "a refused increment changes nothing");
    fresh.delta[3] = 0.25;
    assert_eq!(c.apply_composite_increment(&fresh), Ok(false));
    assert_eq!(*c.parameters(), replaced + fresh.delta);
    // Non-finite block data: refused.
    let mut bad = block;
    bad.torque.x = f64::INFINITY;
    assert_eq!(background.process(&bad), Err(StepError::Numerical));
}

#[test]
fn background_settings_are_checked_and_named() {
    let build = |n: Option<u32>, lambda: f64| {
        let mut spec = ControllerSpec::paper_adaptive(PERIOD);
        let mut prediction = CompositeConfig::least_squares();
        prediction.background_ticks = n;
        prediction.filter_bandwidth = lambda;
        spec.model = ModelKnowledge::Composite {
            adaptation: AdaptationConfig::composite_prior(),
            prediction,
        };
        AnyController::new(spec).map(|c| c.split_composite().is_some())
    };
    assert_eq!(build(Some(10), 5.0), Ok(true));
    assert_eq!(build(None, 5.0), Ok(false), "no background: the per-tick law");
    assert_eq!(
        build(Some(0), 5.0),
        Err(ConfigError::NotPositive(
            "model.composite.prediction.background_ticks"
        ))
    );
    // λ·N·T_s = 25 > 20: the block filter would pass nothing.
    assert_eq!(
        build(Some(50_000), 5.0),
        Err(ConfigError::Inconsistent(
            "model.composite.prediction.background_ticks"
        ))
    );
}

/// The committed least-squares settings with the update in a background task every `n` ticks
/// (`None`: the per-tick law).
fn split_model<T: controller_core::scalar::Real>(n: Option<u32>) -> ModelKnowledge<T> {
    let mut prediction = CompositeConfig::least_squares();
    prediction.background_ticks = n;
    ModelKnowledge::Composite {
        adaptation: AdaptationConfig::composite_prior(),
        prediction,
    }
}

#[test]
fn split_composite_tracks_set_2_better_than_the_plain_law() {
    // The target (tracking no worse than the plain law on the paper's scenario) with
    // the update once per block of N = 10 and 20 ticks, in f64 and in the firmware's f32.
    let plain = set2_run::<f64>(ModelKnowledge::Adaptive(AdaptationConfig::paper()));
    let per_tick = set2_run::<f64>(split_model(None));
    println!(
        "set 2, max ‖e‖ after 10 s / ‖φ̂ − φ‖/‖φ‖ without f_d2 at 50 s: plain {:.3e} m / {:.3}, \
         per-tick least squares {:.3e} m / {:.4}",
        plain.0, plain.1, per_tick.0, per_tick.1
    );
    for n in [10u32, 20] {
        let (a, b) = (
            set2_run::<f64>(split_model(Some(n))),
            set2_run::<f32>(split_model(Some(n))),
        );
        println!(
            "  split, N = {n}: {:.3e} m / {:.4} (f32: {:.3e} m / {:.4})",
            a.0, a.1, b.0, b.1
        );
        assert!(a.0 < plain.0 && b.0 < plain.0, "N = {n}");
        assert!(a.1 < 0.02 && b.1 < 0.02, "N = {n}");
    }
}
