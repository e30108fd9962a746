//! The adaptive task-space controller as a servo loop over embedded-hal 1.0.
//!
//! | module | what |
//! |---|---|
//! | [`as5047`] | AS5047P-style 14-bit SPI encoder: parity, error flag, turn counting, gear, zero |
//! | [`velocity`] | tracking observer for θ̇ (bandwidth a parameter) |
//! | [`motor`] | torque → current → duty on `SetDutyCycle` + direction/enable pins |
//! | [`encoders`], [`motors`] | the two traits the loop drives hardware through (embedded-hal error pattern) |
//! | [`servo`] | the loop: sample, estimate, step, write, supervise; faults; deadline; start-up gate |
//! | [`supervision`] | the supervisor and its reactions in the loop; which fault each event latches |
//! | [`fault`] | latched fault codes and refusal reasons |
//! | [`timing`] | last/max step duration (ODrive-style task timer) |
//! | [`arm`] | one configuration of the arm (geometry, parameters, gains, sub-task, trajectory, drive, limits) |
//! | [`board`] | the example rig: [`board::ARM`] read from `arm.toml` at build time, and the loop's configuration from it |
//! | [`pose`] | a joint pose on the path (to start a simulated arm at any clock time) |
//! | `runtime` | (MCU builds) the shared panic → HardFault path of the board binaries |
//! | `sim` | test doubles (feature `sim`): the simulated rig and fake encoder/PWM/pins for HIL on the host and on QEMU |
//! | [`protocol`] | commands and telemetry over a UART: messages, frames, handler, plans (PROTOCOL.md) |
//! | [`link`] | the board's end of the host link: byte and sample queues, the command task's work |
//! | [`storage`] | settings and φ̂ in NOR flash (sequential-storage), versioned and checksummed |
//!
//! See `PORTING.md` for putting it on a board.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![warn(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod arm;
pub mod as5047;
pub mod board;
pub mod encoders;
pub mod fault;
pub mod link;
pub mod motor;
pub mod motors;
pub mod pose;
pub mod protocol;
#[cfg(all(feature = "rt", target_os = "none"))]
pub mod runtime;
pub mod servo;
#[cfg(feature = "sim")]
pub mod sim;
pub mod storage;
pub mod supervision;
pub mod timing;
pub mod velocity;

pub use as5047::{As5047, EncoderConfig, ReadMode};
pub use encoders::Encoders;
pub use fault::{ArmError, ConfigureError, Fault, SampleError, SpiFault};
pub use motor::{Motor, MotorCommand, MotorConfig};
pub use motors::{BrakedError, JointError, Motors, OutputKind, WithBrake};
pub use servo::{
    Counters, Inactive, ServoConfig, ServoLoop, StabilityGate, StallCheck, State, Status, TickReport,
};
pub use supervision::Supervision;
pub use timing::TaskTimer;
pub use velocity::TrackingObserver;
