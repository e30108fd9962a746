//! The filtered regressor: W\[τ\] = Y_f φ with W(s) = λ/(s+λ), no θ̈ (see [`super`]).
//!
//! Y_f = λY_p − λW\[Y_p\] + W\[Y_q\] = λY_p + Z with Z = W\[Y_q − λY_p\], so one 3×12 filter state
//! and one 3-vector W\[τ\] are all the memory it needs. Per sample: Y_p, Y_q at the measured
//! (θ, θ̇), Z advanced by the first-order-hold discretisation (Y_p, Y_q are smooth in time),
//! W\[τ\] by the zero-order hold when τ is the torque the drive held over the period (exact),
//! or also by the first-order hold when τ comes from a log sampled slower than it was applied.
//! Both discretisations are exact for their input's shape, so W\[τ\] − Y_f φ is O(T²).
//!
//! Started from W\[τ\] = τ and Z = Y_q − λY_p at the first sample, W\[τ\] − Y_f φ begins at
//! ṗ(0) (zero for an arm at rest) and decays as e^{−λt}; [`FilteredRegressor::settled`] says
//! when seven time constants have passed.

use super::error::{IdentificationError, Signal};
use super::low_pass::LowPass;
use super::momentum_regressor::{MomentumRegressor, RegressorMatrix};
use crate::error::ConfigError;
use crate::model::params::{ArmGeometry, ParameterVector};
use crate::model::trig::JointTrig;
use crate::scalar::{all_finite, Real};
use nalgebra::Vector3;

/// What the torque handed to [`FilteredRegressor::update`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TorqueInput {
    /// Servo loop: the torque the drive held over the period that just ended (τₖ₋₁ at tick
    /// k, after any clipping). Filtered exactly.
    HeldOverLastPeriod,
    /// Log: the torque at this sample, taken as linear between samples (a log written at a
    /// lower rate than the servo tick).
    Sampled,
}

/// The state of the filter: Z = W\[Y_q − λY_p\] and W\[τ\].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterState<T: Real> {
    /// Z = W\[Y_q − λY_p\], so that Y_f = λY_p + Z.
    pub regressor_state: RegressorMatrix<T>,
    /// W\[τ\], N·m.
    pub torque: Vector3<T>,
}

impl<T: Real> FilterState<T> {
    /// The state that starts the filter at (θ, θ̇) with torque τ: Z = Y_q − λY_p, W\[τ\] = τ.
    pub fn start(
        geometry: &ArmGeometry<T>,
        bandwidth: T,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        torque: &Vector3<T>,
    ) -> Self {
        let (_, input) = pieces(geometry, bandwidth, theta, theta_dot);
        Self {
            regressor_state: input,
            torque: *torque,
        }
    }

    /// dZ/dt = λ(Y_q − λY_p − Z), dW\[τ\]/dt = λ(τ − W\[τ\]): the filter in continuous time, for
    /// a simulation that integrates it with the plant (and φ̂) in one ODE.
    pub fn rates(
        &self,
        geometry: &ArmGeometry<T>,
        bandwidth: T,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        torque: &Vector3<T>,
    ) -> Self {
        let (_, input) = pieces(geometry, bandwidth, theta, theta_dot);
        Self {
            regressor_state: (input - self.regressor_state) * bandwidth,
            torque: (torque - self.torque) * bandwidth,
        }
    }

    /// Y_f = λY_p(θ, θ̇) + Z at the state's (θ, θ̇).
    pub fn regressor(
        &self,
        geometry: &ArmGeometry<T>,
        bandwidth: T,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
    ) -> RegressorMatrix<T> {
        let (momentum, _) = pieces(geometry, bandwidth, theta, theta_dot);
        momentum + self.regressor_state
    }
}

/// λY_p and Y_q − λY_p at (θ, θ̇).
#[inline(always)]
fn pieces<T: Real>(
    geometry: &ArmGeometry<T>,
    bandwidth: T,
    theta: &Vector3<T>,
    theta_dot: &Vector3<T>,
) -> (RegressorMatrix<T>, RegressorMatrix<T>) {
    let m = MomentumRegressor::new(geometry, &JointTrig::new(theta), theta_dot);
    let momentum = m.momentum * bandwidth;
    (momentum, m.remainder - momentum)
}

/// Y_f and W\[τ\], updated once per sample from measured θ, θ̇ and the applied τ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilteredRegressor<T: Real> {
    geometry: ArmGeometry<T>,
    filter: LowPass<T>,
    torque_input: TorqueInput,
    state: FilterState<T>,
    /// Y_q − λY_p at the last sample (the older end of the first-order hold).
    last_input: RegressorMatrix<T>,
    /// τ at the last sample (for [`TorqueInput::Sampled`]).
    last_torque: Vector3<T>,
    /// Y_f at the last sample.
    regressor: RegressorMatrix<T>,
    samples: u32,
    settle_samples: u32,
}

impl<T: Real> FilteredRegressor<T> {
    /// A filter of bandwidth λ (rad/s) run every `sample_period` (s) for the arm `geometry`.
    pub fn new(
        geometry: ArmGeometry<T>,
        bandwidth: T,
        sample_period: T,
        torque_input: TorqueInput,
    ) -> Result<Self, ConfigError> {
        geometry.validate()?;
        let filter = LowPass::new(bandwidth, sample_period)?;
        // Seven time constants: the start-up mismatch is down to e⁻⁷ ≈ 0.09 %.
        let settle = libm::ceil(7.0 / (bandwidth.to_f64() * sample_period.to_f64()));
        Ok(Self {
            geometry,
            filter,
            torque_input,
            state: FilterState {
                regressor_state: RegressorMatrix::zeros(),
                torque: Vector3::zeros(),
            },
            last_input: RegressorMatrix::zeros(),
            last_torque: Vector3::zeros(),
            regressor: RegressorMatrix::zeros(),
            samples: 0,
            settle_samples: if settle < 4.0e9 { settle as u32 } else { u32::MAX },
        })
    }

    /// One sample: measured θ (rad), θ̇ (rad/s) now and the torque (N·m) as `torque_input`
    /// says. Non-finite input is refused with the state unchanged.
    pub fn update(
        &mut self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        torque: &Vector3<T>,
    ) -> Result<(), IdentificationError> {
        if !all_finite(theta.iter().copied()) {
            return Err(IdentificationError::NonFinite(Signal::JointPosition));
        }
        if !all_finite(theta_dot.iter().copied()) {
            return Err(IdentificationError::NonFinite(Signal::JointVelocity));
        }
        if !all_finite(torque.iter().copied()) {
            return Err(IdentificationError::NonFinite(Signal::Torque));
        }
        let (momentum, input) = pieces(&self.geometry, self.filter.bandwidth(), theta, theta_dot);
        let state = if self.samples == 0 {
            FilterState {
                regressor_state: input,
                torque: *torque,
            }
        } else {
            let f = &self.filter;
            FilterState {
                regressor_state: f.sampled(self.state.regressor_state, self.last_input, input),
                torque: match self.torque_input {
                    TorqueInput::HeldOverLastPeriod => f.held(self.state.torque, *torque),
                    TorqueInput::Sampled => f.sampled(self.state.torque, self.last_torque, *torque),
                },
            }
        };
        let regressor = momentum + state.regressor_state;
        if !all_finite(regressor.iter().chain(state.torque.iter()).copied()) {
            return Err(IdentificationError::Numerical);
        }
        self.state = state;
        self.last_input = input;
        self.last_torque = *torque;
        self.regressor = regressor;
        self.samples = self.samples.saturating_add(1);
        Ok(())
    }

    /// Y_f at the last sample (3×12, columns in the order of φ).
    pub fn regressor(&self) -> &RegressorMatrix<T> {
        &self.regressor
    }

    /// W\[τ\] at the last sample, N·m.
    pub fn filtered_torque(&self) -> &Vector3<T> {
        &self.state.torque
    }

    /// ε = Y_f φ̂ − W\[τ\], N·m: the prediction error of the estimate φ̂ (= Y_f φ̃ on an exact
    /// model, φ̃ = φ̂ − φ).
    pub fn prediction_error(&self, estimate: &ParameterVector<T>) -> Vector3<T> {
        self.regressor * estimate - self.state.torque
    }

    /// True once seven filter time constants have passed since the first sample.
    pub fn settled(&self) -> bool {
        self.samples >= self.settle_samples
    }

    /// Samples since the start (saturating).
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// The filter's state (for logging, or to continue it in a continuous-time simulation).
    pub fn state(&self) -> &FilterState<T> {
        &self.state
    }

    /// λ, rad/s.
    pub fn bandwidth(&self) -> T {
        self.filter.bandwidth()
    }

    /// Forgets everything: the next sample starts the filter again.
    pub fn reset(&mut self) {
        self.samples = 0;
    }
}
