//! Recursive least squares on W\[τ\] = Y_f φ, 12×12, with bounded-gain forgetting.
//!
//! Plain exponential forgetting (P ← P/μ each update) winds the covariance up without bound
//! once the motion stops exciting some direction: P grows as μ⁻ⁿ there, and the next
//! disturbance moves φ̂ by that much. Here the forgetting factor depends on the covariance
//! (Slotine & Li's bounded-gain forgetting, with the trace as the norm):
//!
//! μ = 1 − (1 − μ_min)(1 − tr P / tr_max), clipped to [μ_min, 1],
//!
//! so the memory is 1/(1 − μ_min) updates while P is small and forgetting stops as tr P
//! approaches tr_max. Because tr(P/μ) ≤ tr_max whenever tr P ≤ tr_max (with x = tr P/tr_max:
//! x ≤ 1 − (1 − μ_min)(1 − x)) and the measurement updates only shrink P, tr P ≤ tr_max holds
//! after every update, excited or not.
//!
//! The three rows of one sample are processed one after the other (three rank-one updates,
//! no 3×3 inverse), each weighted by 1/σᵢ² (σᵢ² the variance of joint i's equation error).
//! Work is fixed: about 1 000 multiply-adds per update, so on a servo MCU it runs at a lower
//! rate than the tick — every N-th tick on the then-current Y_f and W\[τ\], which the
//! low-pass leaves smooth enough to subsample; μ_min is per update, not per tick.

use super::error::{IdentificationError, Signal};
use super::momentum_regressor::RegressorMatrix;
use crate::error::ConfigError;
use crate::model::params::{ParameterVector, PARAMETER_COUNT};
use crate::scalar::{all_finite, Real};
use nalgebra::{SMatrix, Vector3};

/// The 12×12 covariance P.
pub type Covariance<T> = SMatrix<T, PARAMETER_COUNT, PARAMETER_COUNT>;

/// Settings of [`RecursiveLeastSquares`], validated by [`RecursiveLeastSquares::new`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RlsConfig<T: Real> {
    /// μ_min ∈ (0, 1]: the forgetting factor while P is small.
    pub forgetting: T,
    /// tr_max > 0: the bound on tr P.
    pub max_trace: T,
    /// P(0) = diag(…), each > 0, their sum ≤ `max_trace`: the prior variance of each φᵢ.
    pub initial_covariance: ParameterVector<T>,
    /// σ₁², σ₂², σ₃² > 0: the variance of each joint's equation error, (N·m)².
    pub noise_variance: [T; 3],
}

/// What one update did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RlsStep<T: Real> {
    /// The a-priori prediction error W\[τ\] − Y_f φ̂ (before the update), N·m.
    pub prediction_error: Vector3<T>,
    /// The forgetting factor μ used.
    pub forgetting: T,
}

/// φ̂ and P of recursive least squares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecursiveLeastSquares<T: Real> {
    config: RlsConfig<T>,
    estimate: ParameterVector<T>,
    covariance: Covariance<T>,
}

impl<T: Real> RecursiveLeastSquares<T> {
    /// Validates `config` and starts from φ̂ = `initial_estimate`, P = diag(initial_covariance).
    pub fn new(config: RlsConfig<T>, initial_estimate: ParameterVector<T>) -> Result<Self, ConfigError> {
        let f = config.forgetting;
        if !(f.finite() && f > T::zero() && f <= T::one()) {
            return Err(ConfigError::Inconsistent("rls.forgetting"));
        }
        if !(config.max_trace.finite() && config.max_trace > T::zero()) {
            return Err(ConfigError::NotPositive("rls.max_trace"));
        }
        if !config
            .initial_covariance
            .iter()
            .all(|p| p.finite() && *p > T::zero())
        {
            return Err(ConfigError::NotPositive("rls.initial_covariance"));
        }
        if config.initial_covariance.sum() > config.max_trace {
            return Err(ConfigError::Inconsistent("rls.initial_covariance"));
        }
        if !config.noise_variance.iter().all(|s| s.finite() && *s > T::zero()) {
            return Err(ConfigError::NotPositive("rls.noise_variance"));
        }
        if !all_finite(initial_estimate.iter().copied()) {
            return Err(ConfigError::NotFinite("rls.initial_estimate"));
        }
        Ok(Self {
            config,
            estimate: initial_estimate,
            covariance: Covariance::from_diagonal(&config.initial_covariance),
        })
    }

    /// One update with the regressor Y_f and the measurement W\[τ\] of one sample. Refused,
    /// with φ̂ and P unchanged, on non-finite input or if P would lose positive definiteness.
    pub fn update(
        &mut self,
        regressor: &RegressorMatrix<T>,
        measurement: &Vector3<T>,
    ) -> Result<RlsStep<T>, IdentificationError> {
        let c = &self.config;
        let forgetting = bounded_forgetting(self.covariance.trace(), c.max_trace, c.forgetting);
        let prediction_error = measurement - regressor * self.estimate;
        let (mut covariance, mut estimate) = (self.covariance, self.estimate);
        absorb(
            &mut covariance,
            &mut estimate,
            regressor,
            measurement,
            c.noise_variance,
            forgetting,
        )?;
        self.covariance = covariance;
        self.estimate = estimate;
        Ok(RlsStep {
            prediction_error,
            forgetting,
        })
    }

    /// φ̂.
    pub fn estimate(&self) -> &ParameterVector<T> {
        &self.estimate
    }

    /// P (φ̂'s covariance up to the scale of the noise variances).
    pub fn covariance(&self) -> &Covariance<T> {
        &self.covariance
    }

    /// The settings in force.
    pub fn config(&self) -> &RlsConfig<T> {
        &self.config
    }
}

/// μ of bounded-gain forgetting (see the module): 1 − (1 − μ_min)(1 − tr P/tr_max), clipped
/// to [μ_min, 1].
#[inline(always)]
pub fn bounded_forgetting<T: Real>(trace: T, max_trace: T, min: T) -> T {
    let mu = T::one() - (T::one() - min) * (T::one() - trace / max_trace);
    if mu < min {
        min
    } else if mu > T::one() {
        T::one()
    } else {
        mu
    }
}

/// One measurement update of (P, φ̂): P ← P/μ, then the three rows of W\[τ\] = Y_f φ one after
/// the other (three rank-one updates, no 3×3 inverse), row i with equation-error variance
/// σᵢ²: k = Py, s = σᵢ² + yᵀk, φ̂ ← φ̂ + k(zᵢ − yᵀφ̂)/s, P ← P − kkᵀ/s. P stays exactly
/// symmetric ((kᵢkⱼ)/s = (kⱼkᵢ)/s). In place, over plain slices (P's columns are its rows):
/// refused on non-finite input (nothing changed), or, with P and φ̂ then left part-way, if an
/// innovation variance is not positive or the result is not finite or has a negative
/// diagonal entry in P — so a caller that must keep its state on refusal passes copies.
pub fn absorb<T: Real>(
    covariance: &mut Covariance<T>,
    estimate: &mut ParameterVector<T>,
    regressor: &RegressorMatrix<T>,
    measurement: &Vector3<T>,
    noise_variance: [T; 3],
    forgetting: T,
) -> Result<(), IdentificationError> {
    if !all_finite(regressor.iter().chain(measurement.iter()).copied()) {
        return Err(IdentificationError::NonFinite(Signal::Regression));
    }
    let dot =
        |a: &[T], b: &[T; PARAMETER_COUNT]| a.iter().zip(b).fold(T::zero(), |acc, (x, w)| acc + *x * *w);
    let p = covariance.as_mut_slice();
    let inverse_forgetting = T::one() / forgetting;
    for x in p.iter_mut() {
        *x *= inverse_forgetting;
    }
    let phi = estimate.as_mut_slice();
    for ((row, z), variance) in regressor.row_iter().zip(measurement.iter()).zip(noise_variance) {
        let mut y = [T::zero(); PARAMETER_COUNT];
        for (yi, r) in y.iter_mut().zip(row.iter()) {
            *yi = *r;
        }
        let mut gain = [T::zero(); PARAMETER_COUNT];
        for (g, column) in gain.iter_mut().zip(p.chunks_exact(PARAMETER_COUNT)) {
            *g = dot(column, &y);
        }
        let innovation_variance = variance + dot(&y, &gain);
        if !(innovation_variance.finite() && innovation_variance > T::zero()) {
            return Err(IdentificationError::Numerical);
        }
        let inverse = T::one() / innovation_variance;
        let step = (*z - dot(phi, &y)) * inverse;
        for (x, g) in phi.iter_mut().zip(gain) {
            *x += g * step;
        }
        for (column, gj) in p.chunks_exact_mut(PARAMETER_COUNT).zip(gain) {
            for (entry, gi) in column.iter_mut().zip(gain) {
                *entry -= (gi * gj) * inverse;
            }
        }
    }
    let positive = p.iter().step_by(PARAMETER_COUNT + 1).all(|d| *d >= T::zero());
    if !(positive && all_finite(p.iter().chain(phi.iter()).copied())) {
        return Err(IdentificationError::Numerical);
    }
    Ok(())
}
