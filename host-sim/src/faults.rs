//! Fault injection for the sampled-data loop (issue 6 §3): a payload step on the true arm,
//! dropped, corrupt and stuck encoder samples, and missed deadlines.
//!
//! host-sim has no fault latch (that is the firmware's job), so each fault is modelled at the
//! level of one servo tick: what the controller is handed, or whether it runs at all.
//!
//! | fault | what happens at tick k |
//! |---|---|
//! | `payload_step` | from the first tick at or after `time`, the *plant* carries an extra point mass at the tip of link 3 (`controller_core::plant::with_tip_payload`); the controller is not told |
//! | `dropped_samples` | the controller is handed the previous tick's measurement (θ and θ̇ of all joints), as the firmware holds the last good frame |
//! | `corrupt_samples` | `offset` rad is added to one joint's measured θ for one tick (θ̇ untouched: the simulator measures it directly) |
//! | `stuck_encoder` | from `from` on, one joint's measured θ stays at its last value and its measured θ̇ is 0 (what differentiating a frozen angle gives) |
//! | `missed_deadlines` | `Controller::step` does not run: the previous τ is held for one more period and φ̂ is not updated |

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
}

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
        Ok(())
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
    //! One test per fault of issue 6 §3, each stating the bound it checks. The bounds come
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
}
