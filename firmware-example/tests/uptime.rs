//! Uptime: the real servo loop on the host rig, its trajectory clock started at
//! 30 days and one second before the 32-bit tick counter would wrap, tracks as well as a loop
//! whose clock started seconds ago at the same phase of the circle. The error is the true
//! arm's against x_d evaluated in f64 at the exact time ticks · T_s (libm reduces the circle's
//! phase exactly), with the geometry the controller is configured with.

use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::stability::ActuationDelay;
use controller_core::{ArmGeometry, Circle, Recurrence, Trajectory};
use firmware_example::board;
use firmware_example::pose::pose_with_theta2;
use firmware_example::sim::{sim_encoders, sim_motors, Rig, SimEncoders, SimMotors};
use firmware_example::{ServoLoop, State};
use nalgebra::{Vector2, Vector3};

type Servo = board::Servo<SimEncoders, SimMotors, Circle<f32>>;

const RATE_HZ: f64 = 10_000.0;
const DT: f64 = 1.0 / RATE_HZ;
const DAY_TICKS: u64 = 86_400 * 10_000;

/// max true ‖e‖ over 10–20 s of a 20 s run whose clock starts at tick `start`, the arm at
/// rest at `pose` (the encoders homed there).
fn max_error(start: u64, pose: [f32; 3]) -> f64 {
    let rig = Rig::paper_at(pose);
    let mut config = board::servo_config(RATE_HZ as f32, u32::MAX, ActuationDelay::None);
    // Noise-free encoders: the supervisor's frozen-reading check needs sensor noise.
    config = config.for_noise_free_encoders();
    let mut servo: Servo = ServoLoop::new(
        config,
        board::adaptation(),
        board::null_space(),
        Circle::paper(),
        sim_encoders(board::encoder()),
        sim_motors(board::motor(), board::PWM_MAX),
    )
    .expect("valid configuration");
    let mut rig = rig;
    rig.sense(servo.encoders_mut());
    servo.arm(Some(pose)).expect("arms");
    servo.set_clock(start);
    let geometry: ArmGeometry<f64> = {
        let g = servo.config().controller.geometry;
        ArmGeometry {
            link_lengths: g.link_lengths.map(f64::from),
            gravity: f64::from(g.gravity),
        }
    };
    let reference = Circle::<f64>::paper();
    let mut worst = 0.0f64;
    for k in 0..(20.0 * RATE_HZ) as u64 {
        servo.tick().expect("no fault");
        assert!(rig.actuate(servo.motors_mut(), DT));
        rig.sense(servo.encoders_mut());
        if k as f64 * DT >= 10.0 {
            let x = Kinematics::new(&geometry, &JointTrig::new(&rig.theta()), &Vector3::zeros()).position;
            let t = (start + k + 1) as f64 * DT;
            worst = worst.max((reference.sample(t).position - x).norm());
        }
    }
    assert_eq!(servo.state(), State::Armed);
    worst
}

/// The clock start within the first period after the ramp with the same phase as `start`
/// (to half a tick), and the pose at rest on the path there with θ₂ = 1 rad.
fn aligned(start: u64) -> (u64, [f32; 3]) {
    let Recurrence::Periodic { from, period } = Circle::<f32>::paper().recurrence() else {
        panic!("the circle repeats")
    };
    let t = start as f64 * DT;
    let early = ((from + (t - from).rem_euclid(period)) * RATE_HZ).round() as u64;
    let x = Circle::<f64>::paper().sample(early as f64 * DT).position;
    let pose = pose_with_theta2(
        &ArmGeometry::<f64>::paper(),
        Vector2::new(x.x, x.y),
        1.0,
        f64::from(board::HOME[2]),
    )
    .expect("on the path");
    (early, pose.map(|v| v as f32))
}

#[test]
fn tracking_after_30_days_and_across_the_u32_tick_wrap_is_as_good_as_after_a_fresh_start() {
    let fresh = max_error(0, board::HOME);
    eprintln!("fresh start at home: max|e| 10-20 s = {:.4} mm", fresh * 1e3);
    for (name, late) in [
        ("30 days", 30 * DAY_TICKS),
        ("1 s before the u32 wrap", (1u64 << 32) - 10_000),
    ] {
        let (early, pose) = aligned(late);
        let e_early = max_error(early, pose);
        let e_late = max_error(late, pose);
        eprintln!(
            "{name}: clock at {late} ticks max|e| 10-20 s = {:.4} mm; same phase at {early} ticks: {:.4} mm ({:+.3} %)",
            e_late * 1e3,
            e_early * 1e3,
            (e_late / e_early - 1.0) * 100.0
        );
        assert!(
            (e_late - e_early).abs() <= 0.01 * e_early,
            "{name}: {e_late} vs {e_early}"
        );
        assert!(e_late < 1e-3);
    }
}
