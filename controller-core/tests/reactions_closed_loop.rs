//! The reactions on the simulated arm, started by the supervisor's events on the paper's
//! circle (10 kHz, noise): Stop1 after a joint limit and after over-speed, Stop2, the sensor
//! stop for a frozen encoder, and the collision reflex against a wall.

mod common;
mod supervision_sim;

use controller_core::supervision::{EventKind, ReactionConfig, ReactionKind};
use controller_core::Joint;
use supervision_sim::*;

fn with_reactions(mut s: Scenario) -> Scenario {
    s.reactions = Some(ReactionConfig::paper(DT));
    s
}

fn show(name: &str, r: &Run) {
    let rec = &r.reaction;
    println!(
        "{name}: events {:?}\n  phases {:?}\n  peak |τ| {:.1?} N·m, rest at {:?} s, braked at {:?} s, tip fell {:.2} mm, \
         tip motion over the last second {:.4} mm",
        r.events.iter().map(|e| (e.event.to_string(), e.t)).collect::<Vec<_>>(),
        rec.phases,
        rec.peak_torque,
        rec.rest_at,
        rec.braked_at,
        rec.tip_fall * 1e3,
        rec.motion_over_last(1.0) * 1e3
    );
}

/// Stop1's target: at rest, every |τᵢ| within its limit, the tip not fallen 10 mm, braked.
fn assert_stop1(r: &Run, limit: f64) {
    let rec = &r.reaction;
    let start = rec.started.expect("a reaction started");
    assert!(
        rec.peak_torque.iter().all(|t| *t <= limit),
        "{:?}",
        rec.peak_torque
    );
    assert!(
        rec.rest_at.is_some_and(|t| t - start < 1.0),
        "rest at {:?}",
        rec.rest_at
    );
    assert!(rec.tip_fall < 0.010, "the tip fell {} mm", rec.tip_fall * 1e3);
    let names: Vec<&str> = rec.phases.iter().map(|(_, n)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "none",
            "stop Decelerating None",
            "stop Braking None",
            "stop Off None"
        ],
        "{:?}",
        rec.phases
    );
    assert!(rec.braked_at.is_some());
}

#[test]
fn stop1_after_a_joint_limit_comes_to_rest_within_the_torque_limits_and_the_tip_falls_less_than_10_mm() {
    // θ₃ (1.03 rad at 12 s, range 0.75–1.47 rad on the path) later rises through 1.40 rad;
    // supervision starts at 12 s, after the start-up transient (θ₃(0) = 1.5 rad).
    let mut s = with_reactions(Scenario::paper(20.0));
    s.supervise_from = 12.0;
    s.supervisor.limits.upper[2] = 1.40;
    let r = run(&s);
    show("joint limit → Stop1", &r);
    assert_eq!(r.events.len(), 1, "{:?}", r.events);
    assert_eq!(
        r.events.first().map(|e| (e.event.kind, e.event.joint)),
        Some((EventKind::JointLimit, Joint::Third))
    );
    assert!(
        r.events.first().is_some_and(|e| e.t > 12.5),
        "a crossing, not the start"
    );
    assert_stop1(&r, 100.0);
}

#[test]
fn stop1_after_over_speed_comes_to_rest_within_the_torque_limits_and_the_tip_falls_less_than_10_mm() {
    // θ₃ reaches 0.35 rad/s on the path; the limit is 0.3 rad/s.
    let mut s = with_reactions(Scenario::paper(16.0));
    s.supervise_from = 10.0;
    s.supervisor.limits.max_speed[2] = 0.3;
    let mut c = ReactionConfig::paper(DT);
    c.torque_limit = [40.0, 20.0, 10.0];
    s.reactions = Some(c);
    let r = run(&s);
    show("over-speed → Stop1 (|τ| ≤ 40, 20, 10 N·m)", &r);
    assert_eq!(r.events.len(), 1, "{:?}", r.events);
    assert!(
        r.events.first().is_some_and(|e| e.t > 10.5),
        "a crossing, not the start"
    );
    assert_eq!(
        r.events.first().map(|e| (e.event.kind, e.event.joint)),
        Some((EventKind::OverSpeed, Joint::Third))
    );
    let rec = &r.reaction;
    assert!(rec.peak_torque[0] <= 40.0 && rec.peak_torque[1] <= 20.0 && rec.peak_torque[2] <= 10.0);
    assert_stop1(&r, 40.0);
}

#[test]
fn stop2_decelerates_and_holds_the_position() {
    let mut s = with_reactions(Scenario::paper(20.0));
    s.supervise_from = 12.0;
    s.supervisor.limits.upper[2] = 1.40;
    let mut c = ReactionConfig::paper(DT);
    c.policy.joint_limit = ReactionKind::Stop2;
    s.reactions = Some(c);
    let r = run(&s);
    show("joint limit → Stop2", &r);
    let rec = &r.reaction;
    let names: Vec<&str> = rec.phases.iter().map(|(_, n)| n.as_str()).collect();
    assert_eq!(names, ["none", "stop Decelerating None", "stop Holding None"]);
    let rest = rec.rest_at.expect("at rest");
    assert!(rest - rec.started.expect("started") < 1.0);
    assert!(20.0 - rest > 2.0, "held for more than 2 s");
    assert!(
        rec.braked_at.is_none(),
        "Stop2 holds with the drives, not the brake"
    );
    let motion = rec.motion_over_last(1.0);
    assert!(
        motion < 1e-4,
        "the tip moved {} mm in the last second of the hold",
        motion * 1e3
    );
    assert!(rec.tip_fall < 0.010);
}

#[test]
fn a_frozen_encoder_stops_the_arm_without_that_sensor_and_ends_braked() {
    for joint in Joint::ALL {
        let mut s = with_reactions(Scenario::paper(13.5));
        s.faults.stuck = Some((joint, 12.0));
        let r = run(&s);
        show(&format!("stuck encoder on {joint} → sensor stop"), &r);
        assert_eq!(r.events.len(), 1, "{:?}", r.events);
        let rec = &r.reaction;
        let names: Vec<String> = rec.phases.iter().map(|(_, n)| n.clone()).collect();
        let d = format!("{:?}", Some(joint));
        assert_eq!(
            names,
            [
                "none".to_string(),
                format!("stop Decelerating {d}"),
                format!("stop Braking {d}"),
                format!("stop Off {d}")
            ],
            "{:?}",
            rec.phases
        );
        assert!(rec.peak_torque.iter().all(|t| *t <= 100.0));
        let braked = rec.braked_at.expect("braked");
        assert!(
            braked - 12.0 < 1.0,
            "braked {:.3} s after the fault",
            braked - 12.0
        );
        // Measured (the failed joint is not controlled on the way to the brake):
        assert!(rec.tip_fall < 0.020, "tip fell {} mm", rec.tip_fall * 1e3);
    }
}

#[test]
fn the_reflex_backs_off_a_wall_and_cuts_the_peak_contact_force_more_than_3_times() {
    let mut free = Scenario::paper(15.3);
    free.faults.wall = Some(Wall::paper(13.0));
    let without = run(&free);
    let mut s = with_reactions(Scenario::paper(15.3));
    s.faults.wall = Some(Wall::paper(13.0));
    let with = run(&s);
    show("wall → reflex", &with);
    println!(
        "peak contact force over 1 s after contact: {:.1} N without a reaction, {:.1} N with the reflex",
        without.peak_contact_force, with.peak_contact_force
    );
    assert_eq!(
        with.events.first().map(|e| e.event.kind),
        Some(EventKind::Collision)
    );
    assert!(with.peak_contact_force * 3.0 < without.peak_contact_force);
    let rec = &with.reaction;
    let names: Vec<&str> = rec.phases.iter().map(|(_, n)| n.as_str()).collect();
    assert_eq!(
        names,
        ["none", "reflex Retracting", "reflex Compliant", "reflex Holding"]
    );
    assert!(rec.peak_torque.iter().all(|t| *t <= 100.0));
    assert!(rec.rest_at.is_some(), "the reflex ends at rest");
}
