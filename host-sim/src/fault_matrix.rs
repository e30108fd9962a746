//! The fault matrix of `host-sim faults`: every fault of `[faults]` on every
//! joint where it applies, plus a joint-limit crossing and an over-speed, each with the
//! supervisor reporting only (the controller keeps running: what the fault does unchecked)
//! and with its reactions on; and the fault-free runs whose events are false alarms.
//!
//! Every run is the paper's set 2 at 10 kHz with the sub-task, 14-bit encoders with
//! σ_θ = 10⁻⁴ rad before quantisation and σ_θ̇ = 0.01 rad/s (the noise of `host-sim sweep`),
//! starting from φ̂(0) = 0; the supervisor is handed the plant's nominal φ (an identified
//! model). Faults start at [`MatrixSpec::fault_time`] (after the start-up transient).

use crate::faults::{
    Collision, CorruptSample, ExternalForce, FaultSpec, PayloadStep, StuckEncoder, TorqueLoss,
};
use crate::scenario::{load, NoiseSpec, Scenario};
use crate::sim::{run, Outcome, RunOptions, Sample};
use crate::supervision::{PhaseRecord, SupervisorMetrics, SupervisorSpec};
use rayon::prelude::*;
use serde::Serialize;

/// What the matrix runs.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct MatrixSpec {
    /// When the injected faults start, s.
    pub fault_time: f64,
    /// The fault-free soak with the supervisor on (noise, quantisation, projection), s; 0: none.
    pub soak_seconds: f64,
    /// Seed of the sensor noise.
    pub seed: u64,
}

impl Default for MatrixSpec {
    fn default() -> Self {
        Self {
            fault_time: 12.0,
            soak_seconds: 3600.0,
            seed: 1,
        }
    }
}

/// The wall of the matrix: X = 0.49 m, free space at larger X (the point given is where the
/// tip meets it). The paper's circle crosses it just after its top going −X at 0.0995 m/s,
/// perpendicular to the wall (t = π/2 + 0.1 + 2πn s).
pub const WALL: Collision = Collision {
    time: 0.0,
    point: [0.49, 0.6],
    normal: [1.0, 0.0],
    stiffness: 1e4,
    damping: 50.0,
};

/// What a run of the matrix should report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Expect {
    /// This event (kind, sensor detail, joint) first after the fault's start.
    Event {
        /// Event kind name.
        kind: &'static str,
        /// `frozen_reading` / `torque_mismatch` for a sensor event.
        sensor: Option<&'static str>,
        /// 1..=3.
        joint: u8,
    },
    /// No event at all (a fault the loop rides through, or no fault).
    Nothing,
}

impl Expect {
    /// In words, e.g. `collision on joint 3` or `no event`.
    pub fn words(&self) -> String {
        match self {
            Expect::Event { kind, sensor, joint } => match sensor {
                Some(s) => format!("{kind} ({s}) on joint {joint}"),
                None => format!("{kind} on joint {joint}"),
            },
            Expect::Nothing => "no event".into(),
        }
    }
}

/// One run of the matrix.
#[derive(Debug, Clone)]
pub struct Case {
    /// `<fault>[-j<joint>]-<report|on>`.
    pub name: String,
    /// The fault's key (`stuck_encoder`, `collision`, …, `joint_limit`, `over_speed`, `none`).
    pub fault: &'static str,
    /// The joint it acts on, if one.
    pub joint: Option<u8>,
    /// Reactions drive the arm (false: the supervisor only reports).
    pub reactions: bool,
    /// What should be reported.
    pub expect: Expect,
    /// The run.
    pub scenario: Scenario,
}

/// One row of `faults_summary.json`: the case and the run's supervisor metrics.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// The case's name (also the stem of its TOML, CSV and metrics in the output folder).
    pub name: String,
    /// The fault's key.
    pub fault: &'static str,
    /// Its joint.
    pub joint: Option<u8>,
    /// `on` (reactions drive the arm) or `report` (events only).
    pub supervisor: &'static str,
    /// Simulated time, s.
    pub duration: f64,
    /// Completed, or failed and why.
    pub outcome: Outcome,
    /// What should be reported, in words.
    pub expected: String,
    /// The first event after the fault's start is the expected one (for `no event`: there was
    /// none at all).
    pub as_expected: bool,
    /// Events whose kind is not the expected one (a collision reported for a payload counts
    /// here).
    pub unexpected_events: usize,
    /// ‖x_d − x‖ of the true tip 0.5 s after the fault's start, m.
    pub tip_deviation_after_0_5_s: Option<f64>,
    /// The supervisor's metrics (`<name>_metrics.json`'s `supervisor` object).
    #[serde(flatten)]
    pub metrics: SupervisorMetrics,
}

/// `faults_summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// What ran.
    pub spec: MatrixSpec,
    /// Noise of every run: σ_θ rad, σ_θ̇ rad/s, encoder bits.
    pub noise: (f64, f64, u32),
    /// Servo rate, Hz.
    pub rate_hz: f64,
    /// One row per case.
    pub rows: Vec<Row>,
    /// The soak (None when `soak_seconds` = 0).
    pub soak: Option<Row>,
}

fn noise(seed: u64) -> NoiseSpec {
    NoiseSpec {
        theta_std: 1e-4,
        dtheta_std: 0.01,
        encoder_bits: Some(14),
        seed,
    }
}

/// The paper's set 2 at 10 kHz with noise, the supervisor on, for `duration` s.
fn base(duration: f64, seed: u64) -> Result<Scenario, String> {
    let mut s = load("paper-set2-sampled-10k").map_err(|e| e.to_string())?;
    s.duration = duration;
    s.noise = Some(noise(seed));
    s.supervisor = Some(SupervisorSpec {
        enabled: true,
        ..SupervisorSpec::default()
    });
    Ok(s)
}

/// The first time after `from` the paper's circle crosses the matrix wall going −X.
pub fn wall_crossing_after(from: f64) -> f64 {
    let period = std::f64::consts::TAU;
    let first = std::f64::consts::FRAC_PI_2 + (0.1f64).asin();
    let n = ((from - first) / period).ceil().max(0.0);
    first + n * period
}

/// Every case of the matrix (each fault × joint, reporting and with reactions).
pub fn cases(spec: &MatrixSpec) -> Result<Vec<Case>, String> {
    let tf = spec.fault_time;
    let mut out = Vec::new();
    let frozen = |j| Expect::Event {
        kind: "sensor_inconsistent",
        sensor: Some("frozen_reading"),
        joint: j,
    };
    let mismatch = |j| Expect::Event {
        kind: "sensor_inconsistent",
        sensor: Some("torque_mismatch"),
        joint: j,
    };
    let event = |kind, j| Expect::Event {
        kind,
        sensor: None,
        joint: j,
    };
    let mut push = |fault: &'static str,
                    joint: Option<u8>,
                    expect: Expect,
                    duration: f64,
                    edit: &dyn Fn(&mut Scenario)|
     -> Result<(), String> {
        for reactions in [false, true] {
            let mut s = base(duration, spec.seed)?;
            edit(&mut s);
            if let Some(sup) = s.supervisor.as_mut() {
                sup.reactions.enabled = reactions;
            }
            let name = format!(
                "{}{}-{}",
                fault.replace('_', "-"),
                joint.map_or(String::new(), |j| format!("-j{j}")),
                if reactions { "on" } else { "report" }
            );
            s.name = format!("faults-{name}");
            s.description = format!(
                "fault matrix: {fault}{} at 10 kHz with noise, supervisor {}",
                joint.map_or(String::new(), |j| format!(" on joint {j}")),
                if reactions { "on" } else { "reporting only" }
            );
            out.push(Case {
                name,
                fault,
                joint,
                reactions,
                expect,
                scenario: s,
            });
        }
        Ok(())
    };
    let faults = |f: FaultSpec| move |s: &mut Scenario| s.faults = Some(f.clone());
    push("none", None, Expect::Nothing, 50.0, &|_| {})?;
    for j in 1..=3u8 {
        push(
            "stuck_encoder",
            Some(j),
            frozen(j),
            tf + 2.0,
            &faults(FaultSpec {
                stuck_encoder: Some(StuckEncoder { joint: j, from: tf }),
                ..FaultSpec::default()
            }),
        )?;
    }
    for j in 1..=3u8 {
        push(
            "torque_loss",
            Some(j),
            mismatch(j),
            tf + 2.0,
            &faults(FaultSpec {
                torque_loss: Some(TorqueLoss {
                    joint: j,
                    time: tf,
                    fraction: 0.3,
                }),
                ..FaultSpec::default()
            }),
        )?;
    }
    let contact = wall_crossing_after(tf);
    push(
        "collision",
        Some(3),
        event("collision", 3),
        contact + 2.0,
        &faults(FaultSpec {
            collision: Some(Collision { time: tf, ..WALL }),
            ..FaultSpec::default()
        }),
    )?;
    push(
        "external_force",
        Some(3),
        event("collision", 3),
        tf + 2.0,
        &faults(FaultSpec {
            external_force: Some(ExternalForce {
                time: tf,
                duration: 0.1,
                force: [20.0, 0.0],
            }),
            ..FaultSpec::default()
        }),
    )?;
    for j in 1..=3u8 {
        push(
            "corrupt_samples",
            Some(j),
            Expect::Nothing,
            tf + 2.0,
            &faults(FaultSpec {
                corrupt_samples: vec![CorruptSample {
                    time: tf,
                    joint: j,
                    offset: 0.5,
                }],
                ..FaultSpec::default()
            }),
        )?;
    }
    push(
        "payload_step",
        Some(3),
        event("load_change", 3),
        30.0,
        &faults(FaultSpec {
            payload_step: Some(PayloadStep {
                time: 25.0,
                mass: 1.0,
            }),
            ..FaultSpec::default()
        }),
    )?;
    // A hard limit the path crosses: θ₁ falls to −0.274 rad (first below −0.25 at 4.6 s), θ₃
    // to 0.747 rad (first below 0.80 at 6.5 s); both after the start-up transient.
    push("joint_limit", Some(1), event("joint_limit", 1), 8.0, &|s| {
        if let Some(sup) = s.supervisor.as_mut() {
            sup.limits.lower[0] = -0.25;
        }
    })?;
    push("joint_limit", Some(3), event("joint_limit", 3), 9.0, &|s| {
        if let Some(sup) = s.supervisor.as_mut() {
            sup.limits.lower[2] = 0.80;
        }
    })?;
    // Speeds on the path (after the transient): |θ̇₁| ≤ 0.168, |θ̇₃| ≤ 0.363 rad/s; in the
    // start-up transient up to 1.2 and 1.4 rad/s, so the supervisor starts at 11 s, with both
    // joints below these limits (|θ̇₁| first above 0.14 rad/s at 12.3 s, |θ̇₃| above 0.3 rad/s
    // at 11.15 s).
    for (j, limit) in [(1u8, 0.14), (3u8, 0.3)] {
        push(
            "over_speed",
            Some(j),
            event("over_speed", j),
            tf + 3.0,
            &move |s| {
                if let Some(sup) = s.supervisor.as_mut() {
                    sup.start_time = 11.0;
                    sup.limits.max_speed[usize::from(j) - 1] = limit;
                }
            },
        )?;
    }
    Ok(out)
}

/// The soak: an hour (or `seconds`) of set 2 at 10 kHz with noise, 14-bit quantisation and
/// φ̂ projected onto [0, 3φ] (the workspace soak's box), the supervisor on.
pub fn soak_case(seconds: f64, seed: u64) -> Result<Case, String> {
    let mut s = base(seconds, seed)?;
    let (_, phi) = s.plant.resolve()?;
    let upper: [f64; 12] = (phi.to_vector() * 3.0).into();
    let controller_core::ModelKnowledge::Adaptive(adaptation) = &mut s.controller.model else {
        return Err("the soak's base scenario must use the adaptive law".into());
    };
    adaptation.bounds = Some(controller_core::ParameterBounds {
        lower: controller_core::ParameterVector::zeros(),
        upper: controller_core::ParameterVector::from(upper),
    });
    s.output_period = 0.1;
    s.name = "faults-soak".into();
    s.description = format!("soak: {seconds} s at 10 kHz, noise, quantisation, projection, supervisor on");
    Ok(Case {
        name: "soak".into(),
        fault: "none",
        joint: None,
        reactions: true,
        expect: Expect::Nothing,
        scenario: s,
    })
}

/// ‖x_d − x‖ at the first sample at or after `t`.
fn deviation_at(samples: &[Sample], t: f64) -> Option<f64> {
    samples
        .iter()
        .find(|s| s.t >= t - 1e-9)
        .map(|s| s.e[0].hypot(s.e[1]))
}

/// Runs one case; returns its row and samples.
pub fn run_case(case: &Case) -> Result<(Row, Vec<Sample>), String> {
    let r = run(&case.scenario, RunOptions::default())?;
    let metrics = r
        .supervision
        .clone()
        .ok_or_else(|| format!("{}: the supervisor did not run", case.name))?;
    let after = metrics.fault_start.filter(|_| case.fault != "none");
    let detection = after.and_then(|s| metrics.events.iter().find(|e| e.time >= s - 1e-12));
    let as_expected = match case.expect {
        Expect::Nothing => metrics.events.is_empty(),
        Expect::Event { kind, sensor, joint } => {
            detection.is_some_and(|e| e.kind == kind && e.sensor == sensor && e.joint == joint)
        }
    };
    let unexpected_events = metrics
        .events
        .iter()
        .filter(|e| match case.expect {
            Expect::Nothing => true,
            Expect::Event { kind, .. } => e.kind != kind,
        })
        .count();
    let row = Row {
        name: case.name.clone(),
        fault: case.fault,
        joint: case.joint,
        supervisor: if case.reactions { "on" } else { "report" },
        duration: case.scenario.duration,
        outcome: r.outcome.clone(),
        expected: case.expect.words(),
        as_expected,
        unexpected_events,
        tip_deviation_after_0_5_s: after.and_then(|s| deviation_at(&r.samples, s + 0.5)),
        metrics,
    };
    Ok((row, r.samples))
}

/// A case and the samples of its run.
pub type Kept = (Case, Vec<Sample>);

/// Runs every case in parallel (and the soak, if any); `keep` says which runs' samples to
/// return (by case name); `progress` is called once per finished run.
pub fn run_matrix(
    spec: &MatrixSpec,
    keep: &(dyn Fn(&Case) -> bool + Sync),
    progress: &(dyn Fn(&Row) + Sync),
) -> Result<(Summary, Vec<Kept>), String> {
    let mut all = cases(spec)?;
    if spec.soak_seconds > 0.0 {
        all.push(soak_case(spec.soak_seconds, spec.seed)?);
    }
    // The longest first, so that the soak does not start last.
    all.sort_by(|a, b| b.scenario.duration.total_cmp(&a.scenario.duration));
    let results: Vec<(Case, Row, Vec<Sample>)> = all
        .into_par_iter()
        .map(|case| {
            let (row, samples) = run_case(&case)?;
            progress(&row);
            let samples = if keep(&case) { samples } else { Vec::new() };
            Ok((case, row, samples))
        })
        .collect::<Result<_, String>>()?;
    let order = cases(spec)?;
    let position = |name: &str| order.iter().position(|c| c.name == name).unwrap_or(usize::MAX);
    let mut results = results;
    results.sort_by_key(|(c, _, _)| position(&c.name));
    let mut rows = Vec::new();
    let mut soak = None;
    let mut kept = Vec::new();
    for (case, row, samples) in results {
        if case.name == "soak" {
            soak = Some(row);
        } else {
            rows.push(row);
        }
        if !samples.is_empty() {
            kept.push((case, samples));
        }
    }
    Ok((
        Summary {
            spec: *spec,
            noise: (1e-4, 0.01, 14),
            rate_hz: 10_000.0,
            rows,
            soak,
        },
        kept,
    ))
}

/// The reaction's states in words: `reflex: backing off → reflex: compliant → …`.
pub fn phases_in_words(phases: &[PhaseRecord]) -> String {
    phases
        .iter()
        .skip(1)
        .map(|p| p.state.words())
        .collect::<Vec<_>>()
        .join(" → ")
}

/// The matrix as a Markdown table (the runs with reactions on).
pub fn table(summary: &Summary) -> String {
    let ms = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{:.1} ms", x * 1e3));
    let mm = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{:.2} mm", x * 1e3));
    let mut t = String::from(
        "| fault | joint | expected | reported | latency | tip off the path at detection | reaction | \
         at rest after | tip fell | false alarms |\n|---|---|---|---|---:|---:|---|---:|---:|---:|\n",
    );
    for r in summary.rows.iter().filter(|r| r.supervisor == "on") {
        let m = &r.metrics;
        let reported = match (&m.detected, m.events.is_empty()) {
            (Some(d), _) => d.clone(),
            (None, true) => "no event".into(),
            (None, false) => format!("{} before the fault", m.events.len()),
        };
        let rest = m
            .stopped_at
            .zip(m.fault_start)
            .map_or("—".to_string(), |(a, s)| format!("{:.2} s", a - s));
        t.push_str(&format!(
            "| {} | {} | {} | {}{} | {} | {} | {} | {} | {} | {} |\n",
            r.fault,
            r.joint.map_or("—".into(), |j| j.to_string()),
            r.expected,
            reported,
            if r.as_expected {
                ""
            } else {
                " **(not as expected)**"
            },
            ms(m.detection_latency),
            mm(m.tip_deviation_at_detection),
            phases_in_words(&m.reactions),
            rest,
            mm(m.reaction_started.map(|_| m.tip_fall)),
            m.false_alarms,
        ));
    }
    t
}
