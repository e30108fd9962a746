//! Composite adaptation (Slotine & Li 1989): the update (35) driven by the prediction error
//! of the filtered model as well as by the tracking error,
//!
//! φ̂̇ = Γ(Yᵀr − κ Y_fᵀ(Y_f φ̂ − W\[τ\])),
//!
//! of which this module provides the second term as one call, [`prediction_error_term`].
//!
//! # Why it keeps the paper's Lyapunov argument
//!
//! With φ̃ = φ̂ − φ, the adaptive torque (34) closes the loop as
//! M ṙ + C r = −K_r r − Jᵀe + y_s J_sᵀ − Y φ̃, so along it the V₁ of (27) has
//! V̇₁ = −eᵀαe − rᵀK_r r − k_s y_s² − rᵀYφ̃ (the identity (32) plus the parameter term).
//! Take V₂ = V₁ + ½φ̃ᵀΓ⁻¹φ̃. The filter identity W\[τ\] = Y_f φ (exact for consistent filter
//! states, and after start-up up to a term that decays as e^{−λt}) makes the prediction
//! error Y_f φ̂ − W\[τ\] = Y_f φ̃, hence
//!
//! φ̃ᵀΓ⁻¹φ̂̇ = φ̃ᵀYᵀr − κ φ̃ᵀY_fᵀY_f φ̃ = rᵀYφ̃ − κ‖Y_f φ̃‖²
//!
//! and
//!
//! V̇₂ = −eᵀαe − rᵀK_r r − k_s y_s² − κ‖Y_f φ̃‖² ≤ 0.
//!
//! So e, r, y_s and Y_f φ̃ are square integrable and φ̃ stays bounded, as for the plain law,
//! and in addition φ̃ → 0 when Y_f is persistently exciting (the plain law needs Y itself to
//! be exciting *and* the tracking error to carry the information). A residual δ = W\[τ\] − Y_fφ
//! (start-up, noise) adds κφ̃ᵀY_fᵀδ ≤ ½κ‖Y_fφ̃‖² + ½κ‖δ‖², so V̇₂ ≤ … − ½κ‖Y_fφ̃‖² + ½κ‖δ‖²:
//! an exponentially decaying δ leaves V₂ bounded.
//!
//! With the gain of recursive least squares instead of Γ — φ̂̇ = P(Yᵀr − κY_fᵀε) with
//! d(P⁻¹)/dt = −μ(t)P⁻¹ + κY_fᵀY_f and V₂ = V₁ + ½φ̃ᵀP⁻¹φ̃ — the same steps give
//! V̇₂ = −eᵀαe − rᵀK_r r − k_s y_s² − ½κ‖Y_fφ̃‖² − ½μφ̃ᵀP⁻¹φ̃ ≤ 0.
//! That form is `CompositeConfig::least_squares_gain` (`Composite::update_least_squares`:
//! P(0) = Γ, bounded-gain forgetting, the measurement update of [`super::recursive_least_squares::absorb`]);
//! `tests/composite.rs` checks this identity too, with P in the integrated state.
//!
//! # What a sampled-data law must feed it
//!
//! At tick k: `FilteredRegressor::update(θₖ, θ̇ₖ, τₖ₋₁)` with τₖ₋₁ the torque the drive held
//! over the period that just ended, *after* clipping (the identity is about the torque the
//! arm received) and [`super::filtered_regressor::TorqueInput::HeldOverLastPeriod`]; then
//! φ̂ₖ₊₁ = φ̂ₖ + T_sΓ(Yₖᵀrₖ + `prediction_error_term`(Y_f, W\[τ\], φ̂ₖ, κ)), once
//! `settled()` (or from a consistent start).

use super::filtered_regressor::{FilterState, FilteredRegressor};
use super::momentum_regressor::RegressorMatrix;
use crate::model::params::{ArmGeometry, ParameterVector};
use crate::scalar::Real;
use nalgebra::Vector3;

/// −κ Y_fᵀ(Y_f φ̂ − W\[τ\]): what composite adaptation adds to Yᵀr in (35). κ ≥ 0 weighs
/// prediction against tracking, in rad/(N·m·s) so that κY_fᵀε has the units of Yᵀr.
#[inline(always)]
pub fn prediction_error_term<T: Real>(
    regressor: &RegressorMatrix<T>,
    filtered_torque: &Vector3<T>,
    estimate: &ParameterVector<T>,
    weight: T,
) -> ParameterVector<T> {
    let error = regressor * estimate - filtered_torque;
    regressor.tr_mul(&(error * -weight))
}

impl<T: Real> FilteredRegressor<T> {
    /// [`prediction_error_term`] at the last sample.
    pub fn composite_term(&self, estimate: &ParameterVector<T>, weight: T) -> ParameterVector<T> {
        prediction_error_term(self.regressor(), self.filtered_torque(), estimate, weight)
    }
}

impl<T: Real> FilterState<T> {
    /// [`prediction_error_term`] at the continuous-time state (θ, θ̇, Z, W\[τ\]).
    pub fn composite_term(
        &self,
        geometry: &ArmGeometry<T>,
        bandwidth: T,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        estimate: &ParameterVector<T>,
        weight: T,
    ) -> ParameterVector<T> {
        let regressor = self.regressor(geometry, bandwidth, theta, theta_dot);
        prediction_error_term(&regressor, &self.torque, estimate, weight)
    }
}
