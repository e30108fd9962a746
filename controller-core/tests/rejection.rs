//! Bad input: rejected with a named error and the controller's state untouched; singular
//! poses: finite, bounded torque with the flag raised; bad configuration: the field named.

mod common;

use common::*;
use controller_core::*;
use nalgebra::{Vector2, Vector3};

fn adaptive() -> AnyController<f64> {
    adaptive_with(|s| adaptation(s).initial_estimate = params().to_vector() * 0.5)
}

fn good() -> (Vector3<f64>, Vector3<f64>, DesiredSample<f64>) {
    (
        Vector3::new(0.1, 0.5, 1.5),
        Vector3::new(0.1, -0.2, 0.3),
        Circle::paper().sample(1.0),
    )
}

#[test]
fn non_finite_and_out_of_range_inputs_are_rejected_and_leave_state_untouched() {
    let bad_values = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300];
    for bad in bad_values {
        let expect = |input| {
            if bad.is_finite() {
                StepError::OutOfRange(input)
            } else {
                StepError::NonFinite(input)
            }
        };
        for slot in 0..3 {
            let mut c = adaptive();
            let before = *c.parameters();
            let (mut q, mut qd, d) = good();
            q[slot] = bad;
            assert_eq!(c.step(&q, &qd, &d), Err(expect(Input::JointPosition)));
            q = good().0;
            qd[slot] = bad;
            assert_eq!(c.step(&q, &qd, &d), Err(expect(Input::JointVelocity)));
            assert_eq!(*c.parameters(), before, "φ̂ changed on a rejected step");
        }
        for slot in 0..2 {
            let mut c = adaptive();
            let before = *c.parameters();
            let (q, qd, d0) = good();
            let mut d = d0;
            d.position[slot] = bad;
            assert_eq!(c.step(&q, &qd, &d), Err(expect(Input::DesiredPosition)));
            let mut d = d0;
            d.velocity[slot] = bad;
            assert_eq!(c.step(&q, &qd, &d), Err(expect(Input::DesiredVelocity)));
            let mut d = d0;
            d.acceleration[slot] = bad;
            assert_eq!(c.step(&q, &qd, &d), Err(expect(Input::DesiredAcceleration)));
            assert_eq!(*c.parameters(), before);
        }
    }
    let mut c = adaptive();
    let (q, qd, _) = good();
    assert_eq!(
        c.step_at(&q, &qd, f64::NAN, &Circle::paper()),
        Err(StepError::NonFinite(Input::Time))
    );
    // A good step after the rejected ones works and moves φ̂.
    let before = *c.parameters();
    let (q, qd, d) = good();
    assert!(c.step(&q, &qd, &d).is_ok());
    assert_ne!(*c.parameters(), before);
}

#[test]
fn singular_poses_give_finite_bounded_torque_and_raise_the_flag() {
    let limit = 100.0;
    for law in [NullSpaceChoice::None, asymptotic(), remark4()] {
        for q in [
            Vector3::new(0.3, 0.0, 0.0),                   // stretched
            Vector3::new(0.3, std::f64::consts::PI, 0.0),  // folded
            Vector3::new(-1.0, 0.0, std::f64::consts::PI), // folded at the wrist
            Vector3::new(0.3, 1e-9, -1e-9),                // nearly stretched
        ] {
            let mut c = adaptive_with(|s| {
                s.null_space = law;
                adaptation(s).initial_estimate = params().to_vector();
            });
            for d in [
                Circle::paper().sample(2.0),
                DesiredSample::hold(Vector2::new(5.0, 5.0)),
            ] {
                let out = c
                    .step(&q, &Vector3::new(0.2, -0.1, 0.05), &d)
                    .expect("singular pose is not an error");
                assert!(out.flags.singular, "{q}: singular flag not raised");
                assert!(
                    out.torque.iter().all(|t| t.is_finite() && t.abs() <= limit),
                    "{}",
                    out.torque
                );
            }
        }
    }
}

#[test]
fn degenerate_subtask_fades_out_and_is_flagged() {
    // Condition (24) fails where J_sᵀ lies in J's row space. For y_s = θ₁ (J_s = e₁) such
    // poses exist; sweep (θ₂, θ₃) so that the sweep is sure to meet them.
    let c = exact(NullSpaceChoice::Asymptotic {
        subtask: AnySubTask::JointTarget(JointTarget {
            joint: Joint::First,
            target: 0.0,
        }),
    });
    let mut flagged = 0;
    for i in 0..200 {
        for j in 0..200 {
            let q = Vector3::new(0.0, -3.1 + 6.2 * i as f64 / 199.0, -3.1 + 6.2 * j as f64 / 199.0);
            let ev = c
                .evaluate_with(
                    c.parameters(),
                    &q,
                    &Vector3::zeros(),
                    &Circle::paper().sample(3.0),
                )
                .expect("evaluates");
            assert!(ev.torque.iter().all(|t| t.is_finite()));
            assert!(ev.reference.velocity.norm() < 1e4, "r_a blows up at {q}");
            flagged += ev.flags().subtask_degenerate as u32;
        }
    }
    assert!(flagged > 0, "‖J_s P‖ → 0 was never met");
}

#[test]
fn configuration_errors_name_the_field() {
    let base = ControllerSpec::<f64>::paper_adaptive(1e-4);
    let check = |f: &dyn Fn(&mut ControllerSpec<f64>), field: &str| {
        let mut c = base;
        f(&mut c);
        let err = AnyController::new(c).expect_err("must be rejected");
        assert_eq!(err.field(), field, "{err}");
        assert!(err.to_string().contains(field));
    };
    check(&|c| c.config.gains.alpha[1] = 0.0, "gains.alpha");
    check(&|c| c.config.gains.k_r[2] = -1.0, "gains.k_r");
    check(&|c| c.config.gains.k_s = f64::NAN, "gains.k_s");
    check(&|c| c.config.sample_period = 0.0, "sample_period");
    check(&|c| c.config.torque_limit[0] = f64::INFINITY, "torque_limit");
    check(
        &|c| c.config.geometry.link_lengths[1] = 0.0,
        "geometry.link_lengths",
    );
    check(
        &|c| c.config.singularity.det_threshold = -1.0,
        "singularity.det_threshold",
    );
    check(&|c| c.config.limits.joint_angle = 1e6, "limits.joint_angle");
    check(
        &|c| c.config.limits.desired_velocity = 0.0,
        "limits.desired_velocity",
    );
    check(&|c| adaptation(c).gamma[4] = -1.0, "model.gamma");
    check(&|c| adaptation(c).gamma[4] = f64::NAN, "model.gamma");
    check(
        &|c| {
            adaptation(c).bounds = Some(ParameterBounds {
                lower: ParameterVector::repeat(1.0),
                upper: ParameterVector::repeat(0.0),
            })
        },
        "model.bounds",
    );
    check(
        &|c| {
            c.model = ModelKnowledge::Exact(DynamicParameters {
                beta: [f64::NAN; 3],
                ..params()
            })
        },
        "model.parameters",
    );
    // The sub-task's own settings.
    let with_subtask =
        |subtask| move |c: &mut ControllerSpec<f64>| c.null_space = NullSpaceChoice::Asymptotic { subtask };
    check(
        &with_subtask(AnySubTask::JointTarget(JointTarget {
            joint: Joint::Second,
            target: f64::NAN,
        })),
        "subtask.target",
    );
    check(
        &with_subtask(AnySubTask::ToolOrientation(ToolOrientation {
            target: f64::INFINITY,
        })),
        "subtask.target",
    );
    check(
        &with_subtask(AnySubTask::JointLimitBand(JointLimitBand {
            lower: [-1.0, f64::NAN, -1.0],
            upper: [1.0; 3],
        })),
        "subtask.lower",
    );
    check(
        &with_subtask(AnySubTask::JointLimitBand(JointLimitBand {
            lower: [-1.0; 3],
            upper: [1.0, 1.0, f64::NAN],
        })),
        "subtask.upper",
    );
    check(
        &with_subtask(AnySubTask::JointLimitBand(JointLimitBand {
            lower: [-1.0, 0.5, -1.0],
            upper: [1.0, 0.4, 1.0],
        })),
        "subtask.lower",
    );
    let remark4_bad = |c: &mut ControllerSpec<f64>| {
        c.null_space = NullSpaceChoice::Remark4 {
            subtask: AnySubTask::JointTarget(JointTarget {
                joint: Joint::First,
                target: f64::NAN,
            }),
        }
    };
    check(&remark4_bad, "subtask.target");
}

#[test]
fn a_zero_adaptation_gain_holds_that_parameter() {
    // γᵢ = 0: the parameter is known and not adapted (a horizontal arm's gravity lumps, say).
    let mut c = adaptive_with(|s| {
        let a = adaptation(s);
        a.gamma[9] = 0.0;
        a.gamma[2] = 0.0;
        a.initial_estimate[9] = 2.56;
    });
    let (q, qd, d) = good();
    for _ in 0..100 {
        c.step(&q, &qd, &d).expect("ok");
    }
    assert_eq!(c.parameters()[9], 2.56);
    assert_eq!(c.parameters()[2], 0.0);
    assert!(c.parameters()[0] != 0.0, "the others adapt");
}

#[test]
fn saturation_clips_and_anti_windup_holds_the_estimate() {
    let mut c = adaptive_with(|s| {
        s.config.torque_limit = [0.5; 3];
        adaptation(s).freeze_when_saturated = true;
    });
    let before = *c.parameters();
    let (q, qd, _) = good();
    let out = c
        .step(&q, &qd, &DesiredSample::hold(Vector2::new(1.0, -0.5)))
        .expect("ok");
    assert!(out.flags.saturated && out.flags.adaptation_limited);
    assert!(out.torque.iter().all(|t| t.abs() <= 0.5));
    assert_eq!(*c.parameters(), before);
}

#[test]
fn projection_keeps_the_estimate_in_its_box() {
    let lower = ParameterVector::repeat(-0.01);
    let upper = ParameterVector::repeat(0.01);
    let mut c = adaptive_with(|s| {
        s.config.sample_period = 1e-2;
        let a = adaptation(s);
        a.bounds = Some(ParameterBounds { lower, upper });
        a.gamma = ParameterVector::repeat(1e3);
    });
    let (q, qd, d) = good();
    let mut limited = false;
    for _ in 0..100 {
        let out = c.step(&q, &qd, &d).expect("ok");
        limited |= out.flags.adaptation_limited;
        assert!(c
            .parameters()
            .iter()
            .zip(lower.iter().zip(upper.iter()))
            .all(|(x, (lo, hi))| x >= lo && x <= hi));
    }
    assert!(limited);
}

#[test]
fn runtime_torque_limit_clips_and_bad_limits_are_refused() {
    let mut c = adaptive();
    assert_eq!(
        c.set_torque_limit([1.0, f64::NAN, 1.0]),
        Err(ConfigError::NotPositive("torque_limit"))
    );
    assert_eq!(
        c.set_torque_limit([1.0, 0.0, 1.0]),
        Err(ConfigError::NotPositive("torque_limit"))
    );
    assert_eq!(
        c.config().torque_limit,
        [100.0; 3],
        "a refused limit must not change anything"
    );
    c.set_torque_limit([0.2, 0.3, 0.4]).expect("valid limits");
    let (q, qd, _) = good();
    let out = c
        .step(&q, &qd, &DesiredSample::hold(Vector2::new(1.0, -0.5)))
        .expect("ok");
    assert!(out.flags.saturated);
    assert!(out.torque.x.abs() <= 0.2 && out.torque.y.abs() <= 0.3 && out.torque.z.abs() <= 0.4);
}

#[test]
fn inputs_at_the_range_limits_are_decided_exactly() {
    // Ranges small enough that ordinary values reach them; the fast path of the validation
    // (Σ (v/L)² ≤ ½) never decides here, the exact check does.
    let c = adaptive_with(|s| {
        s.config.limits = InputLimits {
            joint_angle: 2.0,
            joint_velocity: 1.0,
            desired_position: 1.5,
            desired_velocity: 0.5,
            desired_acceleration: 3.0,
        }
    });
    let q = Vector3::new(0.1, 0.5, 1.5);
    let qd = Vector3::new(0.1, -0.2, 0.3);
    let d = DesiredSample {
        position: Vector2::new(1.0, 0.3),
        velocity: Vector2::new(0.1, 0.2),
        acceleration: Vector2::new(1.0, -1.0),
    };
    assert_eq!(c.validate_inputs(&q, &qd, &d), Ok(()));
    // Every value at 0.7 of its limit: each inside, Σ (v/L)² > ½.
    let all = |f: f64| {
        let dir = Vector2::new(0.6, 0.8);
        let desired = DesiredSample {
            position: dir * (1.5 * f),
            velocity: dir * (0.5 * f),
            acceleration: dir * (3.0 * f),
        };
        c.validate_inputs(&Vector3::repeat(2.0 * f), &Vector3::repeat(f), &desired)
    };
    assert_eq!(all(0.7), Ok(()));
    assert_eq!(all(1.0 - 1e-12), Ok(()));
    assert_eq!(all(1.0 + 1e-12), Err(StepError::OutOfRange(Input::JointPosition)));
    for (inside, outside) in [(1.0 - 1e-12, 1.0 + 1e-12)] {
        for slot in 0..3 {
            let mut a = q;
            a[slot] = -2.0 * inside;
            assert_eq!(c.validate_inputs(&a, &qd, &d), Ok(()));
            a[slot] = -2.0 * outside;
            assert_eq!(
                c.validate_inputs(&a, &qd, &d),
                Err(StepError::OutOfRange(Input::JointPosition))
            );
            let mut v = qd;
            v[slot] = inside;
            assert_eq!(c.validate_inputs(&q, &v, &d), Ok(()));
            v[slot] = outside;
            assert_eq!(
                c.validate_inputs(&q, &v, &d),
                Err(StepError::OutOfRange(Input::JointVelocity))
            );
        }
        let unit = Vector2::new(0.8, -0.6);
        for (field, limit, input) in [
            (0, 1.5, Input::DesiredPosition),
            (1, 0.5, Input::DesiredVelocity),
            (2, 3.0, Input::DesiredAcceleration),
        ] {
            let with = |scale: f64| {
                let mut s = d;
                let v = unit * (limit * scale);
                match field {
                    0 => s.position = v,
                    1 => s.velocity = v,
                    _ => s.acceleration = v,
                }
                c.validate_inputs(&q, &qd, &s)
            };
            assert_eq!(with(inside), Ok(()), "{input:?}");
            assert_eq!(with(outside), Err(StepError::OutOfRange(input)));
        }
    }
}

/// Limits of "effectively none" (the type's largest value) and tiny ones are decided exactly:
/// no square of a limit may overflow or underflow.
#[test]
fn extreme_limits_are_decided_exactly_in_f32_and_f64() {
    fn with_limits<T: Real>(l: InputLimits<T>) -> AnyController<T> {
        let mut s = ControllerSpec::<T>::paper_adaptive(T::lit(1e-4));
        s.config.limits = l;
        AnyController::new(s).expect("valid")
    }
    let q32 = Vector3::new(0.1f32, 0.5, 1.5);
    let qd32 = Vector3::new(0.1f32, -0.2, 0.3);
    let d32 = |p: Vector2<f32>| DesiredSample {
        position: p,
        velocity: Vector2::zeros(),
        acceleration: Vector2::zeros(),
    };
    // f32 with ‖x_d‖ ≤ 1e20: x_d = (f32::MAX, 0) is far outside.
    let c = with_limits(InputLimits {
        desired_position: 1e20f32,
        ..InputLimits::default()
    });
    assert_eq!(
        c.validate_inputs(&q32, &qd32, &d32(Vector2::new(f32::MAX, 0.0))),
        Err(StepError::OutOfRange(Input::DesiredPosition))
    );
    assert_eq!(
        c.validate_inputs(&q32, &qd32, &d32(Vector2::new(9e19, 0.0))),
        Ok(())
    );
    assert_eq!(
        c.validate_inputs(&q32, &qd32, &d32(Vector2::new(8e19, 8e19))),
        Err(StepError::OutOfRange(Input::DesiredPosition))
    );
    // f32::MAX as every limit: everything finite passes, nothing non-finite does.
    let m = f32::MAX;
    let c = with_limits(InputLimits {
        joint_angle: 8192.0,
        joint_velocity: m,
        desired_position: m,
        desired_velocity: m,
        desired_acceleration: m,
    });
    let huge = DesiredSample {
        position: Vector2::new(m, 0.0),
        velocity: Vector2::new(0.0, -m),
        acceleration: Vector2::new(0.7 * m, -0.7 * m),
    };
    assert_eq!(c.validate_inputs(&q32, &Vector3::repeat(m), &huge), Ok(()));
    let mut diagonal = huge;
    diagonal.position = Vector2::new(m, m);
    assert_eq!(
        c.validate_inputs(&q32, &qd32, &diagonal),
        Err(StepError::OutOfRange(Input::DesiredPosition))
    );
    let mut inf = huge;
    inf.velocity.x = f32::INFINITY;
    assert_eq!(
        c.validate_inputs(&q32, &qd32, &inf),
        Err(StepError::NonFinite(Input::DesiredVelocity))
    );
    // f64 with ‖ẍ_d‖ ≤ 1e-170: ẍ_d = (2e-170, 0) is outside, (0.5e-170, 0.5e-170) inside.
    let c = with_limits(InputLimits {
        desired_acceleration: 1e-170f64,
        ..InputLimits::default()
    });
    let (q, qd, _) = good();
    let d = |a: Vector2<f64>| DesiredSample {
        position: Vector2::new(0.5, 0.5),
        velocity: Vector2::zeros(),
        acceleration: a,
    };
    assert_eq!(
        c.validate_inputs(&q, &qd, &d(Vector2::new(2e-170, 0.0))),
        Err(StepError::OutOfRange(Input::DesiredAcceleration))
    );
    assert_eq!(
        c.validate_inputs(&q, &qd, &d(Vector2::new(0.5e-170, 0.5e-170))),
        Ok(())
    );
    assert_eq!(c.validate_inputs(&q, &qd, &d(Vector2::zeros())), Ok(()));
    // The smallest positive limit.
    let c = with_limits(InputLimits {
        desired_velocity: f64::MIN_POSITIVE,
        ..InputLimits::default()
    });
    let mut s = d(Vector2::zeros());
    s.velocity = Vector2::new(f64::MIN_POSITIVE, 0.0);
    assert_eq!(c.validate_inputs(&q, &qd, &s), Ok(()));
    s.velocity = Vector2::new(f64::MIN_POSITIVE, f64::MIN_POSITIVE);
    assert_eq!(
        c.validate_inputs(&q, &qd, &s),
        Err(StepError::OutOfRange(Input::DesiredVelocity))
    );
}

#[test]
fn step_errors_say_in_words_which_input() {
    let e = StepError::OutOfRange(Input::JointVelocity);
    assert_eq!(
        e.to_string(),
        "the measured joint velocity θ̇ is outside the range set in `limits`"
    );
    assert!(StepError::NonFinite(Input::DesiredPosition)
        .to_string()
        .starts_with("the desired position x_d is not finite"));
}
