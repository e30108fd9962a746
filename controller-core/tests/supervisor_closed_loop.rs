//! The supervisor on the paper's circle at 10 kHz, with 14-bit angles and velocity noise:
//! every fault gives its event on the right joint in time, and nothing fires
//! without a fault — from φ̂(0) = 0, with ±20 % parameter errors, and across a 1 kg payload
//! (a load change, not a collision).

mod common;
mod supervision_sim;

use controller_core::supervision::{EventKind, SensorFault, SupervisorConfig};
use controller_core::Joint;
use supervision_sim::*;

/// The first event at or after the fault started.
fn first_after(r: &Run, from: f64) -> Timed {
    *r.events
        .iter()
        .find(|e| e.t >= from)
        .expect("an event after the fault")
}

#[test]
fn no_false_alarm_on_the_circle_from_phi_hat_zero_with_noise() {
    // 30 s from φ̂(0) = 0 (the paper's transient: e(0) = 4.4 cm), noise and quantization.
    let s = Scenario::paper(30.0);
    let r = run(&s);
    let thr = s.supervisor.residual.threshold;
    println!(
        "no fault, 30 s: {} events; max |change| while armed {:.3?} N·m against thresholds {thr:?}",
        r.events.len(),
        r.quiet_change
    );
    assert!(r.events.is_empty(), "false alarms: {:?}", r.events);
    for (joint, (change, limit)) in Joint::ALL.iter().zip(r.quiet_change.iter().zip(thr)) {
        assert!(*change < 0.6 * limit, "{joint}: margin too thin");
    }
}

#[test]
fn no_false_alarm_with_parameter_errors_of_20_percent() {
    // The true arm differs from the model handed to the supervisor by up to ±20 % in every
    // lumped parameter (the Monte-Carlo sweep's spread).
    let mut rng = Rng(7);
    let mut worst = [0.0f64; 3];
    for draw in 0..4 {
        let mut s = Scenario::paper(15.0);
        s.plant = perturbed(&mut rng, 0.2);
        s.seed = 100 + draw;
        let r = run(&s);
        assert!(r.events.is_empty(), "draw {draw}: false alarms {:?}", r.events);
        for (w, c) in worst.iter_mut().zip(r.quiet_change) {
            *w = w.max(c);
        }
    }
    let thr = SupervisorConfig::<f64>::paper(DT).residual.threshold;
    println!("±20 % parameters, 4 draws × 15 s: no events; max |change| while armed {worst:.3?} N·m (thresholds {thr:?})");
    for (joint, (w, limit)) in Joint::ALL.iter().zip(worst.iter().zip(thr)) {
        assert!(*w < 0.8 * limit, "{joint}: {w:.3} N·m");
    }
}

#[test]
fn a_stuck_encoder_on_each_joint_is_a_sensor_event_with_the_tip_within_20_mm() {
    for joint in Joint::ALL {
        let mut s = Scenario::paper(12.3);
        s.faults.stuck = Some((joint, 12.0));
        let r = run(&s);
        assert!(r.false_alarms(&s.faults).is_empty(), "{:?}", r.events);
        let e = first_after(&r, 12.0);
        println!(
            "stuck encoder on {joint}: {} after {:.1} ms, true tip {:.2} mm off the path",
            e.event,
            (e.t - 12.0) * 1e3,
            e.tip_deviation * 1e3
        );
        assert_eq!(
            e.event.kind,
            EventKind::SensorInconsistent(SensorFault::FrozenReading)
        );
        assert_eq!(e.event.joint, joint);
        assert!(e.tip_deviation < 0.020, "{} mm", e.tip_deviation * 1e3);
    }
}

#[test]
fn torque_loss_to_30_percent_on_each_joint_is_detected_within_100_ms() {
    for joint in Joint::ALL {
        let mut s = Scenario::paper(12.2);
        s.faults.torque_loss = Some((joint, 12.0, 0.3));
        let r = run(&s);
        assert!(r.false_alarms(&s.faults).is_empty(), "{:?}", r.events);
        let e = first_after(&r, 12.0);
        println!(
            "torque loss to 30 % on {joint}: {} after {:.1} ms",
            e.event,
            (e.t - 12.0) * 1e3
        );
        assert_eq!(
            e.event.kind,
            EventKind::SensorInconsistent(SensorFault::TorqueMismatch)
        );
        assert_eq!(e.event.joint, joint);
        assert!(e.t - 12.0 < 0.100);
    }
}

#[test]
fn a_wall_at_0_1_m_per_s_is_a_collision_within_20_ms_of_contact() {
    let mut s = Scenario::paper(14.4);
    s.faults.wall = Some(Wall::paper(13.0));
    let r = run(&s);
    assert!(r.false_alarms(&s.faults).is_empty(), "{:?}", r.events);
    let contact = r.contact.expect("the tip reaches the wall");
    let e = first_after(&r, contact);
    println!(
        "wall (10⁴ N/m) at {contact:.4} s: {} after {:.1} ms",
        e.event,
        (e.t - contact) * 1e3
    );
    assert_eq!(e.event.kind, EventKind::Collision);
    assert_eq!(e.event.joint, Joint::Third, "the tip link is in contact");
    assert!(e.t - contact < 0.020);
}

#[test]
fn a_1_kg_payload_is_one_load_change_taken_into_the_model_not_a_collision() {
    let mut s = Scenario::paper(30.0);
    s.faults.payload = Some((25.0, 1.0));
    let r = run(&s);
    println!(
        "1 kg payload at 25 s: events {:?}; load taken into the model {:.3} kg",
        r.events
            .iter()
            .map(|e| (e.event.to_string(), e.t))
            .collect::<Vec<_>>(),
        r.load
    );
    assert_eq!(r.events.len(), 1, "{:?}", r.events);
    let e = r.events[0];
    assert_eq!(e.event.kind, EventKind::LoadChange);
    assert!(e.t >= 25.0 && e.t - 25.0 < 0.030);
    assert!((r.load - 1.0).abs() < 0.2, "load estimate {} kg", r.load);
}

#[test]
fn without_the_frozen_check_a_stuck_theta2_shows_in_the_residual_only_far_off_the_path() {
    // Why the frozen-reading check exists: the sub-task holds θ₂ still, so a frozen θ₂ looks
    // consistent to the model (the controller is consistent with what it measures), and the
    // true θ₂ drifts off unseen until its coupling into joints 1 and 3 grows. Measured, not
    // wanted: the residual's first event comes with the tip already > 20 mm off.
    let mut s = Scenario::paper(13.5);
    s.supervisor.frozen_time = None;
    s.faults.stuck = Some((Joint::Second, 12.0));
    let r = run(&s);
    assert!(r.false_alarms(&s.faults).is_empty(), "{:?}", r.events);
    match r.events.iter().find(|e| e.t >= 12.0) {
        Some(e) => {
            println!(
                "stuck θ₂, residual only: {} after {:.0} ms, tip {:.0} mm off",
                e.event,
                (e.t - 12.0) * 1e3,
                e.tip_deviation * 1e3
            );
            assert!(e.tip_deviation > 0.020);
            assert!(
                e.event.kind != EventKind::SensorInconsistent(SensorFault::FrozenReading),
                "with the check off, frozen counts are no evidence"
            );
        }
        None => println!("stuck θ₂, residual only: no event within 1.5 s"),
    }
}
