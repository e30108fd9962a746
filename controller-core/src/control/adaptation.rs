//! Where Yφ's parameters come from: known (17) or adapted by (35). The first type parameter of
//! [`crate::Controller`].

use crate::error::{ConfigError, StepError};
use crate::model::params::{DynamicParameters, ParameterVector, PARAMETER_COUNT};
use crate::model::regressor::Regressor;
use crate::scalar::Real;
use nalgebra::Vector3;

/// Box bounds for φ̂ (parameter projection, the standard remedy for drift under noise).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct ParameterBounds<T: Real> {
    /// Lower bounds, per entry of φ.
    pub lower: ParameterVector<T>,
    /// Upper bounds, per entry of φ.
    pub upper: ParameterVector<T>,
}

/// The adaptive law (35) and its discretisation.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(deny_unknown_fields, bound(deserialize = "T: Real + serde::Deserialize<'de>"))
)]
pub struct AdaptationConfig<T: Real> {
    /// Γ = diag(γ₁..γ₁₂), each ≥ 0; γᵢ = 0 holds φ̂ᵢ at its initial value (a parameter known
    /// exactly, e.g. the gravity lumps of a horizontal arm).
    pub gamma: ParameterVector<T>,
    /// φ̂(0).
    pub initial_estimate: ParameterVector<T>,
    /// Anti-windup: hold φ̂ on samples where τ was clipped to its limits.
    #[cfg_attr(feature = "serde", serde(default))]
    pub freeze_when_saturated: bool,
    /// Optional projection of φ̂ into a box after every update.
    #[cfg_attr(feature = "serde", serde(default))]
    pub bounds: Option<ParameterBounds<T>>,
}

impl<T: Real> AdaptationConfig<T> {
    /// The paper's Γ for the nine parameters of (46) and γ = 10 for a₁..a₃ (the paper gives
    /// none; see the notes), φ̂(0) = 0, no anti-windup, no projection.
    pub fn paper() -> Self {
        let g = [
            0.1, 0.75, 1.5, 0.035, 1.1, 0.05, 40.0, 30.0, 30.0, 10.0, 10.0, 10.0,
        ];
        Self {
            gamma: ParameterVector::from(g.map(T::lit)),
            initial_estimate: ParameterVector::zeros(),
            freeze_when_saturated: false,
            bounds: None,
        }
    }

    /// Γ ≥ 0 and finite, φ̂(0) finite, bounds ordered and containing φ̂(0).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !self.gamma.iter().all(|g| g.finite() && *g >= T::zero()) {
            return Err(ConfigError::Negative("model.gamma"));
        }
        if !self.initial_estimate.iter().all(|v| v.finite()) {
            return Err(ConfigError::NotFinite("model.initial_estimate"));
        }
        if let Some(b) = &self.bounds {
            for ((lo, hi), x) in b
                .lower
                .iter()
                .zip(b.upper.iter())
                .zip(self.initial_estimate.iter())
            {
                if !(lo.finite() && hi.finite()) {
                    return Err(ConfigError::NotFinite("model.bounds"));
                }
                if lo > hi {
                    return Err(ConfigError::Inconsistent("model.bounds"));
                }
                if x < lo || x > hi {
                    return Err(ConfigError::Inconsistent("model.initial_estimate"));
                }
            }
        }
        Ok(())
    }
}

/// Where the law's parameter vector comes from, and how it moves.
pub trait ParameterLaw<T: Real> {
    /// `true` if the parameters move (the step then computes Yᵀr).
    const ADAPTIVE: bool;

    /// Checks the law's own settings; the error names the field.
    fn validate(&self) -> Result<(), ConfigError>;

    /// Called once by [`crate::Controller::new`] with the sample period T_s.
    fn prepare(&mut self, sample_period: T);

    /// φ (known) or φ̂ (the current estimate).
    fn parameters(&self) -> &ParameterVector<T>;

    /// Replaces φ̂ (e.g. restored from flash); refused, with nothing changed, if not finite or
    /// outside the bounds, and always for a known φ.
    fn set_parameters(&mut self, phi: ParameterVector<T>) -> Result<(), ConfigError>;

    /// φ̂̇ = Γ Yᵀ r (35) at one evaluation; zero when φ is known.
    fn rate(&self, regressor: &Regressor<T>, filtered_error: &Vector3<T>) -> ParameterVector<T>;

    /// One sample of the discrete update after a step whose τ was (or was not) clipped;
    /// returns whether the adaptation was limited (held or projected). On an error nothing is
    /// changed.
    fn update(
        &mut self,
        regressor: &Regressor<T>,
        filtered_error: &Vector3<T>,
        saturated: bool,
    ) -> Result<bool, StepError>;
}

/// The exact-model controller (17): φ known.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExactModel<T: Real> {
    parameters: ParameterVector<T>,
}

impl<T: Real> ExactModel<T> {
    /// The law with known parameters φ.
    pub fn new(parameters: &DynamicParameters<T>) -> Self {
        Self {
            parameters: parameters.to_vector(),
        }
    }
}

impl<T: Real> ParameterLaw<T> for ExactModel<T> {
    const ADAPTIVE: bool = false;

    fn validate(&self) -> Result<(), ConfigError> {
        if self.parameters.iter().all(|v| v.finite()) {
            Ok(())
        } else {
            Err(ConfigError::NotFinite("model.parameters"))
        }
    }

    fn prepare(&mut self, _: T) {}

    #[inline(always)]
    fn parameters(&self) -> &ParameterVector<T> {
        &self.parameters
    }

    fn set_parameters(&mut self, _: ParameterVector<T>) -> Result<(), ConfigError> {
        Err(ConfigError::Inconsistent("parameters"))
    }

    fn rate(&self, _: &Regressor<T>, _: &Vector3<T>) -> ParameterVector<T> {
        ParameterVector::zeros()
    }

    #[inline(always)]
    fn update(&mut self, _: &Regressor<T>, _: &Vector3<T>, _: bool) -> Result<bool, StepError> {
        Ok(false)
    }
}

/// The adaptive controller (34) with the update (35).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Adaptive<T: Real> {
    config: AdaptationConfig<T>,
    estimate: ParameterVector<T>,
    /// Γ T_s, the per-sample gain of the discrete update.
    gamma_dt: ParameterVector<T>,
}

impl<T: Real> Adaptive<T> {
    /// The adaptive law, starting at φ̂(0).
    pub fn new(config: AdaptationConfig<T>) -> Self {
        Self {
            estimate: config.initial_estimate,
            gamma_dt: ParameterVector::zeros(),
            config,
        }
    }

    /// Γ, φ̂(0), anti-windup and bounds.
    pub fn config(&self) -> &AdaptationConfig<T> {
        &self.config
    }
}

impl<T: Real> ParameterLaw<T> for Adaptive<T> {
    const ADAPTIVE: bool = true;

    fn validate(&self) -> Result<(), ConfigError> {
        self.config.validate()
    }

    fn prepare(&mut self, sample_period: T) {
        self.gamma_dt = self.config.gamma * sample_period;
    }

    #[inline(always)]
    fn parameters(&self) -> &ParameterVector<T> {
        &self.estimate
    }

    fn set_parameters(&mut self, phi: ParameterVector<T>) -> Result<(), ConfigError> {
        if !phi.iter().all(|v| v.finite()) {
            return Err(ConfigError::NotFinite("parameters"));
        }
        if let Some(b) = &self.config.bounds {
            let outside = phi
                .iter()
                .zip(b.lower.iter().zip(b.upper.iter()))
                .any(|(x, (lo, hi))| x < lo || x > hi);
            if outside {
                return Err(ConfigError::Inconsistent("parameters"));
            }
        }
        self.estimate = phi;
        Ok(())
    }

    fn rate(&self, regressor: &Regressor<T>, filtered_error: &Vector3<T>) -> ParameterVector<T> {
        self.config
            .gamma
            .component_mul(&regressor.transpose_times(filtered_error))
    }

    /// Forward Euler, φ̂ₖ₊₁ = φ̂ₖ + T_s Γ Yₖᵀ rₖ: τₖ uses only data of sample k (what a zero-order
    /// hold applies), it costs one multiply-add per parameter, and φ̂ moves slowly compared
    /// with any stable servo rate. Then the projection onto the box, if any: for a diagonal Γ,
    /// clipping the Euler step to the box is the projection in the Γ⁻¹-weighted norm, so when
    /// the true φ lies in the box it can only shrink ½φ̃ᵀΓ⁻¹φ̃.
    #[inline(always)]
    fn update(
        &mut self,
        regressor: &Regressor<T>,
        filtered_error: &Vector3<T>,
        saturated: bool,
    ) -> Result<bool, StepError> {
        if saturated && self.config.freeze_when_saturated {
            return Ok(true);
        }
        // One pass over plain arrays (nalgebra's strided iterators are not reliably unrolled),
        // with the Σ x·0 finiteness check of `all_finite` riding along.
        let direction: [T; PARAMETER_COUNT] = regressor.transpose_times(filtered_error).into();
        let mut next: [T; PARAMETER_COUNT] = self.estimate.into();
        let gamma_dt: [T; PARAMETER_COUNT] = self.gamma_dt.into();
        let mut finite = T::zero();
        for ((x, g), y) in next.iter_mut().zip(gamma_dt).zip(direction) {
            *x += g * y;
            finite += *x * T::zero();
        }
        if finite != T::zero() {
            return Err(StepError::Numerical);
        }
        let mut limited = false;
        if let Some(b) = &self.config.bounds {
            let (lower, upper): ([T; PARAMETER_COUNT], [T; PARAMETER_COUNT]) =
                (b.lower.into(), b.upper.into());
            for ((x, lo), hi) in next.iter_mut().zip(lower).zip(upper) {
                limited |= (*x < lo) | (*x > hi);
                *x = if *x < lo {
                    lo
                } else if *x > hi {
                    hi
                } else {
                    *x
                };
            }
        }
        self.estimate = ParameterVector::from(next);
        Ok(limited)
    }
}
