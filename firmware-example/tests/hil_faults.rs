//! Fault injection in the host hardware-in-the-loop rig (issue 6 §3): the real servo loop
//! against the simulated arm, encoders and drives, tracking the paper's circle with the
//! sub-task θ₂ → 1 rad on. Each test injects one fault, states what must happen — back
//! within X mm within Y s, or in the safe state within Z ms — and checks it. The errors are
//! the true arm's (forward kinematics of the plant), not what the encoders say.

use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::plant::Plant;
use controller_core::stability::ActuationDelay;
use controller_core::{ArmGeometry, Circle, Joint, Trajectory};
use firmware_example::board;
use firmware_example::sim::{sim_encoders, sim_motors, Rig, SimEncoder, SimEncoders, SimMotors};
use firmware_example::{Fault, ServoConfig, ServoLoop, State};
use nalgebra::Vector3;

type Servo = board::Servo<SimEncoders, SimMotors, Circle<f32>>;

const RATE_HZ: f32 = 10_000.0;
const DT: f64 = 1e-4;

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
}

struct Hil {
    servo: Servo,
    rig: Rig<f64>,
    samples: Vec<Sample>,
}

/// The board's loop at 10 kHz; `noise` counts of encoder noise (±, uniform) on every joint.
fn hil(config: ServoConfig, noise: u16) -> Hil {
    let rig = Rig::at_rest(
        Plant::<f64>::paper(),
        Vector3::from(board::HOME.map(f64::from)),
        [0.7, -2.1, 3.0],
        1,
    );
    let mut encoders = sim_encoders(board::encoder());
    *encoders.0.spi_mut() = SimEncoder::new().with_noise(noise, 1);
    *encoders.1.spi_mut() = SimEncoder::new().with_noise(noise, 2);
    *encoders.2.spi_mut() = SimEncoder::new().with_noise(noise, 3);
    let mut servo = ServoLoop::new(
        config,
        board::adaptation(),
        board::null_space(),
        Circle::paper(),
        encoders,
        sim_motors(board::motor(), board::PWM_MAX),
    )
    .expect("valid configuration");
    rig.sense(servo.encoders_mut());
    servo.arm(Some(board::HOME)).expect("arms");
    Hil {
        servo,
        rig,
        samples: Vec::new(),
    }
}

fn config() -> ServoConfig {
    board::servo_config(RATE_HZ, u32::MAX, ActuationDelay::None)
}

fn outputs_safe(servo: &mut Servo) -> bool {
    let m = servo.motors_mut();
    [&mut m.0, &mut m.1, &mut m.2].into_iter().all(|d| {
        let duty = d.pwm_mut().duty;
        let (_, en) = d.pins_mut();
        duty == 0 && !en.high
    })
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
            assert!(
                self.rig.actuate(self.servo.motors_mut(), DT),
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
            self.samples.push(Sample {
                t,
                error,
                x,
                limited,
                current,
                armed,
                safe,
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
    let m = &mut servo.motors_mut().0;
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
    // Measured: 0.26 µm from the fault-free arm within 0.1 s, 3.0 µm later (the adaptive
    // estimate took a slightly different path); the tracking error itself is 0.2 mm.
    // The 2 s figure is at the scale of one encoder count at the tip (6–13 µm) and so
    // sensitive to rounding: a cos polynomial rearranged at the 1e-8 level once moved it to
    // 14.9 µm (0.75 µm within 0.1 s) — see firmware-example/bench/LEVERS.md, row 8.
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
    // the joint), once, on joint 1. Measured: 14 µm from the fault-free arm when dropped,
    // 30.8 mm without the check.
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
        "HIL corrupt frame: deviation {:.2} µm dropped, {:.1} mm without the check",
        checked * 1e6,
        unchecked * 1e3
    );
    record(
        "corrupt_frame",
        &[("deviation_m", checked), ("deviation_unchecked_m", unchecked)],
    );
    assert_eq!(u.servo.counters().dropped_frames, 0);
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

/// Freezes joint `joint`'s encoder at t = 10 s; returns the time to the safe state, the true
/// |e| by then, and the fault.
fn stuck(joint: usize, noise: u16) -> (Option<f64>, f64, Option<Fault>) {
    let mut h = hil(config(), noise);
    h.run(13.0, |k, h| {
        if k == K_FAULT {
            let e = h.servo.encoders_mut();
            match joint {
                0 => e.0.spi_mut().inject.stuck = true,
                1 => e.1.spi_mut().inject.stuck = true,
                _ => e.2.spi_mut().inject.stuck = true,
            }
        }
    });
    let safe = h.safe_at(T_FAULT).map(|t| t - T_FAULT);
    let error = h.max_error(T_FAULT, T_FAULT + safe.unwrap_or(3.0));
    (safe, error, h.servo.fault())
}

#[test]
fn a_stuck_encoder_on_joint_1_or_3_stalls_the_drive_and_trips_within_the_bound() {
    // The angle freezes, frames stay valid. The controller pushes the joint it believes
    // still; the torque reaches its limit while θ̇ reads 0, and the stall check trips after
    // 100 ms there. Measured: joint 1 0.397 s (±5 counts of noise: 0.398 s), joint 3 1.128 s.
    for (joint, noise, bound) in [(0usize, 0u16, 0.5), (0, 5, 0.5), (2, 0, 1.3)] {
        let (safe, error, fault) = stuck(joint, noise);
        eprintln!(
            "HIL stuck encoder {}: safe after {safe:?} s, true |e| up to {:.0} mm by then",
            joint + 1,
            error * 1e3
        );
        if let Some(s) = safe {
            record(
                &format!("stuck_joint{}_noise{noise}", joint + 1),
                &[("safe_after_s", s), ("max_error_m", error)],
            );
        }
        let expected = Joint::from_index(joint).expect("a joint");
        assert_eq!(fault, Some(Fault::Stalled { joint: expected }));
        assert_eq!(fault.map(|f| f.code()), Some(0x0600 | joint as u16));
        let safe = safe.expect("safe state");
        assert!(safe < bound, "joint {}: {safe} s", joint + 1);
    }
}

#[test]
fn a_payload_step_at_25_s_stays_within_5_mm_and_is_back_within_1_mm_in_2_5_s() {
    // 1 kg at the tip of link 3 at t = 25 s (the plant's lumps change, the controller's φ̂
    // must re-adapt). Measured: max|e| 3.70 mm, last above 1 mm at 26.68 s (0.5 kg: 1.84 mm;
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
    // against gravity) for 200 ms at t = 15 s; the controller does not know. Measured:
    // max|e| 37.2 mm, 1.01 mm max after 16 s, last above 1 mm at 19.97 s. Longer or deeper
    // foldbacks (8 A for 1 s) let the arm fall and trip the tracking-error fault.
    let mut h = hil(config(), 0);
    h.run(25.0, |k, h| {
        if k == 150_000 {
            set_current_limit(&mut h.servo, 8.0);
        }
        if k == 152_000 {
            set_current_limit(&mut h.servo, board::motor().current_limit);
        }
    });
    let clipped = h.between(15.0, 15.2).filter(|s| s.limited).count();
    let peak = h.max_error(15.0, 16.0);
    let after = h.max_error(16.0, 25.0);
    let back = h.last_above(1e-3, 15.2, 25.0) - 15.2;
    eprintln!(
        "HIL 8 A foldback 15-15.2 s: {clipped} ticks clipped, max|e| {:.1} mm, {:.2} mm after 16 s, within 1 mm {back:.2} s after",
        peak * 1e3,
        after * 1e3
    );
    record(
        "current_limit",
        &[
            ("ticks_clipped", clipped as f64),
            ("peak_m", peak),
            ("max_error_after_16_s_m", after),
            ("back_within_1_mm_s", back),
        ],
    );
    assert_eq!(h.servo.state(), State::Armed);
    // The drive clipped on (nearly) every tick of the window, and never wrote more than 8 A.
    assert!(clipped >= 1900, "{clipped}");
    assert!(h.between(15.0, 15.2).all(|s| s.current <= 8.0));
    assert!(peak < 50e-3, "{peak} m");
    assert!(after < 2e-3, "{after} m");
    assert!(back < 6.0, "{back} s");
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
