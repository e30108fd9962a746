//! `cargo xtask qemu`: the firmware closed loop on QEMU mps2-an386 (filled by the firmware work).

pub fn run(_args: &[String]) -> Result<(), String> {
    Err("the QEMU closed loop is not built yet (see issue 4)".into())
}

/// Part of `cargo xtask test`.
pub fn check_in_test() -> Result<(), String> {
    eprintln!("xtask test: QEMU closed loop not part of the checks yet");
    Ok(())
}
