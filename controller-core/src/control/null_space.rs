//! The reference velocity r_a of (13) with its null-space input h, and its exact time
//! derivative ṙ_a: the second type parameter of [`crate::Controller`].
//!
//! | type | h | sub-task term of τ |
//! |---|---|---|
//! | [`NoSubTask`] | 0 (the paper's set 1) | none |
//! | [`Asymptotic`] | (23): −P J_sᵀ [k_s y_s + J_s J⁺u] / ‖J_s P‖² | −y_s J_sᵀ of (17)/(34) |
//! | [`Remark4`] | Remark 4: −k_s [J_s P]ᵀ y_s | none (torque 18) |
//!
//! # r_a of law (23) from the augmented Jacobian
//!
//! With u = ẋ_d + αe, law (23) makes r_a = J⁺u + h satisfy two linear conditions exactly:
//! J r_a = u (because J P = 0) and J_s r_a = −k_s y_s (because J_s P J_sᵀ = ‖J_s P‖², P being
//! symmetric and idempotent). Wherever Remark 1 (JJᵀ invertible) and condition (24)
//! (‖J_s P‖ > 0) hold, the 3×3 augmented Jacobian A = [J; J_s] is invertible — its
//! determinant is c·J_sᵀ with c = J₁ × J₂ the cross product of J's rows, which spans J's null
//! space, and ‖J_s P‖² = (c·J_sᵀ)²/‖c‖² — so r_a is the unique solution of
//!
//! A r_a = b,  b = [u; −k_s y_s],
//!
//! the same law, not an approximation. Differentiating along the motion, Ȧ r_a + A ṙ_a = ḃ,
//! so ṙ_a = A⁻¹(ḃ − Ȧ r_a) with ḃ = [u̇; −k_s J_s θ̇] (20): it needs ẍ_d and θ̇, never θ̈, and
//! reuses A⁻¹ = [J₂ × J_sᵀ, J_sᵀ × J₁, c] / (c·J_sᵀ). For J_s = eᵢ (y_s = θᵢ − θᵢ*) the third
//! row fixes r_a,ᵢ = −k_s y_s and the rest is one 2×2 solve with the other two columns of J.
//! And h = P r_a = c (c·r_a)/‖c‖², because P J⁺ = 0.
//!
//! Where the paper's assumptions fail — det(JJᵀ) below its threshold (damped least squares)
//! or ‖J_s P‖² below ε_s (h fades out) — the law takes the pseudo-inverse path, out of line.
//! Both damping terms vanish at their thresholds, so τ is continuous across the switch.

use super::law::LawParameters;
use crate::error::ConfigError;
use crate::joint::Joint;
use crate::linalg::pseudo_inverse::PseudoInverse;
use crate::model::kinematics::Kinematics;
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use crate::subtask::{SubTask, UnitSubTask};
use nalgebra::{Vector2, Vector3};

/// What every null-space law starts from.
#[derive(Clone, Copy, Debug)]
pub struct ReferenceInput<'a, T: Real> {
    /// x, J and J̇ at (θ, θ̇).
    pub kinematics: &'a Kinematics<T>,
    /// Sines and cosines of θ.
    pub trig: &'a JointTrig<T>,
    /// θ, rad.
    pub theta: &'a Vector3<T>,
    /// θ̇, rad/s.
    pub theta_dot: &'a Vector3<T>,
    /// u = ẋ_d + αe: J r_a = u (11).
    pub task_velocity: Vector2<T>,
    /// u̇ = ẍ_d + αė.
    pub task_velocity_rate: Vector2<T>,
}

/// The sub-task term −y_s J_sᵀ of the torque (17)/(34), kept in the shape it has so that a
/// unit J_s adds one number rather than a vector with two zeros.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SubTaskTorque<T> {
    /// No term (no sub-task, or Remark 4's torque 18).
    None,
    /// `value` on one joint (J_s = eᵢ).
    Unit {
        /// The joint.
        joint: Joint,
        /// −y_s.
        value: T,
    },
    /// −y_s J_sᵀ.
    General(Vector3<T>),
}

impl<T: Real> SubTaskTorque<T> {
    /// τ with the term added.
    #[inline(always)]
    pub fn added_to(self, torque: Vector3<T>) -> Vector3<T> {
        match self {
            SubTaskTorque::None => torque,
            SubTaskTorque::Unit { joint, value } => joint.add_to(&torque, value),
            SubTaskTorque::General(term) => torque + term,
        }
    }

    /// The term as a vector.
    pub fn vector(self) -> Vector3<T> {
        self.added_to(Vector3::zeros())
    }
}

/// r_a, ṙ_a and what else the null-space law saw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference<T: Real> {
    /// r_a (13), rad/s.
    pub velocity: Vector3<T>,
    /// ṙ_a, the exact time derivative of r_a along the motion, rad/s².
    pub acceleration: Vector3<T>,
    /// h, the null-space input (P h = h), rad/s.
    pub null_space_input: Vector3<T>,
    /// y_s (0 without a sub-task).
    pub subtask_value: T,
    /// −y_s J_sᵀ, the sub-task term of the torque.
    pub subtask_torque: SubTaskTorque<T>,
    /// det(JJᵀ), m⁴.
    pub manipulability_sq: T,
    /// Damped least squares in use (Remark 1 violated).
    pub singular: bool,
    /// h faded out (condition 24 violated).
    pub subtask_degenerate: bool,
}

/// A null-space law: how r_a is chosen among the joint velocities with J r_a = u.
pub trait NullSpace<T: Real> {
    /// Checks the sub-task's own settings; the error names the field.
    fn validate(&self) -> Result<(), ConfigError>;

    /// r_a, ṙ_a, h and y_s at one state.
    fn reference(&self, law: &LawParameters<T>, input: &ReferenceInput<'_, T>) -> Reference<T>;
}

/// h = 0 and no sub-task term: the paper's simulation set 1.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct NoSubTask;

/// The paper's law (23) for the sub-task `S`, with the −y_s J_sᵀ term of (17)/(34):
/// asymptotic convergence of y_s.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Asymptotic<S>(pub S);

/// Law (23) evaluated by its definition r_a = J⁺u + h through the (damped) pseudo-inverse at
/// every state: the same law as [`Asymptotic`], in the form the augmented solve is checked
/// against. Slower; for reference and comparison.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AsymptoticByDefinition<S>(pub S);

/// Remark 4's earlier law h = −k_s [J_s P]ᵀ y_s with the torque (18) of Remark 3 (no −y_s J_sᵀ
/// term): ultimately bounded sub-task error. For comparison.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Remark4<S>(pub S);

impl<T: Real> NullSpace<T> for NoSubTask {
    fn validate(&self) -> Result<(), ConfigError> {
        Ok(())
    }

    /// r_a = J⁺u, ṙ_a = d(J⁺u)/dt.
    #[inline(always)]
    fn reference(&self, law: &LawParameters<T>, input: &ReferenceInput<'_, T>) -> Reference<T> {
        let pinv = PseudoInverse::new(input.kinematics, &law.singularity);
        Reference {
            velocity: pinv.times(&input.task_velocity),
            acceleration: pinv.rate_times(input.kinematics, &input.task_velocity, &input.task_velocity_rate),
            null_space_input: Vector3::zeros(),
            subtask_value: T::zero(),
            subtask_torque: SubTaskTorque::None,
            manipulability_sq: pinv.manipulability_sq,
            singular: pinv.is_damped(),
            subtask_degenerate: false,
        }
    }
}

impl<T: Real, S: SubTask<T>> NullSpace<T> for Asymptotic<S> {
    fn validate(&self) -> Result<(), ConfigError> {
        self.0.validate()
    }

    /// The augmented-Jacobian solve where the paper's assumptions hold, else the
    /// pseudo-inverse path with damping and fade-out.
    #[inline(always)]
    fn reference(&self, law: &LawParameters<T>, input: &ReferenceInput<'_, T>) -> Reference<T> {
        let kin = input.kinematics;
        let null_vector = null_vector(kin);
        let manipulability_sq = null_vector.norm_squared();
        let regular = |det_a: T| {
            manipulability_sq >= law.singularity.det_threshold
                && det_a * det_a >= law.subtask_threshold * manipulability_sq
        };
        if let Some(unit) = self.0.unit_jacobian() {
            if regular(unit.joint.of(&null_vector)) {
                return unit_augmented(law, input, unit, &null_vector, manipulability_sq);
            }
        } else {
            let value = self.0.evaluate(input.theta, input.theta_dot, input.trig);
            if regular(null_vector.dot(&value.jacobian)) {
                return general_augmented(law, input, &value, &null_vector, manipulability_sq);
            }
        }
        pseudo_inverse_reference(law, input, &self.0, Law::Asymptotic)
    }
}

impl<T: Real, S: SubTask<T>> NullSpace<T> for AsymptoticByDefinition<S> {
    fn validate(&self) -> Result<(), ConfigError> {
        self.0.validate()
    }

    fn reference(&self, law: &LawParameters<T>, input: &ReferenceInput<'_, T>) -> Reference<T> {
        pseudo_inverse_reference(law, input, &self.0, Law::Asymptotic)
    }
}

impl<T: Real, S: SubTask<T>> NullSpace<T> for Remark4<S> {
    fn validate(&self) -> Result<(), ConfigError> {
        self.0.validate()
    }

    fn reference(&self, law: &LawParameters<T>, input: &ReferenceInput<'_, T>) -> Reference<T> {
        pseudo_inverse_reference(law, input, &self.0, Law::Remark4)
    }
}

/// c = J₁ × J₂ (the rows of J): it spans J's null space, and ‖c‖² = det(JJᵀ) (Lagrange's
/// identity).
#[inline(always)]
fn null_vector<T: Real>(kin: &Kinematics<T>) -> Vector3<T> {
    let j = &kin.jacobian;
    Vector3::new(
        j.m12 * j.m23 - j.m13 * j.m22,
        j.m13 * j.m21 - j.m11 * j.m23,
        j.m11 * j.m22 - j.m12 * j.m21,
    )
}

/// h = P r_a = c (c·r_a)/‖c‖² (P J⁺ = 0, and P = ccᵀ/‖c‖² for a 2×3 J of full rank).
#[inline(always)]
fn null_space_part<T: Real>(
    null_vector: &Vector3<T>,
    manipulability_sq: T,
    velocity: &Vector3<T>,
) -> Vector3<T> {
    null_vector * (null_vector.dot(velocity) / manipulability_sq)
}

/// r_a and ṙ_a from A r_a = b for J_s = eᵢ: r_a,ᵢ = −k_s y_s, and the other two components
/// solve J_{pq} (r_p, r_q) = u − Jᵢ r_a,ᵢ with the other two columns of J (det = ±cᵢ ≠ 0).
#[inline(always)]
fn unit_augmented<T: Real>(
    law: &LawParameters<T>,
    input: &ReferenceInput<'_, T>,
    unit: UnitSubTask<T>,
    null_vector: &Vector3<T>,
    manipulability_sq: T,
) -> Reference<T> {
    let kin = input.kinematics;
    let joint = unit.joint;
    let (p, q) = joint.others();
    let column = |j: Joint| j.column_of(&kin.jacobian);
    let (ji, jp, jq) = (column(joint), column(p), column(q));
    let inverse_det = T::one() / (jp.x * jq.y - jp.y * jq.x);
    let solve = |b: Vector2<T>| {
        (
            (jq.y * b.x - jq.x * b.y) * inverse_det,
            (jp.x * b.y - jp.y * b.x) * inverse_det,
        )
    };
    let subtask_value = joint.of(input.theta) - unit.offset;
    // Third row of A r_a = b: J_s r_a = −k_s y_s.
    let along = -law.k_s * subtask_value;
    let velocity = joint.assemble(along, solve(input.task_velocity - ji * along));
    // Third row of A ṙ_a = ḃ − Ȧ r_a: ṙ_a,ᵢ = −k_s ẏ_s with ẏ_s = θ̇ᵢ (20), J̇_s = 0.
    let along_rate = -law.k_s * joint.of(input.theta_dot);
    let rhs = input.task_velocity_rate - kin.jacobian_dot * velocity - ji * along_rate;
    let acceleration = joint.assemble(along_rate, solve(rhs));
    Reference {
        velocity,
        acceleration,
        null_space_input: null_space_part(null_vector, manipulability_sq, &velocity),
        subtask_value,
        subtask_torque: SubTaskTorque::Unit {
            joint,
            value: -subtask_value,
        },
        manipulability_sq,
        singular: false,
        subtask_degenerate: false,
    }
}

/// r_a and ṙ_a from A r_a = b for any J_s: A⁻¹ = [J₂ × J_sᵀ, J_sᵀ × J₁, c] / (c·J_sᵀ).
#[inline(always)]
fn general_augmented<T: Real>(
    law: &LawParameters<T>,
    input: &ReferenceInput<'_, T>,
    subtask: &crate::subtask::SubTaskValue<T>,
    null_vector: &Vector3<T>,
    manipulability_sq: T,
) -> Reference<T> {
    let kin = input.kinematics;
    let j = &kin.jacobian;
    let row1 = Vector3::new(j.m11, j.m12, j.m13);
    let row2 = Vector3::new(j.m21, j.m22, j.m23);
    let js = &subtask.jacobian;
    let first = row2.cross(js);
    let second = js.cross(&row1);
    let inverse_det = T::one() / null_vector.dot(js);
    let apply_inverse = |b: &Vector3<T>| (first * b.x + second * b.y + null_vector * b.z) * inverse_det;
    let u = &input.task_velocity;
    let velocity = apply_inverse(&Vector3::new(u.x, u.y, -law.k_s * subtask.value));
    // ḃ − Ȧ r_a with ẏ_s = J_s θ̇ (20).
    let task_rate = input.task_velocity_rate - kin.jacobian_dot * velocity;
    let subtask_rate = -law.k_s * js.dot(input.theta_dot) - subtask.jacobian_dot.dot(&velocity);
    let acceleration = apply_inverse(&Vector3::new(task_rate.x, task_rate.y, subtask_rate));
    Reference {
        velocity,
        acceleration,
        null_space_input: null_space_part(null_vector, manipulability_sq, &velocity),
        subtask_value: subtask.value,
        subtask_torque: SubTaskTorque::General(js * -subtask.value),
        manipulability_sq,
        singular: false,
        subtask_degenerate: false,
    }
}

/// Which law the pseudo-inverse path evaluates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Law {
    Asymptotic,
    Remark4,
}

/// n = P J_sᵀ, ṅ, y_s, ẏ_s (20), and J_s J⁺u, J̇_s J⁺u + J_s d(J⁺u)/dt: what h and ḣ are
/// made of.
struct Products<T: Real> {
    n: Vector3<T>,
    n_dot: Vector3<T>,
    ys: T,
    ys_dot: T,
    js_pinv_u: T,
    js_pinv_u_rate: T,
    torque: SubTaskTorque<T>,
}

/// r_a = J⁺u + h with J⁺ (damped near singularities) and h from n = P J_sᵀ: law (23) with its
/// fade-out below ε_s, or Remark 4's. Out of line: the regular region never comes here for
/// law (23).
#[inline(always)]
fn pseudo_inverse_reference<T: Real, S: SubTask<T>>(
    law: &LawParameters<T>,
    input: &ReferenceInput<'_, T>,
    subtask: &S,
    which: Law,
) -> Reference<T> {
    let kin = input.kinematics;
    let pinv = PseudoInverse::new(kin, &law.singularity);
    let u = &input.task_velocity;
    let pinv_u = pinv.times(u);
    let pinv_u_rate = pinv.rate_times(kin, u, &input.task_velocity_rate);
    let p = match subtask.unit_jacobian() {
        // J_s = eᵢ, J̇_s = 0: J J_sᵀ is a column of J, ṅ = −d(J⁺ J eᵢ)/dt (see `rate_times`),
        // and every product with J_s is a component.
        Some(UnitSubTask { joint, offset }) => {
            let ys = joint.of(input.theta) - offset;
            Products {
                n: joint.add_to(&-(pinv.matrix * joint.column_of(&kin.jacobian)), T::one()),
                n_dot: -pinv.rate_times(
                    kin,
                    &joint.column_of(&kin.jacobian),
                    &joint.column_of(&kin.jacobian_dot),
                ),
                ys,
                ys_dot: joint.of(input.theta_dot),
                js_pinv_u: joint.of(&pinv_u),
                js_pinv_u_rate: joint.of(&pinv_u_rate),
                torque: SubTaskTorque::Unit { joint, value: -ys },
            }
        }
        None => {
            let st = subtask.evaluate(input.theta, input.theta_dot, input.trig);
            let js = &st.jacobian;
            Products {
                n: pinv.project(kin, js),
                n_dot: pinv.projector_derivative_times(kin, js) + pinv.project(kin, &st.jacobian_dot),
                ys: st.value,
                ys_dot: js.dot(input.theta_dot),
                js_pinv_u: js.dot(&pinv_u),
                js_pinv_u_rate: st.jacobian_dot.dot(&pinv_u) + js.dot(&pinv_u_rate),
                torque: SubTaskTorque::General(js * -st.value),
            }
        }
    };
    let (n, n_dot, ys, ys_dot) = (&p.n, &p.n_dot, p.ys, p.ys_dot);
    let nn = n.norm_squared();
    let eps = law.subtask_threshold;
    let degenerate = nn < eps;
    let k_s = law.k_s;
    let (h, h_dot) = match which {
        Law::Remark4 => (n * (-k_s * ys), (n_dot * ys + n * ys_dot) * (-k_s)),
        Law::Asymptotic => {
            // s = k_s y_s + J_s J⁺u; h = −n s / D with D = ‖n‖² (+ a fade-out term
            // δ = ε_s (1 − ‖n‖²/ε_s)² below ε_s, so D ≥ 3ε_s/4 there and h → 0 smoothly).
            let s = k_s * ys + p.js_pinv_u;
            let s_dot = k_s * ys_dot + p.js_pinv_u_rate;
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
    Reference {
        velocity: pinv_u + h,
        acceleration: pinv_u_rate + h_dot,
        null_space_input: h,
        subtask_value: ys,
        subtask_torque: match which {
            Law::Asymptotic => p.torque,
            Law::Remark4 => SubTaskTorque::None,
        },
        manipulability_sq: pinv.manipulability_sq,
        singular: pinv.is_damped(),
        subtask_degenerate: degenerate,
    }
}
