//! What host-sim writes: a run's CSV and metrics, JSON files, the sweep's CSV, and copies of
//! figures for the README.

use crate::sim::{Outcome, RunResult, Sample};
use crate::supervision::SupervisorMetrics;
use crate::sweep::SweepRun;
use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// The CSV columns, in order (documented in the README).
#[rustfmt::skip]
pub const CSV_COLUMNS: &[&str] = &[
    "t", "theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3", "x", "z", "xd", "zd", "e_x", "e_z",
    "y_s", "tau1", "tau2", "tau3", "phihat1", "phihat2", "phihat3", "phihat4", "phihat5", "phihat6",
    "phihat7", "phihat8", "phihat9", "phihat10", "phihat11", "phihat12", "V", "V1", "r1", "r2", "r3",
    "theta_meas1", "theta_meas2", "theta_meas3", "dtheta_meas1", "dtheta_meas2", "dtheta_meas3",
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
    /// max ‖e‖ over t ∈ [10 s, end], m; `None` (JSON null) when the run ended before 10 s:
    /// an empty window has no error, not a zero one.
    pub max_e_after_10s_m: Option<f64>,
    /// ‖e(end)‖, m.
    pub e_final_m: f64,
    /// max |y_s| over t ∈ [10 s, end], rad; `None` (JSON null) when the run ended before 10 s.
    pub max_ys_after_10s: Option<f64>,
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
    /// What the supervisor saw and did (absent without an enabled `[supervisor]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub supervisor: Option<SupervisorMetrics>,
}

impl Metrics {
    /// Computes the metrics from a run's samples.
    pub fn from_run(name: &str, run: &RunResult) -> Self {
        let s = &run.samples;
        let norm = |e: [f64; 2]| (e[0] * e[0] + e[1] * e[1]).sqrt();
        let late = s.iter().filter(|x| x.t >= 10.0 - 1e-9);
        let (mut max_e, mut max_ys) = (None::<f64>, None::<f64>);
        for x in late {
            max_e = Some(max_e.map_or(norm(x.e), |m| m.max(norm(x.e))));
            max_ys = Some(max_ys.map_or(x.ys.abs(), |m| m.max(x.ys.abs())));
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
            supervisor: run.supervision.clone(),
        }
    }

    /// A one-line summary for the terminal.
    pub fn line(&self) -> String {
        let status = match &self.outcome {
            Outcome::Completed => "ok".to_string(),
            Outcome::Failed { t, reason } => format!("FAILED at t = {t:.3} s: {reason}"),
        };
        let or_na = |v: Option<f64>, unit: &str| v.map_or("n/a".to_string(), |v| format!("{v:.3e}{unit}"));
        format!(
            "{:<24} e(0) = ({:+.2}, {:+.2}) cm  max|e|[10,end] = {}  |e(end)| = {:.3e} m  \
             max|y_s|[10,end] = {}  |y_s(end)| = {:.3e}  peak|tau| = ({:.1}, {:.1}, {:.1}) N·m  \
             [{:.2} s wall] {}",
            self.name,
            self.e_initial_cm[0],
            self.e_initial_cm[1],
            or_na(self.max_e_after_10s_m, " m"),
            self.e_final_m,
            or_na(self.max_ys_after_10s, ""),
            self.ys_final,
            self.peak_tau_nm[0],
            self.peak_tau_nm[1],
            self.peak_tau_nm[2],
            self.wall_seconds,
            status
        )
    }
}

/// Writes `value` as pretty JSON with a final newline.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<(), String> {
    let text = serde_json::to_string_pretty(value).map_err(|e| e.to_string())?;
    std::fs::write(path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))
}

/// Copies `<stem>.png` of each stem from `from` into `to` (the README's figure folder).
pub fn copy_figures(from: &Path, to: &Path, stems: &[impl AsRef<str>]) -> Result<(), String> {
    std::fs::create_dir_all(to).map_err(|e| format!("{}: {e}", to.display()))?;
    for stem in stems {
        let name = format!("{}.png", stem.as_ref());
        let (a, b) = (from.join(&name), to.join(&name));
        std::fs::copy(&a, &b).map_err(|e| format!("{} -> {}: {e}", a.display(), b.display()))?;
    }
    Ok(())
}

/// A whole-file report: `md` as `out/<name>`; with `snapshot`, also as `<snapshot>/<name>`
/// with its figures (`<stem>.png` from `out`) copied into `<snapshot>/figures/` (the layout the
/// committed host-sim/*.md link to).
pub fn write_report(
    out: &Path,
    snapshot: Option<&Path>,
    name: &str,
    md: &str,
    figures: &[impl AsRef<str>],
) -> Result<(), String> {
    std::fs::write(out.join(name), md).map_err(|e| format!("{}: {e}", out.display()))?;
    if let Some(dir) = snapshot {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        std::fs::write(dir.join(name), md).map_err(|e| format!("{}: {e}", dir.display()))?;
        copy_figures(out, &dir.join("figures"), figures)?;
    }
    Ok(())
}

/// The columns of `sweep.csv`: run index, completed (0/1), the drawn φ and initial state, and
/// the run's metrics (`n/a` where a window was empty).
pub fn sweep_columns() -> Vec<String> {
    let mut header = vec!["run".to_string(), "completed".to_string()];
    header.extend((1..=12).map(|i| format!("phi{i}")));
    header.extend(
        [
            "theta1_0",
            "theta2_0",
            "theta3_0",
            "dtheta1_0",
            "dtheta2_0",
            "dtheta3_0",
            "e_final",
            "max_e_after_10s",
            "ys_final",
            "max_ys_after_10s",
            "peak_tau",
        ]
        .map(String::from),
    );
    header
}

/// Writes the sweep's runs as CSV, one row per run in the order of [`sweep_columns`].
pub fn write_sweep_csv(path: &Path, runs: &[SweepRun]) -> Result<(), String> {
    let io = |e: std::io::Error| format!("{}: {e}", path.display());
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
    writeln!(f, "{}", sweep_columns().join(",")).map_err(io)?;
    let or_na = |v: Option<f64>| v.map_or("n/a".to_string(), |x| x.to_string());
    for r in runs {
        let m = &r.metrics;
        let mut v: Vec<String> = vec![
            r.index.to_string(),
            u8::from(m.outcome == Outcome::Completed).to_string(),
        ];
        v.extend(
            r.true_phi
                .iter()
                .chain(&r.theta0)
                .chain(&r.dtheta0)
                .map(|x| x.to_string()),
        );
        v.push(m.e_final_m.to_string());
        v.push(or_na(m.max_e_after_10s_m));
        v.push(m.ys_final.to_string());
        v.push(or_na(m.max_ys_after_10s));
        v.push(m.peak_tau_nm.iter().copied().fold(0.0, f64::max).to_string());
        writeln!(f, "{}", v.join(",")).map_err(io)?;
    }
    f.flush().map_err(io)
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

    fn run_of(duration: f64) -> RunResult {
        let mut s = crate::scenario::load("paper-set2-sampled-10k").unwrap_or_else(|e| panic!("{e}"));
        s.duration = duration;
        crate::sim::run(&s, crate::sim::RunOptions::default()).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn an_empty_window_reports_no_error_rather_than_zero() {
        // A 2 s run has no samples in [10 s, end]: n/a in the line, null in the JSON.
        let short = Metrics::from_run("short", &run_of(2.0));
        assert_eq!((short.max_e_after_10s_m, short.max_ys_after_10s), (None, None));
        let line = short.line();
        assert!(
            line.contains("max|e|[10,end] = n/a") && line.contains("max|y_s|[10,end] = n/a"),
            "{line}"
        );
        let json = serde_json::to_value(&short).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            json["max_e_after_10s_m"].is_null() && json["max_ys_after_10s"].is_null(),
            "{json}"
        );
        // A run that fails early is the same: the window is empty, not error-free.
        let mut failed = run_of(2.0);
        failed.samples.retain(|x| x.t <= 1.1);
        failed.outcome = Outcome::Failed {
            t: 1.1,
            reason: "stopped".into(),
        };
        assert_eq!(Metrics::from_run("failed", &failed).max_e_after_10s_m, None);
        // From 10 s on there is a number, in the line and in the JSON.
        let long = Metrics::from_run("long", &run_of(10.5));
        let max_e = long.max_e_after_10s_m.unwrap_or(f64::NAN);
        assert!(max_e > 0.0 && max_e < 1e-3, "{max_e}");
        assert!(
            long.line().contains(&format!("max|e|[10,end] = {max_e:.3e} m")),
            "{}",
            long.line()
        );
        let json = serde_json::to_value(&long).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(json["max_e_after_10s_m"].as_f64(), Some(max_e));
    }
}
