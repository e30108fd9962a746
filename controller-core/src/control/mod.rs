//! The control laws: configuration, the pure law, and the stateful per-tick controller.

pub mod config;
pub mod controller;
pub mod law;
