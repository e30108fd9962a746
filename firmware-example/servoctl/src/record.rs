//! Telemetry to CSV in host-sim's schema (`host-sim/src/output.rs`: the same columns, units
//! and 9-digit numbers), so that a run on the board can be drawn like a simulated one.
//!
//! What a board cannot know is written as `NaN`: `V` and `V1` need the true parameters φ
//! and `r1..3` the controller's internal r. `theta*`, `dtheta*` and `theta_meas*`,
//! `dtheta_meas*` are both the measured state (a simulation logs its true state in the
//! first). `t` is the time since the first recorded sample (servo ticks × T_s, with T_s the
//! decimal the f32 stands for, 1e-4 and not 9.99999975e-5, so that the 9-digit times stay evenly
//! spaced as `host-sim identify` requires); `x, z` come
//! from θ through the board's link lengths, and `xd, zd` = x + e.

use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::ArmGeometry;
use firmware_example::protocol::messages::{ServoState, Telemetry};
use nalgebra::Vector3;
use std::io::{self, Write};

/// host-sim's CSV columns, in order.
#[rustfmt::skip]
pub const CSV_COLUMNS: &[&str] = &[
    "t", "theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3", "x", "z", "xd", "zd", "e_x", "e_z",
    "y_s", "tau1", "tau2", "tau3", "phihat1", "phihat2", "phihat3", "phihat4", "phihat5", "phihat6",
    "phihat7", "phihat8", "phihat9", "phihat10", "phihat11", "phihat12", "V", "V1", "r1", "r2", "r3",
    "theta_meas1", "theta_meas2", "theta_meas3", "dtheta_meas1", "dtheta_meas2", "dtheta_meas3",
];

/// host-sim's number format: 9 significant digits, trailing zeros dropped.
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

/// Writes telemetry rows under host-sim's header.
pub struct CsvRecorder<W: Write> {
    out: W,
    geometry: ArmGeometry<f64>,
    sample_period: f64,
    first_tick: Option<u32>,
    /// Rows written.
    pub rows: u64,
}

impl<W: Write> CsvRecorder<W> {
    /// Writes the header; rows use the board's `link_lengths` and `sample_period`.
    pub fn new(mut out: W, link_lengths: [f32; 3], sample_period: f32) -> io::Result<Self> {
        writeln!(out, "{}", CSV_COLUMNS.join(","))?;
        Ok(Self {
            out,
            geometry: ArmGeometry {
                link_lengths: link_lengths.map(f64::from),
                gravity: 0.0,
            },
            // The shortest decimal that reads back as this f32 (1e-4 for 10 kHz).
            sample_period: sample_period
                .to_string()
                .parse()
                .unwrap_or(f64::from(sample_period)),
            first_tick: None,
            rows: 0,
        })
    }

    /// One row per sample of a running loop (samples of a stopped loop are skipped).
    pub fn write(&mut self, t: &Telemetry) -> io::Result<()> {
        if t.state != ServoState::Armed {
            return Ok(());
        }
        let first = *self.first_tick.get_or_insert(t.tick);
        let time = f64::from(t.tick.wrapping_sub(first)) * self.sample_period;
        let theta = Vector3::from(t.theta.map(f64::from));
        let x = Kinematics::new(&self.geometry, &JointTrig::new(&theta), &Vector3::zeros()).position;
        let e = t.task_error.map(f64::from);
        let mut fields = Vec::with_capacity(CSV_COLUMNS.len());
        fields.push(time);
        fields.extend(t.theta.map(f64::from));
        fields.extend(t.theta_dot.map(f64::from));
        fields.extend([x.x, x.y, x.x + e[0], x.y + e[1], e[0], e[1]]);
        fields.push(f64::from(t.subtask));
        fields.extend(t.torque.map(f64::from));
        fields.extend(t.parameters.map(f64::from));
        fields.extend([f64::NAN; 5]);
        // The board knows only what it measured: the measured columns (what `host-sim
        // identify` reads) repeat θ and θ̇.
        fields.extend(t.theta.map(f64::from));
        fields.extend(t.theta_dot.map(f64::from));
        let line: Vec<String> = fields.iter().map(|v| format_number(*v)).collect();
        writeln!(self.out, "{}", line.join(","))?;
        self.rows += 1;
        Ok(())
    }

    /// Flushes and gives the writer back.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}
