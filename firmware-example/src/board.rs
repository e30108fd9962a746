//! The example rig: the arm of `arm.toml` (read at build time into [`ARM`]) driven by three
//! geared DC motors on sign–magnitude H-bridges with motor-side AS5047P encoders. One place
//! for its numbers, shared by the QEMU binary, the STM32F405 binary and the host tests; the
//! `*_for` functions build the same from another [`ArmConfig`] (a stored one).

use crate::arm::ArmConfig;
use crate::as5047::EncoderConfig;
use crate::motor::MotorConfig;
use crate::servo::{ServoConfig, ServoLoop, StabilityGate, StallCheck};
use crate::supervision::Supervision;
use controller_core::stability::{ActuationDelay, JointRange};
use controller_core::supervision::{ReactionConfig, SupervisorConfig};
use controller_core::{
    AdaptationConfig, Adaptive, AnySubTask, Asymptotic, Circle, ControllerConfig, JointSelector, JointTarget,
    ParameterVector,
};

// `ARM`, the arm of `arm.toml` (or of the file FIRMWARE_ARM_CONFIG named at build time), and
// `SubTaskJoint`, its sub-task's joint as a type (`controller_core::joint::Second` for the
// paper's), so that the law's selections of that joint's column are constants.
include!(concat!(env!("OUT_DIR"), "/arm.rs"));

/// The sub-task y_s = θ_joint − target of [`ARM`] under law (23), its joint fixed at build time.
pub type NullSpaceLaw = Asymptotic<JointTarget<f32, SubTaskJoint>>;

/// The servo loop of this rig: the adaptive law (34)–(35) with [`NullSpaceLaw`].
pub type Servo<E, M, R> = ServoLoop<E, M, Adaptive<f32>, NullSpaceLaw, R>;

/// Motor turns per joint turn (all joints).
pub const GEAR_RATIO: f32 = ARM.drive.gear_ratio;

/// θ at power-up, where the rig is homed, rad.
pub const HOME: [f32; 3] = ARM.home;

/// Full-scale compare value of the PWM timers (STM32F405 at 168 MHz, centre-aligned 20 kHz).
pub const PWM_MAX: u16 = 4200;

/// Every joint's drive.
pub fn motor() -> MotorConfig {
    ARM.drive
}

/// The motor-side encoder of every joint.
pub fn encoder() -> EncoderConfig {
    encoder_for(&ARM)
}

/// The motor-side encoder of every joint of `arm`.
pub fn encoder_for(arm: &ArmConfig) -> EncoderConfig {
    EncoderConfig::motor_side(arm.drive.gear_ratio)
}

/// The desired path.
pub fn trajectory() -> Circle<f32> {
    ARM.trajectory
}

/// The sub-task, as a value.
pub fn subtask() -> AnySubTask<f32> {
    AnySubTask::JointTarget(ARM.subtask)
}

/// The adaptation (35) of [`ARM`]: its Γ, φ̂(0) = 0.
pub fn adaptation() -> Adaptive<f32> {
    adaptation_for(&ARM)
}

/// The adaptation (35) of `arm`: its Γ, φ̂(0) = 0.
pub fn adaptation_for(arm: &ArmConfig) -> Adaptive<f32> {
    Adaptive::new(AdaptationConfig {
        gamma: ParameterVector::from(arm.adaptation_gains),
        ..AdaptationConfig::paper()
    })
}

/// The null-space law (23) with [`ARM`]'s sub-task.
pub fn null_space() -> NullSpaceLaw {
    Asymptotic(JointTarget {
        joint: SubTaskJoint::default(),
        target: ARM.subtask.target,
    })
}

/// The null-space law (23) with `arm`'s sub-task target; the joint is [`SubTaskJoint`], fixed
/// when the firmware was built (`None` if `arm` names another joint).
pub fn null_space_for(arm: &ArmConfig) -> Option<NullSpaceLaw> {
    let joint = SubTaskJoint::default();
    (joint.joint() == arm.subtask.joint).then_some(Asymptotic(JointTarget {
        joint,
        target: arm.subtask.target,
    }))
}

/// The servo loop of [`ARM`] at `rate_hz`; `deadline` in counts of the board's cycle counter.
pub fn servo_config(rate_hz: f32, deadline: u32, delay: ActuationDelay) -> ServoConfig {
    servo_config_for(&ARM, rate_hz, deadline, delay)
}

/// The adaptive controller (34)–(35) with the sub-task law (23) for `arm` at `rate_hz`,
/// torque limited to what the drives deliver, gated by the sampled-data check over the whole
/// joint space; `deadline` in counts of the board's cycle counter.
pub fn servo_config_for(arm: &ArmConfig, rate_hz: f32, deadline: u32, delay: ActuationDelay) -> ServoConfig {
    let mut controller = ControllerConfig::<f32>::paper(1.0 / rate_hz);
    controller.geometry = arm.geometry;
    controller.gains = arm.gains;
    let m = arm.drive;
    controller.torque_limit = [m.max_joint_torque(); 3];
    let l = arm.limits;
    ServoConfig {
        controller,
        stability: StabilityGate {
            nominal: arm.parameters,
            range: JointRange::full(),
            delay,
            margin: 1.25,
        },
        velocity_bandwidth: 0.25 * rate_hz,
        max_consecutive_bad_frames: l.max_consecutive_bad_frames,
        deadline,
        max_task_error: l.max_task_error,
        // Twice the drive's no-load speed V/(k_e N) = 8 rad/s: 1.6 mrad (125 encoder
        // counts) per 10 kHz tick; encoder noise is a few counts.
        max_joint_speed: 2.0 * m.bus_voltage / (m.torque_constant * m.gear_ratio),
        // At the torque limit and slower than the stall speed for the stall time: blocked or
        // a stuck encoder (the circle never saturates the drives after its start).
        stall: Some(StallCheck {
            speed: l.stall_speed,
            ticks: (l.stall_time * rate_hz) as u32,
        }),
        supervision: Some(supervision_for(arm, rate_hz)),
    }
}

/// The supervision of `arm` at `rate_hz`: the supervisor and reactions the paper's arm was
/// tuned with (`SupervisorConfig::paper`, `ReactionConfig::paper`: observer gain, filters,
/// limits, stops) on `arm`'s geometry, with `arm`'s nominal parameters as the identified
/// model, the reactions' torque limited to what the drives give, and two numbers measured on
/// this rig (14-bit encoders behind 30:1 with ±5 counts of noise, `tests/hil_faults.rs`):
/// - the supervisor's velocity estimate at rate/10 (1000 rad/s at 10 kHz): the controller's
///   rate/4 estimate passes so much encoder noise that joint 1's residual reaches 0.91 N·m
///   unprovoked; rate/20 halves what is left but lags so much after a torque loss on joint 1
///   that the change shows on joint 3 too and is read as a collision;
/// - thresholds of 1.5, 0.6, 0.3 N·m instead of 1.0, 0.6, 0.2: joint 1's quiet residual is
///   0.51 N·m at 1000 rad/s (a margin of 3), and stepping the sub-task target by 0.08 rad
///   while armed (the protocol allows it) jolts joint 3 enough for its residual change to
///   reach 0.20 N·m (and joint 2's to 0.54 N·m, a margin of 1.1; measured once by hand).
///
/// PORTING.md, section 3.5, says how to choose these numbers for another arm.
pub fn supervision_for(arm: &ArmConfig, rate_hz: f32) -> Supervision {
    let t = 1.0 / rate_hz;
    let mut supervisor = SupervisorConfig::paper(t);
    supervisor.geometry = arm.geometry;
    supervisor.residual.threshold = [1.5, 0.6, 0.3];
    let mut reactions = ReactionConfig::paper(t);
    reactions.geometry = arm.geometry;
    reactions.torque_limit = [arm.drive.max_joint_torque(); 3];
    Supervision {
        supervisor,
        reactions,
        model: arm.parameters.to_vector(),
        velocity_bandwidth: 0.1 * rate_hz,
        stop0_on_torque_mismatch: true,
    }
}
