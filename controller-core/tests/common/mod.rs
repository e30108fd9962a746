//! Helpers shared by the verification tests: the paper's set-up, and the plant and RK4 of
//! `controller_core::plant` with infallible signatures.
#![allow(dead_code)]

use controller_core::plant::{rk4_step, Plant};
use controller_core::*;
use core::convert::Infallible;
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

/// Plant state [θ, θ̇] → [θ̇, θ̈] under torque τ (the paper's arm, no faults).
pub fn plant_rhs(state: &SVector<f64, 6>, tau: &Vector3<f64>) -> SVector<f64, 6> {
    Plant::new(geometry(), params())
        .derivative(0.0, state, tau)
        .expect("M is positive definite")
}

/// One RK4 step of dx/dt = f(t, x).
pub fn rk4<const N: usize>(
    f: &impl Fn(f64, &SVector<f64, N>) -> SVector<f64, N>,
    t: f64,
    x: &SVector<f64, N>,
    h: f64,
) -> SVector<f64, N> {
    let mut f = |t: f64, x: &SVector<f64, N>| Ok::<_, Infallible>(f(t, x));
    rk4_step(&mut f, t, x, h).unwrap_or_else(|e| match e {})
}

pub fn split(state: &SVector<f64, 6>) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::new(state[0], state[1], state[2]),
        Vector3::new(state[3], state[4], state[5]),
    )
}
