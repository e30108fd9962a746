//! Identification of the arm's φ: exciting trajectories (`host-sim excite`),
//! batch least squares from a logged CSV (`host-sim identify`), and the measured chain of
//! both against the simulated arm (`host-sim identification`).
//!
//! | file | job |
//! |---|---|
//! | [`scenario_keys`] | the scenario keys this adds (`[composite]`, the Fourier trajectory) and their checks |
//! | [`log`] | reads a run's CSV (host-sim's schema, the firmware recorder's too) |
//! | [`excite`] | designs the Fourier coefficients for the condition number, within limits |
//! | [`batch`] | weighted, outlier-robust least squares on the filtered regressor |
//! | [`params_file`] | writes the lumped parameter TOML `host-sim model` and scenarios read |
//! | [`report`] | runs excitation → identification → validation and writes the results |
//! | [`commands`] | the three subcommands' front ends (arguments in, text out) |

pub mod batch;
pub mod commands;
pub mod excite;
pub mod log;
pub mod params_file;
pub mod report;
pub mod scenario_keys;

pub use scenario_keys::{refuse_unwired, validate_scenario_keys, CompositeSpec};
