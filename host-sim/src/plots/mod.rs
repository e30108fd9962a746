//! Figures (PNG and SVG) with plotters; text uses DejaVu Sans embedded from the `dejavu`
//! crate, so no system font is needed.
//!
//! This file draws charts and histograms; [`run`] has the figures of one run, [`paper`] the
//! paper's figures from the runs of `host-sim paper`, [`faults`] those of the fault matrix and
//! [`animate`] the arm's motion as an animated GIF.

pub mod animate;
pub mod faults;
pub mod paper;
pub mod run;

pub use run::run_figures;

use crate::sim::Sample;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// Registers the embedded font as "sans-serif" (once per process).
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType file shipped by the `dejavu` crate.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

/// One line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Line colour.
    pub color: RGBColor,
    /// Dashed (reference values) or solid.
    pub dashed: bool,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A solid line.
    pub fn solid(label: impl Into<String>, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            color,
            dashed: false,
            points,
        }
    }
    /// A dashed line.
    pub fn dashed(label: impl Into<String>, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            color,
            dashed: true,
            points,
        }
    }
}

/// One panel.
#[derive(Debug, Clone, Default)]
pub struct Chart {
    /// Caption.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Lines.
    pub series: Vec<Series>,
    /// Logarithmic y axis (non-positive values are dropped).
    pub log_y: bool,
    /// Same scale on both axes (paths in the plane).
    pub equal_aspect: bool,
    /// Where the legend goes (default: upper right).
    pub legend: Legend,
}

/// Legend placement.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Legend {
    /// Upper right corner.
    #[default]
    UpperRight,
    /// Lower right corner.
    LowerRight,
    /// Middle of the right edge.
    MiddleRight,
}

/// Colours that stay distinguishable in print.
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Every n-th sample so that at most `max` remain (the last one always kept).
pub fn decimate(samples: &[Sample], max: usize) -> Vec<&Sample> {
    let step = samples.len().div_ceil(max.max(1)).max(1);
    let mut out: Vec<&Sample> = samples.iter().step_by(step).collect();
    if let (Some(last), Some(kept)) = (samples.last(), out.last()) {
        if !std::ptr::eq(last, *kept) {
            out.push(last);
        }
    }
    out
}

/// Writes `<base>.png` and `<base>.svg` with the panels stacked vertically.
pub fn save(base: &Path, panels: &[Chart], size: (u32, u32)) -> Result<(), String> {
    register_font();
    let png = base.with_extension("png");
    let svg = base.with_extension("svg");
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw_panels(&root, panels).map_err(|e| format!("{}: {e}", png.display()))?;
        root.present().map_err(|e| format!("{}: {e}", png.display()))?;
    }
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw_panels(&root, panels).map_err(|e| format!("{}: {e}", svg.display()))?;
        root.present().map_err(|e| format!("{}: {e}", svg.display()))?;
    }
    Ok(())
}

/// Writes `<base>.png` and `<base>.svg` with the panels in a grid of `columns`, row by row.
pub fn save_grid(base: &Path, panels: &[Chart], columns: usize, size: (u32, u32)) -> Result<(), String> {
    register_font();
    let columns = columns.max(1);
    let png = base.with_extension("png");
    let svg = base.with_extension("svg");
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw_grid(&root, panels, columns).map_err(|e| format!("{}: {e}", png.display()))?;
        root.present().map_err(|e| format!("{}: {e}", png.display()))?;
    }
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw_grid(&root, panels, columns).map_err(|e| format!("{}: {e}", svg.display()))?;
        root.present().map_err(|e| format!("{}: {e}", svg.display()))?;
    }
    Ok(())
}

fn draw_grid<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[Chart],
    columns: usize,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let rows = panels.len().div_ceil(columns).max(1);
    let areas = root.split_evenly((rows, columns));
    for (area, chart) in areas.iter().zip(panels) {
        draw_chart(area, chart)?;
    }
    Ok(())
}

fn draw_panels<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, panels: &[Chart]) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (area, chart) in areas.iter().zip(panels) {
        draw_chart(area, chart)?;
    }
    Ok(())
}

fn bounds(chart: &Chart) -> Option<(f64, f64, f64, f64)> {
    let mut b: Option<(f64, f64, f64, f64)> = None;
    for s in &chart.series {
        for &(x, y) in &s.points {
            if !(x.is_finite() && y.is_finite()) || (chart.log_y && y <= 0.0) {
                continue;
            }
            b = Some(match b {
                None => (x, x, y, y),
                Some((x0, x1, y0, y1)) => (x0.min(x), x1.max(x), y0.min(y), y1.max(y)),
            });
        }
    }
    b
}

fn draw_chart<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, chart: &Chart) -> Result<(), String> {
    let Some((mut x0, mut x1, mut y0, mut y1)) = bounds(chart) else {
        return Ok(());
    };
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if chart.log_y {
        y0 = y0.max(y1 * 1e-12);
        let (l0, l1) = (
            y0.log10().floor(),
            y1.log10().ceil().max(y0.log10().floor() + 1.0),
        );
        return draw_with(area, chart, x0..x1, (10f64.powf(l0)..10f64.powf(l1)).log_scale());
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    y0 -= pad;
    y1 += pad;
    if chart.equal_aspect {
        let (w, h) = area.dim_in_pixel();
        let (w, h) = ((w as f64 - 90.0).max(1.0), (h as f64 - 80.0).max(1.0));
        let span = ((x1 - x0) / w).max((y1 - y0) / h) * 1.05;
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        x0 = cx - span * w / 2.0;
        x1 = cx + span * w / 2.0;
        y0 = cy - span * h / 2.0;
        y1 = cy + span * h / 2.0;
    }
    draw_with(area, chart, x0..x1, y0..y1)
}

fn draw_with<DB, Y>(
    area: &DrawingArea<DB, Shift>,
    chart: &Chart,
    x: std::ops::Range<f64>,
    y: Y,
) -> Result<(), String>
where
    DB: DrawingBackend,
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut ctx = ChartBuilder::on(area)
        .caption(&chart.title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)
        .map_err(|e| e.to_string())?;
    let log_labels = |v: &f64| format!("{v:.0e}");
    let mut mesh = ctx.configure_mesh();
    if chart.log_y {
        mesh.y_label_formatter(&log_labels);
    }
    mesh.x_desc(chart.x_label.as_str())
        .y_desc(chart.y_label.as_str())
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| e.to_string())?;
    for s in &chart.series {
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|&(a, b)| a.is_finite() && b.is_finite() && (!chart.log_y || b > 0.0))
            .collect();
        let color = s.color;
        let style = ShapeStyle::from(color).stroke_width(1);
        let anno = if s.dashed {
            ctx.draw_series(DashedLineSeries::new(pts, 8, 5, style))
                .map_err(|e| e.to_string())?
        } else {
            ctx.draw_series(LineSeries::new(pts, style))
                .map_err(|e| e.to_string())?
        };
        if !s.label.is_empty() {
            anno.label(s.label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
    }
    if chart.series.iter().all(|s| s.label.is_empty()) {
        return Ok(());
    }
    ctx.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(match chart.legend {
            Legend::UpperRight => SeriesLabelPosition::UpperRight,
            Legend::LowerRight => SeriesLabelPosition::LowerRight,
            Legend::MiddleRight => SeriesLabelPosition::MiddleRight,
        })
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// A histogram as bars over `bins` equal bins of the data (log10 of the values if `log10`).
pub fn save_histogram(
    base: &Path,
    title: &str,
    x_label: &str,
    values: &[f64],
    bins: usize,
    log10: bool,
) -> Result<(), String> {
    register_font();
    let data: Vec<f64> = values
        .iter()
        .copied()
        .filter(|v| v.is_finite() && (!log10 || *v > 0.0))
        .map(|v| if log10 { v.log10() } else { v })
        .collect();
    let png = base.with_extension("png");
    let root = BitMapBackend::new(&png, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (lo, hi) = data
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, lo + 0.5)
    };
    let bins = bins.max(1);
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0u32; bins];
    for v in &data {
        let i = (((v - lo) / width) as usize).min(bins - 1);
        counts[i] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(1).max(1);
    let mut ctx = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(lo..hi, 0u32..top + top / 10 + 1)
        .map_err(|e| e.to_string())?;
    ctx.configure_mesh()
        .x_desc(x_label)
        .y_desc("runs")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(|e| e.to_string())?;
    ctx.draw_series(counts.iter().enumerate().map(|(i, &c)| {
        let x0 = lo + i as f64 * width;
        Rectangle::new([(x0, 0), (x0 + width, c)], PALETTE[0].mix(0.7).filled())
    }))
    .map_err(|e| e.to_string())?;
    root.present().map_err(|e| format!("{}: {e}", png.display()))?;
    Ok(())
}
