//! An exciting desired trajectory: a finite Fourier series in task space (Swevers et al.
//! 1997 use one per joint; the controller's task is x, so here it is one per coordinate),
//!
//! x_d(t) = c + g(t) Σₙ₌₁ᴺ (aₙ sin(nω_f t) + bₙ cos(nω_f t)),  g(t) = 1 − e^{−k t³},
//!
//! periodic with period 2π/ω_f once the ramp g has risen, bounded with all derivatives, and
//! starting at c at rest (g(0) = ġ(0) = g̈(0) = 0) so an arm started with x(0) = c has no
//! initial error. The coefficients come from an optimisation of the regressor's condition
//! number (`host-sim excite`); the null-space motion that goes with them is the controller's.

use crate::scalar::Real;
use crate::trajectory::{DesiredSample, Recurrence, Trajectory, RAMP_DONE};
use nalgebra::Vector2;

/// Harmonics of [`FourierTrajectory`].
pub const HARMONICS: usize = 5;

/// x_d(t) as a finite Fourier series with a smooth start (see the module).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct FourierTrajectory<T> {
    /// c, m: the start and the mean of the motion.
    pub center: [T; 2],
    /// ω_f, rad/s: the fundamental (period 2π/ω_f).
    pub base_frequency: T,
    /// aₙ = (X, Z) amplitudes of sin(nω_f t), m.
    pub sine: [[T; 2]; HARMONICS],
    /// bₙ = (X, Z) amplitudes of cos(nω_f t), m.
    pub cosine: [[T; 2]; HARMONICS],
    /// k of the ramp 1 − e^{−k t³}, s⁻³.
    pub ramp_rate: T,
}

impl<T: Real> Trajectory<T> for FourierTrajectory<T> {
    /// Periodic with 2π/|ω_f| once the ramp is over (k t³ ≥ 746, as for the circle: g = 1
    /// exactly), so a `TrajectoryClock` keeps long runs exact.
    fn recurrence(&self) -> Recurrence {
        let (k, w) = (self.ramp_rate.to_f64(), self.base_frequency.to_f64());
        if !(k.is_finite() && w.is_finite()) || k <= 0.0 {
            return Recurrence::Never;
        }
        let from = libm::cbrt(RAMP_DONE / k);
        if w == 0.0 {
            Recurrence::Constant { from }
        } else {
            Recurrence::Periodic {
                from,
                period: core::f64::consts::TAU / libm::fabs(w),
            }
        }
    }

    fn sample(&self, t: T) -> DesiredSample<T> {
        let k = self.ramp_rate;
        let t2 = t * t;
        let ex = (-k * t2 * t).exp_fast();
        let g = T::one() - ex;
        let g1 = T::lit(3.0) * k * t2 * ex;
        let g2 = (T::lit(6.0) * k * t - T::lit(9.0) * k * k * t2 * t2) * ex;
        let w = self.base_frequency;
        let (s1, c1) = (w * t).sin_cos_fast();
        let (mut s, mut c) = (s1, c1);
        let mut f = Vector2::zeros();
        let mut f1 = Vector2::zeros();
        let mut f2 = Vector2::zeros();
        let mut n = T::zero();
        for (a, b) in self.sine.iter().zip(self.cosine.iter()) {
            n += T::one();
            let (a, b) = (Vector2::new(a[0], a[1]), Vector2::new(b[0], b[1]));
            let nw = n * w;
            let value = a * s + b * c;
            f += value;
            f1 += (a * c - b * s) * nw;
            f2 -= value * (nw * nw);
            // sin, cos of (n+1)ω_f t by the addition identities.
            (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
        }
        DesiredSample {
            position: Vector2::new(self.center[0], self.center[1]) + f * g,
            velocity: f * g1 + f1 * g,
            acceleration: f * g2 + f1 * (T::lit(2.0) * g1) + f2 * g,
        }
    }
}
