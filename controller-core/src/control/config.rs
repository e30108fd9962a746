//! Controller configuration, validated once at construction.

use crate::error::ConfigError;
use crate::linalg::pseudo_inverse::SingularityConfig;
use crate::model::dynamics::CoriolisForm;
use crate::model::params::{ArmGeometry, DynamicParameters, ParameterVector};
use crate::scalar::Real;

/// Which null-space input h to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum NullSpaceLaw {
    /// h = 0 and no y_s term in τ (the paper's simulation set 1).
    None,
    /// The paper's law (23) with the −y_s J_sᵀ term of (17)/(34): asymptotic sub-task.
    Asymptotic,
    /// The earlier law of Remark 4, h = −k_s [J_s P]ᵀ y_s, with the torque (18) of Remark 3
    /// (no −y_s J_sᵀ term): ultimately bounded sub-task error. For comparison.
    Remark4,
}

/// Control gains (all diagonal, as in the paper).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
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

/// Box bounds for φ̂ (parameter projection, the standard remedy for drift under noise).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParameterBounds<T: Real> {
    /// Lower bounds, per entry of φ.
    pub lower: ParameterVector<T>,
    /// Upper bounds, per entry of φ.
    pub upper: ParameterVector<T>,
}

/// The adaptive law (35) and its discretisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptationConfig<T: Real> {
    /// Γ = diag(γ₁..γ₁₂).
    pub gamma: ParameterVector<T>,
    /// φ̂(0).
    pub initial_estimate: ParameterVector<T>,
    /// Anti-windup: hold φ̂ on samples where τ was clipped to its limits.
    pub freeze_when_saturated: bool,
    /// Optional projection of φ̂ into a box after every update.
    pub bounds: Option<ParameterBounds<T>>,
}

impl<T: Real> AdaptationConfig<T> {
    /// The paper's Γ for the nine parameters of (46) and γ = 10 for a₁..a₃ (the paper gives
    /// none; see the notes), φ̂(0) = 0, no anti-windup, no projection.
    pub fn paper() -> Self {
        let g = [
            0.1, 0.75, 1.5, 0.035, 1.1, 0.05, 40.0, 30.0, 30.0, 10.0, 10.0, 10.0,
        ];
        Self {
            gamma: ParameterVector::from(g.map(T::lit)),
            initial_estimate: ParameterVector::zeros(),
            freeze_when_saturated: false,
            bounds: None,
        }
    }
}

/// Where Yφ's parameters come from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ModelKnowledge<T: Real> {
    /// Exact-model controller (17): φ known.
    Exact(DynamicParameters<T>),
    /// Adaptive controller (34) with update (35).
    Adaptive(AdaptationConfig<T>),
}

/// Everything the controller needs; one source of truth for every number.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerConfig<T: Real> {
    /// Link lengths and g.
    pub geometry: ArmGeometry<T>,
    /// α, K_r, k_s.
    pub gains: Gains<T>,
    /// Exact or adaptive.
    pub model: ModelKnowledge<T>,
    /// Which h.
    pub null_space: NullSpaceLaw,
    /// Which C in the regressor.
    pub coriolis: CoriolisForm,
    /// Damped least squares near kinematic singularities.
    pub singularity: SingularityConfig<T>,
    /// ε_s: below ‖J_s P‖² = ε_s the null-space input (23) fades out (condition 24).
    pub subtask_threshold: T,
    /// |τᵢ| limits in N·m; τ is clipped to them and the step says so.
    pub torque_limit: [T; 3],
    /// Sample period T_s of `step` in s (used by the discrete update of φ̂).
    pub sample_period: T,
    /// Steps with |θᵢ| above this (rad) are rejected (keeps f32 trigonometry exact).
    pub max_abs_joint_angle: T,
    /// Steps with |θ̇ᵢ| above this (rad/s) are rejected.
    pub max_joint_velocity: T,
    /// Steps with ‖x_d‖ above this (m) are rejected.
    pub max_desired_position: T,
    /// Steps with ‖ẋ_d‖ above this (m/s) are rejected.
    pub max_desired_velocity: T,
    /// Steps with ‖ẍ_d‖ above this (m/s²) are rejected.
    pub max_desired_acceleration: T,
}

impl<T: Real> ControllerConfig<T> {
    /// The paper's adaptive controller with its sub-task law (Section V, set 2), at the given
    /// sample period; torque limits 100 N·m.
    pub fn paper_adaptive(sample_period: T) -> Self {
        Self {
            geometry: ArmGeometry::paper(),
            gains: Gains::paper(),
            model: ModelKnowledge::Adaptive(AdaptationConfig::paper()),
            null_space: NullSpaceLaw::Asymptotic,
            coriolis: CoriolisForm::Christoffel,
            singularity: SingularityConfig::default(),
            subtask_threshold: T::lit(1e-3),
            torque_limit: [T::lit(100.0); 3],
            sample_period,
            max_abs_joint_angle: T::lit(1000.0),
            max_joint_velocity: T::lit(100.0),
            max_desired_position: T::lit(10.0),
            max_desired_velocity: T::lit(10.0),
            max_desired_acceleration: T::lit(1000.0),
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
        positive(self.max_joint_velocity, "max_joint_velocity")?;
        positive(self.max_desired_position, "max_desired_position")?;
        positive(self.max_desired_velocity, "max_desired_velocity")?;
        positive(self.max_desired_acceleration, "max_desired_acceleration")?;
        positive(self.max_abs_joint_angle, "max_abs_joint_angle")?;
        if self.max_abs_joint_angle.to_f64() > crate::scalar::SIN_COS_F32_RANGE as f64 {
            return Err(ConfigError::Inconsistent("max_abs_joint_angle"));
        }
        match &self.model {
            ModelKnowledge::Exact(p) => {
                let all = p.to_vector();
                if !all.iter().all(|v| v.finite()) {
                    return Err(ConfigError::NotFinite("model.parameters"));
                }
            }
            ModelKnowledge::Adaptive(a) => {
                for g in a.gamma.iter() {
                    positive(*g, "model.gamma")?;
                }
                if !a.initial_estimate.iter().all(|v| v.finite()) {
                    return Err(ConfigError::NotFinite("model.initial_estimate"));
                }
                if let Some(b) = &a.bounds {
                    for ((lo, hi), x) in b.lower.iter().zip(b.upper.iter()).zip(a.initial_estimate.iter()) {
                        if !(lo.finite() && hi.finite()) {
                            return Err(ConfigError::NotFinite("model.bounds"));
                        }
                        if lo > hi {
                            return Err(ConfigError::Inconsistent("model.bounds"));
                        }
                        if x < lo || x > hi {
                            return Err(ConfigError::Inconsistent("model.initial_estimate"));
                        }
                    }
                }
            }
        }
        Ok(())
    }
}
