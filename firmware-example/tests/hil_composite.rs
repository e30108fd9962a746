//! Split composite adaptation in the real servo loop (encoder driver, velocity observer, motor
//! outputs, supervisor) over the simulated rig: the servo tick runs `SplitComposite`, a
//! "background task" (here: right after each tick that left a block waiting, as an RTIC task
//! that keeps up would) runs `CompositeBackground`, as PORTING.md §8 step 7 wires it.

use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::stability::ActuationDelay;
use controller_core::{
    AdaptationConfig, ArmGeometry, Circle, CompositeBackground, CompositeConfig, ParameterLaw,
    SplitComposite, Trajectory,
};
use firmware_example::board;
use firmware_example::sim::{sim_encoders, sim_motors, Rig};
use firmware_example::{ServoLoop, State};
use nalgebra::Vector3;

const RATE_HZ: f32 = 10_000.0;

/// max ‖e‖ over 10–20 s of the circle, and the servo loop's end state, for a loop built with
/// `law`; `serve` runs after every tick.
fn run<L: ParameterLaw<f32>>(
    law: L,
    mut serve: impl FnMut(
        &mut ServoLoop<
            firmware_example::sim::SimEncoders,
            firmware_example::sim::SimMotors,
            L,
            board::NullSpaceLaw,
            Circle<f32>,
        >,
    ),
) -> (f64, State, u32) {
    let home = board::HOME;
    let mut rig = Rig::paper_at(home);
    let mut config = board::servo_config(RATE_HZ, u32::MAX, ActuationDelay::None);
    // Noise-free encoders: the frozen-reading check needs noise (tests/hil.rs).
    config = config.for_noise_free_encoders();
    let mut servo = ServoLoop::new(
        config,
        law,
        board::null_space(),
        Circle::paper(),
        sim_encoders(board::encoder()),
        sim_motors(board::motor(), board::PWM_MAX),
    )
    .expect("valid configuration");
    rig.sense(servo.encoders_mut());
    servo.arm(Some(home)).expect("arms");
    let dt = f64::from(servo.config().controller.sample_period);
    let circle = Circle::<f64>::paper();
    let geometry = ArmGeometry::<f64>::paper();
    let mut worst = 0.0f64;
    for k in 0..(20.0 / dt).round() as u32 {
        let report = servo.tick().copied();
        if report.is_err() && servo.fault().is_some() {
            break;
        }
        serve(&mut servo);
        assert!(rig.actuate(servo.motors_mut(), dt), "plant failed at tick {k}");
        rig.sense(servo.encoders_mut());
        let t = f64::from(k + 1) * dt;
        if t >= 10.0 {
            let x = Kinematics::new(&geometry, &JointTrig::new(&rig.theta()), &Vector3::zeros()).position;
            worst = worst.max((circle.sample(t).position - x).norm());
        }
    }
    (worst, servo.state(), servo.counters().faults)
}

#[test]
fn split_composite_runs_in_the_servo_loop_and_tracks_no_worse_than_the_plain_law() {
    let plain = run(board::adaptation(), |_| {});
    let adaptation = AdaptationConfig::<f32>::composite_prior();
    let composite = CompositeConfig::<f32>::least_squares();
    let config = board::servo_config(RATE_HZ, u32::MAX, ActuationDelay::None).controller;
    let mut background = CompositeBackground::new(&adaptation, &composite, &config).expect("valid");
    let (mut blocks, mut refused) = (0u32, 0u32);
    let split = run(SplitComposite::new(adaptation, composite), |servo| {
        if let Some(block) = servo.take_composite_block() {
            blocks += 1;
            match background.process(&block) {
                Ok(increment) => {
                    servo.apply_composite_increment(&increment).expect("finite");
                }
                Err(_) => refused += 1,
            }
        }
    });
    eprintln!(
        "HIL 10 kHz, max|e| 10–20 s: plain {:.3} mm, split composite {:.3} mm ({blocks} blocks, {refused} refused, \
         {} filter restarts)",
        plain.0 * 1e3,
        split.0 * 1e3,
        background.restarts()
    );
    assert_eq!((plain.1, plain.2), (State::Armed, 0));
    assert_eq!(
        (split.1, split.2),
        (State::Armed, 0),
        "the split law must not trip the supervisor"
    );
    assert_eq!(refused, 0);
    assert_eq!(background.restarts(), 0);
    assert!(blocks >= 19_000, "{blocks} blocks in 20 s");
    assert!(split.0 <= plain.0, "split {} m vs plain {} m", split.0, plain.0);
}
