//! Desired task-space trajectories x_d(t) with ẋ_d and ẍ_d (assumed bounded, Section III).

use crate::scalar::Real;
use nalgebra::Vector2;

/// x_d, ẋ_d, ẍ_d at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesiredSample<T: Real> {
    /// x_d in m.
    pub position: Vector2<T>,
    /// ẋ_d in m/s.
    pub velocity: Vector2<T>,
    /// ẍ_d in m/s².
    pub acceleration: Vector2<T>,
}

impl<T: Real> DesiredSample<T> {
    /// A point held still.
    pub fn hold(position: Vector2<T>) -> Self {
        Self {
            position,
            velocity: Vector2::zeros(),
            acceleration: Vector2::zeros(),
        }
    }
}

/// A desired trajectory, sampled at time t (s).
pub trait Trajectory<T: Real> {
    /// x_d(t), ẋ_d(t), ẍ_d(t).
    fn sample(&self, t: T) -> DesiredSample<T>;
}

/// The paper's circle (Section V), with its smooth start:
/// x_d = c + R (cos ωt, sin ωt)(1 − e^(−k t³)).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Circle<T> {
    /// Centre c in m.
    pub center: [T; 2],
    /// Radius R in m.
    pub radius: T,
    /// ω in rad/s.
    pub angular_rate: T,
    /// k in s⁻³ of the start-up ramp 1 − e^(−k t³) (0.3 in the paper).
    pub ramp_rate: T,
}

impl<T: Real> Circle<T> {
    /// c = (0.5, 0.5) m, R = 0.1 m, ω = 1 rad/s, k = 0.3 s⁻³.
    pub fn paper() -> Self {
        Self {
            center: [T::lit(0.5), T::lit(0.5)],
            radius: T::lit(0.1),
            angular_rate: T::one(),
            ramp_rate: T::lit(0.3),
        }
    }
}

impl<T: Real> Trajectory<T> for Circle<T> {
    fn sample(&self, t: T) -> DesiredSample<T> {
        let k = self.ramp_rate;
        let w = self.angular_rate;
        let t2 = t * t;
        let ex = (-k * t2 * t).exp_fast();
        // g(t) = 1 − e^(−kt³) and its first two derivatives.
        let g = T::one() - ex;
        let g1 = T::lit(3.0) * k * t2 * ex;
        let g2 = (T::lit(6.0) * k * t - T::lit(9.0) * k * k * t2 * t2) * ex;
        let (s, c) = (w * t).sin_cos_fast();
        let r = self.radius;
        let u = Vector2::new(c, s);
        let u1 = Vector2::new(-s, c) * w;
        let u2 = -u * (w * w);
        DesiredSample {
            position: Vector2::new(self.center[0], self.center[1]) + u * (r * g),
            velocity: (u1 * g + u * g1) * r,
            acceleration: (u2 * g + u1 * (T::lit(2.0) * g1) + u * g2) * r,
        }
    }
}

/// A point-to-point move with quintic timing s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (zero velocity and
/// acceleration at both ends), holding `start` before `start_time` and `end` after.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct QuinticMove<T> {
    /// Start point in m.
    pub start: [T; 2],
    /// End point in m.
    pub end: [T; 2],
    /// Time the move begins, s.
    pub start_time: T,
    /// Duration of the move, s (> 0).
    pub duration: T,
}

impl<T: Real> Trajectory<T> for QuinticMove<T> {
    fn sample(&self, t: T) -> DesiredSample<T> {
        let a = Vector2::new(self.start[0], self.start[1]);
        let b = Vector2::new(self.end[0], self.end[1]);
        let d = self.duration;
        if d <= T::zero() || !d.finite() {
            return DesiredSample::hold(b);
        }
        let tau = ((t - self.start_time) / d).max(T::zero()).min(T::one());
        let t2 = tau * tau;
        let t3 = t2 * tau;
        let s = t3 * (T::lit(10.0) - T::lit(15.0) * tau + T::lit(6.0) * t2);
        let s1 = t2 * (T::lit(30.0) - T::lit(60.0) * tau + T::lit(30.0) * t2) / d;
        let s2 = tau * (T::lit(60.0) - T::lit(180.0) * tau + T::lit(120.0) * t2) / (d * d);
        let delta = b - a;
        DesiredSample {
            position: a + delta * s,
            velocity: delta * s1,
            acceleration: delta * s2,
        }
    }
}

/// Any of the shipped trajectories, chosen at run time.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum AnyTrajectory<T> {
    /// See [`Circle`].
    Circle(Circle<T>),
    /// See [`QuinticMove`].
    Quintic(QuinticMove<T>),
    /// Hold one point.
    Hold([T; 2]),
}

impl<T: Real> Trajectory<T> for AnyTrajectory<T> {
    fn sample(&self, t: T) -> DesiredSample<T> {
        match self {
            AnyTrajectory::Circle(c) => c.sample(t),
            AnyTrajectory::Quintic(q) => q.sample(t),
            AnyTrajectory::Hold(p) => DesiredSample::hold(Vector2::new(p[0], p[1])),
        }
    }
}
