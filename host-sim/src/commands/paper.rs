//! `host-sim paper`: the paper's Section V set and its variants, their figures, an integration
//! check and `paper_metrics.json`.

use crate::output::{copy_figures, write_json};
use crate::plots::paper::paper_figures;
use crate::runner::run_and_write;
use crate::scenario::{self, PAPER_SET};
use std::collections::BTreeMap;
use std::path::Path;

/// The figures the README embeds (copied by `paper --snapshot`).
pub const README_FIGURES: &[&str] = &[
    "paper_fig1",
    "paper_fig2",
    "paper-set1_fig3_path",
    "paper-set2_fig3_path",
    "paper_fig1_horizontal",
    "paper_fig2_horizontal",
    "paper_subtask_comparison",
    "paper_error_comparison",
    "paper-set2_lyapunov",
    "paper-set2_torque",
    "paper-set2_phihat",
];

/// Runs the set into `out`; with `snapshot`, copies the README's figures there too.
pub fn paper(out: &Path, snapshot: Option<&Path>) -> Result<(), String> {
    let mut all = Vec::new();
    let mut runs = BTreeMap::new();
    println!(
        "host-sim paper: Section V of the paper and its variants -> {}",
        out.display()
    );
    for name in PAPER_SET {
        let s = scenario::load(name).map_err(|e| e.to_string())?;
        let w = run_and_write(&s, out, true)?;
        println!("{}", w.metrics.line());
        all.push(w.metrics);
        runs.insert(name.to_string(), w.run.samples);
    }
    paper_figures(out, &runs)?;
    // Integration check: the same run at a 100× tighter tolerance.
    let mut tight = scenario::load("paper-set2").map_err(|e| e.to_string())?;
    tight.simulation = scenario::SimulationSpec::Continuous {
        rtol: 1e-11,
        atol: 1e-12,
    };
    let reference = crate::sim::run(&tight, Default::default())?;
    let dev = runs
        .get("paper-set2")
        .map(Vec::as_slice)
        .unwrap_or(&[])
        .iter()
        .zip(&reference.samples)
        .map(|(a, b)| (a.e[0] - b.e[0]).hypot(a.e[1] - b.e[1]))
        .fold(0.0, f64::max);
    if let Some(dir) = snapshot {
        copy_figures(out, dir, README_FIGURES)?;
        println!(
            "copied {} README figures to {}",
            README_FIGURES.len(),
            dir.display()
        );
    }
    println!("integration check (paper-set2): max ‖e(rtol 1e-9) − e(rtol 1e-11)‖ over 50 s = {dev:.2e} m");
    let path = out.join("paper_metrics.json");
    write_json(&path, &all)?;
    println!(
        "wrote {} (and per run: <name>.csv, <name>_metrics.json, <name>_fig1_errors/_fig2_joints/_fig3_path/\
         _lyapunov/_torque/_phihat .png+.svg; paper_fig1, paper_fig2, paper_subtask_comparison, \
         paper_error_comparison)",
        path.display()
    );
    Ok(())
}
