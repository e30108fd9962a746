//! The paper's circle in sampled data (10 kHz) with noise and injected faults, for the
//! supervisor's closed-loop tests: the adaptive controller (today's API, one helper), the
//! shared helper plant (`common::plant_rhs_with`, `common::rk4`), and a `Supervisor` handed
//! the nominal φ (the "identified" model: exact for the nominal arm, ±20 % off for a
//! perturbed one).
#![allow(dead_code)]

use super::common::*;
use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::supervision::reaction::Active;
use controller_core::supervision::{
    Event, ReactionConfig, ReactionInput, Reactions, Supervisor, SupervisorConfig, TickInput, TickOutput,
};
use controller_core::*;
use nalgebra::{SVector, Vector2, Vector3};

/// Servo period, s.
pub const DT: f64 = 1e-4;

/// The paper's adaptive law (φ̂(0) = 0) with its sub-task θ₂ → 1 rad, clipped at 100 N·m.
pub fn paper_controller() -> AnyController<f64> {
    AnyController::new(ControllerSpec::paper_adaptive(DT)).expect("valid configuration")
}

/// Seeded xorshift64 with Box–Muller normals (reproducible noise).
pub struct Rng(pub u64);

impl Rng {
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

/// The arm with a point mass `m` at the tip of link 3 (the shared plant's payload).
pub fn with_tip_payload(p: &DynamicParameters<f64>, m: f64) -> DynamicParameters<f64> {
    controller_core::plant::with_tip_payload(p, geometry().link_lengths, m)
}

/// Every lumped parameter scaled by a factor in [1 − spread, 1 + spread], redrawn until M is
/// positive definite over a grid of poses (as host-sim's sweep does).
pub fn perturbed(rng: &mut Rng, spread: f64) -> DynamicParameters<f64> {
    loop {
        let v = params()
            .to_vector()
            .map(|x| x * (1.0 + spread * (2.0 * rng.uniform() - 1.0)));
        let p = DynamicParameters::from_vector(&v);
        let positive = (0..400).all(|k| {
            let q = Vector3::new(0.0, (k % 20) as f64 * 0.33, (k / 20) as f64 * 0.33);
            controller_core::model::dynamics::inertia(&p, &JointTrig::new(&q))
                .cholesky()
                .is_some()
        });
        if positive {
            return p;
        }
    }
}

/// A stiff wall: the half-plane X < `x` from time `from` on, pushing along +X.
#[derive(Clone, Copy, Debug)]
pub struct Wall {
    pub from: f64,
    pub x: f64,
    /// N/m.
    pub stiffness: f64,
    /// N·s/m.
    pub damping: f64,
}

impl Wall {
    /// On the paper's circle the tip passes X = 0.49 m at 0.0995 m/s going −X (just after
    /// the top, t = π/2 + 2πn + 0.1 s): a 0.1 m/s approach, perpendicular to the wall.
    pub fn paper(from: f64) -> Self {
        Self {
            from,
            x: 0.49,
            stiffness: 1e4,
            damping: 50.0,
        }
    }
}

/// What goes wrong, and when.
#[derive(Clone, Copy, Debug, Default)]
pub struct Faults {
    /// The joint's measured θ holds its last value and θ̇ reads 0 (host-sim's model).
    pub stuck: Option<(Joint, f64)>,
    /// (joint, time, fraction): the drive delivers `fraction` of the commanded torque.
    pub torque_loss: Option<(Joint, f64, f64)>,
    /// (time, kg) at the tip of link 3.
    pub payload: Option<(f64, f64)>,
    pub wall: Option<Wall>,
}

impl Faults {
    /// When the fault starts (for a wall: when it appears; contact is later).
    pub fn start(&self) -> f64 {
        [
            self.stuck.map(|s| s.1),
            self.torque_loss.map(|l| l.1),
            self.payload.map(|p| p.0),
            self.wall.map(|w| w.from),
        ]
        .into_iter()
        .flatten()
        .fold(f64::INFINITY, f64::min)
    }
}

/// One run.
pub struct Scenario {
    pub duration: f64,
    /// The true arm.
    pub plant: DynamicParameters<f64>,
    /// 14-bit angles with σ_θ = 10⁻⁴ rad, σ_θ̇ = 0.01 rad/s (host-sim's sweep noise).
    pub noise: bool,
    pub seed: u64,
    pub faults: Faults,
    pub supervisor: SupervisorConfig<f64>,
    /// Reactions take over the torque after an event (`None`: events are only recorded).
    pub reactions: Option<ReactionConfig<f64>>,
    /// A commanded brake holds the arm (a perfect brake) after this long, s.
    pub brake_delay: f64,
    /// The supervisor (and with it the reactions) runs from this time on, s.
    pub supervise_from: f64,
}

impl Scenario {
    pub fn paper(duration: f64) -> Self {
        Self {
            duration,
            plant: params(),
            noise: true,
            seed: 0x1234_5678_9abc_def1,
            faults: Faults::default(),
            supervisor: SupervisorConfig::paper(DT),
            reactions: None,
            brake_delay: 0.05,
            supervise_from: 0.0,
        }
    }
}

/// An event with its time and the true tip's distance from the desired path then.
#[derive(Clone, Copy, Debug)]
pub struct Timed {
    pub event: Event,
    pub t: f64,
    pub tip_deviation: f64,
}

/// What happened once a reaction took over.
#[derive(Clone, Debug, Default)]
pub struct ReactionRecord {
    /// When the first reaction started, s.
    pub started: Option<f64>,
    /// Each change of the reaction's state: (t, name).
    pub phases: Vec<(f64, String)>,
    /// max |τᵢ| commanded by the reactions.
    pub peak_torque: [f64; 3],
    /// The first time every true |θ̇ᵢ| < 10⁻³ rad/s after the start (or the brake held), s.
    pub rest_at: Option<f64>,
    /// How far the true tip fell below its height at the start, max over the run, m.
    pub tip_fall: f64,
    /// The true tip every 10 ms from the start of the first reaction: (t, tip).
    pub tip_trace: Vec<(f64, Vector2<f64>)>,
    /// When the brake held the arm, s.
    pub braked_at: Option<f64>,
    /// The true tip when the first reaction started, m.
    pub tip_at_start: Option<Vector2<f64>>,
}

/// The name of a reaction's state, for the record.
fn state_name(a: &Active<f64>) -> String {
    match a {
        Active::None => "none".into(),
        Active::Stop0(_) => "stop0".into(),
        Active::Stop(s) => format!("stop {:?} {:?}", s.phase(), s.distrusted()),
        Active::Reflex(r) => format!("reflex {:?}", r.phase()),
    }
}

/// What a run measured.
pub struct Run {
    pub events: Vec<Timed>,
    /// First tick the tip was inside the wall.
    pub contact: Option<f64>,
    /// max |change| per joint while armed and before any fault.
    pub quiet_change: [f64; 3],
    /// The supervisor's load estimate at the end, kg.
    pub load: f64,
    pub supervisor: Supervisor<f64>,
    /// Largest wall force, N.
    pub peak_contact_force: f64,
    pub reaction: ReactionRecord,
}

impl ReactionRecord {
    /// How far the tip moved over the last `seconds` of the trace, m.
    pub fn motion_over_last(&self, seconds: f64) -> f64 {
        let Some(&(end, _)) = self.tip_trace.last() else {
            return 0.0;
        };
        let window: Vec<_> = self
            .tip_trace
            .iter()
            .filter(|(t, _)| *t >= end - seconds)
            .collect();
        let Some((_, first)) = window.first() else {
            return 0.0;
        };
        window.iter().map(|(_, p)| (p - first).norm()).fold(0.0, f64::max)
    }
}

impl Run {
    /// Events that fired before the fault started (false alarms).
    pub fn false_alarms(&self, faults: &Faults) -> Vec<Timed> {
        let start = faults.start();
        self.events.iter().copied().filter(|e| e.t < start).collect()
    }
}

/// Runs `s`; `each` sees every tick's time and supervisor output.
pub fn run_with(s: &Scenario, mut each: impl FnMut(f64, &TickOutput<f64>)) -> Run {
    let g = geometry();
    let mut controller = paper_controller();
    let mut supervisor = Supervisor::new(&s.supervisor).expect("valid supervisor");
    let identified = params().to_vector();
    let circle = Circle::paper();
    let quantum = 2.0 * std::f64::consts::PI / 16384.0;
    let mut rng = Rng(s.seed);
    let mut x = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.0, 0.0, 0.0]);
    let mut stuck_at: Option<f64> = None;
    let f = s.faults;
    let start = f.start();
    let mut events = Vec::new();
    let mut contact = None;
    let mut quiet_change = [0.0f64; 3];
    let mut reactions = s.reactions.map(|c| Reactions::new(&c).expect("valid reactions"));
    let mut record = ReactionRecord::default();
    let mut last_change = [0.0f64; 3];
    let mut brake_since: Option<f64> = None;
    let mut held = false;
    let mut peak_contact_force = 0.0f64;
    for k in 0..(s.duration / DT).round() as usize {
        let t = k as f64 * DT;
        let (q, qd) = split(&x);
        let (mut qm, mut qdm) = (q, qd);
        if s.noise {
            qm = q.map(|v| ((v + 1e-4 * rng.normal()) / quantum).round() * quantum);
            qdm = qd.map(|v| v + 0.01 * rng.normal());
        }
        if let Some((joint, from)) = f.stuck {
            if t >= from {
                let i = joint.index();
                let held = *stuck_at.get_or_insert(qm[i]);
                qm[i] = held;
                qdm[i] = 0.0;
            }
        }
        let desired = circle.sample(t);
        let trig = JointTrig::new(&qm);
        let phi_hat = *controller.parameters();
        let reaction_input = ReactionInput {
            trig: &trig,
            position: &qm,
            velocity: &qdm,
            parameters: &phi_hat,
            change: &last_change,
        };
        let command = reactions.as_mut().and_then(|r| r.tick(&reaction_input));
        let tau = match command {
            Some(c) => {
                for (peak, v) in record.peak_torque.iter_mut().zip(c.torque.iter()) {
                    *peak = peak.max(v.abs());
                }
                if c.brake {
                    brake_since.get_or_insert(t);
                }
                if c.drive_enabled {
                    c.torque
                } else {
                    Vector3::zeros()
                }
            }
            None => controller.step(&qm, &qdm, &desired).expect("step").torque,
        };
        // The supervisor runs while the drives deliver what they are given (not once the
        // reaction has turned them off and the brake holds).
        let drives_on = reactions.as_ref().is_none_or(|r| !r.is_off());
        let out = if t >= s.supervise_from && drives_on {
            supervisor.tick(&TickInput {
                trig: &trig,
                position: &qm,
                velocity: &qdm,
                applied_torque: &tau,
                parameters: &identified,
            })
        } else {
            TickOutput {
                change: [0.0; 3],
                armed: false,
                event: None,
            }
        };
        each(t, &out);
        if let (Some(r), Some(e)) = (reactions.as_mut(), out.event) {
            r.on_event(
                &e,
                &ReactionInput {
                    change: &out.change,
                    ..reaction_input
                },
            );
        }
        last_change = out.change;
        if out.armed && t < start {
            for (worst, c) in quiet_change.iter_mut().zip(out.change) {
                *worst = worst.max(c.abs());
            }
        }
        let true_tip = Kinematics::new(&g, &JointTrig::new(&q), &qd).position;
        if let Some(event) = out.event {
            events.push(Timed {
                event,
                t,
                tip_deviation: (desired.position - true_tip).norm(),
            });
        }
        if let Some(r) = &reactions {
            let name = state_name(r.active());
            if record.phases.last().is_none_or(|(_, last)| *last != name) {
                record.phases.push((t, name));
            }
            if r.is_active() && record.started.is_none() {
                record.started = Some(t);
                record.tip_at_start = Some(true_tip);
            }
            if let Some(start) = record.tip_at_start {
                record.tip_fall = record.tip_fall.max(start.y - true_tip.y);
                let resting = held || qd.abs().max() < 1e-3;
                if resting && record.rest_at.is_none() {
                    record.rest_at = Some(t);
                }
                if k % 100 == 0 {
                    record.tip_trace.push((t, true_tip));
                }
            }
        }
        if let Some(since) = brake_since {
            if !held && t - since >= s.brake_delay {
                held = true;
                record.braked_at = Some(t);
            }
        }
        if let Some(w) = f.wall {
            if contact.is_none() && t >= w.from && true_tip.x < w.x {
                contact = Some(t);
            }
        }
        let mut applied = tau;
        if let Some((joint, from, fraction)) = f.torque_loss {
            if t >= from {
                applied[joint.index()] *= fraction;
            }
        }
        let plant = match f.payload {
            Some((from, m)) if t >= from => with_tip_payload(&s.plant, m),
            _ => s.plant,
        };
        if let Some(w) = f.wall {
            let kin = Kinematics::new(&g, &JointTrig::new(&q), &qd);
            let depth = w.x - kin.position.x;
            if t >= w.from && depth > 0.0 {
                let push = (w.stiffness * depth - w.damping * (kin.jacobian * qd).x).max(0.0);
                peak_contact_force = peak_contact_force.max(push);
            }
        }
        if held {
            // A perfect brake: the arm does not move.
            x = SVector::<f64, 6>::from([q.x, q.y, q.z, 0.0, 0.0, 0.0]);
            continue;
        }
        let wall = f.wall;
        let rhs = |tt: f64, state: &SVector<f64, 6>| {
            let (qq, qqd) = split(state);
            let mut total = applied;
            if let Some(w) = wall {
                let kin = Kinematics::new(&g, &JointTrig::new(&qq), &qqd);
                let depth = w.x - kin.position.x;
                if tt >= w.from && depth > 0.0 {
                    let speed = (kin.jacobian * qqd).x;
                    let push = (w.stiffness * depth - w.damping * speed).max(0.0);
                    total += kin.jacobian.transpose() * Vector2::new(push, 0.0);
                }
            }
            plant_rhs_with(&plant, state, &total)
        };
        x = rk4(&rhs, t, &x, DT);
    }
    Run {
        events,
        contact,
        quiet_change,
        load: supervisor.load(),
        supervisor,
        peak_contact_force,
        reaction: record,
    }
}

/// [`run_with`] without a per-tick hook.
pub fn run(s: &Scenario) -> Run {
    run_with(s, |_, _| {})
}
