//! The subcommands of the `host-sim` binary, one per file: each runs what it is asked, prints a
//! summary and writes its files. The CLI's arguments are in `main.rs`.
//!
//! | command | file |
//! |---|---|
//! | `paper` | [`paper`] |
//! | `robustness` | [`robustness`] |
//! | `run` | [`run`] |
//! | `faults` | [`faults`] |
//! | `list`, `show` | [`catalog`] |
//! | `stability` | [`stability`] |
//! | `sweep` | [`sweep`] |
//! | `bench` | [`bench`](mod@bench) |
//! | `model` | [`model`] |

pub mod bench;
pub mod catalog;
pub mod faults;
pub mod model;
pub mod paper;
pub mod robustness;
pub mod run;
pub mod stability;
pub mod sweep;
