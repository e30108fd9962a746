//! The measurement harness: a counter read on each side of one `blx`, a stack window
//! painted below SP, and known instruction sequences to validate both.

use core::arch::naked_asm;
use core::ffi::c_void;

/// A measured function: takes the context pointer, returns nothing.
pub type Bench = unsafe extern "C" fn(*mut c_void);

/// The free-running counter of this build.
pub struct Counter {
    address: usize,
    /// The profile run (no counter reads: each function is called once for the trace).
    pub profile: bool,
}

#[cfg(not(feature = "stm32f405"))]
impl Counter {
    /// SysTick at the processor clock, reload 2²⁴ − 1, no interrupt. Under QEMU
    /// `-icount shift=10` it ticks 25.6 times per instruction (down-counting, 24 bits).
    /// `profile`: the profile run (see [`Counter::timed`]).
    pub fn start(profile: bool) -> Self {
        const SYST_CSR: *mut u32 = 0xE000_E010 as *mut u32;
        const SYST_RVR: *mut u32 = 0xE000_E014 as *mut u32;
        const SYST_CVR: *mut u32 = 0xE000_E018 as *mut u32;
        // SAFETY: SysTick's architectural registers; nothing else in this firmware uses them.
        unsafe {
            SYST_RVR.write_volatile(0x00FF_FFFF);
            SYST_CVR.write_volatile(0);
            SYST_CSR.write_volatile(0b101);
        }
        Self {
            address: 0xE000_E018,
            profile,
        }
    }

    /// Name printed in the header.
    pub fn name(&self) -> &'static str {
        "systick"
    }
}

#[cfg(feature = "stm32f405")]
impl Counter {
    /// DWT CYCCNT (the processor's cycle counter; QEMU does not implement it).
    /// `profile`: the profile run (see [`Counter::timed`]).
    pub fn start(profile: bool) -> Self {
        if let Some(mut p) = cortex_m::Peripherals::take() {
            p.DCB.enable_trace();
            p.DWT.enable_cycle_counter();
        }
        Self {
            address: 0xE000_1004,
            profile,
        }
    }

    /// Name printed in the header.
    pub fn name(&self) -> &'static str {
        "dwt"
    }
}

impl Counter {
    /// The raw counter values read just before and just after `f(ctx)`. In the profile run:
    /// `f(ctx)` through [`profile_call`] alone, and zeros.
    pub fn timed(&self, f: Bench, ctx: *mut c_void) -> [u32; 2] {
        if self.profile {
            profile_call(f, ctx);
            return [0, 0];
        }
        let mut out = [0u32; 2];
        // SAFETY: `timed_call` only calls `f(ctx)` and writes two words to `out`; the
        // counter address is a readable memory-mapped register.
        unsafe { timed_call(f, ctx, out.as_mut_ptr(), self.address) };
        out
    }
}

/// Reads the counter at `counter` (t0), calls `f(ctx)`, reads it again (t1), stores
/// [t0, t1] at `out`. Everything between the two loads is fixed (the `blx`, and the load
/// itself), which the calibration subtracts.
#[unsafe(naked)]
unsafe extern "C" fn timed_call(f: Bench, ctx: *mut c_void, out: *mut u32, counter: usize) {
    naked_asm!(
        "push {{r4, r5, r6, r7, r8, lr}}",
        "mov r4, r0",
        "mov r5, r2",
        "mov r6, r3",
        "mov r0, r1",
        "ldr r7, [r6]",
        "blx r4",
        "ldr r1, [r6]",
        "str r7, [r5]",
        "str r1, [r5, #4]",
        "pop {{r4, r5, r6, r7, r8, pc}}",
    )
}

/// Calls `f(ctx)` and nothing else, for the instruction trace of the profile run: the trace
/// of `f` runs from its entry to the instruction after this function's `blx`.
pub fn profile_call(f: Bench, ctx: *mut c_void) {
    // SAFETY: `profile_trampoline` only calls `f(ctx)`.
    unsafe { profile_trampoline(f, ctx) }
}

#[unsafe(naked)]
unsafe extern "C" fn profile_trampoline(f: Bench, ctx: *mut c_void) {
    naked_asm!(
        "push {{r4, lr}}",
        "mov r4, r0",
        "mov r0, r1",
        "blx r4",
        "pop {{r4, pc}}",
    )
}

/// Size of the painted window below SP, bytes.
pub const STACK_WINDOW: u32 = 16 * 1024;

/// Bytes of stack `f(ctx)` used: the distance from SP at the call to the lowest word of
/// the painted window that was overwritten. `STACK_WINDOW` means the window overflowed.
/// In the profile run (`counter.profile`) it does not call `f` and returns 0.
pub fn stack_high_water(counter: &Counter, f: Bench, ctx: *mut c_void) -> u32 {
    if counter.profile {
        return 0;
    }
    // SAFETY: the window lies in the stack region below the current SP (which has MiBs of
    // RAM free below it in this firmware); `stack_probe` restores every register it uses.
    unsafe { stack_probe(f, ctx, STACK_WINDOW) }
}

/// Paints `window` bytes below SP with a pattern, calls `f(ctx)`, and scans the window
/// upwards for the first word that changed — all in one frame, so SP at the call is known.
#[unsafe(naked)]
unsafe extern "C" fn stack_probe(f: Bench, ctx: *mut c_void, window: u32) -> u32 {
    naked_asm!(
        "push {{r4, r5, r6, r7, r8, lr}}",
        "mov r4, r0",
        "mov r5, sp",
        "sub r6, r5, r2",
        "movw r7, #0xa5c3",
        "movt r7, #0x5ac3",
        "mov r2, r6",
        "1:",
        "str r7, [r2], #4",
        "cmp r2, r5",
        "bne 1b",
        "mov r0, r1",
        "blx r4",
        "mov r2, r6",
        "2:",
        "ldr r3, [r2]",
        "cmp r3, r7",
        "bne 3f",
        "adds r2, #4",
        "cmp r2, r5",
        "bne 2b",
        "3:",
        "subs r0, r5, r2",
        "pop {{r4, r5, r6, r7, r8, pc}}",
    )
}

/// A known sequence: its instruction count (including its return) and stack use.
pub struct Calibration {
    /// Name in the output.
    pub name: &'static str,
    /// The sequence.
    pub function: Bench,
    /// Instructions it executes, its return included.
    pub instructions: u32,
    /// Bytes of stack it writes below SP.
    pub stack_bytes: u32,
}

/// `bx lr` only: its reading is the fixed overhead (plus one).
#[unsafe(naked)]
unsafe extern "C" fn cal_empty(_: *mut c_void) {
    naked_asm!("bx lr")
}

#[unsafe(naked)]
unsafe extern "C" fn cal_nop10(_: *mut c_void) {
    naked_asm!(".rept 10", "nop", ".endr", "bx lr")
}

#[unsafe(naked)]
unsafe extern "C" fn cal_nop100(_: *mut c_void) {
    naked_asm!(".rept 100", "nop", ".endr", "bx lr")
}

#[unsafe(naked)]
unsafe extern "C" fn cal_nop1000(_: *mut c_void) {
    naked_asm!(".rept 1000", "nop", ".endr", "bx lr")
}

/// 1 + 2·100 + 1 instructions.
#[unsafe(naked)]
unsafe extern "C" fn cal_loop100(_: *mut c_void) {
    naked_asm!("movs r0, #100", "1:", "subs r0, #1", "bne 1b", "bx lr")
}

/// 1 + 2·5000 + 1 instructions (well past one translation block).
#[unsafe(naked)]
unsafe extern "C" fn cal_loop5000(_: *mut c_void) {
    naked_asm!("movw r0, #5000", "1:", "subs r0, #1", "bne 1b", "bx lr")
}

/// A 64-byte frame touched at its bottom: 4 instructions, 64 bytes.
#[unsafe(naked)]
unsafe extern "C" fn cal_frame64(_: *mut c_void) {
    naked_asm!("sub sp, #64", "str r0, [sp]", "add sp, #64", "bx lr")
}

/// Nine registers pushed and popped: 2 instructions, 36 bytes.
#[unsafe(naked)]
unsafe extern "C" fn cal_push36(_: *mut c_void) {
    naked_asm!("push {{r4-r11, lr}}", "pop {{r4-r11, pc}}")
}

/// A 1000-byte frame with a word stored at its bottom and one in the middle: 5, 1000.
#[unsafe(naked)]
unsafe extern "C" fn cal_frame1000(_: *mut c_void) {
    naked_asm!(
        "sub sp, #1000",
        "str r0, [sp]",
        "str r0, [sp, #500]",
        "add sp, #1000",
        "bx lr"
    )
}

/// The validation set; `cal_empty` must come first (it defines the overhead).
pub const CALIBRATION: [Calibration; 9] = [
    Calibration {
        name: "empty",
        function: cal_empty,
        instructions: 1,
        stack_bytes: 0,
    },
    Calibration {
        name: "nop10",
        function: cal_nop10,
        instructions: 11,
        stack_bytes: 0,
    },
    Calibration {
        name: "nop100",
        function: cal_nop100,
        instructions: 101,
        stack_bytes: 0,
    },
    Calibration {
        name: "nop1000",
        function: cal_nop1000,
        instructions: 1001,
        stack_bytes: 0,
    },
    Calibration {
        name: "loop100",
        function: cal_loop100,
        instructions: 202,
        stack_bytes: 0,
    },
    Calibration {
        name: "loop5000",
        function: cal_loop5000,
        instructions: 10_002,
        stack_bytes: 0,
    },
    Calibration {
        name: "frame64",
        function: cal_frame64,
        instructions: 4,
        stack_bytes: 64,
    },
    Calibration {
        name: "push36",
        function: cal_push36,
        instructions: 2,
        stack_bytes: 36,
    },
    Calibration {
        name: "frame1000",
        function: cal_frame1000,
        instructions: 5,
        stack_bytes: 1000,
    },
];
