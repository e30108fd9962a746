//! The bench firmware: runs every measured function at every benchmark state between two
//! reads of a cycle/tick counter and inside a painted stack window, and prints raw
//! readings over semihosting for `cargo xtask bench` to convert, validate and report.
//!
//! On the host this binary only says how to build it (the firmware is target-only).
#![cfg_attr(target_os = "none", no_std, no_main)]

#[cfg(target_os = "none")]
mod firmware;

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!(
        "cortex-m-bench is firmware: `cargo xtask bench` builds it for thumbv7em-none-eabihf and runs it on QEMU"
    );
}
