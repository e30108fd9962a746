//! Reads a run's CSV in host-sim's schema (README, "Output files") — the schema the
//! firmware's telemetry recorder writes too — keeping what a real arm's log has: time, the
//! *measured* θ and θ̇ (`theta_meas1..3`, `dtheta_meas1..3`) and the applied τ (`tau1..3`).

use std::path::Path;

/// Which columns the joint state came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateColumns {
    /// `theta_meas*`, `dtheta_meas*`: what the controller measured (noise, quantisation).
    Measured,
    /// `theta*`, `dtheta*`: the true state in a host-sim log without measured columns; what
    /// the board measured in a board's log (servoctl writes no separate measured columns).
    True,
}

/// The columns identification uses, one entry per row.
#[derive(Debug, Clone, PartialEq)]
pub struct Log {
    /// s, uniformly spaced.
    pub t: Vec<f64>,
    /// rad.
    pub theta: Vec<[f64; 3]>,
    /// rad/s.
    pub dtheta: Vec<[f64; 3]>,
    /// N·m.
    pub tau: Vec<[f64; 3]>,
    /// Where θ, θ̇ came from.
    pub state: StateColumns,
    /// The sample period, s.
    pub period: f64,
}

/// Reads `path` (measured columns when the log has them); errors name the file, the line
/// and the column.
pub fn read(path: &Path) -> Result<Log, String> {
    read_columns(path, StateColumns::Measured)
}

/// Reads `path` with the joint state from `columns` (`True`: the simulation's true state,
/// for separating model error from sensor noise; a real log has no such columns).
pub fn read_columns(path: &Path, columns: StateColumns) -> Result<Log, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    parse_columns(&text, &path.display().to_string(), columns)
}

/// Parses CSV text (measured columns when present); `source` names it in errors.
pub fn parse(text: &str, source: &str) -> Result<Log, String> {
    parse_columns(text, source, StateColumns::Measured)
}

/// Parses CSV text with the joint state from `columns` (falling back to the true columns
/// when the measured ones are absent).
pub fn parse_columns(text: &str, source: &str, columns: StateColumns) -> Result<Log, String> {
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or_else(|| format!("{source}: empty file"))?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let find = |name: &str| names.iter().position(|n| *n == name);
    let need = |name: &str| {
        find(name)
            .ok_or_else(|| format!("{source}: line 1: no column `{name}` (expected host-sim's CSV schema)"))
    };
    let triple = |stem: &str| -> Result<[usize; 3], String> {
        Ok([
            need(&format!("{stem}1"))?,
            need(&format!("{stem}2"))?,
            need(&format!("{stem}3"))?,
        ])
    };
    let (state, theta_cols, dtheta_cols) =
        if columns == StateColumns::Measured && find("theta_meas1").is_some() {
            (
                StateColumns::Measured,
                triple("theta_meas")?,
                triple("dtheta_meas")?,
            )
        } else {
            (StateColumns::True, triple("theta")?, triple("dtheta")?)
        };
    let t_col = need("t")?;
    let tau_cols = triple("tau")?;
    let mut log = Log {
        t: Vec::new(),
        theta: Vec::new(),
        dtheta: Vec::new(),
        tau: Vec::new(),
        state,
        period: 0.0,
    };
    for (index, line) in lines {
        let fields: Vec<&str> = line.split(',').collect();
        let value = |col: usize| -> Result<f64, String> {
            let raw = fields.get(col).map(|s| s.trim()).unwrap_or("");
            raw.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                format!(
                    "{source}: line {}: column `{}`: `{raw}` is not a finite number",
                    index + 1,
                    names.get(col).copied().unwrap_or("?")
                )
            })
        };
        let three = |cols: [usize; 3]| -> Result<[f64; 3], String> {
            Ok([value(cols[0])?, value(cols[1])?, value(cols[2])?])
        };
        log.t.push(value(t_col)?);
        log.theta.push(three(theta_cols)?);
        log.dtheta.push(three(dtheta_cols)?);
        log.tau.push(three(tau_cols)?);
    }
    if log.t.len() < 3 {
        return Err(format!("{source}: need at least 3 rows, got {}", log.t.len()));
    }
    log.period = (log.t[log.t.len() - 1] - log.t[0]) / (log.t.len() - 1) as f64;
    if log.period.is_nan() || log.period <= 0.0 {
        return Err(format!("{source}: time does not increase"));
    }
    for (i, w) in log.t.windows(2).enumerate() {
        let dt = w[1] - w[0];
        if (dt - log.period).abs() > 1e-6 * log.period.max(1e-3) + 1e-9 {
            return Err(format!(
                "{source}: line {}: the sample period changes ({dt} s against {} s): identification needs \
                 uniformly sampled rows",
                i + 3,
                log.period
            ));
        }
    }
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measured_columns_are_preferred_and_errors_name_line_and_column() {
        let header = crate::output::CSV_COLUMNS.join(",");
        let n = crate::output::CSV_COLUMNS.len();
        let row = |t: f64, fill: f64| {
            let mut v = vec![fill.to_string(); n];
            v[0] = t.to_string();
            v.join(",")
        };
        let text = format!(
            "{header}\n{}\n{}\n{}\n",
            row(0.0, 1.0),
            row(0.001, 2.0),
            row(0.002, 3.0)
        );
        let log = parse(&text, "x.csv").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(log.state, StateColumns::Measured);
        assert_eq!(log.theta[2], [3.0; 3]);
        assert!((log.period - 0.001).abs() < 1e-15);
        let tau1 = crate::output::CSV_COLUMNS
            .iter()
            .position(|c| *c == "tau1")
            .unwrap_or(0);
        let mut fields: Vec<String> = row(0.001, 2.0).split(',').map(String::from).collect();
        fields[tau1] = "x".into();
        let bad = text.replacen(&row(0.001, 2.0), &fields.join(","), 1);
        let e = parse(&bad, "x.csv").err().unwrap_or_default();
        assert!(
            e.contains("x.csv: line 3: column `tau1`: `x` is not a finite number"),
            "{e}"
        );
        let uneven = format!(
            "{header}\n{}\n{}\n{}\n",
            row(0.0, 1.0),
            row(0.001, 2.0),
            row(0.003, 3.0)
        );
        assert!(parse(&uneven, "u.csv").is_err_and(|e| e.contains("sample period")));
        let old = "t,theta1,theta2,theta3,dtheta1,dtheta2,dtheta3,tau1,tau2,tau3\n0,1,1,1,0,0,0,1,1,1\n0.1,1,1,1,0,0,0,1,1,1\n0.2,1,1,1,0,0,0,1,1,1\n";
        assert_eq!(parse(old, "old.csv").map(|l| l.state), Ok(StateColumns::True));
        assert!(parse("t,tau1\n", "h.csv").is_err_and(|e| e.contains("no column `theta1`")));
    }
}
