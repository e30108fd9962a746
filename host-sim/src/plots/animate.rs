//! The arm moving, as an animated GIF (plotters' GIF backend): the true arm's links, the arm
//! as the controller measures it (a stuck encoder shows as the two parting), the desired path
//! and point, the wall and the force it pushes with, and what the supervisor reported.

use super::register_font;
use crate::faults::Collision;
use crate::sim::Sample;
use crate::supervision::EventRecord;
use plotters::prelude::*;
use std::path::Path;

/// Which part of a run, how fast.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnimationSpec {
    /// First frame, s.
    pub from: f64,
    /// Last frame, s.
    pub to: f64,
    /// Simulated time between frames, s.
    pub frame_time: f64,
    /// Display time of a frame, ms (twice `frame_time`: half speed).
    pub frame_delay_ms: u32,
    /// Pixels.
    pub size: (u32, u32),
}

impl AnimationSpec {
    /// Half speed, 16.7 frames per second, over [from, to].
    pub fn half_speed(from: f64, to: f64) -> Self {
        Self {
            from,
            to,
            frame_time: 0.03,
            frame_delay_ms: 60,
            size: (420, 400),
        }
    }

    /// The default window of a run: from 0.4 s before `around` to 1.1 s after (or the end),
    /// or the first 1.5 s without it.
    pub fn around(around: Option<f64>, end: f64) -> Self {
        let (from, to) = match around {
            Some(t) => ((t - 0.4).max(0.0), (t + 1.1).min(end)),
            None => (0.0, end.min(1.5)),
        };
        Self::half_speed(from, to)
    }
}

/// Joint positions base → elbow → wrist → tip of θ (eq. 47's sums), m.
pub fn arm_points(link_lengths: [f64; 3], theta: [f64; 3]) -> [(f64, f64); 4] {
    let [l1, l2, l3] = link_lengths;
    let (a1, a2, a3) = (theta[0], theta[0] + theta[1], theta[0] + theta[1] + theta[2]);
    let p1 = (l1 * a1.cos(), l1 * a1.sin());
    let p2 = (p1.0 + l2 * a2.cos(), p1.1 + l2 * a2.sin());
    let p3 = (p2.0 + l3 * a3.cos(), p2.1 + l3 * a3.sin());
    [(0.0, 0.0), p1, p2, p3]
}

/// What one animation shows besides the samples.
pub struct Scene<'a> {
    /// Caption.
    pub title: &'a str,
    /// Link lengths, m.
    pub link_lengths: [f64; 3],
    /// The wall, if the scenario has one.
    pub wall: Option<Collision>,
    /// The supervisor's events.
    pub events: &'a [EventRecord],
}

/// Metres to pixels: a fixed view with equal scale on both axes.
const VIEW_X: (f64, f64) = (-0.15, 0.75);
const VIEW_Z: (f64, f64) = (-0.12, 0.73);
/// The wall as drawn: length along its surface and depth, m.
const WALL_LENGTH: f64 = 0.24;
const WALL_DEPTH: f64 = 0.04;
/// Contact force arrow: FORCE_SCALE·ln(1 + F/2 N) m (6 N: 5 cm, 360 N: 21 cm).
const FORCE_SCALE: f64 = 0.04;

/// Writes `path` (GIF) for `samples` (on a regular grid) over `spec`'s window; returns the
/// number of frames.
pub fn animate(
    path: &Path,
    scene: &Scene<'_>,
    samples: &[Sample],
    spec: &AnimationSpec,
) -> Result<usize, String> {
    register_font();
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let root = BitMapBackend::gif(path, spec.size, spec.frame_delay_ms)
        .map_err(|e| err(&e))?
        .into_drawing_area();
    let path_points: Vec<(f64, f64)> = samples
        .iter()
        .step_by(10)
        .filter(|s| s.t >= spec.from - 7.0 && s.t <= spec.to)
        .map(|s| (s.xd[0], s.xd[1]))
        .collect();
    let mut frames = 0;
    let mut next = spec.from;
    let mut trace: Vec<(f64, f64)> = Vec::new();
    for s in samples {
        if s.t < spec.from - 0.5 || s.t > spec.to + 1e-9 {
            continue;
        }
        trace.push((s.x[0], s.x[1]));
        if s.t + 1e-9 < next {
            continue;
        }
        next += spec.frame_time;
        let keep = trace.len().saturating_sub(500);
        trace.drain(..keep);
        draw_frame(&root, scene, s, &path_points, &trace).map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
        frames += 1;
    }
    Ok(frames)
}

/// Writes `path` (PNG): the frame of the first sample at or after `t`.
pub fn still(
    path: &Path,
    scene: &Scene<'_>,
    samples: &[Sample],
    t: f64,
    size: (u32, u32),
) -> Result<(), String> {
    register_font();
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let Some(at) = samples.iter().position(|s| s.t >= t - 1e-9) else {
        return Err(format!("{}: no sample at {t} s", path.display()));
    };
    let from = samples.iter().position(|s| s.t >= t - 0.5).unwrap_or(at);
    let trace: Vec<(f64, f64)> = samples
        .get(from..=at)
        .unwrap_or(&[])
        .iter()
        .map(|s| (s.x[0], s.x[1]))
        .collect();
    let path_points: Vec<(f64, f64)> = samples
        .iter()
        .step_by(10)
        .filter(|s| s.t >= t - 7.0 && s.t <= t)
        .map(|s| (s.xd[0], s.xd[1]))
        .collect();
    let root = BitMapBackend::new(path, size).into_drawing_area();
    let sample = samples.get(at).ok_or_else(|| err(&"no sample"))?;
    draw_frame(&root, scene, sample, &path_points, &trace).map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

fn draw_frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    scene: &Scene<'_>,
    s: &Sample,
    path_points: &[(f64, f64)],
    trace: &[(f64, f64)],
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(root)
        .caption(scene.title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(40)
        .build_cartesian_2d(VIEW_X.0..VIEW_X.1, VIEW_Z.0..VIEW_Z.1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("X [m]")
        .y_desc("Z [m]")
        .label_style(("sans-serif", 11))
        .light_line_style(TRANSPARENT)
        .draw()
        .map_err(e)?;
    if let Some(w) = scene.wall.filter(|w| s.t >= w.time) {
        // The plant's wall is a half-plane that only the tip meets; drawn as a slab of
        // `WALL_LENGTH` along its surface around `point`, `WALL_DEPTH` deep.
        let n = (w.normal[0], w.normal[1]);
        let along = (-n.1, n.0);
        let p = (w.point[0], w.point[1]);
        let half = WALL_LENGTH / 2.0;
        let a = (p.0 + along.0 * half, p.1 + along.1 * half);
        let b = (p.0 - along.0 * half, p.1 - along.1 * half);
        let behind = [
            a,
            b,
            (b.0 - n.0 * WALL_DEPTH, b.1 - n.1 * WALL_DEPTH),
            (a.0 - n.0 * WALL_DEPTH, a.1 - n.1 * WALL_DEPTH),
        ];
        chart
            .draw_series(std::iter::once(Polygon::new(
                behind.to_vec(),
                RGBColor(200, 120, 100).mix(0.35).filled(),
            )))
            .map_err(e)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![a, b],
                RGBColor(150, 60, 40).stroke_width(2),
            )))
            .map_err(e)?;
    }
    chart
        .draw_series(DashedLineSeries::new(
            path_points.iter().copied(),
            4,
            4,
            RGBColor(160, 160, 160).into(),
        ))
        .map_err(e)?;
    chart
        .draw_series(LineSeries::new(
            trace.iter().copied(),
            RGBColor(31, 119, 180).mix(0.6),
        ))
        .map_err(e)?;
    let measured = arm_points(scene.link_lengths, s.theta_measured);
    let truth = arm_points(scene.link_lengths, s.theta);
    chart
        .draw_series(DashedLineSeries::new(
            measured,
            6,
            4,
            RGBColor(130, 130, 130).stroke_width(2),
        ))
        .map_err(e)?;
    chart
        .draw_series(LineSeries::new(truth, BLACK.stroke_width(4)))
        .map_err(e)?;
    chart
        .draw_series(truth.iter().map(|p| Circle::new(*p, 4, BLACK.filled())))
        .map_err(e)?;
    chart
        .draw_series(std::iter::once(Circle::new((s.xd[0], s.xd[1]), 4, RED.filled())))
        .map_err(e)?;
    let f = s.contact_force;
    let magnitude = f[0].hypot(f[1]);
    if magnitude > 0.0 {
        // Logarithmic, so that both a few newtons and a few hundred show.
        let length = FORCE_SCALE * (1.0 + magnitude / 2.0).ln();
        let u = (f[0] / magnitude, f[1] / magnitude);
        let tip = (s.x[0], s.x[1]);
        let end = (tip.0 + u.0 * length, tip.1 + u.1 * length);
        let head = 0.02f64.min(length);
        let side = (-u.1, u.0);
        let back = (end.0 - u.0 * head, end.1 - u.1 * head);
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![tip, end],
                RGBColor(214, 39, 40).stroke_width(3),
            )))
            .map_err(e)?;
        chart
            .draw_series(std::iter::once(Polygon::new(
                vec![
                    end,
                    (back.0 + side.0 * head * 0.5, back.1 + side.1 * head * 0.5),
                    (back.0 - side.0 * head * 0.5, back.1 - side.1 * head * 0.5),
                ],
                RGBColor(214, 39, 40).filled(),
            )))
            .map_err(e)?;
    }
    let style = ("sans-serif", 13).into_font();
    let mut lines = vec![
        format!("t = {:.2} s (half speed)", s.t),
        s.reaction.words().to_string(),
    ];
    if magnitude > 0.0 {
        lines.push(format!("wall force {magnitude:.1} N"));
    }
    if let Some(ev) = scene.events.iter().rev().find(|ev| ev.time <= s.t + 1e-9) {
        lines.push(format!(
            "{} on joint {} at {:.4} s",
            ev.label(),
            ev.joint,
            ev.time
        ));
    }
    for (k, text) in lines.iter().enumerate() {
        root.draw(&Text::new(text.clone(), (50, 34 + 16 * k as i32), style.clone()))
            .map_err(e)?;
    }
    let legend = [
        ("true arm", BLACK),
        ("measured", RGBColor(130, 130, 130)),
        ("desired", RED),
    ];
    let (w, h) = root.dim_in_pixel();
    for (k, (label, color)) in legend.iter().enumerate() {
        let y = h as i32 - 70 + 14 * k as i32;
        let x = w as i32 - 120;
        root.draw(&PathElement::new(
            vec![(x, y), (x + 18, y)],
            color.stroke_width(3),
        ))
        .map_err(e)?;
        root.draw(&Text::new(
            label.to_string(),
            (x + 24, y - 6),
            ("sans-serif", 11).into_font(),
        ))
        .map_err(e)?;
    }
    Ok(())
}
