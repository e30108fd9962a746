//! Hardware-in-the-loop on the host: the real servo loop (encoder driver, velocity observer,
//! motor outputs, fault handling) drives fake AS5047P encoders and PWM outputs backed by the
//! plant model in f64, tracking the paper's circle with the sub-task θ₂ → 1 rad on.

use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::stability::ActuationDelay;
use controller_core::{ArmGeometry, Circle, Joint, Trajectory};
use firmware_example::board;
use firmware_example::sim::{sim_encoders, sim_motors, Rig, SimEncoders, SimMotors};
use firmware_example::{ServoLoop, State};
use nalgebra::Vector3;

type Servo = board::Servo<SimEncoders, SimMotors, Circle<f32>>;

struct Run {
    max_error_10_20: f64,
    max_subtask_10_20: f64,
    max_estimate_error_10_20: f32,
    faults: u32,
    dropped: u32,
    state: State,
}

fn setup(rate_hz: f32) -> (Servo, Rig<f64>) {
    setup_with(rate_hz, board::motor(), 0.25 * rate_hz, board::PWM_MAX, true)
}

/// A drive that is nearly an ideal torque source: with R = 50 Ω the back-EMF damping
/// (k_t N)²/R is 0.18 N·m·s/rad instead of 18, so only the sampled loop damps the arm.
fn stiff_drive() -> firmware_example::MotorConfig {
    let mut m = board::motor();
    m.winding_resistance = 50.0;
    m.bus_voltage = 2400.0;
    m
}

fn setup_with(
    rate_hz: f32,
    motor: firmware_example::MotorConfig,
    velocity_bandwidth: f32,
    pwm_max: u16,
    supervised: bool,
) -> (Servo, Rig<f64>) {
    let home = board::HOME;
    let rig = Rig::paper_at(home);
    let mut config = board::servo_config(rate_hz, u32::MAX, ActuationDelay::None);
    config.velocity_bandwidth = velocity_bandwidth;
    // These encoders have no noise: a still joint repeats its reading, which the
    // supervisor's frozen-reading check would take for a stuck sensor (it needs noise; see
    // tests/hil_faults.rs for the supervised runs with noise).
    config = config.for_noise_free_encoders();
    if !supervised {
        config.supervision = None;
    }
    let mut servo = ServoLoop::new(
        config,
        board::adaptation(),
        board::null_space(),
        Circle::paper(),
        sim_encoders(board::encoder()),
        sim_motors(motor, pwm_max),
    )
    .expect("valid configuration");
    rig.sense(servo.encoders_mut());
    servo.arm(Some(home)).expect("arms");
    (servo, rig)
}

fn run(servo: &mut Servo, rig: &mut Rig<f64>, seconds: f64, mut each: impl FnMut(u32, &mut Servo)) -> Run {
    let dt = f64::from(servo.config().controller.sample_period);
    let n = (seconds / dt).round() as u32;
    let circle = Circle::<f64>::paper();
    let geometry = ArmGeometry::<f64>::paper();
    let mut out = Run {
        max_error_10_20: 0.0,
        max_subtask_10_20: 0.0,
        max_estimate_error_10_20: 0.0,
        faults: 0,
        dropped: 0,
        state: State::Armed,
    };
    for k in 0..n {
        each(k, servo);
        let report = servo.tick().copied();
        if report.is_err() && servo.fault().is_some() {
            break;
        }
        assert!(rig.actuate(servo.motors_mut(), dt), "plant failed at tick {k}");
        rig.sense(servo.encoders_mut());
        let t = f64::from(k + 1) * dt;
        if t >= 10.0 {
            let trig = JointTrig::new(&rig.theta());
            let x = Kinematics::new(&geometry, &trig, &Vector3::zeros()).position;
            let e = (circle.sample(t).position - x).norm();
            out.max_error_10_20 = out.max_error_10_20.max(e);
            out.max_subtask_10_20 = out.max_subtask_10_20.max((rig.theta().y - 1.0).abs());
            if let Ok(r) = report {
                let est = (r.theta.map(f64::from) - rig.theta()).amax() as f32;
                out.max_estimate_error_10_20 = out.max_estimate_error_10_20.max(est);
            }
        }
    }
    out.faults = servo.counters().faults;
    out.dropped = servo.counters().dropped_frames;
    out.state = servo.state();
    out
}

#[test]
fn tracks_the_circle_through_quantised_encoders_with_the_subtask_on() {
    let (mut servo, mut rig) = setup(10_000.0);
    let r = run(&mut servo, &mut rig, 20.0, |_, _| {});
    eprintln!(
        "HIL 10 kHz: max|e| 10-20 s = {:.3} mm, max|θ₂−1| = {:.4} rad, max angle error = {:.2e} rad, faults = {}",
        r.max_error_10_20 * 1e3,
        r.max_subtask_10_20,
        r.max_estimate_error_10_20,
        r.faults
    );
    assert_eq!(r.state, State::Armed);
    assert_eq!(r.faults, 0);
    assert!(r.max_error_10_20 < 2e-3, "max|e| = {} m", r.max_error_10_20);
    assert!(
        r.max_subtask_10_20 < 0.02,
        "sub-task error {}",
        r.max_subtask_10_20
    );
    // Homing took out the shaft offsets: the firmware's angle is the plant's to ~1 count.
    assert!(r.max_estimate_error_10_20 < 1e-3);
}

#[test]
fn keeps_tracking_through_dropped_frames() {
    let (mut servo, mut rig) = setup(10_000.0);
    // Every 1000th tick one joint's next frame goes bad, cycling through the three kinds.
    let r = run(&mut servo, &mut rig, 20.0, |k, s| {
        if k % 1000 == 500 {
            let e = s.encoders_mut();
            let enc = match (k / 1000) % 3 {
                0 => &mut e.0,
                1 => &mut e.1,
                _ => &mut e.2,
            };
            let inject = &mut enc.spi_mut().inject;
            match (k / 3000) % 3 {
                0 => inject.bad_parity = 1,
                1 => inject.error_flag = 1,
                _ => inject.spi_errors = 1,
            }
        }
    });
    eprintln!(
        "HIL 10 kHz, {} frames dropped: max|e| 10-20 s = {:.3} mm, faults = {}",
        r.dropped,
        r.max_error_10_20 * 1e3,
        r.faults
    );
    assert_eq!(r.dropped, 200);
    assert_eq!((r.faults, r.state), (0, State::Armed));
    assert!(r.max_error_10_20 < 2e-3, "max|e| = {} m", r.max_error_10_20);
}

#[test]
fn a_lost_encoder_stops_the_arm_safely() {
    let (mut servo, mut rig) = setup(10_000.0);
    let r = run(&mut servo, &mut rig, 1.0, |k, s| {
        if k == 5000 {
            s.encoders_mut().0.spi_mut().inject.spi_errors = u32::MAX;
        }
    });
    assert_eq!(r.faults, 1);
    assert!(matches!(
        r.state,
        State::Faulted(firmware_example::Fault::EncoderLost {
            joint: Joint::First,
            ..
        })
    ));
    assert_eq!(r.dropped, u32::from(servo.config().max_consecutive_bad_frames));
    // Drivers disabled: the plant gets no torque and falls under gravity.
    let m = servo.motors_mut();
    assert!(!m.0.pins_mut().1.high && m.0.pwm_mut().duty == 0);
}

#[test]
fn the_velocity_observer_must_be_fast_enough_and_the_tracking_fault_catches_it_if_not() {
    // With an almost ideal torque drive, b = 2500 rad/s (rate/4) tracks ...
    let (mut servo, mut rig) = setup_with(10_000.0, stiff_drive(), 2_500.0, 60_000, true);
    let r = run(&mut servo, &mut rig, 20.0, |_, _| {});
    eprintln!(
        "HIL stiff drive, b = 2500 rad/s: max|e| 10-20 s = {:.3} mm",
        r.max_error_10_20 * 1e3
    );
    assert_eq!((r.faults, r.state), (0, State::Armed));
    assert!(r.max_error_10_20 < 2e-3);
    // ... but b = 500 rad/s lags the fast joint mode (K_r/λ_min(M) ≈ 2300 rad/s on the
    // circle) so much that the loop goes unstable, which the sampled-data gate (exact θ̇)
    // cannot see; without the supervisor the tracking-error limit stops it ...
    let (mut servo, mut rig) = setup_with(10_000.0, stiff_drive(), 500.0, 60_000, false);
    let r = run(&mut servo, &mut rig, 20.0, |_, _| {});
    assert_eq!(r.faults, 1);
    assert!(
        matches!(
            r.state,
            State::Faulted(firmware_example::Fault::TrackingError { .. })
        ),
        "{:?}",
        r.state
    );
    // ... and with it, its speed limit (4 rad/s) sees the joint run away first.
    let (mut servo, mut rig) = setup_with(10_000.0, stiff_drive(), 500.0, 60_000, true);
    let r = run(&mut servo, &mut rig, 20.0, |_, _| {});
    assert_eq!(r.faults, 1);
    assert!(
        matches!(r.state, State::Faulted(firmware_example::Fault::OverSpeed { .. })),
        "{:?}",
        r.state
    );
}
