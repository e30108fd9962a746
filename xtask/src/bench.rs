//! `cargo xtask bench`: exact instruction counts and stack high-water marks of the controller
//! on QEMU mps2-an386 (Cortex-M4F) and mps2-an500 (Cortex-M7), code size and the f64
//! soft-float check from the linked firmware, and host criterion benchmarks.
//!
//! Method: `shared/notes/measuring-on-cortex-m.md` — QEMU `-icount shift=10` advances
//! virtual time by exactly 1024 ns per instruction and SysTick ticks at 25 MHz, so
//! instructions = round(ticks · 40 / 1024); the harness is validated on known sequences in
//! every run before any number is accepted (see `bench/protocol.rs`).

mod elf;
mod json;
mod protocol;

use crate::setup::{cargo, ensure_llvm_tools, ensure_qemu, ensure_thumb_target, output, root, run as sh};
use protocol::Run;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const TARGET: &str = "thumbv7em-none-eabihf";
const PACKAGE: &str = "cortex-m-bench";

/// Report key, QEMU machine, display name.
const MACHINES: [(&str, &str, &str); 2] = [
    ("cortex-m4f", "mps2-an386", "Cortex-M4F (mps2-an386)"),
    ("cortex-m7", "mps2-an500", "Cortex-M7 (mps2-an500)"),
];

/// Function key, firmware symbol, what it measures. Every key must be in the JSON.
const FUNCTIONS: [(&str, &str, &str); 18] = [
    (
        "joint_trig",
        "bench_joint_trig",
        "sin/cos of the three joint angles (`JointTrig::new`)",
    ),
    (
        "joint_trig_libm",
        "bench_joint_trig_libm",
        "the same with the `libm` crate's `sinf`/`cosf` (lever comparison)",
    ),
    (
        "joint_trig_micromath",
        "bench_joint_trig_micromath",
        "the same with `micromath`'s `sin`/`cos` (lever comparison; max error 1.1e-3)",
    ),
    (
        "kinematics",
        "bench_kinematics",
        "kinematics + Jacobian + J̇ (`Kinematics::new`)",
    ),
    (
        "pseudo_inverse",
        "bench_pseudo_inverse",
        "pseudo-inverse + projector applied to J_sᵀ (`PseudoInverse::new` + `project`)",
    ),
    (
        "pseudo_inverse_projector_matrix",
        "bench_pseudo_inverse_projector_matrix",
        "pseudo-inverse + projector formed as a 3×3 matrix (`new` + `projector`)",
    ),
    (
        "regressor",
        "bench_regressor",
        "regressor + Yφ + Yᵀr (`Regressor::new`, `times`, `transpose_times`)",
    ),
    (
        "control_law",
        "bench_control_law",
        "the pure law, adaptive with sub-task (`control::law::evaluate`)",
    ),
    (
        "emk_step",
        "bench_emk_step",
        "exact-model `Controller::step`, sub-task θ₂ → 1 (asymptotic law)",
    ),
    (
        "emk_step_no_subtask",
        "bench_emk_step_no_subtask",
        "exact-model `Controller::step`, `NullSpaceLaw::None`",
    ),
    (
        "adaptive_step",
        "bench_adaptive_step",
        "adaptive `Controller::step` (`paper_adaptive(1e-4)`), sub-task θ₂ → 1",
    ),
    (
        "adaptive_step_no_subtask",
        "bench_adaptive_step_no_subtask",
        "adaptive `Controller::step`, `NullSpaceLaw::None`",
    ),
    (
        "servo_loop_iteration",
        "bench_servo_loop_iteration",
        "firmware-example's whole servo-loop iteration (`ServoLoop::tick_timed`: 3 AS5047P reads, \
         observers, trajectory, step, 3 motor outputs) over in-memory SPI/PWM/pins, 10 kHz",
    ),
    (
        "emk_step_damped",
        "bench_emk_step",
        "`emk_step` in the damping zone (θ = (0.3, 0.05, 0.04), det JJᵀ < ε)",
    ),
    (
        "emk_step_no_subtask_damped",
        "bench_emk_step_no_subtask",
        "`emk_step_no_subtask` in the damping zone",
    ),
    (
        "adaptive_step_damped",
        "bench_adaptive_step",
        "`adaptive_step` in the damping zone",
    ),
    (
        "adaptive_step_no_subtask_damped",
        "bench_adaptive_step_no_subtask",
        "`adaptive_step_no_subtask` in the damping zone",
    ),
    (
        "servo_loop_iteration_damped",
        "bench_servo_loop_iteration",
        "`servo_loop_iteration` in the damping zone",
    ),
];

/// The step functions that must not reach f64 soft-float code.
const STEP_KEYS: [&str; 4] = [
    "emk_step",
    "emk_step_no_subtask",
    "adaptive_step",
    "adaptive_step_no_subtask",
];

/// Issue 5's goals: key, instructions, stack bytes (M4F).
const GOALS: [(&str, u64, u64); 4] = [
    ("emk_step", 480, 256),
    ("adaptive_step", 550, 256),
    ("emk_step_damped", 480, 256),
    ("adaptive_step_damped", 550, 256),
];

/// Number of benchmark states the issue names (accuracy goal applies to them).
const REQUIRED_STATES: usize = 3;

struct Options {
    host: bool,
    markdown: bool,
}

/// Everything one measurement produced.
struct Measurement {
    runs: Vec<(&'static str, &'static str, &'static str, Run)>,
    sizes: Sizes,
    board_elf: Option<PathBuf>,
    commit: String,
}

struct Sizes {
    sections: BTreeMap<String, u64>,
    /// Step key → (bytes of code reachable, callees that are not inlined, indirect calls).
    reachable: BTreeMap<String, (u64, Vec<String>, bool)>,
    /// f64 soft-float routines reachable from each step (must be empty).
    soft_float: BTreeMap<String, Vec<String>>,
    /// The positive control: f64 routines reachable from the firmware's entry.
    soft_float_in_firmware: Vec<String>,
    /// Panic entry points (`core::panicking::*`, the panic handler) reachable from each function.
    panics: BTreeMap<String, Vec<String>>,
}

pub fn run(args: &[String]) -> Result<(), String> {
    let mut o = Options {
        host: true,
        markdown: true,
    };
    for a in args {
        match a.as_str() {
            "--no-host" => o.host = false,
            "--no-markdown" => o.markdown = false,
            "-h" | "--help" => {
                println!("usage: cargo xtask bench [--no-host] [--no-markdown]");
                println!("  --no-host      skip the host criterion benchmarks");
                println!("  --no-markdown  do not regenerate BENCHMARKS.md");
                return Ok(());
            }
            other => return Err(format!("unknown option `{other}` (try --help)")),
        }
    }
    let m = measure()?;
    print!("{}", table(&m));
    let saved = bench_dir().join("host.md");
    let host = if o.host {
        let h = host_benchmarks()?;
        std::fs::write(&saved, &h).map_err(|e| format!("cannot write {}: {e}", saved.display()))?;
        Some(h)
    } else {
        // Keep the last measured host table (marked as such) rather than dropping it.
        std::fs::read_to_string(&saved).ok().map(|h| {
            format!("(from the last `cargo xtask bench` with host benchmarks on this machine)\n\n{h}")
        })
    };
    if o.markdown {
        let md = markdown(&m, host.as_deref())?;
        let path = root().join("BENCHMARKS.md");
        std::fs::write(&path, md).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    let goals_met = goals(&m).iter().all(|g| g.4);
    println!(
        "goals of issue 5 (M4F): {}",
        if goals_met {
            "met"
        } else {
            "NOT met (see BENCHMARKS.md)"
        }
    );
    Ok(())
}

/// Part of `cargo xtask test`: builds the bench firmware (QEMU and board), runs it on both
/// machines, validates the harness, writes `target/bench/cortex-m.json` and checks that it
/// is complete and that no step reaches an f64 soft-float routine.
pub fn check_in_test() -> Result<(), String> {
    let m = measure()?;
    let path = json_path();
    let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    check_complete(&text)?;
    check_soft_float(&m.sizes)?;
    if m.board_elf.is_none() {
        return Err("the STM32F405 (DWT) build of the bench did not produce a binary".into());
    }
    eprintln!("xtask test: bench JSON complete, harness validated, no f64 soft-float in the steps");
    Ok(())
}

fn bench_dir() -> PathBuf {
    root().join("target").join("bench")
}

fn json_path() -> PathBuf {
    bench_dir().join("cortex-m.json")
}

fn llvm(dir: &Path, tool: &str) -> Command {
    Command::new(dir.join(tool))
}

/// Builds both firmware variants, runs the QEMU one on both machines, analyses the ELF,
/// and writes the JSON.
fn measure() -> Result<Measurement, String> {
    ensure_thumb_target()?;
    ensure_qemu()?;
    let tools = ensure_llvm_tools()?;
    let dir = bench_dir();
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let built = root().join("target").join(TARGET).join("release").join(PACKAGE);

    // The board build (DWT CYCCNT, STM32F405 memory map) must build; it cannot run here.
    sh(cargo().args([
        "build",
        "-p",
        PACKAGE,
        "--target",
        TARGET,
        "--release",
        "--features",
        "stm32f405",
    ]))?;
    let board_elf = dir.join("cortex-m-bench-stm32f405.elf");
    copy(&built, &board_elf)?;

    sh(cargo().args(["build", "-p", PACKAGE, "--target", TARGET, "--release"]))?;
    let elf = dir.join("cortex-m-bench-qemu.elf");
    copy(&built, &elf)?;

    let mut runs = Vec::new();
    for (key, machine, name) in MACHINES {
        let out = qemu(machine, &elf)?;
        std::fs::write(dir.join(format!("{key}.log")), &out).map_err(|e| e.to_string())?;
        let r = protocol::parse(&out).map_err(|e| format!("{name}: {e}"))?;
        runs.push((key, machine, name, r));
    }
    let sizes = sizes(&tools, &elf)?;
    let commit = output(Command::new("git").args(["rev-parse", "--short", "HEAD"]))
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into());
    let dirty = output(Command::new("git").args(["status", "--porcelain", "--untracked-files=no"]))
        // BENCHMARKS.md itself (regenerated by this command) does not make the tree dirty.
        .map(|s| {
            s.lines()
                .any(|l| !l.trim().is_empty() && !l.ends_with("BENCHMARKS.md"))
        })
        .unwrap_or(false);
    let m = Measurement {
        runs,
        sizes,
        board_elf: board_elf.exists().then_some(board_elf),
        commit: if dirty {
            format!("{commit} + uncommitted changes")
        } else {
            commit
        },
    };
    write_json(&m)?;
    Ok(m)
}

fn copy(from: &Path, to: &Path) -> Result<(), String> {
    std::fs::copy(from, to)
        .map(|_| ())
        .map_err(|e| format!("cannot copy {} to {}: {e}", from.display(), to.display()))
}

/// Runs the firmware on `machine` with the exact-count settings; its semihosting output.
fn qemu(machine: &str, elf: &Path) -> Result<String, String> {
    let mut cmd = Command::new("qemu-system-arm");
    cmd.args(["-M", machine, "-nographic", "-monitor", "none", "-serial", "none"])
        .args(["-semihosting-config", "enable=on,target=native"])
        .args(["-icount", "shift=10,align=off,sleep=off", "-kernel"])
        .arg(elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    eprintln!("+ {}", crate::setup::describe(&cmd));
    let mut child = cmd
        .spawn()
        .map_err(|e| format!("cannot start qemu-system-arm: {e}"))?;
    let start = Instant::now();
    let limit = Duration::from_secs(120);
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if start.elapsed() > limit => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(format!("QEMU {machine} did not finish within {limit:?}"));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return Err(format!("waiting for QEMU: {e}")),
        }
    }
    let out = child.wait_with_output().map_err(|e| e.to_string())?;
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    if !out.status.success() {
        return Err(format!(
            "the bench firmware failed on {machine} ({}):\n{stdout}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(stdout)
}

fn sizes(tools: &Path, elf: &Path) -> Result<Sizes, String> {
    let size_a = output(llvm(tools, "llvm-size").arg("-A").arg(elf))?;
    let dump = output(
        llvm(tools, "llvm-objdump")
            .args(["-d", "--no-show-raw-insn"])
            .arg(elf),
    )?;
    let nm = output(llvm(tools, "llvm-nm").args(["-S", "--defined-only"]).arg(elf))?;
    let g = elf::call_graph(&dump, &nm);
    let mut reachable = BTreeMap::new();
    let mut soft_float = BTreeMap::new();
    let mut panics = BTreeMap::new();
    for (key, symbol, _) in FUNCTIONS.iter() {
        if !g.functions.contains_key(*symbol) {
            continue;
        }
        let (set, indirect) = g.reachable(symbol);
        let callees: Vec<String> = set.iter().filter(|n| n != symbol).map(|n| demangle(n)).collect();
        soft_float.insert(
            key.to_string(),
            set.iter()
                .filter(|n| elf::is_f64_soft_float(n))
                .cloned()
                .collect(),
        );
        panics.insert(
            key.to_string(),
            set.iter().filter(|n| is_panic(n)).map(|n| demangle(n)).collect(),
        );
        reachable.insert(key.to_string(), (g.size_of(&set), callees, indirect));
    }
    let (all, _) = g.reachable("main");
    Ok(Sizes {
        sections: elf::sections(&size_a),
        reachable,
        soft_float,
        soft_float_in_firmware: all.into_iter().filter(|n| elf::is_f64_soft_float(n)).collect(),
        panics,
    })
}

/// A panic entry point: `core::panicking::*` or the panic handler (`rust_begin_unwind`).
fn is_panic(name: &str) -> bool {
    let d = demangle(name);
    d.contains("core::panicking") || d.contains("rust_begin_unwind")
}

/// `_ZN4core3fmt5write17h0123456789abcdefE` → `core::fmt::write` (legacy Rust mangling).
fn demangle(name: &str) -> String {
    if let Some(v0) = name.strip_prefix("_R") {
        // v0 mangling: the path's identifiers are length-prefixed after the crate hash's `_`.
        return v0
            .find('_')
            .and_then(|i| v0.get(i + 1..))
            .map(|tail| length_prefixed(tail, true).join("::"))
            .filter(|d| !d.is_empty())
            .unwrap_or_else(|| name.to_string());
    }
    let Some(rest) = name.strip_prefix("_ZN") else {
        return name.replace("..", "::");
    };
    let mut parts = length_prefixed(rest, false);
    if parts.last().is_some_and(|p| p.len() == 17 && p.starts_with('h')) {
        parts.pop();
    }
    if parts.is_empty() {
        name.to_string()
    } else {
        parts
            .join("::")
            .replace("$LT$", "<")
            .replace("$GT$", ">")
            .replace("$u20$", " ")
            .replace("$C$", ", ")
            .replace("..", "::")
    }
}

/// `17compiler_builtins3mem6memcpy…` → the identifiers, up to the first that is not one
/// (`v0`: the v0 scheme's `_` separator before identifiers starting with `_` or a digit).
fn length_prefixed(mut rest: &str, v0: bool) -> Vec<String> {
    let mut parts = Vec::new();
    loop {
        let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
        let Ok(n) = digits.parse::<usize>() else { break };
        // v0 puts a `_` between the length and an identifier that starts with `_` or a digit.
        let start = digits.len() + usize::from(v0 && rest[digits.len()..].starts_with('_'));
        let Some(seg) = rest.get(start..start + n) else {
            break;
        };
        parts.push(seg.to_string());
        rest = &rest[start + n..];
    }
    parts
}

/// The value of `pub const NAME: f32 = VALUE;` in the core's `scalar.rs`, as written there.
fn core_constant(name: &str) -> String {
    let path = root().join("controller-core").join("src").join("scalar.rs");
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines()
        .find_map(|l| {
            let rest = l.trim().strip_prefix("pub const ")?.strip_prefix(name)?;
            let value = rest.split('=').nth(1)?.trim().trim_end_matches(';');
            Some(value.trim().to_string())
        })
        .unwrap_or_else(|| "(not found)".into())
}

fn write_json(m: &Measurement) -> Result<(), String> {
    let machines: json::Report = m
        .runs
        .iter()
        .map(|(key, _, _, r)| {
            let functions = r
                .order
                .iter()
                .filter_map(|f| {
                    let (i, s) = r.max(f)?;
                    let mut e = BTreeMap::new();
                    e.insert("instructions", i);
                    e.insert("stack_bytes", s);
                    Some((f.clone(), e))
                })
                .collect();
            (key.to_string(), functions)
        })
        .collect();
    let path = json_path();
    std::fs::write(&path, json::write_report(&machines))
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// Every machine has every function with positive integer counts.
fn check_complete(text: &str) -> Result<(), String> {
    let v = json::parse(text)?;
    for (machine, _, _) in MACHINES {
        let m = v
            .get(machine)
            .ok_or_else(|| format!("cortex-m.json has no `{machine}`"))?;
        for (key, _, _) in FUNCTIONS {
            let f = m
                .get(key)
                .ok_or_else(|| format!("cortex-m.json: `{machine}` has no `{key}`"))?;
            for field in ["instructions", "stack_bytes"] {
                match f.get(field) {
                    Some(json::Value::Number(n)) if *n >= 1.0 && n.fract() == 0.0 => {}
                    other => return Err(format!("cortex-m.json: {machine}.{key}.{field} is {other:?}")),
                }
            }
        }
    }
    Ok(())
}

fn check_soft_float(s: &Sizes) -> Result<(), String> {
    if s.soft_float_in_firmware.is_empty() {
        return Err(
            "the f64 soft-float detector found nothing in the firmware, which runs an f64 reference: \
             the detector is broken"
                .into(),
        );
    }
    for key in STEP_KEYS {
        let found = s
            .soft_float
            .get(key)
            .ok_or_else(|| format!("`{key}` is not in the firmware's symbol table"))?;
        if !found.is_empty() {
            return Err(format!(
                "`{key}` reaches f64 soft-float routines: {}",
                found.join(", ")
            ));
        }
        if let Some(p) = s.panics.get(key).filter(|p| !p.is_empty()) {
            return Err(format!("`{key}` can reach a panic: {}", p.join(", ")));
        }
        if s.reachable.get(key).is_some_and(|r| r.2) {
            return Err(format!(
                "`{key}` calls through a register: the soft-float check cannot see all of it"
            ));
        }
    }
    Ok(())
}

/// (key, instructions, stack, goal instructions, met, goal stack).
fn goals(m: &Measurement) -> Vec<(&'static str, u64, u64, u64, bool, u64)> {
    let Some((_, _, _, r)) = m.runs.first() else {
        return Vec::new();
    };
    GOALS
        .iter()
        .filter_map(|(k, gi, gs)| {
            let (i, s) = r.max(k)?;
            Some((*k, i, s, *gi, i <= *gi && s <= *gs, *gs))
        })
        .collect()
}

fn table(m: &Measurement) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<34} {:>12} {:>10} {:>12} {:>10}",
        "function", "M4F instr", "M4F stack", "M7 instr", "M7 stack"
    );
    let names: Vec<String> = m.runs.first().map(|r| r.3.order.clone()).unwrap_or_default();
    for f in &names {
        let _ = write!(s, "{f:<34}");
        for (_, _, _, r) in &m.runs {
            match r.max(f) {
                Some((i, b)) => {
                    let _ = write!(s, " {i:>12} {:>10}", format!("{b} B"));
                }
                None => {
                    let _ = write!(s, " {:>12} {:>10}", "-", "-");
                }
            }
        }
        s.push('\n');
    }
    for (_, _, name, r) in &m.runs {
        for (k, why) in &r.missing {
            let _ = writeln!(s, "{name}: `{k}` not measured: {why}");
        }
    }
    s
}

/// Runs the criterion benchmarks (short measurement) and returns their table rows.
fn host_benchmarks() -> Result<String, String> {
    sh(cargo().args([
        "bench",
        "-p",
        PACKAGE,
        "--bench",
        "host",
        "--",
        "--warm-up-time",
        "1",
        "--measurement-time",
        "3",
    ]))?;
    let base = root().join("target").join("criterion");
    let mut rows = Vec::new();
    let groups =
        std::fs::read_dir(&base).map_err(|e| format!("no criterion output in {}: {e}", base.display()))?;
    let mut groups: Vec<PathBuf> = groups.filter_map(|e| e.ok().map(|e| e.path())).collect();
    groups.sort();
    for g in groups.iter().filter(|p| p.is_dir()) {
        let mut ids: Vec<PathBuf> = std::fs::read_dir(g)
            .map_err(|e| e.to_string())?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        ids.sort();
        for id in ids {
            let est = id.join("new").join("estimates.json");
            let Ok(text) = std::fs::read_to_string(&est) else {
                continue;
            };
            let v = json::parse(&text)?;
            let mean = v.get("mean").and_then(|m| m.get("point_estimate"));
            if let Some(json::Value::Number(ns)) = mean {
                let group = g
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                let name = id
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                rows.push((group, name, *ns));
            }
        }
    }
    if rows.is_empty() {
        return Err("criterion wrote no estimates".into());
    }
    let mut s = String::from("| group | implementation | mean time per step |\n| --- | --- | ---: |\n");
    for (g, n, ns) in rows {
        let _ = writeln!(s, "| {g} | {n} | {} |", fmt_ns(ns));
    }
    Ok(s)
}

fn fmt_ns(ns: f64) -> String {
    if ns >= 1000.0 {
        format!("{:.2} µs", ns / 1000.0)
    } else {
        format!("{ns:.1} ns")
    }
}

fn markdown(m: &Measurement, host: Option<&str>) -> Result<String, String> {
    let mut s = String::new();
    let w = &mut s;
    let _ = writeln!(w, "# Benchmarks\n");
    let _ = writeln!(
        w,
        "Generated by `cargo xtask bench` at commit {} — do not edit by hand (the lever history \
         comes from `firmware-example/bench/LEVERS.md`).\n",
        m.commit
    );
    let _ = writeln!(w, "## What the numbers are\n");
    let _ = writeln!(
        w,
        "Exact **instruction counts** (not cycles) from QEMU 7.2 with `-icount shift=10`: virtual time \
         advances 1024 ns per instruction and SysTick ticks at 25 MHz, so instructions = round(ticks·40/1024). \
         Each run first validates the harness on known sequences (below); a reading that is off the \
         instruction grid, two runs that disagree, or a wrong calibration fails the command. The fixed \
         call overhead (counter load, `blx`) is subtracted; a count includes the function's own return \
         and the wrapper that loads its inputs and stores its outputs. **Stack** is the high-water mark \
         below SP at the call (a painted window, scanned after the call). Each number is the maximum \
         over the issue's states θ = (0.1, 0.5, 1.5), (−0.2, 1.0, 1.2), (−0.13, 1.0, 0.81) rad, all with \
         nonzero θ̇ and x_d on the paper's circle. The steps and the servo loop are also measured at \
         θ = (0.3, 0.05, 0.04) rad, inside the damping zone near the stretched-out singularity (damped \
         least squares active, τ clipped): those are the `*_damped` rows — the worst case a servo rate \
         must allow for. The other pieces are maximised over all four states. The same binary runs on both machines; M4F and \
         M7 counts are equal because they count instructions. Cycles on silicon differ (FPU \
         divides, loads, taken branches and flash wait states cost more than one cycle): on a board, \
         the `stm32f405` build of the same bench reads DWT CYCCNT instead.\n"
    );
    let _ = writeln!(w, "## Instruction counts and stack\n");
    let _ = write!(w, "| function | what |");
    for (_, _, name, _) in &m.runs {
        let _ = write!(w, " {name} instructions | stack |");
    }
    let _ = writeln!(w, " per state (M4F) |");
    let _ = write!(w, "| --- | --- |");
    for _ in &m.runs {
        let _ = write!(w, " ---: | ---: |");
    }
    let _ = writeln!(w, " --- |");
    for (key, _, what) in FUNCTIONS.iter() {
        let _ = write!(w, "| `{key}` | {what} |");
        let mut present = false;
        for (_, _, _, r) in &m.runs {
            match r.max(key) {
                Some((i, b)) => {
                    present = true;
                    let _ = write!(w, " {i} | {b} B |");
                }
                None => {
                    let _ = write!(w, " missing | missing |");
                }
            }
        }
        let per_state = m
            .runs
            .first()
            .and_then(|r| r.3.functions.get(*key))
            .map(|v| {
                v.iter()
                    .map(|x| x.instructions.to_string())
                    .collect::<Vec<_>>()
                    .join(" / ")
            })
            .unwrap_or_default();
        let _ = writeln!(w, " {per_state} |");
        if !present {
            let why = m
                .runs
                .first()
                .and_then(|r| r.3.missing.iter().find(|(k, _)| k == key).map(|(_, w)| w.clone()))
                .unwrap_or_else(|| "not built into the bench firmware".into());
            let _ = writeln!(w, "\n> `{key}` is **missing**: {why}\n");
        }
    }
    let _ = writeln!(w);
    let _ = writeln!(w, "## Goals of issue 5 (M4F)\n");
    let _ = writeln!(
        w,
        "| function | instructions | goal | stack | goal | met |\n| --- | ---: | ---: | ---: | ---: | --- |"
    );
    for (k, i, st, gi, met, gs) in goals(m) {
        let _ = writeln!(
            w,
            "| `{k}` | {i} | ≤ {gi} | {st} B | ≤ {gs} B | {} |",
            if met { "yes" } else { "no" }
        );
    }
    let _ = writeln!(
        w,
        "\nFor comparison, the hand-written C adaptive step (gcc 12 -O2 -ffast-math, newlib sinf/cosf) \
         takes 740–840 instructions and 150 B of stack on the M4F (figure given in the issue, not \
         measured here).\n"
    );
    let _ = writeln!(w, "## Accuracy of the f32 step on the target\n");
    let _ = writeln!(
        w,
        "τ of the f32 step as executed on the emulated M4F against the f64 controller (soft-float, \
         same firmware) at the same state: ‖τ₃₂ − τ₆₄‖∞ / ‖τ₆₄‖∞. Goal: < 1e-4 at the issue's states. \
         f32 sin/cos: `scalar::sin_cos_f32`, absolute error bound `SIN_COS_F32_MAX_ERROR` = {} for \
         |x| ≤ `SIN_COS_F32_RANGE` = {} (read from `controller-core/src/scalar.rs`, checked by its test).\n",
        core_constant("SIN_COS_F32_MAX_ERROR"),
        core_constant("SIN_COS_F32_RANGE"),
    );
    let _ = writeln!(
        w,
        "| step | state 1 | state 2 | state 3 | damped state 4 |\n| --- | ---: | ---: | ---: | ---: |"
    );
    if let Some((_, _, _, r)) = m.runs.first() {
        let mut keys: Vec<&str> = Vec::new();
        for t in &r.torques {
            if !keys.contains(&t.function.as_str()) {
                keys.push(&t.function);
            }
        }
        for k in keys {
            let _ = write!(w, "| `{k}` |");
            for st in 0..4 {
                match r.torques.iter().find(|t| t.function == k && t.state == st) {
                    Some(t) => {
                        let _ = write!(w, " {:.1e} |", protocol::relative_error(t));
                    }
                    None => {
                        let _ = write!(w, " - |");
                    }
                }
            }
            let _ = writeln!(w);
        }
        let worst = r
            .torques
            .iter()
            .filter(|t| t.state < REQUIRED_STATES)
            .map(protocol::relative_error)
            .fold(0.0, f64::max);
        let damped = r
            .torques
            .iter()
            .filter(|t| t.state >= REQUIRED_STATES)
            .map(protocol::relative_error)
            .fold(0.0, f64::max);
        let _ = writeln!(
            w,
            "\nWorst at the issue's states: {worst:.1e} ({}). In the damping zone (state 4, not part of \
             the goal: J⁺ damped, τ partly clipped to the 100 N·m limit) the worst is {damped:.1e}.\n",
            if worst < 1e-4 { "goal met" } else { "goal NOT met" }
        );
    }
    let _ = writeln!(w, "## Size\n");
    let sec = &m.sizes.sections;
    let get = |k: &str| sec.get(k).copied().unwrap_or(0);
    let _ = writeln!(
        w,
        "Code reachable from each measured function in the linked firmware (static call graph of \
         `llvm-objdump -d`, sizes from `llvm-nm -S`; fat LTO inlines the core into each wrapper, so \
         this is the Flash a firmware with only that call would hold). RAM: the controller object \
         plus the stack high-water mark above.\n"
    );
    let _ = writeln!(
        w,
        "| function | Flash (code) | not-inlined callees |\n| --- | ---: | --- |"
    );
    for (key, _, _) in FUNCTIONS.iter() {
        if let Some((bytes, callees, _)) = m.sizes.reachable.get(*key) {
            let c = if callees.is_empty() {
                "none".to_string()
            } else {
                callees.join(", ")
            };
            let _ = writeln!(w, "| `{key}` | {bytes} B | {c} |");
        }
    }
    if let Some((_, _, _, r)) = m.runs.first() {
        if let Some(b) = r.ram.get("controller") {
            let _ = writeln!(
                w,
                "\n`Controller<f32, AnySubTask<f32>>` (configuration, sub-task and φ̂): {b} B of RAM."
            );
        }
    }
    let _ = writeln!(
        w,
        "\nWhole bench firmware (`llvm-size -A`, harness, f64 reference and formatting included): \
         .text {} B, .rodata {} B, .data {} B, .bss {} B.\n",
        get(".text"),
        get(".rodata"),
        get(".data"),
        get(".bss")
    );
    let _ = writeln!(w, "## Hidden costs: f64 soft-float\n");
    let clean = STEP_KEYS
        .iter()
        .all(|k| m.sizes.soft_float.get(*k).is_some_and(|v| v.is_empty()));
    let _ = writeln!(
        w,
        "No `__aeabi_d*` (or other f64 soft-float routine) is reachable from any step on thumbv7em: **{}**. \
         Checked by `cargo xtask test` on the call graph; as a control, the same detector finds {} f64 \
         routines reachable from the firmware's `main` (its f64 reference): {}.\n",
        if clean { "pass" } else { "FAIL" },
        m.sizes.soft_float_in_firmware.len(),
        m.sizes.soft_float_in_firmware.join(", ")
    );
    let _ = writeln!(w, "## Hidden costs: reachable panics\n");
    let _ = writeln!(
        w,
        "Panic entry points (`core::panicking::*`, the panic handler) reachable in the call graph; the \
         steps must reach none (checked by `cargo xtask test`).\n"
    );
    let _ = writeln!(w, "| function | reachable panic paths |\n| --- | --- |");
    for (key, _, _) in FUNCTIONS.iter() {
        if let Some(p) = m.sizes.panics.get(*key) {
            let list = if p.is_empty() {
                "none".to_string()
            } else {
                p.join(", ")
            };
            let _ = writeln!(w, "| `{key}` | {list} |");
        }
    }
    let _ = writeln!(w);
    let _ = writeln!(w, "## Harness validation (this run)\n");
    let _ = writeln!(w, "| sequence | machine | instructions (measured / known) | stack (measured / known) |\n| --- | --- | --- | --- |");
    for (_, _, name, r) in &m.runs {
        for (n, gi, wi, gs, ws) in &r.calibration {
            let _ = writeln!(w, "| `{n}` | {name} | {gi} / {wi} | {gs} / {ws} B |");
        }
    }
    if let Some((_, _, _, r)) = m.runs.first() {
        let _ = writeln!(
            w,
            "\nFixed call overhead subtracted: {} instructions.\n",
            r.overhead
        );
    }
    let _ = writeln!(w, "## Host (criterion)\n");
    match host {
        Some(h) => {
            let _ = writeln!(
                w,
                "One `cargo bench -p cortex-m-bench --bench host` run on the x86_64 host, short measurement \
                 (1 s warm-up, 3 s), state 1: the core's step in f32 and f64 against the naive first version \
                 a user might write (nalgebra dynamic matrices, SVD pseudo-inverse, P, d(J⁺)/dt, C and the \
                 3×12 Y formed as matrices: `firmware-example/bench/benches/naive.rs`; the test \
                 `naive_baseline` checks it gives the core's τ and φ̂ to 1e-9).\n"
            );
            let _ = writeln!(w, "{h}");
        }
        None => {
            let _ = writeln!(w, "Not run in this regeneration (`--no-host`).\n");
        }
    }
    let levers = root().join("firmware-example").join("bench").join("LEVERS.md");
    if let Ok(text) = std::fs::read_to_string(&levers) {
        let _ = writeln!(w, "{}", text.trim_end());
        let _ = writeln!(w);
    }
    let _ = writeln!(w, "\n## Reproduce\n");
    let _ = writeln!(
        w,
        "```sh\ncargo xtask bench            # firmware build, QEMU M4F + M7, JSON, this file, criterion\n\
         cargo xtask bench --no-host  # without the host benchmarks\n\
         cargo xtask test             # includes the bench: harness validation, JSON complete, no f64 soft-float\n\
         # by hand:\n\
         cargo build -p cortex-m-bench --target thumbv7em-none-eabihf --release\n\
         qemu-system-arm -M mps2-an386 -nographic -semihosting-config enable=on,target=native \\\n  \
         -icount shift=10,align=off,sleep=off -kernel target/thumbv7em-none-eabihf/release/cortex-m-bench\n\
         cargo build -p cortex-m-bench --target thumbv7em-none-eabihf --release --features stm32f405  # DWT, board\n\
         cargo bench -p cortex-m-bench --bench host\n```\n\n\
         Raw firmware output: `target/bench/cortex-m4f.log`, `target/bench/cortex-m7.log`; \
         numbers: `target/bench/cortex-m.json`."
    );
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demangles_legacy_names() {
        assert_eq!(
            demangle("_ZN4core3fmt5write17h0123456789abcdefE"),
            "core::fmt::write"
        );
        assert_eq!(demangle("__aeabi_memcpy"), "__aeabi_memcpy");
        assert_eq!(
            demangle("_RNvNtCs7NhdfSRABLd_17compiler_builtins3mem6memcpy"),
            "compiler_builtins::mem::memcpy"
        );
        assert_eq!(
            demangle("_RNvNtCs7ldSeZOOJos_4core9panicking9panic_fmt"),
            "core::panicking::panic_fmt"
        );
        assert!(is_panic("_RNvNtCs7ldSeZOOJos_4core9panicking9panic_fmt"));
        assert!(is_panic("_RNvCsfLfy6EI15iL_7___rustc17rust_begin_unwind"));
        assert!(!is_panic(
            "_ZN15controller_core6scalar11sin_cos_f3217h0123456789abcdefE"
        ));
    }

    #[test]
    fn an_incomplete_report_fails_the_check() {
        let mut full = String::from("{");
        for (mi, (machine, _, _)) in MACHINES.iter().enumerate() {
            if mi > 0 {
                full.push(',');
            }
            full.push_str(&format!("\"{machine}\": {{"));
            for (fi, (key, _, _)) in FUNCTIONS.iter().enumerate() {
                if fi > 0 {
                    full.push(',');
                }
                full.push_str(&format!(
                    "\"{key}\": {{\"instructions\": 10, \"stack_bytes\": 8}}"
                ));
            }
            full.push('}');
        }
        full.push('}');
        check_complete(&full).unwrap();
        assert!(check_complete(&full.replace("\"emk_step\"", "\"emk\"")).is_err());
        assert!(check_complete(&full.replacen("\"instructions\": 10", "\"instructions\": 0", 1)).is_err());
        assert!(check_complete(&full.replace("cortex-m7", "m7")).is_err());
    }
}
