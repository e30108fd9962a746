//! Fault injection in the host hardware-in-the-loop rig: the real
//! servo loop — with its supervisor and reactions — against the simulated arm, encoders,
//! drives and a holding brake, tracking the paper's circle with the sub-task θ₂ → 1 rad on.
//! Each test injects one fault, states what must happen — back within X mm within Y s, or
//! detected within Z ms and stopped — and checks it. The errors are the true arm's (forward
//! kinematics of the plant), not what the encoders say.
//!
//! The supervisor's frozen-reading check needs sensor noise (a noise-free encoder of a still
//! joint repeats itself): the runs with noise have it on, the noise-free runs (which compare
//! with a noise-free reference at the µm level) turn it off.

use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::plant::{ForcePulse, TorqueLoss, Wall};
use controller_core::stability::ActuationDelay;
use controller_core::supervision::{Event, EventKind, SensorFault};
use controller_core::{ArmGeometry, Circle, Joint, Trajectory};
use firmware_example::board;
use firmware_example::sim::{
    bridge_voltage, joint_torque, sim_encoders, sim_motors, Rig, SimEncoder, SimEncoders, SimMotor,
    SimMotors, SimPin,
};
use firmware_example::{Fault, SampleError, ServoConfig, ServoLoop, State, WithBrake};
use nalgebra::Vector3;

/// The drives and the arm's holding brake (pin high releases it).
type Drives = WithBrake<SimMotors, SimPin>;
type Servo = board::Servo<SimEncoders, Drives, Circle<f32>>;

const RATE_HZ: f32 = 10_000.0;
const DT: f64 = 1e-4;
/// The simulated brake grips 30 ms after it is commanded (the reactions hold the arm with
/// the drives for 50 ms after commanding it).
const BRAKE_PERIODS: u32 = 300;

/// One tick as the test sees it.
#[derive(Clone, Copy, Debug)]
struct Sample {
    /// Time at the end of the tick, s.
    t: f64,
    /// True |x_d − x|, m.
    error: f64,
    /// True x, m.
    x: [f64; 2],
    /// Some drive hit its current or duty limit.
    limited: bool,
    /// |current| commanded to joint 1's drive, A.
    current: f32,
    /// The loop is armed after the tick.
    armed: bool,
    /// Every drive is in the safe state (duty 0, enable low) after the tick.
    safe: bool,
    /// The joint torques the drives gave the arm over the period, N·m.
    torque: [f64; 3],
    /// The wall's push on the tip, N, and how deep the tip is in it, m.
    contact: (f64, f64),
    /// The supervisor's events so far.
    events: u32,
    /// The brake holds the arm.
    braked: bool,
    /// The supervisor's residual change after the tick, N·m.
    change: [f32; 3],
    /// max |θ̇ᵢ| of the true arm, rad/s.
    speed: f64,
}

struct Hil {
    servo: Servo,
    rig: Rig<f64>,
    samples: Vec<Sample>,
    /// Every supervisor event: the time at the end of its tick, the event, the fault then.
    events: Vec<(f64, Event, Option<Fault>)>,
}

/// The board's loop at 10 kHz; `noise` counts of encoder noise (±, uniform) on every joint
/// (without noise the frozen-reading check is turned off).
fn hil(mut config: ServoConfig, noise: u16) -> Hil {
    if noise == 0 {
        config = config.for_noise_free_encoders();
    }
    let rig = Rig::paper_at(board::HOME).with_brake(BRAKE_PERIODS);
    let mut encoders = sim_encoders(board::encoder());
    *encoders.0.spi_mut() = SimEncoder::new().with_noise(noise, 1);
    *encoders.1.spi_mut() = SimEncoder::new().with_noise(noise, 2);
    *encoders.2.spi_mut() = SimEncoder::new().with_noise(noise, 3);
    let drives = WithBrake {
        motors: sim_motors(board::motor(), board::PWM_MAX),
        brake: SimPin::default(),
    };
    let mut servo = ServoLoop::new(
        config,
        board::adaptation(),
        board::null_space(),
        Circle::paper(),
        encoders,
        drives,
    )
    .expect("valid configuration");
    rig.sense(servo.encoders_mut());
    servo.arm(Some(board::HOME)).expect("arms");
    Hil {
        servo,
        rig,
        samples: Vec::new(),
        events: Vec::new(),
    }
}

fn config() -> ServoConfig {
    board::servo_config(RATE_HZ, u32::MAX, ActuationDelay::None)
}

/// Duty 0 and enable low on every drive, and the brake engaged (its pin low).
fn outputs_safe(servo: &mut Servo) -> bool {
    let d = servo.motors_mut();
    let braked = !d.brake.high;
    let m = &mut d.motors;
    braked
        && [&mut m.0, &mut m.1, &mut m.2].into_iter().all(|d| {
            let duty = d.pwm_mut().duty;
            let (_, en) = d.pins_mut();
            duty == 0 && !en.high
        })
}

/// The torque a simulated drive gives the arm now at joint speed `speed`, N·m.
fn drive_torque(m: &mut SimMotor, speed: f64) -> f64 {
    let cfg = *m.config();
    joint_torque(&cfg, f64::from(bridge_voltage(m)), speed)
}

/// True x and |x_d − x| at time `t`.
fn true_error(rig: &Rig<f64>, t: f64) -> ([f64; 2], f64) {
    let trig = JointTrig::new(&rig.theta());
    let x = Kinematics::new(&ArmGeometry::<f64>::paper(), &trig, &Vector3::zeros()).position;
    ([x.x, x.y], (Circle::<f64>::paper().sample(t).position - x).norm())
}

impl Hil {
    /// Runs until `seconds` of rig time; `each(k, hil)` runs before tick k (inject there).
    /// After a fault the rig keeps running (drives safe) so that the test sees the arm.
    fn run(&mut self, seconds: f64, mut each: impl FnMut(u32, &mut Hil)) {
        let n = (seconds / DT).round() as u32;
        let start = self.samples.len() as u32;
        for k in start..n {
            each(k, self);
            let report = self.servo.tick().copied();
            let w = self.rig.theta_dot();
            let d = self.servo.motors_mut();
            let torque = [
                drive_torque(&mut d.motors.0, w.x),
                drive_torque(&mut d.motors.1, w.y),
                drive_torque(&mut d.motors.2, w.z),
            ];
            let engaged = !d.brake.high;
            let t0 = f64::from(k) * DT;
            let plant = self.rig.plant;
            let contact = plant
                .report(t0, &self.rig.theta(), &w, &Vector3::from(torque))
                .contact;
            assert!(
                self.rig.actuate_braked(&mut d.motors, engaged, DT),
                "plant failed at tick {k}"
            );
            self.rig.sense(self.servo.encoders_mut());
            let t = f64::from(k + 1) * DT;
            let (limited, current) = match &report {
                Ok(r) => (r.commands.iter().any(|c| c.limited), r.commands[0].current.abs()),
                Err(_) => (false, 0.0),
            };
            let armed = self.servo.state() == State::Armed;
            let safe = outputs_safe(&mut self.servo);
            let (x, error) = true_error(&self.rig, t);
            let events = self.servo.counters().events;
            if self.samples.last().map_or(0, |s| s.events) != events {
                if let Some(e) = self.servo.last_event() {
                    self.events.push((t, e, self.servo.fault()));
                }
            }
            self.samples.push(Sample {
                t,
                error,
                x,
                limited,
                current,
                armed,
                safe,
                torque,
                contact: (contact.force.norm(), contact.penetration),
                events,
                braked: self.rig.braked(),
                change: self.servo.residual_change().unwrap_or([0.0; 3]),
                speed: self.rig.theta_dot().amax(),
            });
        }
    }

    /// max true |e| over `from..to` s.
    fn max_error(&self, from: f64, to: f64) -> f64 {
        self.between(from, to).map(|s| s.error).fold(0.0, f64::max)
    }

    fn between(&self, from: f64, to: f64) -> impl Iterator<Item = &Sample> {
        self.samples.iter().filter(move |s| s.t > from && s.t <= to)
    }

    /// The last time (s) in `from..to` at which true |e| was above `bound`, or `from` if never.
    fn last_above(&self, bound: f64, from: f64, to: f64) -> f64 {
        self.between(from, to)
            .filter(|s| s.error > bound)
            .map(|s| s.t)
            .fold(from, f64::max)
    }

    /// max over `from..to` of |x − x_ref|, the distance from a fault-free run's arm, m.
    fn max_deviation(&self, reference: &Hil, from: f64, to: f64) -> f64 {
        self.samples
            .iter()
            .zip(&reference.samples)
            .filter(|(s, _)| s.t > from && s.t <= to)
            .map(|(s, r)| (s.x[0] - r.x[0]).hypot(s.x[1] - r.x[1]))
            .fold(0.0, f64::max)
    }

    /// The first time (s) at or after `from` with the outputs safe and the loop faulted.
    fn safe_at(&self, from: f64) -> Option<f64> {
        self.samples
            .iter()
            .find(|s| s.t > from && s.safe && !s.armed)
            .map(|s| s.t)
    }
}

/// Lowers joint 1's drive current limit to `amps` (a drive's thermal foldback): the drive
/// clips the current, the controller does not know.
fn set_current_limit(servo: &mut Servo, amps: f32) {
    let m = &mut servo.motors_mut().motors.0;
    let mut cfg = *m.config();
    cfg.current_limit = amps;
    let pwm = *m.pwm_mut();
    let (dir, en) = m.pins_mut();
    let (dir, en) = (*dir, *en);
    *m = firmware_example::Motor::new(pwm, dir, en, cfg);
}

/// A fault-free run of `seconds` to compare against.
fn reference(seconds: f64) -> Hil {
    let mut r = hil(config(), 0);
    r.run(seconds, |_, _| {});
    assert_eq!(r.servo.counters().faults, 0);
    r
}

/// Writes what a test measured to `<target>/tmp/hil_faults/<test>.json` (SI units), from
/// which `cargo xtask readme` fills the README's HIL fault table and `cargo xtask test`
/// checks it is current.
fn record(test: &str, values: &[(&str, f64)]) {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("hil_faults");
    let fields: Vec<String> = values.iter().map(|(k, v)| format!("\"{k}\": {v:e}")).collect();
    let written = std::fs::create_dir_all(&dir).and_then(|()| {
        std::fs::write(
            dir.join(format!("{test}.json")),
            format!("{{{}}}\n", fields.join(", ")),
        )
    });
    if let Err(e) = written {
        eprintln!("cannot record {test} in {}: {e}", dir.display());
    }
}

const T_FAULT: f64 = 10.0;
const K_FAULT: u32 = 100_000;

#[test]
fn encoder_noise_of_five_counts_keeps_the_arm_within_0_7_mm() {
    // ±5 counts uniform on top of the 14-bit quantisation (a count is 13 µrad at the joint
    // behind 30:1), every joint, every frame. Measured: 0.44 mm (0.20 without noise, 0.82
    // with ±10 counts, which this bound rejects).
    let mut h = hil(config(), 5);
    h.run(20.0, |_, _| {});
    let e = h.max_error(10.0, 20.0);
    eprintln!("HIL noise ±5 counts: max|e| 10-20 s = {:.3} mm", e * 1e3);
    record("encoder_noise", &[("max_error_m", e)]);
    assert_eq!(h.servo.state(), State::Armed);
    // The noise never looks like a corrupt frame to the plausibility check.
    assert_eq!(h.servo.counters().dropped_frames, 0);
    assert!(e < 0.7e-3, "max|e| = {e} m");
}

#[test]
fn a_burst_of_dropped_frames_moves_the_arm_less_than_10_um() {
    // max_consecutive_bad_frames − 1 = 4 frames in a row lost on joint 1 (0.4 ms blind).
    // Measured: 0.43 µm from the fault-free arm within 0.1 s, 8.1 µm later (the adaptive
    // estimate took a slightly different path); the tracking error itself is 0.2 mm.
    // The 2 s figure is at the scale of one encoder count at the tip (6–13 µm) and so
    // sensitive to rounding: a cos polynomial rearranged at the 1e-8 level once moved it to
    // 14.9 µm (0.75 µm within 0.1 s) — see firmware-example/cortex-m-bench/LEVERS.md, row 8.
    let r = reference(12.0);
    let mut h = hil(config(), 0);
    let n = u32::from(h.servo.config().max_consecutive_bad_frames) - 1;
    h.run(12.0, |k, h| {
        if k == K_FAULT {
            h.servo.encoders_mut().0.spi_mut().inject.spi_errors = n;
        }
    });
    let during = h.max_deviation(&r, T_FAULT, T_FAULT + 0.1);
    let after = h.max_deviation(&r, T_FAULT, 12.0);
    eprintln!(
        "HIL {n} dropped frames: deviation from the fault-free arm {:.2} µm in 0.1 s, {:.2} µm in 2 s",
        during * 1e6,
        after * 1e6
    );
    record(
        "dropped_frames",
        &[("deviation_0_1_s_m", during), ("deviation_2_s_m", after)],
    );
    assert_eq!(
        (h.servo.state(), h.servo.counters().dropped_frames),
        (State::Armed, n)
    );
    assert!(after < 10e-6, "{after} m");
    assert!(h.max_error(T_FAULT, 12.0) < 0.3e-3);
}

#[test]
fn a_corrupt_frame_is_dropped_by_the_plausibility_check() {
    // A valid frame (good parity, no error flag) whose angle is 8000 counts off (0.1 rad at
    // the joint), once, on joint 1. Measured: 9.2 µm from the fault-free arm when dropped.
    // Without the check the supervisor reads the jump as a collision (joint 3, 1 ms later)
    // and the reflex stops the arm: 161 mm from the fault-free arm, which goes on.
    let corrupt = |k: u32, h: &mut Hil| {
        if k == K_FAULT {
            let inject = &mut h.servo.encoders_mut().0.spi_mut().inject;
            inject.corrupt = 1;
            inject.corrupt_offset = 8000;
        }
    };
    let r = reference(12.0);
    let mut h = hil(config(), 0);
    h.run(12.0, corrupt);
    let checked = h.max_deviation(&r, T_FAULT, 12.0);
    assert_eq!(
        (h.servo.state(), h.servo.counters().dropped_frames),
        (State::Armed, 1)
    );
    // Without the check the same frame reaches the observer (a 0.1 rad step in θ).
    let mut c = config();
    c.max_joint_speed = f32::INFINITY;
    let mut u = hil(c, 0);
    u.run(12.0, corrupt);
    let unchecked = u.max_deviation(&r, T_FAULT, 12.0);
    eprintln!(
        "HIL corrupt frame: deviation {:.2} µm dropped, {:.1} mm without the check (events {:?}, state {:?})",
        checked * 1e6,
        unchecked * 1e3,
        u.events,
        u.servo.state()
    );
    record(
        "corrupt_frame",
        &[("deviation_m", checked), ("deviation_unchecked_m", unchecked)],
    );
    assert_eq!(u.servo.counters().dropped_frames, 0);
    // The supervisor is the second line: it reads the jump as a sudden torque and stops.
    assert!(
        matches!(u.servo.fault(), Some(Fault::Collision { .. })),
        "{:?}",
        u.servo.fault()
    );
    assert!(checked < 30e-6, "{checked} m");
    assert!(unchecked > 10e-3, "{unchecked} m");
}

#[test]
fn an_encoder_that_jumps_for_good_is_lost_within_five_ticks() {
    // Every frame from t = 10 s is 8000 counts off (a turn miscount, a slipped magnet).
    let mut h = hil(config(), 0);
    h.run(11.0, |k, h| {
        if k == K_FAULT {
            let inject = &mut h.servo.encoders_mut().0.spi_mut().inject;
            inject.corrupt = u32::MAX;
            inject.corrupt_offset = 8000;
        }
    });
    let safe = h.safe_at(T_FAULT).expect("faulted");
    assert!(matches!(
        h.servo.fault(),
        Some(Fault::EncoderLost {
            joint: Joint::First,
            last: firmware_example::SampleError::Implausible
        })
    ));
    let ticks = ((safe - T_FAULT) / DT).round() as u32;
    record(
        "encoder_jumps",
        &[("ticks", f64::from(ticks)), ("seconds", safe - T_FAULT)],
    );
    assert_eq!(ticks, u32::from(h.servo.config().max_consecutive_bad_frames));
}

/// When a supervised fault starts.
const T_SUPERVISED: f64 = 12.0;
const K_SUPERVISED: u32 = 120_000;
/// Encoder noise of the supervised runs, counts (±, uniform): what the frozen-reading check
/// needs, and what the noise test above tracks through.
const NOISE: u16 = 5;

fn joint(i: usize) -> Joint {
    Joint::from_index(i).expect("a joint")
}

impl Hil {
    /// The first supervisor event at or after `from` (end of its tick, s).
    fn first_event(&self, from: f64) -> Option<(f64, Event, Option<Fault>)> {
        self.events.iter().copied().find(|(t, _, _)| *t >= from)
    }

    /// The sample at time `t`.
    fn at(&self, t: f64) -> &Sample {
        let i = ((t / DT).round() as usize).saturating_sub(1);
        &self.samples[i.min(self.samples.len() - 1)]
    }

    /// What a stop did from `start` on (see [`Stop`]).
    fn stop_from(&self, start: f64) -> Stop {
        let z0 = self.at(start).x[1];
        let after: Vec<&Sample> = self.between(start, f64::INFINITY).collect();
        let mut peak = [0.0f64; 3];
        for s in &after {
            for (p, t) in peak.iter_mut().zip(s.torque) {
                *p = p.max(t.abs());
            }
        }
        Stop {
            rest: after
                .iter()
                .find(|s| s.speed < 1e-3 || s.braked)
                .map(|s| s.t - start),
            off: after.iter().find(|s| s.safe).map(|s| s.t - start),
            braked: after.iter().find(|s| s.braked).map(|s| s.t - start),
            peak_torque: peak,
            tip_fall: after.iter().map(|s| z0 - s.x[1]).fold(0.0, f64::max),
        }
    }
}

/// A stop, timed from the event that started it.
#[derive(Debug)]
struct Stop {
    /// Every true |θ̇ᵢ| below 10⁻³ rad/s (or the brake holding), s after the start.
    rest: Option<f64>,
    /// Drives off and brake commanded, s after the start.
    off: Option<f64>,
    /// The brake holds, s after the start.
    braked: Option<f64>,
    /// max |τᵢ| the drives gave the arm from the start, N·m.
    peak_torque: [f64; 3],
    /// How far the true tip fell below its height at the start, m.
    tip_fall: f64,
}

/// Stop1's target: at rest within 1 s, |τᵢ| within the drive's limit, the tip
/// not fallen 10 mm, then drives off and braked.
fn assert_stop1(stop: &Stop) {
    let limit = f64::from(board::motor().max_joint_torque()) * (1.0 + 1e-6);
    assert!(stop.peak_torque.iter().all(|t| *t <= limit), "{stop:?}");
    assert!(stop.rest.is_some_and(|t| t < 1.0), "{stop:?}");
    assert!(stop.tip_fall < 0.010, "{stop:?}");
    assert!(stop.braked.is_some() && stop.off.is_some(), "{stop:?}");
}

#[test]
fn no_supervisor_event_and_a_margin_of_at_least_2_on_every_threshold_with_noise() {
    // The paper's start from φ̂(0) = 0 (e(0) = 4.4 cm), 40 s with ±5 counts of encoder noise
    // on every joint: no event, and the residual change the thresholds judge stays below
    // half of them once armed. Measured: max |change| 0.505, 0.254, 0.050 N·m against the
    // board's 1.5, 0.6, 0.3 with the supervisor's own 1000 rad/s velocity estimate (the
    // controller's 2500 rad/s one gives 0.91 N·m on joint 1, see `board::supervision_for`).
    let mut h = hil(config(), NOISE);
    h.run(40.0, |_, _| {});
    let armed_after = f64::from(
        board::supervision_for(&board::ARM, RATE_HZ)
            .supervisor
            .residual
            .arming_time,
    );
    let mut quiet = [0.0f32; 3];
    for s in h.between(armed_after, 40.0) {
        for (q, c) in quiet.iter_mut().zip(s.change) {
            *q = q.max(c.abs());
        }
    }
    let thresholds = board::supervision_for(&board::ARM, RATE_HZ)
        .supervisor
        .residual
        .threshold;
    eprintln!(
        "HIL supervised, noise ±{NOISE}: {} events in 40 s; max |change| after arming {quiet:.3?} N·m against {thresholds:?}",
        h.events.len()
    );
    record(
        "supervisor_quiet",
        &[
            ("events", h.events.len() as f64),
            ("seconds", 40.0),
            ("change_1", f64::from(quiet[0])),
            ("change_2", f64::from(quiet[1])),
            ("change_3", f64::from(quiet[2])),
            ("threshold_1", f64::from(thresholds[0])),
            ("threshold_2", f64::from(thresholds[1])),
            ("threshold_3", f64::from(thresholds[2])),
        ],
    );
    assert!(h.events.is_empty(), "{:?}", h.events);
    assert_eq!(h.servo.state(), State::Armed);
    for (q, t) in quiet.iter().zip(thresholds) {
        assert!(*q < 0.5 * t, "{quiet:?} against {thresholds:?}");
    }
}

#[test]
fn a_frozen_encoder_on_each_joint_is_found_with_the_tip_within_20_mm_and_stopped_without_it() {
    // From 12 s the joint's encoder answers its last frame again and again (valid frames,
    // noise frozen too: a stuck sensor). The supervisor's frozen-reading check names the joint
    // once its reading (angle and velocity estimate) has repeated for 10 ms; on joints 1 and 3
    // the residual sees the velocity estimate collapse first and reports a load change /
    // collision within ~4 ms, which the sensor event then escalates. Stop1 without that sensor,
    // then drives off and braked. Bound: the true tip within 20 mm of the path at the sensor
    // event. Measured: 26.9 / 25.0 / 29.1 ms on joints 1 / 2 / 3, the tip 0.35 / 0.11 /
    // 1.96 mm off then (the first event, on joints 1 and 3, after 2.9 / 3.7 ms).
    for i in 0..3 {
        let mut h = hil(config(), NOISE);
        h.run(T_SUPERVISED + 1.5, |k, h| {
            if k == K_SUPERVISED {
                let e = h.servo.encoders_mut();
                match i {
                    0 => e.0.spi_mut().inject.frozen = true,
                    1 => e.1.spi_mut().inject.frozen = true,
                    _ => e.2.spi_mut().inject.frozen = true,
                }
            }
        });
        let j = joint(i);
        let first = h.first_event(T_SUPERVISED).expect("an event");
        let frozen = h
            .events
            .iter()
            .copied()
            .find(|(_, e, _)| e.kind == EventKind::SensorInconsistent(SensorFault::FrozenReading))
            .expect("the frozen reading found");
        let (t, event, fault) = frozen;
        let deviation = h.at(t).error;
        let stop = h.stop_from(t);
        eprintln!(
            "HIL frozen encoder {j}: first event {} after {:.1} ms; frozen reading after {:.1} ms, tip {:.2} mm off; fault {:?}; stop {stop:?}",
            first.1,
            (first.0 - T_SUPERVISED) * 1e3,
            (t - T_SUPERVISED) * 1e3,
            deviation * 1e3,
            fault
        );
        record(
            &format!("frozen_joint{}", i + 1),
            &[
                ("first_event_s", first.0 - T_SUPERVISED),
                ("detected_s", t - T_SUPERVISED),
                ("tip_deviation_m", deviation),
                ("rest_s", stop.rest.unwrap_or(f64::NAN)),
                ("tip_fall_m", stop.tip_fall),
            ],
        );
        assert!(
            h.events.iter().all(|(t, _, _)| *t >= T_SUPERVISED),
            "{:?}",
            h.events
        );
        assert_eq!(event.joint, j);
        let expected = Fault::EncoderLost {
            joint: j,
            last: SampleError::Frozen,
        };
        assert_eq!(h.servo.fault(), Some(expected));
        assert_eq!(expected.code(), 0x0100 | i as u16);
        assert!(deviation < 0.020, "{deviation} m");
        assert!(stop.off.is_some() && stop.braked.is_some(), "{stop:?}");
        assert!(outputs_safe(&mut h.servo));
    }
}

#[test]
fn a_slipped_magnet_on_joint_1_or_3_is_caught_and_stopped_but_not_on_joint_2() {
    // The joint's angle freezes but the sensor's noise goes on (a magnet loose on its shaft):
    // nothing repeats, so the frozen-reading check cannot see it. On joints 1 and 3 the
    // velocity estimate collapses, which the residual reads as a load change or collision
    // within ms; what stops the arm on joint 1 is the old stall check (the controller pushes
    // the joint it believes still until its torque saturates), on joint 3 the reflex. On
    // joint 2 nothing sees it: the sub-task holds θ₂ still, so its velocity estimate does not
    // change, and the model error grows no faster than the residual's baseline follows.
    // Measured: joint 1 load change after 3.4 ms, `Stalled` and safe after 0.28 s; joint 3
    // collision after 3 ms; joint 2 no event in 3 s while the tip drifts (recorded).
    for i in [0, 2] {
        let mut h = hil(config(), NOISE);
        h.run(T_SUPERVISED + 1.5, |k, h| {
            if k == K_SUPERVISED {
                let e = h.servo.encoders_mut();
                match i {
                    0 => e.0.spi_mut().inject.stuck = true,
                    _ => e.2.spi_mut().inject.stuck = true,
                }
            }
        });
        let first = h.first_event(T_SUPERVISED);
        let stopped = h
            .between(T_SUPERVISED, f64::INFINITY)
            .find(|s| !s.armed)
            .map(|s| s.t);
        eprintln!(
            "HIL slipped magnet {}: events {:?}; stopped after {:?} s; fault {:?}",
            joint(i),
            h.events,
            stopped.map(|t| t - T_SUPERVISED),
            h.servo.fault()
        );
        let first = first.expect("an event");
        let stopped = stopped.expect("stopped");
        record(
            &format!("slipped_joint{}", i + 1),
            &[
                ("first_event_s", first.0 - T_SUPERVISED),
                ("stopped_s", stopped - T_SUPERVISED),
                ("tip_deviation_m", h.at(stopped).error),
            ],
        );
        assert!(
            h.events.iter().all(|(t, _, _)| *t >= T_SUPERVISED),
            "{:?}",
            h.events
        );
        assert!(stopped - T_SUPERVISED < 0.5, "{stopped} s");
    }
    let mut h = hil(config(), NOISE);
    h.run(T_SUPERVISED + 3.0, |k, h| {
        if k == K_SUPERVISED {
            h.servo.encoders_mut().1.spi_mut().inject.stuck = true;
        }
    });
    let drift = h.max_error(T_SUPERVISED, T_SUPERVISED + 3.0);
    eprintln!(
        "HIL slipped magnet joint 2: events {:?}, state {:?}; the tip {:.0} mm off the path within 3 s",
        h.events,
        h.servo.state(),
        drift * 1e3
    );
    record("slipped_joint2", &[("drift_3_s_m", drift)]);
    // What this test pins down is the gap: nothing fires, the arm drifts.
    assert!(h.events.is_empty() && h.servo.state() == State::Armed);
}

/// A wall at X = 0.49 m (normal +X, 10⁴ N/m, 50 N·s/m) from 12 s: the tip reaches it going −X
/// at 0.0995 m/s at 14.24 s (just after the top of the circle).
fn wall() -> Wall<f64> {
    Wall {
        time: T_SUPERVISED,
        point: [0.49, 0.0],
        normal: [1.0, 0.0],
        stiffness: 1e4,
        damping: 50.0,
    }
}

#[test]
fn a_wall_is_a_collision_within_20_ms_of_contact_and_the_reflex_cuts_the_contact_force() {
    // Detection within 20 ms of the first contact; with the reflex the peak
    // contact force at least 3× lower than without supervision, when the tip pushes on into
    // the wall until the path leaves it.
    let run = |config: ServoConfig| {
        let mut h = hil(config, NOISE);
        h.rig.plant.faults.wall = Some(wall());
        h.run(15.5, |_, _| {});
        h
    };
    let h = run(config());
    let contact = h
        .between(T_SUPERVISED, 15.5)
        .find(|s| s.contact.1 > 0.0)
        .map(|s| s.t)
        .expect("contact");
    let (t, event, fault) = h.first_event(T_SUPERVISED).expect("an event");
    let peak = h
        .between(contact - 1.0, 15.5)
        .map(|s| s.contact.0)
        .fold(0.0, f64::max);
    let mut free = config();
    free.supervision = None;
    let u = run(free);
    let peak_free = u
        .between(contact - 1.0, 15.5)
        .map(|s| s.contact.0)
        .fold(0.0, f64::max);
    let latency = t - contact;
    eprintln!(
        "HIL wall: contact at {contact:.4} s, {event} after {:.1} ms ({fault:?}); peak contact force {peak:.1} N with the reflex, {peak_free:.1} N without supervision",
        latency * 1e3
    );
    record(
        "wall",
        &[
            ("latency_s", latency),
            ("peak_force_n", peak),
            ("peak_force_unsupervised_n", peak_free),
        ],
    );
    assert!(h.events.iter().all(|(t, _, _)| *t >= contact), "{:?}", h.events);
    assert_eq!(event.kind, EventKind::Collision);
    assert_eq!(fault, Some(Fault::Collision { joint: event.joint }));
    assert!(latency < 0.020, "{latency} s");
    assert!(peak_free > 3.0 * peak, "{peak} N against {peak_free} N");
}

#[test]
fn a_push_on_the_tip_is_a_collision_within_20_ms() {
    // 20 N along −X on the tip for 0.1 s from 12.5 s.
    let mut h = hil(config(), NOISE);
    let from = T_SUPERVISED + 0.5;
    h.rig.plant.faults.force_pulse = Some(ForcePulse {
        time: from,
        duration: 0.1,
        force: [-20.0, 0.0],
    });
    h.run(13.5, |_, _| {});
    let (t, event, fault) = h.first_event(T_SUPERVISED).expect("an event");
    let latency = t - from;
    eprintln!("HIL 20 N push: {event} after {:.1} ms ({fault:?})", latency * 1e3);
    record("push", &[("latency_s", latency)]);
    assert!(h.events.iter().all(|(t, _, _)| *t >= from), "{:?}", h.events);
    assert_eq!(event.kind, EventKind::Collision);
    assert!(latency < 0.020, "{latency} s");
}

#[test]
fn torque_loss_to_30_percent_on_each_joint_is_a_torque_mismatch_on_that_joint_within_100_ms() {
    // From 12 s the joint's drive delivers 30 % of its torque (the controller does not know).
    // Detection within 100 ms on that joint, then Stop0 (the board's choice for
    // a drive fault: drives off, brake): the tip falls only while the brake engages.
    // Measured: 6.7 / 7.5 / 10.1 ms, tip fall 4.7 / 3.1 / 3.2 mm (with Stop1 instead: 577 /
    // 12.8 / 3.4 mm — joint 1's drive at 30 % cannot hold the arm up).
    for i in 0..3 {
        let mut h = hil(config(), NOISE);
        h.rig.plant.faults.torque_loss = Some(TorqueLoss {
            joint: joint(i),
            time: T_SUPERVISED,
            fraction: 0.3,
        });
        h.run(T_SUPERVISED + 1.5, |_, _| {});
        let (t, event, fault) = h.first_event(T_SUPERVISED).expect("an event");
        let latency = t - T_SUPERVISED;
        let stop = h.stop_from(t);
        eprintln!(
            "HIL torque loss to 30 % on {}: {event} after {:.1} ms ({fault:?}); stop {stop:?}",
            joint(i),
            latency * 1e3
        );
        record(
            &format!("torque_loss_joint{}", i + 1),
            &[("latency_s", latency), ("tip_fall_m", stop.tip_fall)],
        );
        assert!(
            h.events.iter().all(|(t, _, _)| *t >= T_SUPERVISED),
            "{:?}",
            h.events
        );
        assert_eq!(
            (event.kind, event.joint),
            (
                EventKind::SensorInconsistent(SensorFault::TorqueMismatch),
                joint(i)
            )
        );
        assert_eq!(fault.map(|f| f.code()), Some(0x0800 | i as u16));
        assert!(latency < 0.100, "{latency} s");
        assert!(stop.off.is_some_and(|t| t < 1e-3), "Stop0 at once: {stop:?}");
        assert!(stop.tip_fall < 0.010, "{stop:?}");
    }
}

#[test]
fn a_joint_limit_crossing_is_stopped_by_stop1_within_the_torque_limits_and_10_mm() {
    // θ₃'s lower limit at 0.85 rad: the start transient stays above it (0.945 rad), the
    // circle goes down to 0.75 rad.
    let mut c = config();
    if let Some(s) = c.supervision.as_mut() {
        s.supervisor.limits.lower[2] = 0.85;
    }
    let mut h = hil(c, NOISE);
    h.run(12.0, |_, _| {});
    let (t, event, fault) = h.first_event(0.0).expect("an event");
    let stop = h.stop_from(t);
    eprintln!("HIL joint limit: {event} at {t:.3} s ({fault:?}); {stop:?}");
    record(
        "joint_limit",
        &[
            ("at_s", t),
            ("rest_s", stop.rest.unwrap_or(f64::NAN)),
            (
                "peak_torque_nm",
                stop.peak_torque.iter().fold(0.0, |a, b| a.max(*b)),
            ),
            ("tip_fall_m", stop.tip_fall),
        ],
    );
    assert_eq!((event.kind, event.joint), (EventKind::JointLimit, Joint::Third));
    assert_eq!(fault, Some(Fault::JointLimit { joint: Joint::Third }));
    assert!(t > 3.0, "a crossing on the path, not the start");
    assert_eq!(h.events.len(), 1, "{:?}", h.events);
    assert_stop1(&stop);
    assert!(outputs_safe(&mut h.servo));
}

#[test]
fn over_speed_is_stopped_by_stop1_within_the_torque_limits_and_10_mm() {
    // θ₂'s speed limit at 1 rad/s: the start from φ̂(0) = 0 (no gravity model yet) lets θ₂
    // swing at up to 2.3 rad/s.
    let mut c = config();
    if let Some(s) = c.supervision.as_mut() {
        s.supervisor.limits.max_speed[1] = 1.0;
    }
    let mut h = hil(c, NOISE);
    h.run(3.0, |_, _| {});
    let (t, event, fault) = h.first_event(0.0).expect("an event");
    let stop = h.stop_from(t);
    eprintln!("HIL over-speed: {event} at {t:.3} s ({fault:?}); {stop:?}");
    record(
        "over_speed",
        &[
            ("at_s", t),
            ("rest_s", stop.rest.unwrap_or(f64::NAN)),
            (
                "peak_torque_nm",
                stop.peak_torque.iter().fold(0.0, |a, b| a.max(*b)),
            ),
            ("tip_fall_m", stop.tip_fall),
        ],
    );
    assert_eq!((event.kind, event.joint), (EventKind::OverSpeed, Joint::Second));
    assert_eq!(fault, Some(Fault::OverSpeed { joint: Joint::Second }));
    assert_eq!(h.events.len(), 1, "{:?}", h.events);
    assert_stop1(&stop);
    assert!(outputs_safe(&mut h.servo));
}

#[test]
fn a_1_kg_payload_with_noise_is_one_load_change_and_no_fault() {
    // The payload of the tracking test below, with ±5 counts of noise and the frozen check
    // on: exactly one event, a load change at the tip (a model change, not a collision),
    // taken into the supervisor's model; no fault, the arm keeps tracking.
    let mut h = hil(config(), NOISE);
    h.run(35.0, |k, h| {
        if k == 250_000 {
            h.rig.plant.add_tip_payload(1.0);
        }
    });
    let load = h.servo.supervisor().map_or(0.0, |s| s.load());
    eprintln!(
        "HIL 1 kg payload with noise: events {:?}, load taken in {load:.3} kg",
        h.events
    );
    let (t, event, _) = *h.events.first().expect("an event");
    record(
        "payload_supervised",
        &[("latency_s", t - 25.0), ("load_kg", f64::from(load))],
    );
    assert_eq!(h.events.len(), 1, "{:?}", h.events);
    assert_eq!(event.kind, EventKind::LoadChange);
    assert!(t >= 25.0 && t - 25.0 < 0.030);
    assert!((load - 1.0).abs() < 0.2, "{load} kg");
    assert_eq!(h.servo.state(), State::Armed);
}

#[test]
fn a_payload_step_at_25_s_stays_within_5_mm_and_is_back_within_1_mm_in_2_5_s() {
    // 1 kg at the tip of link 3 at t = 25 s (the plant's lumps change, the controller's φ̂
    // must re-adapt). Measured: max|e| 3.71 mm, last above 1 mm at 26.68 s (0.5 kg: 1.84 mm;
    // 2 kg: 7.28 mm, which this bound rejects).
    let mut h = hil(config(), 0);
    h.run(35.0, |k, h| {
        if k == 250_000 {
            h.rig.plant.add_tip_payload(1.0);
        }
    });
    let peak = h.max_error(25.0, 35.0);
    let back = h.last_above(1e-3, 25.0, 35.0) - 25.0;
    let settled = h.max_error(30.0, 35.0);
    eprintln!(
        "HIL 1 kg payload at 25 s: max|e| {:.2} mm, within 1 mm after {back:.2} s, max|e| 30-35 s {:.3} mm",
        peak * 1e3,
        settled * 1e3
    );
    record(
        "payload",
        &[
            ("peak_m", peak),
            ("back_within_1_mm_s", back),
            ("max_error_30_35_s_m", settled),
        ],
    );
    assert_eq!(h.servo.state(), State::Armed);
    assert!(h.max_error(20.0, 25.0) < 0.3e-3);
    assert!(peak < 5e-3, "{peak} m");
    assert!(back < 2.5, "{back} s");
    assert!(settled < 0.5e-3, "{settled} m");
}

#[test]
fn a_drive_current_limit_below_the_holding_torque_clips_without_a_fault_and_recovers() {
    // Joint 1's drive folds back to 8 A (24 N·m, below the ~30 N·m that holds the arm
    // against gravity) for 200 ms at t = 15 s; the controller does not know. Measured
    // without the supervisor: max|e| 37.1 mm, 0.84 mm max after 16 s, last above 1 mm
    // 0.39 s after the recovery. Longer or deeper foldbacks (8 A for 1 s) let the arm fall and trip the
    // tracking-error fault.
    //
    // With the supervisor: nothing during the clip (the drive reports the torque it
    // delivers), but 3.7 ms after the drive recovers — a 66 N·m step on joint 1, during
    // which the voltage drive's torque differs from its model by (k_t N)²/R = 18 N·m·s/rad
    // times the velocity estimate's lag behind a 300 rad/s² acceleration — the residual
    // reads ≈ 1.5 N·m on joint 1: a torque mismatch on joint 1, and Stop0. Recorded, and
    // pinned down below (a drive that folds back below the holding torque is a drive fault;
    // the supervisor names it at the recovery, not while it happens).
    let foldback = |k: u32, h: &mut Hil| {
        if k == 150_000 {
            set_current_limit(&mut h.servo, 8.0);
        }
        if k == 152_000 {
            set_current_limit(&mut h.servo, board::motor().current_limit);
        }
    };
    let mut unsupervised = config();
    unsupervised.supervision = None;
    let mut h = hil(unsupervised, 0);
    h.run(25.0, foldback);
    let clipped = h.between(15.0, 15.2).filter(|s| s.limited).count();
    let peak = h.max_error(15.0, 16.0);
    let after = h.max_error(16.0, 25.0);
    let back = h.last_above(1e-3, 15.2, 25.0) - 15.2;
    let mut s = hil(config(), 0);
    s.run(17.0, foldback);
    let (t, event, fault) = s.first_event(0.0).expect("an event");
    eprintln!(
        "HIL 8 A foldback 15-15.2 s: {clipped} ticks clipped, max|e| {:.1} mm, {:.2} mm after 16 s, within 1 mm {back:.2} s after; supervised: {event} {:.1} ms after the recovery ({fault:?})",
        peak * 1e3,
        after * 1e3,
        (t - 15.2) * 1e3,
    );
    record(
        "current_limit",
        &[
            ("ticks_clipped", clipped as f64),
            ("peak_m", peak),
            ("max_error_after_16_s_m", after),
            ("back_within_1_mm_s", back),
            ("supervised_event_after_recovery_s", t - 15.2),
        ],
    );
    assert_eq!(h.servo.state(), State::Armed);
    // The drive clipped on (nearly) every tick of the window, and never wrote more than 8 A.
    assert!(clipped >= 1900, "{clipped}");
    assert!(h.between(15.0, 15.2).all(|s| s.current <= 8.0));
    assert!(peak < 50e-3, "{peak} m");
    assert!(after < 2e-3, "{after} m");
    assert!(back < 6.0, "{back} s");
    // Supervised: the clip itself is no event; the recovery is.
    assert_eq!(s.events.len(), 1, "{:?}", s.events);
    assert!(t > 15.2 && t < 15.21, "{t} s");
    assert_eq!(
        (event.kind, event.joint),
        (
            EventKind::SensorInconsistent(SensorFault::TorqueMismatch),
            Joint::First
        )
    );
    assert!(outputs_safe(&mut s.servo));
}

#[test]
fn a_missed_deadline_makes_the_outputs_safe_in_the_same_tick() {
    // The unit test `servo_faults::a_missed_deadline_latches_a_fault` checks the code; here
    // the arm is mid-circle and the step that overran is the last one that drives it.
    let mut c = config();
    c.deadline = 1000;
    let mut h = hil(c, 0);
    h.run(T_FAULT, |_, _| {});
    let mut clock = [0u32, 1001].into_iter();
    let r = h.servo.tick_timed(|| clock.next().unwrap_or(0));
    assert_eq!(
        r.unwrap_err(),
        firmware_example::Inactive::Faulted(Fault::DeadlineMissed {
            duration: 1001,
            deadline: 1000
        })
    );
    assert!(outputs_safe(&mut h.servo));
}
