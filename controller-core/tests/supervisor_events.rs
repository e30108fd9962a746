//! The supervisor's mechanics on a held arm, tick by tick: debounce, arming, limits, the
//! frozen-reading check, validation, state size. (The closed loop with real faults is
//! `supervisor_closed_loop.rs`.)

mod common;

use common::*;
use controller_core::model::dynamics::gravity;
use controller_core::model::trig::JointTrig;
use controller_core::supervision::{
    Event, EventKind, SensorFault, Supervisor, SupervisorConfig, TickInput, TickOutput,
};
use controller_core::*;
use nalgebra::Vector3;

const DT: f64 = 1e-4;

/// The arm held at rest at `theta` with gravity compensated, plus `extra` torque that does
/// not move it (a push the observer sees as τ_ext = −extra), and a live velocity reading
/// (an aperiodic dither of a few 10⁻⁹ rad/s, so that it never repeats).
struct Held {
    supervisor: Supervisor<f64>,
    theta: Vector3<f64>,
    k: u64,
}

impl Held {
    fn new(config: SupervisorConfig<f64>) -> Self {
        Self {
            supervisor: Supervisor::new(&config).expect("valid"),
            theta: Vector3::new(0.1, 0.5, 1.5),
            k: 0,
        }
    }

    fn tick_with(
        &mut self,
        theta: Vector3<f64>,
        velocity: Vector3<f64>,
        extra: Vector3<f64>,
    ) -> TickOutput<f64> {
        let trig = JointTrig::new(&theta);
        let tau = gravity(&geometry(), &params(), &trig) + extra;
        self.k += 1;
        self.supervisor.tick(&TickInput {
            trig: &trig,
            position: &theta,
            velocity: &velocity,
            applied_torque: &tau,
            parameters: &params().to_vector(),
        })
    }

    fn tick(&mut self, extra: Vector3<f64>) -> TickOutput<f64> {
        self.tick_with(self.theta, dither(self.k), extra)
    }

    /// Ticks until `until` (s since the start) and returns the events with their ticks.
    fn run(&mut self, until: f64, extra: impl Fn(f64) -> Vector3<f64>) -> Vec<Event> {
        let mut events = Vec::new();
        while (self.k as f64) * DT < until {
            let t = self.k as f64 * DT;
            if let Some(e) = self.tick(extra(t)).event {
                events.push(e);
            }
        }
        events
    }
}

/// A live reading's noise at tick k: a few 10⁻⁹ rad/s, never the same twice in 1000 ticks.
fn dither(k: u64) -> Vector3<f64> {
    Vector3::repeat(1e-9 * ((k * 7919) % 1000) as f64 + 1e-12)
}

fn config() -> SupervisorConfig<f64> {
    SupervisorConfig::paper(DT)
}

/// A push on joint 3 alone of `size` N·m during [from, to).
fn pulse(size: f64, from: f64, to: f64) -> impl Fn(f64) -> Vector3<f64> {
    move |t| {
        if (from..to).contains(&t) {
            Vector3::new(0.0, 0.0, size)
        } else {
            Vector3::zeros()
        }
    }
}

/// Ticks on which |change₃| exceeded its threshold, for a pulse (with arming at 0).
fn ticks_over(size: f64, from: f64, to: f64) -> u32 {
    let mut c = config();
    c.residual.arming_time = 0.0;
    let thr = c.residual.threshold[2];
    let mut held = Held::new(c);
    let p = pulse(size, from, to);
    let mut over = 0;
    for k in 0..20_000 {
        if held.tick(p(k as f64 * DT)).change[2].abs() > thr {
            over += 1;
        }
    }
    over
}

#[test]
fn an_event_fires_on_the_debounce_th_tick_over_the_threshold() {
    let mut c = config();
    c.residual.arming_time = 0.0;
    let thr = c.residual.threshold[2];
    let n = u32::from(c.residual.debounce_ticks);
    let mut held = Held::new(c);
    let mut first_over = None;
    let mut event = None;
    for k in 0..20_000u32 {
        let out = held.tick(pulse(1.0, 0.5, 10.0)(f64::from(k) * DT));
        if first_over.is_none() && out.change[2].abs() > thr {
            first_over = Some(k);
        }
        if event.is_none() {
            event = out.event;
        }
    }
    let (first, e) = (first_over.expect("over the threshold"), event.expect("an event"));
    println!("debounce: first tick over the threshold {first}, event {e}");
    assert_eq!(e.tick, first + n - 1);
    assert_eq!(e.joint, Joint::Third);
}

#[test]
fn a_detection_shorter_than_the_debounce_is_ignored() {
    // A 1 ms push of 8 N·m keeps |change₃| over 0.2 N·m for some ticks m; a debounce of m + 1
    // ignores it and one of m reports it (the counter is leaky: under the threshold it counts
    // down, so a run of m ticks reaches m and no more).
    let m = ticks_over(8.0, 0.5, 0.501);
    assert!((3..=200).contains(&m), "{m} ticks over");
    for (debounce, fires) in [(m + 1, false), (m, true)] {
        let mut c = config();
        c.residual.arming_time = 0.0;
        c.residual.debounce_ticks = debounce as u8;
        let events = Held::new(c).run(2.0, pulse(8.0, 0.5, 0.501));
        println!("{m} ticks over the threshold, debounce {debounce}: {events:?}");
        assert_eq!(!events.is_empty(), fires);
    }
}

#[test]
fn no_residual_event_before_the_arming_time_and_one_after() {
    let mut c = config();
    c.residual.arming_time = 3.0;
    // A push that starts and ends while disarmed is never reported (by 3 s the baseline has
    // taken in what was left of it) ...
    let mut held = Held::new(c);
    let before = held.run(6.0, pulse(1.0, 0.5, 0.8));
    assert!(before.is_empty(), "{before:?}");
    // ... the same push after arming is, once (its release is not a second incident).
    let mut held = Held::new(c);
    let armed_flag_before = held.tick(Vector3::zeros()).armed;
    let after = held.run(6.0, pulse(1.0, 3.5, 3.8));
    assert!(!armed_flag_before);
    assert_eq!(after.len(), 1, "{after:?}");
    assert!(after[0].tick >= 35_000 && after[0].tick < 35_100, "{}", after[0]);
}

#[test]
fn a_push_on_joint_3_against_its_torque_is_a_drive_fault_and_with_it_a_collision() {
    // The arm stays put although joint 3 is commanded G₃ + extra: to the observer τ_ext =
    // −extra. A drive delivering 30 % needs G₃/0.3 to hold: extra = G₃(1/0.3 − 1), and the
    // residual opposes the command. A push along the command is something else on the link.
    let theta = Vector3::new(0.1, 0.5, 1.5);
    let g3 = gravity(&geometry(), &params(), &JointTrig::new(&theta)).z;
    let mut c = config();
    c.residual.arming_time = 0.0;
    for (extra, kind) in [
        (
            g3 * (1.0 / 0.3 - 1.0),
            EventKind::SensorInconsistent(SensorFault::TorqueMismatch),
        ),
        (-0.5 * g3, EventKind::Collision),
    ] {
        let events = Held::new(c).run(1.0, pulse(extra, 0.5, 1.0));
        println!("G₃ = {g3:.3} N·m, extra {extra:.3} N·m on joint 3: {events:?}");
        assert_eq!(events.len(), 1);
        assert_eq!((events[0].kind, events[0].joint), (kind, Joint::Third));
    }
}

/// The first tick at or after `k` on which the supervisor visits `joint` (one joint per tick
/// in four slots: tick k visits joint k mod 4, none when k mod 4 = 3).
fn first_visit(k: u64, joint: Joint) -> u64 {
    (k..)
        .find(|t| (t % 4) as usize == joint.index())
        .expect("within four ticks")
}

#[test]
fn joint_limit_and_over_speed_name_the_joint_after_the_debounce() {
    // The limits are checked on one joint per tick in turn, so the debounce counts visits:
    // the event comes on the n-th visit after the violation starts.
    let c = config();
    let n = u64::from(c.limits.debounce_visits);
    for joint in Joint::ALL {
        let i = joint.index();
        // Angle: θᵢ steps past its upper limit at tick 100.
        let mut held = Held::new(c);
        let mut events = Vec::new();
        for k in 0..300u64 {
            let mut theta = held.theta;
            if k >= 100 {
                theta[i] = c.limits.upper[i] + 0.01;
            }
            if let Some(e) = held.tick_with(theta, dither(k), Vector3::zeros()).event {
                events.push(e);
            }
        }
        let want = first_visit(100, joint) + 4 * (n - 1);
        assert_eq!(
            events.first().map(|e| (e.kind, e.joint, u64::from(e.tick))),
            Some((EventKind::JointLimit, joint, want)),
            "{events:?}"
        );
        // Speed: |θ̇ᵢ| over its limit from tick 100.
        let mut held = Held::new(c);
        let mut events = Vec::new();
        for k in 0..300u64 {
            let mut v = dither(k);
            if k >= 100 {
                v[i] = -(c.limits.max_speed[i] + 0.1);
            }
            if let Some(e) = held.tick_with(held.theta, v, Vector3::zeros()).event {
                events.push(e);
            }
        }
        let first = events.iter().find(|e| e.kind == EventKind::OverSpeed).copied();
        let want = first_visit(100, joint) + 4 * (n - 1);
        assert_eq!(
            first.map(|e| (e.joint, u64::from(e.tick))),
            Some((joint, want)),
            "{events:?}"
        );
    }
}

#[test]
fn one_corrupt_sample_past_a_limit_is_not_an_event_and_nan_is_one() {
    let c = config();
    let mut held = Held::new(c);
    let mut events = Vec::new();
    for k in 0..200u64 {
        let mut theta = held.theta;
        if k == 100 {
            theta.y += 0.5 + c.limits.upper[1]; // one tick far outside
        }
        events.extend(held.tick_with(theta, dither(k), Vector3::zeros()).event);
    }
    assert!(events.is_empty(), "{events:?}");
    let mut held = Held::new(c);
    let mut events = Vec::new();
    for k in 0..20u64 {
        let mut theta = held.theta;
        if k >= 2 {
            theta.x = f64::NAN;
        }
        events.extend(held.tick_with(theta, Vector3::zeros(), Vector3::zeros()).event);
    }
    assert_eq!(
        events.first().map(|e| (e.kind, e.joint)),
        Some((EventKind::JointLimit, Joint::First))
    );
}

#[test]
fn a_frozen_reading_is_reported_after_the_frozen_time_and_a_perfect_sensor_at_rest_looks_frozen() {
    // θ₂'s reading stops changing at tick 400; joint 2 is visited on ticks 4m + 1, first at
    // 401 (the reading differs from the one of 397, so the count starts there), and the event
    // comes ⌈100 ticks / 4⌉ = 25 visits later (frozen_time 10 ms).
    let c = config();
    let visits = 25;
    let mut held = Held::new(c);
    let mut events = Vec::new();
    for k in 0..1000u64 {
        let mut v = dither(k);
        if k >= 400 {
            v.y = 0.0; // θ₂'s reading stops changing at tick 400
        }
        events.extend(held.tick_with(held.theta, v, Vector3::zeros()).event);
    }
    assert_eq!(
        events.first().map(|e| (e.kind, e.joint, e.tick)),
        Some((
            EventKind::SensorInconsistent(SensorFault::FrozenReading),
            Joint::Second,
            first_visit(400, Joint::Second) as u32 + 4 * visits
        )),
        "{events:?}"
    );
    // The check's precondition, shown: a noise-free reading of a joint at rest repeats itself
    // and is reported; for such sensors `frozen_time` must be None.
    let mut held = Held::new(c);
    let events: Vec<_> = (0..200)
        .filter_map(|_| {
            held.tick_with(held.theta, Vector3::zeros(), Vector3::zeros())
                .event
        })
        .collect();
    assert_eq!(events.len(), 3, "{events:?}");
    let mut off = c;
    off.frozen_time = None;
    let mut held = Held::new(off);
    assert!((0..2000).all(|_| held
        .tick_with(held.theta, Vector3::zeros(), Vector3::zeros())
        .event
        .is_none()));
}

#[test]
fn each_event_is_reported_once_until_restart() {
    let mut c = config();
    c.residual.arming_time = 0.0;
    let mut held = Held::new(c);
    let first = held.run(2.0, pulse(1.0, 0.5, 2.0));
    assert_eq!(first.len(), 1);
    held.supervisor.restart();
    held.k = 0;
    let again = held.run(2.0, pulse(1.0, 0.5, 2.0));
    assert_eq!(again.len(), 1, "reported again after restart: {again:?}");
}

#[test]
fn invalid_configurations_are_rejected_by_name() {
    type Breaks = fn(&mut SupervisorConfig<f64>);
    let cases: [(Breaks, &str); 8] = [
        (|c| c.residual.threshold[1] = 0.0, "residual.threshold"),
        (
            |c| c.residual.filter_bandwidth = f64::NAN,
            "residual.filter_bandwidth",
        ),
        (
            |c| c.residual.baseline_bandwidth = 500.0,
            "residual.baseline_bandwidth",
        ),
        (|c| c.residual.debounce_ticks = 0, "residual.debounce_ticks"),
        (|c| c.residual.load_cone = 2.0, "residual.load_cone"),
        (|c| c.limits.lower[2] = c.limits.upper[2], "limits.lower"),
        (|c| c.limits.max_speed[0] = -1.0, "limits.max_speed"),
        (|c| c.frozen_time = Some(0.0), "frozen_time"),
    ];
    for (breaks, field) in cases {
        let mut c = config();
        breaks(&mut c);
        let e = Supervisor::new(&c).expect_err("invalid");
        assert_eq!(e.field(), field, "{e}");
    }
}

#[test]
fn the_state_fits_in_64_bytes_in_f32_and_the_f32_supervisor_runs() {
    println!(
        "supervisor state: {} B in f32, {} B in f64",
        Supervisor::<f32>::STATE_BYTES,
        Supervisor::<f64>::STATE_BYTES
    );
    const { assert!(Supervisor::<f32>::STATE_BYTES <= 64) };
    let mut s = Supervisor::new(&SupervisorConfig::<f32>::paper(1e-4)).expect("valid");
    let theta = Vector3::new(0.1f32, 0.5, 1.5);
    let trig = JointTrig::new(&theta);
    let phi = DynamicParameters::<f32>::paper().to_vector();
    let tau = gravity(&ArmGeometry::paper(), &DynamicParameters::paper(), &trig);
    for k in 0..1000 {
        let v = dither(k).map(|x| x as f32);
        let out = s.tick(&TickInput {
            trig: &trig,
            position: &theta,
            velocity: &v,
            applied_torque: &tau,
            parameters: &phi,
        });
        assert!(out.event.is_none());
        assert!(s.residual().iter().all(|r| r.abs() < 1e-3), "{:?}", s.residual());
    }
}
