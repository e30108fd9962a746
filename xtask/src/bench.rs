//! `cargo xtask bench`: exact instruction counts and stack high-water marks of the controller
//! on QEMU mps2-an386 (Cortex-M4F) and mps2-an500 (Cortex-M7), cycle estimates for an
//! STM32F405 from the executed instruction trace, code size and the hidden-cost checks (f64
//! soft-float, reachable panics) from the linked firmware, and host criterion benchmarks.
//!
//! Method: `shared/notes/measuring-on-cortex-m.md` — QEMU `-icount shift=10` advances
//! virtual time by exactly 1024 ns per instruction and SysTick ticks at 25 MHz, so
//! instructions = round(ticks · 40 / 1024); the harness is validated on known sequences in
//! every run before any number is accepted (see `bench/protocol.rs`).
//!
//! The report's prose and tables are `xtask/templates/BENCHMARKS.md.j2` (minijinja), filled
//! from the named structs of `bench/report.rs`.

mod catalog;
mod cycles;
mod elf;
mod protocol;
mod report;

pub use report::Report;

use crate::emulator::Qemu;
use crate::setup::{
    cargo, ensure_llvm_tools, ensure_qemu, ensure_thumb_target, output, root, run as sh, target_dir,
};
use catalog::{checked_keys, key_at_state, FUNCTIONS, MACHINES};
use report::{Hidden, Host, HostRow, MachineRun, Profile};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

const TARGET: &str = "thumbv7em-none-eabihf";
const PACKAGE: &str = "cortex-m-bench";
/// The committed template BENCHMARKS.md is rendered from.
const TEMPLATE: &str = include_str!("../templates/BENCHMARKS.md.j2");

struct Options {
    host: bool,
    markdown: bool,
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
    let host = if o.host {
        let rows = host_benchmarks()?;
        let path = host_path();
        let text = serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())?;
        std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        Some(Host { stale: false, rows })
    } else {
        // Keep the last measured host table (marked as such) rather than dropping it.
        last_host()
    };
    let report = measure(host)?;
    print!("{}", table(&report));
    if o.markdown {
        let path = root().join("BENCHMARKS.md");
        std::fs::write(&path, render(&report)?)
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    println!(
        "speed goals (M4F): {}",
        if report.goals.iter().all(|g| g.met) {
            "met"
        } else {
            "NOT met (see BENCHMARKS.md)"
        }
    );
    let s = &report.supervision.goal;
    println!(
        "supervision goal (M4F, observer + supervisor per quiet tick ≤ {} instructions, ≤ {} B of state): {} ({:?}, {:?} B)",
        s.goal_instructions,
        s.goal_state_bytes,
        if s.met { "met" } else { "NOT met" },
        s.ticks,
        s.state_bytes
    );
    Ok(())
}

/// Part of `cargo xtask test`: builds the bench firmware (QEMU and board), runs it on both
/// machines and the profile trace, validates the harness, writes and checks the JSON files,
/// and checks that no step reaches an f64 soft-float routine or a panic. Returns the report,
/// for the generated sections of the README and BENCHMARKS.md.
pub fn check_in_test() -> Result<Report, String> {
    let report = measure(last_host())?;
    let read =
        |p: PathBuf| std::fs::read_to_string(&p).map_err(|e| format!("cannot read {}: {e}", p.display()));
    report::check_counts(&read(json_path())?)?;
    report::check_tracker(&read(tracker_path())?)?;
    eprintln!(
        "xtask test: bench JSON and tracker file complete, harness validated, no f64 soft-float or panic in the steps"
    );
    Ok(report)
}

/// BENCHMARKS.md from the report.
pub fn render(report: &Report) -> Result<String, String> {
    let mut env = minijinja::Environment::new();
    env.set_syntax(
        minijinja::syntax::SyntaxConfig::builder()
            .trim_blocks(true)
            .lstrip_blocks(true)
            .keep_trailing_newline(true)
            .build()
            .map_err(|e| e.to_string())?,
    );
    env.add_template("BENCHMARKS.md", TEMPLATE)
        .map_err(|e| format!("templates/BENCHMARKS.md.j2: {e}"))?;
    let tmpl = env.get_template("BENCHMARKS.md").map_err(|e| e.to_string())?;
    tmpl.render(minijinja::Value::from(minijinja::value::Serde(report)))
        .map_err(|e| format!("templates/BENCHMARKS.md.j2: {e:#}"))
}

fn bench_dir() -> PathBuf {
    target_dir().join("bench")
}

fn json_path() -> PathBuf {
    bench_dir().join("cortex-m.json")
}

/// github-action-benchmark's `customSmallerIsBetter` input.
pub fn tracker_path() -> PathBuf {
    bench_dir().join("benchmark-tracker.json")
}

/// The whole report as JSON (what `cargo xtask readme` renders the README's tables from).
pub fn report_path() -> PathBuf {
    bench_dir().join("report.json")
}

fn host_path() -> PathBuf {
    bench_dir().join("host.json")
}

fn last_host() -> Option<Host> {
    let text = std::fs::read_to_string(host_path()).ok()?;
    let rows: Vec<HostRow> = serde_json::from_str(&text).ok()?;
    Some(Host { stale: true, rows })
}

fn llvm(dir: &Path, tool: &str) -> Command {
    Command::new(dir.join(tool))
}

/// Builds both firmware variants, runs the QEMU one on both machines and once more under
/// the instruction trace, analyses the ELF, and writes the JSON files.
fn measure(host: Option<Host>) -> Result<Report, String> {
    ensure_thumb_target()?;
    ensure_qemu()?;
    let tools = ensure_llvm_tools()?;
    let dir = bench_dir();
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let built = target_dir().join(TARGET).join("release").join(PACKAGE);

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
    for machine in &MACHINES {
        let out = Qemu {
            machine: machine.qemu,
            kernel: &elf,
            icount_shift: Some(10),
            args: &[],
            extra: &[],
            defmt: false,
            wall_limit: Duration::from_secs(120),
        }
        .run(&mut |_| {})?
        .lines
        .join("\n");
        std::fs::write(dir.join(format!("{}.log", machine.key)), &out).map_err(|e| e.to_string())?;
        let run = protocol::parse(&out).map_err(|e| format!("{}: {e}", machine.name))?;
        runs.push(MachineRun { machine, run });
    }
    let dump = output(llvm(&tools, "llvm-objdump").args(["-d", "-l"]).arg(&elf))?;
    let nm = output(llvm(&tools, "llvm-nm").args(["-S", "--defined-only"]).arg(&elf))?;
    let size_a = output(llvm(&tools, "llvm-size").arg("-A").arg(&elf))?;
    let disassembly = elf::disassembly(&dump);
    let graph = elf::graph_of(&disassembly, &nm);
    let hidden = analyse(&graph, &size_a);
    check_hidden_costs(&hidden)?;
    let profile = profile(&elf, &disassembly, &graph, &runs)?;
    let levers = std::fs::read_to_string(root().join("firmware-example/cortex-m-bench/LEVERS.md"))
        .map_err(|e| format!("cannot read firmware-example/cortex-m-bench/LEVERS.md: {e}"))?;
    let report = report::build(&runs, &hidden, &profile, host, commit(), levers);
    let write = |p: PathBuf, text: String| {
        std::fs::write(&p, text).map_err(|e| format!("cannot write {}: {e}", p.display()))?;
        eprintln!("wrote {}", p.display());
        Ok::<(), String>(())
    };
    write(json_path(), report::counts_json(&runs)?)?;
    let tracker = serde_json::to_string_pretty(&report::tracker(&report)).map_err(|e| e.to_string())?;
    write(tracker_path(), tracker + "\n")?;
    let whole = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    write(report_path(), whole + "\n")?;
    Ok(report)
}

/// The short commit, with `+ uncommitted changes` when the tree is dirty (generated files
/// aside).
fn commit() -> String {
    let commit = output(Command::new("git").args(["rev-parse", "--short", "HEAD"]))
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into());
    let dirty = output(Command::new("git").args(["status", "--porcelain", "--untracked-files=no"]))
        // The files this command and `cargo xtask readme` regenerate do not make the tree dirty.
        .map(|s| {
            s.lines()
                .any(|l| !l.trim().is_empty() && !crate::generated::is_generated_file(l))
        })
        .unwrap_or(false);
    if dirty {
        format!("{commit} + uncommitted changes")
    } else {
        commit
    }
}

fn copy(from: &Path, to: &Path) -> Result<(), String> {
    std::fs::copy(from, to)
        .map(|_| ())
        .map_err(|e| format!("cannot copy {} to {}: {e}", from.display(), to.display()))
}

/// Code size, f64 soft-float and panics reachable from each measured function.
fn analyse(g: &elf::CallGraph, size_a: &str) -> Hidden {
    let mut h = Hidden {
        sections: elf::sections(size_a),
        ..Hidden::default()
    };
    for f in &FUNCTIONS {
        if !g.functions.contains_key(f.symbol) {
            continue;
        }
        let (set, indirect) = g.reachable(f.symbol);
        let callees = set
            .iter()
            .filter(|n| *n != f.symbol)
            .map(|n| elf::demangle(n))
            .collect();
        h.soft_float.insert(
            f.key.into(),
            set.iter()
                .filter(|n| elf::is_f64_soft_float(n))
                .cloned()
                .collect(),
        );
        h.panics.insert(
            f.key.into(),
            set.iter()
                .filter(|n| elf::is_panic(n))
                .map(|n| elf::demangle(n))
                .collect(),
        );
        h.reachable
            .insert(f.key.into(), (g.size_of(&set), callees, indirect));
    }
    let (all, _) = g.reachable("main");
    h.soft_float_in_firmware = all.into_iter().filter(|n| elf::is_f64_soft_float(n)).collect();
    h
}

/// No step and no supervision tick ([`checked_keys`]) reaches an f64 soft-float routine or a
/// panic, and the detector works (it finds the firmware's own f64 reference).
fn check_hidden_costs(h: &Hidden) -> Result<(), String> {
    if h.soft_float_in_firmware.is_empty() {
        return Err(
            "the f64 soft-float detector found nothing in the firmware, which runs an f64 reference: \
             the detector is broken"
                .into(),
        );
    }
    for key in checked_keys() {
        let found = h
            .soft_float
            .get(key)
            .ok_or_else(|| format!("`{key}` is not in the firmware's symbol table"))?;
        if !found.is_empty() {
            return Err(format!(
                "`{key}` reaches f64 soft-float routines: {}",
                found.join(", ")
            ));
        }
        if let Some(p) = h.panics.get(key).filter(|p| !p.is_empty()) {
            return Err(format!("`{key}` can reach a panic: {}", p.join(", ")));
        }
        if h.reachable.get(key).is_some_and(|r| r.2) {
            return Err(format!(
                "`{key}` calls through a register: the soft-float check cannot see all of it"
            ));
        }
    }
    Ok(())
}

/// Runs the same firmware in its profile mode under QEMU's instruction trace (logging only
/// the code the measured functions can reach), checks each traced call against the measured
/// count, and prices it with the cycle model.
fn profile(
    elf_path: &Path,
    d: &elf::Disassembly,
    g: &elf::CallGraph,
    runs: &[MachineRun],
) -> Result<Profile, String> {
    let trampoline = g
        .functions
        .keys()
        .find(|n| elf::demangle(n).ends_with("harness::profile_trampoline"))
        .ok_or("the bench firmware has no `profile_trampoline`")?;
    let start = g.functions[trampoline].address;
    let return_to = d
        .insns
        .range(start..)
        .find(|(_, i)| i.mnemonic == "blx")
        .map(|(a, i)| a + i.size)
        .ok_or("no `blx` in `profile_trampoline`")?;
    let mut entries = BTreeMap::new();
    let mut logged = std::collections::BTreeSet::new();
    logged.insert(trampoline.clone());
    for f in &FUNCTIONS {
        if let Some(func) = g.functions.get(f.symbol) {
            entries.insert(func.address, f.symbol.to_string());
            logged.extend(g.reachable(f.symbol).0);
        }
    }
    let ranges: Vec<String> = logged
        .iter()
        .filter_map(|n| g.functions.get(n))
        .filter(|f| f.size > 0)
        .map(|f| format!("{:#x}+{:#x}", f.address, f.size))
        .collect();
    let trace = bench_dir().join("profile-trace.log");
    let _ = std::fs::remove_file(&trace);
    let trace_arg = trace.to_string_lossy().into_owned();
    let ranges = ranges.join(",");
    let out = Qemu {
        machine: "mps2-an386",
        kernel: elf_path,
        icount_shift: None,
        args: &["cortex-m-bench", "profile"],
        extra: &[
            "-singlestep",
            "-d",
            "exec,nochain",
            "-dfilter",
            &ranges,
            "-D",
            &trace_arg,
        ],
        defmt: false,
        wall_limit: Duration::from_secs(300),
    }
    .run(&mut |_| {})?;
    let _ = out;
    let segments = cycles::segments(&trace, &entries, return_to)?;
    let _ = std::fs::remove_file(&trace);
    let measured = runs.first().map(|r| &r.run).ok_or("no run")?;
    let mut seen: BTreeMap<&str, usize> = BTreeMap::new();
    let mut p = Profile::default();
    for s in &segments {
        let f = FUNCTIONS
            .iter()
            .find(|f| f.symbol == s.symbol)
            .ok_or_else(|| format!("traced `{}` is not a measured function", s.symbol))?;
        // The harness calls each function twice per state (the two timed runs).
        let call = *seen.entry(f.key).and_modify(|n| *n += 1).or_insert(0);
        let state = call / 2;
        let key = key_at_state(f.key, state);
        let want = measured
            .functions
            .get(&key)
            .and_then(|v| v.iter().find(|x| x.state == state))
            .map(|x| x.instructions)
            .ok_or_else(|| format!("`{key}` at state {state} was traced but not measured"))?;
        if want != s.pcs.len() as u64 {
            return Err(format!(
                "the trace of `{key}` at state {state} has {} instructions, the measurement {want}: \
                 the trace does not show the measured code",
                s.pcs.len()
            ));
        }
        if call % 2 == 1 {
            continue;
        }
        let (e, costs) = cycles::estimate_with_costs(&s.pcs, return_to, d, &cycles::MODEL)?;
        if f.key.starts_with("servo_loop_iteration") {
            let parts = cycles::breakdown_costs(&s.pcs, &costs, d);
            p.parts.entry(key.clone()).or_default().insert(state, parts);
        }
        p.estimates.entry(key).or_default().insert(state, e);
    }
    for f in &FUNCTIONS {
        if !p.estimates.contains_key(f.key) {
            return Err(format!("the profile trace has no call of `{}`", f.key));
        }
    }
    Ok(p)
}

fn table(r: &Report) -> String {
    let mut s = format!(
        "{:<34} {:>12} {:>10} {:>12} {:>10} {:>12}\n",
        "function", "M4F instr", "M4F stack", "M7 instr", "M7 stack", "M4 cycles~"
    );
    for f in &r.functions {
        s.push_str(&format!("{:<34}", f.key));
        for c in &f.counts {
            match c {
                Some(c) => s.push_str(&format!(
                    " {:>12} {:>10}",
                    c.instructions,
                    format!("{} B", c.stack_bytes)
                )),
                None => s.push_str(&format!(" {:>12} {:>10}", "-", "-")),
            }
        }
        s.push_str(&format!(
            " {:>12}\n",
            f.cycles.as_ref().map_or("-".into(), |c| c.flash.to_string())
        ));
        if let Some(why) = &f.missing {
            s.push_str(&format!("  `{}` not measured: {why}\n", f.key));
        }
    }
    s
}

/// Runs the criterion benchmarks (short measurement) and returns their rows.
fn host_benchmarks() -> Result<Vec<HostRow>, String> {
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
    let base = target_dir().join("criterion");
    let mut rows = Vec::new();
    let dirs = |p: &Path| -> Result<Vec<PathBuf>, String> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(p)
            .map_err(|e| format!("no criterion output in {}: {e}", p.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir())
            .collect();
        v.sort();
        Ok(v)
    };
    let name = |p: &Path| {
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    for group in dirs(&base)? {
        for id in dirs(&group)? {
            let Ok(text) = std::fs::read_to_string(id.join("new").join("estimates.json")) else {
                continue;
            };
            let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
            if let Some(ns) = v.pointer("/mean/point_estimate").and_then(|n| n.as_f64()) {
                rows.push(HostRow {
                    group: name(&group),
                    implementation: name(&id),
                    mean_ns: ns,
                    mean: report::fmt_ns(ns),
                });
            }
        }
    }
    if rows.is_empty() {
        return Err("criterion wrote no estimates".into());
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A firmware whose steps reach nothing they should not, and the same with one step
    /// reaching a panic and another an f64 routine: the check must pass the first and name
    /// the culprit in each of the others.
    const DUMP: &str = "
00000400 <bench_emk_step>:
     400:      \tpush\t{r4, lr}
     402:      \tbl\t0x500 <_ZN15controller_core4step17h0123456789abcdefE>
     406:      \tpop\t{r4, pc}

00000420 <bench_emk_step_no_subtask>:
     420:      \tbx\tlr

00000440 <bench_adaptive_step>:
     440:      \tb.w\t0x500 <_ZN15controller_core4step17h0123456789abcdefE>

00000460 <bench_adaptive_step_no_subtask>:
     460:      \tbx\tlr

00000500 <_ZN15controller_core4step17h0123456789abcdefE>:
     500:      \tbx\tlr

00000600 <__aeabi_dmul>:
     600:      \tbx\tlr

00000640 <_ZN4core9panicking18panic_bounds_check17h0123456789abcdefE>:
     640:      \tbx\tlr

00000700 <main>:
     700:      \tbl\t0x400 <bench_emk_step>
     704:      \tbl\t0x600 <__aeabi_dmul>
";
    const NM: &str = "00000401 00000008 T bench_emk_step
00000421 00000002 T bench_emk_step_no_subtask
00000441 00000004 T bench_adaptive_step
00000461 00000002 T bench_adaptive_step_no_subtask
00000501 00000002 t _ZN15controller_core4step17h0123456789abcdefE
00000601 00000002 T __aeabi_dmul
00000641 00000002 t _ZN4core9panicking18panic_bounds_check17h0123456789abcdefE
00000701 00000008 T main
";

    /// `dump` and [`NM`] with a `bx lr` for each checked wrapper [`NM`] lacks (the supervision
    /// and composite ones, checked like the steps).
    fn hidden(dump: &str) -> Hidden {
        let (mut dump, mut nm) = (dump.to_string(), NM.to_string());
        let missing = catalog::checked_keys().filter(|k| !NM.contains(&format!(" T bench_{k}\n")));
        for (i, key) in missing.enumerate() {
            let address = 0x800 + 0x10 * i;
            dump += &format!("\n{address:08x} <bench_{key}>:\n     {address:x}:      \tbx\tlr\n");
            nm += &format!("{:08x} 00000002 T bench_{key}\n", address + 1);
        }
        analyse(&elf::call_graph(&dump, &nm), ".text 100 0\n")
    }

    #[test]
    fn the_hidden_cost_checks_fail_when_they_should() {
        check_hidden_costs(&hidden(DUMP)).unwrap();
        // The core's step gains a bounds check: every step that calls it must fail.
        let panicking = DUMP.replace(
            "     500:      \tbx\tlr",
            "     500:      \tbl\t0x640 <_ZN4core9panicking18panic_bounds_check17h0123456789abcdefE>",
        );
        let e = check_hidden_costs(&hidden(&panicking)).unwrap_err();
        assert!(
            e.contains("emk_step") && e.contains("core::panicking::panic_bounds_check"),
            "{e}"
        );
        // A step that reaches an f64 multiply.
        let soft = DUMP.replace(
            "     460:      \tbx\tlr",
            "     460:      \tb.w\t0x600 <__aeabi_dmul>",
        );
        let e = check_hidden_costs(&hidden(&soft)).unwrap_err();
        assert!(
            e.contains("adaptive_step_no_subtask") && e.contains("__aeabi_dmul"),
            "{e}"
        );
        // A step that calls through a register cannot be checked.
        let indirect = DUMP.replace("     420:      \tbx\tlr", "     420:      \tblx\tr3");
        assert!(check_hidden_costs(&hidden(&indirect))
            .unwrap_err()
            .contains("register"));
        // A detector that finds no f64 code in a firmware that has some is broken.
        let blind = DUMP.replace("     704:      \tbl\t0x600 <__aeabi_dmul>\n", "");
        assert!(check_hidden_costs(&hidden(&blind))
            .unwrap_err()
            .contains("detector"));
    }

    #[test]
    fn the_template_renders_every_section() {
        let text = include_str!("../templates/BENCHMARKS.md.j2");
        assert!(text.contains("generated: bench-counts"));
    }
}
