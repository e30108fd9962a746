//! The supervisor and its reactions inside the sampled-data loop, and what they did.
//!
//! Per tick, in the firmware's order: the running reaction (if any) gives the command in place
//! of the controller's τ (drives off = zero torque; a commanded brake holds the simulated arm
//! after `brake_delay`); then the supervisor sees the measurement and the torque applied, and
//! an event starts or escalates a reaction for the next tick. The supervisor stops once the
//! drives are off (a braked arm is an external torque to the observer).

use super::spec::Setup;
use controller_core::model::trig::JointTrig;
use controller_core::supervision::reaction::controlled_stop::StopPhase;
use controller_core::supervision::reaction::reflex::ReflexPhase;
use controller_core::supervision::reaction::Active;
use controller_core::supervision::{
    Event, EventKind, ReactionInput, Reactions, SensorFault, Supervisor, TickInput,
};
use controller_core::ParameterVector;
use nalgebra::{Vector2, Vector3};
use serde::Serialize;

/// What the reactions are doing (for logs, figures and the animation).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReactionState {
    /// The controller runs.
    #[default]
    None,
    /// Stop0: torque off, brake.
    Stop0,
    /// Stop1/Stop2 decelerating.
    Decelerating,
    /// Stop1 holding while the brake engages.
    Braking,
    /// Torque off, brake on.
    Off,
    /// Stop2 holding.
    Holding,
    /// Reflex: backing off.
    Retracting,
    /// Reflex: floating.
    Compliant,
    /// Reflex: holding.
    ReflexHolding,
}

impl ReactionState {
    fn of(active: &Active<f64>) -> Self {
        match active {
            Active::None => ReactionState::None,
            Active::Stop0(_) => ReactionState::Stop0,
            Active::Stop(s) => match s.phase() {
                StopPhase::Decelerating => ReactionState::Decelerating,
                StopPhase::Braking => ReactionState::Braking,
                StopPhase::Off => ReactionState::Off,
                StopPhase::Holding => ReactionState::Holding,
            },
            Active::Reflex(r) => match r.phase() {
                ReflexPhase::Retracting => ReactionState::Retracting,
                ReflexPhase::Compliant => ReactionState::Compliant,
                ReflexPhase::Holding => ReactionState::ReflexHolding,
            },
        }
    }

    /// Words for a caption ("stop: decelerating").
    pub fn words(self) -> &'static str {
        match self {
            ReactionState::None => "controller running",
            ReactionState::Stop0 => "Stop0: torque off, brake",
            ReactionState::Decelerating => "stop: decelerating",
            ReactionState::Braking => "Stop1: braking",
            ReactionState::Off => "stopped: torque off, braked",
            ReactionState::Holding => "Stop2: holding",
            ReactionState::Retracting => "reflex: backing off",
            ReactionState::Compliant => "reflex: compliant",
            ReactionState::ReflexHolding => "reflex: holding",
        }
    }
}

/// An event as a file writes it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventRecord {
    /// `collision`, `load_change`, `sensor_inconsistent`, `joint_limit` or `over_speed`.
    pub kind: &'static str,
    /// `frozen_reading` or `torque_mismatch` for a sensor event.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sensor: Option<&'static str>,
    /// 1, 2 or 3.
    pub joint: u8,
    /// s.
    pub time: f64,
    /// ‖x_d − x‖ of the true tip on the event's tick, m.
    #[serde(skip)]
    pub tip_deviation: f64,
}

impl EventRecord {
    fn of(e: &Event, time: f64, tip_deviation: f64) -> Self {
        Self {
            kind: e.kind.name(),
            sensor: match e.kind {
                EventKind::SensorInconsistent(SensorFault::FrozenReading) => Some("frozen_reading"),
                EventKind::SensorInconsistent(SensorFault::TorqueMismatch) => Some("torque_mismatch"),
                _ => None,
            },
            joint: e.joint.number(),
            time,
            tip_deviation,
        }
    }

    /// `kind`, or `kind (sensor)` for a sensor event.
    pub fn label(&self) -> String {
        match self.sensor {
            Some(s) => format!("{} ({s})", self.kind),
            None => self.kind.to_string(),
        }
    }
}

/// Everything the supervision recorded over a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    /// Every event, in order.
    pub events: Vec<EventRecord>,
    /// First tick the true tip was in the wall, s.
    pub first_contact: Option<f64>,
    /// Largest ‖wall force‖ on a tick, N (None without a wall).
    pub peak_contact_force: Option<f64>,
    /// First tick (from `start_time`) a measured angle or speed was outside the limits, s.
    pub first_limit_violation: Option<f64>,
    /// When the first reaction took over, s.
    pub reaction_started: Option<f64>,
    /// Each change of the reaction's state: (s, state).
    pub phases: Vec<(f64, ReactionState)>,
    /// max |τᵢ| the reactions commanded, N·m.
    pub reaction_peak_torque: [f64; 3],
    /// How far the true tip fell below its height at the reaction's start, m.
    pub tip_fall: f64,
    /// First time after the reaction started that every true |θ̇ᵢ| < 10⁻³ rad/s (or the brake
    /// held), s.
    pub stopped_at: Option<f64>,
    /// When the simulated brake held the arm, s.
    pub braked_at: Option<f64>,
    /// Supervisor ticks.
    pub ticks: u64,
    /// The largest |change ᵢ| / thresholdᵢ while armed and before any fault, per joint.
    pub quiet_peak_ratio: [f64; 3],
}

/// The true arm on one tick (what the metrics need, not what the supervisor sees).
#[derive(Debug, Clone, Copy)]
pub struct Truth {
    /// s.
    pub t: f64,
    /// True tip, m.
    pub tip: Vector2<f64>,
    /// x_d(t), m.
    pub desired: Vector2<f64>,
    /// True θ̇, rad/s.
    pub velocity: Vector3<f64>,
    /// The wall's force on the tip, N (None: no wall in the scenario).
    pub contact_force: Option<Vector2<f64>>,
    /// How deep the tip is in the wall, m.
    pub penetration: f64,
}

/// The supervision of one run.
pub struct Monitor {
    setup: Setup,
    supervisor: Supervisor<f64>,
    reactions: Option<Reactions<f64>>,
    start_tick: u64,
    brake_ticks: u64,
    last_change: [f64; 3],
    brake_since: Option<u64>,
    held: bool,
    state: ReactionState,
    tip_at_start: Option<Vector2<f64>>,
    /// Ticks before this time (the scenario's first injected fault, a wall's excluded) are
    /// quiet unless a contact or limit violation came first, s.
    quiet_until: f64,
    /// Everything recorded so far.
    pub record: Record,
}

/// Rest: every true |θ̇ᵢ| below this, rad/s.
const REST_SPEED: f64 = 1e-3;

impl Monitor {
    /// The supervision of `setup` at `rate_hz`; `quiet_until` is when the first injected fault
    /// acts (a wall's first contact is found on the way).
    pub fn new(setup: Setup, rate_hz: f64, quiet_until: f64) -> Result<Self, String> {
        let supervisor = Supervisor::new(&setup.supervisor).map_err(|e| format!("supervisor: {e}"))?;
        let reactions = setup
            .reactions
            .map(|c| Reactions::new(&c).map_err(|e| format!("supervisor reactions: {e}")))
            .transpose()?;
        Ok(Self {
            start_tick: crate::faults::tick_of(setup.start_time, rate_hz),
            brake_ticks: (setup.brake_delay * rate_hz - 1e-9).ceil().max(0.0) as u64,
            setup,
            supervisor,
            reactions,
            last_change: [0.0; 3],
            brake_since: None,
            held: false,
            state: ReactionState::None,
            tip_at_start: None,
            quiet_until,
            record: Record::default(),
        })
    }

    /// The detection thresholds, N·m.
    pub fn threshold(&self) -> [f64; 3] {
        self.setup.supervisor.residual.threshold
    }

    /// The brake holds the arm: the plant does not move.
    pub fn held(&self) -> bool {
        self.held
    }

    /// The residual change d of the last tick, N·m.
    pub fn change(&self) -> [f64; 3] {
        self.last_change
    }

    /// What the reactions are doing.
    pub fn state(&self) -> ReactionState {
        self.state
    }

    /// Tick `k`: the running reaction's torque in place of the controller's (None: run the
    /// controller). `estimate` is the controller's φ̂ (the stops compensate its gravity).
    pub fn command(
        &mut self,
        k: u64,
        position: &Vector3<f64>,
        velocity: &Vector3<f64>,
        estimate: &ParameterVector<f64>,
    ) -> Option<Vector3<f64>> {
        let r = self.reactions.as_mut()?;
        if !r.is_active() {
            return None;
        }
        let trig = JointTrig::new(position);
        let c = r.tick(&ReactionInput {
            trig: &trig,
            position,
            velocity,
            parameters: estimate,
            change: &self.last_change,
        })?;
        for (peak, v) in self.record.reaction_peak_torque.iter_mut().zip(c.torque.iter()) {
            *peak = peak.max(v.abs());
        }
        if c.brake {
            self.brake_since.get_or_insert(k);
        }
        Some(if c.drive_enabled {
            c.torque
        } else {
            Vector3::zeros()
        })
    }

    /// Tick `k` after the torque is decided: the supervisor sees the measurement and the
    /// applied torque; an event starts a reaction for the next tick. `truth` is the true arm
    /// (for the record only).
    #[allow(clippy::too_many_arguments)]
    pub fn observe(
        &mut self,
        k: u64,
        position: &Vector3<f64>,
        velocity: &Vector3<f64>,
        applied: &Vector3<f64>,
        estimate: &ParameterVector<f64>,
        truth: &Truth,
    ) {
        let t = truth.t;
        let rec = &mut self.record;
        if let Some(f) = truth.contact_force {
            let force = f.norm();
            rec.peak_contact_force = Some(rec.peak_contact_force.unwrap_or(0.0).max(force));
            if truth.penetration > 0.0 && rec.first_contact.is_none() {
                rec.first_contact = Some(t);
            }
        }
        if let Some(since) = self.brake_since {
            if !self.held && k - since >= self.brake_ticks {
                self.held = true;
                rec.braked_at = Some(t);
            }
        }
        let drives_on = self.reactions.as_ref().is_none_or(|r| !r.is_off());
        if k >= self.start_tick && drives_on {
            let limits = &self.setup.supervisor.limits;
            let inside = (0..3).all(|i| {
                (limits.lower[i]..=limits.upper[i]).contains(&position[i])
                    && velocity[i].abs() <= limits.max_speed[i]
            });
            let outside = !inside;
            if outside && rec.first_limit_violation.is_none() {
                rec.first_limit_violation = Some(t);
            }
            let trig = JointTrig::new(position);
            let parameters = self.setup.parameters.as_ref().unwrap_or(estimate);
            let out = self.supervisor.tick(&TickInput {
                trig: &trig,
                position,
                velocity,
                applied_torque: applied,
                parameters,
            });
            rec.ticks += 1;
            self.last_change = out.change;
            let quiet =
                t < self.quiet_until && rec.first_contact.is_none() && rec.first_limit_violation.is_none();
            if out.armed && quiet {
                let threshold = self.setup.supervisor.residual.threshold;
                for ((peak, d), limit) in rec.quiet_peak_ratio.iter_mut().zip(out.change).zip(threshold) {
                    *peak = peak.max(d.abs() / limit);
                }
            }
            if let Some(e) = out.event {
                rec.events
                    .push(EventRecord::of(&e, t, (truth.desired - truth.tip).norm()));
                if let Some(r) = self.reactions.as_mut() {
                    r.on_event(
                        &e,
                        &ReactionInput {
                            trig: &trig,
                            position,
                            velocity,
                            parameters: estimate,
                            change: &out.change,
                        },
                    );
                }
            }
        } else {
            self.last_change = [0.0; 3];
        }
        if let Some(r) = &self.reactions {
            let state = ReactionState::of(r.active());
            if state != self.state || rec.phases.is_empty() {
                rec.phases.push((t, state));
                self.state = state;
            }
            if r.is_active() && rec.reaction_started.is_none() {
                rec.reaction_started = Some(t);
                self.tip_at_start = Some(truth.tip);
            }
        }
        if let Some(start) = self.tip_at_start {
            rec.tip_fall = rec.tip_fall.max(start.y - truth.tip.y);
            let resting = self.held || truth.velocity.abs().max() < REST_SPEED;
            if resting && rec.stopped_at.is_none() {
                rec.stopped_at = Some(t);
            }
        }
    }
}
