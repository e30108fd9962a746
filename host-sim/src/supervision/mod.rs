//! Supervision in host-sim: the scenario's `[supervisor]` table ([`spec`]),
//! the supervisor and its reactions in the sampled-data loop ([`monitor`]), and what a run's
//! `<name>_metrics.json` says about them ([`SupervisorMetrics`]).

pub mod monitor;
pub mod spec;

pub use monitor::{EventRecord, Monitor, ReactionState, Record, Truth};
pub use spec::{LimitsSpec, ReactionName, ReactionsSpec, Setup, SupervisorModel, SupervisorSpec};

use crate::faults::{tick_of, FaultSpec};
use serde::Serialize;

/// A change of the reaction's state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhaseRecord {
    /// s.
    pub time: f64,
    /// What the reactions do from then on.
    pub state: ReactionState,
}

/// The `supervisor` object of `<name>_metrics.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SupervisorMetrics {
    /// Every event: `{kind, joint, time}` (and `sensor` for a sensor event).
    pub events: Vec<EventRecord>,
    /// The first event's time, s.
    pub first_event_time: Option<f64>,
    /// When the first fault started, s: the earliest injected fault (for a wall: the first
    /// contact; a wall never touched is no fault) or the first limit violation of the
    /// measurement; None without either.
    pub fault_start: Option<f64>,
    /// The first event at or after the fault's start, less that start, s.
    pub detection_latency: Option<f64>,
    /// ‖x_d − x‖ of the true tip at that event, m.
    pub tip_deviation_at_detection: Option<f64>,
    /// That event's kind and joint, e.g. `sensor_inconsistent (frozen_reading) on joint 2`.
    pub detected: Option<String>,
    /// Largest ‖wall force‖ on the tip over the run, N (null without a wall).
    pub peak_contact_force: Option<f64>,
    /// When every joint was at rest (true |θ̇ᵢ| < 10⁻³ rad/s, or braked) after a reaction
    /// took over, s.
    pub stopped_at: Option<f64>,
    /// Events before any fault started (all events in a run without a fault).
    pub false_alarms: usize,
    /// When the first reaction took over, s.
    pub reaction_started: Option<f64>,
    /// The reaction's states over time.
    pub reactions: Vec<PhaseRecord>,
    /// max |τᵢ| the reactions commanded, N·m.
    pub reaction_peak_torque: [f64; 3],
    /// How far the true tip fell below its height when the reaction took over, m.
    pub tip_fall: f64,
    /// When the simulated brake held the arm, s.
    pub braked_at: Option<f64>,
    /// The detection thresholds, N·m.
    pub threshold: [f64; 3],
    /// The largest |changeᵢ| / thresholdᵢ while armed and before any fault, per joint: how
    /// close the fault-free motion came to an event (1 fires, after the debounce).
    pub quiet_peak_ratio: [f64; 3],
}

/// The earliest time an injected fault acts (the wall's is its first contact).
pub fn fault_start(faults: Option<&FaultSpec>, first_contact: Option<f64>, rate_hz: f64) -> Option<f64> {
    let tick = |t: f64| tick_of(t, rate_hz) as f64 / rate_hz;
    let mut times: Vec<f64> = Vec::new();
    if let Some(f) = faults {
        times.extend(f.payload_step.map(|p| tick(p.time)));
        times.extend(f.stuck_encoder.map(|s| tick(s.from)));
        times.extend(f.corrupt_samples.iter().map(|c| tick(c.time)));
        for set in [&f.dropped_samples, &f.missed_deadlines].into_iter().flatten() {
            times.extend(set.at.iter().map(|t| tick(*t)));
            times.extend(set.every.map(|n| n as f64 / rate_hz));
        }
        times.extend(f.external_force.map(|e| e.time));
        times.extend(f.torque_loss.map(|l| l.time));
        if f.collision.is_some() {
            times.extend(first_contact);
        }
    }
    times.into_iter().reduce(f64::min)
}

impl SupervisorMetrics {
    /// From a run's record; `faults` and `rate_hz` are the scenario's.
    pub fn from_record(
        record: &Record,
        threshold: [f64; 3],
        faults: Option<&FaultSpec>,
        rate_hz: f64,
    ) -> Self {
        let injected = fault_start(faults, record.first_contact, rate_hz);
        let start = match (injected, record.first_limit_violation) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let detection = start.and_then(|s| record.events.iter().find(|e| e.time >= s - 1e-12));
        Self {
            events: record.events.clone(),
            first_event_time: record.events.first().map(|e| e.time),
            fault_start: start,
            detection_latency: detection.zip(start).map(|(e, s)| (e.time - s).max(0.0)),
            tip_deviation_at_detection: detection.map(|e| e.tip_deviation),
            detected: detection.map(|e| format!("{} on joint {}", e.label(), e.joint)),
            peak_contact_force: record.peak_contact_force,
            stopped_at: record.stopped_at,
            false_alarms: record
                .events
                .iter()
                .filter(|e| start.is_none_or(|s| e.time < s - 1e-12))
                .count(),
            reaction_started: record.reaction_started,
            reactions: record
                .phases
                .iter()
                .map(|&(time, state)| PhaseRecord { time, state })
                .collect(),
            reaction_peak_torque: record.reaction_peak_torque,
            tip_fall: record.tip_fall,
            braked_at: record.braked_at,
            threshold,
            quiet_peak_ratio: record.quiet_peak_ratio,
        }
    }
}
