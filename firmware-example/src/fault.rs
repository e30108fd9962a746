//! Fault codes the servo loop latches, and why arming or building it was refused.

use crate::motors::OutputKind;
use controller_core::stability::SampledDataReport;
use controller_core::{ConfigError, Joint, StepError};

/// `embedded_hal::spi::ErrorKind`, mirrored so that it can derive `defmt::Format`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum SpiFault {
    /// Data arrived before the previous word was read.
    Overrun,
    /// Multiple masters on the bus.
    ModeFault,
    /// Frame format error.
    FrameFormat,
    /// Chip-select error.
    ChipSelectFault,
    /// Anything else the HAL reports.
    Other,
}

impl From<embedded_hal::spi::ErrorKind> for SpiFault {
    fn from(k: embedded_hal::spi::ErrorKind) -> Self {
        use embedded_hal::spi::ErrorKind as K;
        match k {
            K::Overrun => SpiFault::Overrun,
            K::ModeFault => SpiFault::ModeFault,
            K::FrameFormat => SpiFault::FrameFormat,
            K::ChipSelectFault => SpiFault::ChipSelectFault,
            _ => SpiFault::Other,
        }
    }
}

/// Why one encoder sample was dropped (the HAL error reduced to its kind).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum SampleError {
    /// The SPI transfer failed.
    Communication(SpiFault),
    /// The answer frame had odd parity.
    Parity,
    /// The sensor raised its error flag (ERRFL value).
    Sensor(u16),
    /// A valid frame whose angle is further from the last good one than the joint can move
    /// in the time between them (`ServoConfig::max_joint_speed`): a corrupt value.
    Implausible,
    /// Valid frames whose reading (angle and velocity estimate) repeated bit for bit for the
    /// supervisor's `frozen_time`: a stuck sensor (a live one never repeats itself, its noise
    /// changes the reading every sample).
    Frozen,
}

/// A latched fault: outputs are in the safe state (zero torque, drivers disabled) until the
/// application clears it and arms again.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Fault {
    /// `max_consecutive_bad_frames` bad samples in a row on `joint`, or (`last: Frozen`) the
    /// supervisor found its reading frozen.
    EncoderLost {
        /// The joint.
        joint: Joint,
        /// The last sample error.
        last: SampleError,
    },
    /// A step took longer than the deadline (ODrive's CONTROL_DEADLINE_MISSED).
    DeadlineMissed {
        /// The step's duration, in counts of the board's cycle counter.
        duration: u32,
        /// The deadline, same unit.
        deadline: u32,
    },
    /// The controller refused its inputs or produced a non-finite value.
    Controller(StepError),
    /// Writing a motor output (PWM, direction or enable) failed on `joint`.
    MotorOutput {
        /// The joint.
        joint: Joint,
        /// Which output.
        output: OutputKind,
    },
    /// |e| = |x_d − x| (from the encoders) exceeded `max_task_error`: the arm is not
    /// following (blocked, a wrong sign, an unstable loop).
    TrackingError {
        /// |e| at the trip, µm.
        error_um: u32,
    },
    /// Joint `joint`'s torque stayed at its limit while its measured speed stayed below
    /// `StallCheck::speed` for `StallCheck::ticks` ticks: the joint is blocked or its encoder
    /// is stuck (the drive pushes, the angle does not move).
    Stalled {
        /// The joint.
        joint: Joint,
    },
    /// The supervisor saw a sudden external torque that is not a load (contact with the
    /// environment); `joint` is the most distal joint that feels it.
    Collision {
        /// The joint.
        joint: Joint,
    },
    /// The supervisor's residual shows a torque on `joint` alone, against the torque it is
    /// commanded: its drive does not deliver (a lost phase, a wrong current limit, a slipping
    /// gear) or the joint brakes itself.
    TorqueMismatch {
        /// The joint.
        joint: Joint,
    },
    /// `joint`'s measured angle left its hard limits (the supervisor's `limits`).
    JointLimit {
        /// The joint.
        joint: Joint,
    },
    /// `joint`'s measured speed exceeded its limit (the supervisor's `limits.max_speed`).
    OverSpeed {
        /// The joint.
        joint: Joint,
    },
    /// The supervisor saw a load change (a sudden downward force at the tip) and the
    /// reactions are set to stop for it (by default a load change only updates the
    /// supervisor's model and latches nothing).
    LoadChange {
        /// The joint.
        joint: Joint,
    },
}

impl Fault {
    /// A stable numeric code for logs, a status register or a host protocol:
    /// `0x01jj` encoder lost on joint jj (also frozen), `0x0200` deadline, `0x03nn`
    /// controller, `0x04jj` motor (also its brake), `0x0500` tracking error, `0x06jj` stalled,
    /// and from the supervisor `0x07jj` collision, `0x08jj` torque mismatch, `0x09jj` joint
    /// limit, `0x0Ajj` over-speed, `0x0Bjj` load change (jj = [`Joint::index`], 0..=2).
    pub fn code(&self) -> u16 {
        let j = |joint: &Joint| joint.index() as u16;
        match self {
            Fault::EncoderLost { joint, .. } => 0x0100 | j(joint),
            Fault::DeadlineMissed { .. } => 0x0200,
            Fault::Controller(e) => {
                0x0300
                    | match e {
                        StepError::NonFinite(_) => 1,
                        StepError::OutOfRange(_) => 2,
                        StepError::Numerical => 3,
                        StepError::Overload => 4,
                        _ => 0xff,
                    }
            }
            Fault::MotorOutput { joint, .. } => 0x0400 | j(joint),
            Fault::TrackingError { .. } => 0x0500,
            Fault::Stalled { joint } => 0x0600 | j(joint),
            Fault::Collision { joint } => 0x0700 | j(joint),
            Fault::TorqueMismatch { joint } => 0x0800 | j(joint),
            Fault::JointLimit { joint } => 0x0900 | j(joint),
            Fault::OverSpeed { joint } => 0x0A00 | j(joint),
            Fault::LoadChange { joint } => 0x0B00 | j(joint),
        }
    }
}

impl core::fmt::Display for Fault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Fault::EncoderLost { joint, last } => write!(f, "encoder of {joint} lost ({last:?})"),
            Fault::DeadlineMissed { duration, deadline } => {
                write!(
                    f,
                    "deadline missed: step took {duration} counts, deadline {deadline}"
                )
            }
            Fault::Controller(e) => write!(f, "controller: {e}"),
            Fault::MotorOutput { joint, output } => write!(f, "motor output of {joint} failed ({output:?})"),
            Fault::TrackingError { error_um } => write!(f, "tracking error {error_um} µm over the limit"),
            Fault::Stalled { joint } => write!(f, "{joint} stalled at its torque limit"),
            Fault::Collision { joint } => write!(f, "collision felt up to {joint}"),
            Fault::TorqueMismatch { joint } => write!(f, "{joint} does not get the torque it is commanded"),
            Fault::JointLimit { joint } => write!(f, "{joint} outside its hard limits"),
            Fault::OverSpeed { joint } => write!(f, "{joint} over its speed limit"),
            Fault::LoadChange { joint } => write!(f, "load change felt up to {joint}"),
        }
    }
}

impl core::error::Error for Fault {}

/// Why [`crate::ServoLoop::new`] refused the configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum ConfigureError {
    /// The controller configuration is invalid.
    Controller(ConfigError),
    /// This joint's encoder mounting is invalid (`EncoderConfig::is_valid`).
    Encoder(Joint),
    /// This joint's drive configuration is invalid (`MotorConfig::is_valid`: every constant
    /// finite and positive, e.g. a torque constant of 0 is refused).
    Motor(Joint),
    /// The outputs could not be put in the safe state (duty 0, driver disabled).
    SafeState {
        /// The first joint that failed.
        joint: Joint,
        /// Which output.
        output: OutputKind,
    },
    /// The velocity observer cannot run at this bandwidth and rate.
    Velocity(crate::velocity::VelocityError),
    /// `max_consecutive_bad_frames` must be ≥ 1, the deadline ≥ 1 count, `max_task_error` and
    /// `max_joint_speed` > 0, a stall check's speed ≥ 0 and ticks ≥ 1.
    Limits,
    /// The supervision's configuration is invalid (the field is named), or does not fit the
    /// loop: its sample periods must be the controller's (`supervisor.observer.sample_period`,
    /// `reactions.sample_period`) and its reactions' torque limits within the controller's
    /// (`reactions.torque_limit`).
    Supervision(ConfigError),
}

impl core::fmt::Display for ConfigureError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{self:?}")
    }
}

impl core::error::Error for ConfigureError {}

/// Why [`crate::ServoLoop::arm`] refused to enable the drivers.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum ArmError {
    /// A fault is latched: read it, fix the cause, clear it.
    Faulted(Fault),
    /// The sampled-data stability check failed for these gains and this rate.
    Unstable(SampledDataReport<f32>),
    /// No good sample from this encoder within `max_consecutive_bad_frames` tries.
    Encoder {
        /// The joint.
        joint: Joint,
        /// The last sample error.
        last: SampleError,
    },
    /// Homing this joint to the given angle failed (non-finite angle).
    Homing(Joint),
    /// Enabling this joint's driver failed; all drivers were disabled again.
    Motor {
        /// The joint.
        joint: Joint,
        /// Which output.
        output: OutputKind,
    },
}

impl core::fmt::Display for ArmError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ArmError::Unstable(r) => write!(
                f,
                "sampled-data check failed: T_s = {} s gives loop gain {} (limit {}); \
                 use T_s below {} s or lower K_r",
                r.sample_period, r.loop_gain, r.limit, r.max_stable_period
            ),
            other => write!(f, "{other:?}"),
        }
    }
}

impl core::error::Error for ArmError {}
