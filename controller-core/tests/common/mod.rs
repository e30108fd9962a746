//! Helpers shared by the verification tests: the paper's set-up, a plant and RK4.
#![allow(dead_code)]

use controller_core::model::dynamics::forward_dynamics;
use controller_core::model::trig::JointTrig;
use controller_core::*;
use nalgebra::{SVector, Vector3};

pub fn geometry() -> ArmGeometry<f64> {
    ArmGeometry::paper()
}

pub fn params() -> DynamicParameters<f64> {
    DynamicParameters::paper()
}

pub fn paper_subtask() -> AnySubTask<f64> {
    AnySubTask::JointTarget(JointTarget {
        joint: Joint::Second,
        target: 1.0,
    })
}

/// Law (23) with the paper's sub-task.
pub fn asymptotic() -> NullSpaceChoice<f64> {
    NullSpaceChoice::Asymptotic {
        subtask: paper_subtask(),
    }
}

/// Remark 4's law with the paper's sub-task.
pub fn remark4() -> NullSpaceChoice<f64> {
    NullSpaceChoice::Remark4 {
        subtask: paper_subtask(),
    }
}

/// An exact-model controller with wide limits (the identities hold for unclipped τ).
pub fn exact_spec(null_space: NullSpaceChoice<f64>) -> ControllerSpec<f64> {
    let mut s = ControllerSpec::paper_adaptive(1e-4);
    s.model = ModelKnowledge::Exact(params());
    s.null_space = null_space;
    s.config.torque_limit = [1e9; 3];
    s
}

/// [`exact_spec`] built.
pub fn exact(null_space: NullSpaceChoice<f64>) -> AnyController<f64> {
    AnyController::new(exact_spec(null_space)).expect("valid")
}

/// The paper's adaptive controller (set 2) at 10 kHz with its parameters changed by `edit`.
pub fn adaptive_with(edit: impl FnOnce(&mut ControllerSpec<f64>)) -> AnyController<f64> {
    let mut s = ControllerSpec::paper_adaptive(1e-4);
    edit(&mut s);
    AnyController::new(s).expect("valid")
}

/// The adaptation settings of a spec (panics for an exact-model spec: tests only).
pub fn adaptation(spec: &mut ControllerSpec<f64>) -> &mut AdaptationConfig<f64> {
    match &mut spec.model {
        ModelKnowledge::Adaptive(a) => a,
        ModelKnowledge::Exact(_) => panic!("not adaptive"),
    }
}

/// Plant state [θ, θ̇] → [θ̇, θ̈] under torque τ.
pub fn plant_rhs(state: &SVector<f64, 6>, tau: &Vector3<f64>) -> SVector<f64, 6> {
    let q = Vector3::new(state[0], state[1], state[2]);
    let qd = Vector3::new(state[3], state[4], state[5]);
    let trig = JointTrig::new(&q);
    let qdd = forward_dynamics(&geometry(), &params(), &trig, &qd, tau).expect("M is positive definite");
    SVector::<f64, 6>::from([qd.x, qd.y, qd.z, qdd.x, qdd.y, qdd.z])
}

/// One classical RK4 step of dx/dt = f(t, x).
pub fn rk4<const N: usize>(
    f: &impl Fn(f64, &SVector<f64, N>) -> SVector<f64, N>,
    t: f64,
    x: &SVector<f64, N>,
    h: f64,
) -> SVector<f64, N> {
    let k1 = f(t, x);
    let k2 = f(t + h / 2.0, &(x + k1 * (h / 2.0)));
    let k3 = f(t + h / 2.0, &(x + k2 * (h / 2.0)));
    let k4 = f(t + h, &(x + k3 * h));
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

pub fn split(state: &SVector<f64, 6>) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::new(state[0], state[1], state[2]),
        Vector3::new(state[3], state[4], state[5]),
    )
}
