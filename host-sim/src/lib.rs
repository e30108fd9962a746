//! host-sim: closed-loop simulation of controller-core's task-space controllers against a
//! model of the 3R arm — the paper's Section V and beyond.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod commands;
pub mod fault_matrix;
pub mod faults;
pub mod identification;
pub mod model;
pub mod ode;
pub mod output;
pub mod plant;
pub mod plots;
pub mod robustness;
pub mod runner;
pub mod scenario;
pub mod sim;
pub mod stability;
pub mod supervision;
pub mod sweep;
