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
use crate::model::dynamics::inertia_times;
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
    ///
    /// Written out in scalars (the formulas of `dynamics::inertia`, `gravity`, `friction` and
    /// `coriolis_transpose_times_velocity`; `tests/momentum_observer.rs` checks the result on
    /// the simulated arm): M's six
    /// distinct entries once, no products with structural zeros — the compiler may not fold
    /// x·0 — and g applied in the sum: ≈ 60 FPU operations.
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
        let [b1, b2, b3, p1, p2, p3, f1, f2, f3, a1, a2, a3]: [T; 12] = (*parameters).into();
        let (w1, w2, w3) = (velocity.x, velocity.y, velocity.z);
        // p = M(θ)θ̇ with the corrected M (β₃ in M₁₃ and M₂₃).
        let k1 = p1 * trig.c2;
        let k2 = p2 * trig.c23;
        let k3 = p3 * trig.c3;
        let k12 = k1 + k2;
        let k33 = k3 + k3;
        let m12 = b2 + k12 + k33;
        let m11 = m12 + (b1 - b2) + k12;
        let m13 = b3 + k2 + k3;
        let m22 = b2 + k33;
        let m23 = b3 + k3;
        let momentum = [
            m11 * w1 + m12 * w2 + m13 * w3,
            m12 * w1 + m22 * w2 + m23 * w3,
            m13 * w1 + m23 * w2 + b3 * w3,
        ];
        let p_hat = if *started { *momentum_estimate } else { momentum };
        let [g1, g2, g3] = self.gain;
        let [e1, e2, e3] = [
            momentum[0] - p_hat[0],
            momentum[1] - p_hat[1],
            momentum[2] - p_hat[2],
        ];
        let residual = [g1 * e1, g2 * e2, g3 * e3];
        // Cᵀθ̇ = −(0, p₁s₂ω₁ω₁₂ + p₂s₂₃ω₁ω₁₂₃, p₂s₂₃ω₁ω₁₂₃ + p₃s₃ω₁₂ω₁₂₃).
        let o12 = w1 + w2;
        let o123 = o12 + w3;
        let t2 = p2 * trig.s23 * (w1 * o123);
        let ct2 = p1 * trig.s2 * (w1 * o12) + t2;
        let ct3 = t2 + p3 * trig.s3 * (o12 * o123);
        // G/g.
        let h3 = a3 * trig.c123;
        let h2 = a2 * trig.c12 + h3;
        let h1 = a1 * trig.c1 + h2;
        let g = self.geometry.gravity;
        let t = self.sample_period;
        let rate = [
            applied_torque.x - g * h1 - f1 * w1 + residual[0],
            applied_torque.y - ct2 - g * h2 - f2 * w2 + residual[1],
            applied_torque.z - ct3 - g * h3 - f3 * w3 + residual[2],
        ];
        let next = [
            p_hat[0] + t * rate[0],
            p_hat[1] + t * rate[1],
            p_hat[2] + t * rate[2],
        ];
        if all_finite(next) {
            *momentum_estimate = next;
            *started = true;
            Vector3::from(residual)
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
