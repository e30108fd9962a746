//! The figures of `host-sim faults`: the residual against its threshold when each fault
//! appears, how far the tip leaves the path with and without the reactions, and the wall's
//! force with and without the reflex.

use super::{save_grid, Chart, Legend, Series, PALETTE};
use crate::fault_matrix::{Case, Row};
use crate::sim::Sample;
use plotters::style::RGBColor;
use std::path::Path;

const GREY: RGBColor = RGBColor(90, 90, 90);

/// The samples and row of the case `name`, if it ran and was kept.
fn find<'a>(
    name: &str,
    rows: &'a [Row],
    kept: &'a [(Case, Vec<Sample>)],
) -> Option<(&'a Case, &'a [Sample], &'a Row)> {
    let (case, samples) = kept.iter().find(|(c, _)| c.name == name)?;
    let row = rows.iter().find(|r| r.name == name)?;
    Some((case, samples.as_slice(), row))
}

/// Distance of the true tip from the desired path, m: from the circle for a circular path,
/// from the desired point otherwise.
fn path_distance(case: &Case, s: &Sample) -> f64 {
    match case.scenario.trajectory {
        controller_core::AnyTrajectory::Circle(c) => {
            ((s.x[0] - c.center[0]).hypot(s.x[1] - c.center[1]) - c.radius).abs()
        }
        _ => s.e[0].hypot(s.e[1]),
    }
}

fn window(samples: &[Sample], t0: f64, t1: f64) -> impl Iterator<Item = &Sample> {
    samples
        .iter()
        .filter(move |s| s.t >= t0 - 1e-9 && s.t <= t1 + 1e-9)
}

fn vertical(label: &str, t: f64, y0: f64, y1: f64) -> Series {
    Series::dashed(label, GREY, vec![(t, y0), (t, y1)])
}

/// The fault's caption: `stuck encoder 2`.
fn caption(row: &Row) -> String {
    let what = row.fault.replace('_', " ");
    match row.joint {
        Some(j)
            if row.fault != "collision" && row.fault != "external_force" && row.fault != "payload_step" =>
        {
            format!("{what} {j}")
        }
        _ => what,
    }
}

/// Writes the three figures into `dir`; returns their stems.
pub fn fault_figures(dir: &Path, rows: &[Row], kept: &[(Case, Vec<Sample>)]) -> Result<Vec<String>, String> {
    let mut stems = Vec::new();

    // Residual against threshold, supervisor reporting only (no reaction changes the motion).
    let mut panels = Vec::new();
    for name in [
        "stuck-encoder-j1-report",
        "stuck-encoder-j2-report",
        "stuck-encoder-j3-report",
        "torque-loss-j1-report",
        "torque-loss-j2-report",
        "torque-loss-j3-report",
        "collision-j3-report",
        "external-force-j3-report",
        "payload-step-j3-report",
    ] {
        let Some((_, samples, row)) = find(name, rows, kept) else {
            continue;
        };
        let m = &row.metrics;
        let Some(start) = m.fault_start else {
            continue;
        };
        let detected = m.detection_latency.map(|l| start + l);
        let end = detected.map_or(start + 0.02, |d| d + 0.005f64.max(0.5 * (d - start)));
        let (t0, t1) = (start - 0.02, end);
        let first = panels.is_empty();
        let label = |text: String| if first { text } else { String::new() };
        let mut series: Vec<Series> = (0..3)
            .map(|i| {
                Series::solid(
                    label(format!("joint {}", i + 1)),
                    PALETTE[i],
                    window(samples, t0, t1)
                        .map(|s| ((s.t - start) * 1e3, s.residual_change[i] / m.threshold[i]))
                        .collect(),
                )
            })
            .collect();
        let span = (t0 - start) * 1e3..(t1 - start) * 1e3;
        series.push(Series::dashed(
            label("± threshold".into()),
            GREY,
            vec![(span.start, 1.0), (span.end, 1.0)],
        ));
        series.push(Series::dashed(
            "",
            GREY,
            vec![(span.start, -1.0), (span.end, -1.0)],
        ));
        if let Some(d) = detected {
            series.push(Series::dashed(
                label("detected".into()),
                PALETTE[3],
                vec![((d - start) * 1e3, -1.5), ((d - start) * 1e3, 1.5)],
            ));
        }
        panels.push(Chart {
            title: format!(
                "{} → {}",
                caption(row),
                m.events.first().map_or("no event".into(), |e| e
                    .sensor
                    .unwrap_or(e.kind)
                    .replace('_', " "))
            ),
            x_label: if row.fault == "collision" {
                "time after first contact [ms]".into()
            } else {
                "time after the fault [ms]".into()
            },
            y_label: "change / threshold".into(),
            series,
            legend: Legend::UpperRight,
            ..Chart::default()
        });
    }
    let stem = "faults_residual";
    save_grid(&dir.join(stem), &panels, 3, (1350, 1080))?;
    stems.push(stem.to_string());

    // Tip off the path: reporting only (the fault unchecked) against the reactions.
    let mut panels = Vec::new();
    for prefix in [
        "stuck-encoder-j1",
        "stuck-encoder-j2",
        "stuck-encoder-j3",
        "torque-loss-j1",
        "torque-loss-j2",
        "torque-loss-j3",
    ] {
        let (Some((case, report, row)), Some((case_on, on, row_on))) = (
            find(&format!("{prefix}-report"), rows, kept),
            find(&format!("{prefix}-on"), rows, kept),
        ) else {
            continue;
        };
        let Some(start) = row_on.metrics.fault_start else {
            continue;
        };
        let (t0, t1) = (start - 0.05, start + 1.0);
        let line = |label: &str, color, c: &Case, samples: &[Sample]| {
            Series::solid(
                label,
                color,
                window(samples, t0, t1)
                    .map(|s| (s.t - start, path_distance(c, s).max(1e-6)))
                    .collect(),
            )
        };
        let mut series = vec![
            line("reporting only", PALETTE[1], case, report),
            line("reactions on", PALETTE[0], case_on, on),
        ];
        if let Some(l) = row_on.metrics.detection_latency {
            series.push(vertical("detected", l, 1e-6, 1.0));
        }
        panels.push(Chart {
            title: caption(row),
            x_label: "time after the fault [s]".into(),
            y_label: "tip's distance from the path [m]".into(),
            series,
            log_y: true,
            legend: Legend::LowerRight,
            ..Chart::default()
        });
    }
    let stem = "faults_tip_deviation";
    save_grid(&dir.join(stem), &panels, 3, (1350, 720))?;
    stems.push(stem.to_string());

    // The wall: contact force and penetration, with and without the reflex.
    if let (Some((_, report, row)), Some((_, on, row_on))) = (
        find("collision-j3-report", rows, kept),
        find("collision-j3-on", rows, kept),
    ) {
        let contact = row.metrics.fault_start.unwrap_or(0.0);
        let (t0, t1) = (contact - 0.05, contact + 1.5);
        let force = |samples: &[Sample]| -> Vec<(f64, f64)> {
            window(samples, t0, t1)
                .map(|s| (s.t - contact, s.contact_force[0].hypot(s.contact_force[1])))
                .collect()
        };
        let depth = |samples: &[Sample]| -> Vec<(f64, f64)> {
            window(samples, t0, t1)
                .map(|s| (s.t - contact, s.penetration * 1e3))
                .collect()
        };
        let peak = |r: &Row| r.metrics.peak_contact_force.unwrap_or(0.0);
        let mut forces = vec![
            Series::solid(
                format!("reporting only (peak {:.0} N)", peak(row)),
                PALETTE[1],
                force(report),
            ),
            Series::solid(
                format!("reflex (peak {:.1} N)", peak(row_on)),
                PALETTE[0],
                force(on),
            ),
        ];
        if let Some(l) = row_on.metrics.detection_latency {
            forces.push(vertical("collision detected", l, 0.0, peak(row)));
        }
        let panels = vec![
            Chart {
                title: "wall at X = 0.49 m (10⁴ N/m, 50 N·s/m), tip arriving at 0.1 m/s: contact force"
                    .into(),
                x_label: "time after first contact [s]".into(),
                y_label: "‖F‖ [N]".into(),
                series: forces,
                legend: Legend::MiddleRight,
                ..Chart::default()
            },
            Chart {
                title: "penetration".into(),
                x_label: "time after first contact [s]".into(),
                y_label: "depth [mm]".into(),
                series: vec![
                    Series::solid("reporting only", PALETTE[1], depth(report)),
                    Series::solid("reflex", PALETTE[0], depth(on)),
                ],
                legend: Legend::MiddleRight,
                ..Chart::default()
            },
        ];
        let stem = "faults_contact_force";
        save_grid(&dir.join(stem), &panels, 1, (1000, 800))?;
        stems.push(stem.to_string());
    }
    Ok(stems)
}
