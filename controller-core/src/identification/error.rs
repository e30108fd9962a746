//! Why an identification update was refused; the state is unchanged after any of these.

use core::fmt;

/// Which input of an identification update was bad.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Signal {
    /// Measured θ.
    JointPosition,
    /// Measured θ̇.
    JointVelocity,
    /// Applied τ.
    Torque,
    /// The regressor or the measurement handed to least squares.
    Regression,
}

/// An identification update that was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum IdentificationError {
    /// The input holds NaN or ±∞.
    NonFinite(Signal),
    /// The update would have produced a non-finite value or lost positive definiteness
    /// (inputs far outside anything an arm does).
    Numerical,
}

impl fmt::Display for IdentificationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IdentificationError::NonFinite(s) => write!(f, "{s:?} is not finite"),
            IdentificationError::Numerical => {
                write!(f, "the update produced a non-finite or indefinite result")
            }
        }
    }
}

impl core::error::Error for IdentificationError {}
