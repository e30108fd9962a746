//! The adaptive task-space controller as a servo loop over embedded-hal 1.0.
//!
//! | module | what |
//! |---|---|
//! | [`as5047`] | AS5047P-style 14-bit SPI encoder: parity, error flag, turn counting, gear, zero |
//! | [`velocity`] | tracking observer for θ̇ (bandwidth a parameter) |
//! | [`motor`] | torque → current → duty on `SetDutyCycle` + direction/enable pins |
//! | [`servo`] | the loop: sample, estimate, step, write; faults; deadline; start-up gate |
//! | [`fault`] | latched fault codes and refusal reasons |
//! | [`timing`] | last/max step duration (ODrive-style task timer) |
//! | [`board`] | the example rig's numbers |
//! | [`sim`] | plant model and fake encoder/PWM/pins for HIL on the host and on QEMU |
//! | [`protocol`] | commands and telemetry over a UART: messages, frames, handler, plans (PROTOCOL.md) |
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

pub mod as5047;
pub mod board;
pub mod fault;
pub mod motor;
pub mod protocol;
pub mod servo;
pub mod sim;
pub mod storage;
pub mod timing;
pub mod velocity;

pub use as5047::{As5047, EncoderConfig, ReadMode};
pub use fault::{ArmError, ConfigureError, Fault, SampleError, SpiFault};
pub use motor::{Motor, MotorCommand, MotorConfig};
pub use servo::{
    Counters, Encoders, Inactive, Motors, ServoConfig, ServoLoop, StabilityGate, StallCheck, State,
    TickReport,
};
pub use timing::TaskTimer;
pub use velocity::TrackingObserver;
