//! `host-sim sweep`: the Monte-Carlo sweep (drawing and running are [`crate::sweep`]'s).

use crate::output::{write_json, write_sweep_csv, Metrics};
use crate::plots::save_histogram;
use crate::scenario;
use crate::stability::warning;
use crate::sweep::{draw, summarize, sweep as run_sweep, SweepSpec};
use std::path::Path;

/// Runs the sweep `spec` around scenario `name`; writes `sweep.csv`, `sweep_summary.json` and
/// the histograms into `out`.
pub fn sweep(name: &str, spec: &SweepSpec, out: &Path) -> Result<(), String> {
    let base = scenario::load(name).map_err(|e| e.to_string())?;
    if let Ok(first) = draw(&base, spec, 0) {
        if let Some(w) = warning(&first) {
            eprintln!("{w}");
        }
    }
    if spec.runs == 0 {
        return Err("--runs must be at least 1".into());
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    println!(
        "sweep of {} runs around {}: parameters ×(1 ± U{}), θ(0) ± U{} rad, θ̇(0) ± U{} rad/s, noise σθ = {} rad, \
         σθ̇ = {} rad/s, {}-bit encoder, {} Hz, {} s each",
        spec.runs,
        base.name,
        spec.parameter_spread,
        spec.initial_angle_spread,
        spec.initial_velocity_spread,
        spec.theta_std,
        spec.dtheta_std,
        spec.encoder_bits,
        spec.rate_hz,
        spec.duration
    );
    let bar = indicatif::ProgressBar::new(spec.runs as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs  [{elapsed_precise} < {eta}]")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let start = std::time::Instant::now();
    let runs = run_sweep(&base, spec, &|| bar.inc(1))?;
    bar.finish();
    let wall = start.elapsed().as_secs_f64();
    let summary = summarize(spec, &runs);
    println!("{} runs in {wall:.1} s ({} failed)", runs.len(), summary.failed);
    println!(
        "{:<28} {:>12} {:>12} {:>12}",
        "quantity", "median", "95th pct", "max"
    );
    for (label, s) in [
        ("|e(end)| [m]", &summary.e_final_m),
        ("max|e| over [10 s, end] [m]", &summary.max_e_after_10s_m),
        ("|y_s(end)| [rad]", &summary.ys_final),
        ("max|y_s| over [10 s, end]", &summary.max_ys_after_10s),
        ("peak |τ| [N·m]", &summary.peak_tau_nm),
    ] {
        println!(
            "{label:<28} {:>12.3e} {:>12.3e} {:>12.3e}",
            s.median, s.p95, s.max
        );
    }
    if let Some(sup) = &summary.supervisor {
        println!(
            "supervisor: {} runs, {} with events, {} false alarms {:?}; largest |change|/threshold while armed {:.2?}",
            sup.runs, sup.runs_with_events, sup.false_alarms, sup.events_by_kind, sup.quiet_peak_ratio
        );
    }
    let csv_path = out.join("sweep.csv");
    write_sweep_csv(&csv_path, &runs)?;
    let json = out.join("sweep_summary.json");
    write_json(&json, &summary)?;
    let values = |f: &dyn Fn(&Metrics) -> f64| -> Vec<f64> { runs.iter().map(|r| f(&r.metrics)).collect() };
    save_histogram(
        &out.join("sweep_e_final"),
        &format!("final tracking error over {} runs", runs.len()),
        "log10 |e(end)| [m]",
        &values(&|m| m.e_final_m),
        30,
        true,
    )?;
    save_histogram(
        &out.join("sweep_ys_final"),
        &format!("final sub-task error over {} runs", runs.len()),
        "log10 |y_s(end)| [rad]",
        &values(&|m| m.ys_final),
        30,
        true,
    )?;
    println!(
        "wrote {}, {} and sweep_e_final.png, sweep_ys_final.png in {}",
        csv_path.display(),
        json.display(),
        out.display()
    );
    Ok(())
}
