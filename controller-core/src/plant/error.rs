//! Why the plant refused a state.

use core::fmt;

/// The plant cannot go on from this state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PlantError {
    /// M(θ) is not positive definite (only possible with non-physical parameters).
    NotPositiveDefinite,
    /// The acceleration or the new state is not finite (a diverging run).
    NotFinite,
}

impl fmt::Display for PlantError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            PlantError::NotPositiveDefinite => "the inertia matrix M(θ) is not positive definite",
            PlantError::NotFinite => "the arm's acceleration or state is not finite",
        })
    }
}

impl core::error::Error for PlantError {}
