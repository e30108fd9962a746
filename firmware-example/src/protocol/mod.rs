//! The host protocol: commands and telemetry over a UART byte stream (PROTOCOL.md).
//!
//! | module | what | runs in |
//! |---|---|---|
//! | [`messages`] | the messages (postcard, shared with the host tool) | both ends |
//! | [`frame`] | `COBS(seq ‖ message ‖ CRC-32C) 0x00`, a bounded byte-by-byte decoder | both ends |
//! | [`handler`] | checks commands and applies them to the servo loop between ticks | command task |
//! | [`plan`] | the commanded trajectory: C² blend, then circle or hold; its checks | built in the command task, sampled by the tick |
//! | [`telemetry`] | the tick's decimated sample, and its encoder | tick / command task |

pub mod frame;
pub mod handler;
pub mod messages;
pub mod plan;
pub mod telemetry;

pub use handler::{CommandHandler, Direct, Exclusive, FromSpec, HandlerConfig, Link, Servo};
pub use messages::{Request, Response, Settings, Telemetry, Uplink};
pub use plan::{Plan, PlanLimits};
pub use telemetry::{TelemetryControl, TelemetrySender, TelemetryTap};
