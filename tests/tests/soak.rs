//! Soak: an hour of simulated time at 10 kHz (36 million ticks) of
//! the firmware's f32 servo loop — encoder driver, velocity observers, the adaptive
//! controller with its sub-task, motor outputs, fault checks and the supervisor — on the host
//! rig (the arm in f64, 14-bit encoders behind 30:1 with ±3 counts of noise, so θ̇ is
//! estimated from noisy quantised angles), parameter projection on. φ̂ must stay in its box,
//! no fault may latch, the supervisor may report no event, and the true arm's tracking error
//! (against x_d in f64 at the exact time) must stay below
//! a stated bound after the start-up transient. The hour crosses 2²⁴ ticks (28 min), where a
//! clock that counts time in f32 starts to move x_d in stair-steps.
//!
//! `SOAK_SECONDS` shortens the run.

use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::plant::Plant;
use controller_core::stability::ActuationDelay;
use controller_core::*;
use firmware_example::board;
use firmware_example::sim::{sim_encoders, sim_motors, Rig, SimEncoder};
use firmware_example::{ServoLoop, State};
use nalgebra::Vector3;

/// Tracking error bound after the first 10 s, m.
const TRACKING_BOUND: f64 = 0.005;
/// Sub-task error bound after the first 10 s, rad.
const SUBTASK_BOUND: f64 = 0.02;

#[test]
fn one_hour_at_10_khz_with_noise_and_projection() {
    let seconds: f64 = std::env::var("SOAK_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3600.0);
    let rate = 10_000.0;
    let dt = 1.0 / rate;
    let config = board::servo_config(rate as f32, u32::MAX, ActuationDelay::None);
    let phi = DynamicParameters::<f32>::paper().to_vector();
    let (lower, upper) = (ParameterVector::zeros(), phi * 3.0);
    let mut adaptation = AdaptationConfig::paper();
    adaptation.bounds = Some(ParameterBounds { lower, upper });
    let mut encoders = sim_encoders(board::encoder());
    *encoders.0.spi_mut() = SimEncoder::new().with_noise(3, 11);
    *encoders.1.spi_mut() = SimEncoder::new().with_noise(3, 12);
    *encoders.2.spi_mut() = SimEncoder::new().with_noise(3, 13);
    let mut servo = ServoLoop::new(
        config,
        Adaptive::new(adaptation),
        board::null_space(),
        Circle::paper(),
        encoders,
        sim_motors(board::motor(), board::PWM_MAX),
    )
    .expect("valid configuration");
    let mut rig = Rig::at_rest(
        Plant::<f64>::paper(),
        Vector3::from(board::HOME.map(f64::from)),
        [0.7, -2.1, 3.0],
        1,
    );
    rig.sense(servo.encoders_mut());
    servo.arm(Some(board::HOME)).expect("arms");
    let g = servo.config().controller.geometry;
    let geometry = ArmGeometry {
        link_lengths: g.link_lengths.map(f64::from),
        gravity: f64::from(g.gravity),
    };
    let reference = Circle::<f64>::paper();
    let steps = (seconds * rate).round() as u64;
    let (mut worst_e, mut worst_ys, mut flagged) = (0.0f64, 0.0f64, 0u64);
    for k in 0..steps {
        let report = servo
            .tick()
            .copied()
            .unwrap_or_else(|e| panic!("tick {k}: {e:?}"));
        let est = servo.controller().parameters();
        assert!(
            est.iter()
                .zip(lower.iter().zip(upper.iter()))
                .all(|(p, (lo, hi))| p >= lo && p <= hi),
            "φ̂ left its box at tick {k}"
        );
        flagged += (report.flags.singular || report.flags.saturated) as u64;
        assert!(rig.actuate(servo.motors_mut(), dt), "plant failed at tick {k}");
        rig.sense(servo.encoders_mut());
        let t = (k + 1) as f64 * dt;
        if t >= 10.0 {
            let q = &rig.theta();
            let x = Kinematics::new(&geometry, &JointTrig::new(q), &Vector3::zeros()).position;
            worst_e = worst_e.max((reference.sample(t).position - x).norm());
            worst_ys = worst_ys.max((q.y - 1.0).abs());
        }
    }
    assert_eq!(servo.state(), State::Armed);
    println!(
        "soak {seconds} s ({steps} ticks of the f32 servo loop): max|e| after 10 s = {:.3} mm, \
         max|y_s| = {:.4} rad, singular/saturated ticks = {flagged}, dropped frames = {}, \
         supervisor events = {}, φ̂ = {:?}",
        worst_e * 1e3,
        worst_ys,
        servo.counters().dropped_frames,
        servo.counters().events,
        servo.controller().parameters().as_slice()
    );
    // The board's supervisor runs in the loop (frozen-reading check on: the encoders are
    // noisy): no event at all, not even a load change that latches nothing.
    assert_eq!(servo.counters().events, 0, "{:?}", servo.last_event());
    assert!(
        worst_e < TRACKING_BOUND,
        "tracking error {worst_e} m exceeds {TRACKING_BOUND} m"
    );
    assert!(
        worst_ys < SUBTASK_BOUND,
        "sub-task error {worst_ys} rad exceeds {SUBTASK_BOUND} rad"
    );
}
