//! The controller's numbers (gains, geometry, limits), validated once at construction.
//!
//! The structural choices — known or adapted parameters, which null-space law, which sub-task —
//! are not numbers: they are the type parameters of [`crate::Controller`] (see
//! [`crate::control::adaptation`] and [`crate::control::null_space`]). Only at the boundary
//! where a file or a user picks them at run time do they become values
//! ([`crate::control::any::ControllerSpec`]).

use crate::error::ConfigError;
use crate::linalg::pseudo_inverse::SingularityConfig;
use crate::model::dynamics::CoriolisForm;
use crate::model::params::ArmGeometry;
use crate::scalar::Real;

/// Control gains (all diagonal, as in the paper).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Gains<T> {
    /// α = diag(α₁, α₂) of eq. (11), 1/s.
    pub alpha: [T; 2],
    /// K_r = diag of eq. (17), N·m·s/rad.
    pub k_r: [T; 3],
    /// k_s of eq. (23), 1/s.
    pub k_s: T,
}

impl<T: Real> Gains<T> {
    /// α = 10 I₂, K_r = 20 I₃, k_s = 5 (Section V).
    pub fn paper() -> Self {
        Self {
            alpha: [T::lit(10.0); 2],
            k_r: [T::lit(20.0); 3],
            k_s: T::lit(5.0),
        }
    }
}

/// The ranges a step's inputs must lie in; anything outside, or non-finite, is rejected.
///
/// Every limit may be any finite positive number, `T::MAX` ("effectively none") included:
/// the checks compare v/L against 1, so no square of a limit can overflow or underflow.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct InputLimits<T> {
    /// |θᵢ| ≤ this, rad (at most [`crate::scalar::SIN_COS_F32_RANGE`], where the f32
    /// trigonometry keeps its accuracy).
    pub joint_angle: T,
    /// |θ̇ᵢ| ≤ this, rad/s.
    pub joint_velocity: T,
    /// ‖x_d‖ ≤ this, m.
    pub desired_position: T,
    /// ‖ẋ_d‖ ≤ this, m/s.
    pub desired_velocity: T,
    /// ‖ẍ_d‖ ≤ this, m/s².
    pub desired_acceleration: T,
}

impl<T: Real> Default for InputLimits<T> {
    /// |θᵢ| ≤ 1000 rad, |θ̇ᵢ| ≤ 100 rad/s, ‖x_d‖ ≤ 10 m, ‖ẋ_d‖ ≤ 10 m/s, ‖ẍ_d‖ ≤ 1000 m/s².
    fn default() -> Self {
        Self {
            joint_angle: T::lit(1000.0),
            joint_velocity: T::lit(100.0),
            desired_position: T::lit(10.0),
            desired_velocity: T::lit(10.0),
            desired_acceleration: T::lit(1000.0),
        }
    }
}

/// Every number the control law needs; one source of truth for each.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct ControllerConfig<T> {
    /// Link lengths and g.
    pub geometry: ArmGeometry<T>,
    /// α, K_r, k_s.
    pub gains: Gains<T>,
    /// Which C in the regressor (16).
    #[cfg_attr(feature = "serde", serde(default))]
    pub coriolis: CoriolisForm,
    /// Damped least squares near kinematic singularities (Remark 1), relative to the reach.
    pub singularity: SingularityConfig<T>,
    /// ε_s: below ‖J_s P‖² = ε_s the null-space input (23) fades out (condition 24).
    pub subtask_threshold: T,
    /// |τᵢ| limits in N·m; τ is clipped to them and the step says so.
    pub torque_limit: [T; 3],
    /// Sample period T_s of `step` in s (used by the discrete update of φ̂).
    pub sample_period: T,
    /// Input ranges of a step.
    pub limits: InputLimits<T>,
}

impl<T: Real> ControllerConfig<T> {
    /// The paper's numbers (Section V) at the given sample period: its arm, α = 10, K_r = 20,
    /// k_s = 5, Christoffel C, torque limits 100 N·m, default singularity handling and ranges.
    pub fn paper(sample_period: T) -> Self {
        Self {
            geometry: ArmGeometry::paper(),
            gains: Gains::paper(),
            coriolis: CoriolisForm::Christoffel,
            singularity: SingularityConfig::default(),
            subtask_threshold: T::lit(1e-3),
            torque_limit: [T::lit(100.0); 3],
            sample_period,
            limits: InputLimits::default(),
        }
    }

    /// Checks every field once; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.geometry.validate()?;
        let positive = |v: T, name: &'static str| {
            if v.finite() && v > T::zero() {
                Ok(())
            } else {
                Err(ConfigError::NotPositive(name))
            }
        };
        for a in self.gains.alpha {
            positive(a, "gains.alpha")?;
        }
        for k in self.gains.k_r {
            positive(k, "gains.k_r")?;
        }
        positive(self.gains.k_s, "gains.k_s")?;
        positive(self.singularity.det_threshold, "singularity.det_threshold")?;
        positive(self.singularity.max_damping, "singularity.max_damping")?;
        positive(self.subtask_threshold, "subtask_threshold")?;
        for t in self.torque_limit {
            positive(t, "torque_limit")?;
        }
        positive(self.sample_period, "sample_period")?;
        let l = &self.limits;
        positive(l.joint_angle, "limits.joint_angle")?;
        positive(l.joint_velocity, "limits.joint_velocity")?;
        positive(l.desired_position, "limits.desired_position")?;
        positive(l.desired_velocity, "limits.desired_velocity")?;
        positive(l.desired_acceleration, "limits.desired_acceleration")?;
        if l.joint_angle.to_f64() > crate::scalar::SIN_COS_F32_RANGE as f64 {
            return Err(ConfigError::Inconsistent("limits.joint_angle"));
        }
        Ok(())
    }
}
