//! Generated sections of the Markdown files: measured numbers come from the commands that
//! measure them, never from a keyboard.
//!
//! A section is marked in a `.md` file (one of [`FILES`]) by
//!
//! ```text
//! <!-- generated: NAME -->
//! …whatever the generator NAME writes…
//! <!-- end generated: NAME -->
//! ```
//!
//! `cargo xtask readme` runs the measuring commands ([`Source`]) and rewrites every marked
//! section; `cargo xtask test` renders the checked ones from the runs it does anyway and fails,
//! naming the file and section and showing the difference, when the committed text is stale.
//!
//! **Adding a generator** (e.g. the supervision fault matrix, identification results):
//! 1. make the measuring command write its numbers as JSON (under the target directory, or
//!    the output folder it already has);
//! 2. if it is a new command, add a [`Source`] variant: how `cargo xtask readme` runs it
//!    ([`Source::produce`]) and where its JSON is ([`Inputs::load`]) — and, if the section is
//!    checked, make sure `cargo xtask test` runs it once (see `test.rs`);
//! 3. add a [`Generator`] to [`GENERATORS`]: its name, source, whether it is deterministic
//!    (checked) and a `render` function from [`Inputs`] to Markdown;
//! 4. put the two markers where the section goes and run `cargo xtask readme`.

use crate::bench::{self, Report};
use crate::qemu::Outcome;
use crate::setup::{cargo, root, run as sh, target_dir};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The files that may hold generated sections (relative to the workspace root).
pub const FILES: [&str; 5] = [
    "README.md",
    "BENCHMARKS.md",
    "host-sim/STABILITY.md",
    "host-sim/ROBUSTNESS.md",
    "firmware-example/PORTING.md",
];

/// Whether a `git status --porcelain` line names a file these generators rewrite.
pub fn is_generated_file(status_line: &str) -> bool {
    FILES.iter().any(|f| status_line.ends_with(f))
}

/// Where a generator's numbers come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Source {
    /// `cargo xtask bench`: the bench report (`<target>/bench/report.json`).
    Bench,
    /// `cargo xtask qemu`: the closed loop's result line (`<target>/qemu/closed-loop.json`).
    QemuClosedLoop,
    /// `host-sim paper`: `paper_metrics.json`.
    Paper,
    /// `host-sim stability` for each of [`STABILITY_RUNS`]: `stability.json`.
    Stability,
    /// `host-sim sweep` (defaults): `sweep_summary.json`.
    Sweep,
    /// `host-sim robustness`: `robustness_metrics.json`.
    Robustness,
    /// The HIL fault tests (`firmware-example/tests/hil_faults.rs`): `<target>/tmp/hil_faults/*.json`.
    HilFaults,
    /// The supervision fault matrix (`host-sim/tests/supervision.rs`, the runs of `host-sim
    /// faults` with the one-hour soak): `<target>/tmp/faults/faults_summary.json`.
    Faults,
}

/// The `host-sim stability` runs the stability sections show: (output folder name, args).
pub const STABILITY_RUNS: [(&str, &[&str]); 7] = [
    ("paper-set2", &["--scenario", "paper-set2"]),
    ("paper-set1", &["--scenario", "paper-set1"]),
    ("paper-set2-horizontal", &["--scenario", "paper-set2-horizontal"]),
    ("paper-set1-horizontal", &["--scenario", "paper-set1-horizontal"]),
    ("paper-set2-emk", &["--scenario", "paper-set2-emk"]),
    ("paper-set2-remark4", &["--scenario", "paper-set2-remark4"]),
    ("paper-set2-delayed", &["--scenario", "paper-set2", "--delay"]),
];

/// Where the host-sim commands write (under the target directory, not `out/`).
pub fn host_sim_dir() -> PathBuf {
    target_dir().join("generated")
}

fn hil_dir() -> PathBuf {
    target_dir().join("tmp").join("hil_faults")
}

/// Where host-sim's supervision test leaves the fault matrix.
pub fn faults_dir() -> PathBuf {
    target_dir().join("tmp").join("faults")
}

/// `cargo run --profile ci -p host-sim -- <args>` (the ci profile: optimised, no fat LTO;
/// the simulations give the same numbers in every optimised profile).
fn host_sim(args: &[&str]) -> Result<(), String> {
    sh(cargo()
        .args(["run", "--quiet", "--profile", "ci", "-p", "host-sim", "--"])
        .args(args))
}

impl Source {
    /// Runs the command that measures this source's numbers.
    pub fn produce(self) -> Result<(), String> {
        let dir = host_sim_dir();
        let sub = |s: &str| dir.join(s).to_string_lossy().into_owned();
        match self {
            Source::Bench => bench::run(&["--no-host".into()]),
            Source::QemuClosedLoop => crate::qemu::run(&[]),
            Source::Paper => host_sim(&["paper", "--out", &sub("paper")]),
            Source::Stability => {
                for (name, args) in STABILITY_RUNS {
                    let mut a = vec!["stability"];
                    a.extend_from_slice(args);
                    let out = sub(&format!("stability/{name}"));
                    a.extend_from_slice(&["--out", &out]);
                    host_sim(&a)?;
                }
                Ok(())
            }
            Source::Sweep => host_sim(&["sweep", "--supervisor", "--out", &sub("sweep")]),
            Source::Robustness => host_sim(&["robustness", "--out", &sub("robustness")]),
            Source::HilFaults => {
                let _ = std::fs::remove_dir_all(hil_dir());
                sh(cargo().args([
                    "test",
                    "--profile",
                    "ci",
                    "-p",
                    "firmware-example",
                    "--test",
                    "hil_faults",
                ]))
            }
            Source::Faults => {
                let _ = std::fs::remove_dir_all(faults_dir());
                sh(cargo().args([
                    "test",
                    "--profile",
                    "ci",
                    "-p",
                    "host-sim",
                    "--test",
                    "supervision",
                ]))
            }
        }
    }
}

/// The measured numbers, loaded from the files the sources wrote.
#[derive(Default)]
pub struct Inputs {
    pub bench: Option<Report>,
    pub qemu: Option<Outcome>,
    pub paper: Option<Value>,
    pub stability: BTreeMap<String, Value>,
    pub sweep: Option<Value>,
    pub robustness: Option<Value>,
    pub hil: BTreeMap<String, Value>,
    pub faults: Option<Value>,
}

fn read_json(path: &std::path::Path) -> Option<Value> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

impl Inputs {
    /// Everything the sources left in the target directory.
    pub fn load() -> Self {
        let dir = host_sim_dir();
        let mut i = Inputs {
            bench: std::fs::read_to_string(bench::report_path())
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok()),
            qemu: std::fs::read_to_string(crate::qemu::outcome_path())
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok()),
            paper: read_json(&dir.join("paper/paper_metrics.json")),
            sweep: read_json(&dir.join("sweep/sweep_summary.json")),
            robustness: read_json(&dir.join("robustness/robustness_metrics.json")),
            faults: read_json(&faults_dir().join("faults_summary.json")),
            ..Inputs::default()
        };
        for (name, _) in STABILITY_RUNS {
            if let Some(v) = read_json(&dir.join(format!("stability/{name}/stability.json"))) {
                i.stability.insert(name.into(), v);
            }
        }
        if let Ok(entries) = std::fs::read_dir(hil_dir()) {
            for e in entries.flatten() {
                let p = e.path();
                if let (Some(stem), Some(v)) = (
                    p.file_stem().map(|s| s.to_string_lossy().into_owned()),
                    read_json(&p),
                ) {
                    i.hil.insert(stem, v);
                }
            }
        }
        i
    }
}

/// One generated section.
pub struct Generator {
    pub name: &'static str,
    pub source: Source,
    /// Deterministic (instruction counts, seeded simulations): `cargo xtask test` fails when
    /// the committed section differs. Wall-clock timings are not checked.
    pub checked: bool,
    /// The section's Markdown (without the markers), from the inputs; the name is passed so
    /// that one function can serve several sections.
    pub render: fn(&Inputs, &str) -> Result<String, String>,
}

const fn g(
    name: &'static str,
    source: Source,
    checked: bool,
    render: fn(&Inputs, &str) -> Result<String, String>,
) -> Generator {
    Generator {
        name,
        source,
        checked,
        render,
    }
}

/// Every generator. BENCHMARKS.md's sections are the template's own (`bench-*`).
pub const GENERATORS: [Generator; 17] = [
    g("bench-counts", Source::Bench, true, bench_section),
    g("bench-goals", Source::Bench, true, bench_section),
    g("bench-supervision", Source::Bench, true, bench_section),
    g("bench-accuracy", Source::Bench, true, bench_section),
    g("bench-cycles", Source::Bench, true, bench_section),
    g("bench-servo-breakdown", Source::Bench, true, bench_section),
    g("bench-size", Source::Bench, true, bench_section),
    g("bench-soft-float", Source::Bench, true, bench_section),
    g("bench-panics", Source::Bench, true, bench_section),
    g("bench-harness", Source::Bench, true, bench_section),
    g("readme-bench", Source::Bench, true, super::readme::bench_table),
    g(
        "qemu-closed-loop",
        Source::QemuClosedLoop,
        true,
        super::readme::qemu_closed_loop,
    ),
    g("paper-results", Source::Paper, true, super::readme::paper_results),
    g("stability", Source::Stability, true, super::readme::stability),
    g("sweep-summary", Source::Sweep, true, super::readme::sweep_summary),
    g(
        "robustness-remedies",
        Source::Robustness,
        true,
        super::readme::robustness_remedies,
    ),
    g("hil-faults", Source::HilFaults, true, super::readme::hil_faults),
];

/// More generators rendered from the same sources (kept apart so the table above stays short).
pub const MORE: [Generator; 5] = [
    g(
        "stability-table",
        Source::Stability,
        true,
        super::readme::stability_table,
    ),
    g(
        "porting-budget",
        Source::QemuClosedLoop,
        true,
        super::readme::porting_budget,
    ),
    g("bench-host", Source::Bench, false, super::readme::bench_host),
    g(
        "fault-bounds",
        Source::Faults,
        true,
        super::readme_faults::fault_bounds,
    ),
    g(
        "fault-matrix",
        Source::Faults,
        true,
        super::readme_faults::fault_matrix,
    ),
];

pub fn generator(name: &str) -> Option<&'static Generator> {
    GENERATORS.iter().chain(MORE.iter()).find(|g| g.name == name)
}

/// A section of BENCHMARKS.md as the template renders it.
fn bench_section(i: &Inputs, name: &str) -> Result<String, String> {
    let report = i
        .bench
        .as_ref()
        .ok_or("no bench report (run `cargo xtask bench`)")?;
    let whole = bench::render(report)?;
    sections(&whole)?
        .into_iter()
        .find(|s| s.name == name)
        .map(|s| s.body)
        .ok_or_else(|| format!("the BENCHMARKS.md template has no section `{name}`"))
}

/// A marked section found in a file.
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    pub name: String,
    /// The text between the two marker lines, each line ending in `\n`.
    pub body: String,
    /// Byte range of the body in the file.
    pub range: std::ops::Range<usize>,
}

const OPEN: &str = "<!-- generated: ";
const CLOSE: &str = "<!-- end generated: ";

/// The marked sections of `text`; an error for an unclosed, unopened or nested marker.
pub fn sections(text: &str) -> Result<Vec<Section>, String> {
    let mut out = Vec::new();
    let mut open: Option<(String, usize, usize)> = None;
    let mut pos = 0;
    for (n, line) in text.split_inclusive('\n').enumerate() {
        let start = pos;
        pos += line.len();
        let t = line.trim();
        if let Some(name) = t.strip_prefix(OPEN).and_then(|r| r.strip_suffix("-->")) {
            if let Some((other, _, l)) = &open {
                return Err(format!(
                    "line {}: section `{}` opened inside `{other}` (line {l})",
                    n + 1,
                    name.trim()
                ));
            }
            open = Some((name.trim().to_string(), pos, n + 1));
        } else if let Some(name) = t.strip_prefix(CLOSE).and_then(|r| r.strip_suffix("-->")) {
            match open.take() {
                Some((o, body_start, _)) if o == name.trim() => out.push(Section {
                    name: o,
                    body: text[body_start..start].to_string(),
                    range: body_start..start,
                }),
                Some((o, _, l)) => {
                    return Err(format!(
                        "line {}: `{}` closes `{o}` (opened line {l})",
                        n + 1,
                        name.trim()
                    ))
                }
                None => {
                    return Err(format!(
                        "line {}: `{}` closed but never opened",
                        n + 1,
                        name.trim()
                    ))
                }
            }
        }
    }
    if let Some((o, _, l)) = open {
        return Err(format!("section `{o}` opened at line {l} is never closed"));
    }
    Ok(out)
}

/// `text` with each section in `new` replaced.
pub fn splice(text: &str, new: &BTreeMap<String, String>) -> Result<String, String> {
    let mut out = String::with_capacity(text.len());
    let mut last = 0;
    for s in sections(text)? {
        if let Some(body) = new.get(&s.name) {
            out.push_str(&text[last..s.range.start]);
            out.push_str(body);
            if !body.is_empty() && !body.ends_with('\n') {
                out.push('\n');
            }
            last = s.range.end;
        }
    }
    out.push_str(&text[last..]);
    Ok(out)
}

/// A unified difference, committed (−) against what the code produces now (+).
pub fn difference(committed: &str, now: &str) -> String {
    similar::TextDiff::from_lines(committed, now)
        .unified_diff()
        .context_radius(1)
        .header("committed", "measured now")
        .to_string()
}

fn normalise(body: &str) -> String {
    let mut b = body.to_string();
    if !b.is_empty() && !b.ends_with('\n') {
        b.push('\n');
    }
    b
}

/// The generator of section `name` in `file`.
fn generator_of(file: &str, name: &str) -> Result<&'static Generator, String> {
    generator(name)
        .ok_or_else(|| format!("{file}: section `{name}` has no generator (xtask/src/generated.rs)"))
}

fn render(file: &str, g: &Generator, inputs: &Inputs) -> Result<String, String> {
    (g.render)(inputs, g.name)
        .map(|b| normalise(&b))
        .map_err(|e| format!("{file}, section `{}`: {e}", g.name))
}

/// The checked sections of `text` (the file `file`) that differ from what `inputs` render,
/// each as a message naming the file and section, with the difference.
pub fn stale_sections(file: &str, text: &str, inputs: &Inputs) -> Result<Vec<String>, String> {
    let mut stale = Vec::new();
    for s in sections(text).map_err(|e| format!("{file}: {e}"))? {
        let gen = generator_of(file, &s.name)?;
        if !gen.checked {
            continue;
        }
        let body = render(file, gen, inputs)?;
        if normalise(&s.body) != body {
            stale.push(format!(
                "{file}: generated section `{}` no longer matches what the code measures \
                 (run `cargo xtask readme` and commit):\n{}",
                s.name,
                difference(&s.body, &body)
            ));
        }
    }
    Ok(stale)
}

/// Renders the sections of every file whose generator's source is in `sources` (all when
/// `None`); with `write`, rewrites the files, otherwise compares the checked sections and
/// returns each stale one as an error message with its difference.
pub fn update(inputs: &Inputs, sources: Option<&[Source]>, write: bool) -> Result<Vec<String>, String> {
    let mut stale = Vec::new();
    for file in FILES {
        let path = root().join(file);
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        if !write {
            stale.extend(stale_sections(file, &text, inputs)?);
            continue;
        }
        let mut new = BTreeMap::new();
        for s in sections(&text).map_err(|e| format!("{file}: {e}"))? {
            let gen = generator_of(file, &s.name)?;
            if sources.is_none_or(|list| list.contains(&gen.source)) {
                new.insert(s.name.clone(), render(file, gen, inputs)?);
            }
        }
        let updated = splice(&text, &new)?;
        if updated != text {
            std::fs::write(&path, updated).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            eprintln!("updated {file}");
        }
    }
    Ok(stale)
}

/// The sources every marked section uses.
pub fn sources_in_use() -> Result<Vec<Source>, String> {
    let mut v = Vec::new();
    for file in FILES {
        let Ok(text) = std::fs::read_to_string(root().join(file)) else {
            continue;
        };
        for s in sections(&text).map_err(|e| format!("{file}: {e}"))? {
            if let Some(g) = generator(&s.name) {
                if !v.contains(&g.source) {
                    v.push(g.source);
                }
            }
        }
    }
    v.sort();
    Ok(v)
}

/// `cargo xtask readme [--no-run | --check] [SOURCE…]`: runs the measuring commands, then
/// rewrites the generated sections (`--check`: only compares, as `cargo xtask test` does).
pub fn run(args: &[String]) -> Result<(), String> {
    let mut measure = true;
    let mut check_only = false;
    let mut only = Vec::new();
    for a in args {
        match a.as_str() {
            "--no-run" => measure = false,
            "--check" => {
                measure = false;
                check_only = true;
            }
            "-h" | "--help" => {
                println!(
                    "usage: cargo xtask readme [--no-run] [bench|qemu|paper|stability|sweep|robustness|hil|faults]…"
                );
                println!("  runs the commands that measure the generated sections' numbers, then rewrites");
                println!(
                    "  every `<!-- generated: NAME -->` section of {}",
                    FILES.join(", ")
                );
                println!(
                    "  --no-run  only re-render from the JSON the last runs left in the target directory"
                );
                println!(
                    "  --check   compare the checked sections with that JSON, as `cargo xtask test` does"
                );
                return Ok(());
            }
            s => only.push(match s {
                "bench" => Source::Bench,
                "qemu" => Source::QemuClosedLoop,
                "paper" => Source::Paper,
                "stability" => Source::Stability,
                "sweep" => Source::Sweep,
                "robustness" => Source::Robustness,
                "hil" => Source::HilFaults,
                "faults" => Source::Faults,
                other => return Err(format!("unknown source `{other}` (try --help)")),
            }),
        }
    }
    let sources = if only.is_empty() { sources_in_use()? } else { only };
    if measure {
        for s in &sources {
            s.produce()?;
        }
    }
    let inputs = Inputs::load();
    if check_only {
        return check(&inputs);
    }
    update(&inputs, Some(&sources), true)?;
    Ok(())
}

/// Part of `cargo xtask test`: every checked section must match `inputs` (the runs the
/// test just did).
pub fn check(inputs: &Inputs) -> Result<(), String> {
    let stale = update(inputs, None, false)?;
    if stale.is_empty() {
        eprintln!(
            "xtask test: every generated section of {} is current",
            FILES.join(", ")
        );
        Ok(())
    } else {
        Err(stale.join("\n"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "# T\n\n<!-- generated: a -->\nold a\n<!-- end generated: a -->\ntext\n<!-- generated: b -->\n<!-- end generated: b -->\n";

    #[test]
    fn finds_and_replaces_sections() {
        let s = sections(DOC).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].name.as_str(), s[0].body.as_str()), ("a", "old a\n"));
        assert_eq!(s[1].body, "");
        let mut new = BTreeMap::new();
        new.insert("a".to_string(), "new a\nline 2".to_string());
        new.insert("b".to_string(), "b!\n".to_string());
        let out = splice(DOC, &new).unwrap();
        assert_eq!(
            out,
            "# T\n\n<!-- generated: a -->\nnew a\nline 2\n<!-- end generated: a -->\ntext\n<!-- generated: b -->\nb!\n<!-- end generated: b -->\n"
        );
        assert_eq!(splice(&out, &new).unwrap(), out);
    }

    #[test]
    fn bad_markers_are_errors() {
        assert!(sections("<!-- generated: a -->\n").is_err());
        assert!(sections("<!-- end generated: a -->\n").is_err());
        assert!(sections("<!-- generated: a -->\n<!-- end generated: b -->\n").is_err());
        assert!(sections("<!-- generated: a -->\n<!-- generated: b -->\n").is_err());
    }

    #[test]
    fn a_stale_section_shows_its_difference() {
        let d = difference("| a | 827 |\n| b | 1 |\n", "| a | 826 |\n| b | 1 |\n");
        assert!(d.contains("-| a | 827 |") && d.contains("+| a | 826 |"), "{d}");
    }

    /// The check `cargo xtask test` runs: a section rendered from the measurements passes,
    /// the same section with one number changed by hand fails, naming it and the change.
    #[test]
    fn a_hand_edited_number_fails_the_check() {
        let mut inputs = Inputs::default();
        for (test, v) in [
            ("encoder_noise", r#"{"max_error_m": 4.4e-4}"#),
            (
                "dropped_frames",
                r#"{"deviation_0_1_s_m": 2.6e-7, "deviation_2_s_m": 3.0e-6}"#,
            ),
            (
                "corrupt_frame",
                r#"{"deviation_m": 1.4e-5, "deviation_unchecked_m": 3.08e-2}"#,
            ),
            ("encoder_jumps", r#"{"ticks": 5, "seconds": 5e-4}"#),
            (
                "supervisor_quiet",
                r#"{"events": 0, "seconds": 40, "change_1": 0.5, "change_2": 0.25, "change_3": 0.05, "threshold_1": 1.5, "threshold_2": 0.6, "threshold_3": 0.3}"#,
            ),
            (
                "frozen_joint1",
                r#"{"detected_s": 0.027, "tip_deviation_m": 3.5e-4}"#,
            ),
            (
                "frozen_joint2",
                r#"{"detected_s": 0.025, "tip_deviation_m": 1.1e-4}"#,
            ),
            (
                "frozen_joint3",
                r#"{"detected_s": 0.029, "tip_deviation_m": 2.0e-3}"#,
            ),
            (
                "slipped_joint1",
                r#"{"first_event_s": 0.0034, "stopped_s": 0.28}"#,
            ),
            ("slipped_joint3", r#"{"stopped_s": 0.0037}"#),
            ("slipped_joint2", r#"{"drift_3_s_m": 0.045}"#),
            (
                "wall",
                r#"{"latency_s": 0.0093, "peak_force_n": 9.8, "peak_force_unsupervised_n": 151.1}"#,
            ),
            ("push", r#"{"latency_s": 0.0058}"#),
            (
                "torque_loss_joint1",
                r#"{"latency_s": 0.0067, "tip_fall_m": 4.7e-3}"#,
            ),
            (
                "torque_loss_joint2",
                r#"{"latency_s": 0.0075, "tip_fall_m": 3.1e-3}"#,
            ),
            (
                "torque_loss_joint3",
                r#"{"latency_s": 0.0101, "tip_fall_m": 3.2e-3}"#,
            ),
            (
                "joint_limit",
                r#"{"at_s": 6.3, "rest_s": 0.37, "peak_torque_nm": 32.9, "tip_fall_m": 1.9e-3}"#,
            ),
            (
                "over_speed",
                r#"{"at_s": 0.004, "rest_s": 0.57, "peak_torque_nm": 34.3, "tip_fall_m": 0.0}"#,
            ),
            ("payload_supervised", r#"{"latency_s": 0.0133, "load_kg": 1.004}"#),
            (
                "payload",
                r#"{"peak_m": 3.7e-3, "back_within_1_mm_s": 1.68, "max_error_30_35_s_m": 1.2e-4}"#,
            ),
            (
                "current_limit",
                r#"{"ticks_clipped": 1999, "peak_m": 3.71e-2, "max_error_after_16_s_m": 1.0e-3, "back_within_1_mm_s": 4.77, "supervised_event_after_recovery_s": 0.0037}"#,
            ),
        ] {
            inputs.hil.insert(test.into(), serde_json::from_str(v).unwrap());
        }
        let body = crate::readme::hil_faults(&inputs, "hil-faults").unwrap();
        let doc =
            format!("# HIL\n<!-- generated: hil-faults -->\n{body}<!-- end generated: hil-faults -->\n");
        assert!(stale_sections("X.md", &doc, &inputs).unwrap().is_empty());
        let edited = doc.replace("| 0.44 mm |", "| 0.40 mm |");
        assert_ne!(edited, doc);
        let stale = stale_sections("X.md", &edited, &inputs).unwrap();
        assert_eq!(stale.len(), 1);
        assert!(
            stale[0].contains("X.md") && stale[0].contains("`hil-faults`"),
            "{}",
            stale[0]
        );
        assert!(
            stale[0].contains("-| encoder noise") && stale[0].contains("0.40 mm"),
            "{}",
            stale[0]
        );
        // A section nobody generates is an error, not a silent pass.
        let unknown = "<!-- generated: nobody -->\n<!-- end generated: nobody -->\n";
        assert!(stale_sections("X.md", unknown, &inputs).is_err());
    }

    #[test]
    fn every_generator_has_a_unique_name() {
        let all: Vec<&str> = GENERATORS.iter().chain(MORE.iter()).map(|g| g.name).collect();
        for (i, n) in all.iter().enumerate() {
            assert!(!all[i + 1..].contains(n), "{n} twice");
            assert!(generator(n).is_some());
        }
    }
}
