//! The step computes one law however it is compiled:
//! - r_a, ṙ_a and h of law (23) from the augmented Jacobian satisfy the two conditions that
//!   define them (J r_a = u, J_s r_a = −k_s y_s, and their time derivatives) to rounding, and
//!   equal the definition r_a = J⁺u + h through the pseudo-inverse at thousands of random
//!   regular states (to 5·10⁻¹² well inside the regular region; within 10⁻⁹ near its edges,
//!   where the pseudo-inverse form itself loses that much: its residual in J r_a = u is
//!   ~10³ times the augmented solve's);
//! - τ is continuous where the law switches to the pseudo-inverse path (both thresholds);
//! - a joint target typed by its joint, chosen at run time, or seen only through the general
//!   sub-task products gives the same τ;
//! - `step` is `evaluate_with`, then the clip, then the Euler update of (35), for every
//!   combination of parameter law, null-space law and sub-task.

mod common;

use common::*;
use controller_core::joint;
use controller_core::linalg::pseudo_inverse::PseudoInverse;
use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::subtask::SubTaskValue;
use controller_core::*;
use nalgebra::Vector3;
use proptest::prelude::*;

/// A joint target seen only through `evaluate` (no J_s = eᵢ shortcut).
#[derive(Clone, Copy, Debug)]
struct Opaque(JointTarget<f64>);

impl SubTask<f64> for Opaque {
    fn evaluate(
        &self,
        theta: &Vector3<f64>,
        theta_dot: &Vector3<f64>,
        trig: &JointTrig<f64>,
    ) -> SubTaskValue<f64> {
        self.0.evaluate(theta, theta_dot, trig)
    }
}

fn config() -> ControllerConfig<f64> {
    let mut c = ControllerConfig::paper(1e-4);
    c.torque_limit = [1e9; 3];
    c
}

fn exact_with<N: NullSpace<f64>>(null_space: N) -> Controller<f64, ExactModel<f64>, N> {
    Controller::new(config(), ExactModel::new(&params()), null_space).expect("valid")
}

/// How far a state is inside the regular region: det(JJᵀ)/ε and ‖J_s P‖²/ε_s.
fn margins(q: &Vector3<f64>, subtask: &impl SubTask<f64>) -> (f64, f64) {
    let c = config();
    let thresholds = c.singularity.for_arm(&c.geometry);
    let trig = JointTrig::new(q);
    let kin = Kinematics::new(&c.geometry, &trig, &Vector3::zeros());
    let pinv = PseudoInverse::new(&kin, &thresholds);
    let js = subtask.evaluate(q, &Vector3::zeros(), &trig).jacobian;
    (
        pinv.manipulability_sq / thresholds.det_threshold,
        pinv.project(&kin, &js).norm_squared() / c.subtask_threshold,
    )
}

fn close(a: &Vector3<f64>, b: &Vector3<f64>, tolerance: f64) -> bool {
    (a - b).amax() <= tolerance * (1.0 + b.amax())
}

fn angle() -> impl Strategy<Value = f64> {
    -std::f64::consts::PI..std::f64::consts::PI
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4000))]

    #[test]
    fn augmented_reference_equals_its_definition(
        q in (angle(), angle(), angle()), qd in (-3.0..3.0f64, -3.0..3.0f64, -3.0..3.0f64),
        t in 0.0..50.0f64, target in -2.0..2.0f64, which in 0..5usize,
    ) {
        let q = Vector3::new(q.0, q.1, q.2);
        let qd = Vector3::new(qd.0, qd.1, qd.2);
        let desired = Circle::paper().sample(t);
        let runtime = |joint| AnySubTask::JointTarget(JointTarget { joint, target });
        let subtask = match which {
            0 => runtime(Joint::First),
            1 => runtime(Joint::Second),
            2 => runtime(Joint::Third),
            3 => AnySubTask::ToolOrientation(ToolOrientation { target }),
            _ => AnySubTask::JointLimitBand(JointLimitBand { lower: [-0.5, 0.3, -0.2], upper: [0.5, 1.0, 0.2] }),
        };
        let (det_margin, subtask_margin) = margins(&q, &subtask);
        let margin = det_margin.min(subtask_margin);
        prop_assume!(margin > 1.5);
        let augmented = exact_with(Asymptotic(subtask));
        let definition = exact_with(AsymptoticByDefinition(subtask));
        let phi = params().to_vector();
        let a = augmented.evaluate_with(&phi, &q, &qd, &desired).expect("evaluates");
        let b = definition.evaluate_with(&phi, &q, &qd, &desired).expect("evaluates");
        prop_assert_eq!(a.flags(), b.flags());
        prop_assert!(!a.flags().singular && !a.flags().subtask_degenerate);
        let (ra, rb) = (&a.reference, &b.reference);
        // The defining conditions, to rounding: J r_a = u, J_s r_a = −k_s y_s, and
        // J ṙ_a + J̇ r_a = u̇, J_s ṙ_a + J̇_s r_a = −k_s J_s θ̇.
        let c = config();
        let kin = Kinematics::new(&c.geometry, &JointTrig::new(&q), &qd);
        let u = desired.velocity + (desired.position - kin.position) * 10.0;
        let u_dot = desired.acceleration + (desired.velocity - kin.jacobian * qd) * 10.0;
        let st = subtask.evaluate(&q, &qd, &JointTrig::new(&q));
        let scale = 1.0 + ra.velocity.amax() + ra.acceleration.amax();
        let residuals = [
            (kin.jacobian * ra.velocity - u).amax(),
            (st.jacobian.dot(&ra.velocity) + 5.0 * st.value).abs(),
            (kin.jacobian * ra.acceleration + kin.jacobian_dot * ra.velocity - u_dot).amax(),
            (st.jacobian.dot(&ra.acceleration) + st.jacobian_dot.dot(&ra.velocity) + 5.0 * st.jacobian.dot(&qd)).abs(),
        ];
        for (i, r) in residuals.into_iter().enumerate() {
            prop_assert!(r <= 1e-12 * scale, "defining condition {i} off by {r:e}");
        }
        // Against the definition: 5e-12 relative well inside, 1e-9 at the edges.
        let tolerance = if margin >= 30.0 { 5e-12 } else { 1e-9 };
        prop_assert!(close(&ra.velocity, &rb.velocity, tolerance), "r_a {} vs {}", ra.velocity, rb.velocity);
        prop_assert!(close(&ra.acceleration, &rb.acceleration, tolerance), "ṙ_a {} vs {}", ra.acceleration, rb.acceleration);
        prop_assert!(close(&ra.null_space_input, &rb.null_space_input, tolerance), "h {} vs {}", ra.null_space_input, rb.null_space_input);
        prop_assert!((ra.subtask_value - rb.subtask_value).abs() <= 1e-15);
        prop_assert!(close(&a.torque, &b.torque, tolerance), "τ {} vs {}", a.torque, b.torque);
    }
}

/// τ on either side of the first place along θ(s) where the flags change, located by
/// bisection to 1e-13 in s: the jump must be no larger than the slope allows.
fn jump_at_switch<N: NullSpace<f64>>(
    c: &Controller<f64, ExactModel<f64>, N>,
    path: impl Fn(f64) -> Vector3<f64>,
    from: f64,
    to: f64,
) -> (f64, Flags, Flags) {
    let qd = Vector3::new(0.3, -0.4, 0.5);
    let desired = Circle::paper().sample(2.0);
    let phi = params().to_vector();
    let at = |s: f64| c.evaluate_with(&phi, &path(s), &qd, &desired).expect("evaluates");
    let start = at(from).flags();
    assert_ne!(start, at(to).flags(), "the path does not cross a threshold");
    let (mut lo, mut hi) = (from, to);
    while (hi - lo).abs() > 1e-13 {
        let mid = 0.5 * (lo + hi);
        if at(mid).flags() == start {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (before, after) = (at(lo), at(hi));
    (
        (after.torque - before.torque).amax(),
        before.flags(),
        after.flags(),
    )
}

#[test]
fn torque_is_continuous_across_both_thresholds() {
    // det(JJᵀ) = ε: the arm stretches (θ₂, θ₃ → 0) with the sub-task on joint 1.
    let c = exact_with(Asymptotic(JointTarget {
        joint: joint::First,
        target: 0.2,
    }));
    let (jump, before, after) = jump_at_switch(&c, |s| Vector3::new(0.3, s, 0.5 * s), 0.5, 0.0);
    println!("singularity threshold: |Δτ| = {jump:e} N·m across {before:?} → {after:?}");
    assert!(!before.singular && after.singular);
    assert!(jump < 1e-6, "τ jumps by {jump} N·m at det(JJᵀ) = ε");

    // ‖J_s P‖² = ε_s: for J_s = e₁, ‖P e₁‖² ∝ sin²θ₃ → 0 while det(JJᵀ) stays large.
    let (jump, before, after) = jump_at_switch(&c, |s| Vector3::new(0.2, 1.0, s), 0.4, 0.0);
    println!("sub-task threshold: |Δτ| = {jump:e} N·m across {before:?} → {after:?}");
    assert!(!before.subtask_degenerate && after.subtask_degenerate && !after.singular);
    assert!(jump < 1e-6, "τ jumps by {jump} N·m at ‖J_s P‖² = ε_s");

    // The same for a general J_s (tool orientation: J_s = (1, 1, 1)).
    let tool = exact_with(Asymptotic(ToolOrientation { target: 0.7 }));
    let (jump, before, after) = jump_at_switch(&tool, |s| Vector3::new(0.3, s, 0.5 * s), 0.5, 0.0);
    assert!(
        before != after && jump < 1e-6,
        "tool orientation: τ jumps by {jump} N·m"
    );
}

#[test]
fn typed_runtime_and_opaque_joint_targets_give_the_same_torque() {
    let phi = params().to_vector();
    for (k, (q, qd)) in [
        (Vector3::new(0.1, 0.5, 1.5), Vector3::new(0.2, -0.1, 0.3)),
        (Vector3::new(-0.2, 1.0, 1.2), Vector3::new(-0.5, 0.4, 0.1)),
        (Vector3::new(0.7, -1.3, 0.4), Vector3::new(1.5, 0.2, -2.0)),
    ]
    .into_iter()
    .enumerate()
    {
        let d = Circle::paper().sample(1.0 + k as f64);
        let runtime = |joint| JointTarget { joint, target: 0.9 };
        let torques = |joint: Joint| {
            let typed = match joint {
                Joint::First => exact_with(Asymptotic(JointTarget {
                    joint: joint::First,
                    target: 0.9,
                }))
                .evaluate_with(&phi, &q, &qd, &d),
                Joint::Second => exact_with(Asymptotic(JointTarget {
                    joint: joint::Second,
                    target: 0.9,
                }))
                .evaluate_with(&phi, &q, &qd, &d),
                Joint::Third => exact_with(Asymptotic(JointTarget {
                    joint: joint::Third,
                    target: 0.9,
                }))
                .evaluate_with(&phi, &q, &qd, &d),
            };
            let dynamic = exact_with(Asymptotic(runtime(joint))).evaluate_with(&phi, &q, &qd, &d);
            let opaque = exact_with(Asymptotic(Opaque(runtime(joint)))).evaluate_with(&phi, &q, &qd, &d);
            [typed, dynamic, opaque].map(|e| e.expect("evaluates").torque)
        };
        for joint in Joint::ALL {
            let [typed, dynamic, opaque] = torques(joint);
            assert_eq!(typed, dynamic, "{joint}, state {k}");
            assert!(
                close(&typed, &opaque, 1e-12),
                "{joint}, state {k}: {typed} vs {opaque}"
            );
        }
    }
}

/// Deterministic states spread over the workspace, with x_d near the arm.
fn states() -> impl Iterator<Item = (Vector3<f64>, Vector3<f64>, DesiredSample<f64>)> {
    let circle = Circle::paper();
    (0..40).map(move |i| {
        let a = i as f64 * 0.61;
        let theta = Vector3::new(
            0.8 * a.sin(),
            0.2 + 1.2 * (1.3 * a).cos().abs(),
            1.1 * (0.7 * a).cos(),
        );
        let theta_dot = Vector3::new((1.9 * a).cos(), -(0.9 * a).sin(), 0.6 * (2.3 * a).cos());
        (theta, theta_dot, circle.sample(0.13 * i as f64))
    })
}

#[test]
fn step_is_the_law_then_the_clip_then_the_euler_update() {
    let band = AnySubTask::JointLimitBand(JointLimitBand {
        lower: [-1.0, 0.3, -0.5],
        upper: [1.0, 1.2, 0.5],
    });
    let tool = AnySubTask::ToolOrientation(ToolOrientation { target: 1.7 });
    let mut subtasks: Vec<AnySubTask<f64>> = Joint::ALL
        .into_iter()
        .map(|joint| AnySubTask::JointTarget(JointTarget { joint, target: 0.9 }))
        .collect();
    subtasks.extend([tool, band]);
    let mut clipped = 0;
    let mut variants = std::collections::BTreeSet::new();
    // The composite law's prediction term stays off until its filter has settled (7/λ =
    // 3.5 s, far more than the 40 ticks here), so its step is the plain one too.
    for (adaptive, composite) in [(false, false), (true, false), (true, true)] {
        let mut choices = vec![NullSpaceChoice::None];
        for subtask in &subtasks {
            choices.push(NullSpaceChoice::Asymptotic { subtask: *subtask });
            choices.push(NullSpaceChoice::Remark4 { subtask: *subtask });
        }
        for null_space in choices {
            let mut spec = ControllerSpec::paper_adaptive(1e-3);
            spec.null_space = null_space;
            // Low enough that some of the states below are clipped.
            spec.config.torque_limit = [60.0, 40.0, 20.0];
            if !adaptive {
                spec.model = ModelKnowledge::Exact(params());
            }
            if composite {
                spec.model = ModelKnowledge::Composite {
                    adaptation: AdaptationConfig::paper(),
                    prediction: CompositeConfig {
                        filter_bandwidth: 2.0,
                        prediction_weight: 0.1,
                        least_squares_gain: None,
                        background_ticks: None,
                    },
                };
            }
            let gamma_dt = match &spec.model {
                ModelKnowledge::Adaptive(a) | ModelKnowledge::Composite { adaptation: a, .. } => {
                    a.gamma * spec.config.sample_period
                }
                ModelKnowledge::Exact(_) => ParameterVector::zeros(),
            };
            let mut c = AnyController::new(spec).expect("valid");
            variants.insert(format!("{c:?}").split('(').next().unwrap_or_default().to_string());
            if adaptive {
                c.set_parameters(params().to_vector() * 0.8).expect("valid");
            }
            for (k, (theta, theta_dot, desired)) in states().enumerate() {
                let what = format!("{null_space:?} adaptive={adaptive} composite={composite} state {k}");
                let phi = *c.parameters();
                let ev = c
                    .evaluate_with(&phi, &theta, &theta_dot, &desired)
                    .expect("evaluates");
                let (tau, saturated) = c.saturate(&ev.torque).expect("resolved");
                let phi_next =
                    phi + gamma_dt.component_mul(&ev.regressor.transpose_times(&ev.filtered_error));
                let mut twin = c.clone();
                let out = c.step(&theta, &theta_dot, &desired).expect("step");
                let (out_twin, diagnostics) =
                    twin.step_diagnosed(&theta, &theta_dot, &desired).expect("step");
                assert_eq!(out, out_twin, "{what}: step_diagnosed is step");
                assert_eq!(c.parameters(), twin.parameters(), "{what}");
                assert_eq!(out.torque, tau, "{what}");
                assert_eq!(diagnostics.demanded_torque, ev.torque, "{what}");
                assert_eq!(out.flags.saturated, saturated, "{what}");
                assert_eq!(out.flags.singular, ev.flags().singular, "{what}");
                assert_eq!(out.task_error, ev.task_error, "{what}");
                assert_eq!(diagnostics.reference_velocity, ev.reference.velocity, "{what}");
                assert_eq!(
                    diagnostics.reference_acceleration, ev.reference.acceleration,
                    "{what}"
                );
                assert_eq!(
                    diagnostics.null_space_input, ev.reference.null_space_input,
                    "{what}"
                );
                assert_eq!(out.subtask_value, ev.reference.subtask_value, "{what}");
                let rate = c.parameter_rate(&ev) * spec.config.sample_period;
                assert!(
                    (phi + rate - phi_next).amax() <= 1e-15 * (1.0 + phi_next.amax()),
                    "{what}: rate"
                );
                assert!(
                    (c.parameters() - phi_next).amax() <= 1e-12 * (1.0 + phi_next.amax()),
                    "{what}: φ̂"
                );
                clipped += usize::from(saturated);
            }
        }
    }
    assert!(
        clipped > 0,
        "no state was clipped: the saturated branch went untested"
    );
    assert_eq!(
        variants.len(),
        18,
        "every AnyController variant is exercised: {variants:?}"
    );
}
