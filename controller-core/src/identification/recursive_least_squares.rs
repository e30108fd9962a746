//! Recursive least squares on W[τ] = Y_f φ, 12×12, with bounded-gain forgetting.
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
//! rate than the tick — every N-th tick on the then-current Y_f and W[τ], which the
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
    /// The a-priori prediction error W[τ] − Y_f φ̂ (before the update), N·m.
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

    /// One update with the regressor Y_f and the measurement W[τ] of one sample. Refused,
    /// with φ̂ and P unchanged, on non-finite input or if P would lose positive definiteness.
    pub fn update(
        &mut self,
        regressor: &RegressorMatrix<T>,
        measurement: &Vector3<T>,
    ) -> Result<RlsStep<T>, IdentificationError> {
        if !all_finite(regressor.iter().chain(measurement.iter()).copied()) {
            return Err(IdentificationError::NonFinite(Signal::Regression));
        }
        let c = &self.config;
        let ratio = self.covariance.trace() / c.max_trace;
        let mut forgetting = T::one() - (T::one() - c.forgetting) * (T::one() - ratio);
        if forgetting < c.forgetting {
            forgetting = c.forgetting;
        }
        if forgetting > T::one() {
            forgetting = T::one();
        }
        let prediction_error = measurement - regressor * self.estimate;
        let mut p = self.covariance / forgetting;
        let mut phi = self.estimate;
        for ((row, y), variance) in regressor.row_iter().zip(measurement.iter()).zip(c.noise_variance) {
            let row = row.transpose();
            let gain = p * row;
            let innovation_variance = variance + row.dot(&gain);
            if !(innovation_variance.finite() && innovation_variance > T::zero()) {
                return Err(IdentificationError::Numerical);
            }
            let inverse = T::one() / innovation_variance;
            phi += gain * ((*y - row.dot(&phi)) * inverse);
            // g gᵀ is exactly symmetric (gᵢgⱼ = gⱼgᵢ), so P stays exactly symmetric.
            p -= (gain * gain.transpose()) * inverse;
        }
        let positive = p.diagonal().iter().all(|d| *d > T::zero());
        if !(positive && all_finite(p.iter().chain(phi.iter()).copied())) {
            return Err(IdentificationError::Numerical);
        }
        self.covariance = p;
        self.estimate = phi;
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
