//! What every board binary shares (knurling app-template style): a panic — Rust's or
//! defmt's — is logged and turned into a HardFault with `udf`, so that every way firmware
//! can die ends in the one place, the board's HardFault handler, which makes the outputs
//! safe and stops (on the emulator: exits with a failure status). Built for the MCU only.

/// Logs the panic and raises a HardFault (UDF is an undefined instruction).
#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    defmt::error!("panic: {}", defmt::Display2Format(info));
    cortex_m::asm::udf()
}

/// `defmt::panic!` and friends end where a Rust panic does.
#[defmt::panic_handler]
fn defmt_panic() -> ! {
    cortex_m::asm::udf()
}

/// Logs where a HardFault happened (for the board's handler to call before it stops).
pub fn report_hard_fault(frame: &cortex_m_rt::ExceptionFrame) {
    defmt::error!(
        "HardFault at pc {=u32:#010x} (lr {=u32:#010x}, xpsr {=u32:#010x})",
        frame.pc(),
        frame.lr(),
        frame.xpsr()
    );
}
