//! The control laws as pure functions of the state: eqs. (9)–(17), (23), (34)–(35).

use super::config::{ControllerConfig, ModelKnowledge, NullSpaceLaw};
use crate::linalg::pseudo_inverse::PseudoInverse;
use crate::model::kinematics::Kinematics;
use crate::model::params::ParameterVector;
use crate::model::regressor::Regressor;
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use crate::subtask::{Joint, SubTask, UnitSubTask};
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

/// What one evaluation of the law computes (before saturation and update).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation<T: Real> {
    /// τ of (17)/(34), not yet clipped, N·m.
    pub torque: Vector3<T>,
    /// Yᵀr; the update (35) is φ̂̇ = Γ Yᵀr.
    pub regressor_transpose_r: ParameterVector<T>,
    /// e = x_d − x (9), m.
    pub task_error: Vector2<T>,
    /// r = r_a − θ̇ (14), rad/s.
    pub filtered_error: Vector3<T>,
    /// r_a (13), rad/s.
    pub reference_velocity: Vector3<T>,
    /// ṙ_a, the exact time derivative of r_a along the motion, rad/s².
    pub reference_acceleration: Vector3<T>,
    /// y_s (0 without a sub-task).
    pub subtask_value: T,
    /// det(JJᵀ), m⁴.
    pub manipulability_sq: T,
    /// Singularity flags (saturation is decided by the caller).
    pub flags: Flags,
}

/// Null-space input h and its exact time derivative.
struct NullSpaceInput<T: Real> {
    h: Vector3<T>,
    h_dot: Vector3<T>,
    subtask_value: T,
    /// −y_s J_sᵀ, the sub-task term of the torque (17)/(34) (zero for Remark 4's law).
    torque_term: Vector3<T>,
    degenerate: bool,
}

/// Evaluates the controller at measured (θ, θ̇) and desired sample, with parameters `phi`
/// (φ for the exact-model law, φ̂ for the adaptive one). Inputs must already be validated.
#[inline(always)]
pub fn evaluate<T: Real, S: SubTask<T>>(
    config: &ControllerConfig<T>,
    subtask: &S,
    phi: &ParameterVector<T>,
    theta: &Vector3<T>,
    theta_dot: &Vector3<T>,
    desired: &DesiredSample<T>,
) -> Evaluation<T> {
    evaluate_for(
        config,
        subtask,
        phi,
        theta,
        theta_dot,
        desired,
        Shape {
            adaptive: true,
            ..Shape::of(config, subtask)
        },
    )
}

/// The configuration's structural choices, passed separately so that a caller can make them
/// constants (see `Controller::step`): LLVM then drops every branch on them.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Shape<T> {
    /// Yᵀr is computed (adaptive law) or left at zero (exact-model law).
    pub adaptive: bool,
    /// `config.null_space`.
    pub null_space: NullSpaceLaw,
    /// `subtask.unit_jacobian()`.
    pub unit: Option<UnitSubTask<T>>,
}

impl<T: Real> Shape<T> {
    /// The shape of `config` with `subtask`.
    #[inline(always)]
    pub fn of<S: SubTask<T>>(config: &ControllerConfig<T>, subtask: &S) -> Self {
        Self {
            adaptive: matches!(config.model, ModelKnowledge::Adaptive(_)),
            null_space: config.null_space,
            unit: subtask.unit_jacobian(),
        }
    }
}

/// [`evaluate`] for a given shape (Yᵀr left at zero unless `shape.adaptive`).
#[inline(always)]
pub(crate) fn evaluate_for<T: Real, S: SubTask<T>>(
    config: &ControllerConfig<T>,
    subtask: &S,
    phi: &ParameterVector<T>,
    theta: &Vector3<T>,
    theta_dot: &Vector3<T>,
    desired: &DesiredSample<T>,
    shape: Shape<T>,
) -> Evaluation<T> {
    let Shape {
        adaptive,
        null_space: law,
        unit,
    } = shape;
    let trig = JointTrig::new(theta);
    let kin = Kinematics::new(&config.geometry, &trig, theta_dot);
    let pinv = PseudoInverse::new(&kin, &config.singularity);
    let alpha = Vector2::new(config.gains.alpha[0], config.gains.alpha[1]);

    // (9), (10), and u = ẋ_d + αe with its derivative.
    let e = desired.position - kin.position;
    let e_dot = desired.velocity - kin.jacobian * theta_dot;
    let u = desired.velocity + alpha.component_mul(&e);
    let u_dot = desired.acceleration + alpha.component_mul(&e_dot);
    let pinv_u = pinv.times(&u);
    let d_pinv_u = pinv.rate_times(&kin, &u, &u_dot);

    let ns = null_space_input(
        config, law, unit, subtask, &kin, &pinv, theta, theta_dot, &trig, &pinv_u, &d_pinv_u,
    );

    // (13) with P h = h, and its exact derivative; (14).
    let r_a = pinv_u + ns.h;
    let r_a_dot = d_pinv_u + ns.h_dot;
    let r = r_a - theta_dot;

    // (16), (17)/(34).
    let y = Regressor::new(
        &config.geometry,
        &trig,
        theta_dot,
        &r_a,
        &r_a_dot,
        config.coriolis,
    );
    let k_r = Vector3::new(config.gains.k_r[0], config.gains.k_r[1], config.gains.k_r[2]);
    let mut torque = y.times(phi) + k_r.component_mul(&r) + kin.jacobian.tr_mul(&e);
    if law == NullSpaceLaw::Asymptotic {
        torque += ns.torque_term;
    }

    Evaluation {
        torque,
        regressor_transpose_r: if adaptive {
            y.transpose_times(&r)
        } else {
            ParameterVector::zeros()
        },
        task_error: e,
        filtered_error: r,
        reference_velocity: r_a,
        reference_acceleration: r_a_dot,
        subtask_value: ns.subtask_value,
        manipulability_sq: pinv.manipulability_sq,
        flags: Flags {
            singular: pinv.is_damped(),
            subtask_degenerate: ns.degenerate,
            ..Flags::default()
        },
    }
}

/// h of (23) or of Remark 4, ḣ, and the sub-task torque term.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn null_space_input<T: Real, S: SubTask<T>>(
    config: &ControllerConfig<T>,
    law: NullSpaceLaw,
    unit: Option<UnitSubTask<T>>,
    subtask: &S,
    kin: &Kinematics<T>,
    pinv: &PseudoInverse<T>,
    theta: &Vector3<T>,
    theta_dot: &Vector3<T>,
    trig: &JointTrig<T>,
    pinv_u: &Vector3<T>,
    d_pinv_u: &Vector3<T>,
) -> NullSpaceInput<T> {
    let z = ProductInputs {
        theta,
        theta_dot,
        pinv_u,
        d_pinv_u,
    };
    match (law, unit.map(|u| (u.joint, u.offset))) {
        (NullSpaceLaw::None, _) => NullSpaceInput {
            h: Vector3::zeros(),
            h_dot: Vector3::zeros(),
            subtask_value: T::zero(),
            torque_term: Vector3::zeros(),
            degenerate: false,
        },
        // One copy per joint, so that every selection by the joint is a constant.
        (_, Some((Joint::First, offset))) => {
            unit_null_space(config, law, Joint::First, offset, kin, pinv, &z)
        }
        (_, Some((Joint::Second, offset))) => {
            unit_null_space(config, law, Joint::Second, offset, kin, pinv, &z)
        }
        (_, Some((Joint::Third, offset))) => {
            unit_null_space(config, law, Joint::Third, offset, kin, pinv, &z)
        }
        (_, None) => {
            let st = subtask.evaluate(theta, theta_dot, trig);
            let js = &st.jacobian;
            let products = Products {
                n: pinv.project(kin, js),
                n_dot: pinv.projector_derivative_times(kin, js) + pinv.project(kin, &st.jacobian_dot),
                ys: st.value,
                ys_dot: js.dot(theta_dot),
                js_pinv_u: js.dot(pinv_u),
                js_dot_pinv_u: st.jacobian_dot.dot(pinv_u),
                js_d_pinv_u: js.dot(d_pinv_u),
            };
            let torque_term = js * -st.value;
            finish(config, law, &products, torque_term)
        }
    }
}

/// θ, θ̇, J⁺u and d(J⁺u)/dt, which every sub-task product starts from.
struct ProductInputs<'a, T: Real> {
    theta: &'a Vector3<T>,
    theta_dot: &'a Vector3<T>,
    pinv_u: &'a Vector3<T>,
    d_pinv_u: &'a Vector3<T>,
}

/// n = P J_sᵀ, ṅ, y_s, ẏ_s (20), and J_s J⁺u, J̇_s J⁺u, J_s d(J⁺u)/dt for s and ṡ.
struct Products<T: Real> {
    n: Vector3<T>,
    n_dot: Vector3<T>,
    ys: T,
    ys_dot: T,
    js_pinv_u: T,
    js_dot_pinv_u: T,
    js_d_pinv_u: T,
}

/// The null-space input for y_s = θᵢ − c (J_s = eᵢ, J̇_s = 0): J J_sᵀ is a column of J,
/// ṅ = −d(J⁺ J eᵢ)/dt (see `rate_times`), and every product with J_s is a component.
#[inline(always)]
fn unit_null_space<T: Real>(
    config: &ControllerConfig<T>,
    law: NullSpaceLaw,
    joint: Joint,
    offset: T,
    kin: &Kinematics<T>,
    pinv: &PseudoInverse<T>,
    z: &ProductInputs<'_, T>,
) -> NullSpaceInput<T> {
    let jv = joint.column_of(&kin.jacobian);
    let jv_dot = joint.column_of(&kin.jacobian_dot);
    let ys = joint.of(z.theta) - offset;
    let products = Products {
        n: joint.add_to(&-(pinv.matrix * jv), T::one()),
        n_dot: -pinv.rate_times(kin, &jv, &jv_dot),
        ys,
        ys_dot: joint.of(z.theta_dot),
        js_pinv_u: joint.of(z.pinv_u),
        js_dot_pinv_u: T::zero(),
        js_d_pinv_u: joint.of(z.d_pinv_u),
    };
    finish(config, law, &products, joint.add_to(&Vector3::zeros(), -ys))
}

/// h and ḣ from the products: (23) with its fade-out, or Remark 4's law.
#[inline(always)]
fn finish<T: Real>(
    config: &ControllerConfig<T>,
    law: NullSpaceLaw,
    p: &Products<T>,
    torque_term: Vector3<T>,
) -> NullSpaceInput<T> {
    let (n, n_dot, ys, ys_dot) = (&p.n, &p.n_dot, p.ys, p.ys_dot);
    let nn = n.norm_squared();
    let eps = config.subtask_threshold;
    let degenerate = nn < eps;
    let k_s = config.gains.k_s;
    let (h, h_dot) = match law {
        NullSpaceLaw::Remark4 => (n * (-k_s * ys), (n_dot * ys + n * ys_dot) * (-k_s)),
        _ => {
            // s = k_s y_s + J_s J⁺(ẋ_d + αe); h = −n s / D with D = ‖n‖² (+ a fade-out term
            // δ = ε_s (1 − ‖n‖²/ε_s)² below ε_s, so D ≥ 3ε_s/4 there and h → 0 smoothly).
            let s = k_s * ys + p.js_pinv_u;
            let s_dot = k_s * ys_dot + p.js_dot_pinv_u + p.js_d_pinv_u;
            let nn_dot = T::lit(2.0) * n.dot(n_dot);
            let (d, d_dot) = if degenerate {
                let fade = T::one() - nn / eps;
                (nn + eps * fade * fade, nn_dot * (T::one() - T::lit(2.0) * fade))
            } else {
                (nn, nn_dot)
            };
            let inv_d = T::one() / d;
            let h = n * (-s * inv_d);
            let h_dot = (n_dot * s + n * s_dot) * (-inv_d) - h * (d_dot * inv_d);
            (h, h_dot)
        }
    };
    NullSpaceInput {
        h,
        h_dot,
        subtask_value: ys,
        torque_term,
        degenerate,
    }
}
