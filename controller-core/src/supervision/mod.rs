//! Supervision: detect collisions and sensor faults from the model, and stop the
//! arm in a defined way.
//!
//! | job | where |
//! |---|---|
//! | residual r_o ≈ τ_ext: the generalized-momentum observer | [`observer`] |
//! | thresholds, debounce, arming, limits | [`config`] |
//! | per tick: residual → events naming a joint | [`supervisor`] |
//! | what a residual change means (collision, load, sensor) | [`classify`] |
//! | the events | [`event`] |
//! | reactions: Stop0, Stop1/Stop2, the collision reflex | [`reaction`] |

pub mod classify;
pub mod config;
pub mod event;
pub mod observer;
pub mod reaction;
pub mod supervisor;

pub use config::{LimitConfig, ResidualConfig, SupervisorConfig};
pub use event::{Event, EventKind, SensorFault};
pub use observer::{MomentumObserver, ObserverConfig};
pub use reaction::{Command, ReactionConfig, ReactionInput, ReactionKind, ReactionPolicy, Reactions};
pub use supervisor::{Supervisor, TickInput, TickOutput};
