//! `cargo xtask bench`: instruction counts on QEMU (filled by the benchmark work).

pub fn run(_args: &[String]) -> Result<(), String> {
    Err("the benchmarks are not built yet (see issue 5)".into())
}

/// Part of `cargo xtask test`.
pub fn check_in_test() -> Result<(), String> {
    Ok(())
}
