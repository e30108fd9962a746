//! The servo loop's fault handling and start-up gate, on the simulated rig: dropped frames
//! are held, N in a row latch a fault, deadline and controller errors latch, outputs go safe,
//! faults are read and cleared, and arming is refused when the rate is too slow.

use controller_core::plant::Plant;
use controller_core::stability::{ActuationDelay, JointRange};
use controller_core::{Circle, DesiredSample, Input, Joint, StepError, Trajectory};
use firmware_example::board;
use firmware_example::sim::{
    sim_encoders, sim_motors, Rig, SimEncoder, SimEncoders, SimMotors, SimPin, SimPwm,
};
use firmware_example::{
    ArmError, As5047, ConfigureError, Fault, Inactive, JointError, Motor, Motors, OutputKind, SampleError,
    ServoConfig, ServoLoop, SpiFault, StallCheck, State,
};
use nalgebra::{Vector2, Vector3};

type Servo<R> = board::Servo<SimEncoders, SimMotors, R>;

fn rig() -> Rig<f64> {
    Rig::at_rest(
        Plant::<f64>::paper(),
        Vector3::from(board::HOME.map(f64::from)),
        [0.1, 0.2, 0.3],
        1,
    )
}

/// The servo loop on simulated encoders and motors, with the paper's sub-task θ₂ → 1.
fn construct<R: Trajectory<f32>>(
    config: ServoConfig,
    trajectory: R,
) -> Result<Servo<R>, firmware_example::ConfigureError> {
    ServoLoop::new(
        config,
        board::adaptation(),
        board::null_space(),
        trajectory,
        sim_encoders(board::encoder()),
        sim_motors(board::motor(), board::PWM_MAX),
    )
}

fn build<R: Trajectory<f32>>(config: ServoConfig, trajectory: R) -> (Servo<R>, Rig<f64>) {
    let rig = rig();
    let mut servo = construct(config, trajectory).unwrap();
    rig.sense(servo.encoders_mut());
    (servo, rig)
}

fn armed() -> (Servo<Circle<f32>>, Rig<f64>) {
    let (mut s, r) = build(
        board::servo_config(10_000.0, 1000, ActuationDelay::None),
        Circle::paper(),
    );
    s.arm(Some(board::HOME)).unwrap();
    (s, r)
}

fn step<R: Trajectory<f32>>(
    servo: &mut Servo<R>,
    rig: &mut Rig<f64>,
) -> Result<firmware_example::TickReport, Inactive> {
    let r = servo.tick().copied();
    assert!(rig.actuate(servo.motors_mut(), 1e-4));
    rig.sense(servo.encoders_mut());
    r
}

fn outputs_safe<R: Trajectory<f32>>(servo: &mut Servo<R>) -> bool {
    let m = servo.motors_mut();
    [&mut m.0, &mut m.1, &mut m.2].into_iter().all(|d| {
        let duty = d.pwm_mut().duty;
        let (_, en) = d.pins_mut();
        duty == 0 && !en.high
    })
}

#[test]
fn a_bad_frame_is_dropped_and_the_last_good_angle_held() {
    let (mut servo, mut rig) = armed();
    for _ in 0..100 {
        step(&mut servo, &mut rig).unwrap();
    }
    let before = step(&mut servo, &mut rig).unwrap().theta;
    servo.encoders_mut().0.spi_mut().inject.bad_parity = 1;
    servo.encoders_mut().1.spi_mut().inject.error_flag = 1;
    servo.encoders_mut().2.spi_mut().inject.spi_errors = 1;
    let r = step(&mut servo, &mut rig).unwrap();
    assert_eq!(r.dropped, 0b111);
    assert_eq!(r.theta, before);
    assert_eq!(servo.counters().dropped_frames, 3);
    let r = step(&mut servo, &mut rig).unwrap();
    assert_eq!(r.dropped, 0);
    assert_eq!(servo.state(), State::Armed);
    assert!(r.commands.iter().any(|c| c.compare > 0));
}

#[test]
fn consecutive_bad_frames_latch_a_fault_and_make_the_outputs_safe() {
    let (mut servo, mut rig) = armed();
    for _ in 0..50 {
        step(&mut servo, &mut rig).unwrap();
    }
    assert!(!outputs_safe(&mut servo));
    let n = servo.config().max_consecutive_bad_frames;
    servo.encoders_mut().1.spi_mut().inject.spi_errors = u32::from(n);
    for _ in 1..n {
        step(&mut servo, &mut rig).unwrap();
    }
    let expected = Fault::EncoderLost {
        joint: Joint::Second,
        last: SampleError::Communication(SpiFault::Other),
    };
    assert_eq!(
        step(&mut servo, &mut rig).unwrap_err(),
        Inactive::Faulted(expected)
    );
    assert_eq!(servo.fault(), Some(expected));
    assert_eq!(expected.code(), 0x0101);
    assert!(outputs_safe(&mut servo));
    assert_eq!(servo.tick().unwrap_err(), Inactive::Faulted(expected));
    assert_eq!(servo.arm(None), Err(ArmError::Faulted(expected)));
    assert_eq!(servo.clear_fault(), Some(expected));
    assert_eq!(servo.state(), State::Disarmed);
    assert_eq!(servo.tick().unwrap_err(), Inactive::Disarmed);
    servo.arm(None).unwrap();
    step(&mut servo, &mut rig).unwrap();
    assert_eq!(servo.counters().faults, 1);
}

#[test]
fn a_missed_deadline_latches_a_fault() {
    let (mut servo, mut rig) = armed();
    let mut clock = 0u32;
    let mut cost = 400u32;
    for _ in 0..10 {
        servo
            .tick_timed(|| {
                clock = clock.wrapping_add(cost);
                clock
            })
            .unwrap();
        rig.actuate(servo.motors_mut(), 1e-4);
        rig.sense(servo.encoders_mut());
    }
    assert_eq!((servo.timer().last, servo.timer().max), (400, 400));
    cost = 1001;
    let r = servo.tick_timed(|| {
        clock = clock.wrapping_add(cost);
        clock
    });
    let f = Fault::DeadlineMissed {
        duration: 1001,
        deadline: 1000,
    };
    assert_eq!(r.unwrap_err(), Inactive::Faulted(f));
    assert_eq!(servo.timer().max, 1001);
    assert!(outputs_safe(&mut servo));
}

/// A trajectory that goes bad at t ≥ 5 ms.
struct Broken;
impl Trajectory<f32> for Broken {
    fn sample(&self, t: f32) -> DesiredSample<f32> {
        let p = if t >= 0.005 { f32::NAN } else { 0.5 };
        DesiredSample::hold(Vector2::new(p, 0.5))
    }
}

#[test]
fn a_controller_error_latches_a_fault() {
    let (mut servo, mut rig) = build(board::servo_config(10_000.0, 1000, ActuationDelay::None), Broken);
    servo.arm(Some(board::HOME)).unwrap();
    for _ in 0..50 {
        step(&mut servo, &mut rig).unwrap();
    }
    let f = Fault::Controller(StepError::NonFinite(Input::DesiredPosition));
    assert_eq!(step(&mut servo, &mut rig).unwrap_err(), Inactive::Faulted(f));
    assert_eq!(f.code(), 0x0301);
    assert!(outputs_safe(&mut servo));
}

#[test]
fn arming_is_refused_when_the_rate_is_too_slow_for_the_gains() {
    // Over the whole joint space λ_min(M) ≈ 1.5e-3 kg·m²: 10 kHz passes, 2 kHz does not.
    let (mut servo, _) = build(
        board::servo_config(2_000.0, 1000, ActuationDelay::None),
        Circle::paper(),
    );
    match servo.arm(Some(board::HOME)) {
        Err(ArmError::Unstable(r)) => {
            assert!(!r.stable && r.loop_gain > 2.0 / 1.25);
            assert!(r.max_stable_period < 5e-4 && r.max_stable_period > 1e-4, "{r:?}");
        }
        other => panic!("armed at 2 kHz over the full joint range: {other:?}"),
    }
    assert_eq!(servo.state(), State::Disarmed);
    // Restricted to where the arm is once the sub-task holds θ₂ ≈ 1 rad and the circle
    // sweeps θ₃ ≈ 0.75..1.47 rad (measured in the HIL run; λ_min(M) ≈ 7e-3 kg·m² there),
    // 2 kHz passes and 1 kHz still fails — the notes' finding.
    let near_circle = JointRange {
        theta2: [0.9, 1.1],
        theta3: [0.7, 1.5],
    };
    let mut config = board::servo_config(2_000.0, 1000, ActuationDelay::None);
    config.stability.range = near_circle;
    let (mut servo, _) = build(config, Circle::paper());
    let r = servo.arm(Some(board::HOME));
    assert!(r.is_ok(), "{r:?}");
    let mut config = board::servo_config(1_000.0, 1000, ActuationDelay::None);
    config.stability.range = near_circle;
    let (mut servo, _) = build(config, Circle::paper());
    assert!(matches!(servo.arm(Some(board::HOME)), Err(ArmError::Unstable(_))));
    // A one-sample actuation delay halves the bound: 10 kHz over the whole space fails.
    let (mut servo, _) = build(
        board::servo_config(10_000.0, 1000, ActuationDelay::OneSample),
        Circle::paper(),
    );
    assert!(matches!(servo.arm(Some(board::HOME)), Err(ArmError::Unstable(_))));
}

#[test]
fn arming_is_refused_without_a_good_encoder_sample() {
    let (mut servo, _) = build(
        board::servo_config(10_000.0, 1000, ActuationDelay::None),
        Circle::paper(),
    );
    servo.encoders_mut().2.spi_mut().inject.bad_parity = 1000;
    assert_eq!(
        servo.arm(None),
        Err(ArmError::Encoder {
            joint: Joint::Third,
            last: SampleError::Parity
        })
    );
    assert!(outputs_safe(&mut servo));
}

#[test]
fn limits_are_validated_at_construction() {
    for f in [
        |c: &mut ServoConfig| c.max_consecutive_bad_frames = 0,
        |c: &mut ServoConfig| c.deadline = 0,
        |c: &mut ServoConfig| c.max_task_error = 0.0,
        |c: &mut ServoConfig| c.max_task_error = f32::NAN,
        |c: &mut ServoConfig| c.max_joint_speed = 0.0,
        |c: &mut ServoConfig| c.max_joint_speed = f32::NAN,
        |c: &mut ServoConfig| {
            c.stall = Some(StallCheck {
                speed: -1.0,
                ticks: 10,
            })
        },
        |c: &mut ServoConfig| c.stall = Some(StallCheck { speed: 0.1, ticks: 0 }),
    ] {
        let mut config = board::servo_config(10_000.0, 1000, ActuationDelay::None);
        f(&mut config);
        let r = construct(config, Circle::paper());
        assert_eq!(r.err(), Some(firmware_example::ConfigureError::Limits));
    }
    // The observer must fit the rate: b·T_s ≤ 0.5.
    let mut config = board::servo_config(10_000.0, 1000, ActuationDelay::None);
    config.velocity_bandwidth = 6000.0;
    let r = construct(config, Circle::paper());
    assert!(matches!(
        r.err(),
        Some(firmware_example::ConfigureError::Velocity(_))
    ));
}

#[test]
fn an_invalid_drive_or_encoder_is_refused_and_named_by_its_joint() {
    let config = || board::servo_config(10_000.0, 1000, ActuationDelay::None);
    // A torque constant of 0 would turn every torque into an infinite current.
    let mut dead = board::motor();
    dead.torque_constant = 0.0;
    let mut motors = sim_motors(board::motor(), board::PWM_MAX);
    motors.1 = Motor::new(
        SimPwm::new(board::PWM_MAX),
        SimPin::default(),
        SimPin::default(),
        dead,
    );
    let r = ServoLoop::new(
        config(),
        board::adaptation(),
        board::null_space(),
        Circle::paper(),
        sim_encoders(board::encoder()),
        motors,
    );
    assert_eq!(r.err(), Some(ConfigureError::Motor(Joint::Second)));
    let mut encoders = sim_encoders(board::encoder());
    let mut bad = board::encoder();
    bad.direction = 0.5;
    encoders.2 = As5047::new(SimEncoder::new(), bad);
    let r = ServoLoop::new(
        config(),
        board::adaptation(),
        board::null_space(),
        Circle::paper(),
        encoders,
        sim_motors(board::motor(), board::PWM_MAX),
    );
    assert_eq!(r.err(), Some(ConfigureError::Encoder(Joint::Third)));
}

/// Drives whose joint-2 enable pin cannot be written.
struct BrokenEnable;

impl firmware_example::motors::ErrorType for BrokenEnable {
    type Error = OutputKind;
}

impl Motors for BrokenEnable {
    fn apply(
        &mut self,
        _: &Vector3<f32>,
        _: &Vector3<f32>,
    ) -> Result<[firmware_example::MotorCommand; 3], JointError<OutputKind>> {
        Ok(Default::default())
    }
    fn enable(&mut self) -> Result<(), JointError<OutputKind>> {
        Ok(())
    }
    fn disable(&mut self) -> Result<(), JointError<OutputKind>> {
        Err(JointError {
            joint: Joint::Second,
            error: OutputKind::Enable,
        })
    }
    fn check_config(&self) -> Result<(), Joint> {
        Ok(())
    }
}

#[test]
fn a_failure_to_reach_the_safe_state_when_the_loop_is_built_is_reported() {
    let r = ServoLoop::new(
        board::servo_config(10_000.0, 1000, ActuationDelay::None),
        board::adaptation(),
        board::null_space(),
        Circle::paper(),
        sim_encoders(board::encoder()),
        BrokenEnable,
    );
    assert_eq!(
        r.err(),
        Some(ConfigureError::SafeState {
            joint: Joint::Second,
            output: OutputKind::Enable
        })
    );
}
