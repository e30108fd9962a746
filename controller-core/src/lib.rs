//! Adaptive task-space control of a kinematically redundant 3R arm with an asymptotically
//! stable null-space (sub-task) controller — `no_std`, no allocation, no panics.
//!
//! | equation | where |
//! |---|---|
//! | (7) J⁺, P = I − J⁺J, d(J⁺)/dt | [`linalg::pseudo_inverse`] |
//! | (9)–(14) e, r_a, r; (17) exact-model τ; (23) h; (34) adaptive τ | [`control::law`] |
//! | (35) φ̂̇ = ΓYᵀr and its discretisation | [`control::controller`] |
//! | (16) regressor Y | [`model::regressor`] |
//! | (1), Section V: M, C, G, F_d | [`model::dynamics`] |
//! | (47), (48): x, J, J̇ | [`model::kinematics`] |
//! | (20), (21), (49): y_s, J_s | [`subtask`] |
//! | Section V desired circle | [`trajectory`] |
//! | sampled-data stability of K_r vs T_s (not in the paper) | [`stability`] |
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
pub mod joint;
pub mod linalg;
pub mod model;
pub mod scalar;
pub mod stability;
pub mod subtask;
pub mod supervision;
pub mod trajectory;

pub use control::config::{
    AdaptationConfig, ControllerConfig, Gains, ModelKnowledge, NullSpaceLaw, ParameterBounds,
};
pub use control::controller::{Controller, StepOutput};
pub use control::law::{Evaluation, Flags};
pub use error::{ConfigError, Input, StepError};
pub use model::params::{
    ArmGeometry, DynamicParameters, ParameterVector, PhysicalParameters, PARAMETER_COUNT,
};
pub use scalar::Real;
pub use subtask::{AnySubTask, Joint, JointLimitBand, JointTarget, SubTask, ToolOrientation, UnitSubTask};
pub use trajectory::{AnyTrajectory, Circle, DesiredSample, QuinticMove, Trajectory};
