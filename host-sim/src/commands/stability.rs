//! `host-sim stability`: the slowest stable zero-order-hold rate by experiment, against
//! `controller_core::stability`'s prediction (the search itself is [`crate::stability`]'s).

use crate::output::write_json;
use crate::scenario;
use crate::stability::{self as search, at_rate};
use controller_core::stability::JointRange;
use std::path::Path;

/// Searches the boundary for scenario `name` between `lo` (unstable) and `hi` (stable) Hz to
/// `tol` Hz, optionally scans every `scan` Hz, compares with the prediction, writes
/// `stability.json` into `out`.
pub fn stability(
    name: &str,
    lo: f64,
    hi: f64,
    tol: f64,
    scan: Option<f64>,
    delay: bool,
    out: &Path,
) -> Result<(), String> {
    let mut base = scenario::load(name).map_err(|e| e.to_string())?;
    if delay {
        base = at_rate(&base, 1000.0);
        if let scenario::SimulationSpec::Sampled { delay_samples, .. } = &mut base.simulation {
            *delay_samples = 1;
        }
        base.name = format!("{name}-delayed");
    }
    // The continuous-time run tells which part of the joint space the trajectory visits.
    let mut continuous = base.clone();
    continuous.simulation = scenario::SimulationSpec::Continuous {
        rtol: 1e-9,
        atol: 1e-10,
    };
    continuous.noise = None;
    let reference = crate::sim::run(&continuous, Default::default())?;
    let visited = search::visited_range(&reference.samples);
    let reference_max_e = crate::output::Metrics::from_run(&base.name, &reference)
        .max_e_after_10s_m
        .ok_or("the continuous-time reference run must last at least 10 s")?;
    let limit = search::threshold(reference_max_e);
    println!(
        "criterion: completes and max‖e‖ over [10 s, end] < {limit:.2e} m (continuous time: {reference_max_e:.2e} m)"
    );
    let (probes, measured) = search::boundary(&base, lo, hi, tol, limit)?;
    println!(
        "{:>10}  {:>8}  {:>16}  {:>12}  outcome",
        "rate [Hz]", "stable", "max|e|[10,T] [m]", "peak|τ| [N·m]"
    );
    for p in &probes {
        let outcome = match &p.outcome {
            crate::sim::Outcome::Completed => "completed".to_string(),
            crate::sim::Outcome::Failed { t, reason } => format!("stopped at {t:.2} s: {reason}"),
        };
        println!(
            "{:>10.1}  {:>8}  {:>16.3e}  {:>12.1}  {outcome}",
            p.rate_hz, p.stable, p.max_e_after_10s_m, p.peak_tau_nm
        );
    }
    let mut scan_probes = Vec::new();
    if let Some(step) = scan.filter(|s| *s > 0.0) {
        let mut rate = lo;
        while rate <= hi + 1e-9 {
            scan_probes.push(search::probe(&base, rate, limit)?);
            rate += step;
        }
        let exceptions: Vec<String> = scan_probes
            .iter()
            .filter(|p| p.stable != (p.rate_hz >= measured))
            .map(|p| {
                format!(
                    "{:.1} Hz {}",
                    p.rate_hz,
                    if p.stable { "stable" } else { "unstable" }
                )
            })
            .collect();
        println!(
            "scan every {step} Hz over [{lo}, {hi}]: {} probes, {}",
            scan_probes.len(),
            if exceptions.is_empty() {
                "all unstable below and stable above the boundary (monotonic)".to_string()
            } else {
                format!("NOT monotonic: {}", exceptions.join(", "))
            }
        );
    }
    let (lambda_path, at) = search::min_eigenvalue_along(&base, &reference.samples)?;
    let point = JointRange {
        theta2: [at[0], at[0]],
        theta3: [at[1], at[1]],
    };
    let along = search::predict(&base, measured, &point)?;
    let on_path = search::predict(&base, measured, &visited)?;
    let full = search::predict(&base, measured, &JointRange::full())?;
    println!(
        "measured: slowest stable rate {measured:.1} Hz (T_s = {:.4} ms), resolution {tol} Hz",
        1e3 / measured
    );
    println!(
        "predicted (controller_core::stability, {} delay, margin 1) at the path's smallest λ_min(M) = {:.5} \
         kg·m² (θ2 = {:.3}, θ3 = {:.3} rad): slowest stable rate {:.1} Hz",
        if delay { "one-sample" } else { "no" },
        lambda_path,
        at[0],
        at[1],
        1.0 / along.max_stable_period
    );
    println!(
        "predicted over the bounding box of the visited θ2 ∈ [{:.3}, {:.3}], \
         θ3 ∈ [{:.3}, {:.3}] rad: λ_min(M) = {:.5} kg·m², slowest stable rate {:.1} Hz",
        visited.theta2[0],
        visited.theta2[1],
        visited.theta3[0],
        visited.theta3[1],
        on_path.min_inertia_eigenvalue,
        1.0 / on_path.max_stable_period
    );
    println!(
        "predicted over the whole joint space: λ_min(M) = {:.5} kg·m², slowest stable rate {:.1} Hz",
        full.min_inertia_eigenvalue,
        1.0 / full.max_stable_period
    );
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let json = serde_json::json!({
        "scenario": base.name,
        "criterion": format!("completed and max |e| over [10 s, end] < {limit} m"),
        "continuous_time_max_e_after_10s_m": reference_max_e,
        "measured_slowest_stable_rate_hz": measured,
        "resolution_hz": tol,
        "predicted_along_path": {
            "theta2": at[0], "theta3": at[1],
            "lambda_min": along.min_inertia_eigenvalue,
            "slowest_stable_rate_hz": 1.0 / along.max_stable_period,
        },
        "predicted_bounding_box": {
            "theta2": visited.theta2, "theta3": visited.theta3,
            "lambda_min": on_path.min_inertia_eigenvalue,
            "slowest_stable_rate_hz": 1.0 / on_path.max_stable_period,
        },
        "predicted_full_joint_space": {
            "lambda_min": full.min_inertia_eigenvalue,
            "slowest_stable_rate_hz": 1.0 / full.max_stable_period,
        },
        "probes": probes,
        "scan": scan_probes,
    });
    let path = out.join("stability.json");
    write_json(&path, &json)?;
    println!("wrote {}", path.display());
    Ok(())
}
