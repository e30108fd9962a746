//! `cargo xtask qemu [--start-time S]`: the firmware closed loop on QEMU netduinoplus2 (an
//! STM32F405, Cortex-M4F).
//!
//! Builds `firmware-example`'s `qemu-closed-loop` binary for thumbv7em-none-eabihf in
//! release, runs it under QEMU with `-icount` (simulated time = instruction time, so the run
//! is deterministic), decodes its defmt output with `defmt-print`, and ends with
//! `qemu closed loop: max|e| 10-20 s = <value> mm, faults = <n>`. `--start-time S` starts
//! the loop's trajectory clock at S seconds (passed as the semihosting command line).
//! After the 20 s the firmware demonstrates the supervisor — a wall the tip meets, then (re-
//! armed) a frozen encoder on joint 2 — and the last line also says what it detected:
//! `…; wall: <fault> after <t> ms of contact; joint 2's encoder frozen: <fault> after <t> ms,
//! tip <d> mm off the path`.
//! Before that last line it runs the QEMU session (`session.rs`: the same firmware driven
//! over its UART by servoctl's client) and prints its line, `qemu session: …`.

use crate::emulator::Qemu;
use crate::setup::{cargo, ensure_defmt_print, ensure_qemu, ensure_thumb_target, run as sh, target_dir};
use serde::{Deserialize, Serialize};
use std::time::Duration;

const TARGET: &str = "thumbv7em-none-eabihf";
const BIN: &str = "qemu-closed-loop";
/// Must match `ICOUNT_SHIFT` in the binary: 2 ns of virtual time per instruction.
const ICOUNT_SHIFT: u32 = 1;
/// `cargo xtask test` fails unless the true end-effector error after 10 s stays below this
/// (the run measures ≈ 0.20 mm; the paper's continuous-time loop tracks to well under 1 mm).
pub const MAX_ERROR_BOUND_MM: f64 = 1.0;
/// A run that takes longer than this in wall time is killed.
const WALL_LIMIT: Duration = Duration::from_secs(300);

/// The numbers of the `RESULT` line.
#[derive(Debug, Default, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    pub max_error_mm: f64,
    pub faults: u64,
    pub dropped: u64,
    pub steps: u64,
    pub step_max_instr: u64,
    pub deadline_instr: u64,
    pub isr_overruns: u64,
    pub plant_failures: u64,
    pub wall_seconds: f64,
    /// The supervisor demonstration after the tracking run: the fault code the wall latched
    /// (0: none), ms from the first contact, the tip's distance from the path then, mm.
    #[serde(default)]
    pub collision_code: u64,
    #[serde(default)]
    pub collision_ms: f64,
    #[serde(default)]
    pub collision_tip_mm: f64,
    /// The same for joint 2's frozen encoder, from the freeze.
    #[serde(default)]
    pub stuck_code: u64,
    #[serde(default)]
    pub stuck_ms: f64,
    #[serde(default)]
    pub stuck_tip_mm: f64,
    /// Events before their phase's fault, plus a refused re-arm.
    #[serde(default)]
    pub demo_false_alarms: u64,
    /// The longest step of the whole run, the reactions' ticks included.
    #[serde(default)]
    pub demo_step_max_instr: u64,
}

fn field(line: &str, key: &str) -> Result<f64, String> {
    line.split_whitespace()
        .find_map(|kv| kv.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
        .ok_or_else(|| format!("`{key}` missing from the result line `{line}`"))?
        .parse::<f64>()
        .map_err(|e| format!("`{key}` in `{line}`: {e}"))
}

fn parse(line: &str) -> Result<Outcome, String> {
    let n = |k: &str| field(line, k).map(|v| v as u64);
    Ok(Outcome {
        max_error_mm: field(line, "max_e_mm")?,
        faults: n("faults")?,
        dropped: n("dropped")?,
        steps: n("steps")?,
        step_max_instr: n("step_max_instr")?,
        deadline_instr: n("deadline_instr")?,
        isr_overruns: n("isr_overruns")?,
        plant_failures: n("plant_failures")?,
        wall_seconds: 0.0,
        collision_code: n("collision_code")?,
        collision_ms: field(line, "collision_ms")?,
        collision_tip_mm: field(line, "collision_tip_mm")?,
        stuck_code: n("stuck_code")?,
        stuck_ms: field(line, "stuck_ms")?,
        stuck_tip_mm: field(line, "stuck_tip_mm")?,
        demo_false_alarms: n("demo_false_alarms")?,
        demo_step_max_instr: n("demo_step_max_instr")?,
    })
}

/// Builds and runs the closed loop; returns its result line's numbers.
pub fn closed_loop() -> Result<Outcome, String> {
    closed_loop_at("0")
}

/// The closed loop with its trajectory clock started at `start_time` seconds.
pub fn closed_loop_at(start_time: &str) -> Result<Outcome, String> {
    let elf = build()?;
    let start_arg = format!("start-time={start_time}");
    let mut errors = Vec::new();
    let finished = Qemu {
        machine: "netduinoplus2",
        kernel: &elf,
        icount_shift: Some(ICOUNT_SHIFT),
        args: &[BIN, &start_arg],
        extra: &[],
        defmt: true,
        wall_limit: WALL_LIMIT,
    }
    .run(&mut |line| {
        eprintln!("  {line}");
        if !line.contains("RESULT ") && line.contains("ERROR") {
            errors.push(line.to_string());
        }
    })
    .map_err(|e| format!("{e}\nerrors: {errors:?}"))?;
    let line = finished
        .lines
        .iter()
        .rev()
        .find_map(|l| l.find("RESULT ").map(|pos| l[pos..].to_string()))
        .ok_or("the firmware printed no RESULT line")?;
    let mut outcome = parse(&line)?;
    outcome.wall_seconds = finished.wall_seconds;
    let path = outcome_path();
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(&outcome).map_err(|e| e.to_string())?;
    std::fs::write(&path, text + "\n").map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(outcome)
}

/// Builds the QEMU firmware (release, defmt at info); its ELF.
fn build() -> Result<std::path::PathBuf, String> {
    ensure_thumb_target()?;
    ensure_qemu()?;
    ensure_defmt_print()?;
    sh(cargo()
        .args([
            "build",
            "-p",
            "firmware-example",
            "--features",
            "qemu",
            "--bin",
            BIN,
        ])
        .args(["--target", TARGET, "--release"])
        .env("DEFMT_LOG", "info"))?;
    Ok(target_dir().join(TARGET).join("release").join(BIN))
}

/// The QEMU session (see `session.rs`) on the QEMU firmware; its numbers are also written
/// to `<target>/qemu/session.json`.
pub fn session() -> Result<crate::session::SessionOutcome, String> {
    let elf = build()?;
    let o = crate::session::run(&elf, ICOUNT_SHIFT, BIN)?;
    crate::session::save(&o)?;
    eprintln!(
        "  session: {:.1} s wall; new path max|e| {:.3} mm, x_d {:.4} mm off the circle ({} samples); \
         fault {:#06x} ({}); tick with telemetry at full rate / none: step max {} / {} instructions \
         (status {} / {}), tick handler max {} / {}, latency max {} / {}, command-task lock max {} / {} \
         ({} / {} windows); {} telemetry \
         frames lost on the link; {} bad frames sent",
        o.wall_seconds,
        o.tracking_max_error_mm,
        o.tracking_off_circle_mm,
        o.tracking_samples,
        o.fault_code,
        o.fault_text,
        o.full_rate.step_max,
        o.no_telemetry.step_max,
        o.full_rate.step_max_status,
        o.no_telemetry.step_max_status,
        o.full_rate.isr_max,
        o.no_telemetry.isr_max,
        o.full_rate.latency_max,
        o.no_telemetry.latency_max,
        o.full_rate.lock_max,
        o.no_telemetry.lock_max,
        o.full_rate.windows,
        o.no_telemetry.windows,
        o.telemetry_lost,
        o.bad_frames_sent
    );
    Ok(o)
}

/// The last closed loop's numbers, for the README's generated sections.
pub fn outcome_path() -> std::path::PathBuf {
    target_dir().join("qemu").join("closed-loop.json")
}

fn summary(o: &Outcome) -> String {
    format!(
        "qemu closed loop: max|e| 10-20 s = {:.3} mm, faults = {}; wall: {:#06x} after {:.1} ms of contact; \
         joint 2's encoder frozen: {:#06x} after {:.1} ms, tip {:.2} mm off the path",
        o.max_error_mm, o.faults, o.collision_code, o.collision_ms, o.stuck_code, o.stuck_ms, o.stuck_tip_mm
    )
}

/// The supervision bounds the demonstration checks: the wall is a collision within
/// 20 ms of contact, the frozen encoder is found on joint 2 with the tip < 20 mm off the
/// path, and nothing fires before its fault.
pub fn demo_problems(o: &Outcome) -> Vec<String> {
    let mut p = Vec::new();
    if o.collision_code >> 8 != 0x07 || o.collision_ms.is_nan() || o.collision_ms >= 20.0 {
        p.push(format!(
            "wall: fault {:#06x} after {} ms (a collision within 20 ms expected)",
            o.collision_code, o.collision_ms
        ));
    }
    if o.stuck_code != 0x0101 || o.stuck_tip_mm.is_nan() || o.stuck_tip_mm >= 20.0 {
        p.push(format!(
            "frozen encoder: fault {:#06x}, tip {} mm off (0x0101 with the tip < 20 mm expected)",
            o.stuck_code, o.stuck_tip_mm
        ));
    }
    if o.demo_false_alarms != 0 {
        p.push(format!(
            "{} supervisor events before their fault",
            o.demo_false_alarms
        ));
    }
    p
}

pub fn run(args: &[String]) -> Result<(), String> {
    if let [flag] = args {
        if flag == "--session" {
            println!("{}", session()?.line());
            return Ok(());
        }
    }
    let start_time = match args {
        [] => "0".to_string(),
        [flag, s]
            if flag == "--start-time"
                && !s.is_empty()
                && s.chars().all(|c| c.is_ascii_digit() || c == '.') =>
        {
            s.clone()
        }
        _ => {
            return Err(format!(
                "usage: `cargo xtask qemu [--start-time SECONDS | --session]` (got `{}`)",
                args.join(" ")
            ))
        }
    };
    let session = session()?;
    let o = closed_loop_at(&start_time)?;
    println!("{}", session.line());
    eprintln!(
        "  {} steps at 10 kHz of simulated time in {:.1} s wall; step max {} of {} instructions; \
         {} frames dropped",
        o.steps, o.wall_seconds, o.step_max_instr, o.deadline_instr, o.dropped
    );
    println!("{}", summary(&o));
    Ok(())
}

/// The firmware's MCU builds, clippy-clean: the library alone (no_std, with and without
/// defmt), the QEMU binary and the STM32F405 board binary (which cannot run here).
pub fn thumb_builds() -> Result<(), String> {
    ensure_thumb_target()?;
    let thumb = ["--target", TARGET, "--release"];
    let strict = ["--", "-D", "warnings"];
    for features in ["defmt", "qemu", "stm32f405"] {
        sh(cargo()
            .args(["clippy", "-p", "firmware-example", "--features", features])
            .args(thumb)
            .args(strict))?;
    }
    sh(cargo().args(["build", "-p", "firmware-example"]).args(thumb))?;
    sh(cargo()
        .args([
            "build",
            "-p",
            "firmware-example",
            "--features",
            "stm32f405",
            "--bin",
            "stm32f405-servo",
        ])
        .args(thumb))?;
    Ok(())
}

/// Part of `cargo xtask test`: the MCU builds, then the closed loop must track (max|e| after
/// 10 s below [`MAX_ERROR_BOUND_MM`]) with no fault, every injected bad frame dropped, every
/// step run and no simulation overrun.
pub fn check_in_test() -> Result<Outcome, String> {
    thumb_builds()?;
    let s = session()?;
    println!("{} ({:.1} s wall)", s.line(), s.wall_seconds);
    let o = closed_loop()?;
    println!("{} ({:.1} s wall)", summary(&o), o.wall_seconds);
    let mut problems = s.problems();
    if o.max_error_mm.is_nan() || o.max_error_mm >= MAX_ERROR_BOUND_MM {
        problems.push(format!(
            "max|e| {} mm ≥ {} mm",
            o.max_error_mm, MAX_ERROR_BOUND_MM
        ));
    }
    if o.faults != 0 {
        problems.push(format!("{} faults", o.faults));
    }
    // The binary injects one bad frame every 1000 ticks: each must be dropped, none may trip.
    if o.dropped != o.steps / 1000 {
        problems.push(format!(
            "{} frames dropped, {} injected",
            o.dropped,
            o.steps / 1000
        ));
    }
    if o.steps != 200_000 {
        problems.push(format!("{} steps instead of 200000", o.steps));
    }
    problems.extend(demo_problems(&o));
    if o.isr_overruns != 0 || o.plant_failures != 0 {
        problems.push(format!(
            "simulation overruns {} / plant failures {}",
            o.isr_overruns, o.plant_failures
        ));
    }
    if problems.is_empty() {
        Ok(o)
    } else {
        Err(format!("QEMU closed loop failed: {}", problems.join("; ")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_result_line() {
        let o = parse(
            "RESULT max_e_mm=0.2013 faults=0 dropped=3 steps=200000 step_max_instr=2980 \
             step_last_instr=2940 deadline_instr=13440 subtask_max_rad=0.00025 isr_overruns=0 \
             plant_failures=0 collision_code=1794 collision_ms=9.5 collision_tip_mm=0.3 \
             stuck_code=257 stuck_ms=25 stuck_tip_mm=0.1 demo_false_alarms=0 demo_step_max_instr=4000",
        )
        .unwrap();
        assert!(demo_problems(&o).is_empty());
        let late = Outcome {
            collision_ms: f64::NAN,
            ..o.clone()
        };
        assert_eq!(demo_problems(&late).len(), 1);
        assert_eq!(
            (o.faults, o.dropped, o.steps, o.deadline_instr),
            (0, 3, 200_000, 13_440)
        );
        assert!((o.max_error_mm - 0.2013).abs() < 1e-12);
        assert!(parse("RESULT faults=0").is_err());
    }
}
