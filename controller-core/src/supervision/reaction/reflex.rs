//! The collision reflex: get off the obstacle, yield, then hold.
//!
//! `Retracting` (for `retract_time`): τ = G(θ) − Dθ̇ + κ d, with d the residual's sudden
//! change (≈ the contact torque): the observer's residual estimates the torque the obstacle
//! applies *to the arm*, so adding κd moves the arm the way the obstacle pushes it — away
//! from it (the arm's push on the obstacle is −d; "back off along −r_o" in those terms).
//! d, not r_o itself, so that the model's slowly varying error (the baseline) does not push
//! the arm once contact is lost. `Compliant` (for `compliant_time`): τ = G(θ) − Dθ̇, the arm
//! floats, damped, and a person can push it away. `Holding`: position hold where it came to
//! be (as Stop2), because a floating arm on a model with ±20 % errors sags. All clipped to
//! the torque limits.

use super::controlled_stop::servo_torque;
use super::{Command, ReactionInput};
use crate::joint::Joint;
use crate::model::dynamics::gravity;
use crate::model::params::{ArmGeometry, DynamicParameters};
use crate::scalar::Real;
use nalgebra::Vector3;

/// Gains and times of the reflex.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReflexConfig<T> {
    /// D, N·m·s/rad.
    pub damping: [T; 3],
    /// κ ≥ 0: how hard to back off along the contact torque (1 doubles what the obstacle
    /// does; 0 is a pure compliant reflex).
    pub back_off_gain: T,
    /// s.
    pub retract_time: T,
    /// s.
    pub compliant_time: T,
}

/// Where the reflex is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ReflexPhase {
    /// Backing off along the contact torque.
    Retracting,
    /// Gravity-compensated and damped.
    Compliant,
    /// Holding the position it came to.
    Holding,
}

/// Constants of the reflex, prepared once.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub(crate) struct ReflexGains<T> {
    pub config: ReflexConfig<T>,
    pub geometry: ArmGeometry<T>,
    pub torque_limit: [T; 3],
    pub sample_period: T,
    /// Position and velocity gains of the hold (the stops').
    pub hold_gains: ([T; 3], [T; 3]),
}

/// A reflex in progress.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Reflex<T: Real> {
    phase: ReflexPhase,
    /// Time in the phase, s.
    time: T,
    /// Where it holds.
    hold_position: [T; 3],
}

impl<T: Real> Reflex<T> {
    /// Starts retracting.
    pub(crate) fn start() -> Self {
        Self {
            phase: ReflexPhase::Retracting,
            time: T::zero(),
            hold_position: [T::zero(); 3],
        }
    }

    /// Where the reflex is.
    pub fn phase(&self) -> ReflexPhase {
        self.phase
    }

    /// One tick: the command, and the phase moves on.
    pub(crate) fn tick(&mut self, gains: &ReflexGains<T>, input: &ReactionInput<'_, T>) -> Command<T> {
        let c = &gains.config;
        self.time += gains.sample_period;
        match self.phase {
            ReflexPhase::Retracting if self.time > c.retract_time => {
                self.phase = ReflexPhase::Compliant;
                self.time = T::zero();
            }
            ReflexPhase::Compliant if self.time > c.compliant_time => {
                self.phase = ReflexPhase::Holding;
                self.hold_position = (*input.position).into();
            }
            _ => {}
        }
        let parameters = DynamicParameters::from_vector(input.parameters);
        let torque = match self.phase {
            ReflexPhase::Holding => servo_torque(
                &gains.geometry,
                &parameters,
                input.trig,
                input.position,
                input.velocity,
                (&self.hold_position, &[T::zero(); 3]),
                (&gains.hold_gains.0, &gains.hold_gains.1),
                &gains.torque_limit,
                None,
            ),
            phase => {
                let back_off = if phase == ReflexPhase::Retracting {
                    c.back_off_gain
                } else {
                    T::zero()
                };
                let g = gravity(&gains.geometry, &parameters, input.trig);
                let floating = g - input.velocity.component_mul(&Vector3::from(c.damping));
                Vector3::from(Joint::ALL.map(|j| {
                    (j.of(&floating) + back_off * j.of_array(input.change))
                        .clip(j.of_array(&gains.torque_limit))
                        .0
                }))
            }
        };
        Command {
            torque,
            brake: false,
            drive_enabled: true,
        }
    }
}
