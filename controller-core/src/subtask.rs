//! Sub-tasks y_s(θ) for the redundant degree of freedom (eqs. 20–21), behind a trait.

use crate::error::ConfigError;
pub use crate::joint::Joint;
use crate::joint::JointSelector;
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use nalgebra::Vector3;

/// y_s, J_s = ∂y_s/∂θ (eq. 21, stored as a column) and dJ_s/dt at one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SubTaskValue<T: Real> {
    /// y_s(θ), the scalar the null-space controller drives to zero.
    pub value: T,
    /// J_sᵀ (3×1).
    pub jacobian: Vector3<T>,
    /// (dJ_s/dt)ᵀ along θ̇.
    pub jacobian_dot: Vector3<T>,
}

/// A sub-task function of the joint angles only (Section IV).
pub trait SubTask<T: Real> {
    /// y_s, J_s and J̇_s at (θ, θ̇); `trig` holds the sines and cosines of θ.
    fn evaluate(&self, theta: &Vector3<T>, theta_dot: &Vector3<T>, trig: &JointTrig<T>) -> SubTaskValue<T>;

    /// `Some` if y_s = θ_joint − offset, i.e. J_s = e_joint and J̇_s = 0 at every state: the
    /// law then uses columns of J and J̇ instead of products with J_s and J̇_s.
    #[inline(always)]
    fn unit_jacobian(&self) -> Option<UnitSubTask<T>> {
        None
    }

    /// Checks the sub-task's settings (finite targets, ordered bands); the error names the
    /// field.
    fn validate(&self) -> Result<(), ConfigError> {
        Ok(())
    }
}

/// A sub-task y_s = θ_joint − offset (see [`SubTask::unit_jacobian`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct UnitSubTask<T> {
    /// The joint whose angle y_s is.
    pub joint: Joint,
    /// y_s = θ_joint − offset, rad.
    pub offset: T,
}

/// y_s = θᵢ − θᵢ* (the paper's sub-task (49) is `JointTarget { joint: Joint::Second, target:
/// 1.0 }`).
///
/// The joint is a value (`J = Joint`, chosen at run time) or a type
/// (`J = joint::Second`, chosen at compile time, so that the law's every selection of the
/// joint's column is a constant): `JointTarget { joint: joint::Second, target: 1.0 }`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct JointTarget<T, J = Joint> {
    /// Which joint.
    pub joint: J,
    /// θᵢ* in rad.
    pub target: T,
}

impl<T: Real, J: JointSelector> SubTask<T> for JointTarget<T, J> {
    fn evaluate(&self, theta: &Vector3<T>, _: &Vector3<T>, _: &JointTrig<T>) -> SubTaskValue<T> {
        let joint = self.joint.joint();
        SubTaskValue {
            value: joint.of(theta) - self.target,
            jacobian: joint.unit(),
            jacobian_dot: Vector3::zeros(),
        }
    }

    #[inline(always)]
    fn unit_jacobian(&self) -> Option<UnitSubTask<T>> {
        Some(UnitSubTask {
            joint: self.joint.joint(),
            offset: self.target,
        })
    }

    fn validate(&self) -> Result<(), ConfigError> {
        if self.target.finite() {
            Ok(())
        } else {
            Err(ConfigError::NotFinite("subtask.target"))
        }
    }
}

/// y_s = θ₁+θ₂+θ₃ − φ*: keep the tool (or camera) at a fixed orientation φ* in the plane.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct ToolOrientation<T> {
    /// φ* in rad, measured from +X toward +Z.
    pub target: T,
}

impl<T: Real> SubTask<T> for ToolOrientation<T> {
    fn evaluate(&self, theta: &Vector3<T>, _: &Vector3<T>, _: &JointTrig<T>) -> SubTaskValue<T> {
        SubTaskValue {
            value: theta.x + theta.y + theta.z - self.target,
            jacobian: Vector3::repeat(T::one()),
            jacobian_dot: Vector3::zeros(),
        }
    }

    fn validate(&self) -> Result<(), ConfigError> {
        if self.target.finite() {
            Ok(())
        } else {
            Err(ConfigError::NotFinite("subtask.target"))
        }
    }
}

/// Stay inside a safe band of every joint, away from its limits:
/// y_s = Σᵢ dᵢ², dᵢ = the distance of θᵢ outside [lowerᵢ, upperᵢ] (0 inside).
///
/// y_s = 0 exactly when all joints are inside their bands; J_s is continuous, J̇_s bounded.
/// Inside the band J_s = 0, so the null-space input fades out by itself (see `control`).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct JointLimitBand<T> {
    /// Lower edges of the safe band in rad.
    pub lower: [T; 3],
    /// Upper edges of the safe band in rad.
    pub upper: [T; 3],
}

impl<T: Real> SubTask<T> for JointLimitBand<T> {
    fn evaluate(&self, theta: &Vector3<T>, theta_dot: &Vector3<T>, _: &JointTrig<T>) -> SubTaskValue<T> {
        let two = T::lit(2.0);
        let mut value = T::zero();
        let mut jacobian = Vector3::zeros();
        let mut jacobian_dot = Vector3::zeros();
        let joints = [Joint::First, Joint::Second, Joint::Third];
        for ((joint, lo), hi) in joints.into_iter().zip(self.lower).zip(self.upper) {
            let q = joint.of(theta);
            let outside = if q > hi {
                q - hi
            } else if q < lo {
                q - lo
            } else {
                continue;
            };
            value += outside * outside;
            jacobian += joint.unit::<T>() * (two * outside);
            jacobian_dot += joint.unit::<T>() * (two * joint.of(theta_dot));
        }
        SubTaskValue {
            value,
            jacobian,
            jacobian_dot,
        }
    }

    /// Every edge finite, and lower ≤ upper on every joint.
    fn validate(&self) -> Result<(), ConfigError> {
        if !self.lower.iter().all(|v| v.finite()) {
            return Err(ConfigError::NotFinite("subtask.lower"));
        }
        if !self.upper.iter().all(|v| v.finite()) {
            return Err(ConfigError::NotFinite("subtask.upper"));
        }
        if self.lower.iter().zip(self.upper.iter()).any(|(lo, hi)| lo > hi) {
            return Err(ConfigError::Inconsistent("subtask.lower"));
        }
        Ok(())
    }
}

/// Any of the shipped sub-tasks, chosen at run time (scenario files, firmware config).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum AnySubTask<T> {
    /// See [`JointTarget`].
    JointTarget(JointTarget<T>),
    /// See [`ToolOrientation`].
    ToolOrientation(ToolOrientation<T>),
    /// See [`JointLimitBand`].
    JointLimitBand(JointLimitBand<T>),
}

impl<T: Real> SubTask<T> for AnySubTask<T> {
    #[inline(always)]
    fn evaluate(&self, theta: &Vector3<T>, theta_dot: &Vector3<T>, trig: &JointTrig<T>) -> SubTaskValue<T> {
        match self {
            AnySubTask::JointTarget(s) => s.evaluate(theta, theta_dot, trig),
            AnySubTask::ToolOrientation(s) => s.evaluate(theta, theta_dot, trig),
            AnySubTask::JointLimitBand(s) => s.evaluate(theta, theta_dot, trig),
        }
    }

    #[inline(always)]
    fn unit_jacobian(&self) -> Option<UnitSubTask<T>> {
        match self {
            AnySubTask::JointTarget(s) => s.unit_jacobian(),
            AnySubTask::ToolOrientation(s) => s.unit_jacobian(),
            AnySubTask::JointLimitBand(s) => s.unit_jacobian(),
        }
    }

    fn validate(&self) -> Result<(), ConfigError> {
        match self {
            AnySubTask::JointTarget(s) => s.validate(),
            AnySubTask::ToolOrientation(s) => s.validate(),
            AnySubTask::JointLimitBand(s) => s.validate(),
        }
    }
}
