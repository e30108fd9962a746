//! CSV and metrics of a run.

use crate::sim::{Outcome, RunResult, Sample};
use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// The CSV columns, in order (documented in the README).
pub const CSV_COLUMNS: &[&str] = &[
    "t",
    "theta1",
    "theta2",
    "theta3",
    "dtheta1",
    "dtheta2",
    "dtheta3",
    "x",
    "z",
    "xd",
    "zd",
    "e_x",
    "e_z",
    "y_s",
    "tau1",
    "tau2",
    "tau3",
    "phihat1",
    "phihat2",
    "phihat3",
    "phihat4",
    "phihat5",
    "phihat6",
    "phihat7",
    "phihat8",
    "phihat9",
    "phihat10",
    "phihat11",
    "phihat12",
    "V",
    "V1",
    "r1",
    "r2",
    "r3",
    "theta_meas1",
    "theta_meas2",
    "theta_meas3",
    "dtheta_meas1",
    "dtheta_meas2",
    "dtheta_meas3",
];

/// A number with 9 significant digits, trailing zeros dropped (20.016, 5.3342e-05, 0).
/// Nine digits are far below anything the model resolves and keep a 50 s run's CSV small.
pub fn format_number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    let trim = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if (1e-3..1e6).contains(&a) {
        let decimals = (8 - a.log10().floor() as i32).max(0) as usize;
        trim(format!("{v:.decimals$}"))
    } else {
        let s = format!("{v:.8e}");
        match s.split_once('e') {
            Some((m, e)) => format!("{}e{e}", trim(m.to_string())),
            None => s,
        }
    }
}

/// Writes the samples as CSV (header line, then one row per sample, 9 significant digits).
pub fn write_csv(path: &Path, samples: &[Sample]) -> std::io::Result<()> {
    let file = std::fs::File::create(path)?;
    let mut w = std::io::BufWriter::new(file);
    write_csv_to(&mut w, samples)?;
    w.flush()
}

/// [`write_csv`] into any writer.
pub fn write_csv_to(w: &mut impl Write, samples: &[Sample]) -> std::io::Result<()> {
    writeln!(w, "{}", CSV_COLUMNS.join(","))?;
    for s in samples {
        let mut fields: Vec<f64> = Vec::with_capacity(CSV_COLUMNS.len());
        fields.push(s.t);
        fields.extend(s.theta);
        fields.extend(s.dtheta);
        fields.extend(s.x);
        fields.extend(s.xd);
        fields.extend(s.e);
        fields.push(s.ys);
        fields.extend(s.tau);
        fields.extend(s.phihat);
        fields.push(s.lyapunov);
        fields.push(s.lyapunov_tracking);
        fields.extend(s.r);
        fields.extend(s.theta_measured);
        fields.extend(s.dtheta_measured);
        let line: Vec<String> = fields.iter().map(|v| format_number(*v)).collect();
        writeln!(w, "{}", line.join(","))?;
    }
    Ok(())
}

/// The summary of one run.
#[derive(Debug, Clone, Serialize)]
pub struct Metrics {
    /// Scenario name.
    pub name: String,
    /// Completed or failed (and why).
    pub outcome: Outcome,
    /// Simulated time reached, s.
    pub t_end: f64,
    /// e(0) = x_d(0) − x(0), cm.
    pub e_initial_cm: [f64; 2],
    /// max ‖e‖ over t ∈ [10 s, end], m.
    pub max_e_after_10s_m: f64,
    /// ‖e(end)‖, m.
    pub e_final_m: f64,
    /// max |y_s| over t ∈ [10 s, end], rad.
    pub max_ys_after_10s: f64,
    /// |y_s(end)|, rad.
    pub ys_final: f64,
    /// θ₂(end), rad.
    pub theta2_final: f64,
    /// max |τᵢ| over the run, N·m.
    pub peak_tau_nm: [f64; 3],
    /// Controller evaluations (continuous: RHS calls; sampled: servo steps).
    pub control_evaluations: u64,
    /// Wall-clock time of the simulation loop, s.
    pub wall_seconds: f64,
}

impl Metrics {
    /// Computes the metrics from a run's samples.
    pub fn from_run(name: &str, run: &RunResult) -> Self {
        let s = &run.samples;
        let norm = |e: [f64; 2]| (e[0] * e[0] + e[1] * e[1]).sqrt();
        let late = s.iter().filter(|x| x.t >= 10.0 - 1e-9);
        let (mut max_e, mut max_ys) = (0.0f64, 0.0f64);
        for x in late {
            max_e = max_e.max(norm(x.e));
            max_ys = max_ys.max(x.ys.abs());
        }
        let mut peak = [0.0f64; 3];
        for x in s {
            for (p, t) in peak.iter_mut().zip(x.tau) {
                *p = p.max(t.abs());
            }
        }
        let first = s.first();
        let last = s.last();
        Self {
            name: name.to_string(),
            outcome: run.outcome.clone(),
            t_end: last.map_or(0.0, |x| x.t),
            e_initial_cm: first.map_or([f64::NAN; 2], |x| [x.e[0] * 100.0, x.e[1] * 100.0]),
            max_e_after_10s_m: max_e,
            e_final_m: last.map_or(f64::NAN, |x| norm(x.e)),
            max_ys_after_10s: max_ys,
            ys_final: last.map_or(f64::NAN, |x| x.ys.abs()),
            theta2_final: last.map_or(f64::NAN, |x| x.theta[1]),
            peak_tau_nm: peak,
            control_evaluations: run.control_evaluations,
            wall_seconds: run.wall_seconds,
        }
    }

    /// A one-line summary for the terminal.
    pub fn line(&self) -> String {
        let status = match &self.outcome {
            Outcome::Completed => "ok".to_string(),
            Outcome::Failed { t, reason } => format!("FAILED at t = {t:.3} s: {reason}"),
        };
        format!(
            "{:<24} e(0) = ({:+.2}, {:+.2}) cm  max|e|[10,end] = {:.3e} m  |e(end)| = {:.3e} m  \
             max|y_s|[10,end] = {:.3e}  |y_s(end)| = {:.3e}  peak|tau| = ({:.1}, {:.1}, {:.1}) N·m  \
             [{:.2} s wall] {}",
            self.name,
            self.e_initial_cm[0],
            self.e_initial_cm[1],
            self.max_e_after_10s_m,
            self.e_final_m,
            self.max_ys_after_10s,
            self.ys_final,
            self.peak_tau_nm[0],
            self.peak_tau_nm[1],
            self.peak_tau_nm[2],
            self.wall_seconds,
            status
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_keep_nine_significant_digits_and_read_back() {
        assert_eq!(format_number(20.016000000000002), "20.016");
        assert_eq!(format_number(0.0), "0");
        assert_eq!(format_number(-4.37e-2), "-0.0437");
        assert_eq!(format_number(5.334187e-5), "5.334187e-5");
        assert_eq!(format_number(1.0), "1");
        let mut x = 1.234567891234e-9;
        while x < 1e9 {
            for v in [x, -x, x * 0.999_999_999_7] {
                let back: f64 = format_number(v).parse().unwrap_or(f64::NAN);
                assert!(((back - v) / v).abs() <= 5e-9, "{v} -> {}", format_number(v));
            }
            x *= 3.7;
        }
    }
}
