//! `host-sim robustness`: the remedies for saturation and drift (anti-windup, projection) and the
//! faults of §3 side by side, as comparison figures.

use crate::faults::{CorruptSample, FaultSpec, StuckEncoder, TickSet};
use crate::output::Metrics;
use crate::plots::{decimate, save, Chart, Legend, Series, PALETTE};
use crate::runner::run_and_write;
use crate::scenario::{load, Scenario, ROBUSTNESS_SET};
use crate::sim::{run, Sample};
use plotters::style::RGBColor;
use std::path::Path;

const GREY: RGBColor = RGBColor(90, 90, 90);

fn norm_e(s: &Sample) -> f64 {
    s.e[0].hypot(s.e[1])
}

fn line(label: &str, color: RGBColor, samples: &[Sample], f: &dyn Fn(&Sample) -> f64) -> Series {
    let d = decimate(samples, 4000);
    Series::solid(label, color, d.iter().map(|s| (s.t, f(s))).collect())
}

fn truth(label: &str, color: RGBColor, t1: f64, v: f64) -> Series {
    Series::dashed(label, color, vec![(0.0, v), (t1, v)])
}

/// Runs the pairs of [`ROBUSTNESS_SET`] and the single-sample faults, writes their CSV and
/// metrics and the comparison figures; returns the metrics and the figure stems.
pub fn robustness(out: &Path) -> Result<(Vec<Metrics>, Vec<String>), String> {
    let mut metrics = Vec::new();
    let mut runs = std::collections::BTreeMap::new();
    for (a, b) in ROBUSTNESS_SET {
        for name in [a, b] {
            if runs.contains_key(*name) {
                continue;
            }
            let s = load(name).map_err(|e| e.to_string())?;
            let w = run_and_write(&s, out, false)?;
            println!("{}", w.metrics.line());
            metrics.push(w.metrics);
            runs.insert(name.to_string(), (s, w.run.samples));
        }
    }
    let get = |n: &str| runs.get(n).map(|(_, s)| s.as_slice()).unwrap_or(&[]);
    let true_phi = |n: &str| -> Result<[f64; 12], String> {
        let (s, _) = runs.get(n).ok_or_else(|| format!("{n} did not run"))?;
        let b = s.build().map_err(|(f, m)| format!("{f}: {m}"))?;
        Ok(b.plant.params.to_vector().into())
    };
    let mut stems = Vec::new();
    let t_end = |n: &str| get(n).last().map_or(1.0, |s| s.t);

    // Anti-windup.
    let (off, on) = ("saturation-windup", "saturation-antiwindup");
    let phi = true_phi(off)?;
    let both = |f: &dyn Fn(&Sample) -> f64| {
        vec![
            line("without anti-windup", PALETTE[1], get(off), f),
            line("with anti-windup", PALETTE[0], get(on), f),
        ]
    };
    let mut estimates = vec![
        line("f̂_d1 without anti-windup", PALETTE[1], get(off), &|s| {
            s.phihat[6]
        }),
        line("f̂_d1 with anti-windup", PALETTE[0], get(on), &|s| s.phihat[6]),
        line("â1 without anti-windup", PALETTE[4], get(off), &|s| s.phihat[9]),
        line("â1 with anti-windup", PALETTE[2], get(on), &|s| s.phihat[9]),
    ];
    estimates.push(truth("true f_d1 = 5.3", GREY, t_end(off), phi[6]));
    estimates.push(truth("true a1 = 2.56", PALETTE[2], t_end(off), phi[9]));
    let stem = "robustness_antiwindup";
    save(
        &out.join(stem),
        &[
            Chart {
                title: "set 2 at 10 kHz, |τ| ≤ (33, 20, 10) N·m: task-space error ‖e‖".into(),
                x_label: "time [s]".into(),
                y_label: "‖e‖ [m]".into(),
                series: both(&norm_e),
                log_y: true,
                legend: Legend::LowerRight,
                ..Chart::default()
            },
            Chart {
                title: "sub-task error |y_s| = |θ2 − 1|".into(),
                x_label: "time [s]".into(),
                y_label: "|y_s| [rad]".into(),
                series: both(&|s| s.ys.abs()),
                log_y: true,
                legend: Legend::LowerRight,
                ..Chart::default()
            },
            Chart {
                title: "estimates (dashed: true values)".into(),
                x_label: "time [s]".into(),
                y_label: "f̂_d1 [N·m·s], â1 [kg·m]".into(),
                series: estimates,
                legend: Legend::LowerRight,
                ..Chart::default()
            },
        ],
        (1000, 1100),
    )?;
    stems.push(stem.to_string());

    // Projection under noise.
    let (off, on) = ("noise-drift", "noise-drift-projection");
    let phi = true_phi(off)?;
    let friction = |n: &str, what: &str| -> Vec<Series> {
        let mut v: Vec<Series> = (0..3)
            .map(|i| {
                line(
                    &format!("f̂_d{} {what}", i + 1),
                    PALETTE[i],
                    get(n),
                    &move |s: &Sample| s.phihat[6 + i],
                )
            })
            .collect();
        for i in 0..3 {
            v.push(truth("", PALETTE[i], t_end(n), phi[6 + i]));
        }
        v
    };
    let stem = "robustness_projection";
    save(
        &out.join(stem),
        &[
            Chart {
                title: "set 2 at 10 kHz, noise σθ = 1 mrad, σθ̇ = 0.1 rad/s: ‖e‖".into(),
                x_label: "time [s]".into(),
                y_label: "‖e‖ [m]".into(),
                series: vec![
                    line("without projection", PALETTE[1], get(off), &norm_e),
                    line("with projection onto [0, ≈2φ]", PALETTE[0], get(on), &norm_e),
                ],
                log_y: true,
                legend: Legend::LowerRight,
                ..Chart::default()
            },
            Chart {
                title: "friction estimates without projection (dashed: true)".into(),
                x_label: "time [s]".into(),
                y_label: "[N·m·s]".into(),
                series: friction(off, "without"),
                legend: Legend::LowerRight,
                ..Chart::default()
            },
            Chart {
                title: "friction estimates with projection (dashed: true)".into(),
                x_label: "time [s]".into(),
                y_label: "[N·m·s]".into(),
                series: friction(on, "with"),
                legend: Legend::MiddleRight,
                ..Chart::default()
            },
        ],
        (1000, 1100),
    )?;
    stems.push(stem.to_string());

    // Payload step.
    let (off, on) = ("paper-set2-sampled-10k", "fault-payload-step");
    let (before, after) = (true_phi(off)?, true_phi(on)?);
    let (t_step, t1) = (25.0, t_end(on));
    let step_truth = |i: usize, color| {
        Series::dashed(
            "",
            color,
            vec![
                (0.0, before[i]),
                (t_step, before[i]),
                (t_step, after[i]),
                (t1, after[i]),
            ],
        )
    };
    let stem = "robustness_payload";
    save(
        &out.join(stem),
        &[
            Chart {
                title: "set 2 at 10 kHz, 1 kg at the tip from t = 25 s (unannounced): ‖e‖".into(),
                x_label: "time [s]".into(),
                y_label: "‖e‖ [m]".into(),
                series: vec![
                    line("no payload", PALETTE[0], get(off), &norm_e),
                    line("1 kg payload at 25 s", PALETTE[1], get(on), &norm_e),
                ],
                log_y: true,
                legend: Legend::LowerRight,
                ..Chart::default()
            },
            Chart {
                title: "gravity-lump estimates with the payload (dashed: true, stepping at 25 s)".into(),
                x_label: "time [s]".into(),
                y_label: "[kg·m]".into(),
                series: vec![
                    line("â1", PALETTE[0], get(on), &|s| s.phihat[9]),
                    line("â2", PALETTE[1], get(on), &|s| s.phihat[10]),
                    line("â3", PALETTE[2], get(on), &|s| s.phihat[11]),
                    step_truth(9, PALETTE[0]),
                    step_truth(10, PALETTE[1]),
                    step_truth(11, PALETTE[2]),
                ],
                legend: Legend::MiddleRight,
                ..Chart::default()
            },
        ],
        (1000, 800),
    )?;
    stems.push(stem.to_string());

    // Single-sample faults at t = 5 s against the clean run.
    let mut base = load("paper-set2-sampled-10k").map_err(|e| e.to_string())?;
    base.duration = 7.0;
    let one = |f: FaultSpec| -> Result<Vec<Sample>, String> {
        let mut s: Scenario = base.clone();
        s.faults = Some(f);
        Ok(run(&s, Default::default())?.samples)
    };
    let at5 = || TickSet {
        at: vec![5.0],
        every: None,
    };
    let cases: Vec<(&str, Vec<Sample>)> = vec![
        ("no fault", run(&base, Default::default())?.samples),
        (
            "dropped sample at 5 s",
            one(FaultSpec {
                dropped_samples: Some(at5()),
                ..FaultSpec::default()
            })?,
        ),
        (
            "missed deadline at 5 s",
            one(FaultSpec {
                missed_deadlines: Some(at5()),
                ..FaultSpec::default()
            })?,
        ),
        (
            "+0.5 rad on θ2 for one sample at 5 s",
            one(FaultSpec {
                corrupt_samples: vec![CorruptSample {
                    time: 5.0,
                    joint: 2,
                    offset: 0.5,
                }],
                ..FaultSpec::default()
            })?,
        ),
        (
            "θ3 encoder stuck from 5 s",
            one(FaultSpec {
                stuck_encoder: Some(StuckEncoder { joint: 3, from: 5.0 }),
                ..FaultSpec::default()
            })?,
        ),
    ];
    let window = |s: &[Sample]| -> Vec<(f64, f64)> {
        s.iter()
            .filter(|x| (4.5..=7.0).contains(&x.t))
            .map(|x| (x.t, norm_e(x)))
            .collect()
    };
    let deviation = |s: &[Sample]| -> Vec<(f64, f64)> {
        s.iter()
            .zip(&cases[0].1)
            .filter(|(x, _)| (4.5..=7.0).contains(&x.t))
            .map(|(x, c)| (x.t, (x.e[0] - c.e[0]).hypot(x.e[1] - c.e[1])))
            .collect()
    };
    let stem = "robustness_faults";
    save(
        &out.join(stem),
        &[
            Chart {
                title: "set 2 at 10 kHz, one fault at t = 5 s: ‖e‖".into(),
                x_label: "time [s]".into(),
                y_label: "‖e‖ [m]".into(),
                series: cases
                    .iter()
                    .enumerate()
                    .map(|(i, (n, s))| Series::solid(*n, PALETTE[i], window(s)))
                    .collect(),
                log_y: true,
                legend: Legend::LowerRight,
                ..Chart::default()
            },
            Chart {
                title: "how far the fault moved the tip: ‖e_fault − e_no fault‖".into(),
                x_label: "time [s]".into(),
                y_label: "[m]".into(),
                series: cases
                    .iter()
                    .enumerate()
                    .skip(1)
                    .map(|(i, (n, s))| Series::solid(*n, PALETTE[i], deviation(s)))
                    .collect(),
                log_y: true,
                legend: Legend::LowerRight,
                ..Chart::default()
            },
        ],
        (1000, 900),
    )?;
    stems.push(stem.to_string());
    Ok((metrics, stems))
}
