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

/// An exact-model configuration with wide limits (the identities hold for unclipped τ).
pub fn exact_config(law: NullSpaceLaw) -> ControllerConfig<f64> {
    let mut c = ControllerConfig::paper_adaptive(1e-4);
    c.model = ModelKnowledge::Exact(params());
    c.null_space = law;
    c.torque_limit = [1e9; 3];
    c
}

/// Plant state [θ, θ̇] → [θ̇, θ̈] under torque τ.
pub fn plant_rhs(state: &SVector<f64, 6>, tau: &Vector3<f64>) -> SVector<f64, 6> {
    plant_rhs_with(&params(), state, tau)
}

/// [`plant_rhs`] for an arm with parameters `p` (a perturbed or loaded plant).
pub fn plant_rhs_with(
    p: &DynamicParameters<f64>,
    state: &SVector<f64, 6>,
    tau: &Vector3<f64>,
) -> SVector<f64, 6> {
    let q = Vector3::new(state[0], state[1], state[2]);
    let qd = Vector3::new(state[3], state[4], state[5]);
    let trig = JointTrig::new(&q);
    let qdd = forward_dynamics(&geometry(), p, &trig, &qd, tau).expect("M is positive definite");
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
