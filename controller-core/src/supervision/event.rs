//! What the supervisor reports: an event kind, the joint it names, and the tick it fired on.

use crate::joint::Joint;
use core::fmt;

/// Why a joint's measurement is not trusted any more.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SensorFault {
    /// The joint's reading (θ and θ̇) repeated bit for bit for the configured time: a stuck or
    /// disconnected encoder (a live, noisy sensor never repeats itself that long).
    FrozenReading,
    /// The residual shows a torque on this joint alone, against the torque it is commanded:
    /// the drive does not deliver its torque (or the joint brakes itself).
    TorqueMismatch,
}

/// What happened.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EventKind {
    /// A sudden external torque that is not a load: contact with the environment. The joint
    /// named is the most distal one that feels it (a contact on link k leaves the residuals of
    /// the joints after k at zero).
    Collision,
    /// A sudden downward force at the tip: a payload was picked up (a model change, not a
    /// collision). A person pressing straight down on the tip looks the same to the model.
    /// The supervisor takes the new load into its baseline and keeps watching.
    LoadChange,
    /// The joint's measured motion does not match what it is given (see [`SensorFault`]).
    SensorInconsistent(SensorFault),
    /// The joint's measured angle is outside its hard limits.
    JointLimit,
    /// The joint's measured speed exceeds its limit.
    OverSpeed,
}

impl EventKind {
    /// A stable short name for logs and files (`"collision"`, `"sensor_inconsistent"`, …).
    pub const fn name(self) -> &'static str {
        match self {
            EventKind::Collision => "collision",
            EventKind::LoadChange => "load_change",
            EventKind::SensorInconsistent(_) => "sensor_inconsistent",
            EventKind::JointLimit => "joint_limit",
            EventKind::OverSpeed => "over_speed",
        }
    }
}

/// One supervisor event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Event {
    /// What happened.
    pub kind: EventKind,
    /// The joint it concerns.
    pub joint: Joint,
    /// The supervisor tick it fired on (0 = the first call of `Supervisor::tick`), modulo 2³².
    pub tick: u32,
}

impl fmt::Display for Event {
    /// e.g. "collision on joint 3 at tick 1234".
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let detail = match self.kind {
            EventKind::SensorInconsistent(SensorFault::FrozenReading) => " (frozen reading)",
            EventKind::SensorInconsistent(SensorFault::TorqueMismatch) => " (torque mismatch)",
            _ => "",
        };
        write!(
            f,
            "{}{} on {} at tick {}",
            self.kind.name(),
            detail,
            self.joint,
            self.tick
        )
    }
}
