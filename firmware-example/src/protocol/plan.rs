//! The commanded trajectory: a C² blend from the x_d, ẋ_d, ẍ_d in force to the start of a
//! path, then the path (the paper's circle, an exciting Fourier series, or a point held).
//! Built and checked in the
//! command task; the servo tick only samples it.

use super::messages::{Reason, Refusal, TrajectorySpec};
use controller_core::identification::excitation::FourierTrajectory;
use controller_core::{ArmGeometry, Circle, DesiredSample, Recurrence, Trajectory};
use nalgebra::Vector2;

/// max |d/dt (1 − e^(−kt³))| = G₁ k^(1/3), G₁ = max_u 3u^(2/3) e^(−u) (at u = kt³ = 2/3);
/// rounded up.
const RAMP_RATE_BOUND: f32 = 1.1755;
/// max |d²/dt² (1 − e^(−kt³))| = G₂ k^(2/3), G₂ = max_u |6u^(1/3) − 9u^(4/3)| e^(−u); rounded up.
const RAMP_ACCELERATION_BOUND: f32 = 2.1525;
/// Points at which a blend's position, speed and acceleration are checked.
const BLEND_CHECKS: u32 = 128;
/// Doublings of the duration tried when a blend is too fast, to say how long it must be.
const DURATION_SEARCH: u32 = 24;
/// Points per period at which a Fourier series is checked (≈ 100 per period of its fifth
/// harmonic).
pub const SERIES_CHECKS: u32 = 512;
/// Longest ramp of a Fourier series, in periods: the series is checked point by point over
/// its ramp and one period, so a slower ramp is refused rather than checked for minutes.
pub const MAX_RAMP_PERIODS: f32 = 4.0;
/// Steps of 10 % down from the first guess tried when a series is too fast, to say which
/// ω_f fits.
const FREQUENCY_SEARCH: u32 = 24;

/// x(s), s = t/T ∈ [0, 1], a quintic per axis with x(0) = p₀, ẋ(0) = v₀, ẍ(0) = a₀ and
/// x(1) = p₁, ẋ(1) = ẍ(1) = 0: the blend is C² at both ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blend {
    /// c₀ … c₅ per axis, in normalised time.
    coefficients: [[f32; 6]; 2],
    duration: f32,
    end: [f32; 2],
}

impl Blend {
    /// From `from` to rest at `to` in `duration` s (> 0).
    pub fn new(from: &DesiredSample<f32>, to: [f32; 2], duration: f32) -> Self {
        let axis = |p0: f32, v0: f32, a0: f32, p1: f32| {
            let h = p1 - p0;
            let v = v0 * duration;
            let a = a0 * duration * duration;
            [
                p0,
                v,
                0.5 * a,
                10.0 * h - 6.0 * v - 1.5 * a,
                -15.0 * h + 8.0 * v + 1.5 * a,
                6.0 * h - 3.0 * v - 0.5 * a,
            ]
        };
        let (p, v, a) = (&from.position, &from.velocity, &from.acceleration);
        Self {
            coefficients: [axis(p.x, v.x, a.x, to[0]), axis(p.y, v.y, a.y, to[1])],
            duration,
            end: to,
        }
    }

    /// Its duration, s.
    pub fn duration(&self) -> f32 {
        self.duration
    }
}

impl Trajectory<f32> for Blend {
    fn sample(&self, t: f32) -> DesiredSample<f32> {
        if t >= self.duration || t.is_nan() {
            return DesiredSample::hold(Vector2::new(self.end[0], self.end[1]));
        }
        let s = (t / self.duration).max(0.0);
        let eval = |c: &[f32; 6]| {
            let [c0, c1, c2, c3, c4, c5] = *c;
            let x = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))));
            let dx = c1 + s * (2.0 * c2 + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)));
            let ddx = 2.0 * c2 + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5));
            (x, dx, ddx)
        };
        let [cx, cz] = &self.coefficients;
        let (x, dx, ddx) = eval(cx);
        let (z, dz, ddz) = eval(cz);
        let inv = 1.0 / self.duration;
        DesiredSample {
            position: Vector2::new(x, z),
            velocity: Vector2::new(dx, dz) * inv,
            acceleration: Vector2::new(ddx, ddz) * (inv * inv),
        }
    }
}

/// What follows the blend.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Path {
    /// The paper's circle, on its own clock.
    Circle(Circle<f32>),
    /// An exciting Fourier series (`host-sim excite`), on its own clock.
    Fourier(FourierTrajectory<f32>),
    /// A point held still.
    Hold([f32; 2]),
}

impl Trajectory<f32> for Path {
    fn sample(&self, t: f32) -> DesiredSample<f32> {
        match self {
            Path::Circle(c) => c.sample(t),
            Path::Fourier(f) => f.sample(t),
            Path::Hold(p) => DesiredSample::hold(Vector2::new(p[0], p[1])),
        }
    }

    fn recurrence(&self) -> Recurrence {
        match self {
            Path::Circle(c) => c.recurrence(),
            Path::Fourier(f) => f.recurrence(),
            Path::Hold(_) => Recurrence::Constant { from: 0.0 },
        }
    }
}

/// The trajectory the servo loop follows: `blend` over [0, T), then `path` from T on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plan {
    blend: Option<Blend>,
    path: Path,
    /// Time already past when the plan was installed, s.
    skip: f32,
}

impl Plan {
    /// Holds `point` (the loop's first plan before any command, e.g. the tip at home).
    pub fn hold(point: [f32; 2]) -> Self {
        Self {
            blend: None,
            path: Path::Hold(point),
            skip: 0.0,
        }
    }

    /// `path` from t = 0, with no blend (a path given at build time, e.g. the paper's circle
    /// from the arm's start, as the paper runs it).
    pub fn path(path: Path) -> Self {
        Self {
            blend: None,
            path,
            skip: 0.0,
        }
    }

    /// The same plan entered `elapsed` s late (≥ 0): it was planned from the x_d at one
    /// instant and installed a few ticks later, so it starts as far along.
    pub fn starting_at(self, elapsed: f32) -> Self {
        Self {
            skip: if elapsed > 0.0 { elapsed } else { 0.0 },
            ..self
        }
    }

    /// The blend, if any.
    pub fn blend(&self) -> Option<&Blend> {
        self.blend.as_ref()
    }

    /// The path after the blend.
    pub fn path_after_blend(&self) -> &Path {
        &self.path
    }
}

impl Trajectory<f32> for Plan {
    fn sample(&self, t: f32) -> DesiredSample<f32> {
        let t = t + self.skip;
        match &self.blend {
            Some(b) if t < b.duration => b.sample(t),
            Some(b) => self.path.sample(t - b.duration),
            None => self.path.sample(t),
        }
    }

    /// The path's recurrence, later by the blend and earlier by the time skipped, so that the
    /// loop's clock keeps a commanded path exact after any uptime as it does a built-in one.
    fn recurrence(&self) -> Recurrence {
        let shift = f64::from(self.blend.map_or(0.0, |b| b.duration)) - f64::from(self.skip);
        let later = |from: f64| (from + shift).max(0.0);
        match self.path.recurrence() {
            Recurrence::Periodic { from, period } => Recurrence::Periodic {
                from: later(from),
                period,
            },
            Recurrence::Constant { from } => Recurrence::Constant { from: later(from) },
            Recurrence::Never => Recurrence::Never,
        }
    }
}

/// What a commanded path must stay within.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanLimits {
    /// Distances from joint 1 the tip may reach, [inner, outer], m (the arm's annulus
    /// shrunk by a margin, so paths stay away from the stretched and folded singularities).
    pub reach: [f32; 2],
    /// Largest ‖ẋ_d‖, m/s.
    pub max_speed: f32,
    /// Largest ‖ẍ_d‖, m/s².
    pub max_acceleration: f32,
    /// Largest jump of x_d a path without lead-in may make, m.
    pub max_jump: f32,
}

impl PlanLimits {
    /// The annulus of `geometry` shrunk by `margin` m on both sides, and the given limits.
    pub fn new(
        geometry: &ArmGeometry<f32>,
        margin: f32,
        max_speed: f32,
        max_acceleration: f32,
        max_jump: f32,
    ) -> Self {
        let [l1, l2, l3] = geometry.link_lengths;
        let outer = l1 + l2 + l3;
        let longest = l1.max(l2).max(l3);
        let inner = (2.0 * longest - outer).max(0.0);
        Self {
            reach: [inner + margin, outer - margin],
            max_speed,
            max_acceleration,
            max_jump,
        }
    }

    fn reachable(&self, p: &Vector2<f32>) -> bool {
        let d = p.norm();
        d >= self.reach[0] && d <= self.reach[1]
    }
}

fn refuse(field: &str, reason: Reason) -> Refusal {
    Refusal::new(field, reason)
}

fn finite2(p: [f32; 2]) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// Whether a blend stays reachable and within the speed and acceleration limits, checked at
/// [`BLEND_CHECKS`] + 1 points (the blend is a quintic: between so many points its speed
/// and acceleration cannot hide a peak worth speaking of). Between two points the tip moves
/// at most ≈ v·Δt/2 from the nearer one, so reachability is checked against the annulus shrunk
/// by that much (with the largest sampled speed, and a quarter more for the speed's own
/// change between points): a path that grazes the inner or outer edge between two checks is
/// refused, not let through.
fn blend_fits(blend: &Blend, limits: &PlanLimits) -> (bool, bool) {
    let at = |i: u32| blend.sample(blend.duration * (i as f32 / BLEND_CHECKS as f32) * 0.999_999);
    let mut fastest = 0.0f32;
    let mut gentle = true;
    for i in 0..=BLEND_CHECKS {
        let s = at(i);
        let speed = s.velocity.norm();
        fastest = fastest.max(speed);
        gentle &= speed <= limits.max_speed && s.acceleration.norm() <= limits.max_acceleration;
    }
    let step = blend.duration / BLEND_CHECKS as f32;
    let slack = 1.25 * 0.5 * fastest * step;
    let reachable = (0..=BLEND_CHECKS).all(|i| {
        let d = at(i).position.norm();
        d >= limits.reach[0] + slack && d <= limits.reach[1] - slack
    });
    (reachable, gentle)
}

/// A blend from `from` to `to` in `duration` s, or why not (naming `field`).
fn checked_blend(
    from: &DesiredSample<f32>,
    to: [f32; 2],
    duration: f32,
    field: &str,
    limits: &PlanLimits,
) -> Result<Blend, Refusal> {
    let blend = Blend::new(from, to, duration);
    let (reachable, gentle) = blend_fits(&blend, limits);
    if !reachable {
        return Err(refuse(
            field,
            Reason::OutOfRange {
                min: limits.reach[0],
                max: limits.reach[1],
            },
        ));
    }
    if !gentle {
        // Say how long it must be: the shortest of duration·2ᵏ that fits.
        let mut longer = duration;
        for _ in 0..DURATION_SEARCH {
            longer *= 2.0;
            if blend_fits(&Blend::new(from, to, longer), limits) == (true, true) {
                break;
            }
        }
        return Err(refuse(
            field,
            Reason::OutOfRange {
                min: longer,
                max: f32::INFINITY,
            },
        ));
    }
    Ok(blend)
}

/// What a Fourier series does over its ramp and one period after it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SeriesFit {
    /// Every checked point in the annulus, with the slack between points.
    reachable: bool,
    /// Largest sampled ‖ẋ_d‖, m/s.
    speed: f32,
    /// Largest sampled ‖ẍ_d‖, m/s².
    acceleration: f32,
}

/// Samples `series` every 1/[`SERIES_CHECKS`] period from t = 0 to the end of its ramp
/// (where it starts repeating, its `recurrence()`) and one period further: every point the
/// loop will ever be asked to follow, up to the tip's motion between two checks, which the
/// reach test allows for as [`blend_fits`] does.
fn series_fits(series: &FourierTrajectory<f32>, ramp_end: f32, limits: &PlanLimits) -> SeriesFit {
    let step = core::f32::consts::TAU / series.base_frequency / SERIES_CHECKS as f32;
    let count = libm::ceilf(ramp_end / step) as u32 + SERIES_CHECKS;
    let mut fit = SeriesFit {
        reachable: true,
        speed: 0.0,
        acceleration: 0.0,
    };
    let mut nearest = f32::INFINITY;
    let mut farthest = 0.0f32;
    for i in 0..=count {
        let s = series.sample(step * i as f32);
        let d = s.position.norm();
        nearest = nearest.min(d);
        farthest = farthest.max(d);
        fit.speed = fit.speed.max(s.velocity.norm());
        fit.acceleration = fit.acceleration.max(s.acceleration.norm());
    }
    let slack = 1.25 * 0.5 * fit.speed * step;
    fit.reachable = nearest >= limits.reach[0] + slack && farthest <= limits.reach[1] - slack;
    fit
}

/// The series of a [`TrajectorySpec::Fourier`], checked: finite, ω_f > 0, k > 0, a ramp of at
/// most [`MAX_RAMP_PERIODS`] periods, and every sampled point of the ramp and of one period
/// reachable and within the speed and acceleration limits (a series too fast is refused
/// naming the ω_f that fits).
fn checked_series(
    series: FourierTrajectory<f32>,
    limits: &PlanLimits,
) -> Result<FourierTrajectory<f32>, Refusal> {
    let FourierTrajectory {
        center,
        base_frequency,
        sine,
        cosine,
        ramp_rate,
    } = series;
    if !finite2(center) {
        return Err(refuse("trajectory.center", Reason::NotFinite));
    }
    if !(base_frequency.is_finite() && base_frequency > 0.0) {
        return Err(refuse("trajectory.base_frequency", Reason::NotPositive));
    }
    if !sine.iter().all(|a| finite2(*a)) {
        return Err(refuse("trajectory.sine", Reason::NotFinite));
    }
    if !cosine.iter().all(|b| finite2(*b)) {
        return Err(refuse("trajectory.cosine", Reason::NotFinite));
    }
    if !(ramp_rate.is_finite() && ramp_rate > 0.0) {
        return Err(refuse("trajectory.ramp_rate", Reason::NotPositive));
    }
    let out_of_reach = Reason::OutOfRange {
        min: limits.reach[0],
        max: limits.reach[1],
    };
    if !limits.reachable(&Vector2::new(center[0], center[1])) {
        return Err(refuse("trajectory.center", out_of_reach));
    }
    let period = core::f32::consts::TAU / base_frequency;
    let ramp_end = |s: &FourierTrajectory<f32>| match s.recurrence() {
        Recurrence::Periodic { from, .. } | Recurrence::Constant { from } => from as f32,
        Recurrence::Never => f32::INFINITY,
    };
    let longest = MAX_RAMP_PERIODS * period;
    let ramp = ramp_end(&series);
    if ramp > longest {
        // The ramp ends where k t³ reaches a constant: its length goes as k^(−1/3).
        let ratio = ramp / longest;
        let slowest = ramp_rate * ratio * ratio * ratio;
        return Err(refuse(
            "trajectory.ramp_rate",
            Reason::OutOfRange {
                min: slowest,
                max: f32::INFINITY,
            },
        ));
    }
    let fit = series_fits(&series, ramp, limits);
    if !fit.reachable {
        return Err(refuse("trajectory.sine", out_of_reach));
    }
    let gentle = |f: &SeriesFit| f.speed <= limits.max_speed && f.acceleration <= limits.max_acceleration;
    if !gentle(&fit) {
        // ẋ_d grows about as ω_f and ẍ_d as ω_f² (not exactly: the ramp's terms do not):
        // start from that guess and step down 10 % until the series fits.
        let guess = (limits.max_speed / fit.speed)
            .min(libm::sqrtf(limits.max_acceleration / fit.acceleration))
            .min(1.0);
        let mut slower = base_frequency * guess;
        for _ in 0..FREQUENCY_SEARCH {
            let s = FourierTrajectory {
                base_frequency: slower,
                ..series
            };
            let f = series_fits(&s, ramp_end(&s), limits);
            if ramp_end(&s) <= MAX_RAMP_PERIODS * core::f32::consts::TAU / slower && gentle(&f) {
                break;
            }
            slower *= 0.9;
        }
        return Err(refuse(
            "trajectory.base_frequency",
            Reason::OutOfRange {
                min: 0.0,
                max: slower,
            },
        ));
    }
    Ok(series)
}

/// Builds the plan for `spec` starting from the desired sample in force `from`, or refuses
/// it naming the field: every point reachable, ‖ẋ_d‖ and ‖ẍ_d‖ within the limits, and x_d
/// continuous (a zero lead-in only within `max_jump`).
pub fn plan(spec: &TrajectorySpec, from: &DesiredSample<f32>, limits: &PlanLimits) -> Result<Plan, Refusal> {
    let from_finite = from
        .position
        .iter()
        .chain(from.velocity.iter())
        .chain(from.acceleration.iter())
        .all(|v| v.is_finite());
    if !from_finite {
        return Err(refuse("trajectory", Reason::NotFinite));
    }
    match *spec {
        TrajectorySpec::Circle {
            center,
            radius,
            angular_rate,
            ramp_rate,
            lead_in,
        } => {
            if !finite2(center) {
                return Err(refuse("trajectory.center", Reason::NotFinite));
            }
            if !(radius.is_finite() && radius >= 0.0) {
                return Err(refuse("trajectory.radius", Reason::Negative));
            }
            if !angular_rate.is_finite() {
                return Err(refuse("trajectory.angular_rate", Reason::NotFinite));
            }
            if !(ramp_rate.is_finite() && ramp_rate > 0.0) {
                return Err(refuse("trajectory.ramp_rate", Reason::NotPositive));
            }
            if !(lead_in.is_finite() && lead_in >= 0.0) {
                return Err(refuse("trajectory.lead_in", Reason::Negative));
            }
            let c = Vector2::new(center[0], center[1]);
            if !limits.reachable(&c) {
                return Err(refuse(
                    "trajectory.center",
                    Reason::OutOfRange {
                        min: limits.reach[0],
                        max: limits.reach[1],
                    },
                ));
            }
            let d = c.norm();
            let max_radius = (limits.reach[1] - d).min(d - limits.reach[0]).max(0.0);
            if radius > max_radius {
                return Err(refuse(
                    "trajectory.radius",
                    Reason::OutOfRange {
                        min: 0.0,
                        max: max_radius,
                    },
                ));
            }
            // ẋ_d = R(u̇ g + u ġ), ẍ_d = R(ü g + 2u̇ ġ + u g̈) with |u| = 1, |u̇| = |ω|,
            // |ü| = ω², 0 ≤ g ≤ 1: ‖ẋ_d‖ ≤ R(|ω| + G₁k^⅓), ‖ẍ_d‖ ≤ R(ω² + 2|ω|G₁k^⅓ + G₂k^⅔).
            let k3 = libm::cbrtf(ramp_rate);
            let (g1, g2) = (RAMP_RATE_BOUND * k3, RAMP_ACCELERATION_BOUND * k3 * k3);
            let w = angular_rate.abs();
            if radius > 0.0 {
                let by_speed = limits.max_speed / radius - g1;
                let by_acceleration =
                    libm::sqrtf((g1 * g1 - g2 + limits.max_acceleration / radius).max(0.0)) - g1;
                let max_rate = by_speed.min(by_acceleration);
                if max_rate < 0.0 {
                    return Err(refuse("trajectory.ramp_rate", Reason::Inconsistent));
                }
                if w > max_rate {
                    return Err(refuse(
                        "trajectory.angular_rate",
                        Reason::OutOfRange {
                            min: -max_rate,
                            max: max_rate,
                        },
                    ));
                }
            }
            let circle = Path::Circle(Circle {
                center,
                radius,
                angular_rate,
                ramp_rate,
            });
            if lead_in == 0.0 {
                if (c - from.position).norm() > limits.max_jump {
                    return Err(refuse("trajectory.lead_in", Reason::NotPositive));
                }
                return Ok(Plan::path(circle));
            }
            let blend = checked_blend(from, center, lead_in, "trajectory.lead_in", limits)?;
            Ok(Plan {
                blend: Some(blend),
                path: circle,
                skip: 0.0,
            })
        }
        TrajectorySpec::Fourier {
            center,
            base_frequency,
            sine,
            cosine,
            ramp_rate,
            lead_in,
        } => {
            let series = checked_series(
                FourierTrajectory {
                    center,
                    base_frequency,
                    sine,
                    cosine,
                    ramp_rate,
                },
                limits,
            )?;
            if !(lead_in.is_finite() && lead_in >= 0.0) {
                return Err(refuse("trajectory.lead_in", Reason::Negative));
            }
            // The series starts at c at rest (its ramp has g = ġ = g̈ = 0 at t = 0), where the
            // blend ends: x_d stays C².
            let path = Path::Fourier(series);
            if lead_in == 0.0 {
                if (Vector2::new(center[0], center[1]) - from.position).norm() > limits.max_jump {
                    return Err(refuse("trajectory.lead_in", Reason::NotPositive));
                }
                return Ok(Plan::path(path));
            }
            let blend = checked_blend(from, center, lead_in, "trajectory.lead_in", limits)?;
            Ok(Plan {
                blend: Some(blend),
                path,
                skip: 0.0,
            })
        }
        TrajectorySpec::MoveTo { target, duration } => {
            if !finite2(target) {
                return Err(refuse("trajectory.target", Reason::NotFinite));
            }
            if !limits.reachable(&Vector2::new(target[0], target[1])) {
                return Err(refuse(
                    "trajectory.target",
                    Reason::OutOfRange {
                        min: limits.reach[0],
                        max: limits.reach[1],
                    },
                ));
            }
            if !(duration.is_finite() && duration > 0.0) {
                return Err(refuse("trajectory.duration", Reason::NotPositive));
            }
            let blend = checked_blend(from, target, duration, "trajectory.duration", limits)?;
            Ok(Plan {
                blend: Some(blend),
                path: Path::Hold(target),
                skip: 0.0,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::messages::HARMONICS;

    /// A plan sampled at t and at t + k·period agrees to f32 rounding, blend or not, late or
    /// not; and during the blend the plan does not claim to repeat.
    #[test]
    fn plan_repeats_as_its_recurrence_says() {
        let circle = Circle::<f32>::paper();
        let from = DesiredSample::hold(Vector2::new(0.6, 0.3));
        let blended = Plan {
            blend: Some(Blend::new(&from, circle.center, 2.0)),
            path: Path::Circle(circle),
            skip: 0.0,
        };
        for plan in [
            Plan::path(Path::Circle(circle)),
            blended,
            blended.starting_at(0.75),
        ] {
            let Recurrence::Periodic { from, period } = plan.recurrence() else {
                panic!("{plan:?} should repeat");
            };
            let Recurrence::Periodic {
                from: circle_from, ..
            } = circle.recurrence()
            else {
                panic!("the paper's circle repeats");
            };
            let shift = plan.blend().map_or(0.0, |b| b.duration()) - plan.skip;
            assert_eq!(from, circle_from + f64::from(shift));
            for t in [0.0, 0.37, 1.9, 4.2] {
                let t = from + t;
                let a = plan.sample(t as f32).position;
                let b = plan.sample((t + 3.0 * period) as f32).position;
                assert!((a - b).norm() < 1e-5, "{t}: {a} vs {b}");
            }
        }
        let hold = Plan {
            blend: Some(Blend::new(&from, [0.5, 0.5], 1.5)),
            path: Path::Hold([0.5, 0.5]),
            skip: 0.5,
        };
        assert_eq!(hold.recurrence(), Recurrence::Constant { from: 1.0 });
        assert!((hold.sample(1.0).position - hold.sample(1e6).position).norm() < 1e-6);
        assert!((hold.sample(0.2).position - hold.sample(1.0).position).norm() > 1e-3);
    }

    /// `host-sim/scenarios/excite.toml`'s `[trajectory.fourier]` (seed 1), copied as written
    /// there and rounded to f32 as the TOML reader does.
    fn excite(lead_in: f32) -> TrajectorySpec {
        const CENTER: [f64; 2] = [0.5436686560987373, 0.5021674670756061];
        const SINE: [[f64; 2]; HARMONICS] = [
            [0.00018913804572257245, -0.2564715331309502],
            [0.07917232791729148, 0.045642906240026815],
            [-0.02358583791185169, 0.08687357159634981],
            [0.04178909022736494, 0.001170662253668087],
            [-0.00025480622755824064, 0.03468010809929007],
        ];
        const COSINE: [[f64; 2]; HARMONICS] = [
            [0.01522273069092676, 0.21823428598129632],
            [-0.11971098573159596, 0.10186475392794984],
            [0.0423805639019343, -0.09336507304597737],
            [-0.03480122622433554, 0.07188066916462785],
            [-0.10378341342493619, -0.04270046528470878],
        ];
        let f32s = |a: [f64; 2]| a.map(|v| v as f32);
        TrajectorySpec::Fourier {
            center: f32s(CENTER),
            base_frequency: 0.6283185307179586f64 as f32,
            sine: SINE.map(f32s),
            cosine: COSINE.map(f32s),
            ramp_rate: 1.0,
            lead_in,
        }
    }

    fn series_of(spec: &TrajectorySpec) -> FourierTrajectory<f32> {
        spec.fourier_series()
            .unwrap_or_else(|| panic!("{spec:?} is not a series"))
    }

    /// The example rig's limits (`HandlerConfig::example`) on the example arm.
    fn limits() -> PlanLimits {
        let geometry = ArmGeometry {
            link_lengths: [0.4, 0.36, 0.3],
            gravity: 9.81,
        };
        PlanLimits::new(&geometry, 0.02, 1.0, 10.0, 0.05)
    }

    fn refused_field(spec: &TrajectorySpec, from: &DesiredSample<f32>) -> (String, Reason) {
        match plan(spec, from, &limits()) {
            Ok(p) => panic!("{spec:?} planned: {p:?}"),
            Err(r) => (r.field.as_str().into(), r.reason),
        }
    }

    /// The committed exciting trajectory is accepted from a tip at rest elsewhere, and after
    /// the 2 s blend the plan is the series itself, sample for sample, on and on (t up to
    /// 10⁴ s through the plan's recurrence, as the loop's clock folds it).
    #[test]
    fn the_excite_scenario_plans_and_is_the_series_after_the_blend() {
        let spec = excite(2.0);
        let series = series_of(&spec);
        let from = DesiredSample::hold(Vector2::new(0.6, 0.3));
        let plan = plan(&spec, &from, &limits()).expect("excite.toml plans");
        assert_eq!(plan.blend().map(Blend::duration), Some(2.0));
        assert_eq!(plan.path_after_blend(), &Path::Fourier(series));
        for t in [2.0f32, 2.001, 2.5, 7.3, 11.07, 20.0, 59.9] {
            let (a, b) = (plan.sample(t), series.sample(t - 2.0));
            assert_eq!(
                (a.position, a.velocity, a.acceleration),
                (b.position, b.velocity, b.acceleration),
                "t = {t}"
            );
        }
        let Recurrence::Periodic { from: start, period } = plan.recurrence() else {
            panic!("the series repeats");
        };
        let Recurrence::Periodic { from: ramp_end, .. } = series.recurrence() else {
            panic!("the series repeats");
        };
        assert_eq!(start, 2.0 + ramp_end);
        assert!((period - 10.0).abs() < 1e-6, "{period}");
        for t in [0.0, 1.3, 6.1] {
            let t = start + t;
            let a = plan.sample(t as f32).position;
            let b = plan.sample((t + 3.0 * period) as f32).position;
            assert!((a - b).norm() < 1e-5, "{t}: {a} vs {b}");
        }
    }

    /// x_d, ẋ_d and ẍ_d meet at the blend's end: both sides are at c at rest, so 1 ms either
    /// side the position differs by ≈ jerk·ε³/6 and the velocity by ≈ jerk·ε²/2.
    #[test]
    fn x_d_is_continuous_across_the_blend_end() {
        let from = DesiredSample {
            position: Vector2::new(0.6, 0.3),
            velocity: Vector2::new(0.1, -0.05),
            acceleration: Vector2::new(0.2, 0.0),
        };
        let plan = plan(&excite(2.0), &from, &limits()).expect("plans");
        let eps = 1e-3;
        let (before, after) = (plan.sample(2.0 - eps), plan.sample(2.0 + eps));
        let centre = Vector2::new(0.543_668_7, 0.502_167_5);
        assert!((before.position - centre).norm() < 1e-6, "{}", before.position);
        assert!((after.position - before.position).norm() < 1e-6);
        assert!((after.velocity - before.velocity).norm() < 1e-4);
        assert!((after.acceleration - before.acceleration).norm() < 0.05);
        // And at its start the blend leaves the x_d, ẋ_d, ẍ_d in force.
        let start = plan.sample(0.0);
        assert!((start.position - from.position).norm() < 1e-6);
        assert!((start.velocity - from.velocity).norm() < 1e-5);
        assert!((start.acceleration - from.acceleration).norm() < 1e-4);
    }

    /// A bad series is refused naming its field: not finite, ω_f ≤ 0, k ≤ 0, a point out of
    /// reach, too fast (naming an ω_f that fits), a ramp too slow (naming a k that fits).
    #[test]
    fn a_bad_series_is_refused_by_field() {
        let from = DesiredSample::hold(Vector2::new(0.6, 0.3));
        let with = |f: &dyn Fn(&mut FourierTrajectory<f32>)| {
            let mut s = series_of(&excite(2.0));
            f(&mut s);
            TrajectorySpec::Fourier {
                center: s.center,
                base_frequency: s.base_frequency,
                sine: s.sine,
                cosine: s.cosine,
                ramp_rate: s.ramp_rate,
                lead_in: 2.0,
            }
        };
        let field = |f: &dyn Fn(&mut FourierTrajectory<f32>)| refused_field(&with(f), &from);
        assert_eq!(
            field(&|s| s.center[1] = f32::NAN),
            ("trajectory.center".into(), Reason::NotFinite)
        );
        assert_eq!(
            field(&|s| s.sine[3][0] = f32::NAN),
            ("trajectory.sine".into(), Reason::NotFinite)
        );
        assert_eq!(
            field(&|s| s.cosine[0][1] = f32::INFINITY),
            ("trajectory.cosine".into(), Reason::NotFinite)
        );
        for w in [0.0, -0.6, f32::NAN] {
            assert_eq!(
                field(&|s| s.base_frequency = w),
                ("trajectory.base_frequency".into(), Reason::NotPositive)
            );
        }
        assert_eq!(
            field(&|s| s.ramp_rate = 0.0),
            ("trajectory.ramp_rate".into(), Reason::NotPositive)
        );
        let reach = Reason::OutOfRange {
            min: limits().reach[0],
            max: limits().reach[1],
        };
        assert_eq!(
            field(&|s| s.center = [1.2, 0.0]),
            ("trajectory.center".into(), reach)
        );
        // The centre is reachable (0.93 m) but the series swings past 1.04 m.
        assert_eq!(
            field(&|s| s.center = [0.8, 0.48]),
            ("trajectory.sine".into(), reach)
        );
        assert_eq!(
            refused_field(&excite(-1.0), &from),
            ("trajectory.lead_in".into(), Reason::Negative)
        );
        // Three times as fast: ‖ẋ_d‖ > 1 m/s. The ω_f named fits.
        let (name, reason) = field(&|s| s.base_frequency *= 3.0);
        assert_eq!(name, "trajectory.base_frequency");
        let Reason::OutOfRange { min: 0.0, max } = reason else {
            panic!("{reason:?}");
        };
        assert!(max > 0.628 && max < 3.0 * 0.628, "{max}");
        assert!(plan(&with(&|s| s.base_frequency = max), &from, &limits()).is_ok());
        // A ramp of more than four periods: the k named is the slowest accepted.
        let (name, reason) = field(&|s| s.ramp_rate = 1e-3);
        assert_eq!(name, "trajectory.ramp_rate");
        let Reason::OutOfRange { min, max } = reason else {
            panic!("{reason:?}");
        };
        assert_eq!(max, f32::INFINITY);
        assert!(
            plan(&with(&|s| s.ramp_rate = min * 1.001), &from, &limits()).is_ok(),
            "{min}"
        );
        // No lead-in from 15 cm away is a jump.
        assert_eq!(
            refused_field(&excite(0.0), &from),
            ("trajectory.lead_in".into(), Reason::NotPositive)
        );
        let at_centre = DesiredSample::hold(Vector2::new(0.543_668_7, 0.502_167_5));
        assert_eq!(
            plan(&excite(0.0), &at_centre, &limits()).map(|p| p.blend().is_none()),
            Ok(true)
        );
    }
}
