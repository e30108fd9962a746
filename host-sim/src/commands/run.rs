//! `host-sim run`: one scenario, built-in or from a file.

use crate::runner::{animate_run, run_and_write};
use crate::{scenario, stability};
use std::path::Path;

/// Runs `name_or_path` into `out` (CSV, metrics and, unless `no_figures`, figures; with
/// `animate`, the arm moving as `<name>.gif`).
pub fn run(name_or_path: &str, out: &Path, no_figures: bool, animate: bool) -> Result<(), String> {
    let s = scenario::load(name_or_path).map_err(|e| e.to_string())?;
    if let Some(w) = stability::warning(&s) {
        eprintln!("{w}");
    }
    let w = run_and_write(&s, out, !no_figures)?;
    println!("{}", w.metrics.line());
    if let Some(m) = &w.metrics.supervisor {
        let events: Vec<String> = m
            .events
            .iter()
            .map(|e| format!("{} on joint {} at {:.4} s", e.label(), e.joint, e.time))
            .collect();
        println!(
            "supervisor: {} event(s){}{}; false alarms {}",
            events.len(),
            if events.is_empty() {
                String::new()
            } else {
                format!(": {}", events.join(", "))
            },
            m.detection_latency.map_or(String::new(), |l| format!(
                "; detected {:.1} ms after the fault",
                l * 1e3
            )),
            m.false_alarms
        );
    }
    if animate {
        let (path, frames) = animate_run(&s, &w.run, out)?;
        println!("wrote {} ({frames} frames)", path.display());
    }
    println!(
        "wrote {}/{}.csv, {}_metrics.json and {} figures",
        out.display(),
        s.name,
        s.name,
        w.figures.len()
    );
    Ok(())
}
