//! Fault injection for the sampled-data loop: on the true arm a payload step, a wall the tip
//! may hit, a push on the tip and a drive losing torque; on the measurement dropped, corrupt
//! and stuck encoder samples; and missed deadlines.
//!
//! host-sim has no fault latch (that is the firmware's job). The faults of the world are the
//! plant's (`controller_core::plant`) and act continuously, inside the RK4 sub-steps; the
//! others are modelled at the level of one servo tick: what the controller is handed, or
//! whether it runs at all.
//!
//! | fault | what happens |
//! |---|---|
//! | `collision` | from `time` on, a wall through `point` with unit `normal` (out of the wall into free space) pushes the tip with max(0, k·d + c·ḋ) along the normal, d the penetration (`stiffness` k, `damping` c); the force acts on the joints as Jᵀ F |
//! | `external_force` | during [`time`, `time` + `duration`) the force `force` (N) acts on the tip (as Jᵀ F) |
//! | `torque_loss` | from `time` on, joint `joint`'s drive delivers `fraction` of the commanded torque |
//! | `payload_step` | from the first tick at or after `time`, the *plant* carries an extra point mass at the tip of link 3 (`controller_core::plant::with_tip_payload`); the controller is not told |
//! | `dropped_samples` | the controller is handed the previous tick's measurement (θ and θ̇ of all joints), as the firmware holds the last good frame |
//! | `corrupt_samples` | `offset` rad is added to one joint's measured θ for one tick (θ̇ untouched: the simulator measures it directly) |
//! | `stuck_encoder` | from `from` on, one joint's measured θ stays at its last value and its measured θ̇ is 0 (what differentiating a frozen angle gives) |
//! | `missed_deadlines` | `Controller::step` does not run: the previous τ is held for one more period and φ̂ is not updated |

use controller_core::plant::{self, ForcePulse, PlantFaults, Wall};
use controller_core::Joint;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// The `[faults]` table of a scenario (sampled-data mode only).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// Extra point mass at the tip of link 3 from a given time on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_step: Option<PayloadStep>,
    /// Ticks whose measurement is lost (the previous one is used again).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dropped_samples: Option<TickSet>,
    /// One-tick spikes on one joint's measured angle.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub corrupt_samples: Vec<CorruptSample>,
    /// One joint's encoder freezes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stuck_encoder: Option<StuckEncoder>,
    /// Ticks on which the controller misses its deadline (τ held, φ̂ not updated).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub missed_deadlines: Option<TickSet>,
    /// A stiff wall the tip may hit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collision: Option<Collision>,
    /// A force pulse at the tip.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external_force: Option<ExternalForce>,
    /// One joint's drive delivers only part of the commanded torque.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_loss: Option<TorqueLoss>,
}

/// A wall: the half-plane behind the line through `point` with unit `normal`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Collision {
    /// The wall exists from this time on, s.
    pub time: f64,
    /// A point on the wall, m.
    pub point: [f64; 2],
    /// Unit normal pointing out of the wall into free space.
    pub normal: [f64; 2],
    /// N/m.
    pub stiffness: f64,
    /// N·s/m.
    pub damping: f64,
}

/// A force on the tip over a time window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalForce {
    /// Start, s.
    pub time: f64,
    /// s.
    pub duration: f64,
    /// N, [X, Z].
    pub force: [f64; 2],
}

/// A drive that delivers only part of its torque.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorqueLoss {
    /// 1, 2 or 3.
    pub joint: u8,
    /// From when, s.
    pub time: f64,
    /// Delivered / commanded, 0..=1.
    pub fraction: f64,
}

/// How far from 1 the length of `collision.normal` may be (it is normalised).
const NORMAL_TOLERANCE: f64 = 1e-3;

/// A point mass added to the tip of link 3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadStep {
    /// s.
    pub time: f64,
    /// kg (may be negative to model a dropped load, as long as M stays positive definite).
    pub mass: f64,
}

/// A set of servo ticks: the first tick at or after each time in `at`, and every `every`-th
/// tick (k = every, 2·every, …).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TickSet {
    /// Times, s.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub at: Vec<f64>,
    /// Period in ticks (≥ 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every: Option<u64>,
}

/// A spike on one joint's measured angle for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorruptSample {
    /// s (the first tick at or after it).
    pub time: f64,
    /// 1, 2 or 3.
    pub joint: u8,
    /// Added to the measured θ, rad.
    pub offset: f64,
}

/// An encoder that stops updating.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StuckEncoder {
    /// 1, 2 or 3.
    pub joint: u8,
    /// s (the first stuck tick is the first at or after it).
    pub from: f64,
}

/// The tick of a time: the first k with k·T_s ≥ t (to 1e-9 of a tick).
pub fn tick_of(t: f64, rate_hz: f64) -> u64 {
    (t * rate_hz - 1e-9).ceil().max(0.0) as u64
}

impl TickSet {
    fn contains(&self, ticks: &[u64], k: u64) -> bool {
        ticks.contains(&k) || self.every.is_some_and(|n| n > 0 && k > 0 && k.is_multiple_of(n))
    }
}

impl FaultSpec {
    /// Checks the values serde cannot; returns (field, message) with the field under `faults.`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let time = |v: f64, field: &str| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err((
                    format!("faults.{field}"),
                    format!("expected a time ≥ 0 in s, got {v}"),
                ))
            }
        };
        let joint = |j: u8, field: &str| {
            if (1..=3).contains(&j) {
                Ok(())
            } else {
                Err((format!("faults.{field}"), format!("expected 1, 2 or 3, got {j}")))
            }
        };
        if let Some(p) = &self.payload_step {
            time(p.time, "payload_step.time")?;
            if !p.mass.is_finite() {
                return Err((
                    "faults.payload_step.mass".into(),
                    format!("expected a finite mass in kg, got {}", p.mass),
                ));
            }
        }
        for (set, name) in [
            (&self.dropped_samples, "dropped_samples"),
            (&self.missed_deadlines, "missed_deadlines"),
        ] {
            if let Some(s) = set {
                for t in &s.at {
                    time(*t, &format!("{name}.at"))?;
                }
                if s.every == Some(0) {
                    return Err((
                        format!("faults.{name}.every"),
                        "expected a period of at least 1 tick".into(),
                    ));
                }
            }
        }
        for (i, c) in self.corrupt_samples.iter().enumerate() {
            time(c.time, &format!("corrupt_samples[{i}].time"))?;
            joint(c.joint, &format!("corrupt_samples[{i}].joint"))?;
            if !c.offset.is_finite() {
                return Err((
                    format!("faults.corrupt_samples[{i}].offset"),
                    format!("expected a finite angle in rad, got {}", c.offset),
                ));
            }
        }
        if let Some(s) = &self.stuck_encoder {
            time(s.from, "stuck_encoder.from")?;
            joint(s.joint, "stuck_encoder.joint")?;
        }
        let finite2 = |v: [f64; 2], field: &str, what: &str| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err((format!("faults.{field}"), format!("expected {what}, got {v:?}")))
            }
        };
        let at_least = |v: f64, low: f64, field: &str, what: &str| {
            if v.is_finite() && v >= low {
                Ok(())
            } else {
                Err((format!("faults.{field}"), format!("expected {what}, got {v}")))
            }
        };
        if let Some(c) = &self.collision {
            time(c.time, "collision.time")?;
            finite2(
                c.point,
                "collision.point",
                "a point [X, Z] in m (2 finite numbers)",
            )?;
            finite2(c.normal, "collision.normal", "a unit 2-vector [X, Z]")?;
            let length = c.normal[0].hypot(c.normal[1]);
            if (length - 1.0).abs() > NORMAL_TOLERANCE {
                return Err((
                    "faults.collision.normal".into(),
                    format!(
                        "expected a unit 2-vector pointing out of the wall into free space, got length {length}"
                    ),
                ));
            }
            if !(c.stiffness.is_finite() && c.stiffness > 0.0) {
                return Err((
                    "faults.collision.stiffness".into(),
                    format!("expected a finite stiffness > 0 in N/m, got {}", c.stiffness),
                ));
            }
            at_least(
                c.damping,
                0.0,
                "collision.damping",
                "a finite damping ≥ 0 in N·s/m",
            )?;
        }
        if let Some(f) = &self.external_force {
            time(f.time, "external_force.time")?;
            if !(f.duration.is_finite() && f.duration > 0.0) {
                return Err((
                    "faults.external_force.duration".into(),
                    format!("expected a finite duration > 0 in s, got {}", f.duration),
                ));
            }
            finite2(
                f.force,
                "external_force.force",
                "a force [X, Z] in N (2 finite numbers)",
            )?;
        }
        if let Some(l) = &self.torque_loss {
            joint(l.joint, "torque_loss.joint")?;
            time(l.time, "torque_loss.time")?;
            if !(0.0..=1.0).contains(&l.fraction) {
                return Err((
                    "faults.torque_loss.fraction".into(),
                    format!(
                        "expected the delivered fraction of the commanded torque, 0..=1, got {}",
                        l.fraction
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The faults that act on the true arm, for `controller_core::plant::Plant::faults`
    /// (call after [`FaultSpec::validate`]; the wall's normal is normalised).
    pub fn plant_faults(&self) -> PlantFaults<f64> {
        PlantFaults {
            wall: self.collision.map(|c| {
                let length = c.normal[0].hypot(c.normal[1]);
                Wall {
                    time: c.time,
                    point: c.point,
                    normal: c.normal.map(|x| x / length),
                    stiffness: c.stiffness,
                    damping: c.damping,
                }
            }),
            force_pulse: self.external_force.map(|f| ForcePulse {
                time: f.time,
                duration: f.duration,
                force: f.force,
            }),
            torque_loss: self.torque_loss.and_then(|l| {
                Joint::from_number(l.joint).map(|joint| plant::TorqueLoss {
                    joint,
                    time: l.time,
                    fraction: l.fraction,
                })
            }),
        }
    }
}

/// What the injector decided for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickFaults {
    /// Skip `Controller::step` (missed deadline): hold τ, no φ̂ update.
    pub skip_step: bool,
    /// Switch the plant to the payload parameters now.
    pub payload_now: bool,
}

/// Per-run state of the fault injection.
#[derive(Debug, Clone)]
pub struct Injector {
    spec: FaultSpec,
    dropped: Vec<u64>,
    missed: Vec<u64>,
    corrupt: Vec<(u64, usize, f64)>,
    stuck: Option<(u64, usize)>,
    payload: Option<u64>,
    last: Option<(Vector3<f64>, Vector3<f64>)>,
    stuck_value: Option<f64>,
    /// Counters of the faults injected so far.
    pub counts: FaultCounts,
}

/// How many times each fault was injected.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FaultCounts {
    /// Ticks with a held (dropped) measurement.
    pub dropped: u64,
    /// Ticks with a corrupt angle.
    pub corrupt: u64,
    /// Ticks with the encoder stuck.
    pub stuck: u64,
    /// Ticks without a controller step.
    pub missed: u64,
}

impl Injector {
    /// The injector for `spec` (None: no faults) at `rate_hz`.
    pub fn new(spec: Option<&FaultSpec>, rate_hz: f64) -> Self {
        let spec = spec.cloned().unwrap_or_default();
        let ticks = |s: &Option<TickSet>| -> Vec<u64> {
            s.as_ref()
                .map(|s| s.at.iter().map(|t| tick_of(*t, rate_hz)).collect())
                .unwrap_or_default()
        };
        Self {
            dropped: ticks(&spec.dropped_samples),
            missed: ticks(&spec.missed_deadlines),
            corrupt: spec
                .corrupt_samples
                .iter()
                .map(|c| (tick_of(c.time, rate_hz), c.joint as usize - 1, c.offset))
                .collect(),
            stuck: spec
                .stuck_encoder
                .map(|s| (tick_of(s.from, rate_hz), s.joint as usize - 1)),
            payload: spec.payload_step.map(|p| tick_of(p.time, rate_hz)),
            spec,
            last: None,
            stuck_value: None,
            counts: FaultCounts::default(),
        }
    }

    /// The payload mass, kg, if any.
    pub fn payload_mass(&self) -> Option<f64> {
        self.spec.payload_step.map(|p| p.mass)
    }

    /// Decides tick k's faults and turns the sensor's measurement into what the controller
    /// is handed.
    pub fn apply(
        &mut self,
        k: u64,
        theta: Vector3<f64>,
        dtheta: Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>, TickFaults) {
        let (mut th, mut dth) = (theta, dtheta);
        if let Some((from, j)) = self.stuck {
            if k >= from {
                let held = *self
                    .stuck_value
                    .get_or_insert_with(|| self.last.map_or(theta[j], |(t, _)| t[j]));
                th[j] = held;
                dth[j] = 0.0;
                self.counts.stuck += 1;
            }
        }
        let dropped = self
            .spec
            .dropped_samples
            .as_ref()
            .is_some_and(|s| s.contains(&self.dropped, k));
        if let (true, Some((t, d))) = (dropped, self.last) {
            th = t;
            dth = d;
            self.counts.dropped += 1;
        }
        for &(tick, j, offset) in &self.corrupt {
            if tick == k {
                th[j] += offset;
                self.counts.corrupt += 1;
            }
        }
        self.last = Some((th, dth));
        let skip_step = self
            .spec
            .missed_deadlines
            .as_ref()
            .is_some_and(|s| s.contains(&self.missed, k));
        if skip_step {
            self.counts.missed += 1;
        }
        (
            th,
            dth,
            TickFaults {
                skip_step,
                payload_now: self.payload == Some(k),
            },
        )
    }
}

#[cfg(test)]
mod tests {
    //! One test per fault, each stating the bound it checks. The bounds come
    //! from measurements (printed with `--nocapture`) with a margin; the README's fault table
    //! lists the measured values.
    use super::*;
    use crate::scenario::{load, NoiseSpec, Scenario};
    use crate::sim::{run, Outcome, RunOptions, Sample};
    use controller_core::model::kinematics::Kinematics;
    use controller_core::model::trig::JointTrig;

    /// paper-set2 at 10 kHz (the firmware's setting) for `duration` s with `faults`.
    fn scenario(duration: f64, faults: Option<FaultSpec>) -> Scenario {
        let mut s = load("paper-set2-sampled-10k").unwrap_or_else(|e| panic!("{e}"));
        s.duration = duration;
        s.faults = faults;
        s
    }

    fn samples(s: &Scenario) -> Vec<Sample> {
        let r = run(s, RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.outcome, Outcome::Completed, "{}", s.name);
        r.samples
    }

    fn norm(e: [f64; 2]) -> f64 {
        e[0].hypot(e[1])
    }

    /// Largest ‖e‖ over the samples with t in `window`.
    fn max_error(s: &[Sample], window: impl core::ops::RangeBounds<f64>) -> f64 {
        s.iter()
            .filter(|x| window.contains(&x.t))
            .map(|x| norm(x.e))
            .fold(0.0, f64::max)
    }

    /// The clean and the faulted run for `duration` s, the largest deviation of the tip after
    /// `t0`, and the time from which it stays within 10 % of that.
    fn versus_clean(duration: f64, faults: FaultSpec, t0: f64) -> (Vec<Sample>, Vec<Sample>, f64, f64) {
        let clean = samples(&scenario(duration, None));
        let fault = samples(&scenario(duration, Some(faults)));
        let dev = max_deviation(&fault, &clean, t0, duration);
        let back = recovered_at(&fault, &clean, t0, 0.1 * dev);
        (clean, fault, dev, back)
    }

    /// Largest ‖e_fault(t) − e_clean(t)‖ (how far the fault moved the tip) over t ∈ [t0, t1].
    fn max_deviation(fault: &[Sample], clean: &[Sample], t0: f64, t1: f64) -> f64 {
        fault
            .iter()
            .zip(clean)
            .filter(|(a, _)| a.t >= t0 - 1e-9 && a.t <= t1 + 1e-9)
            .map(|(a, b)| norm([a.e[0] - b.e[0], a.e[1] - b.e[1]]))
            .fold(0.0, f64::max)
    }

    /// The first time after `t0` from which ‖e_fault − e_clean‖ stays below `band` to the end.
    fn recovered_at(fault: &[Sample], clean: &[Sample], t0: f64, band: f64) -> f64 {
        let mut last_out = t0;
        for (a, b) in fault.iter().zip(clean).filter(|(a, _)| a.t >= t0) {
            if norm([a.e[0] - b.e[0], a.e[1] - b.e[1]]) >= band {
                last_out = a.t;
            }
        }
        last_out
    }

    #[test]
    fn payload_step_at_25_s_is_absorbed_by_the_adaptation() {
        // Bound: after an unannounced 1 kg tip payload at t = 25 s, the peak ‖e‖ stays below
        // 6 mm and ‖e‖ is back below 0.5 mm within 3 s, and stays there to 35 s.
        let faults = FaultSpec {
            payload_step: Some(PayloadStep {
                time: 25.0,
                mass: 1.0,
            }),
            ..FaultSpec::default()
        };
        let s = samples(&scenario(35.0, Some(faults)));
        let peak = max_error(&s, 25.0..);
        let back = s
            .iter()
            .filter(|x| x.t >= 25.0 && norm(x.e) >= 5e-4)
            .map(|x| x.t)
            .fold(25.0, f64::max);
        let before = max_error(&s, 20.0..25.0);
        eprintln!(
            "payload step: max ‖e‖ over [20, 25) s = {before:.3e} m, peak after = {peak:.3e} m, \
             last ‖e‖ ≥ 0.5 mm at {back:.3} s"
        );
        assert!(peak < 6e-3, "peak ‖e‖ after the payload step {peak} m");
        assert!(back < 28.0, "‖e‖ back below 0.5 mm only at {back} s");
    }

    #[test]
    fn a_single_dropped_sample_is_harmless() {
        // Bound: one lost frame at t = 5 s (measurement held one tick) moves the tip by less
        // than 0.1 µm, and the deviation from the clean run falls below 10 % of its peak
        // within 1 s.
        let faults = FaultSpec {
            dropped_samples: Some(TickSet {
                at: vec![5.0],
                every: None,
            }),
            ..FaultSpec::default()
        };
        let (_, _, dev, back) = versus_clean(7.0, faults, 5.0);
        eprintln!("dropped sample: max deviation {dev:.3e} m, within 10 % of it from {back:.4} s");
        assert!(dev > 0.0, "the fault must be injected");
        assert!(dev < 1e-7, "deviation {dev} m");
        assert!(back < 6.0, "recovered only at {back} s");
    }

    #[test]
    fn every_tenth_sample_dropped_keeps_tracking() {
        // Bound: with 10 % of the frames lost for the whole run, max ‖e‖ over [10, 20] s stays
        // below 0.3 mm (the clean run: 0.195 mm).
        let faults = FaultSpec {
            dropped_samples: Some(TickSet {
                at: vec![],
                every: Some(10),
            }),
            ..FaultSpec::default()
        };
        let s = samples(&scenario(20.0, Some(faults)));
        let late = max_error(&s, 10.0..);
        eprintln!("every 10th sample dropped: max ‖e‖ over [10, 20] s = {late:.3e} m");
        assert!(late < 3e-4, "{late} m");
    }

    #[test]
    fn a_corrupt_sample_spike_is_recovered() {
        // Bound: a +0.5 rad spike on θ₂ for one tick at t = 5 s moves the tip by less than
        // 1 mm, and ‖e‖ is back below 0.3 mm within 0.5 s.
        let faults = FaultSpec {
            corrupt_samples: vec![CorruptSample {
                time: 5.0,
                joint: 2,
                offset: 0.5,
            }],
            ..FaultSpec::default()
        };
        let (clean, fault, dev, back) = versus_clean(7.0, faults, 5.0);
        let below = fault
            .iter()
            .filter(|x| x.t >= 5.0 && norm(x.e) >= 3e-4)
            .map(|x| x.t)
            .fold(5.0, f64::max);
        let clean_max = max_error(&clean, 5.0..);
        eprintln!(
            "corrupt sample: max deviation {dev:.3e} m, within 10 % of it from {back:.4} s; \
             ‖e‖ last ≥ 0.3 mm at {below:.4} s (clean max over [5, 7] s {clean_max:.3e} m)"
        );
        assert!(dev < 1e-3, "deviation {dev} m");
        assert!(below < 5.5, "‖e‖ back below 0.3 mm only at {below} s");
    }

    #[test]
    fn a_single_missed_deadline_is_harmless() {
        // Bound: τ held for one extra period at t = 5 s moves the tip by less than 0.2 µm, and
        // the deviation from the clean run falls below 10 % of its peak within 2 s.
        let faults = FaultSpec {
            missed_deadlines: Some(TickSet {
                at: vec![5.0],
                every: None,
            }),
            ..FaultSpec::default()
        };
        let (_, _, dev, back) = versus_clean(8.0, faults, 5.0);
        eprintln!("missed deadline: max deviation {dev:.3e} m, within 10 % of it from {back:.4} s");
        assert!(dev > 0.0, "the fault must be injected");
        assert!(dev < 2e-7, "deviation {dev} m");
        assert!(back < 7.0, "recovered only at {back} s");
    }

    #[test]
    fn every_other_deadline_missed_still_tracks() {
        // Bound: τ updated only every second tick (a 5 kHz loop in effect) keeps max ‖e‖ over
        // [10, 20] s below 0.3 mm.
        let faults = FaultSpec {
            missed_deadlines: Some(TickSet {
                at: vec![],
                every: Some(2),
            }),
            ..FaultSpec::default()
        };
        let s = samples(&scenario(20.0, Some(faults)));
        let late = max_error(&s, 10.0..);
        eprintln!("every 2nd deadline missed: max ‖e‖ over [10, 20] s = {late:.3e} m");
        assert!(late < 3e-4, "{late} m");
    }

    #[test]
    fn noise_and_quantisation_give_a_bounded_error() {
        // Bound: 14-bit encoders plus 0.01 rad/s velocity noise keep max ‖e‖ over [10, 20] s
        // below 1 mm.
        let mut s = scenario(20.0, None);
        s.noise = Some(NoiseSpec {
            theta_std: 0.0,
            dtheta_std: 1e-2,
            encoder_bits: Some(14),
            seed: 3,
        });
        let r = samples(&s);
        let late = max_error(&r, 10.0..);
        eprintln!("14-bit encoder + 0.01 rad/s noise: max ‖e‖ over [10, 20] s = {late:.3e} m");
        assert!(late < 1e-3, "{late} m");
    }

    #[test]
    fn a_stuck_encoder_is_not_detected_by_the_controller() {
        // What the controller alone does with θ₃'s encoder frozen at t = 5 s (measured θ₃ held,
        // measured θ̇₃ = 0): it cannot tell, keeps pushing joint 3 against an angle that never
        // moves, and the arm leaves the path. Bound (a measurement of the failure, not a
        // success): the true ‖e‖ exceeds 1 cm within 100 ms, and the error the controller
        // computes from its measurement exceeds 1 cm within 200 ms — so the firmware's
        // tracking-error fault (|x_d − x| > max_task_error, on that same computed error)
        // with a 1 cm limit trips within 200 ms. Detection is the firmware's job.
        let faults = FaultSpec {
            stuck_encoder: Some(StuckEncoder { joint: 3, from: 5.0 }),
            ..FaultSpec::default()
        };
        let s = scenario(6.0, Some(faults));
        let built = s.build().unwrap_or_else(|(f, m)| panic!("{f}: {m}"));
        let r = samples(&s);
        let seen = |x: &Sample| {
            let th = Vector3::from(x.theta_measured);
            let trig = JointTrig::new(&th);
            let kin = Kinematics::new(&built.plant.geometry, &trig, &Vector3::zeros());
            norm([x.xd[0] - kin.position.x, x.xd[1] - kin.position.y])
        };
        let first = |f: &dyn Fn(&Sample) -> bool| {
            r.iter()
                .find(|x| x.t >= 5.0 && f(x))
                .map(|x| x.t)
                .unwrap_or(f64::INFINITY)
        };
        let true_1cm = first(&|x| norm(x.e) > 1e-2);
        let seen_1cm = first(&|x| seen(x) > 1e-2);
        let seen_before = r
            .iter()
            .filter(|x| x.t < 5.0 && x.t > 2.0)
            .map(seen)
            .fold(0.0, f64::max);
        let true_at_trip = r.iter().find(|x| x.t >= seen_1cm).map_or(f64::NAN, |x| norm(x.e));
        eprintln!(
            "stuck encoder θ₃ at 5 s: true ‖e‖ > 1 cm at {true_1cm:.4} s, computed ‖e‖ > 1 cm at \
             {seen_1cm:.4} s (true ‖e‖ then {true_at_trip:.3e} m); computed max ‖e‖ over (2, 5) s \
             {seen_before:.3e} m"
        );
        assert!(
            seen_before < 1e-3,
            "the computed error must be small before the fault"
        );
        assert!(true_1cm < 5.1, "true ‖e‖ > 1 cm only at {true_1cm} s");
        assert!(seen_1cm < 5.2, "computed ‖e‖ > 1 cm only at {seen_1cm} s");
    }

    #[test]
    fn torque_limit_hit_with_anti_windup_keeps_phi_hat_sane() {
        // Bound: with |τ| ≤ (33, 20, 10) N·m, τ never exceeds the limit; with anti-windup the
        // friction estimate f̂_d1 stays within [−2, 6] N·m·s (true 5.3) and max |y_s| over
        // [10, 50] s stays below 5 mrad; without it f̂_d1 winds up below −10 N·m·s.
        let run_one = |name: &str| samples(&load(name).unwrap_or_else(|e| panic!("{e}")));
        let (with, without) = (run_one("saturation-antiwindup"), run_one("saturation-windup"));
        let limit = [33.0, 20.0, 10.0];
        for x in with.iter().chain(&without) {
            assert!((0..3).all(|i| x.tau[i].abs() <= limit[i]), "{:?}", x.tau);
        }
        let fd1 = |r: &[Sample]| {
            r.iter()
                .map(|x| x.phihat[6])
                .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)))
        };
        let ys = |r: &[Sample]| {
            r.iter()
                .filter(|x| x.t >= 10.0)
                .map(|x| x.ys.abs())
                .fold(0.0, f64::max)
        };
        let (fw, fo) = (fd1(&with), fd1(&without));
        eprintln!(
            "torque limit: f̂_d1 range with anti-windup {fw:?}, without {fo:?}; max |y_s| [10, 50] s \
             with {:.3e}, without {:.3e}",
            ys(&with),
            ys(&without)
        );
        assert!(fw.0 > -2.0 && fw.1 < 6.0, "{fw:?}");
        assert!(ys(&with) < 5e-3, "{}", ys(&with));
        assert!(fo.0 < -10.0, "no windup without anti-windup? {fo:?}");
    }

    /// A wall at X = 0.58 m (free space at smaller X) from 12 s: the circle asks for X up to
    /// 0.6 m, so the controller pushes the tip into it.
    fn wall(stiffness: f64, damping: f64) -> FaultSpec {
        FaultSpec {
            collision: Some(Collision {
                time: 12.0,
                point: [0.58, 0.0],
                normal: [-1.0, 0.0],
                stiffness,
                damping,
            }),
            ..FaultSpec::default()
        }
    }

    #[test]
    fn a_wall_stops_the_tip_and_pushes_with_stiffness_times_penetration_plus_damping() {
        // Bound: without the wall the tip passes X = 0.59 m after 12 s (it reaches 0.5999 m);
        // with a wall of 10⁵ N/m the tip never gets further in than the penetration the
        // force reports, that penetration stays below 6 mm (the adaptive controller keeps
        // pressing towards a path 2 cm inside the wall: measured 4.3 mm, 433 N), and the
        // force is max(0, k d + c ḋ) along the normal at every logged sample (ḋ from J θ̇).
        let (k, c) = (1.0e5, 50.0);
        let clean = samples(&scenario(20.0, None));
        let s = scenario(20.0, Some(wall(k, c)));
        let built = s.build().unwrap_or_else(|(f, m)| panic!("{f}: {m}"));
        let hit = samples(&s);
        let clean_x = clean
            .iter()
            .filter(|x| x.t >= 12.0)
            .map(|x| x.x[0])
            .fold(f64::MIN, f64::max);
        let (mut deepest, mut peak, mut law, mut beyond): (f64, f64, f64, f64) = (0.0, 0.0, 0.0, f64::MIN);
        for x in hit.iter().filter(|x| x.t >= 12.0) {
            let th = Vector3::from(x.theta);
            let kin = Kinematics::new(&built.plant.geometry, &JointTrig::new(&th), &Vector3::zeros());
            let rate = kin.jacobian.row(0).dot(&Vector3::from(x.dtheta).transpose()); // ḋ = −n·ẋ = Ẋ
            let d = (x.x[0] - 0.58).max(0.0);
            let want = if d > 0.0 { (k * d + c * rate).max(0.0) } else { 0.0 };
            law = law.max((x.contact_force[0] + want).abs() + x.contact_force[1].abs());
            assert!((x.penetration - d).abs() < 1e-15, "{} vs {d}", x.penetration);
            deepest = deepest.max(d);
            peak = peak.max(x.contact_force[0].abs());
            beyond = beyond.max(x.x[0] - 0.58 - x.penetration);
        }
        let before = hit
            .iter()
            .zip(&clean)
            .filter(|(a, _)| a.t < 12.0)
            .all(|(a, b)| a == b);
        eprintln!(
            "wall at X = 0.58 m from 12 s (k = {k} N/m, c = {c} N·s/m): clean run reaches X = {clean_x:.4} m; \
             deepest penetration {:.3} mm, peak contact force {peak:.2} N, largest |F − max(0, kd + cḋ)| {law:.2e} N",
            deepest * 1e3
        );
        assert!(before, "nothing may change before the wall exists");
        assert!(clean_x > 0.59, "the clean run must pass the wall: {clean_x}");
        assert!(beyond <= 1e-15, "the tip went {beyond} m past its penetration");
        assert!(deepest < 6e-3, "penetration {deepest} m");
        assert!(law < 1e-9, "contact force off the wall's law by {law} N");
        assert!(peak > 1.0, "peak contact force {peak} N");
    }

    #[test]
    fn a_push_on_the_tip_moves_it_and_the_loop_recovers() {
        // Bound: 20 N down on the tip for 0.1 s at 5 s moves it by more than 1 mm from the
        // clean run, and the deviation falls below 10 % of its peak within 1.6 s.
        let faults = FaultSpec {
            external_force: Some(ExternalForce {
                time: 5.0,
                duration: 0.1,
                force: [0.0, -20.0],
            }),
            ..FaultSpec::default()
        };
        let (clean, fault, dev, back) = versus_clean(7.0, faults, 5.0);
        let before = max_deviation(&fault, &clean, 0.0, 4.999);
        eprintln!(
            "push 20 N for 0.1 s at 5 s: max deviation {dev:.3e} m, within 10 % of it from {back:.4} s"
        );
        assert_eq!(before, 0.0, "nothing may change before the push");
        assert!(dev > 1e-3, "deviation {dev} m");
        assert!(back < 6.6, "recovered only at {back} s");
    }

    #[test]
    fn a_drive_losing_torque_moves_the_arm_off_the_path() {
        // Bound: each joint's drive falling to 30 % at 5 s moves the tip by more than 1 mm from
        // the clean run within 0.5 s; nothing changes before 5 s.
        for joint in 1..=3 {
            let faults = FaultSpec {
                torque_loss: Some(TorqueLoss {
                    joint,
                    time: 5.0,
                    fraction: 0.3,
                }),
                ..FaultSpec::default()
            };
            let clean = samples(&scenario(5.5, None));
            let fault = samples(&scenario(5.5, Some(faults)));
            let before = max_deviation(&fault, &clean, 0.0, 4.999);
            let dev = max_deviation(&fault, &clean, 5.0, 5.5);
            eprintln!("joint {joint} at 30 % torque from 5 s: max deviation over 0.5 s {dev:.3e} m");
            assert_eq!(before, 0.0, "joint {joint}: nothing may change before 5 s");
            assert!(dev > 1e-3, "joint {joint}: deviation {dev} m");
        }
    }
}
