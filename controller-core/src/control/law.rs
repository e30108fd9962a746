//! The control laws as pure functions of the state: eqs. (9)–(17), (23), (34)–(35).

use super::config::{ControllerConfig, NullSpaceLaw};
use crate::linalg::pseudo_inverse::PseudoInverse;
use crate::model::kinematics::Kinematics;
use crate::model::params::ParameterVector;
use crate::model::regressor::Regressor;
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use crate::subtask::{Joint, SubTask};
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
    subtask_jacobian: Vector3<T>,
    /// `Some(i)` if J_s = eᵢ (see [`SubTask::unit_jacobian`]).
    unit_jacobian: Option<Joint>,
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
    evaluate_for(config, subtask, phi, theta, theta_dot, desired, true)
}

/// [`evaluate`], with Yᵀr left at zero unless `adaptive` (the exact-model step never uses it).
#[inline(always)]
pub(crate) fn evaluate_for<T: Real, S: SubTask<T>>(
    config: &ControllerConfig<T>,
    subtask: &S,
    phi: &ParameterVector<T>,
    theta: &Vector3<T>,
    theta_dot: &Vector3<T>,
    desired: &DesiredSample<T>,
    adaptive: bool,
) -> Evaluation<T> {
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
        config, subtask, &kin, &pinv, theta, theta_dot, &trig, &pinv_u, &d_pinv_u,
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
    if config.null_space == NullSpaceLaw::Asymptotic {
        torque = match ns.unit_jacobian {
            Some(joint) => joint.add_to(&torque, -ns.subtask_value),
            None => torque - ns.subtask_jacobian * ns.subtask_value,
        };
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

/// h of (23) or of Remark 4, and ḣ, from n = P J_sᵀ (so that ‖J_s P‖² = nᵀn).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn null_space_input<T: Real, S: SubTask<T>>(
    config: &ControllerConfig<T>,
    subtask: &S,
    kin: &Kinematics<T>,
    pinv: &PseudoInverse<T>,
    theta: &Vector3<T>,
    theta_dot: &Vector3<T>,
    trig: &JointTrig<T>,
    pinv_u: &Vector3<T>,
    d_pinv_u: &Vector3<T>,
) -> NullSpaceInput<T> {
    if config.null_space == NullSpaceLaw::None {
        return NullSpaceInput {
            h: Vector3::zeros(),
            h_dot: Vector3::zeros(),
            subtask_value: T::zero(),
            subtask_jacobian: Vector3::zeros(),
            unit_jacobian: None,
            degenerate: false,
        };
    }
    let st = subtask.evaluate(theta, theta_dot, trig);
    let js = &st.jacobian;
    let ys = st.value;
    // n = P J_sᵀ and ṅ; ẏ_s (20); J_s J⁺u, J̇_s J⁺u and J_s d(J⁺u)/dt for s and ṡ below.
    let (n, n_dot, ys_dot, js_pinv_u, js_dot_pinv_u, js_d_pinv_u) = match subtask.unit_jacobian() {
        // J_s = eᵢ, J̇_s = 0: J J_sᵀ is a column of J, Ṗ eᵢ = −d(J⁺ J eᵢ)/dt + J⁺J̇ eᵢ … see
        // `rate_times`; every product with J_s is a component.
        Some(joint) => {
            let jv = joint.column_of(&kin.jacobian);
            let jv_dot = joint.column_of(&kin.jacobian_dot);
            let n = joint.add_to(&-(pinv.matrix * jv), T::one());
            let n_dot = -pinv.rate_times(kin, &jv, &jv_dot);
            (
                n,
                n_dot,
                joint.of(theta_dot),
                joint.of(pinv_u),
                T::zero(),
                joint.of(d_pinv_u),
            )
        }
        None => {
            let n = pinv.project(kin, js);
            let n_dot = pinv.projector_derivative_times(kin, js) + pinv.project(kin, &st.jacobian_dot);
            (
                n,
                n_dot,
                js.dot(theta_dot),
                js.dot(pinv_u),
                st.jacobian_dot.dot(pinv_u),
                js.dot(d_pinv_u),
            )
        }
    };
    let nn = n.norm_squared();
    let eps = config.subtask_threshold;
    let degenerate = nn < eps;
    let k_s = config.gains.k_s;
    let (h, h_dot) = match config.null_space {
        NullSpaceLaw::Remark4 => (n * (-k_s * ys), (n_dot * ys + n * ys_dot) * (-k_s)),
        _ => {
            // s = k_s y_s + J_s J⁺(ẋ_d + αe); h = −n s / D with D = ‖n‖² (+ a fade-out term
            // δ = ε_s (1 − ‖n‖²/ε_s)² below ε_s, so D ≥ 3ε_s/4 there and h → 0 smoothly).
            let s = k_s * ys + js_pinv_u;
            let s_dot = k_s * ys_dot + js_dot_pinv_u + js_d_pinv_u;
            let nn_dot = T::lit(2.0) * n.dot(&n_dot);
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
        subtask_jacobian: *js,
        unit_jacobian: subtask.unit_jacobian(),
        degenerate,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::subtask::{JointTarget, SubTaskValue};
    use crate::trajectory::{Circle, Trajectory};

    /// The same sub-task without the J_s = eᵢ shortcut.
    struct Generic(JointTarget<f64>);

    impl SubTask<f64> for Generic {
        fn evaluate(
            &self,
            theta: &Vector3<f64>,
            theta_dot: &Vector3<f64>,
            trig: &JointTrig<f64>,
        ) -> SubTaskValue<f64> {
            self.0.evaluate(theta, theta_dot, trig)
        }
    }

    #[test]
    fn unit_jacobian_shortcut_equals_the_general_products() {
        let mut config = ControllerConfig::<f64>::paper_adaptive(1e-4);
        let phi = crate::DynamicParameters::paper().to_vector();
        let circle = Circle::paper();
        for law in [NullSpaceLaw::Asymptotic, NullSpaceLaw::Remark4] {
            config.null_space = law;
            for (k, joint) in [Joint::First, Joint::Second, Joint::Third]
                .into_iter()
                .enumerate()
            {
                let fast = JointTarget { joint, target: 0.7 };
                for i in 0..50 {
                    let a = i as f64 * 0.37 + k as f64;
                    let theta =
                        Vector3::new(a.sin(), 0.2 + 1.3 * (1.7 * a).cos().abs(), 0.9 * (0.3 * a).cos());
                    let theta_dot = Vector3::new((2.1 * a).cos(), -(0.7 * a).sin(), 0.4 * a.cos());
                    let d = circle.sample(0.1 * i as f64);
                    let e1 = evaluate(&config, &fast, &phi, &theta, &theta_dot, &d);
                    let e2 = evaluate(&config, &Generic(fast), &phi, &theta, &theta_dot, &d);
                    let scale = 1.0 + e2.torque.amax();
                    assert!(
                        (e1.torque - e2.torque).amax() < 1e-10 * scale,
                        "{law:?} {joint:?} {i}"
                    );
                    assert!((e1.reference_acceleration - e2.reference_acceleration).amax() < 1e-9 * scale);
                    assert!((e1.regressor_transpose_r - e2.regressor_transpose_r).amax() < 1e-9 * scale);
                    assert_eq!(e1.flags, e2.flags);
                }
            }
        }
    }
}
