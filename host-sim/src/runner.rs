//! Run a scenario and write its CSV, metrics and figures.

use crate::output::{write_csv, Metrics};
use crate::plots;
use crate::plots::animate::{animate, AnimationSpec, Scene};
use crate::scenario::Scenario;
use crate::sim::{run, RunOptions, RunResult};
use controller_core::{AnySubTask, JointTarget};
use std::path::Path;

/// What a written run produced.
#[derive(Debug, Clone)]
pub struct Written {
    /// The metrics (also in `<name>_metrics.json`).
    pub metrics: Metrics,
    /// The run itself.
    pub run: RunResult,
    /// Stems of the figure files (each as .png and .svg).
    pub figures: Vec<String>,
}

/// Runs `scenario` and writes `<name>.csv`, `<name>_metrics.json` and the figures to `out`.
pub fn run_and_write(scenario: &Scenario, out: &Path, figures: bool) -> Result<Written, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
    let result = run(scenario, RunOptions::default())?;
    let metrics = Metrics::from_run(&scenario.name, &result);
    let csv = out.join(format!("{}.csv", scenario.name));
    write_csv(&csv, &result.samples).map_err(|e| format!("{}: {e}", csv.display()))?;
    let json = out.join(format!("{}_metrics.json", scenario.name));
    let text = serde_json::to_string_pretty(&metrics).map_err(|e| e.to_string())?;
    std::fs::write(&json, text + "\n").map_err(|e| format!("{}: {e}", json.display()))?;
    let mut stems = Vec::new();
    if figures && !result.samples.is_empty() {
        let built = scenario.build().map_err(|(f, m)| format!("{f}: {m}"))?;
        let true_phi: [f64; 12] = built.plant.params.to_vector().into();
        let target = match built.monitored_subtask {
            Some(AnySubTask::JointTarget(JointTarget { joint, target })) => Some((joint.index(), target)),
            _ => None,
        };
        stems = plots::run_figures(out, &scenario.name, &result.samples, &true_phi, target)?;
    }
    Ok(Written {
        metrics,
        run: result,
        figures: stems,
    })
}

/// Writes `<name>.gif`: the arm moving over the default window of `run` (around the fault's
/// start or the first event; see [`AnimationSpec::around`]). Returns the file and its frames.
pub fn animate_run(
    scenario: &Scenario,
    run: &RunResult,
    out: &Path,
) -> Result<(std::path::PathBuf, usize), String> {
    let (geometry, _) = scenario.plant.resolve()?;
    let events = run
        .supervision
        .as_ref()
        .map(|m| m.events.clone())
        .unwrap_or_default();
    let around = run
        .supervision
        .as_ref()
        .and_then(|m| m.fault_start.or(m.first_event_time));
    let end = run.samples.last().map_or(0.0, |s| s.t);
    let spec = AnimationSpec::around(around, end);
    let path = out.join(format!("{}.gif", scenario.name));
    let scene = Scene {
        title: &scenario.name,
        link_lengths: geometry.link_lengths,
        wall: scenario.faults.as_ref().and_then(|f| f.collision),
        events: &events,
    };
    let frames = animate(&path, &scene, &run.samples, &spec)?;
    Ok((path, frames))
}
