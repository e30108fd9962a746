//! `host-sim composite`: composite adaptation against the plain law, measured. Runs the
//! exciting trajectory (`excite-composite`, and the same with the prediction term dropped),
//! set 2 at 10 kHz (`composite-set2` with the least-squares gain, `composite-set2-gradient`
//! with the gain Γ, against `paper-set2-sampled-10k`) and the 1 kg payload step on the
//! exciting trajectory (`excite-composite-payload`, and its plain-law version), and writes
//! `composite.json`, `COMPOSITE.md` and the ‖φ̂ − φ‖/‖φ‖ figure.

use crate::plots::{save, Chart, Legend, Series, PALETTE};
use crate::scenario::{self, Scenario};
use crate::sim::{self, RunOptions, Sample};
use controller_core::plant::payload::with_tip_payload;
use controller_core::{ModelKnowledge, ParameterVector};
use serde::Serialize;
use std::path::Path;

/// The convergence target: ‖φ̂ − φ‖/‖φ‖ below this …
pub const TARGET_ERROR: f64 = 0.05;
/// … within this many seconds on the exciting trajectory, and staying there.
pub const TARGET_TIME: f64 = 30.0;

/// One run's measured numbers.
#[derive(Debug, Clone, Serialize)]
pub struct RunMetrics {
    /// Scenario name.
    pub name: String,
    /// What the run is.
    pub what: String,
    /// ‖φ̂ − φ‖/‖φ‖ at 10, 20, 30 s and at the end.
    pub error_at: [f64; 4],
    /// The end time, s.
    pub t_end: f64,
    /// From when on ‖φ̂ − φ‖/‖φ‖ stays below [`TARGET_ERROR`] to the end (None: never).
    pub below_target_from: Option<f64>,
    /// The largest ‖φ̂ − φ‖/‖φ‖ after [`TARGET_TIME`].
    pub max_error_after_target_time: f64,
    /// max ‖e‖ after 10 s, m.
    pub max_task_error_after_10s: f64,
    /// RMS ‖e‖ after 10 s, m.
    pub rms_task_error_after_10s: f64,
    /// (φ̂ᵢ − φᵢ)/φᵢ at the end.
    pub final_relative_errors: [f64; 12],
}

/// The payload step on the exciting trajectory (`excite-composite-payload`).
#[derive(Debug, Clone, Serialize)]
pub struct PayloadMetrics {
    /// Tip mass, kg.
    pub mass: f64,
    /// When it is added, s.
    pub time: f64,
    /// ‖φ̂ − φ_new‖/‖φ_new‖ 5, 10, 20 s after the step and at the end (φ_new: the lumps with
    /// the payload, `plant::payload::with_tip_payload`).
    pub error_after: [f64; 4],
    /// How long after the step ‖φ̂ − φ_new‖/‖φ_new‖ is below [`TARGET_ERROR`] for good (None:
    /// not by the end).
    pub settle_time: Option<f64>,
    /// (φ̂ᵢ − φ_new,ᵢ)/φ_new,ᵢ at the end.
    pub final_relative_errors: [f64; 12],
    /// φ_new,ᵢ − φᵢ: what the payload changed.
    pub change: [f64; 12],
    /// max ‖e‖ in the 5 s after the step, m: composite adaptation …
    pub max_task_error_after_step: f64,
    /// … and the plain law with the same Γ (the prediction term dropped), m.
    pub plain_max_task_error_after_step: f64,
}

/// Everything `host-sim composite` measured.
#[derive(Debug, Clone, Serialize)]
pub struct CompositeReport {
    /// Exciting trajectory: composite, then the plain law with the same Γ.
    pub exciting: [RunMetrics; 2],
    /// Set 2 at 10 kHz: composite with the least-squares gain, composite with the gain Γ, the
    /// plain law.
    pub set2: [RunMetrics; 3],
    /// The 1 kg payload step on the exciting trajectory.
    pub payload: PayloadMetrics,
    /// P(0) of the exciting composite run (its `gamma`).
    pub exciting_gamma: [f64; 12],
    /// Whether the exciting composite run meets the target (below 5 % by 30 s, staying).
    pub exciting_target_met: bool,
    /// Whether composite set 2 (least-squares gain) tracks no worse than the plain law (max ‖e‖
    /// after 10 s).
    pub set2_tracking_no_worse: bool,
}

/// The same scenario with the prediction term dropped (the plain law, same Γ and φ̂(0)).
pub fn plain_version(s: &Scenario) -> Scenario {
    let mut p = s.clone();
    if let ModelKnowledge::Composite { adaptation, .. } = s.controller.model {
        p.controller.model = ModelKnowledge::Adaptive(adaptation);
    }
    p.name = format!("{}-plain", s.name);
    p
}

/// The samples of `s` run to its end; refused, naming the outcome, if it stopped early.
fn completed_run(s: &Scenario) -> Result<Vec<Sample>, String> {
    let r = sim::run(s, RunOptions::default())?;
    match r.outcome {
        sim::Outcome::Completed => Ok(r.samples),
        other => Err(format!("{}: {other:?}", s.name)),
    }
}

/// ‖φ̂ − φ‖/‖φ‖ at one sample.
fn estimate_error(x: &Sample, truth: &ParameterVector<f64>) -> f64 {
    (ParameterVector::from(x.phihat) - truth).norm() / truth.norm()
}

/// [`estimate_error`] at the first sample at or after `t` (the last one if none is).
fn estimate_error_at(samples: &[Sample], truth: &ParameterVector<f64>, t: f64) -> f64 {
    samples
        .iter()
        .find(|x| x.t >= t - 1e-9)
        .or(samples.last())
        .map_or(f64::NAN, |x| estimate_error(x, truth))
}

/// (φ̂ᵢ − φᵢ)/φᵢ at the last sample.
fn final_relative_errors(samples: &[Sample], truth: &ParameterVector<f64>) -> [f64; 12] {
    let phi = samples.last().map_or([f64::NAN; 12], |x| x.phihat);
    core::array::from_fn(|i| (phi[i] - truth[i]) / truth[i])
}

fn measure(s: &Scenario, what: &str) -> Result<(RunMetrics, Vec<Sample>), String> {
    let truth = s.plant.resolve()?.1.to_vector();
    let samples = completed_run(s)?;
    let error = |x: &Sample| estimate_error(x, &truth);
    let at = |t: f64| estimate_error_at(&samples, &truth, t);
    let t_end = samples.last().map_or(0.0, |x| x.t);
    let last_above = samples.iter().rposition(|x| error(x) >= TARGET_ERROR);
    let below_target_from = match last_above {
        None => Some(0.0),
        Some(i) if i + 1 < samples.len() => samples.get(i + 1).map(|x| x.t),
        Some(_) => None,
    };
    let after = |t: f64| samples.iter().filter(move |x| x.t > t);
    let max_error_after_target_time = after(TARGET_TIME).map(error).fold(0.0, f64::max);
    let norm_e = |x: &Sample| x.e[0].hypot(x.e[1]);
    let max_task_error_after_10s = after(10.0).map(norm_e).fold(0.0, f64::max);
    let (sum, n) = after(10.0).fold((0.0, 0usize), |(a, n), x| (a + norm_e(x).powi(2), n + 1));
    let final_relative_errors = final_relative_errors(&samples, &truth);
    Ok((
        RunMetrics {
            name: s.name.clone(),
            what: what.to_string(),
            error_at: [at(10.0), at(20.0), at(30.0), at(t_end)],
            t_end,
            below_target_from,
            max_error_after_target_time,
            max_task_error_after_10s,
            rms_task_error_after_10s: (sum / n.max(1) as f64).sqrt(),
            final_relative_errors,
        },
        samples,
    ))
}

fn measure_payload(s: &Scenario) -> Result<PayloadMetrics, String> {
    let step = s
        .faults
        .as_ref()
        .and_then(|f| f.payload_step)
        .ok_or_else(|| format!("{}: no payload step", s.name))?;
    let (geometry, params) = s.plant.resolve()?;
    let before = params.to_vector();
    let truth = with_tip_payload(&params, geometry.link_lengths, step.mass).to_vector();
    let samples = completed_run(s)?;
    let at = |t: f64| estimate_error_at(&samples, &truth, t);
    let t_end = samples.last().map_or(0.0, |x| x.t);
    let last_above = samples
        .iter()
        .rposition(|x| x.t <= step.time || estimate_error(x, &truth) >= TARGET_ERROR);
    let settle_time = match last_above {
        Some(i) if i + 1 < samples.len() => samples.get(i + 1).map(|x| x.t - step.time),
        _ => None,
    };
    let excursion = |samples: &[Sample]| {
        samples
            .iter()
            .filter(|x| x.t > step.time && x.t <= step.time + 5.0)
            .map(|x| x.e[0].hypot(x.e[1]))
            .fold(0.0, f64::max)
    };
    let plain = completed_run(&plain_version(s))?;
    Ok(PayloadMetrics {
        mass: step.mass,
        time: step.time,
        error_after: [
            at(step.time + 5.0),
            at(step.time + 10.0),
            at(step.time + 20.0),
            at(t_end),
        ],
        settle_time,
        final_relative_errors: final_relative_errors(&samples, &truth),
        change: core::array::from_fn(|i| truth[i] - before[i]),
        max_task_error_after_step: excursion(&samples),
        plain_max_task_error_after_step: excursion(&plain),
    })
}

/// ‖φ̂ − φ‖/‖φ‖ over time, over all twelve lumps or without the one at `without` (a lump the
/// motion does not excite).
fn error_series(s: &Scenario, samples: &[Sample], without: Option<usize>) -> Result<Vec<(f64, f64)>, String> {
    let mut truth = s.plant.resolve()?.1.to_vector();
    let mask = ParameterVector::from_fn(|i, _| if Some(i) == without { 0.0 } else { 1.0 });
    truth.component_mul_assign(&mask);
    Ok(crate::plots::decimate(samples, 2000)
        .into_iter()
        .map(|x| {
            let tilde = (ParameterVector::from(x.phihat) - truth).component_mul(&mask);
            (x.t, tilde.norm() / truth.norm())
        })
        .collect())
}

/// ‖e‖ over time, m.
fn task_error_series(samples: &[Sample]) -> Vec<(f64, f64)> {
    crate::plots::decimate(samples, 2000)
        .into_iter()
        .map(|x| (x.t, x.e[0].hypot(x.e[1]).max(1e-9)))
        .collect()
}

/// f_d2's index in φ: not excited on set 2 (the sub-task holds θ₂).
const FRICTION_2: usize = 7;

/// The figure's file name (without extension).
pub const FIGURE: &str = "composite_phi_error";

/// Runs the six scenarios (and the payload run's plain version), writes `composite.json`, `COMPOSITE.md` and the figure to `out`
/// (and, with `snapshot`, `COMPOSITE.md` and the PNG into `<snapshot>/` and
/// `<snapshot>/figures/`).
pub fn composite(out: &Path, snapshot: Option<&Path>) -> Result<CompositeReport, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let load = |n: &str| scenario::load(n).map_err(|e| e.to_string());
    let excite = load("excite-composite")?;
    let set2 = load("composite-set2")?;
    let set2_gradient = load("composite-set2-gradient")?;
    let set2_plain = load("paper-set2-sampled-10k")?;
    let excite_plain = plain_version(&excite);
    let (ec, ec_s) = measure(
        &excite,
        "exciting trajectory, composite, least-squares gain (λ = 5 rad/s, κ = 1, memory 2 s)",
    )?;
    let (ep, ep_s) = measure(&excite_plain, "exciting trajectory, plain law, Γ = that P(0)")?;
    let (sc, sc_s) = measure(
        &set2,
        "set 2 at 10 kHz, composite, least-squares gain (same settings)",
    )?;
    let (sg, sg_s) = measure(
        &set2_gradient,
        "set 2 at 10 kHz, composite, gain Γ (paper's Γ, λ = 2 rad/s, κ = 1)",
    )?;
    let (sp, sp_s) = measure(&set2_plain, "set 2 at 10 kHz, plain law (paper's Γ)")?;
    let payload = measure_payload(&load("excite-composite-payload")?)?;
    let exciting_gamma = excite
        .controller
        .model
        .adaptation()
        .map_or([f64::NAN; 12], |a| a.gamma.into());
    let exciting_target_met = ec.below_target_from.is_some_and(|t| t <= TARGET_TIME);
    let set2_tracking_no_worse = sc.max_task_error_after_10s <= sp.max_task_error_after_10s;
    let report = CompositeReport {
        exciting: [ec, ep],
        set2: [sc, sg, sp],
        payload,
        exciting_gamma,
        exciting_target_met,
        set2_tracking_no_worse,
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    std::fs::write(out.join("composite.json"), json).map_err(|e| format!("{}: {e}", out.display()))?;
    let panel = |title: &str,
                 runs: &[(&Scenario, &[Sample], &str)],
                 without: Option<usize>|
     -> Result<Chart, String> {
        let mut series = Vec::new();
        for (i, (s, samples, label)) in runs.iter().enumerate() {
            series.push(Series::solid(
                *label,
                PALETTE[i],
                error_series(s, samples, without)?,
            ));
        }
        let n = series.first().and_then(|s| s.points.last()).map_or(60.0, |p| p.0);
        series.push(Series::dashed(
            "5 %",
            PALETTE[runs.len()],
            vec![(0.0, TARGET_ERROR), (n, TARGET_ERROR)],
        ));
        Ok(Chart {
            title: title.into(),
            x_label: "t [s]".into(),
            y_label: "‖φ̂ − φ‖ / ‖φ‖".into(),
            series,
            log_y: true,
            legend: Legend::UpperRight,
            ..Chart::default()
        })
    };
    let set2_runs: [(&Scenario, &[Sample], &str); 3] = [
        (&set2, &sc_s, "composite, least-squares gain"),
        (&set2_gradient, &sg_s, "composite, gain Γ"),
        (&set2_plain, &sp_s, "plain law"),
    ];
    let tracking = Chart {
        title: "set 2: tracking error".into(),
        x_label: "t [s]".into(),
        y_label: "‖e‖ [m]".into(),
        series: set2_runs
            .iter()
            .enumerate()
            .map(|(i, (_, samples, label))| Series::solid(*label, PALETTE[i], task_error_series(samples)))
            .collect(),
        log_y: true,
        legend: Legend::UpperRight,
        ..Chart::default()
    };
    let panels = [
        panel(
            "exciting trajectory (14-bit encoders, 0.01 rad/s velocity noise, no projection)",
            &[
                (&excite, &ec_s, "composite, least-squares gain"),
                (&excite_plain, &ep_s, "plain law, Γ = P(0)"),
            ],
            None,
        )?,
        panel(
            "set 2 (paper's circle) at 10 kHz, the 11 lumps it excites (without f_d2)",
            &set2_runs,
            Some(FRICTION_2),
        )?,
        tracking,
    ];
    save(&out.join(FIGURE), &panels, (1000, 1200))?;
    crate::output::write_report(out, snapshot, "COMPOSITE.md", &markdown(&report), &[FIGURE])?;
    Ok(report)
}

fn pct(x: f64) -> String {
    format!("{:.2} %", 100.0 * x)
}

/// The generated Markdown (host-sim/COMPOSITE.md).
pub fn markdown(r: &CompositeReport) -> String {
    let mut s = String::new();
    s.push_str("# Composite adaptation: measured\n\n");
    s.push_str(
        "Generated by `cargo run --profile ci -p host-sim -- composite --out out/composite --snapshot host-sim`; \
         do not edit by hand. The law (README \"Composite adaptation\"): \
         φ̂̇ = P(Yᵀr − κY_fᵀ(Y_fφ̂ − W[τ])) with the least-squares gain d(P⁻¹)/dt = −μP⁻¹ + κY_fᵀY_f, \
         P(0) = `gamma`, bounded-gain forgetting (`least_squares_gain`), sampled at 10 kHz and split as the \
         firmware would run it (`controller_core::SplitComposite` + `CompositeBackground`, `background_ticks`: \
         the servo tick sums, the update runs once per block of ticks); or with the constant gain Γ in the \
         servo tick (`composite-set2-gradient`, `controller_core::Composite`). No projection. f_d2 is not \
         excited on set 2 (the sub-task holds θ₂), so no law can learn it there.\n\n",
    );
    s.push_str("| run | ‖φ̂ − φ‖/‖φ‖ at 10 s | 20 s | 30 s | end | below 5 % from | max after 30 s | max ‖e‖ after 10 s | RMS ‖e‖ after 10 s |\n");
    s.push_str("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n");
    for m in r.exciting.iter().chain(&r.set2) {
        s.push_str(&format!(
            "| `{}`: {} | {} | {} | {} | {} ({:.0} s) | {} | {} | {:.3e} m | {:.3e} m |\n",
            m.name,
            m.what,
            pct(m.error_at[0]),
            pct(m.error_at[1]),
            pct(m.error_at[2]),
            pct(m.error_at[3]),
            m.t_end,
            m.below_target_from
                .map_or("never".into(), |t| format!("{t:.1} s")),
            pct(m.max_error_after_target_time),
            m.max_task_error_after_10s,
            m.rms_task_error_after_10s,
        ));
    }
    s.push_str(&format!(
        "\nThe targets: ‖φ̂ − φ‖/‖φ‖ below 5 % within 30 s on the exciting trajectory, staying there under \
         noise without projection: **{}**; set 2 tracking no worse than the plain law (max ‖e‖ after 10 s): **{}**.\n\n",
        if r.exciting_target_met { "met" } else { "not met" },
        if r.set2_tracking_no_worse { "met" } else { "not met" },
    ));
    s.push_str("P(0) of the least-squares runs (`host-sim excite` writes it; `composite-set2` the same): ");
    let g: Vec<String> = r.exciting_gamma.iter().map(|g| format!("{g:.3}")).collect();
    s.push_str(&format!("[{}].\n\n", g.join(", ")));
    s.push_str("Each parameter at the end, (φ̂ᵢ − φᵢ)/φᵢ:\n\n| run |");
    for (n, _) in crate::identification::report::PARAMETER_NAMES {
        s.push_str(&format!(" {n} |"));
    }
    s.push_str("\n| --- |");
    s.push_str(&" ---: |".repeat(12));
    s.push('\n');
    for m in r.exciting.iter().chain(&r.set2) {
        s.push_str(&format!("| `{}` |", m.name));
        for e in m.final_relative_errors {
            s.push_str(&format!(" {:+.1} % |", 100.0 * e));
        }
        s.push('\n');
    }
    let p = &r.payload;
    s.push_str(&format!(
        "\n**Payload step** (`excite-composite-payload`: {} kg at the tip at t = {} s; β, p and a₁..a₃ change by \
         [{}], friction does not): ‖φ̂ − φ_new‖/‖φ_new‖ {} / {} / {} 5 / 10 / 20 s after the step, {} at the end; \
         below 5 % for good {} after the step. The price: max ‖e‖ in the 5 s after the step {:.1} mm, against {:.1} mm \
         for the plain law with the same Γ (in this run the gravity lumps hardly move in the first second while β, p and \
         f_d swing: 30 s of excitation have made P smallest for the gravity lumps, so the least-squares gain explains \
         the sudden torque error with the others first). \
         At the end, (φ̂ᵢ − φ_new,ᵢ)/φ_new,ᵢ:\n\n",
        p.mass,
        p.time,
        p.change.iter().map(|c| format!("{c:+.3}")).collect::<Vec<_>>().join(", "),
        pct(p.error_after[0]),
        pct(p.error_after[1]),
        pct(p.error_after[2]),
        pct(p.error_after[3]),
        p.settle_time.map_or("not by the end".into(), |t| format!("{t:.1} s")),
        1e3 * p.max_task_error_after_step,
        1e3 * p.plain_max_task_error_after_step,
    ));
    s.push('|');
    for (n, _) in crate::identification::report::PARAMETER_NAMES {
        s.push_str(&format!(" {n} |"));
    }
    s.push_str("\n|");
    s.push_str(&" ---: |".repeat(12));
    s.push_str("\n|");
    for e in p.final_relative_errors {
        s.push_str(&format!(" {:+.1} % |", 100.0 * e));
    }
    s.push('\n');
    s.push_str(&format!("\n![‖φ̂ − φ‖/‖φ‖ over time](figures/{FIGURE}.png)\n"));
    s
}
