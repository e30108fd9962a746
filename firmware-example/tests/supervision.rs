//! The servo loop's supervision mechanics on the simulated rig: an event
//! latches its fault at once and its reaction then drives the motors until it ends in the
//! safe state; the brake is engaged in every safe state and released only after the drives
//! are enabled; clearing a fault ends a reaction still holding the arm; a lost encoder during
//! a reaction is Stop0; a supervision that does not fit the loop is refused by name. (What
//! the faults do to the arm is `tests/hil_faults.rs`.)

use controller_core::stability::ActuationDelay;
use controller_core::supervision::{EventKind, ReactionKind};
use controller_core::{Circle, ConfigError, Joint};
use firmware_example::motors::ErrorType;
use firmware_example::sim::{sim_encoders, sim_motors, Rig, SimEncoders, SimMotors, SimPin};
use firmware_example::{
    board, ConfigureError, Fault, Inactive, JointError, MotorCommand, Motors, SampleError, ServoConfig,
    ServoLoop, State, WithBrake,
};
use nalgebra::Vector3;
use std::cell::RefCell;
use std::rc::Rc;

/// What the loop did to the drives and the brake, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Call {
    Enable,
    Disable,
    Brake(bool),
}

/// The rig's drives and brake, logging every enable, disable and brake call.
struct Logged {
    drives: WithBrake<SimMotors, SimPin>,
    log: Rc<RefCell<Vec<Call>>>,
}

impl ErrorType for Logged {
    type Error = <WithBrake<SimMotors, SimPin> as ErrorType>::Error;
}

impl Motors for Logged {
    fn apply(
        &mut self,
        torque: &Vector3<f32>,
        velocity: &Vector3<f32>,
    ) -> Result<[MotorCommand; 3], JointError<Self::Error>> {
        self.drives.apply(torque, velocity)
    }
    fn enable(&mut self) -> Result<(), JointError<Self::Error>> {
        self.log.borrow_mut().push(Call::Enable);
        self.drives.enable()
    }
    fn disable(&mut self) -> Result<(), JointError<Self::Error>> {
        self.log.borrow_mut().push(Call::Disable);
        self.drives.disable()
    }
    fn check_config(&self) -> Result<(), Joint> {
        self.drives.check_config()
    }
    fn set_brake(&mut self, engaged: bool) -> Result<(), JointError<Self::Error>> {
        self.log.borrow_mut().push(Call::Brake(engaged));
        self.drives.set_brake(engaged)
    }
}

type Servo = board::Servo<SimEncoders, Logged, Circle<f32>>;

fn config() -> ServoConfig {
    let mut c = board::servo_config(10_000.0, u32::MAX, ActuationDelay::None);
    // Noise-free encoders: no frozen-reading check (it needs sensor noise).
    c = c.for_noise_free_encoders();
    c
}

fn build(config: ServoConfig) -> (Servo, Rig<f64>, Rc<RefCell<Vec<Call>>>) {
    let log = Rc::new(RefCell::new(Vec::new()));
    let rig = Rig::paper_at(board::HOME).with_brake(300);
    let drives = Logged {
        drives: WithBrake {
            motors: sim_motors(board::motor(), board::PWM_MAX),
            brake: SimPin::default(),
        },
        log: log.clone(),
    };
    let mut servo = ServoLoop::new(
        config,
        board::adaptation(),
        board::null_space(),
        Circle::paper(),
        sim_encoders(board::encoder()),
        drives,
    )
    .expect("valid configuration");
    rig.sense(servo.encoders_mut());
    (servo, rig, log)
}

fn step(servo: &mut Servo, rig: &mut Rig<f64>) -> Result<(), Inactive> {
    let r = servo.tick().map(|_| ());
    let d = &mut servo.motors_mut().drives;
    let engaged = !d.brake.high;
    assert!(rig.actuate_braked(&mut d.motors, engaged, 1e-4));
    rig.sense(servo.encoders_mut());
    r
}

/// Duty 0 and enable low on every drive, brake engaged.
fn safe(servo: &mut Servo) -> bool {
    let d = &mut servo.motors_mut().drives;
    let braked = !d.brake.high;
    let m = &mut d.motors;
    braked
        && [&mut m.0, &mut m.1, &mut m.2]
            .into_iter()
            .all(|d| d.pwm_mut().duty == 0 && !d.pins_mut().1.high)
}

/// A speed limit on θ₂ of 0.05 rad/s: the start (θ₂ swings at up to 2.3 rad/s from φ̂(0) = 0)
/// crosses it within a few ms.
fn over_speed_soon(policy: ReactionKind) -> ServoConfig {
    let mut c = config();
    if let Some(s) = c.supervision.as_mut() {
        s.supervisor.limits.max_speed[1] = 0.05;
        s.reactions.policy.over_speed = policy;
    }
    c
}

#[test]
fn the_brake_is_engaged_in_every_safe_state_and_released_only_after_the_drives_are_enabled() {
    let (mut servo, mut rig, log) = build(config());
    assert_eq!(*log.borrow(), [Call::Disable, Call::Brake(true)]);
    assert!(safe(&mut servo));
    log.borrow_mut().clear();
    servo.arm(Some(board::HOME)).unwrap();
    assert_eq!(*log.borrow(), [Call::Enable, Call::Brake(false)]);
    for _ in 0..100 {
        step(&mut servo, &mut rig).unwrap();
    }
    log.borrow_mut().clear();
    servo.disarm();
    assert_eq!(*log.borrow(), [Call::Disable, Call::Brake(true)]);
    assert!(safe(&mut servo));
    servo.arm(None).unwrap();
    log.borrow_mut().clear();
    servo.trip(Fault::TrackingError { error_um: 1 });
    assert_eq!(*log.borrow(), [Call::Disable, Call::Brake(true)]);
    assert!(safe(&mut servo));
}

#[test]
fn an_event_latches_its_fault_and_its_reaction_drives_the_motors_until_it_ends_braked() {
    let (mut servo, mut rig, log) = build(over_speed_soon(ReactionKind::Stop1));
    servo.arm(Some(board::HOME)).unwrap();
    log.borrow_mut().clear();
    let mut k = 0;
    while servo.state() == State::Armed {
        step(&mut servo, &mut rig).unwrap();
        k += 1;
        assert!(k < 1000, "no event");
    }
    let fault = Fault::OverSpeed { joint: Joint::Second };
    assert_eq!(servo.fault(), Some(fault));
    assert_eq!(fault.code(), 0x0A01);
    let event = servo.last_event().expect("an event");
    assert_eq!((event.kind, event.joint), (EventKind::OverSpeed, Joint::Second));
    assert_eq!((servo.counters().faults, servo.counters().events), (1, 1));
    // Stop1: the drives stay enabled and driven while it decelerates.
    assert!(servo.reacting());
    assert!(!safe(&mut servo));
    let steps = servo.counters().steps;
    let mut ticks = 0;
    while servo.reacting() {
        assert_eq!(step(&mut servo, &mut rig), Err(Inactive::Faulted(fault)));
        ticks += 1;
        assert!(ticks < 30_000, "the stop did not end");
    }
    // The controller did not run meanwhile; the stop ended with the brake, then torque off.
    assert_eq!(servo.counters().steps, steps);
    assert!(safe(&mut servo));
    let calls = log.borrow().clone();
    let engaged = calls
        .iter()
        .position(|c| *c == Call::Brake(true))
        .expect("braked");
    let off = calls.iter().position(|c| *c == Call::Disable).expect("off");
    assert!(engaged < off, "brake at call {engaged}, drives off at call {off}");
    // Held with the drives on while the brake engages (50 ms = 500 ticks).
    assert!(off - engaged >= 500, "{}", off - engaged);
    assert_eq!(servo.fault(), Some(fault));
    // Cleared and armed again: the supervisor starts over.
    assert_eq!(servo.clear_fault(), Some(fault));
    servo.arm(None).unwrap();
    assert!(!servo.reacting());
    step(&mut servo, &mut rig).unwrap();
}

#[test]
fn clearing_a_fault_while_a_stop2_holds_ends_it_in_the_safe_state() {
    let (mut servo, mut rig, _) = build(over_speed_soon(ReactionKind::Stop2));
    servo.arm(Some(board::HOME)).unwrap();
    for _ in 0..20_000 {
        let _ = step(&mut servo, &mut rig);
    }
    // Stop2 holds: still reacting, drives on, no brake.
    assert!(servo.reacting());
    assert!(!safe(&mut servo));
    assert!(servo.clear_fault().is_some());
    assert_eq!(servo.state(), State::Disarmed);
    assert!(!servo.reacting());
    assert!(safe(&mut servo));
}

#[test]
fn an_encoder_lost_during_a_reaction_is_stop0() {
    let (mut servo, mut rig, _) = build(over_speed_soon(ReactionKind::Stop2));
    servo.arm(Some(board::HOME)).unwrap();
    while servo.state() == State::Armed {
        step(&mut servo, &mut rig).unwrap();
    }
    assert!(servo.reacting());
    let n = servo.config().max_consecutive_bad_frames;
    servo.encoders_mut().2.spi_mut().inject.spi_errors = u32::from(n);
    for _ in 0..n {
        let _ = step(&mut servo, &mut rig);
    }
    assert!(matches!(
        servo.fault(),
        Some(Fault::EncoderLost {
            joint: Joint::Third,
            last: SampleError::Communication(_)
        })
    ));
    assert!(!servo.reacting());
    assert!(safe(&mut servo));
}

#[test]
fn a_supervision_that_does_not_fit_the_loop_is_refused_by_name() {
    let refused = |change: &dyn Fn(&mut firmware_example::Supervision)| {
        let mut c = config();
        if let Some(s) = c.supervision.as_mut() {
            change(s);
        }
        let log = Rc::new(RefCell::new(Vec::new()));
        let drives = Logged {
            drives: WithBrake {
                motors: sim_motors(board::motor(), board::PWM_MAX),
                brake: SimPin::default(),
            },
            log,
        };
        match ServoLoop::new(
            c,
            board::adaptation(),
            board::null_space(),
            Circle::paper(),
            sim_encoders(board::encoder()),
            drives,
        ) {
            Err(ConfigureError::Supervision(e)) => e,
            Err(other) => panic!("refused for another reason: {other:?}"),
            Ok(_) => panic!("accepted"),
        }
    };
    assert_eq!(
        refused(&|s| s.supervisor.observer.sample_period = 1e-3),
        ConfigError::Inconsistent("supervisor.observer.sample_period")
    );
    assert_eq!(
        refused(&|s| s.reactions.sample_period = 1e-3),
        ConfigError::Inconsistent("reactions.sample_period")
    );
    assert_eq!(
        refused(&|s| s.reactions.torque_limit[1] = 200.0),
        ConfigError::Inconsistent("reactions.torque_limit")
    );
    assert_eq!(
        refused(&|s| s.velocity_bandwidth = 9000.0),
        ConfigError::Inconsistent("supervision.velocity_bandwidth")
    );
    assert_eq!(
        refused(&|s| s.model[4] = f32::NAN),
        ConfigError::NotFinite("supervision.model")
    );
    assert_eq!(
        refused(&|s| s.supervisor.residual.threshold[2] = 0.0),
        ConfigError::NotPositive("residual.threshold")
    );
}
