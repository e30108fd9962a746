//! Fuzzing the step: a million random inputs — finite, huge, NaN, ±∞, outside
//! the workspace, at singular poses — in f32 and f64. Never a panic; every accepted step
//! returns a finite τ within the limits; every rejected one leaves the state unchanged.

mod common;

use common::params;
use controller_core::*;
use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;

/// Cases per scalar type; 2 × 500 000 = 10⁶ in all.
const CASES: u32 = 500_000;
const LIMIT: f64 = 30.0;

fn wild() -> impl Strategy<Value = f64> + Clone {
    prop_oneof![
        6 => -4.0..4.0f64,
        1 => -1e4..1e4f64,
        1 => prop_oneof![Just(0.0), Just(std::f64::consts::PI), Just(-std::f64::consts::PI), Just(1e-300)],
        1 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY), Just(f64::MAX), Just(-1e30)],
    ]
}

fn v3() -> impl Strategy<Value = [f64; 3]> {
    [wild(), wild(), wild()]
}
fn v2() -> impl Strategy<Value = [f64; 2]> {
    [wild(), wild()]
}

/// 0: no sub-task, 1: law (23), 2: Remark 4.
fn law() -> impl Strategy<Value = u8> {
    0..3u8
}

fn subtask() -> impl Strategy<Value = AnySubTask<f64>> {
    prop_oneof![
        (-3.0..3.0f64).prop_map(|t| AnySubTask::JointTarget(JointTarget {
            joint: Joint::Second,
            target: t
        })),
        (-3.0..3.0f64).prop_map(|t| AnySubTask::ToolOrientation(ToolOrientation { target: t })),
        Just(AnySubTask::JointLimitBand(JointLimitBand {
            lower: [-1.0, 0.2, 0.2],
            upper: [1.0, 2.0, 2.0]
        })),
    ]
}

fn cast(s: &AnySubTask<f64>) -> AnySubTask<f32> {
    match *s {
        AnySubTask::JointTarget(j) => AnySubTask::JointTarget(JointTarget {
            joint: j.joint,
            target: j.target as f32,
        }),
        AnySubTask::ToolOrientation(o) => AnySubTask::ToolOrientation(ToolOrientation {
            target: o.target as f32,
        }),
        AnySubTask::JointLimitBand(b) => AnySubTask::JointLimitBand(JointLimitBand {
            lower: b.lower.map(|v| v as f32),
            upper: b.upper.map(|v| v as f32),
        }),
    }
}

fn spec<T: Real>(law: u8, exact: bool, subtask: AnySubTask<T>) -> ControllerSpec<T> {
    let mut c = ControllerSpec::<T>::paper_adaptive(T::lit(1e-4));
    c.null_space = match law {
        0 => NullSpaceChoice::None,
        1 => NullSpaceChoice::Asymptotic { subtask },
        _ => NullSpaceChoice::Remark4 { subtask },
    };
    c.config.torque_limit = [T::lit(LIMIT); 3];
    if exact {
        let p = params();
        c.model = ModelKnowledge::Exact(DynamicParameters {
            beta: p.beta.map(T::lit),
            p: p.p.map(T::lit),
            friction: p.friction.map(T::lit),
            gravity_moment: p.gravity_moment.map(T::lit),
        });
    } else if let ModelKnowledge::Adaptive(a) = &mut c.model {
        a.initial_estimate = params().to_vector().map(T::lit);
    }
    c
}

fn fuzz_one<T: Real>(
    law: u8,
    exact: bool,
    task: AnySubTask<T>,
    q: [f64; 3],
    qd: [f64; 3],
    d: ([f64; 2], [f64; 2], [f64; 2]),
) -> Result<(), TestCaseError> {
    let mut c =
        AnyController::new(spec::<T>(law, exact, task)).map_err(|e| TestCaseError::fail(e.to_string()))?;
    let lit3 = |v: [f64; 3]| Vector3::new(T::lit(v[0]), T::lit(v[1]), T::lit(v[2]));
    let lit2 = |v: [f64; 2]| Vector2::new(T::lit(v[0]), T::lit(v[1]));
    let desired = DesiredSample {
        position: lit2(d.0),
        velocity: lit2(d.1),
        acceleration: lit2(d.2),
    };
    // Run twice so that the second step starts from an updated estimate.
    for _ in 0..2 {
        let before = *c.parameters();
        match c.step(&lit3(q), &lit3(qd), &desired) {
            Ok(out) => {
                for t in out.torque.iter() {
                    prop_assert!(t.finite() && t.to_f64().abs() <= LIMIT, "τ = {}", out.torque);
                }
                prop_assert!(c.parameters().iter().all(|v| v.finite()));
            }
            Err(_) => prop_assert_eq!(*c.parameters(), before, "rejected step changed φ̂"),
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn fuzz_step_f64(law in law(), exact in any::<bool>(), task in subtask(), q in v3(), qd in v3(), p in v2(), v in v2(), a in v2()) {
        fuzz_one::<f64>(law, exact, task, q, qd, (p, v, a))?;
    }

    #[test]
    fn fuzz_step_f32(law in law(), exact in any::<bool>(), task in subtask(), q in v3(), qd in v3(), p in v2(), v in v2(), a in v2()) {
        fuzz_one::<f32>(law, exact, cast(&task), q, qd, (p, v, a))?;
    }
}
