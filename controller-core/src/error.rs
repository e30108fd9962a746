//! Errors are values: one enum for configuration, one for a step.

use core::fmt;

/// A configuration value that failed validation; the string names the field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum ConfigError {
    /// The field must be finite and > 0.
    NotPositive(&'static str),
    /// The field must be finite and ≥ 0.
    Negative(&'static str),
    /// The field must be finite.
    NotFinite(&'static str),
    /// The field contradicts another one (e.g. a lower bound above its upper bound).
    Inconsistent(&'static str),
}

impl ConfigError {
    /// The name of the offending field, e.g. `"gains.k_r"`.
    pub fn field(&self) -> &'static str {
        match self {
            ConfigError::NotPositive(f)
            | ConfigError::Negative(f)
            | ConfigError::NotFinite(f)
            | ConfigError::Inconsistent(f) => f,
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::NotPositive(n) => write!(f, "{n}: must be finite and greater than zero"),
            ConfigError::Negative(n) => write!(f, "{n}: must be finite and not negative"),
            ConfigError::NotFinite(n) => write!(f, "{n}: must be finite"),
            ConfigError::Inconsistent(n) => write!(f, "{n}: inconsistent with the rest of the configuration"),
        }
    }
}

impl core::error::Error for ConfigError {}

/// The input of a step that was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Input {
    /// Measured θ.
    JointPosition,
    /// Measured θ̇.
    JointVelocity,
    /// x_d.
    DesiredPosition,
    /// ẋ_d.
    DesiredVelocity,
    /// ẍ_d.
    DesiredAcceleration,
    /// The time passed to `step_at`.
    Time,
}

impl fmt::Display for Input {
    /// The input in words, e.g. "the measured joint velocity θ̇".
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Input::JointPosition => "the measured joint angle θ",
            Input::JointVelocity => "the measured joint velocity θ̇",
            Input::DesiredPosition => "the desired position x_d",
            Input::DesiredVelocity => "the desired velocity ẋ_d",
            Input::DesiredAcceleration => "the desired acceleration ẍ_d",
            Input::Time => "the time t",
        })
    }
}

/// Why a step was refused. The controller's state is unchanged after any of these.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum StepError {
    /// The input holds NaN or ±∞.
    NonFinite(Input),
    /// The input is finite but outside the configured range.
    OutOfRange(Input),
    /// The law produced a non-finite value (only for inputs at the edge of the ranges).
    Numerical,
    /// The demanded torque exceeds a limit by more than the scalar type resolves (see
    /// `Controller::saturate`): the arm is far outside its operating range.
    Overload,
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::NonFinite(i) => write!(f, "{i} is not finite (NaN or infinite)"),
            StepError::OutOfRange(i) => write!(f, "{i} is outside the range set in `limits`"),
            StepError::Numerical => write!(f, "the control law produced a non-finite value"),
            StepError::Overload => write!(
                f,
                "the demanded torque exceeds a limit so far that its direction is not resolved \
                 (the arm is far outside its operating range)"
            ),
        }
    }
}

impl core::error::Error for StepError {}
