//! One configuration of the arm for every binary: geometry, nominal parameters, gains,
//! sub-task, trajectory, drive and fault limits. `board::ARM` holds the one read from
//! `arm.toml` at build time; a stored configuration of this type overrides it at run time.

use crate::motor::MotorConfig;
use controller_core::{ArmGeometry, Circle, DynamicParameters, Gains, JointTarget, PARAMETER_COUNT};

/// Fault limits (see `ServoConfig`).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Limits {
    /// |x_d − x| above this latches `TrackingError`, m.
    pub max_task_error: f32,
    /// This many bad frames in a row on one joint latch `EncoderLost`.
    pub max_consecutive_bad_frames: u8,
    /// Below this |θ̇| a joint at its torque limit counts as stalled, rad/s.
    pub stall_speed: f32,
    /// For this long, s.
    pub stall_time: f32,
}

/// The arm and its drives.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ArmConfig {
    /// Link lengths and g.
    pub geometry: ArmGeometry<f32>,
    /// Nominal lumped parameters (the stability gate's; the simulated arm's).
    pub parameters: DynamicParameters<f32>,
    /// α, K_r, k_s.
    pub gains: Gains<f32>,
    /// Γ of (35), in the order of φ.
    pub adaptation_gains: [f32; PARAMETER_COUNT],
    /// y_s = θ_joint − target.
    pub subtask: JointTarget<f32>,
    /// x_d.
    pub trajectory: Circle<f32>,
    /// Every joint's drive (its gear ratio is also the encoder's).
    pub drive: MotorConfig,
    /// θ at power-up, where the arm is homed, rad.
    pub home: [f32; 3],
    /// Fault limits.
    pub limits: Limits,
}
