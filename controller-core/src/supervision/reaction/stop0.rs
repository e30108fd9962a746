//! Stop category 0 (IEC 60204-1; STO of IEC 61800-5-2): torque off and brake on at once.
//!
//! Used when nothing can be trusted any more (two sensors failed, a controlled stop that did
//! not come to rest in time) and as the end of every Stop1. The arm falls until the brake
//! holds: on an arm without brakes this drops it.

use super::Command;
use crate::scalar::Real;

/// The Stop0 latch: one state, left only by a reset of the reactions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Stop0;

impl Stop0 {
    /// Zero torque, brake engaged, drives disabled — whatever the measurement.
    pub fn tick<T: Real>(&self) -> Command<T> {
        Command::off()
    }
}
