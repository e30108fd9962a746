//! Helpers shared by the verification tests: the paper's set-up, and the plant and RK4 of
//! `controller_core::plant` with infallible signatures.
#![allow(dead_code)]

use controller_core::identification::excitation::FourierTrajectory;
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
        ModelKnowledge::Adaptive(a) | ModelKnowledge::Composite { adaptation: a, .. } => a,
        ModelKnowledge::Exact(_) => panic!("not adaptive"),
    }
}

/// Plant state [θ, θ̇] → [θ̇, θ̈] under torque τ (the paper's arm, no faults).
pub fn plant_rhs(state: &SVector<f64, 6>, tau: &Vector3<f64>) -> SVector<f64, 6> {
    plant_rhs_with(&params(), state, tau)
}

/// [`plant_rhs`] for an arm with parameters `p` (a perturbed or loaded plant).
pub fn plant_rhs_with(
    p: &DynamicParameters<f64>,
    state: &SVector<f64, 6>,
    tau: &Vector3<f64>,
) -> SVector<f64, 6> {
    Plant::new(geometry(), *p)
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

/// The exciting trajectory `host-sim excite --seed 1` designed (host-sim/scenarios/excite.toml).
pub fn exciting() -> FourierTrajectory<f64> {
    FourierTrajectory {
        center: [0.5436686560987373, 0.5021674670756061],
        base_frequency: 0.6283185307179586,
        sine: [
            [0.00018913804572257245, -0.2564715331309502],
            [0.07917232791729148, 0.045642906240026815],
            [-0.02358583791185169, 0.08687357159634981],
            [0.04178909022736494, 0.001170662253668087],
            [-0.00025480622755824064, 0.03468010809929007],
        ],
        cosine: [
            [0.01522273069092676, 0.21823428598129632],
            [-0.11971098573159596, 0.10186475392794984],
            [0.0423805639019343, -0.09336507304597737],
            [-0.03480122622433554, 0.07188066916462785],
            [-0.10378341342493619, -0.04270046528470878],
        ],
        ramp_rate: 1.0,
    }
}

/// The state on the exciting trajectory's start that has no task error: θ(0) of excite.toml.
pub const EXCITE_START: [f64; 3] = [0.1, 0.5, 1.5];

/// Set 2 at 10 kHz (the paper's circle, sub-task θ₂ → 1, φ̂(0) = 0) for 50 s with `model` (a
/// split composite law's background served right after each step, as host-sim does): max ‖e‖
/// after 10 s, and ‖φ̂ − φ‖/‖φ‖ without f_d2 at the end (θ₂ is held: f_d2 is not excited).
pub fn set2_run<T: controller_core::scalar::Real>(model: ModelKnowledge<T>) -> (f64, f64) {
    let mut spec = ControllerSpec::<T>::paper_adaptive(T::lit(1e-4));
    spec.model = model;
    let mut ctl = AnyController::new(spec).expect("valid");
    let mut background = ctl.composite_background();
    let circle = Circle::<T>::paper();
    let mut x = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.0, 0.0, 0.0]);
    let mut worst = 0.0f64;
    for k in 0..500_000usize {
        let t = k as f64 * 1e-4;
        let (q, qd) = split(&x);
        let out = ctl
            .step(&q.map(T::lit), &qd.map(T::lit), &circle.sample(T::lit(t)))
            .expect("step");
        if let Some(b) = background.as_mut() {
            ctl.serve_background(b).expect("background");
        }
        if t >= 10.0 {
            worst = worst.max(out.task_error.map(|v| v.to_f64()).norm());
        }
        let tau = out.torque.map(|v| v.to_f64());
        x = rk4(&|_t, s: &SVector<f64, 6>| plant_rhs(s, &tau), t, &x, 1e-4);
    }
    let mut tilde = ctl.parameters().map(|v| v.to_f64()) - params().to_vector();
    let mut truth = params().to_vector();
    tilde[7] = 0.0;
    truth[7] = 0.0;
    (worst, tilde.norm() / truth.norm())
}
