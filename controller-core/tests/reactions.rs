//! The reactions' state machines tick by tick, without a plant: transitions, torque bounds,
//! the gravity they compensate, and how events start and escalate them.

mod common;

use common::*;
use controller_core::model::dynamics::gravity;
use controller_core::model::trig::JointTrig;
use controller_core::supervision::reaction::controlled_stop::StopPhase;
use controller_core::supervision::reaction::reflex::ReflexPhase;
use controller_core::supervision::reaction::Active;
use controller_core::supervision::{
    Command, Event, EventKind, ReactionConfig, ReactionInput, ReactionKind, Reactions, SensorFault,
};
use controller_core::*;
use nalgebra::Vector3;

const DT: f64 = 1e-4;

fn event(kind: EventKind, joint: Joint) -> Event {
    Event { kind, joint, tick: 0 }
}

/// A fixed measurement: pose, speeds, residual change.
struct Measured {
    theta: Vector3<f64>,
    velocity: Vector3<f64>,
    change: [f64; 3],
    phi: ParameterVector<f64>,
    trig: JointTrig<f64>,
}

impl Measured {
    fn new(theta: Vector3<f64>, velocity: Vector3<f64>) -> Self {
        Self {
            theta,
            velocity,
            change: [0.0; 3],
            phi: params().to_vector(),
            trig: JointTrig::new(&theta),
        }
    }
    fn input(&self) -> ReactionInput<'_, f64> {
        ReactionInput {
            trig: &self.trig,
            position: &self.theta,
            velocity: &self.velocity,
            parameters: &self.phi,
            change: &self.change,
        }
    }
    fn gravity(&self) -> Vector3<f64> {
        gravity(&geometry(), &params(), &self.trig)
    }
}

fn reactions() -> Reactions<f64> {
    Reactions::new(&ReactionConfig::paper(DT)).expect("valid")
}

fn stop_phase(r: &Reactions<f64>) -> Option<StopPhase> {
    match r.active() {
        Active::Stop(s) => Some(s.phase()),
        _ => None,
    }
}

#[test]
fn stop0_turns_the_torque_off_and_brakes_whatever_it_measures() {
    let mut r = reactions();
    let m = Measured::new(Vector3::new(0.1, 0.5, 1.5), Vector3::new(3.0, -2.0, 1.0));
    let mut c = ReactionConfig::paper(DT);
    c.policy.collision = ReactionKind::Stop0;
    let mut r0 = Reactions::new(&c).expect("valid");
    r0.on_event(&event(EventKind::Collision, Joint::First), &m.input());
    for _ in 0..100 {
        assert_eq!(r0.tick(&m.input()), Some(Command::off()));
    }
    assert!(r0.is_off());
    // No reaction: the controller's torque is used.
    assert_eq!(r.tick(&m.input()), None);
    assert!(!r.is_active());
}

#[test]
fn stop1_at_rest_brakes_then_turns_the_torque_off_after_the_engage_time() {
    let c = ReactionConfig::paper(DT);
    let mut r = reactions();
    let m = Measured::new(Vector3::new(0.1, 0.5, 1.5), Vector3::zeros());
    r.on_event(&event(EventKind::JointLimit, Joint::Second), &m.input());
    let mut phases = Vec::new();
    for k in 0..2000u32 {
        let cmd = r.tick(&m.input()).expect("a reaction");
        let phase = stop_phase(&r).expect("a stop");
        if phases.last().is_none_or(|(_, p)| *p != phase) {
            phases.push((k, phase));
        }
        if phase != StopPhase::Off {
            // At rest on its reference: the torque is the model's gravity, within 1e-9.
            assert!((cmd.torque - m.gravity()).abs().max() < 1e-9, "{:?}", cmd.torque);
            assert!(cmd.drive_enabled);
        }
        assert_eq!(cmd.brake, phase != StopPhase::Decelerating);
    }
    // Rest for rest_time (50 ms = 500 ticks) after the one-tick ramp; brake 50 ms; off.
    let rest = (c.stop.rest_time / DT).round() as u32;
    let brake = (c.stop.brake_engage_time / DT).round() as u32;
    println!("Stop1 phases at rest: {phases:?}");
    assert_eq!(phases[0], (0, StopPhase::Decelerating));
    assert_eq!(phases[1].1, StopPhase::Braking);
    assert!(phases[1].0.abs_diff(rest) <= 2, "{phases:?}");
    assert_eq!(phases[2].1, StopPhase::Off);
    assert!((phases[2].0 - phases[1].0).abs_diff(brake) <= 2, "{phases:?}");
    assert!(r.is_off());
}

#[test]
fn a_stop_that_does_not_come_to_rest_ends_in_torque_off_after_the_settle_time() {
    let c = ReactionConfig::paper(DT);
    let mut r = reactions();
    let start = Measured::new(Vector3::new(0.1, 0.5, 1.5), Vector3::new(0.4, 0.0, 0.0));
    r.on_event(&event(EventKind::OverSpeed, Joint::First), &start.input());
    // The arm keeps moving at 0.4 rad/s whatever the torque (a runaway).
    let ramp = 0.4 / c.stop.deceleration[0];
    let mut off_at = None;
    for k in 0..30_000u32 {
        let cmd = r.tick(&start.input()).expect("a reaction");
        assert!(cmd.torque.iter().zip(c.torque_limit).all(|(t, l)| t.abs() <= l));
        if off_at.is_none() && stop_phase(&r) == Some(StopPhase::Off) {
            off_at = Some(f64::from(k) * DT);
        }
    }
    let off = off_at.expect("torque off");
    println!("runaway: Stop1 ramp {ramp} s, torque off at {off} s");
    assert!((off - (ramp + c.stop.max_settle_time)).abs() < 2e-3);
}

#[test]
fn the_stop_torque_is_clipped_to_the_limits() {
    let mut c = ReactionConfig::paper(DT);
    c.torque_limit = [5.0, 3.0, 1.0];
    let mut r = Reactions::new(&c).expect("valid");
    let m = Measured::new(Vector3::new(0.1, 0.5, 1.5), Vector3::new(2.0, -2.0, 2.0));
    r.on_event(&event(EventKind::JointLimit, Joint::First), &m.input());
    // Far from the reference and fast: the servo law asks for far more than the limits.
    let far = Measured::new(Vector3::new(1.1, -0.5, 2.5), Vector3::new(-3.0, 3.0, -3.0));
    for _ in 0..1000 {
        let cmd = r.tick(&far.input()).expect("a reaction");
        for (t, l) in cmd.torque.iter().zip(c.torque_limit) {
            assert!(t.abs() <= l, "{t} beyond {l}");
        }
    }
    let cmd = r.tick(&far.input()).expect("a reaction");
    assert!(
        cmd.torque.iter().zip(c.torque_limit).all(|(t, l)| t.abs() == l),
        "saturated: {:?}",
        cmd.torque
    );
}

#[test]
fn stop2_holds_and_a_sensor_stop_never_holds() {
    let mut c = ReactionConfig::paper(DT);
    c.policy.joint_limit = ReactionKind::Stop2;
    c.policy.sensor = ReactionKind::Stop2;
    let m = Measured::new(Vector3::new(0.1, 0.5, 1.5), Vector3::zeros());
    let mut r = Reactions::new(&c).expect("valid");
    r.on_event(&event(EventKind::JointLimit, Joint::Third), &m.input());
    for _ in 0..5000 {
        r.tick(&m.input());
    }
    assert_eq!(stop_phase(&r), Some(StopPhase::Holding));
    assert!(r.is_holding() && !r.is_off());
    let mut r = Reactions::new(&c).expect("valid");
    r.on_event(
        &event(
            EventKind::SensorInconsistent(SensorFault::FrozenReading),
            Joint::Third,
        ),
        &m.input(),
    );
    for _ in 0..5000 {
        r.tick(&m.input());
    }
    assert_eq!(stop_phase(&r), Some(StopPhase::Off), "holding needs the sensor");
}

#[test]
fn a_sensor_stop_ignores_the_failed_joints_reading() {
    // The stop of a frozen θ₂ computes with θ₂ at its value at the start and zero speed, and
    // gives joint 2 only gravity: whatever θ₂ reads afterwards changes nothing.
    let start = Measured::new(Vector3::new(0.1, 0.5, 1.5), Vector3::zeros());
    let mut a = reactions();
    let mut b = reactions();
    let frozen = event(
        EventKind::SensorInconsistent(SensorFault::FrozenReading),
        Joint::Second,
    );
    a.on_event(&frozen, &start.input());
    b.on_event(&frozen, &start.input());
    let lying = Measured::new(Vector3::new(0.1, 2.0, 1.5), Vector3::new(0.0, 5.0, 0.0));
    for _ in 0..100 {
        let (ca, cb) = (a.tick(&start.input()), b.tick(&lying.input()));
        assert_eq!(ca, cb);
    }
    let cmd = a.tick(&start.input()).expect("a reaction");
    assert!(
        (cmd.torque.y - start.gravity().y).abs() < 1e-12,
        "joint 2 gets gravity only"
    );
}

#[test]
fn the_reflex_retracts_along_the_contact_torque_then_floats_then_holds() {
    let c = ReactionConfig::paper(DT);
    let mut r = reactions();
    let mut m = Measured::new(Vector3::new(0.1, 0.5, 1.5), Vector3::new(0.2, -0.1, 0.3));
    m.change = [2.0, -1.0, 0.5];
    r.on_event(&event(EventKind::Collision, Joint::Third), &m.input());
    let damping = Vector3::from(c.reflex.damping);
    let floating = m.gravity() - m.velocity.component_mul(&damping);
    let mut phases = Vec::new();
    for k in 0..6000u32 {
        let cmd = r.tick(&m.input()).expect("a reaction");
        let phase = match r.active() {
            Active::Reflex(x) => x.phase(),
            other => panic!("{other:?}"),
        };
        if phases.last().is_none_or(|(_, p)| *p != phase) {
            phases.push((k, phase));
        }
        match phase {
            ReflexPhase::Retracting => {
                let want = floating + Vector3::from(m.change) * c.reflex.back_off_gain;
                assert!((cmd.torque - want).abs().max() < 1e-12);
            }
            ReflexPhase::Compliant => assert!((cmd.torque - floating).abs().max() < 1e-12),
            ReflexPhase::Holding => {}
        }
        assert!(!cmd.brake && cmd.drive_enabled);
    }
    println!("reflex phases: {phases:?}");
    let ticks = |s: f64| (s / DT).round() as u32;
    assert_eq!(phases.len(), 3);
    assert!(phases[1].0.abs_diff(ticks(c.reflex.retract_time)) <= 2);
    assert!((phases[2].0 - phases[1].0).abs_diff(ticks(c.reflex.compliant_time)) <= 2);
    assert!(r.is_holding());
}

#[test]
fn events_start_and_escalate_reactions_by_severity() {
    let m = Measured::new(Vector3::new(0.1, 0.5, 1.5), Vector3::zeros());
    let mut r = reactions();
    // A load change: no reaction.
    r.on_event(&event(EventKind::LoadChange, Joint::Third), &m.input());
    assert!(!r.is_active());
    // A collision: the reflex; a joint limit then: Stop1 replaces it.
    r.on_event(&event(EventKind::Collision, Joint::Third), &m.input());
    assert!(matches!(r.active(), Active::Reflex(_)));
    r.on_event(&event(EventKind::JointLimit, Joint::First), &m.input());
    assert_eq!(stop_phase(&r), Some(StopPhase::Decelerating));
    // A collision now is milder than the running Stop1: nothing changes.
    let before = *r.active();
    r.on_event(&event(EventKind::Collision, Joint::Second), &m.input());
    assert_eq!(*r.active(), before);
    // A frozen sensor restarts the stop without it; a second one is Stop0.
    r.on_event(
        &event(
            EventKind::SensorInconsistent(SensorFault::FrozenReading),
            Joint::Second,
        ),
        &m.input(),
    );
    assert!(matches!(r.active(), Active::Stop(s) if s.distrusted() == Some(Joint::Second)));
    r.on_event(
        &event(
            EventKind::SensorInconsistent(SensorFault::FrozenReading),
            Joint::Third,
        ),
        &m.input(),
    );
    assert!(matches!(r.active(), Active::Stop0(_)));
    r.reset();
    assert!(!r.is_active());
}

#[test]
fn invalid_reaction_configurations_are_rejected_by_name() {
    type Breaks = fn(&mut ReactionConfig<f64>);
    let cases: [(Breaks, &str); 5] = [
        (|c| c.torque_limit[1] = 0.0, "reaction.torque_limit"),
        (
            |c| c.stop.deceleration[0] = f64::NAN,
            "reaction.stop.deceleration",
        ),
        (|c| c.stop.rest_speed = 0.0, "reaction.stop.rest_speed"),
        (|c| c.reflex.back_off_gain = -1.0, "reaction.reflex.back_off_gain"),
        (
            |c| c.policy.sensor = ReactionKind::Reflex,
            "reaction.policy.sensor",
        ),
    ];
    for (breaks, field) in cases {
        let mut c = ReactionConfig::paper(DT);
        breaks(&mut c);
        assert_eq!(Reactions::new(&c).expect_err("invalid").field(), field);
    }
}
