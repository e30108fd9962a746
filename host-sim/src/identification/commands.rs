//! Front ends of `host-sim excite`, `host-sim identify` and `host-sim identification`.

use super::batch::{self, BatchOptions};
use super::excite::{self, DesignOptions};
use super::log::{self, StateColumns};
use super::params_file::lumped_toml;
use super::report::{self, PARAMETER_NAMES};
use std::cell::Cell;
use std::path::Path;

/// `host-sim excite`.
pub fn excite(
    out: &Path,
    name: &str,
    (seed, noise_seed): (u64, u64),
    evaluations: usize,
    (period, duration): (f64, f64),
    with_composite: bool,
) -> Result<(), String> {
    if !(period > 0.0 && duration > 0.0) {
        return Err("--period and --duration must be greater than zero".into());
    }
    let options = DesignOptions {
        seed,
        evaluations: evaluations.max(1),
        period,
        duration,
        ..DesignOptions::default()
    };
    println!(
        "excite: {} evaluations, each a {duration} s prediction of the law's joint path (seed {seed})",
        options.evaluations
    );
    let best = Cell::new(f64::INFINITY);
    let start = std::time::Instant::now();
    let d = excite::design(&options, &|k, cost| {
        if cost < best.get() {
            best.set(cost);
        }
        if k % 100 == 0 {
            println!(
                "  {k:>5} evaluations, best {} ({:.0} s)",
                if best.get() < 999.0 {
                    format!("cond(A diag|phi_prior|) = {:.1}", best.get().exp())
                } else {
                    format!("infeasible, violation {:.3}", best.get() - 1000.0)
                },
                start.elapsed().as_secs_f64()
            );
        }
    });
    if d.prediction.violation > 0.0 {
        return Err(format!(
            "no feasible trajectory found in {} evaluations (best violation {:.3}); try more --evaluations",
            d.evaluations, d.prediction.violation
        ));
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let s = excite::scenario(
        name,
        &excite::description(seed),
        &options,
        &d.trajectory,
        noise_seed,
    );
    let command = excite::command_line(name, (seed, noise_seed), &options, with_composite);
    let composite = excite::composite_scenario(&s);
    let payload = excite::composite_payload_scenario(&s, duration / 2.0);
    let written = if with_composite {
        vec![&s, &composite, &payload]
    } else {
        vec![&s]
    };
    for sc in written {
        let text = excite::scenario_text(sc, &options, &d, &command);
        let path = out.join(format!("{}.toml", sc.name));
        crate::scenario::parse(&text, &path.display().to_string()).map_err(|e| e.to_string())?;
        std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
        println!("wrote {}", path.display());
    }
    let p = &d.prediction;
    println!(
        "predicted: cond(A diag|phi_prior|) = {:.1} (best initial draw {:.1}), cond(A) = {:.1}, unit columns {:.1}; \
         peak |dtheta| = {:?} rad/s, peak |tau| = {:?} N·m",
        p.relative_condition_number,
        d.initial.relative_condition_number,
        p.condition_number,
        p.scaled_condition_number,
        p.peak_speed.map(|v| (v * 100.0).round() / 100.0),
        p.peak_torque.map(|v| (v * 10.0).round() / 10.0)
    );
    Ok(())
}

/// `host-sim identify`.
pub fn identify(
    path: &Path,
    params_out: Option<&Path>,
    geometry: Option<&str>,
    (bandwidth, velocity_window): (f64, f64),
) -> Result<(), String> {
    if !(velocity_window.is_finite() && velocity_window >= 0.0) {
        return Err(format!(
            "--velocity-window: expected a time ≥ 0 in s, got {velocity_window}"
        ));
    }
    let mut options = BatchOptions {
        filter_bandwidth: bandwidth,
        velocity_window,
        ..BatchOptions::default()
    };
    if let Some(file) = geometry {
        options.geometry = crate::model::load_params(file)?.resolve()?.0;
    }
    let log = log::read(path)?;
    if log.state == StateColumns::True {
        eprintln!(
            "note: {} has no measured columns (theta_meas*, dtheta_meas*): using theta*, dtheta* — the \
             measured values in a board's log (servoctl), the true state in an older host-sim log",
            path.display()
        );
    }
    let r = batch::identify(&log, &options).map_err(|e| format!("{}: {e}", path.display()))?;
    println!(
        "{}: {} rows every {:.3} ms, {} equations ({} down-weighted), lambda = {bandwidth} rad/s, \
         measured velocity averaged over ±{velocity_window} s",
        path.display(),
        log.t.len(),
        log.period * 1e3,
        r.equations,
        r.downweighted
    );
    println!(
        "{:<6} {:>12} {:>11} {:>9}  unit",
        "", "estimate", "std", "std/|est|"
    );
    for (i, (name, unit)) in PARAMETER_NAMES.iter().enumerate() {
        if r.identifiable[i] {
            println!(
                "{name:<6} {:>12.5} {:>11.2e} {:>8.2}%  {unit}",
                r.estimate[i],
                r.std[i],
                100.0 * r.std[i] / r.estimate[i].abs()
            );
        } else {
            println!(
                "{name:<6} {:>12} {:>11} {:>9}  {unit}",
                "—", "not identifiable", ""
            );
        }
    }
    let c = &r.conditioning;
    println!(
        "condition number {:.1} (unit-norm columns {:.1}), rank {} of 12; equation error scale per joint {:?} N·m",
        c.condition_number,
        c.scaled_condition_number,
        c.rank,
        r.joint_error_scale.map(|x| format!("{x:.2e}"))
    );
    if c.rank < 12 {
        let w: Vec<String> = c
            .weakest_direction
            .iter()
            .zip(PARAMETER_NAMES)
            .filter(|(v, _)| v.abs() > 0.1)
            .map(|(v, (n, _))| format!("{v:+.2} {n}"))
            .collect();
        println!("weakest direction: {}", w.join(" "));
    }
    if let Some(out) = params_out {
        let text = lumped_toml(
            &options.geometry,
            &r.estimate,
            &r.std,
            &format!(
                "Identified by `host-sim identify {}` (lambda = {bandwidth} rad/s).",
                path.display()
            ),
        )?;
        std::fs::write(out, text).map_err(|e| format!("{}: {e}", out.display()))?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

/// `host-sim identification`.
pub fn identification(out: &Path, snapshot: Option<&Path>) -> Result<(), String> {
    let r = report::identification(out, snapshot, &BatchOptions::default())?;
    println!(
        "cond = {:.1} (unit columns {:.1}), rank {}; worst parameter error {:.2} %",
        r.condition_number,
        r.scaled_condition_number,
        r.rank,
        100.0 * r.worst_relative_error
    );
    for p in &r.parameters {
        println!(
            "  {:<5} truth {:>8.4}  identified {:>8.4} ± {:.1e}  ({:+.2} %)",
            p.name,
            p.truth,
            p.estimate,
            p.std,
            100.0 * p.relative_error
        );
    }
    for v in &r.validation {
        println!(
            "  validation {}: RMS prediction error / RMS torque = {:?} % per joint ({:.2} % all joints)",
            v.run,
            v.identified.map(|x| (x * 1e4).round() / 100.0),
            100.0 * v.identified_total
        );
    }
    println!(
        "wrote identification.json, IDENTIFICATION.md, identified.toml, identification_rls.png in {}",
        out.display()
    );
    Ok(())
}
