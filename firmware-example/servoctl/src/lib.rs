//! The host side of the servo firmware's protocol (PROTOCOL.md): a client that sends
//! commands and collects telemetry over any byte stream (a serial port, or TCP to the
//! emulator), a recorder that writes telemetry in host-sim's CSV schema, the live status
//! view, and a board simulated on this computer behind a TCP socket.
//!
//! | module | what |
//! |---|---|
//! | [`client`] | requests with sequence numbers, retries, replies; telemetry queue |
//! | [`transport`] | serial port or TCP, as one `Read + Write` |
//! | [`record`] | telemetry → CSV with host-sim's columns |
//! | [`view`] | the status as text |
//! | [`emulator`] | the firmware's handler and `ServoLoop` on the simulated rig, served over TCP |
//! | [`excite`] | a scenario's `[trajectory.fourier]` (`host-sim excite`) as the board's trajectory |

pub mod client;
pub mod emulator;
pub mod excite;
pub mod record;
pub mod transport;
pub mod view;

pub use client::{Client, ClientError};
