//! What the Cortex-M benchmark measures, shared by the firmware (`src/main.rs`), the host
//! tests and the host criterion benchmarks: the joint states, the four controller
//! configurations and the accuracy measure. Portable (`no_std`, generic over f32/f64).
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

use controller_core::{
    joint, AdaptationConfig, Adaptive, AnyController, Asymptotic, Circle, ConfigError, Controller,
    ControllerConfig, ControllerSpec, DesiredSample, DynamicParameters, ExactModel, JointTarget,
    ModelKnowledge, NoSubTask, NullSpaceChoice, ParameterVector, Real, Trajectory,
};
use nalgebra::Vector3;

pub mod supervision;

/// One joint state of the benchmark: θ, θ̇ and the time on the paper's circle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchState {
    /// θ in rad.
    pub theta: [f64; 3],
    /// θ̇ in rad/s (nonzero, so that J̇, C and ṙ_a do real work).
    pub theta_dot: [f64; 3],
    /// t in s: x_d, ẋ_d, ẍ_d are the paper's circle at t.
    pub time: f64,
}

/// The states every function is measured at; the report takes the maximum over them.
/// The first three are the ones the issue asks for; the fourth lies inside the damping
/// zone near the stretched-out singularity (det JJᵀ < ε), so the damped branch of the
/// pseudo-inverse is part of the maximum too.
pub const STATES: [BenchState; 4] = [
    BenchState {
        theta: [0.1, 0.5, 1.5],
        theta_dot: [0.3, -0.2, 0.5],
        time: 0.7,
    },
    BenchState {
        theta: [-0.2, 1.0, 1.2],
        theta_dot: [-0.4, 0.6, -0.3],
        time: 2.0,
    },
    BenchState {
        theta: [-0.13, 1.0, 0.81],
        theta_dot: [0.25, 0.1, -0.6],
        time: 5.0,
    },
    BenchState {
        theta: [0.3, 0.05, 0.04],
        theta_dot: [0.2, -0.1, 0.15],
        time: 3.0,
    },
];

/// Number of [`STATES`] named by the issue (the accuracy goal applies to these).
pub const REQUIRED_STATES: usize = 3;

/// Index of the state in the damping zone; the steps measured there are reported under
/// their own keys (`emk_step_damped`, …), so that the regular and the worst case are both
/// visible.
pub const DAMPED_STATE: usize = 3;

/// The report key of `function` measured at state `state`: `<function>_damped` for the
/// steps and the servo loop at [`DAMPED_STATE`], `function` otherwise.
pub fn report_key(function: &str, state: usize) -> (&str, &'static str) {
    let split = function.ends_with("step")
        || function.ends_with("subtask")
        || function.starts_with("servo_loop_iteration");
    if state == DAMPED_STATE && split {
        (function, "_damped")
    } else {
        (function, "")
    }
}

impl BenchState {
    /// θ in the scalar type of the controller.
    pub fn theta<T: Real>(&self) -> Vector3<T> {
        Vector3::from(self.theta.map(T::lit))
    }

    /// θ̇ in the scalar type of the controller.
    pub fn theta_dot<T: Real>(&self) -> Vector3<T> {
        Vector3::from(self.theta_dot.map(T::lit))
    }

    /// x_d, ẋ_d, ẍ_d on the paper's circle at [`Self::time`].
    pub fn desired<T: Real>(&self) -> DesiredSample<T> {
        Circle::paper().sample(T::lit(self.time))
    }
}

/// The controller configurations that are measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepKind {
    /// Exact-model law (17), sub-task θ₂ → 1 rad with the asymptotic law (23).
    Exact,
    /// Exact-model law, no sub-task (h = 0).
    ExactNoSubtask,
    /// Adaptive law (34)–(35), sub-task θ₂ → 1 rad with (23).
    Adaptive,
    /// Adaptive law, no sub-task.
    AdaptiveNoSubtask,
}

impl StepKind {
    /// All four, in report order.
    pub const ALL: [StepKind; 4] = [
        StepKind::Exact,
        StepKind::ExactNoSubtask,
        StepKind::Adaptive,
        StepKind::AdaptiveNoSubtask,
    ];

    /// The function key in the report.
    pub fn key(self) -> &'static str {
        match self {
            StepKind::Exact => "emk_step",
            StepKind::ExactNoSubtask => "emk_step_no_subtask",
            StepKind::Adaptive => "adaptive_step",
            StepKind::AdaptiveNoSubtask => "adaptive_step_no_subtask",
        }
    }

    /// The controller as a value: the paper's (Section V) at T_s = 100 µs.
    pub fn spec<T: Real>(self) -> ControllerSpec<T> {
        let mut c = ControllerSpec::paper_adaptive(T::lit(1e-4));
        if matches!(self, StepKind::Exact | StepKind::ExactNoSubtask) {
            c.model = ModelKnowledge::Exact(DynamicParameters::paper());
        }
        if matches!(self, StepKind::ExactNoSubtask | StepKind::AdaptiveNoSubtask) {
            c.null_space = NullSpaceChoice::None;
        }
        c
    }

    /// The controller (built at run time, for host tests and benchmarks), with φ̂ =
    /// [`adaptive_estimate`] for the adaptive laws (a mid-run estimate, so that Yφ̂ is not
    /// trivially zero).
    pub fn controller<T: Real>(self) -> Result<AnyController<T>, ConfigError> {
        let mut c = AnyController::new(self.spec())?;
        if matches!(self, StepKind::Adaptive | StepKind::AdaptiveNoSubtask) {
            c.set_parameters(adaptive_estimate())?;
        }
        Ok(c)
    }
}

/// The paper's sub-task (49) y_s = θ₂ − 1 under law (23), its joint fixed at compile time (as
/// firmware names it).
pub type PaperSubTask<T> = Asymptotic<JointTarget<T, joint::Second>>;

/// [`PaperSubTask`].
pub fn paper_subtask<T: Real>() -> PaperSubTask<T> {
    Asymptotic(JointTarget {
        joint: joint::Second,
        target: T::one(),
    })
}

/// The four measured controllers as firmware builds them, typed (φ̂ as in
/// [`StepKind::controller`]).
#[derive(Clone, Debug)]
pub struct Controllers<T: Real> {
    /// [`StepKind::Exact`].
    pub exact: Controller<T, ExactModel<T>, PaperSubTask<T>>,
    /// [`StepKind::ExactNoSubtask`].
    pub exact_no_subtask: Controller<T, ExactModel<T>, NoSubTask>,
    /// [`StepKind::Adaptive`].
    pub adaptive: Controller<T, Adaptive<T>, PaperSubTask<T>>,
    /// [`StepKind::AdaptiveNoSubtask`].
    pub adaptive_no_subtask: Controller<T, Adaptive<T>, NoSubTask>,
}

impl<T: Real> Controllers<T> {
    /// All four.
    pub fn new() -> Result<Self, ConfigError> {
        let config = ControllerConfig::paper(T::lit(1e-4));
        let exact = || ExactModel::new(&DynamicParameters::paper());
        let adaptive = || {
            let mut a = Adaptive::new(AdaptationConfig::paper());
            controller_core::ParameterLaw::set_parameters(&mut a, adaptive_estimate())?;
            Ok::<_, ConfigError>(a)
        };
        Ok(Self {
            exact: Controller::new(config, exact(), paper_subtask())?,
            exact_no_subtask: Controller::new(config, exact(), NoSubTask)?,
            adaptive: Controller::new(config, adaptive()?, paper_subtask())?,
            adaptive_no_subtask: Controller::new(config, adaptive()?, NoSubTask)?,
        })
    }

    /// One step of the controller of `kind`.
    pub fn step(
        &mut self,
        kind: StepKind,
        state: &BenchState,
    ) -> Result<controller_core::StepOutput<T>, controller_core::StepError> {
        let (q, qd, d) = (state.theta(), state.theta_dot(), state.desired());
        match kind {
            StepKind::Exact => self.exact.step(&q, &qd, &d),
            StepKind::ExactNoSubtask => self.exact_no_subtask.step(&q, &qd, &d),
            StepKind::Adaptive => self.adaptive.step(&q, &qd, &d),
            StepKind::AdaptiveNoSubtask => self.adaptive_no_subtask.step(&q, &qd, &d),
        }
    }
}

/// φ̂ used by the adaptive benchmarks: 0.8 × the paper's φ.
pub fn adaptive_estimate<T: Real>() -> ParameterVector<T> {
    DynamicParameters::<T>::paper().to_vector() * T::lit(0.8)
}

/// ‖τ − τ_ref‖∞ / ‖τ_ref‖∞ (norm-wise relative error; component-wise would divide by
/// torques that happen to be near zero).
pub fn relative_error(tau: [f64; 3], reference: [f64; 3]) -> f64 {
    let mut num = 0.0f64;
    let mut den = 0.0f64;
    for (a, b) in tau.iter().zip(reference.iter()) {
        let d = a - b;
        num = if d.abs() > num { d.abs() } else { num };
        den = if b.abs() > den { b.abs() } else { den };
    }
    if den > 0.0 {
        num / den
    } else {
        num
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The accuracy goal: τ of the f32 step within 1e-4 (relative) of the f64
    /// step at the states of the issue (the firmware measures the same on the target).
    #[test]
    fn f32_step_matches_f64_reference() {
        for kind in StepKind::ALL {
            for (i, s) in STATES.iter().enumerate().take(REQUIRED_STATES) {
                let mut c32 = kind.controller::<f32>().unwrap();
                let mut c64 = kind.controller::<f64>().unwrap();
                let t32 = c32.step(&s.theta(), &s.theta_dot(), &s.desired()).unwrap().torque;
                let t64 = c64.step(&s.theta(), &s.theta_dot(), &s.desired()).unwrap().torque;
                let err = relative_error(t32.map(f64::from).into(), t64.into());
                assert!(err < 1e-4, "{} state {i}: relative error {err:e}", kind.key());
                assert!(t64.norm() > 1.0, "τ should not be trivially small");
            }
        }
    }

    #[test]
    fn every_state_is_accepted_and_the_last_is_damped() {
        for kind in StepKind::ALL {
            for s in &STATES {
                kind.controller::<f32>()
                    .unwrap()
                    .step(&s.theta(), &s.theta_dot(), &s.desired())
                    .unwrap();
            }
        }
        let s = &STATES[3];
        let out = StepKind::Exact
            .controller::<f32>()
            .unwrap()
            .step(&s.theta(), &s.theta_dot(), &s.desired())
            .unwrap();
        assert!(out.flags.singular);
    }

    #[test]
    fn damped_state_has_its_own_keys_for_the_steps() {
        assert_eq!(report_key("emk_step", DAMPED_STATE), ("emk_step", "_damped"));
        assert_eq!(report_key("adaptive_step_no_subtask", DAMPED_STATE).1, "_damped");
        assert_eq!(report_key("servo_loop_iteration", DAMPED_STATE).1, "_damped");
        assert_eq!(report_key("emk_step", 0).1, "");
        assert_eq!(report_key("pseudo_inverse", DAMPED_STATE).1, "");
    }

    #[test]
    fn the_typed_controllers_are_the_run_time_ones() {
        let mut typed = Controllers::<f64>::new().unwrap();
        for kind in StepKind::ALL {
            let mut any = kind.controller::<f64>().unwrap();
            for s in &STATES {
                let a = any.step(&s.theta(), &s.theta_dot(), &s.desired()).unwrap();
                let b = typed.step(kind, s).unwrap();
                assert_eq!(a, b, "{}", kind.key());
            }
        }
    }

    #[test]
    fn relative_error_is_normwise() {
        assert_eq!(relative_error([1.0, 2.0, 0.0], [1.0, 2.0, 0.0]), 0.0);
        assert!((relative_error([1.0, 2.1, 0.0], [1.0, 2.0, 0.0]) - 0.05).abs() < 1e-12);
    }
}
