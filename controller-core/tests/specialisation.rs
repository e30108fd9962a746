//! `Controller::step` runs one compiled copy of the step per configuration shape (adaptive or
//! not, with a sub-task or not), and the law one copy of the null-space input per joint of a
//! joint target. Every copy must compute what the law computes with the shape read at run
//! time (`evaluate_with`, then the clip and the Euler update by hand), and a joint target
//! must give what the same sub-task gives through the general products (the J_s = eᵢ
//! shortcut of the law, for every joint and both sub-task laws).

use controller_core::model::trig::JointTrig;
use controller_core::subtask::SubTaskValue;
use controller_core::*;
use nalgebra::Vector3;

/// A joint target without the J_s = eᵢ shortcut (general products, general copy).
#[derive(Clone, Copy)]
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

fn config(adaptive: bool, law: NullSpaceLaw) -> ControllerConfig<f64> {
    let mut c = ControllerConfig::paper_adaptive(1e-3);
    if !adaptive {
        c.model = ModelKnowledge::Exact(DynamicParameters::paper());
    }
    c.null_space = law;
    // Low enough that some of the states below are clipped.
    c.torque_limit = [60.0, 40.0, 20.0];
    c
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

/// One step against the reference built from `evaluate_with`; returns how many were clipped.
fn check<S: SubTask<f64> + Clone>(adaptive: bool, law: NullSpaceLaw, subtask: S, what: &str) -> usize {
    let mut c = Controller::new(config(adaptive, law), subtask).unwrap();
    let gamma_dt = match &c.config().model {
        ModelKnowledge::Adaptive(a) => a.gamma * c.config().sample_period,
        ModelKnowledge::Exact(_) => ParameterVector::zeros(),
    };
    if adaptive {
        c.set_parameters(DynamicParameters::paper().to_vector() * 0.8)
            .unwrap();
    }
    let mut clipped = 0;
    for (k, (theta, theta_dot, desired)) in states().enumerate() {
        let phi = *c.parameters();
        let ev = c.evaluate_with(&phi, &theta, &theta_dot, &desired).unwrap();
        let (tau, saturated) = c.saturate(&ev.torque);
        let phi_next = phi + gamma_dt.component_mul(&ev.regressor_transpose_r);
        let out = c.step(&theta, &theta_dot, &desired).unwrap();
        let scale = 1.0 + tau.amax();
        assert!(
            (out.torque - tau).amax() <= 1e-12 * scale,
            "{what} adaptive={adaptive} {law:?} state {k}: τ {:?} vs {:?}",
            out.torque,
            tau
        );
        assert_eq!(out.flags.saturated, saturated, "{what} {law:?} state {k}");
        assert_eq!(out.flags.singular, ev.flags.singular, "{what} {law:?} state {k}");
        assert!((out.task_error - ev.task_error).amax() <= 1e-15);
        assert!((out.subtask_value - ev.subtask_value).abs() <= 1e-15);
        let moved = c.parameters() - phi_next;
        assert!(
            moved.amax() <= 1e-12 * (1.0 + phi_next.amax()),
            "{what} {law:?} state {k}: φ̂"
        );
        clipped += usize::from(saturated);
    }
    clipped
}

#[test]
fn every_compiled_shape_computes_the_runtime_law() {
    let joints = [Joint::First, Joint::Second, Joint::Third];
    let mut clipped = 0;
    for adaptive in [false, true] {
        for law in [
            NullSpaceLaw::None,
            NullSpaceLaw::Asymptotic,
            NullSpaceLaw::Remark4,
        ] {
            for joint in joints {
                let target = JointTarget { joint, target: 0.9 };
                clipped += check(adaptive, law, AnySubTask::JointTarget(target), "joint target");
                clipped += check(adaptive, law, target, "JointTarget");
                clipped += check(adaptive, law, Opaque(target), "opaque joint target");
            }
            let tool = AnySubTask::ToolOrientation(ToolOrientation { target: 1.7 });
            clipped += check(adaptive, law, tool, "tool orientation");
            let band = AnySubTask::JointLimitBand(JointLimitBand {
                lower: [-1.0, 0.3, -0.5],
                upper: [1.0, 1.2, 0.5],
            });
            clipped += check(adaptive, law, band, "joint-limit band");
        }
    }
    assert!(
        clipped > 0,
        "no state was clipped: the saturated branch went untested"
    );
}

#[test]
fn the_shortcut_copy_of_a_joint_target_equals_the_general_products() {
    for adaptive in [false, true] {
        for law in [NullSpaceLaw::Asymptotic, NullSpaceLaw::Remark4] {
            for joint in [Joint::First, Joint::Second, Joint::Third] {
                let target = JointTarget { joint, target: 0.9 };
                let mut fast =
                    Controller::new(config(adaptive, law), AnySubTask::JointTarget(target)).unwrap();
                let mut general = Controller::new(config(adaptive, law), Opaque(target)).unwrap();
                for (k, (theta, theta_dot, desired)) in states().enumerate() {
                    let a = fast.step(&theta, &theta_dot, &desired).unwrap();
                    let b = general.step(&theta, &theta_dot, &desired).unwrap();
                    let scale = 1.0 + b.torque.amax();
                    assert!(
                        (a.torque - b.torque).amax() <= 1e-10 * scale,
                        "{joint:?} adaptive={adaptive} {law:?} state {k}"
                    );
                    assert_eq!(a.flags, b.flags, "{joint:?} {law:?} state {k}");
                }
                let drift = fast.parameters() - general.parameters();
                assert!(
                    drift.amax() <= 1e-10,
                    "{joint:?} {law:?}: φ̂ apart by {}",
                    drift.amax()
                );
            }
        }
    }
}
