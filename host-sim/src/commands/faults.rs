//! `host-sim faults`: the fault matrix ([`crate::fault_matrix`]), its summary, table, figures
//! and animations.

use crate::fault_matrix::{run_matrix, table, Case, MatrixSpec};
use crate::output::{copy_figures, write_json};
use crate::plots::animate::{animate, AnimationSpec, Scene};
use crate::plots::faults::fault_figures;
use std::path::Path;

/// Options of `host-sim faults`.
#[derive(Debug, Clone)]
pub struct FaultsOptions {
    /// What runs.
    pub spec: MatrixSpec,
    /// Draw the animations (GIF).
    pub animate: bool,
    /// Copy the README's figures there.
    pub snapshot: Option<std::path::PathBuf>,
}

/// Runs the matrix into `out`.
pub fn faults(out: &Path, options: &FaultsOptions) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
    let start = std::time::Instant::now();
    // Samples only for the figures and animations (the rest would hold ~1 GB).
    let keep = |c: &Case| c.name != "soak" && c.fault != "none";
    let (summary, kept) = run_matrix(&options.spec, &keep, &|row| {
        eprintln!(
            "  {:<28} {}",
            row.name,
            row.metrics
                .detected
                .clone()
                .unwrap_or_else(|| format!("{} events", row.metrics.events.len()))
        );
    })?;
    println!(
        "{} runs in {:.1} s",
        summary.rows.len() + usize::from(summary.soak.is_some()),
        start.elapsed().as_secs_f64()
    );
    for (case, _) in &kept {
        let path = out.join(format!("{}.toml", case.scenario.name));
        std::fs::write(&path, case.scenario.to_toml()).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let json = out.join("faults_summary.json");
    write_json(&json, &summary)?;
    let text = table(&summary);
    let md = out.join("faults_table.md");
    std::fs::write(&md, &text).map_err(|e| format!("{}: {e}", md.display()))?;
    println!("{text}");
    if let Some(s) = &summary.soak {
        println!(
            "soak {} s: {} events, {} false alarms",
            s.duration,
            s.metrics.events.len(),
            s.metrics.false_alarms
        );
    }
    let stems = fault_figures(out, &summary.rows, &kept)?;
    let mut gifs = Vec::new();
    if options.animate {
        for name in ANIMATED {
            let Some((case, samples)) = kept.iter().find(|(c, _)| c.name == *name) else {
                continue;
            };
            let Some(row) = summary.rows.iter().find(|r| r.name == *name) else {
                continue;
            };
            let (geometry, _) = case.scenario.plant.resolve()?;
            let end = samples.last().map_or(0.0, |s| s.t);
            let spec = AnimationSpec::around(row.metrics.fault_start, end);
            let title = format!(
                "{} ({})",
                name.trim_end_matches("-on").trim_end_matches("-report"),
                if case.reactions {
                    "reactions on"
                } else {
                    "supervisor reporting only"
                }
            );
            let scene = Scene {
                title: &title,
                link_lengths: geometry.link_lengths,
                wall: case.scenario.faults.as_ref().and_then(|f| f.collision),
                events: &row.metrics.events,
            };
            let stem = format!("faults_{name}");
            let frames = animate(&out.join(format!("{stem}.gif")), &scene, samples, &spec)?;
            println!("wrote {stem}.gif ({frames} frames)");
            gifs.push(stem);
        }
    }
    if let Some(dir) = &options.snapshot {
        copy_figures(out, dir, &stems)?;
        for stem in gifs
            .iter()
            .filter(|g| SNAPSHOT_GIFS.iter().any(|s| g.ends_with(s)))
        {
            let name = format!("{stem}.gif");
            std::fs::copy(out.join(&name), dir.join(&name))
                .map_err(|e| format!("{name} -> {}: {e}", dir.display()))?;
        }
        println!("copied the figures to {}", dir.display());
    }
    println!(
        "wrote {}, {}, {} (.png+.svg) in {}",
        json.display(),
        md.display(),
        stems.join(", "),
        out.display()
    );
    Ok(())
}

/// The runs drawn as animations (`faults_<name>.gif`).
const ANIMATED: [&str; 4] = [
    "collision-j3-report",
    "collision-j3-on",
    "stuck-encoder-j2-on",
    "joint-limit-j3-on",
];

/// The animations `--snapshot` copies for the README.
const SNAPSHOT_GIFS: [&str; 1] = ["collision-j3-on"];
