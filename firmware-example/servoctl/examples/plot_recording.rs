//! Draws a telemetry recording (`servoctl record`, host-sim's CSV columns) with host-sim's
//! plotting: the task-space error over time and the tip's path against x_d.
//!
//! `cargo run -p servoctl --example plot_recording -- run.csv out/recording` writes
//! `out/recording.png` and `.svg`.

use host_sim::plots::{save, Chart, Legend, Series, PALETTE};
use plotters::style::RGBColor;
use std::path::Path;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [csv, out] = args.as_slice() else {
        return Err("usage: plot_recording RECORDING.csv OUT_STEM".into());
    };
    let text = std::fs::read_to_string(csv).map_err(|e| format!("{csv}: {e}"))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or("empty file")?.split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or(format!("no column {name}"))
    };
    let (t, x, z, xd, zd, ex, ez) = (
        col("t")?,
        col("x")?,
        col("z")?,
        col("xd")?,
        col("zd")?,
        col("e_x")?,
        col("e_z")?,
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let series = |a: usize, b: usize| -> Vec<(f64, f64)> { rows.iter().map(|r| (r[a], r[b])).collect() };
    let time = |b: usize| -> Vec<(f64, f64)> { rows.iter().map(|r| (r[t], r[b] * 1e3)).collect() };
    let panels = vec![
        Chart {
            title: format!(
                "{}: task-space error (telemetry)",
                Path::new(csv)
                    .file_name()
                    .map_or(csv.as_str().into(), |n| n.to_string_lossy())
            ),
            x_label: "time [s]".into(),
            y_label: "x_d − x [mm]".into(),
            series: vec![
                Series::solid("X_d − X", PALETTE[0], time(ex)),
                Series::solid("Z_d − Z", PALETTE[1], time(ez)),
            ],
            legend: Legend::UpperRight,
            ..Chart::default()
        },
        Chart {
            title: "tip path".into(),
            x_label: "X [m]".into(),
            y_label: "Z [m]".into(),
            series: vec![
                Series::dashed("x_d", RGBColor(90, 90, 90), series(xd, zd)),
                Series::solid("x (from θ)", PALETTE[0], series(x, z)),
            ],
            equal_aspect: true,
            legend: Legend::UpperRight,
            ..Chart::default()
        },
    ];
    save(Path::new(out), &panels, (1000, 900))?;
    println!("wrote {out}.png and {out}.svg ({} rows)", rows.len());
    Ok(())
}
