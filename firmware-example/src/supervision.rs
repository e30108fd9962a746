//! The servo loop's supervision: `controller_core::supervision`'s supervisor,
//! handed an identified model, and the reactions its events call for; which fault each event
//! latches.
//!
//! Per tick (see [`crate::ServoLoop::tick`]): after the controller's torque is written, the
//! supervisor gets the step's trigonometry, θ, θ̇ (on the grid of
//! [`crate::velocity::on_grid`], so a frozen sensor repeats bit for bit) and the torque the
//! drives deliver by their model. An event whose reaction is not `Continue` latches its fault
//! code at once, and from the next tick the reaction drives the motors instead of the
//! controller (the state stays `Faulted` throughout) until it ends: Stop0 and Stop1 end with
//! the drives off and the brake engaged, Stop2 and the reflex hold until the fault is
//! cleared. The supervisor watches while the drives deliver what they are given — not once
//! the brake is commanded (the brake is an external torque to it).

use crate::fault::{Fault, SampleError};
use crate::velocity::{on_grid, TrackingObserver, VelocityError};
use controller_core::supervision::{
    Event, EventKind, ReactionConfig, Reactions, SensorFault, Supervisor, SupervisorConfig,
};
use controller_core::{ConfigError, ControllerConfig, ParameterVector};
use nalgebra::Vector3;

/// What the loop supervises with; one source of truth per number (PORTING.md, section 3.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Supervision {
    /// Observer gains, residual thresholds, debounce, arming time, joint and speed limits,
    /// frozen-reading time.
    pub supervisor: SupervisorConfig<f32>,
    /// The stops, the reflex and which reaction each event calls for.
    pub reactions: ReactionConfig<f32>,
    /// The model handed to the observer and to the reactions' gravity compensation: an
    /// identified φ (the arm's nominal parameters), not the adaptive φ̂, which starts at 0
    /// and is not identified on a path that does not excite it.
    pub model: ParameterVector<f32>,
    /// Bandwidth of the supervisor's own velocity estimate, rad/s (b·T_s ≤ 0.5). The
    /// residual's noise is K_O·M·σ_θ̇: the controller's estimate (rate/4) passes the encoder
    /// noise wide open, a slower one cuts it (at the cost of a lag of ≈ 2/b after a jerk).
    pub velocity_bandwidth: f32,
    /// A torque mismatch (a drive that does not deliver) ends in Stop0 — drives off, brake —
    /// whatever `reactions.policy.sensor` says, since the drive that failed is one a
    /// controlled stop would need. Measured (`tests/hil_faults.rs`): with Stop1 the tip fell
    /// 577 mm after joint 1's drive dropped to 30 %, with Stop0 and a 30 ms brake 4.7 mm.
    pub stop0_on_torque_mismatch: bool,
}

impl Supervision {
    /// Checks the configuration against the controller's: the error names the field.
    pub fn validate(&self, controller: &ControllerConfig<f32>) -> Result<(), ConfigError> {
        self.supervisor.validate()?;
        self.reactions.validate()?;
        let t = controller.sample_period;
        if self.supervisor.observer.sample_period != t {
            return Err(ConfigError::Inconsistent("supervisor.observer.sample_period"));
        }
        if self.reactions.sample_period != t {
            return Err(ConfigError::Inconsistent("reactions.sample_period"));
        }
        let within = self
            .reactions
            .torque_limit
            .iter()
            .zip(controller.torque_limit)
            .all(|(r, c)| *r <= c);
        if !within {
            return Err(ConfigError::Inconsistent("reactions.torque_limit"));
        }
        if !self.model.iter().all(|v| v.is_finite()) {
            return Err(ConfigError::NotFinite("supervision.model"));
        }
        match TrackingObserver::new(self.velocity_bandwidth, t) {
            Ok(_) => Ok(()),
            Err(VelocityError::TooFastForRate) => {
                Err(ConfigError::Inconsistent("supervision.velocity_bandwidth"))
            }
            Err(_) => Err(ConfigError::NotPositive("supervision.velocity_bandwidth")),
        }
    }
}

/// The supervision's state in the loop.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Supervised {
    pub supervisor: Supervisor<f32>,
    pub reactions: Reactions<f32>,
    pub model: ParameterVector<f32>,
    /// The residual change of the last supervisor tick (the reflex backs off along it).
    pub change: [f32; 3],
    /// A reaction drives the motors (the loop is `Faulted` until it ends).
    pub reacting: bool,
    /// The supervisor is ticked: the drives deliver what they are given, no brake.
    pub watching: bool,
    /// See [`Supervision::stop0_on_torque_mismatch`].
    pub stop0_on_torque_mismatch: bool,
    /// The supervisor's velocity estimate, per joint.
    pub velocity: [TrackingObserver; 3],
}

impl Supervised {
    /// Validated against `controller`; nothing running until the loop is armed.
    pub fn new(s: &Supervision, controller: &ControllerConfig<f32>) -> Result<Self, ConfigError> {
        s.validate(controller)?;
        let observer = TrackingObserver::new(s.velocity_bandwidth, controller.sample_period)
            .map_err(|_| ConfigError::NotPositive("supervision.velocity_bandwidth"))?;
        Ok(Self {
            supervisor: Supervisor::new(&s.supervisor)?,
            reactions: Reactions::new(&s.reactions)?,
            model: s.model,
            change: [0.0; 3],
            reacting: false,
            watching: false,
            stop0_on_torque_mismatch: s.stop0_on_torque_mismatch,
            velocity: [observer; 3],
        })
    }

    /// θ̇ for the supervisor from this tick's angles (a joint whose frame was dropped,
    /// `dropped` bit j, coasts), on the grid of [`on_grid`].
    #[inline(always)]
    pub fn velocity(&mut self, theta: &Vector3<f32>, dropped: u8) -> Vector3<f32> {
        let [o1, o2, o3] = &mut self.velocity;
        let w = |o: &mut TrackingObserver, angle: f32, bit: u8| {
            on_grid(if dropped & bit == 0 {
                o.update(angle)
            } else {
                o.predict()
            })
        };
        Vector3::new(w(o1, theta.x, 1), w(o2, theta.y, 2), w(o3, theta.z, 4))
    }

    /// Before the drives are enabled: the supervisor starts over (its arming time runs
    /// again), no reaction.
    pub fn restart(&mut self, angles: [f32; 3]) {
        for (o, a) in self.velocity.iter_mut().zip(angles) {
            o.reset(a);
        }
        self.supervisor.restart();
        self.reactions.reset();
        self.change = [0.0; 3];
        self.reacting = false;
        self.watching = true;
    }

    /// The drives are off: nothing runs, nothing is watched.
    pub fn stop(&mut self) {
        self.reacting = false;
        self.watching = false;
    }
}

/// The fault an event latches when its reaction is not `Continue`.
pub fn fault_of(event: &Event) -> Fault {
    let joint = event.joint;
    match event.kind {
        EventKind::Collision => Fault::Collision { joint },
        EventKind::LoadChange => Fault::LoadChange { joint },
        EventKind::SensorInconsistent(SensorFault::FrozenReading) => Fault::EncoderLost {
            joint,
            last: SampleError::Frozen,
        },
        EventKind::SensorInconsistent(SensorFault::TorqueMismatch) => Fault::TorqueMismatch { joint },
        EventKind::JointLimit => Fault::JointLimit { joint },
        EventKind::OverSpeed => Fault::OverSpeed { joint },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller_core::Joint;

    #[test]
    fn every_event_kind_latches_its_own_code() {
        let kinds = [
            (EventKind::Collision, 0x0702),
            (EventKind::LoadChange, 0x0B02),
            (EventKind::SensorInconsistent(SensorFault::FrozenReading), 0x0102),
            (EventKind::SensorInconsistent(SensorFault::TorqueMismatch), 0x0802),
            (EventKind::JointLimit, 0x0902),
            (EventKind::OverSpeed, 0x0A02),
        ];
        for (kind, code) in kinds {
            let e = Event {
                kind,
                joint: Joint::Third,
                tick: 7,
            };
            assert_eq!(fault_of(&e).code(), code, "{kind:?}");
        }
    }
}
