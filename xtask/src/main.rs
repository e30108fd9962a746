//! The project's task runner (the cargo-xtask pattern): `cargo xtask <task>`.
//!
//! - `test`  — every check of the project (the README's test command; CI runs it)
//! - `qemu`  — the firmware's closed loop on an emulated Cortex-M4F
//! - `bench` — exact instruction counts on emulated Cortex-M4F/M7, cycle estimates, host benchmarks
//! - `readme` — runs the measuring commands and rewrites the generated sections of the docs
//!
//! Each task does its own set-up on a fresh machine (rustup target, qemu-system-arm, …).

mod bench;
mod emulator;
mod generated;
mod qemu;
mod readme;
mod readme_faults;
mod session;
mod setup;
mod test;

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (task, rest) = match args.split_first() {
        Some((t, r)) => (t.as_str(), r),
        None => ("help", &[][..]),
    };
    let result = match task {
        "test" => test::run(rest),
        "qemu" => qemu::run(rest),
        "bench" => bench::run(rest),
        "readme" => generated::run(rest),
        "help" | "--help" | "-h" => {
            println!("usage: cargo xtask <test|qemu|bench|readme> [options]");
            println!(
                "  test   run every check (fmt, clippy, tests, doc tests, no_std build, QEMU closed loop)"
            );
            println!("  qemu   run the firmware closed loop on QEMU mps2-an386 (Cortex-M4F)");
            println!("  bench  instruction counts on QEMU Cortex-M4F/M7, STM32F405 cycle estimates, host benchmarks");
            println!("  readme run the measuring commands and rewrite the docs' generated sections");
            return ExitCode::SUCCESS;
        }
        other => Err(format!("unknown task `{other}`; try `cargo xtask help`")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask {task}: error: {e}");
            ExitCode::FAILURE
        }
    }
}
