//! The background half of split composite adaptation: one call per block.

use super::{CompositeBlock, EstimateIncrement};
use crate::control::adaptation::{AdaptationConfig, CompositeConfig, MeasurementWeights};
use crate::control::config::ControllerConfig;
use crate::error::{ConfigError, StepError};
use crate::identification::block_filter::BlockFilter;
use crate::identification::compact_filter::SIGNALS;
use crate::identification::recursive_least_squares::Covariance;
use crate::model::params::ParameterVector;
use crate::scalar::{all_finite, Real};

/// The background half (see [`super`]): the block filter, the gain (Γ, or P of least
/// squares) and the prediction update, turning each [`CompositeBlock`] into an
/// [`EstimateIncrement`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompositeBackground<T: Real> {
    gamma: ParameterVector<T>,
    /// The least-squares gain's measurement weights per block (`None`: the gain Γ).
    measurement: Option<MeasurementWeights<T>>,
    filter: BlockFilter<T>,
    /// P (diag Γ, constant, with the gain Γ).
    covariance: Covariance<T>,
    /// T_s, s.
    period: T,
    /// N.
    block_ticks: u32,
    /// 1/N.
    inverse_ticks: T,
    /// −hκ: the prediction term's weight per block with the gain Γ.
    prediction_step: T,
    /// κ > 0.
    predicting: bool,
    restarts: u32,
}

impl<T: Real> CompositeBackground<T> {
    /// The background for the controller `config` (T_s) and the law's settings
    /// (`composite.background_ticks` = N must be set, λ·N·T_s ≤ 20); the error names the field.
    pub fn new(
        adaptation: &AdaptationConfig<T>,
        composite: &CompositeConfig<T>,
        config: &ControllerConfig<T>,
    ) -> Result<Self, ConfigError> {
        adaptation.validate()?;
        composite.validate_with(adaptation)?;
        let field = "model.composite.prediction.background_ticks";
        let n = composite
            .background_ticks
            .ok_or(ConfigError::Inconsistent(field))?;
        let h = config.sample_period.to_f64() * f64::from(n);
        let filter = BlockFilter::new(composite.filter_bandwidth, T::lit(h))
            .map_err(|_| ConfigError::Inconsistent(field))?;
        let kappa = composite.prediction_weight.to_f64();
        Ok(Self {
            gamma: adaptation.gamma,
            measurement: composite
                .least_squares_gain
                .map(|g| MeasurementWeights::new(&g, composite.prediction_weight, h)),
            filter,
            covariance: Covariance::from_diagonal(&adaptation.gamma),
            period: config.sample_period,
            block_ticks: n,
            inverse_ticks: T::lit(1.0 / f64::from(n)),
            prediction_step: T::lit(-h * kappa),
            predicting: kappa > 0.0,
            restarts: 0,
        })
    }

    /// One block: φ̂ of the block + T_s·gain·ΣYᵀr, then (once the filter has settled) the
    /// prediction update on the block's filtered data; returns the change of φ̂. Refused on
    /// non-finite data (nothing changed) or a refused measurement update (P is then reset to
    /// P(0) = Γ, covariance resetting, so that the next block starts from a defined state).
    pub fn process(&mut self, block: &CompositeBlock<T>) -> Result<EstimateIncrement<T>, StepError> {
        let data = block
            .signals
            .iter()
            .chain(block.torque.iter())
            .chain(block.tracking.iter())
            .chain(block.estimate.iter());
        if !all_finite(data.copied()) || block.ticks == 0 {
            return Err(StepError::Numerical);
        }
        let inverse_ticks = if block.ticks == self.block_ticks {
            self.inverse_ticks
        } else {
            // A block grown by an overrun (see the module): the filter starts again from it.
            self.filter.reset();
            self.restarts = self.restarts.saturating_add(1);
            T::one() / T::from_count(block.ticks)
        };
        let means: [T; SIGNALS] = block.signals.map(|s| s * inverse_ticks);
        let sample = self.filter.step(&means, &(block.torque * inverse_ticks));
        let tracking = ParameterVector::from(block.tracking);
        let predicting = self.predicting && self.filter.settled();
        let mut estimate = block.estimate;
        match &self.measurement {
            Some(weights) => {
                estimate += self.covariance * tracking * self.period;
                if predicting {
                    weights.update(&mut self.covariance, &mut estimate, &sample, &self.gamma)?;
                }
            }
            None => {
                estimate += self.gamma.component_mul(&tracking) * self.period;
                if predicting {
                    let term = sample.prediction_term(&block.estimate, self.prediction_step);
                    estimate += self.gamma.component_mul(&term);
                }
            }
        }
        if !all_finite(estimate.iter().copied()) {
            return Err(StepError::Numerical);
        }
        Ok(EstimateIncrement {
            delta: estimate - block.estimate,
            generation: block.generation,
        })
    }

    /// P now (diag Γ, constant, with the gain Γ).
    pub fn gain(&self) -> &Covariance<T> {
        &self.covariance
    }

    /// The block filter (its block count, whether it has settled).
    pub fn filter(&self) -> &BlockFilter<T> {
        &self.filter
    }

    /// Merged blocks seen (overruns of the background), each a restart of the filter.
    pub fn restarts(&self) -> u32 {
        self.restarts
    }

    /// Ticks per block, N.
    pub fn block_ticks(&self) -> u32 {
        self.block_ticks
    }
}
