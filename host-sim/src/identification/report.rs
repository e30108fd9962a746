//! `host-sim identification`: the measured chain. Runs the built-in exciting
//! scenario (60 s, 10 kHz, 14-bit encoders, 0.01 rad/s velocity noise), identifies φ from its
//! CSV — the measured θ, θ̇ and the applied τ, as a real log has them — compares every
//! parameter with the truth, predicts the filtered torque of fresh validation runs with the
//! identified model, runs the core's recursive least squares along the same log, and writes
//! `identification.json`, `IDENTIFICATION.md` and a figure.

use super::batch::{self, BatchOptions, BatchResult};
use super::log;
use super::params_file::lumped_toml;
use crate::plots::{save, Chart, Legend, Series, PALETTE};
use crate::runner::run_and_write;
use crate::scenario::{self, NoiseSpec, Scenario};
use controller_core::identification::recursive_least_squares::{RecursiveLeastSquares, RlsConfig};
use controller_core::ParameterVector;
use serde::Serialize;
use std::path::Path;

/// Names of φ's entries, in order, with their units.
pub const PARAMETER_NAMES: [(&str, &str); 12] = [
    ("β₁", "kg·m²"),
    ("β₂", "kg·m²"),
    ("β₃", "kg·m²"),
    ("p₁", "kg·m²"),
    ("p₂", "kg·m²"),
    ("p₃", "kg·m²"),
    ("f_d1", "N·m·s/rad"),
    ("f_d2", "N·m·s/rad"),
    ("f_d3", "N·m·s/rad"),
    ("a₁", "kg·m"),
    ("a₂", "kg·m"),
    ("a₃", "kg·m"),
];

/// The relative error goal on every identifiable parameter.
pub const PARAMETER_GOAL: f64 = 0.02;
/// The goal on the RMS torque prediction error relative to the RMS torque.
pub const PREDICTION_GOAL: f64 = 0.02;

/// One parameter's result.
#[derive(Debug, Clone, Serialize)]
pub struct ParameterRow {
    /// Name.
    pub name: String,
    /// Unit.
    pub unit: String,
    /// The plant's value.
    pub truth: f64,
    /// Identified from the noisy run.
    pub estimate: f64,
    /// Its standard deviation.
    pub std: f64,
    /// (estimate − truth)/truth.
    pub relative_error: f64,
    /// Identified from the same run without sensor noise.
    pub noise_free_relative_error: f64,
    /// Whether the log determines it.
    pub identifiable: bool,
}

/// Torque prediction on one validation run.
#[derive(Debug, Clone, Serialize)]
pub struct ValidationRow {
    /// Scenario.
    pub run: String,
    /// RMS W\[τ\] per joint, N·m.
    pub rms_torque: [f64; 3],
    /// RMS(W\[τ\] − Y_f φ̂)/RMS(W\[τ\]) per joint, identified φ̂.
    pub identified: [f64; 3],
    /// The same with the true φ (what noise alone leaves).
    pub truth: [f64; 3],
    /// The same with the CAD prior.
    pub prior: [f64; 3],
    /// Identified φ̂ on the simulation's true θ, θ̇ (model error without sensor noise).
    pub identified_noise_free_state: [f64; 3],
    /// The same, all joints together: ‖·‖ over the stacked equations.
    pub identified_total: f64,
}

/// Everything `identification.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The excitation scenario.
    pub scenario: String,
    /// λ, rad/s.
    pub filter_bandwidth: f64,
    /// Half-width of the velocity average, s.
    pub velocity_window: f64,
    /// Log period, s.
    pub log_period: f64,
    /// Stacked equations.
    pub equations: usize,
    /// Huber-down-weighted equations.
    pub downweighted: usize,
    /// Per parameter.
    pub parameters: Vec<ParameterRow>,
    /// cond of the weighted stacked regressor.
    pub condition_number: f64,
    /// cond with unit-norm columns.
    pub scaled_condition_number: f64,
    /// Numerical rank (of 12).
    pub rank: usize,
    /// Robust scale of each joint's equation error, N·m.
    pub joint_error_scale: [f64; 3],
    /// Largest |relative error| over the identifiable parameters.
    pub worst_relative_error: f64,
    /// Validation runs.
    pub validation: Vec<ValidationRow>,
    /// (t, ‖φ̂ − φ‖/‖φ‖) of recursive least squares at 100 Hz along the log, every second.
    pub rls_convergence: Vec<(f64, f64)>,
    /// The filter bandwidth's effect: the same log and validation identified at other λ.
    pub bandwidth_sweep: Vec<SweepRow>,
    /// The velocity average's effect (at the default λ): (half-width s, worst error, parameter).
    pub window_sweep: Vec<(f64, f64, String)>,
    /// Other noise realisations of the same excitation: noise seeds used.
    pub repeat_seeds: Vec<u64>,
    /// Per parameter, the largest |relative error| over the main run and the repeats.
    pub repeat_worst_relative_error: [f64; 12],
    /// RMS over the repeats and parameters of (φ̂ − φ)/σ (1 for exact σ and no bias).
    pub repeat_rms_z: f64,
}

/// Noise seeds of the repeated runs.
pub const REPEAT_SEEDS: [u64; 4] = [21, 22, 23, 24];

/// One λ of the bandwidth sweep.
#[derive(Debug, Clone, Serialize)]
pub struct SweepRow {
    /// λ, rad/s.
    pub filter_bandwidth: f64,
    /// Largest |relative error| over the parameters.
    pub worst_relative_error: f64,
    /// Which parameter.
    pub worst_parameter: String,
    /// The same without the velocity average (error, parameter).
    pub without_average: (f64, String),
    /// All-joint prediction error on each validation run.
    pub validation_total: Vec<f64>,
}

/// λ values of the sweep, rad/s.
pub const SWEEP: [f64; 5] = [10.0, 5.0, 2.0, 1.0, 0.5];
/// Velocity-average half-widths of the sweep, s.
pub const WINDOW_SWEEP: [f64; 4] = [0.0, 0.005, 0.01, 0.02];

fn with_noise_seed(mut s: Scenario, seed: u64) -> Scenario {
    if let Some(n) = &mut s.noise {
        n.seed = seed;
    }
    s
}

fn identify_run(s: &Scenario, out: &Path, options: &BatchOptions) -> Result<(log::Log, BatchResult), String> {
    run_and_write(s, out, false)?;
    let path = out.join(format!("{}.csv", s.name));
    let log = log::read(&path)?;
    if log.state != log::StateColumns::Measured {
        return Err(format!("{}: no measured columns", path.display()));
    }
    let r = batch::identify(&log, options).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok((log, r))
}

/// Recursive least squares (the core's, f64) on every 10th filtered row: ‖φ̂ − φ‖/‖φ‖ each second.
fn rls_along(
    log: &log::Log,
    options: &BatchOptions,
    truth: &ParameterVector<f64>,
) -> Result<Vec<(f64, f64)>, String> {
    let rows = batch::filtered_rows(log, &options.geometry, options.filter_bandwidth)?;
    let config = RlsConfig {
        forgetting: 1.0 - 1e-4,
        max_trace: 1e5,
        initial_covariance: ParameterVector::repeat(100.0),
        noise_variance: [1e-2; 3],
    };
    let mut rls = RecursiveLeastSquares::new(config, ParameterVector::zeros()).map_err(|e| e.to_string())?;
    let every = ((0.01 / log.period).round() as usize).max(1);
    let mut out = Vec::new();
    let mut next = 1.0;
    for (k, (t, y, w)) in rows.iter().enumerate() {
        if k % every == 0 {
            rls.update(y, w).map_err(|e| format!("RLS at t = {t} s: {e}"))?;
        }
        if *t >= next - 1e-9 {
            out.push((*t, (rls.estimate() - truth).norm() / truth.norm()));
            next += 1.0;
        }
    }
    Ok(out)
}

/// Runs the chain and writes its files to `out` (and, with `snapshot`, the Markdown and the
/// figure into `<snapshot>/IDENTIFICATION.md` and `<snapshot>/figures/`).
pub fn identification(out: &Path, snapshot: Option<&Path>, options: &BatchOptions) -> Result<Report, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let excite = scenario::load("excite").map_err(|e| e.to_string())?;
    let truth_params = excite.plant.resolve()?.1;
    let truth = truth_params.to_vector();
    println!(
        "identification: running `{}` ({} s at 10 kHz) …",
        excite.name, excite.duration
    );
    let (log, result) = identify_run(&excite, out, options)?;
    let mut clean = excite.clone();
    clean.name = format!("{}-noise-free", excite.name);
    clean.noise = None;
    let (_, clean_result) = identify_run(&clean, out, options)?;
    let mut parameters = Vec::new();
    for i in 0..12 {
        let rel = |e: f64| (e - truth[i]) / truth[i];
        parameters.push(ParameterRow {
            name: PARAMETER_NAMES[i].0.to_string(),
            unit: PARAMETER_NAMES[i].1.to_string(),
            truth: truth[i],
            estimate: result.estimate[i],
            std: result.std[i],
            relative_error: rel(result.estimate[i]),
            noise_free_relative_error: rel(clean_result.estimate[i]),
            identifiable: result.identifiable[i],
        });
    }
    let worst = parameters
        .iter()
        .filter(|p| p.identifiable)
        .map(|p| p.relative_error.abs())
        .fold(0.0, f64::max);
    let params_path = out.join("identified.toml");
    let text = lumped_toml(
        &options.geometry,
        &result.estimate,
        &result.std,
        &format!(
            "Identified by `host-sim identification` from {}.csv (measured columns, {} equations, lambda = {} rad/s).",
            excite.name, result.equations, options.filter_bandwidth
        ),
    )?;
    std::fs::write(&params_path, text).map_err(|e| format!("{}: {e}", params_path.display()))?;
    // Validation: fresh runs the identification never saw.
    let prior: [f64; 12] = super::excite::prior().to_vector().into();
    let truth_array: [f64; 12] = truth.into();
    let mut validation = Vec::new();
    let mut validation_logs = Vec::new();
    let mut paper = scenario::load("paper-set2-sampled-10k").map_err(|e| e.to_string())?;
    paper.name = "paper-set2-sampled-10k-hil-noise".into();
    paper.noise = Some(NoiseSpec {
        theta_std: 0.0,
        dtheta_std: 0.01,
        encoder_bits: Some(14),
        seed: 11,
    });
    for s in [
        with_noise_seed(scenario::load("excite-validation").map_err(|e| e.to_string())?, 5),
        paper,
    ] {
        println!("identification: validation run `{}` …", s.name);
        run_and_write(&s, out, false)?;
        let v = log::read(&out.join(format!("{}.csv", s.name)))?;
        let g = &options.geometry;
        let lam = options.filter_bandwidth;
        let (e_id, rms) = batch::prediction_error(&v, g, lam, &result.estimate)?;
        let (e_true, _) = batch::prediction_error(&v, g, lam, &truth_array)?;
        let (e_prior, _) = batch::prediction_error(&v, g, lam, &prior)?;
        let v_true = log::read_columns(&out.join(format!("{}.csv", s.name)), log::StateColumns::True)?;
        let (e_clean, rms_clean) = batch::prediction_error(&v_true, g, lam, &result.estimate)?;
        validation_logs.push(v);
        let ratio = |e: [f64; 3]| [0, 1, 2].map(|j| e[j] / rms[j]);
        let total = (e_id.iter().map(|x| x * x).sum::<f64>() / rms.iter().map(|x| x * x).sum::<f64>()).sqrt();
        validation.push(ValidationRow {
            run: s.name.clone(),
            rms_torque: rms,
            identified: ratio(e_id),
            truth: ratio(e_true),
            prior: ratio(e_prior),
            identified_noise_free_state: [0, 1, 2].map(|j| e_clean[j] / rms_clean[j]),
            identified_total: total,
        });
    }
    let rls_convergence = rls_along(&log, options, &truth)?;
    // The same excitation with other sensor noise: is the result a lucky draw, and do the
    // standard deviations describe the spread?
    let mut repeat_worst = [0.0f64; 12];
    let mut z = Vec::new();
    for (i, w) in repeat_worst.iter_mut().enumerate() {
        *w = ((result.estimate[i] - truth[i]) / truth[i]).abs();
    }
    for seed in REPEAT_SEEDS {
        let mut s = with_noise_seed(excite.clone(), seed);
        s.name = format!("{}-seed{seed}", excite.name);
        println!("identification: repeat with noise seed {seed} …");
        let (_, r) = identify_run(&s, out, options)?;
        let _ = std::fs::remove_file(out.join(format!("{}.csv", s.name)));
        for i in 0..12 {
            repeat_worst[i] = repeat_worst[i].max(((r.estimate[i] - truth[i]) / truth[i]).abs());
            z.push((r.estimate[i] - truth[i]) / r.std[i]);
        }
    }
    let repeat_rms_z = (z.iter().map(|x| x * x).sum::<f64>() / z.len() as f64).sqrt();
    // Why λ: the direct feed-through λY_p(θ̇_meas) carries the velocity noise unfiltered, an
    // errors-in-variables bias ∝ λ² on the inertial parameters; too small a λ filters the
    // motion itself away.
    let worst_of = |r: &BatchResult| {
        (0..12)
            .map(|i| (i, ((r.estimate[i] - truth[i]) / truth[i]).abs()))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a })
    };
    let mut window_sweep = Vec::new();
    for w in WINDOW_SWEEP {
        let o = BatchOptions {
            velocity_window: w,
            ..*options
        };
        let (i, e) = worst_of(&batch::identify(&log, &o)?);
        window_sweep.push((w, e, PARAMETER_NAMES[i].0.to_string()));
    }
    let mut bandwidth_sweep = Vec::new();
    for lam in SWEEP {
        let o = BatchOptions {
            filter_bandwidth: lam,
            ..*options
        };
        let r = batch::identify(&log, &o)?;
        let (worst_i, worst_e) = worst_of(&r);
        let (raw_i, raw_e) = worst_of(&batch::identify(
            &log,
            &BatchOptions {
                velocity_window: 0.0,
                ..o
            },
        )?);
        let mut totals = Vec::new();
        for v in &validation_logs {
            let (e, rms) = batch::prediction_error(v, &o.geometry, lam, &r.estimate)?;
            totals
                .push((e.iter().map(|x| x * x).sum::<f64>() / rms.iter().map(|x| x * x).sum::<f64>()).sqrt());
        }
        bandwidth_sweep.push(SweepRow {
            filter_bandwidth: lam,
            worst_relative_error: worst_e,
            worst_parameter: PARAMETER_NAMES[worst_i].0.to_string(),
            without_average: (raw_e, PARAMETER_NAMES[raw_i].0.to_string()),
            validation_total: totals,
        });
    }
    let c = &result.conditioning;
    let report = Report {
        scenario: excite.name.clone(),
        filter_bandwidth: options.filter_bandwidth,
        velocity_window: options.velocity_window,
        log_period: log.period,
        equations: result.equations,
        downweighted: result.downweighted,
        parameters,
        condition_number: c.condition_number,
        scaled_condition_number: c.scaled_condition_number,
        rank: c.rank,
        joint_error_scale: result.joint_error_scale,
        worst_relative_error: worst,
        validation,
        rls_convergence,
        bandwidth_sweep,
        window_sweep,
        repeat_seeds: REPEAT_SEEDS.to_vec(),
        repeat_worst_relative_error: repeat_worst,
        repeat_rms_z,
    };
    let json = out.join("identification.json");
    std::fs::write(
        &json,
        serde_json::to_string_pretty(&report).map_err(|e| e.to_string())? + "\n",
    )
    .map_err(|e| format!("{}: {e}", json.display()))?;
    let figure = "identification_rls";
    save(
        &out.join(figure),
        &[Chart {
            title: format!(
                "recursive least squares (core, 100 Hz) along `{}`: relative parameter error",
                report.scenario
            ),
            x_label: "time [s]".into(),
            y_label: "‖φ̂ − φ‖ / ‖φ‖".into(),
            series: vec![
                Series::solid("RLS", PALETTE[0], report.rls_convergence.clone()),
                Series::dashed(
                    "batch (whole log)",
                    PALETTE[1],
                    vec![
                        (0.0, batch_error(&result, &truth)),
                        (excite.duration, batch_error(&result, &truth)),
                    ],
                ),
            ],
            log_y: true,
            legend: Legend::UpperRight,
            ..Chart::default()
        }],
        (1000, 500),
    )?;
    crate::output::write_report(
        out,
        snapshot,
        "IDENTIFICATION.md",
        &markdown(&report, &excite),
        &[figure],
    )?;
    Ok(report)
}

fn batch_error(r: &BatchResult, truth: &ParameterVector<f64>) -> f64 {
    (ParameterVector::from(r.estimate) - truth).norm() / truth.norm()
}

fn pct(x: f64) -> String {
    format!("{:+.2} %", 100.0 * x)
}

/// The generated Markdown (host-sim/IDENTIFICATION.md).
pub fn markdown(r: &Report, excite: &Scenario) -> String {
    let mut s = String::new();
    s.push_str("# Identification of the 3R arm: measured\n\n");
    s.push_str(
        "Generated by `cargo run --release -p host-sim -- identification --out out/identification \
         --snapshot host-sim`; do not edit by hand.\n\n",
    );
    let noise = excite.noise.as_ref();
    s.push_str(&format!(
        "**Run.** Built-in scenario `{}` (`host-sim/scenarios/{}.toml`, written by `host-sim excite`): \
         {} s, sampled data at 10 kHz, the exact-model law with the CAD prior and no sub-task, a task-space \
         Fourier series; sensors: {}-bit encoders, {} rad/s velocity noise; viscous friction in the plant. \
         **Identification** (`host-sim identify`) reads the CSV as a real log: the measured θ, θ̇ \
         (`theta_meas*`, `dtheta_meas*`) and the applied τ, every {} ms; the measured θ̇ averaged over a centred \
         ±{} ms window (offline, zero phase); filtered regressor λ = {} rad/s; {} equations, {} down-weighted by \
         Huber's ψ; weighted least squares, standard deviations from 2 s block sums of the score (the filter \
         correlates neighbouring rows).\n\n",
        r.scenario,
        r.scenario,
        excite.duration,
        noise.and_then(|n| n.encoder_bits).unwrap_or(0),
        noise.map_or(0.0, |n| n.dtheta_std),
        r.log_period * 1e3,
        r.velocity_window * 1e3,
        r.filter_bandwidth,
        r.equations,
        r.downweighted
    ));
    s.push_str(&format!(
        "**Conditioning** of the weighted stacked regressor: cond = {:.1}, with unit-norm columns {:.1}, \
         numerical rank {} of 12. Robust scale of each joint's equation error: {} N·m.\n\n",
        r.condition_number,
        r.scaled_condition_number,
        r.rank,
        r.joint_error_scale.map(|x| format!("{x:.2e}")).join(", ")
    ));
    s.push_str("| parameter | truth | identified ± 1σ | error | goal ±2 % | error without sensor noise |\n|---|---:|---:|---:|---|---:|\n");
    for p in &r.parameters {
        let ok = if !p.identifiable {
            "not identifiable".to_string()
        } else if p.relative_error.abs() <= PARAMETER_GOAL {
            "met".to_string()
        } else {
            "**not met**".to_string()
        };
        s.push_str(&format!(
            "| {} [{}] | {:.4} | {:.4} ± {:.1e} | {} | {} | {} |\n",
            p.name,
            p.unit,
            p.truth,
            p.estimate,
            p.std,
            pct(p.relative_error),
            ok,
            pct(p.noise_free_relative_error)
        ));
    }
    s.push_str(&format!(
        "\nWorst identifiable parameter: {:.2} % (goal 2 %).\n\n",
        100.0 * r.worst_relative_error
    ));
    let (wi, wv) = r
        .repeat_worst_relative_error
        .iter()
        .enumerate()
        .fold((0, 0.0), |a, (i, v)| if *v > a.1 { (i, *v) } else { a });
    s.push_str(&format!(
        "**Other noise realisations** (the same run with noise seeds {}): the worst parameter over all five runs \
         is off by {:.2} % ({}); per parameter: {}. RMS of (φ̂ − φ)/σ over the four repeats and twelve parameters: \
         {:.2} (1 if the standard deviations were exact and the estimates unbiased).\n\n",
        r.repeat_seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
        100.0 * wv,
        PARAMETER_NAMES[wi].0,
        r.parameters
            .iter()
            .zip(r.repeat_worst_relative_error)
            .map(|(p, w)| format!("{} {:.2} %", p.name, 100.0 * w))
            .collect::<Vec<_>>()
            .join(", "),
        r.repeat_rms_z
    ));
    s.push_str(
        "**Validation.** Fresh runs the identification never saw (a second excitation design with another \
         seed and other noise, and the paper's set 2 circle with the same sensors): RMS of the filtered torque \
         prediction error W[τ] − Y_f φ̂ over the RMS of W[τ], per joint (θ̈ is never measured, so the model is \
         compared where it can be: in the filtered domain). With the true φ the figure is what sensor noise \
         alone leaves.\n\n",
    );
    s.push_str("| run | RMS W[τ] [N·m] | identified φ̂ | true φ | CAD prior | identified φ̂ on the true θ, θ̇ | identified, all joints | goal < 2 % |\n|---|---|---|---|---|---|---:|---|\n");
    for v in &r.validation {
        let f = |x: [f64; 3]| x.map(|v| format!("{:.2} %", 100.0 * v)).join(", ");
        s.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {} | {:.2} % | {} |\n",
            v.run,
            v.rms_torque.map(|x| format!("{x:.2}")).join(", "),
            f(v.identified),
            f(v.truth),
            f(v.prior),
            f(v.identified_noise_free_state),
            100.0 * v.identified_total,
            if v.identified.iter().all(|x| *x < PREDICTION_GOAL) {
                "met (every joint)"
            } else if v.identified_total < PREDICTION_GOAL {
                "met (all joints), not every joint"
            } else {
                "**not met**"
            }
        ));
    }
    let at = |t: f64| {
        r.rls_convergence
            .iter()
            .find(|(x, _)| *x >= t - 1e-9)
            .map_or(f64::NAN, |(_, e)| *e)
    };
    s.push_str(&format!(
        "\n**Recursive least squares** (controller-core, f64, every 10 ms along the same log with the measured θ̇ \
         as the firmware has it, not averaged; forgetting 1 − 10⁻⁴, tr P ≤ 10⁵, from φ̂ = 0): ‖φ̂ − φ‖/‖φ‖ = \
         {:.2} % at 10 s, {:.2} % at 30 s, {:.2} % at 60 s.\n\n\
         ![RLS convergence](figures/identification_rls.png)\n",
        100.0 * at(10.0),
        100.0 * at(30.0),
        100.0 * at(60.0)
    ));
    s.push_str(
        "\n**Choice of λ.** W[τ] = Y_f φ holds for any λ, but Y_f = λY_p(θ, θ̇) + Z passes the measured θ̇ \
         straight through: velocity noise σ becomes regressor noise λσ on the inertial columns, whose signal is \
         a filtered acceleration — an errors-in-variables bias towards zero of about (λσ)²/E[θ̈²] that no amount \
         of data removes. \
         Below the motion's frequencies the filter removes the signal instead. The same log, identified at other λ \
         with and without the velocity average below:\n\n| λ [rad/s] | worst parameter error | without the \
         velocity average | validation, all joints |\n|---:|---|---|---|\n",
    );
    for w in &r.bandwidth_sweep {
        s.push_str(&format!(
            "| {} | {:.2} % ({}) | {:.2} % ({}) | {} |\n",
            w.filter_bandwidth,
            100.0 * w.worst_relative_error,
            w.worst_parameter,
            100.0 * w.without_average.0,
            w.without_average.1,
            w.validation_total
                .iter()
                .map(|x| format!("{:.2} %", 100.0 * x))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    s.push_str(&format!(
        "\n**Velocity average.** The measured θ̇ is averaged over a centred window before filtering: the \
         noise that λY_p passes straight through falls with the number of rows averaged, at a bias of \
         O(h²θ⃛). The same log at λ = {} rad/s:\n\n\
         | half-width [ms] | worst parameter error |\n|---:|---|\n",
        r.filter_bandwidth
    ));
    for (w, e, name) in &r.window_sweep {
        s.push_str(&format!("| {} | {:.2} % ({name}) |\n", w * 1e3, 100.0 * e));
    }
    s
}
