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
//! p = Mθ̇ from the differences of M's rows (M is never formed), Cᵀθ̇ = ½∂(θ̇ᵀMθ̇)/∂θ in 9
//! flops, G, F_dθ̇, and the update: about 55 FPU operations, 12 B of state (p̂). The sines and cosines are the step's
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

/// p̂ before the first update: the next update starts the observer (p̂ = p, r_o = 0). ∞ and
/// not a flag: p − ∞ makes the update's own finiteness check fail, so "not started" costs the
/// per-tick update nothing, and ∞ == ∞ keeps the state comparable.
#[inline(always)]
pub(crate) fn not_started<T: Real>() -> [T; 3] {
    [T::lit(f64::INFINITY); 3]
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

    /// One tick of the observer (see [`MomentumObserver::update`]) on its state p̂ (passed
    /// apart so that a caller can pack it with its own state; [`not_started`] before the
    /// first update).
    ///
    /// Written out in scalars (the formulas of `dynamics::inertia`, `gravity`, `friction` and
    /// `coriolis_transpose_times_velocity`; `tests/momentum_observer.rs` checks the result on
    /// the simulated arm): p = Mθ̇ from the differences of M's rows, no products with
    /// structural zeros — the compiler may not fold x·0 — and g applied in the sum: ≈ 55 FPU
    /// operations.
    #[inline(always)]
    pub(crate) fn update(
        &self,
        momentum_estimate: &mut [T; 3],
        trig: &JointTrig<T>,
        velocity: &Vector3<T>,
        applied_torque: &Vector3<T>,
        parameters: &ParameterVector<T>,
    ) -> Vector3<T> {
        let [b1, b2, b3, p1, p2, p3, f1, f2, f3, a1, a2, a3]: [T; 12] = (*parameters).into();
        let (w1, w2, w3) = (velocity.x, velocity.y, velocity.z);
        let o12 = w1 + w2;
        let o123 = o12 + w3;
        // p = M(θ)θ̇ with the corrected M (β₃ in M₁₃ and M₂₃), kᵢ = pᵢ cos: row by row as
        // p₃ = β₃ω₁₂₃ + k₃ω₁₂ + k₂ω₁, p₂ − p₃ = (β₂ − β₃)ω₁₂ + k₁ω₁ + k₃ω₁₂₃,
        // p₁ − p₂ = (β₁ − β₂)ω₁ + k₁ω₁₂ + k₂ω₁₂₃ (14 operations instead of 23).
        let k1 = p1 * trig.c2;
        let k2 = p2 * trig.c23;
        let k3 = p3 * trig.c3;
        let m3 = b3 * o123 + k3 * o12 + k2 * w1;
        let m2 = m3 + (b2 - b3) * o12 + k1 * w1 + k3 * o123;
        let m1 = m2 + (b1 - b2) * w1 + k1 * o12 + k2 * o123;
        // Cᵀθ̇ = −(0, p₁s₂ω₁ω₁₂ + p₂s₂₃ω₁ω₁₂₃, p₂s₂₃ω₁ω₁₂₃ + p₃s₃ω₁₂ω₁₂₃).
        let t2 = p2 * trig.s23 * (w1 * o123);
        let ct2 = p1 * trig.s2 * (w1 * o12) + t2;
        let ct3 = t2 + p3 * trig.s3 * (o12 * o123);
        // G/g.
        let h3 = a3 * trig.c123;
        let h2 = a2 * trig.c12 + h3;
        let h1 = a1 * trig.c1 + h2;
        let g = self.geometry.gravity;
        // τ + Cᵀθ̇ − G − F_dθ̇: the momentum's rate without the external torque.
        let u1 = applied_torque.x - g * h1 - f1 * w1;
        let u2 = applied_torque.y - ct2 - g * h2 - f2 * w2;
        let u3 = applied_torque.z - ct3 - g * h3 - f3 * w3;
        let [q1, q2, q3] = *momentum_estimate;
        let [g1, g2, g3] = self.gain;
        let residual = [g1 * (m1 - q1), g2 * (m2 - q2), g3 * (m3 - q3)];
        let t = self.sample_period;
        let next = [
            q1 + t * (u1 + residual[0]),
            q2 + t * (u2 + residual[1]),
            q3 + t * (u3 + residual[2]),
        ];
        // Σ − Σ is 0 exactly when the sum is finite: one test for all three (NaN and ∞
        // propagate; three finite values whose sum overflows restart the observer too).
        let sum = next[0] + next[1] + next[2];
        #[allow(clippy::eq_op)] // x − x is the test: 0 for finite x, NaN for NaN and ±∞.
        let finite = sum - sum == T::zero();
        if finite {
            *momentum_estimate = next;
            Vector3::from(residual)
        } else {
            start(momentum_estimate, [m1, m2, m3], [u1, u2, u3], t)
        }
    }
}

/// The first update, or one after a non-finite value: p̂ = p now, so r_o = 0, and p̂ moves on
/// by T·(τ + Cᵀθ̇ − G − F_dθ̇); if that is not finite either (a bad input), not started.
#[cold]
#[inline(never)]
fn start<T: Real>(momentum_estimate: &mut [T; 3], momentum: [T; 3], rate: [T; 3], t: T) -> Vector3<T> {
    let [m1, m2, m3] = momentum;
    let [u1, u2, u3] = rate;
    let next = [m1 + t * u1, m2 + t * u2, m3 + t * u3];
    *momentum_estimate = if all_finite(next) { next } else { not_started() };
    Vector3::zeros()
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
    /// p̂ = p(0) + ∫(τ + Cᵀθ̇ − G − F_dθ̇ + r_o): the momentum the model predicts (12 B in f32);
    /// [`not_started`] until the first update.
    momentum_estimate: [T; 3],
}

impl<T: Real> MomentumObserver<T> {
    /// Validates `config` and builds an observer that starts on its first update.
    pub fn new(config: &ObserverConfig<T>, geometry: ArmGeometry<T>) -> Result<Self, ConfigError> {
        Ok(Self {
            gains: ObserverGains::new(config, geometry)?,
            momentum_estimate: not_started(),
        })
    }

    /// Forgets the history: the next update starts again from r_o = 0 (after a stop, or after
    /// a jump in the parameters handed in, which would otherwise show as a residual).
    pub fn restart(&mut self) {
        self.momentum_estimate = not_started();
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
        self.gains.update(
            &mut self.momentum_estimate,
            trig,
            velocity,
            applied_torque,
            parameters,
        )
    }
}
