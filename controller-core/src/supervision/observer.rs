//! The generalized-momentum observer (De Luca et al.; Haddadin, De Luca, Albu-Schäffer,
//! T-RO 2017, eq. 31): a residual r_o ≈ τ_ext from θ, θ̇ and the applied τ — no θ̈, no
//! differentiation.
//!
//! Continuous time: r_o = K_O (p(t) − ∫₀ᵗ (τ + Cᵀθ̇ − G − F_dθ̇ + r_o) ds − p(0)) with
//! p = M(θ)θ̇. Because ṗ = Mθ̈ + Ṁθ̇ and Ṁ = C + Cᵀ, the arm's own equation (1) with an
//! external torque gives ṗ = τ + τ_ext + Cᵀθ̇ − G − F_dθ̇, so ṙ_o = K_O (τ_ext − r_o): each
//! component is a first-order low-pass of the external torque on its joint.
//!
//! # Discretisation (why this one)
//!
//! Written with the model momentum p̂ (so p(0) need not be stored): r_k = K (p_k − p̂_k),
//! p̂_{k+1} = p̂_k + T (τ_k + Cᵀθ̇_k − G_k − F_dθ̇_k + r_k), p̂_0 = p_0 — forward Euler, with
//! K = (1 − e^{−K_O T})/T instead of K_O. Why:
//! - τ_k is what the drive holds over [kT, (k+1)T] (zero-order hold), so Euler integrates the
//!   largest and only discontinuous term *exactly*. A trapezoid would average τ_k with τ_{k+1},
//!   a torque that was never applied in that period.
//! - For the smooth terms (Cᵀθ̇, G, F_dθ̇) Euler leaves a bias of (T/2)·d/dt(Cᵀθ̇ − G − F_dθ̇):
//!   at 10 kHz and the paper's arm below 5·10⁻³ N·m (|dG/dt| ≲ 25 N·m/s, |F_d θ̈| ≲ 50 N·m/s),
//!   two orders below any useful threshold. A trapezoid on them would remove it for 12 B more
//!   state (the previous sample's terms) and ~6 instructions: not worth it.
//! - With K = (1 − e^{−K_O T})/T the sampled residual obeys r_{k+1} = e^{−K_O T} r_k +
//!   (1 − e^{−K_O T}) τ̄_ext,k exactly (τ̄ the period's mean): the continuous observer's
//!   first-order response at the sample instants, with unit gain at DC, for any K_O T
//!   (plain K_O would give the pole 1 − K_O T, unstable for K_O T > 2).
//!
//! # Cost
//!
//! p = Mθ̇ as a product (M is never formed), Cᵀθ̇ = ½∂(θ̇ᵀMθ̇)/∂θ in 13 flops, G, F_dθ̇, and the
//! update: about 75 FPU operations, 12 B of state (p̂). The sines and cosines are the step's
//! (`&JointTrig`), so the observer adds no trigonometry.

use crate::error::ConfigError;
use crate::model::dynamics::{coriolis_transpose_times_velocity, friction, gravity, inertia_times};
use crate::model::params::{ArmGeometry, DynamicParameters, ParameterVector};
use crate::model::trig::JointTrig;
use crate::scalar::{all_finite, Real};
use nalgebra::Vector3;

/// Gains of the momentum observer.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ObserverConfig<T> {
    /// K_O per joint, 1/s: the bandwidth of each residual (its time constant is 1/K_O).
    /// Higher detects faster and passes more velocity noise (r_o's noise is ≈ K_O·M·σ_θ̇).
    pub gain: [T; 3],
    /// Servo period T_s, s.
    pub sample_period: T,
}

impl<T: Real> ObserverConfig<T> {
    /// Every gain and the period finite and > 0.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for k in self.gain {
            if !(k.finite() && k > T::zero()) {
                return Err(ConfigError::NotPositive("observer.gain"));
            }
        }
        if !(self.sample_period.finite() && self.sample_period > T::zero()) {
            return Err(ConfigError::NotPositive("observer.sample_period"));
        }
        Ok(())
    }
}

/// The observer's gains prepared for the per-tick update.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub(crate) struct ObserverGains<T> {
    /// (1 − e^{−K_O T})/T per joint, 1/s.
    gain: [T; 3],
    /// T_s, s.
    sample_period: T,
    /// Gravity and link lengths (for G).
    geometry: ArmGeometry<T>,
}

/// What the observer carries from one tick to the next (13 B in f32).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
struct ObserverState<T> {
    /// p̂ = p(0) + ∫(τ + Cᵀθ̇ − G − F_dθ̇ + r_o): the momentum the model predicts.
    momentum_estimate: [T; 3],
    /// `false` until the first update (which sets p̂ = p, so r_o starts at 0).
    started: bool,
}

impl<T: Real> ObserverGains<T> {
    /// Validates `config` and `geometry` and prepares the gains.
    pub(crate) fn new(config: &ObserverConfig<T>, geometry: ArmGeometry<T>) -> Result<Self, ConfigError> {
        config.validate()?;
        geometry.validate()?;
        let t = config.sample_period;
        Ok(Self {
            gain: config.gain.map(|k| (T::one() - (-k * t).exp_fast()) / t),
            sample_period: t,
            geometry,
        })
    }

    /// One tick of the observer (see [`MomentumObserver::update`]) on its state p̂ and
    /// `started` (passed apart so that a caller can pack them with its own state).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(crate) fn update(
        &self,
        momentum_estimate: &mut [T; 3],
        started: &mut bool,
        trig: &JointTrig<T>,
        velocity: &Vector3<T>,
        applied_torque: &Vector3<T>,
        parameters: &ParameterVector<T>,
    ) -> Vector3<T> {
        let phi = DynamicParameters::from_vector(parameters);
        let momentum = inertia_times(&phi, trig, velocity);
        let p_hat = if *started {
            Vector3::from(*momentum_estimate)
        } else {
            momentum
        };
        let residual = (momentum - p_hat).component_mul(&Vector3::from(self.gain));
        let rate = applied_torque + coriolis_transpose_times_velocity(&phi, trig, velocity)
            - gravity(&self.geometry, &phi, trig)
            - friction(&phi, velocity)
            + residual;
        let next = p_hat + rate * self.sample_period;
        if all_finite(<[T; 3]>::from(next)) {
            *momentum_estimate = next.into();
            *started = true;
            residual
        } else {
            *started = false;
            Vector3::zeros()
        }
    }
}

impl<T: Real> ObserverGains<T> {
    /// Sets p̂ so that the residual is `residual` now: p̂ = M(φ)θ̇ − residual ⊘ K. After a change
    /// of the model (a load taken into it) the residual then continues where the old model
    /// would have put it without the load, instead of jumping.
    pub(crate) fn seed(
        &self,
        momentum_estimate: &mut [T; 3],
        trig: &JointTrig<T>,
        velocity: &Vector3<T>,
        parameters: &ParameterVector<T>,
        residual: &Vector3<T>,
    ) {
        let phi = DynamicParameters::from_vector(parameters);
        let momentum = inertia_times(&phi, trig, velocity);
        let k = Vector3::from(self.gain);
        *momentum_estimate = (momentum - residual.component_div(&k)).into();
    }
}

/// The generalized-momentum observer on its own; call [`MomentumObserver::update`] once per
/// tick. ([`crate::supervision::Supervisor`] runs one inside.)
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MomentumObserver<T: Real> {
    gains: ObserverGains<T>,
    state: ObserverState<T>,
}

impl<T: Real> MomentumObserver<T> {
    /// Validates `config` and builds an observer that starts on its first update.
    pub fn new(config: &ObserverConfig<T>, geometry: ArmGeometry<T>) -> Result<Self, ConfigError> {
        Ok(Self {
            gains: ObserverGains::new(config, geometry)?,
            state: ObserverState {
                momentum_estimate: [T::zero(); 3],
                started: false,
            },
        })
    }

    /// Forgets the history: the next update starts again from r_o = 0 (after a stop, or after
    /// a jump in the parameters handed in, which would otherwise show as a residual).
    pub fn restart(&mut self) {
        self.state.started = false;
    }

    /// The residual r_o,k ≈ τ_ext (N·m) at sample k, from the step's trigonometry at θ_k, the
    /// measured θ̇_k, the torque τ_k applied over the coming period (after clipping) and the
    /// model φ to use (the known φ, the adaptive φ̂ or an identified one). Advances p̂ to k+1.
    ///
    /// A non-finite input gives a zero residual and restarts the observer, so one bad
    /// sample cannot poison p̂ for good.
    #[inline(always)]
    pub fn update(
        &mut self,
        trig: &JointTrig<T>,
        velocity: &Vector3<T>,
        applied_torque: &Vector3<T>,
        parameters: &ParameterVector<T>,
    ) -> Vector3<T> {
        let state = &mut self.state;
        self.gains.update(
            &mut state.momentum_estimate,
            &mut state.started,
            trig,
            velocity,
            applied_torque,
            parameters,
        )
    }
}
