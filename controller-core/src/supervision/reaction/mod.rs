//! Reactions: what the arm does once the supervisor reports an event, each a small state
//! machine that replaces the controller's torque.
//!
//! | reaction | file | used for (default [`ReactionPolicy`]) |
//! |---|---|---|
//! | Stop0: torque off, brake | [`stop0`] | two failed sensors; a stop that does not settle |
//! | Stop1 / Stop2: decelerate, then brake and off / hold | [`controlled_stop`] | joint limit, over-speed (Stop1); a sensor event (Stop1, the sensor not used) |
//! | reflex: back off, yield, hold | [`reflex`] | collision |
//!
//! A load change has no reaction by default: the supervisor takes the load into its model
//! and the adaptive controller learns it (a person pressing straight down on the tip looks the
//! same; choose Stop2 for it where that matters more than the payload).
//!
//! [`Reactions`] starts the reaction an event calls for and escalates: a later event whose
//! reaction is more severe (Continue < reflex < Stop2 < Stop1 < Stop0) replaces the running
//! one; a sensor event always restarts the stop without that sensor; a second failed sensor
//! is Stop0.

pub mod controlled_stop;
pub mod reflex;
pub mod stop0;

use super::event::{Event, EventKind, SensorFault};
use crate::error::ConfigError;
use crate::joint::Joint;
use crate::model::params::{ArmGeometry, ParameterVector};
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use controlled_stop::{ControlledStop, StopCategory, StopConfig, StopGains, StopPhase};
use nalgebra::Vector3;
use reflex::{Reflex, ReflexConfig, ReflexGains, ReflexPhase};
use stop0::Stop0;

/// What a reaction tells the drives this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Command<T: Real> {
    /// Joint torques, within the torque limits, N·m.
    pub torque: Vector3<T>,
    /// Engage the brake(s).
    pub brake: bool,
    /// Drives powered (false: torque off, STO).
    pub drive_enabled: bool,
}

impl<T: Real> Command<T> {
    /// Torque off, brake on, drives disabled.
    pub fn off() -> Self {
        Self {
            torque: Vector3::zeros(),
            brake: true,
            drive_enabled: false,
        }
    }
}

/// One tick's measurement for a reaction.
#[derive(Clone, Copy, Debug)]
pub struct ReactionInput<'a, T: Real> {
    /// Sines and cosines at the measured θ.
    pub trig: &'a JointTrig<T>,
    /// Measured θ, rad.
    pub position: &'a Vector3<T>,
    /// Measured θ̇, rad/s.
    pub velocity: &'a Vector3<T>,
    /// The model whose gravity is compensated (the controller's current φ̂, or an identified φ).
    pub parameters: &'a ParameterVector<T>,
    /// The supervisor's residual change d this tick (`TickOutput::change`), N·m.
    pub change: &'a [T; 3],
}

/// A reaction to choose for an event kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ReactionKind {
    /// Keep the controller running (report only).
    Continue,
    /// The collision reflex.
    Reflex,
    /// Decelerate and hold.
    Stop2,
    /// Decelerate, brake, torque off.
    Stop1,
    /// Torque off and brake now.
    Stop0,
}

/// Which reaction each event kind calls for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReactionPolicy {
    /// Default: the reflex.
    pub collision: ReactionKind,
    /// Default: continue (the load is taken into the model).
    pub load_change: ReactionKind,
    /// Default: Stop1 without the failed sensor. (Stop2 is not possible without the sensor
    /// and becomes Stop1; the reflex and Continue are not allowed.)
    pub sensor: ReactionKind,
    /// Default: Stop1.
    pub joint_limit: ReactionKind,
    /// Default: Stop1.
    pub over_speed: ReactionKind,
}

impl Default for ReactionPolicy {
    fn default() -> Self {
        Self {
            collision: ReactionKind::Reflex,
            load_change: ReactionKind::Continue,
            sensor: ReactionKind::Stop1,
            joint_limit: ReactionKind::Stop1,
            over_speed: ReactionKind::Stop1,
        }
    }
}

impl ReactionPolicy {
    /// The reaction for `kind`.
    pub fn for_kind(&self, kind: EventKind) -> ReactionKind {
        match kind {
            EventKind::Collision => self.collision,
            EventKind::LoadChange => self.load_change,
            EventKind::SensorInconsistent(_) => self.sensor,
            EventKind::JointLimit => self.joint_limit,
            EventKind::OverSpeed => self.over_speed,
        }
    }
}

/// Everything the reactions need.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReactionConfig<T> {
    /// Link lengths and gravity.
    pub geometry: ArmGeometry<T>,
    /// Servo period, s.
    pub sample_period: T,
    /// |τᵢ| limits for every reaction, N·m.
    pub torque_limit: [T; 3],
    /// Stop1 / Stop2.
    pub stop: StopConfig<T>,
    /// The collision reflex.
    pub reflex: ReflexConfig<T>,
    /// Which reaction for which event.
    pub policy: ReactionPolicy,
}

impl<T: Real> ReactionConfig<T> {
    /// The paper's arm at `sample_period`: decelerations 4 rad/s², K_p = 400 (joint 3: 100)
    /// and K_v = 20 (joint 3: 5) N·m·s/rad — below the sampled-data limit
    /// T·K_v/λ_min(M) < 2 at 10 kHz over the whole joint space (λ_min ≈ 0.0015 kg·m²: 1.3 for
    /// joint 1, 0.33 for joint 3) — 50 ms brake engage time, torque limits of 100 N·m.
    pub fn paper(sample_period: T) -> Self {
        Self {
            geometry: ArmGeometry::paper(),
            sample_period,
            torque_limit: [T::lit(100.0); 3],
            stop: StopConfig {
                deceleration: [T::lit(4.0); 3],
                position_gain: [T::lit(400.0), T::lit(400.0), T::lit(100.0)],
                velocity_gain: [T::lit(20.0), T::lit(20.0), T::lit(5.0)],
                // Above the velocity noise (5σ at σ_θ̇ = 0.01 rad/s): at rest must be decidable.
                rest_speed: T::lit(0.05),
                rest_time: T::lit(0.05),
                max_settle_time: T::lit(1.0),
                brake_engage_time: T::lit(0.05),
            },
            reflex: ReflexConfig {
                damping: [T::lit(10.0), T::lit(10.0), T::lit(2.0)],
                back_off_gain: T::lit(0.5),
                retract_time: T::lit(0.1),
                compliant_time: T::lit(0.3),
            },
            policy: ReactionPolicy::default(),
        }
    }

    /// Checks every field once; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.geometry.validate()?;
        let positive = |v: T, name: &'static str| {
            if v.finite() && v > T::zero() {
                Ok(())
            } else {
                Err(ConfigError::NotPositive(name))
            }
        };
        let not_negative = |v: T, name: &'static str| {
            if v.finite() && v >= T::zero() {
                Ok(())
            } else {
                Err(ConfigError::Negative(name))
            }
        };
        positive(self.sample_period, "reaction.sample_period")?;
        let s = &self.stop;
        for j in Joint::ALL {
            positive(j.of_array(&self.torque_limit), "reaction.torque_limit")?;
            positive(j.of_array(&s.deceleration), "reaction.stop.deceleration")?;
            not_negative(j.of_array(&s.position_gain), "reaction.stop.position_gain")?;
            not_negative(j.of_array(&s.velocity_gain), "reaction.stop.velocity_gain")?;
            not_negative(j.of_array(&self.reflex.damping), "reaction.reflex.damping")?;
        }
        positive(s.rest_speed, "reaction.stop.rest_speed")?;
        not_negative(s.rest_time, "reaction.stop.rest_time")?;
        not_negative(s.max_settle_time, "reaction.stop.max_settle_time")?;
        not_negative(s.brake_engage_time, "reaction.stop.brake_engage_time")?;
        let r = &self.reflex;
        not_negative(r.back_off_gain, "reaction.reflex.back_off_gain")?;
        not_negative(r.retract_time, "reaction.reflex.retract_time")?;
        not_negative(r.compliant_time, "reaction.reflex.compliant_time")?;
        if matches!(self.policy.sensor, ReactionKind::Continue | ReactionKind::Reflex) {
            return Err(ConfigError::Inconsistent("reaction.policy.sensor"));
        }
        Ok(())
    }
}

/// The reaction running now.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Active<T: Real> {
    /// None: the controller runs.
    None,
    /// Stop0.
    Stop0(Stop0),
    /// Stop1 or Stop2.
    Stop(ControlledStop<T>),
    /// The collision reflex.
    Reflex(Reflex<T>),
}

/// Starts, escalates and runs the reactions; one [`Reactions::tick`] per servo tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reactions<T: Real> {
    policy: ReactionPolicy,
    stop: StopGains<T>,
    reflex: ReflexGains<T>,
    active: Active<T>,
    severity: ReactionKind,
}

/// Ticks in `seconds` (construction only).
fn ticks<T: Real>(seconds: T, period: T) -> u32 {
    let n = libm::ceil((seconds / period).to_f64() - 1e-9);
    if n <= 0.0 {
        0
    } else if n >= f64::from(u32::MAX) {
        u32::MAX
    } else {
        n as u32
    }
}

impl<T: Real> Reactions<T> {
    /// Validates `config`; no reaction is running.
    pub fn new(config: &ReactionConfig<T>) -> Result<Self, ConfigError> {
        config.validate()?;
        let t = config.sample_period;
        Ok(Self {
            policy: config.policy,
            stop: StopGains {
                config: config.stop,
                geometry: config.geometry,
                torque_limit: config.torque_limit,
                sample_period: t,
                rest_ticks: ticks(config.stop.rest_time, t).max(1),
                brake_ticks: ticks(config.stop.brake_engage_time, t),
            },
            reflex: ReflexGains {
                config: config.reflex,
                geometry: config.geometry,
                torque_limit: config.torque_limit,
                sample_period: t,
                hold_gains: (config.stop.position_gain, config.stop.velocity_gain),
            },
            active: Active::None,
            severity: ReactionKind::Continue,
        })
    }

    /// The reaction running now.
    pub fn active(&self) -> &Active<T> {
        &self.active
    }

    /// `true` while a reaction (not Continue) replaces the controller.
    pub fn is_active(&self) -> bool {
        self.active != Active::None
    }

    /// The arm is stopped for good: torque off (Stop0, or a Stop1 that finished).
    pub fn is_off(&self) -> bool {
        match &self.active {
            Active::Stop0(_) => true,
            Active::Stop(s) => s.phase() == StopPhase::Off,
            _ => false,
        }
    }

    /// The arm is at rest and held (Stop2 or the reflex holding).
    pub fn is_holding(&self) -> bool {
        match &self.active {
            Active::Stop(s) => s.phase() == StopPhase::Holding,
            Active::Reflex(r) => r.phase() == ReflexPhase::Holding,
            _ => false,
        }
    }

    /// Back to no reaction (after the cause is cleared; restart the supervisor too).
    pub fn reset(&mut self) {
        self.active = Active::None;
        self.severity = ReactionKind::Continue;
    }

    /// Starts or escalates the reaction `event` calls for, from the measurement in `input`.
    pub fn on_event(&mut self, event: &Event, input: &ReactionInput<'_, T>) {
        let wanted = self.policy.for_kind(event.kind);
        let sensor = match event.kind {
            EventKind::SensorInconsistent(SensorFault::FrozenReading) => Some(event.joint),
            _ => None,
        };
        if let (Some(joint), Active::Stop(s)) = (sensor, &self.active) {
            if s.distrusted().is_some_and(|j| j != joint) {
                // A second sensor failed: nothing is left to stop with.
                self.set(ReactionKind::Stop0, None, input);
                return;
            }
        }
        let is_sensor_event = matches!(event.kind, EventKind::SensorInconsistent(_));
        if is_sensor_event || wanted > self.severity {
            // A sensor event cannot run as Stop2 (holding needs the sensor) nor be milder.
            let wanted = if is_sensor_event && wanted < ReactionKind::Stop1 {
                ReactionKind::Stop1
            } else {
                wanted
            };
            let wanted = if wanted < self.severity {
                self.severity
            } else {
                wanted
            };
            self.set(wanted, sensor, input);
        }
    }

    fn set(&mut self, kind: ReactionKind, distrusted: Option<Joint>, input: &ReactionInput<'_, T>) {
        self.severity = kind;
        self.active = match kind {
            ReactionKind::Continue => Active::None,
            ReactionKind::Reflex => Active::Reflex(Reflex::start()),
            ReactionKind::Stop2 => Active::Stop(ControlledStop::start(
                &self.stop,
                StopCategory::Two,
                distrusted,
                input,
            )),
            ReactionKind::Stop1 => Active::Stop(ControlledStop::start(
                &self.stop,
                StopCategory::One,
                distrusted,
                input,
            )),
            ReactionKind::Stop0 => Active::Stop0(Stop0),
        };
    }

    /// The command of the running reaction; `None` when none runs (use the controller's τ).
    pub fn tick(&mut self, input: &ReactionInput<'_, T>) -> Option<Command<T>> {
        match &mut self.active {
            Active::None => None,
            Active::Stop0(s) => Some(s.tick()),
            Active::Stop(s) => Some(s.tick(&self.stop, input)),
            Active::Reflex(r) => Some(r.tick(&self.reflex, input)),
        }
    }
}
