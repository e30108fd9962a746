//! Cycles a real Cortex-M4 (STM32F405 at 168 MHz) would take, estimated from the executed
//! instruction trace of the profile run (QEMU `-singlestep -d exec,nochain`) and the ELF's
//! disassembly, with the model in [`Model`]; and where the servo loop's instructions go,
//! by source file (DWARF line table).
//!
//! QEMU has no timing model: the trace says exactly which instructions ran, in order, and the
//! model prices each one. The trace of each function is checked against its measured
//! instruction count before it is used.

use super::elf::{demangle, Disassembly, Insn};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::Path;

/// The cycle model (ARM Cortex-M4 TRM, "Instruction set summary" and the FPU's timings;
/// STM32F405 reference manual, flash and ART accelerator).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Model {
    /// Core clock, MHz.
    pub clock_mhz: f64,
    /// Flash wait states at that clock (5 at 168 MHz, 2.7–3.6 V).
    pub wait_states: u32,
    /// Pipeline refill after a taken branch, cycles (the TRM gives 1–3).
    pub pipeline_refill: u32,
    /// VDIV.F32 and VSQRT.F32.
    pub fpu_divide: u32,
    /// VMLA/VMLS/VFMA and their negated forms.
    pub fpu_multiply_accumulate: u32,
    /// LDR, LDRB, LDRH, VLDR (single loads).
    pub load: u32,
    /// STR, STRB, STRH, VSTR (single stores, through the write buffer).
    pub store: u32,
    /// SDIV/UDIV, worst case.
    pub integer_divide: u32,
    /// Bytes of one flash line the ART accelerator fetches (128 bits).
    pub flash_line_bytes: u32,
    /// Lines of the ART instruction cache.
    pub instruction_cache_lines: usize,
    /// Lines of the ART data cache (literal-pool loads from flash).
    pub data_cache_lines: usize,
}

/// The model this project uses.
pub const MODEL: Model = Model {
    clock_mhz: 168.0,
    wait_states: 5,
    pipeline_refill: 2,
    fpu_divide: 14,
    fpu_multiply_accumulate: 3,
    load: 2,
    store: 1,
    integer_divide: 12,
    flash_line_bytes: 16,
    instruction_cache_lines: 64,
    data_cache_lines: 8,
};

/// Executed instructions by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Mix {
    pub fpu_arithmetic: u64,
    pub fpu_multiply_accumulate: u64,
    pub fpu_divide_sqrt: u64,
    pub fpu_moves: u64,
    pub loads: u64,
    pub stores: u64,
    pub multiple_transfers: u64,
    pub branches_taken: u64,
    pub branches_not_taken: u64,
    pub other: u64,
}

/// The estimate for one call of a function.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Estimate {
    /// Instructions in the trace (equal to the measured count, or the trace is refused).
    pub instructions: u64,
    /// Cycles with no fetch stall (code in zero-wait RAM, or every fetch an ART hit).
    pub cycles_zero_wait: u64,
    /// Cycles from flash at 5 wait states with the ART accelerator (prefetch on,
    /// instruction and data caches simulated, empty at the call).
    pub cycles_flash: u64,
    pub mix: Mix,
}

/// The part of the code an instruction belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    FpuDivide,
    FpuMac,
    FpuMove,
    FpuMultiple,
    FpuLoad,
    FpuStore,
    Fpu,
    Load,
    LoadDual,
    Store,
    StoreDual,
    Multiple,
    Multiply,
    MultiplyAccumulate,
    Divide,
    Branch,
    TableBranch,
    Other,
}

const CONDITIONS: [&str; 16] = [
    "eq", "ne", "cs", "hs", "cc", "lo", "mi", "pl", "vs", "vc", "hi", "ls", "ge", "lt", "gt", "le",
];

/// The mnemonic without width (`.w`), type (`.f32`) and condition (`eq`) suffixes.
fn base(mnemonic: &str) -> &str {
    let m = mnemonic.split('.').next().unwrap_or(mnemonic);
    if kind_of(m).is_some() {
        return m;
    }
    for c in CONDITIONS {
        if let Some(b) = m.strip_suffix(c) {
            if kind_of(b).is_some() {
                return b;
            }
        }
    }
    m
}

fn kind_of(m: &str) -> Option<Kind> {
    use Kind::*;
    Some(match m {
        "vdiv" | "vsqrt" => FpuDivide,
        "vmla" | "vmls" | "vnmla" | "vnmls" | "vfma" | "vfms" | "vfnma" | "vfnms" => FpuMac,
        "vmov" => FpuMove,
        "vldr" => FpuLoad,
        "vstr" => FpuStore,
        "vpush" | "vpop" | "vldmia" | "vldmdb" | "vstmia" | "vstmdb" | "vldm" | "vstm" => FpuMultiple,
        "vadd" | "vsub" | "vmul" | "vnmul" | "vneg" | "vabs" | "vcmp" | "vcmpe" | "vcvt" | "vcvtr"
        | "vmrs" | "vmsr" | "vsel" | "vmaxnm" | "vminnm" | "vrinta" | "vrintm" | "vrintn" | "vrintp"
        | "vrintx" | "vrintz" | "vcvta" | "vcvtm" | "vcvtn" | "vcvtp" => Fpu,
        "ldr" | "ldrb" | "ldrh" | "ldrsb" | "ldrsh" | "ldrex" | "ldrexb" | "ldrexh" | "ldrt" => Load,
        "ldrd" => LoadDual,
        "str" | "strb" | "strh" | "strex" | "strexb" | "strexh" | "strt" => Store,
        "strd" => StoreDual,
        "push" | "pop" | "ldm" | "ldmia" | "ldmdb" | "stm" | "stmia" | "stmdb" => Multiple,
        "mul" | "muls" | "smull" | "umull" | "smlal" | "umlal" | "smulbb" | "smmul" => Multiply,
        "mla" | "mls" => MultiplyAccumulate,
        "sdiv" | "udiv" => Divide,
        "b" | "bl" | "blx" | "bx" | "cbz" | "cbnz" => Branch,
        "tbb" | "tbh" => TableBranch,
        "it" | "itt" | "ite" | "ittt" | "itte" | "itet" | "itee" | "itttt" | "ittte" | "ittet" | "ittee"
        | "itett" | "itete" | "iteet" | "iteee" | "mov" | "movs" | "movw" | "movt" | "add" | "adds"
        | "sub" | "subs" | "cmp" | "cmn" | "and" | "ands" | "orr" | "orrs" | "eor" | "eors" | "bic"
        | "bics" | "lsl" | "lsls" | "lsr" | "lsrs" | "asr" | "asrs" | "mvn" | "mvns" | "tst" | "teq"
        | "nop" => Other,
        _ => return None,
    })
}

/// Registers in a `{…}` list (a D register counts as two words).
fn registers(operands: &str) -> u32 {
    let (Some(a), Some(b)) = (operands.find('{'), operands.find('}')) else {
        return 1;
    };
    operands
        .get(a + 1..b)
        .unwrap_or("")
        .split(',')
        .map(|r| if r.trim().starts_with('d') { 2 } else { 1 })
        .sum()
}

fn writes_pc(insn: &Insn) -> bool {
    let ops = insn.operands.as_str();
    match base(&insn.mnemonic) {
        "pop" | "ldm" | "ldmia" => ops.contains("pc"),
        "ldr" | "mov" | "add" => ops.trim_start().starts_with("pc"),
        _ => false,
    }
}

/// A least-recently-used set of flash lines.
struct Lru {
    lines: Vec<u32>,
    capacity: usize,
}

impl Lru {
    fn new(capacity: usize) -> Self {
        Self {
            lines: Vec::with_capacity(capacity),
            capacity,
        }
    }

    /// Whether `line` was cached; it is afterwards.
    fn access(&mut self, line: u32) -> bool {
        if let Some(i) = self.lines.iter().position(|l| *l == line) {
            self.lines.remove(i);
            self.lines.push(line);
            return true;
        }
        if self.lines.len() == self.capacity {
            self.lines.remove(0);
        }
        self.lines.push(line);
        false
    }
}

/// Prices one executed instruction sequence; `next` is the address executed after the last.
#[cfg(test)]
pub fn estimate(pcs: &[u32], next: u32, d: &Disassembly, m: &Model) -> Result<Estimate, String> {
    estimate_with_costs(pcs, next, d, m).map(|(e, _)| e)
}

/// `estimate`, and the cycles (fetch stalls included) of each instruction of `pcs`.
pub fn estimate_with_costs(
    pcs: &[u32],
    next: u32,
    d: &Disassembly,
    m: &Model,
) -> Result<(Estimate, Vec<u64>), String> {
    let mut costs = Vec::with_capacity(pcs.len());
    let mut e = Estimate {
        instructions: pcs.len() as u64,
        ..Estimate::default()
    };
    let mut icache = Lru::new(m.instruction_cache_lines);
    let mut dcache = Lru::new(m.data_cache_lines);
    let ws = u64::from(m.wait_states);
    let line_of = |a: u32| a / m.flash_line_bytes;
    // Time in cycles with fetch stalls, the line being executed and the prefetched one.
    let (mut t, mut current, mut prefetch): (u64, Option<u32>, Option<(u32, u64)>) = (0, None, None);
    for (i, pc) in pcs.iter().enumerate() {
        let insn = d
            .insns
            .get(pc)
            .ok_or_else(|| format!("the trace executes {pc:#x}, which the disassembly does not hold"))?;
        let following = pcs.get(i + 1).copied().unwrap_or(next);
        let taken = following != pc + insn.size;
        let refill = u64::from(m.pipeline_refill);
        let kind = kind_of(base(&insn.mnemonic)).unwrap_or(Kind::Other);
        let pc_relative = insn.operands.contains("[pc");
        let mut cost = match kind {
            Kind::FpuDivide => {
                e.mix.fpu_divide_sqrt += 1;
                u64::from(m.fpu_divide)
            }
            Kind::FpuMac => {
                e.mix.fpu_multiply_accumulate += 1;
                u64::from(m.fpu_multiply_accumulate)
            }
            Kind::FpuMove => {
                e.mix.fpu_moves += 1;
                // Two core registers to or from a D register (or two S registers): 2.
                if insn.operands.matches('r').count() >= 2 && insn.operands.contains(", r") {
                    2
                } else {
                    1
                }
            }
            Kind::Fpu => {
                e.mix.fpu_arithmetic += 1;
                1
            }
            Kind::FpuLoad | Kind::Load => {
                e.mix.loads += 1;
                u64::from(m.load)
            }
            Kind::LoadDual => {
                e.mix.loads += 1;
                3
            }
            Kind::FpuStore | Kind::Store => {
                e.mix.stores += 1;
                u64::from(m.store)
            }
            Kind::StoreDual => {
                e.mix.stores += 1;
                3
            }
            Kind::FpuMultiple | Kind::Multiple => {
                e.mix.multiple_transfers += 1;
                1 + u64::from(registers(&insn.operands))
            }
            Kind::Multiply => {
                e.mix.other += 1;
                1
            }
            Kind::MultiplyAccumulate => {
                e.mix.other += 1;
                2
            }
            Kind::Divide => {
                e.mix.other += 1;
                u64::from(m.integer_divide)
            }
            Kind::Branch | Kind::TableBranch => {
                let own = if kind == Kind::TableBranch { 2 } else { 1 };
                if taken {
                    e.mix.branches_taken += 1;
                    own + refill
                } else {
                    e.mix.branches_not_taken += 1;
                    own
                }
            }
            Kind::Other => {
                e.mix.other += 1;
                1
            }
        };
        if taken && writes_pc(insn) {
            e.mix.branches_taken += 1;
            cost += refill;
        }
        e.cycles_zero_wait += cost;
        // Fetch: every flash line the instruction occupies.
        let mut stall = 0u64;
        for line in [line_of(*pc), line_of(pc + insn.size - 1)] {
            if current == Some(line) {
                continue;
            }
            let cached = icache.access(line);
            let now = t + stall;
            stall += match prefetch {
                _ if cached => 0,
                Some((l, ready)) if l == line => ready.saturating_sub(now),
                _ => ws,
            };
            current = Some(line);
            // The prefetch buffer reads the next line as soon as this one is in.
            prefetch = Some((line + 1, t + stall + ws + 1));
        }
        if pc_relative && matches!(kind, Kind::Load | Kind::FpuLoad | Kind::LoadDual) {
            // Literal pool in flash: the ART data cache, else a flash read.
            if let Some(address) = literal_address(insn) {
                if !dcache.access(line_of(address)) {
                    stall += ws;
                }
            }
        }
        t += cost + stall;
        costs.push(cost + stall);
    }
    e.cycles_flash = t;
    Ok((e, costs))
}

/// The literal's address objdump prints after `@` (`ldr r0, [pc, #0x1c] @ 0x1234`).
fn literal_address(insn: &Insn) -> Option<u32> {
    let (_, tail) = insn.operands.rsplit_once("@ 0x")?;
    u32::from_str_radix(tail.trim(), 16).ok()
}

/// One call of a bench function in the trace.
pub struct Segment {
    /// The `bench_*` symbol.
    pub symbol: String,
    /// Executed addresses, in order.
    pub pcs: Vec<u32>,
}

/// The calls in a QEMU `-d exec` log: each runs from a function's entry (`entries`) to
/// `return_to` (the instruction after the trampoline's `blx`).
pub fn segments(log: &Path, entries: &BTreeMap<u32, String>, return_to: u32) -> Result<Vec<Segment>, String> {
    let file = std::fs::File::open(log).map_err(|e| format!("cannot read {}: {e}", log.display()))?;
    let mut out = Vec::new();
    let mut current: Option<Segment> = None;
    for line in BufReader::new(file).lines() {
        let line = line.map_err(|e| format!("{}: {e}", log.display()))?;
        // `Trace 0: 0x7f… [cs_base/pc/flags/cflags] symbol`
        let Some(pc) = line
            .split_once('[')
            .and_then(|(_, r)| r.split('/').nth(1))
            .and_then(|h| u32::from_str_radix(h, 16).ok())
        else {
            continue;
        };
        if pc == return_to {
            if let Some(done) = current.take() {
                out.push(done);
            }
        } else if let Some(s) = current.as_mut() {
            s.pcs.push(pc);
        } else if let Some(symbol) = entries.get(&pc) {
            current = Some(Segment {
                symbol: symbol.clone(),
                pcs: vec![pc],
            });
        }
    }
    if current.is_some() {
        return Err("the trace ends inside a measured function".into());
    }
    Ok(out)
}

/// Where an instruction of the servo-loop iteration belongs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub enum Part {
    EncoderReads,
    Observers,
    Trajectory,
    Step,
    /// The supervisor (its observer, residual, limits) and the loop's supervision code.
    Supervision,
    MotorOutputs,
    TaskTimer,
    LoopAndFaultChecks,
    /// A `memcpy` called from firmware code.
    Memcpy,
    /// A `memcpy` called from the bench wrapper (its copies of the result).
    MemcpyBench,
    HardwareFakes,
    BenchWrapper,
    Other,
}

impl Part {
    pub const ALL: [Part; 13] = [
        Part::EncoderReads,
        Part::Observers,
        Part::Trajectory,
        Part::Step,
        Part::Supervision,
        Part::MotorOutputs,
        Part::TaskTimer,
        Part::LoopAndFaultChecks,
        Part::Memcpy,
        Part::MemcpyBench,
        Part::HardwareFakes,
        Part::BenchWrapper,
        Part::Other,
    ];

    /// What the part is, for the report.
    pub fn describe(self) -> &'static str {
        match self {
            Part::EncoderReads => "three encoder reads: AS5047P driver (parity, error flag, turn counting, gear) — `firmware-example/src/as5047.rs`",
            Part::Observers => "three velocity observers — `velocity.rs`",
            Part::Trajectory => "trajectory sample x_d, ẋ_d, ẍ_d (`Circle::sample`) — `controller-core/src/trajectory.rs`",
            Part::Step => "`Controller::step` — the rest of `controller-core`",
            Part::Supervision => "the supervisor: momentum observer, residual, limits, frozen check — `controller-core/src/supervision/`, `firmware-example/src/supervision.rs`",
            Part::MotorOutputs => "three motor outputs (current limit, back-EMF, duty) — `motor.rs`",
            Part::TaskTimer => "task timer (duration, maximum, deadline) — `timing.rs`",
            Part::LoopAndFaultChecks => "the loop itself: plausibility and bad-frame counting, tracking-error and stall checks, report — `servo.rs`, `fault.rs`",
            Part::Memcpy => "`memcpy` called from the firmware (a tick result moved by value)",
            Part::MemcpyBench => "`memcpy` called from the bench wrapper (copies of the tick result)",
            Part::HardwareFakes => "the bench's in-memory SPI, PWM and pins (on a board: the HAL's register writes)",
            Part::BenchWrapper => "the bench wrapper and the counter reads of `tick_timed`",
            Part::Other => "other (library code outside these files)",
        }
    }

    fn of_file(path: &str) -> Option<Part> {
        let p = path.replace('\\', "/");
        let has = |s: &str| p.contains(s);
        Some(if has("firmware-example/src/as5047.rs") {
            Part::EncoderReads
        } else if has("firmware-example/src/velocity.rs") {
            Part::Observers
        } else if has("controller-core/src/trajectory.rs") {
            Part::Trajectory
        } else if has("controller-core/src/supervision/") || has("firmware-example/src/supervision.rs") {
            Part::Supervision
        } else if has("controller-core/src/") {
            Part::Step
        } else if has("firmware-example/src/motor.rs") {
            Part::MotorOutputs
        } else if has("firmware-example/src/timing.rs") {
            Part::TaskTimer
        } else if has("firmware-example/src/servo.rs") || has("firmware-example/src/fault.rs") {
            Part::LoopAndFaultChecks
        } else if has("firmware-example/src/sim.rs")
            || has("firmware-example/cortex-m-bench/src/firmware/servo.rs")
        {
            Part::HardwareFakes
        } else if has("firmware-example/cortex-m-bench/src/") || has("library/core/src/hint.rs") {
            // `black_box` is the bench's: the firmware never calls it.
            Part::BenchWrapper
        } else {
            return None;
        })
    }
}

/// Instructions per [`Part`] of one traced call. Each instruction goes to the project file
/// of the innermost inlined code that produced it (DWARF line table); library code inlined
/// into the project (core, nalgebra) goes to the project line before it in the same
/// function; a non-inlined `memcpy` is its own part.
#[cfg(test)]
pub fn breakdown(pcs: &[u32], d: &Disassembly) -> BTreeMap<Part, u64> {
    let costs = vec![0; pcs.len()];
    breakdown_costs(pcs, &costs, d)
        .into_iter()
        .map(|(p, (i, _))| (p, i))
        .collect()
}

/// `breakdown` with the cycles of each part: part → (instructions, cycles).
pub fn breakdown_costs(pcs: &[u32], costs: &[u64], d: &Disassembly) -> BTreeMap<Part, (u64, u64)> {
    // The project part of every address, in address order, carried over library lines.
    let mut part_at: BTreeMap<u32, Part> = BTreeMap::new();
    let mut last: Option<(usize, Part)> = None;
    for (addr, insn) in &d.insns {
        let name = d
            .functions
            .get(insn.function)
            .map(|(n, _)| demangle(n))
            .unwrap_or_default();
        let own = if name.contains("memcpy") {
            Some(Part::Memcpy)
        } else {
            insn.file
                .and_then(|f| d.files.get(f))
                .and_then(|p| Part::of_file(p))
        };
        let part = match (own, last) {
            (Some(p), _) => p,
            (None, Some((f, p))) if f == insn.function => p,
            (None, _) => Part::Other,
        };
        last = Some((insn.function, part));
        part_at.insert(*addr, part);
    }
    let mut out: BTreeMap<Part, (u64, u64)> = BTreeMap::new();
    // A memcpy belongs to whoever called it: the part of the instruction before its entry.
    let (mut previous, mut caller) = (Part::Other, Part::Other);
    for (pc, c) in pcs.iter().zip(costs) {
        let mut part = part_at.get(pc).copied().unwrap_or(Part::Other);
        if part == Part::Memcpy {
            if !matches!(previous, Part::Memcpy | Part::MemcpyBench) {
                caller = previous;
            }
            if caller == Part::BenchWrapper {
                part = Part::MemcpyBench;
            }
        }
        previous = part;
        let e = out.entry(part).or_default();
        e.0 += 1;
        e.1 += c;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::elf::disassembly;
    use super::*;

    const DUMP: &str = "00000100 <f>:
; /w/firmware-example/src/as5047.rs:1
     100: b510         \tpush\t{r4, lr}
     102: ee80 0a01    \tvdiv.f32\ts0, s0, s2
     106: ee00 0a01    \tvmla.f32\ts0, s0, s2
; /rustc/x/library/core/src/num.rs:3
     10a: 6800         \tldr\tr0, [r0]
; /w/firmware-example/src/motor.rs:2
     10c: 6001         \tstr\tr1, [r0]
     10e: d000         \tbeq\t0x112 <f+0x12>
     110: 4b01         \tldr\tr3, [pc, #0x4] @ 0x118
     112: bd10         \tpop\t{r4, pc}
";

    #[test]
    fn prices_each_kind_as_the_model_says() {
        let d = disassembly(DUMP);
        // push 1+2, vdiv 14, vmla 3, ldr 2, str 1, beq taken 1+2, pop 1+2+refill 2.
        let pcs = [0x100, 0x102, 0x106, 0x10a, 0x10c, 0x10e, 0x112];
        let e = estimate(&pcs, 0x500, &d, &MODEL).unwrap();
        assert_eq!(e.instructions, 7);
        assert_eq!(e.cycles_zero_wait, 3 + 14 + 3 + 2 + 1 + 3 + 5);
        assert_eq!(e.mix.fpu_divide_sqrt, 1);
        assert_eq!(e.mix.branches_taken, 2);
        assert_eq!(e.mix.loads, 1);
        // The first fetch misses (5 wait states); the rest is one line ahead of the prefetch
        // or in it; so flash costs more than zero-wait, and not more than a miss per line.
        assert!(e.cycles_flash > e.cycles_zero_wait);
        assert!(e.cycles_flash <= e.cycles_zero_wait + 5 * 3);
        // Not taken: 1 cycle; the literal load goes through the data cache (a miss).
        let e2 = estimate(&[0x10e, 0x110, 0x112], 0x500, &d, &MODEL).unwrap();
        assert_eq!(e2.mix.branches_not_taken, 1);
        assert_eq!(e2.cycles_zero_wait, 1 + 2 + 5);
        assert!(estimate(&[0x104], 0, &d, &MODEL).is_err());
    }

    #[test]
    fn attributes_library_code_to_the_project_line_before_it() {
        let d = disassembly(DUMP);
        let b = breakdown(&[0x100, 0x102, 0x10a, 0x10c, 0x112], &d);
        assert_eq!(b.get(&Part::EncoderReads), Some(&3));
        assert_eq!(b.get(&Part::MotorOutputs), Some(&2));
    }

    #[test]
    fn strips_suffixes_but_not_mnemonics_that_end_like_a_condition() {
        assert_eq!(base("strbeq.w"), "strb");
        assert_eq!(base("bne"), "b");
        assert_eq!(base("mls"), "mls");
        assert_eq!(base("vmls.f32"), "vmls");
        assert_eq!(base("bls"), "b");
        assert_eq!(registers("{d8, d9, d10, d11}"), 8);
        assert_eq!(registers("{r4, r5, lr}"), 3);
    }
}
