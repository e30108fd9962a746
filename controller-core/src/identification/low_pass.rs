//! The first-order low-pass W(s) = λ/(s+λ), discretised exactly for two kinds of input.
//!
//! Over one sample period T the filter's state obeys z(t_{k+1}) = a z(t_k) + ∫ λe^{−λ(t_{k+1}−s)} u(s) ds
//! with a = e^{−λT}, whatever u does inside the period. The integral is evaluated exactly
//! for the input the period really carries:
//! - a torque *held* by the drive over the period (zero-order hold): (1 − a) uₖ;
//! - a *sampled* smooth signal (θ, θ̇ and the regressors built from them, or a torque logged
//!   at a lower rate than it was applied), taken as linear between samples (first-order
//!   hold): (1 − a − c) uₖ + c uₖ₊₁ with c = 1 − (1 − a)/(λT).
//!
//! The first is exact for a servo torque; the second has a local error of O(T³ ü), so the
//! two sides of W\[τ\] = Y_f φ agree to O(T²) — where forward Euler on ż = λ(u − z) (or the
//! zero-order hold applied to a smooth signal) would leave an O(T) mismatch from the half
//! period by which it delays a sampled signal. The coefficients are computed once, in
//! double precision, so that 1 − a and c keep their digits in `f32` when λT ≪ 1.

use crate::error::ConfigError;
use crate::scalar::Real;
use core::ops::{Add, Mul};

/// W(s) = λ/(s+λ) at sample period T: the coefficients of both discretisations.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LowPass<T> {
    /// λ, rad/s.
    bandwidth: T,
    /// a = e^{−λT}.
    decay: T,
    /// 1 − a: the weight of a held input.
    held: T,
    /// 1 − a − c: the weight of the older sample of a linearly interpolated input.
    previous: T,
    /// c = 1 − (1 − a)/(λT): the weight of the newer sample.
    current: T,
}

impl<T: Real> LowPass<T> {
    /// The filter with bandwidth λ (rad/s) for sample period T (s). λT must lie in
    /// (0, 20]: beyond that one sample is many time constants and the filter passes nothing
    /// worth identifying from.
    pub fn new(bandwidth: T, sample_period: T) -> Result<Self, ConfigError> {
        if !(bandwidth.finite() && bandwidth > T::zero()) {
            return Err(ConfigError::NotPositive("identification.filter_bandwidth"));
        }
        if !(sample_period.finite() && sample_period > T::zero()) {
            return Err(ConfigError::NotPositive("identification.sample_period"));
        }
        let x = bandwidth.to_f64() * sample_period.to_f64();
        if !(x > 0.0 && x <= 20.0) {
            return Err(ConfigError::Inconsistent("identification.filter_bandwidth"));
        }
        let one_minus_a = -libm::expm1(-x);
        let a = 1.0 - one_minus_a;
        // c = 1 − (1 − e^{−x})/x; its series x/2 − x²/6 + x³/24 − x⁴/120 avoids the
        // cancellation for small x.
        let c = if x < 1e-2 {
            x * (0.5 - x * (1.0 / 6.0 - x * (1.0 / 24.0 - x / 120.0)))
        } else {
            1.0 - one_minus_a / x
        };
        Ok(Self {
            bandwidth,
            decay: T::lit(a),
            held: T::lit(one_minus_a),
            previous: T::lit(one_minus_a - c),
            current: T::lit(c),
        })
    }

    /// λ, rad/s.
    pub fn bandwidth(&self) -> T {
        self.bandwidth
    }

    /// a = e^{−λT}, the factor by which the filter forgets per sample.
    pub fn decay(&self) -> T {
        self.decay
    }

    /// 1 − a, the weight of a held input.
    pub fn held_weight(&self) -> T {
        self.held
    }

    /// c = 1 − (1 − a)/(λT), the weight of the newer sample of a linearly interpolated input.
    pub fn current_weight(&self) -> T {
        self.current
    }

    /// One period with the input held at `input` (zero-order hold): a z + (1 − a) u.
    #[inline(always)]
    pub fn held<V>(&self, state: V, input: V) -> V
    where
        V: Mul<T, Output = V> + Add<Output = V>,
    {
        state * self.decay + input * self.held
    }

    /// One period with the input linear from `previous` to `current` (first-order hold):
    /// a z + (1 − a − c) uₖ + c uₖ₊₁.
    #[inline(always)]
    pub fn sampled<V>(&self, state: V, previous: V, current: V) -> V
    where
        V: Mul<T, Output = V> + Add<Output = V>,
    {
        state * self.decay + previous * self.previous + current * self.current
    }
}

#[cfg(test)]
#[allow(clippy::panic)]
mod tests {
    use super::*;

    /// The exact response of the continuous filter to u(t) = sin(ωt) from z(0) = 0.
    fn exact(lambda: f64, omega: f64, t: f64) -> f64 {
        let d = lambda * lambda + omega * omega;
        lambda * (lambda * (omega * t).sin() - omega * (omega * t).cos() + omega * (-lambda * t).exp()) / d
    }

    #[test]
    fn sampled_discretisation_is_second_order_and_held_is_exact_for_steps() {
        let (lambda, omega) = (20.0, 3.0);
        let error = |period: f64| {
            let f = LowPass::<f64>::new(lambda, period).unwrap_or_else(|e| panic!("{e}"));
            let n = (1.0 / period).round() as usize;
            let mut z = 0.0;
            let mut worst: f64 = 0.0;
            for k in 0..n {
                let (t0, t1) = (k as f64 * period, (k + 1) as f64 * period);
                z = f.sampled(z, (omega * t0).sin(), (omega * t1).sin());
                worst = worst.max((z - exact(lambda, omega, t1)).abs());
            }
            worst
        };
        let (coarse, fine) = (error(2e-3), error(1e-3));
        assert!(
            coarse / fine > 3.8 && coarse / fine < 4.2,
            "{coarse:e} → {fine:e}"
        );
        assert!(fine < 1e-6, "{fine:e}");
        // A step held from t = 0 has the exact response 1 − e^{−λt} at every sample.
        let f = LowPass::<f64>::new(lambda, 1e-3).unwrap_or_else(|e| panic!("{e}"));
        let mut z = 0.0;
        for k in 1..=500 {
            z = f.held(z, 1.0);
            let want = 1.0 - (-lambda * k as f64 * 1e-3).exp();
            assert!((z - want).abs() < 1e-14, "{z} vs {want}");
        }
    }

    #[test]
    fn coefficients_keep_their_digits_in_f32_and_bad_settings_are_named() {
        let f = LowPass::<f32>::new(10.0, 1e-4).unwrap_or_else(|e| panic!("{e}"));
        // c ≈ λT/2 = 5·10⁻⁴; its relative error must be at f32 rounding, not cancellation.
        let c = 1.0 - (-libm::expm1(-1e-3)) / 1e-3;
        assert!(((f64::from(f.current) - c) / c).abs() < 1e-7);
        // A constant input passes unchanged: the weights sum to one.
        let g = LowPass::<f64>::new(10.0, 1e-4).unwrap_or_else(|e| panic!("{e}"));
        assert!((g.sampled(1.0, 1.0, 1.0) - 1.0).abs() < 1e-15);
        assert_eq!(
            LowPass::<f64>::new(-1.0, 1e-3),
            Err(ConfigError::NotPositive("identification.filter_bandwidth"))
        );
        assert_eq!(
            LowPass::<f64>::new(1.0, f64::NAN),
            Err(ConfigError::NotPositive("identification.sample_period"))
        );
        assert!(LowPass::<f64>::new(1e5, 1.0).is_err());
    }
}
