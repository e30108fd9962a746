//! Adaptive task-space control of a kinematically redundant 3R arm with an asymptotically
//! stable null-space (sub-task) controller — `no_std`, no allocation, no panics.
//!
//! | equation | where |
//! |---|---|
//! | (7) J⁺, P = I − J⁺J, d(J⁺)/dt | [`linalg::pseudo_inverse`] |
//! | (9)–(14) e, r, (17) exact-model τ, (34) adaptive τ | [`control::law`] |
//! | (13) r_a with (23) h, Remark 4, ṙ_a | [`control::null_space`] |
//! | (35) φ̂̇ = ΓYᵀr and its discretisation | [`control::adaptation`] |
//! | the per-tick step: validate, evaluate, clip, update | [`control::controller`] |
//! | (16) regressor Y | [`model::regressor`] |
//! | (1), Section V: M, C, G, F_d | [`model::dynamics`] |
//! | (47), (48): x, J, J̇ | [`model::kinematics`] |
//! | (20), (21), (49): y_s, J_s | [`subtask`] |
//! | Section V desired circle | [`trajectory`] |
//! | sampled-data stability of K_r vs T_s (not in the paper) | [`stability`] |
//! | (1) with the true parameters and the world's faults, RK4: the simulated arm | [`plant`] |
//! | identification: filtered regressor, recursive least squares, composite term, excitation (not in the paper) | [`identification`] |
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![warn(missing_docs)]
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

pub mod control;
pub mod error;
pub mod identification;
pub mod joint;
pub mod linalg;
pub mod model;
pub mod plant;
pub mod scalar;
pub mod stability;
pub mod subtask;
pub mod supervision;
pub mod trajectory;

pub use control::adaptation::{
    AdaptationConfig, Adaptive, Composite, CompositeConfig, ExactModel, LeastSquaresGain, ParameterBounds,
    ParameterLaw, StepSignals,
};
pub use control::any::{AnyController, ControllerSpec, ModelKnowledge, NullSpaceChoice};
pub use control::config::{ControllerConfig, Gains, InputLimits};
pub use control::controller::{Controller, StepDiagnostics, StepOutput, TaskController};
pub use control::law::{Evaluation, Flags};
pub use control::null_space::{Asymptotic, AsymptoticByDefinition, NoSubTask, NullSpace, Remark4};
pub use control::split_composite::{CompositeBackground, CompositeBlock, EstimateIncrement, SplitComposite};
pub use error::{ConfigError, Input, StepError};
pub use joint::{Joint, JointSelector};
pub use linalg::pseudo_inverse::SingularityConfig;
pub use model::dynamics::CoriolisForm;
pub use model::params::{
    ArmGeometry, DynamicParameters, ParameterVector, PhysicalParameters, PARAMETER_COUNT,
};
/// The linear-algebra crate of every public type, so that users need not pin its version.
pub use nalgebra;
pub use scalar::Real;
pub use subtask::{AnySubTask, JointLimitBand, JointTarget, SubTask, ToolOrientation, UnitSubTask};
pub use trajectory::{
    AnyTrajectory, Circle, DesiredSample, QuinticMove, Recurrence, Trajectory, TrajectoryClock,
};
