//! The figures of one run: Fig. 1–3 of the paper, V(t), τ(t) and φ̂(t).

use super::{decimate, save, Chart, Legend, Series, PALETTE};
use crate::sim::Sample;
use plotters::style::RGBColor;
use std::path::Path;

/// The per-run figures: Fig. 1–3 of the paper, V(t), τ(t), φ̂(t). Returns the file stems.
pub fn run_figures(
    dir: &Path,
    name: &str,
    samples: &[Sample],
    true_phi: &[f64; 12],
    subtask_target: Option<(usize, f64)>,
) -> Result<Vec<String>, String> {
    let d = decimate(samples, 2500);
    let col = |f: &dyn Fn(&Sample) -> f64| -> Vec<(f64, f64)> { d.iter().map(|s| (s.t, f(s))).collect() };
    let mut stems = Vec::new();
    let mut save_one = |suffix: &str, panels: Vec<Chart>, size: (u32, u32)| -> Result<(), String> {
        let stem = format!("{name}_{suffix}");
        save(&dir.join(&stem), &panels, size)?;
        stems.push(stem);
        Ok(())
    };
    save_one(
        "fig1_errors",
        vec![Chart {
            title: format!("{name}: task-space error (Fig. 1)"),
            x_label: "time [s]".into(),
            y_label: "(x_d − x) position error [cm]".into(),
            series: vec![
                Series::solid("error (X_d − X)", PALETTE[0], col(&|s| s.e[0] * 100.0)),
                Series::solid("error (Z_d − Z)", PALETTE[1], col(&|s| s.e[1] * 100.0)),
            ],
            legend: Legend::LowerRight,
            ..Chart::default()
        }],
        (1000, 500),
    )?;
    let mut joints = vec![
        Series::solid("θ1", PALETTE[0], col(&|s| s.theta[0])),
        Series::solid("θ2", PALETTE[1], col(&|s| s.theta[1])),
        Series::solid("θ3", PALETTE[2], col(&|s| s.theta[2])),
    ];
    if let Some((j, target)) = subtask_target {
        let (t0, t1) = (
            samples.first().map_or(0.0, |s| s.t),
            samples.last().map_or(1.0, |s| s.t),
        );
        joints.push(Series::dashed(
            format!("sub-task target θ{} = {target}", j + 1),
            RGBColor(90, 90, 90),
            vec![(t0, target), (t1, target)],
        ));
    }
    save_one(
        "fig2_joints",
        vec![Chart {
            title: format!("{name}: joint positions (Fig. 2)"),
            x_label: "time [s]".into(),
            y_label: "joint angle [rad]".into(),
            series: joints,
            legend: Legend::MiddleRight,
            ..Chart::default()
        }],
        (1000, 500),
    )?;
    let path = |f: &dyn Fn(&Sample) -> (f64, f64)| -> Vec<(f64, f64)> { samples.iter().map(f).collect() };
    save_one(
        "fig3_path",
        vec![Chart {
            title: format!("{name}: desired and actual path (Fig. 3)"),
            x_label: "X [m]".into(),
            y_label: "Z [m]".into(),
            series: vec![
                Series::dashed("desired x_d", PALETTE[1], path(&|s| (s.xd[0], s.xd[1]))),
                Series::solid("actual x", PALETTE[0], path(&|s| (s.x[0], s.x[1]))),
            ],
            equal_aspect: true,
            ..Chart::default()
        }],
        (800, 800),
    )?;
    save_one(
        "lyapunov",
        vec![Chart {
            title: format!("{name}: Lyapunov function"),
            x_label: "time [s]".into(),
            y_label: "V".into(),
            series: vec![
                Series::solid(
                    "V₂ = V₁ + ½ (φ − φ_est)ᵀ Γ⁻¹ (φ − φ_est)",
                    PALETTE[3],
                    col(&|s| s.lyapunov),
                ),
                Series::solid(
                    "V₁ = ½eᵀe + ½rᵀMr + ½y_s²",
                    PALETTE[0],
                    col(&|s| s.lyapunov_tracking),
                ),
            ],
            log_y: true,
            legend: Legend::UpperRight,
            ..Chart::default()
        }],
        (1000, 500),
    )?;
    save_one(
        "torque",
        vec![Chart {
            title: format!("{name}: joint torques"),
            x_label: "time [s]".into(),
            y_label: "τ [N·m]".into(),
            series: (0..3)
                .map(|i| Series::solid(format!("τ{}", i + 1), PALETTE[i], col(&|s| s.tau[i])))
                .collect(),
            ..Chart::default()
        }],
        (1000, 500),
    )?;
    let names = [
        "β1", "β2", "β3", "p1", "p2", "p3", "fd1", "fd2", "fd3", "a1", "a2", "a3",
    ];
    let t_last = samples.last().map_or(1.0, |s| s.t);
    let group = |title: &str, idx: &[usize]| Chart {
        title: title.into(),
        x_label: "time [s]".into(),
        y_label: "estimate".into(),
        series: idx
            .iter()
            .enumerate()
            .flat_map(|(c, &i)| {
                [
                    Series::solid(names[i], PALETTE[c % 6], col(&|s| s.phihat[i])),
                    Series::dashed(
                        "",
                        PALETTE[c % 6],
                        vec![(0.0, true_phi[i]), (t_last, true_phi[i])],
                    ),
                ]
            })
            .collect(),
        ..Chart::default()
    };
    save_one(
        "phihat",
        vec![
            group(
                &format!("{name}: estimates of the inertial parameters [kg·m²] (dashed: true)"),
                &[0, 1, 2, 3, 4, 5],
            ),
            group(
                &format!("{name}: estimates of friction [N·m·s] and gravity lumps [kg·m] (dashed: true)"),
                &[6, 7, 8, 9, 10, 11],
            ),
        ],
        (1000, 900),
    )?;
    Ok(stems)
}
