//! The example rig: the paper's arm driven by three geared DC motors on sign–magnitude
//! H-bridges with motor-side AS5047P encoders. One place for its numbers, shared by the
//! QEMU binary, the STM32F405 binary and the host hardware-in-the-loop test.

use crate::as5047::EncoderConfig;
use crate::motor::MotorConfig;
use crate::servo::{ServoConfig, StabilityGate, StallCheck};
use controller_core::stability::{ActuationDelay, JointRange};
use controller_core::{Circle, ControllerConfig, DynamicParameters};

/// Motor turns per joint turn (all joints).
pub const GEAR_RATIO: f32 = 30.0;

/// θ(0) of the paper's simulation, where the rig is homed, rad.
pub const HOME: [f32; 3] = [0.1, 0.5, 1.5];

/// Full-scale compare value of the PWM timers (STM32F405 at 168 MHz, centre-aligned 20 kHz).
pub const PWM_MAX: u16 = 4200;

/// A 24 V drive with a 0.1 N·m/A, 0.5 Ω motor behind [`GEAR_RATIO`]: 30 A gives 90 N·m at
/// the joint, which the voltage allows up to |θ̇| ≈ 3 rad/s.
pub fn motor() -> MotorConfig {
    MotorConfig {
        torque_constant: 0.1,
        gear_ratio: GEAR_RATIO,
        winding_resistance: 0.5,
        bus_voltage: 24.0,
        current_limit: 30.0,
        max_duty: 0.95,
        direction: 1.0,
        back_emf_compensation: true,
    }
}

/// The motor-side encoder of every joint.
pub fn encoder() -> EncoderConfig {
    EncoderConfig::motor_side(GEAR_RATIO)
}

/// The paper's adaptive controller with the sub-task θ₂ → 1 rad at `rate_hz`, torque
/// limited to what the drives deliver, gated by the sampled-data check over the whole
/// joint space; `deadline` in counts of the board's cycle counter.
pub fn servo_config(rate_hz: f32, deadline: u32, delay: ActuationDelay) -> ServoConfig {
    let mut controller = ControllerConfig::<f32>::paper_adaptive(1.0 / rate_hz);
    let m = motor();
    controller.torque_limit = [m.max_joint_torque(); 3];
    ServoConfig {
        controller,
        stability: StabilityGate {
            nominal: DynamicParameters::paper(),
            range: JointRange::full(),
            delay,
            margin: 1.25,
        },
        velocity_bandwidth: 0.25 * rate_hz,
        max_consecutive_bad_frames: 5,
        deadline,
        // The paper's start is 4.4 cm off the circle; 10 cm means the arm is not following.
        max_task_error: 0.10,
        // Twice the drive's no-load speed V/(k_e N) = 8 rad/s: 1.6 mrad (125 encoder
        // counts) per 10 kHz tick; encoder noise is a few counts.
        max_joint_speed: 2.0 * m.bus_voltage / (m.torque_constant * m.gear_ratio),
        // At the torque limit and slower than 0.1 rad/s for 100 ms: blocked or a stuck
        // encoder (the circle never saturates the drives after its start).
        stall: Some(StallCheck {
            speed: 0.1,
            ticks: (0.1 * rate_hz) as u32,
        }),
    }
}

/// The desired path: the paper's circle.
pub fn trajectory() -> Circle<f32> {
    Circle::paper()
}
