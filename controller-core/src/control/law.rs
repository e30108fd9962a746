//! The control law as the paper writes it, top to bottom: eqs. (9)–(17) and (34).
//!
//! The reference velocity r_a of (13) — with the null-space input h of (23) or of Remark 4, or
//! none — comes from the null-space law `N` ([`crate::control::null_space`]); the parameters φ
//! (exact model, 17) or φ̂ (adaptive, 34) from the caller.

use super::config::ControllerConfig;
use super::null_space::{NullSpace, Reference, ReferenceInput};
use crate::linalg::pseudo_inverse::SingularityThresholds;
use crate::model::dynamics::CoriolisForm;
use crate::model::kinematics::Kinematics;
use crate::model::params::{ArmGeometry, ParameterVector};
use crate::model::regressor::Regressor;
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use crate::trajectory::DesiredSample;
use nalgebra::{Vector2, Vector3};

/// Flags a step raises; none of them stops the controller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Flags {
    /// det(JJᵀ) below the threshold: damped least squares in use (Remark 1 violated).
    pub singular: bool,
    /// ‖J_s P‖² below the threshold: h is faded out (condition 24 violated).
    pub subtask_degenerate: bool,
    /// τ was clipped to the torque limits.
    pub saturated: bool,
    /// φ̂ was held this step (anti-windup) or clipped to its bounds (projection).
    pub adaptation_limited: bool,
}

/// The numbers the law reads, resolved once from a validated [`ControllerConfig`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawParameters<T> {
    /// Link lengths and g.
    pub geometry: ArmGeometry<T>,
    /// α of (11).
    pub alpha: Vector2<T>,
    /// K_r of (17).
    pub k_r: Vector3<T>,
    /// k_s of (23).
    pub k_s: T,
    /// Which C the regressor uses.
    pub coriolis: CoriolisForm,
    /// Damped least squares in absolute units for this arm.
    pub singularity: SingularityThresholds<T>,
    /// ε_s of the null-space fade-out.
    pub subtask_threshold: T,
}

impl<T: Real> LawParameters<T> {
    /// The law's numbers from a configuration (validate it first).
    pub fn new(config: &ControllerConfig<T>) -> Self {
        let g = &config.gains;
        Self {
            geometry: config.geometry,
            alpha: Vector2::new(g.alpha[0], g.alpha[1]),
            k_r: Vector3::new(g.k_r[0], g.k_r[1], g.k_r[2]),
            k_s: g.k_s,
            coriolis: config.coriolis,
            singularity: config.singularity.for_arm(&config.geometry),
            subtask_threshold: config.subtask_threshold,
        }
    }
}

/// What one evaluation of the law computes (before saturation and update).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation<T: Real> {
    /// τ of (17)/(34), not yet clipped, N·m.
    pub torque: Vector3<T>,
    /// Y(θ, θ̇, r_a, ṙ_a) of (16); the update (35) is φ̂̇ = Γ Yᵀr.
    pub regressor: Regressor<T>,
    /// e = x_d − x (9), m.
    pub task_error: Vector2<T>,
    /// r = r_a − θ̇ (14), rad/s.
    pub filtered_error: Vector3<T>,
    /// r_a (13), ṙ_a, h, y_s, det(JJᵀ) and the singularity flags.
    pub reference: Reference<T>,
}

impl<T: Real> Evaluation<T> {
    /// The singularity flags (saturation and adaptation are decided by the caller).
    pub fn flags(&self) -> Flags {
        Flags {
            singular: self.reference.singular,
            subtask_degenerate: self.reference.subtask_degenerate,
            ..Flags::default()
        }
    }
}

/// Evaluates the law at measured (θ, θ̇) and desired sample, with parameters `phi` (φ for the
/// exact-model law, φ̂ for the adaptive one). `trig` holds the sines and cosines of θ. Inputs
/// must already be validated.
#[inline(always)]
pub fn evaluate<T: Real, N: NullSpace<T>>(
    law: &LawParameters<T>,
    null_space: &N,
    phi: &ParameterVector<T>,
    trig: &JointTrig<T>,
    theta: &Vector3<T>,
    theta_dot: &Vector3<T>,
    desired: &DesiredSample<T>,
) -> Evaluation<T> {
    let kinematics = Kinematics::new(&law.geometry, trig, theta_dot);

    // (9) e = x_d − x and (10) ė = ẋ_d − J θ̇.
    let task_error = desired.position - kinematics.position;
    let task_error_rate = desired.velocity - kinematics.velocity;

    // (11): r_a must produce the task velocity u = ẋ_d + αe (J r_a = u); u̇ for ṙ_a.
    let task_velocity = desired.velocity + law.alpha.component_mul(&task_error);
    let task_velocity_rate = desired.acceleration + law.alpha.component_mul(&task_error_rate);

    // (13) r_a = J⁺u + P h with h of (23) (or Remark 4's, or none), and its exact derivative.
    let reference = null_space.reference(
        law,
        &ReferenceInput {
            kinematics: &kinematics,
            trig,
            theta,
            theta_dot,
            task_velocity,
            task_velocity_rate,
        },
    );

    // (14) r = r_a − θ̇.
    let filtered_error = reference.velocity - theta_dot;

    // (16) Y φ = M ṙ_a + C r_a + G + F_d θ̇.
    let regressor = Regressor::new(
        &law.geometry,
        trig,
        theta_dot,
        &reference.velocity,
        &reference.acceleration,
        law.coriolis,
    );

    // (17) / (34): τ = Yφ + K_r r + Jᵀe − y_s J_sᵀ (no sub-task term for Remark 4's torque 18).
    let torque = regressor.times(phi)
        + law.k_r.component_mul(&filtered_error)
        + kinematics.jacobian.tr_mul(&task_error);
    let torque = reference.subtask_torque.added_to(torque);

    Evaluation {
        torque,
        regressor,
        task_error,
        filtered_error,
        reference,
    }
}
