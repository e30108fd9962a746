//! `host-sim run`: one scenario, built-in or from a file.

use crate::runner::run_and_write;
use crate::{scenario, stability};
use std::path::Path;

/// Runs `name_or_path` into `out` (CSV, metrics and, unless `no_figures`, figures).
pub fn run(name_or_path: &str, out: &Path, no_figures: bool) -> Result<(), String> {
    let s = scenario::load(name_or_path).map_err(|e| e.to_string())?;
    if let Some(w) = stability::warning(&s) {
        eprintln!("{w}");
    }
    let w = run_and_write(&s, out, !no_figures)?;
    println!("{}", w.metrics.line());
    println!(
        "wrote {}/{}.csv, {}_metrics.json and {} figures",
        out.display(),
        s.name,
        s.name,
        w.figures.len()
    );
    Ok(())
}
