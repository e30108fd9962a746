//! The stateful controller: one `step` per servo tick (inputs validated, state kept).

use super::config::{ControllerConfig, ModelKnowledge, NullSpaceLaw};
use super::law::{evaluate_for, Evaluation, Flags, Shape};
use crate::error::{ConfigError, Input, StepError};
use crate::model::params::{ParameterVector, PARAMETER_COUNT};
use crate::scalar::{all_finite, Real};
use crate::subtask::SubTask;
use crate::trajectory::{DesiredSample, Trajectory};
use nalgebra::{Vector2, Vector3};

/// What a step returns: the torque to apply and what the law saw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutput<T: Real> {
    /// τ, clipped to the torque limits, N·m.
    pub torque: Vector3<T>,
    /// e = x_d − x, m.
    pub task_error: Vector2<T>,
    /// r, rad/s.
    pub filtered_error: Vector3<T>,
    /// y_s (0 without a sub-task).
    pub subtask_value: T,
    /// det(JJᵀ), m⁴.
    pub manipulability_sq: T,
    /// Singularity, degeneracy, saturation and adaptation flags.
    pub flags: Flags,
}

/// The exact-model (17) or adaptive (34)–(35) task-space controller with null-space input.
#[derive(Clone, Debug)]
pub struct Controller<T: Real, S> {
    config: ControllerConfig<T>,
    subtask: S,
    /// φ for the exact-model law, φ̂ for the adaptive one.
    parameters: ParameterVector<T>,
    /// Γ T_s, the per-sample gain of the discrete update (zero for the exact-model law).
    gamma_dt: ParameterVector<T>,
    /// 1/L² for the input ranges L of the configuration (angle, joint speed, x_d, ẋ_d, ẍ_d).
    range_weights: [T; 5],
}

impl<T: Real, S: SubTask<T>> Controller<T, S> {
    /// Validates `config` and builds the controller (φ̂ = φ̂(0) for the adaptive law).
    pub fn new(config: ControllerConfig<T>, subtask: S) -> Result<Self, ConfigError> {
        config.validate()?;
        let (parameters, gamma_dt) = match &config.model {
            ModelKnowledge::Exact(p) => (p.to_vector(), ParameterVector::zeros()),
            ModelKnowledge::Adaptive(a) => (a.initial_estimate, a.gamma * config.sample_period),
        };
        let range_weights = [
            config.max_abs_joint_angle,
            config.max_joint_velocity,
            config.max_desired_position,
            config.max_desired_velocity,
            config.max_desired_acceleration,
        ]
        .map(|l| T::one() / (l * l));
        Ok(Self {
            config,
            subtask,
            parameters,
            gamma_dt,
            range_weights,
        })
    }

    /// The configuration in force.
    pub fn config(&self) -> &ControllerConfig<T> {
        &self.config
    }

    /// φ (exact model) or the current estimate φ̂ (adaptive).
    pub fn parameters(&self) -> &ParameterVector<T> {
        &self.parameters
    }

    /// Changes the torque limits at run time (e.g. a drive's thermal current foldback), so
    /// that clipping — and with it anti-windup — happens here rather than unseen in the drive.
    /// Rejected, with the limits unchanged, unless every limit is finite and positive.
    pub fn set_torque_limit(&mut self, limit: [T; 3]) -> Result<(), ConfigError> {
        if limit.iter().all(|l| l.finite() && *l > T::zero()) {
            self.config.torque_limit = limit;
            Ok(())
        } else {
            Err(ConfigError::NotPositive("torque_limit"))
        }
    }

    /// Sets φ̂ (e.g. restored from flash). Rejected, with φ̂ unchanged, if non-finite or
    /// outside the configured bounds.
    pub fn set_parameters(&mut self, phi: ParameterVector<T>) -> Result<(), ConfigError> {
        if !phi.iter().all(|v| v.finite()) {
            return Err(ConfigError::NotFinite("parameters"));
        }
        if let ModelKnowledge::Adaptive(a) = &self.config.model {
            if let Some(b) = &a.bounds {
                if phi
                    .iter()
                    .zip(b.lower.iter())
                    .zip(b.upper.iter())
                    .any(|((x, lo), hi)| x < lo || x > hi)
                {
                    return Err(ConfigError::Inconsistent("parameters"));
                }
            }
        }
        self.parameters = phi;
        Ok(())
    }

    /// Checks a measurement and a desired sample against the configured ranges.
    #[inline(always)]
    pub fn validate_inputs(
        &self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<(), StepError> {
        let c = &self.config;
        // Fast path: every |vᵢ| ≤ L holds if Σ (vᵢ/L)² ≤ 1 over all the inputs; with ½ as
        // the threshold no rounding can let a value past its limit. One compare (false for
        // NaN and ∞); the ranges are wide, so it holds in normal operation. Only when it
        // fails does the exact check below decide, and name the input.
        let [w_angle, w_speed, w_position, w_velocity, w_acceleration] = self.range_weights;
        let load = theta.norm_squared() * w_angle
            + theta_dot.norm_squared() * w_speed
            + desired.position.norm_squared() * w_position
            + desired.velocity.norm_squared() * w_velocity
            + desired.acceleration.norm_squared() * w_acceleration;
        if load <= T::lit(0.5) {
            return Ok(());
        }
        let within = |v: &Vector3<T>, limit: T, input: Input| {
            if !v.iter().all(|x| x.finite()) {
                Err(StepError::NonFinite(input))
            } else if v.iter().any(|x| x.abs() > limit) {
                Err(StepError::OutOfRange(input))
            } else {
                Ok(())
            }
        };
        within(theta, c.max_abs_joint_angle, Input::JointPosition)?;
        within(theta_dot, c.max_joint_velocity, Input::JointVelocity)?;
        let norm_within = |v: &Vector2<T>, limit: T, input: Input| {
            if !(v.x.finite() && v.y.finite()) {
                Err(StepError::NonFinite(input))
            } else if v.norm_squared() > limit * limit {
                Err(StepError::OutOfRange(input))
            } else {
                Ok(())
            }
        };
        norm_within(&desired.position, c.max_desired_position, Input::DesiredPosition)?;
        norm_within(&desired.velocity, c.max_desired_velocity, Input::DesiredVelocity)?;
        norm_within(
            &desired.acceleration,
            c.max_desired_acceleration,
            Input::DesiredAcceleration,
        )?;
        Ok(())
    }

    /// Evaluates the law at `phi` without changing any state (used by continuous-time
    /// simulation, where φ̂ is part of the ODE state).
    #[inline(always)]
    pub fn evaluate_with(
        &self,
        phi: &ParameterVector<T>,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<Evaluation<T>, StepError> {
        self.validate_inputs(theta, theta_dot, desired)?;
        if !all_finite(phi.iter().copied()) {
            return Err(StepError::Numerical);
        }
        let shape = Shape::of(&self.config, &self.subtask);
        let ev = evaluate_for(&self.config, &self.subtask, phi, theta, theta_dot, desired, shape);
        if all_finite(ev.torque.iter().chain(ev.regressor_transpose_r.iter()).copied()) {
            Ok(ev)
        } else {
            Err(StepError::Numerical)
        }
    }

    /// φ̂̇ = Γ Yᵀ r (35); zero for the exact-model law.
    pub fn parameter_rate(&self, ev: &Evaluation<T>) -> ParameterVector<T> {
        match &self.config.model {
            ModelKnowledge::Exact(_) => ParameterVector::zeros(),
            ModelKnowledge::Adaptive(a) => a.gamma.component_mul(&ev.regressor_transpose_r),
        }
    }

    /// τ clipped to the torque limits, and whether it was clipped.
    #[inline(always)]
    pub fn saturate(&self, torque: &Vector3<T>) -> (Vector3<T>, bool) {
        let l = &self.config.torque_limit;
        let (x, clipped_x) = torque.x.clip(l[0]);
        let (y, clipped_y) = torque.y.clip(l[1]);
        let (z, clipped_z) = torque.z.clip(l[2]);
        (Vector3::new(x, y, z), clipped_x | clipped_y | clipped_z)
    }

    /// One servo tick: validates the inputs, evaluates the law with the current φ̂, clips τ,
    /// and advances φ̂ by one sample period.
    ///
    /// The update (35) is discretised by forward Euler, φ̂ₖ₊₁ = φ̂ₖ + T_s Γ Yₖᵀ rₖ: τₖ uses
    /// only data available at sample k (what a zero-order hold applies), costs one
    /// multiply-add per parameter, and is accurate because φ̂ moves slowly compared with
    /// the servo rate. On any error nothing is changed.
    pub fn step(
        &mut self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<StepOutput<T>, StepError> {
        // The configuration's shape picks one compiled copy of the whole step, in which it is
        // a constant, so that no branch on it is left in the law (firmware-example/bench/LEVERS.md
        // has the measurements: one copy per sub-task joint as well would save another ~25
        // instructions for 29 KB more Flash, and was not kept).
        let shape = Shape::of(&self.config, &self.subtask);
        match (shape.adaptive, shape.null_space) {
            (true, NullSpaceLaw::None) => self.step_as::<true, false>(theta, theta_dot, desired),
            (false, NullSpaceLaw::None) => self.step_as::<false, false>(theta, theta_dot, desired),
            (true, _) => self.step_as::<true, true>(theta, theta_dot, desired),
            (false, _) => self.step_as::<false, true>(theta, theta_dot, desired),
        }
    }

    /// [`Self::step`] compiled for one shape: the adaptive law or not, with a sub-task or not.
    #[inline(never)]
    fn step_as<const ADAPTIVE: bool, const SUBTASK: bool>(
        &mut self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<StepOutput<T>, StepError> {
        // φ̂ is finite by construction (checked on every update and in `set_parameters`),
        // so only the inputs and the outputs need checking here.
        self.validate_inputs(theta, theta_dot, desired)?;
        // Read again rather than passed from `step` (a few loads; passing it cost 17).
        let runtime = Shape::of(&self.config, &self.subtask);
        let shape = Shape {
            adaptive: ADAPTIVE,
            null_space: if SUBTASK {
                runtime.null_space
            } else {
                NullSpaceLaw::None
            },
            unit: if SUBTASK { runtime.unit } else { None },
        };
        let ev = evaluate_for(
            &self.config,
            &self.subtask,
            &self.parameters,
            theta,
            theta_dot,
            desired,
            shape,
        );
        if !all_finite(<[T; 3]>::from(ev.torque)) {
            return Err(StepError::Numerical);
        }
        let (torque, saturated) = self.saturate(&ev.torque);
        let mut flags = ev.flags;
        flags.saturated = saturated;
        if let (true, ModelKnowledge::Adaptive(a)) = (ADAPTIVE, &self.config.model) {
            if saturated && a.freeze_when_saturated {
                flags.adaptation_limited = true;
            } else {
                // One pass over plain arrays (nalgebra's strided iterators are not reliably
                // unrolled), with the Σ x·0 finiteness check of `all_finite` riding along.
                let mut next: [T; PARAMETER_COUNT] = self.parameters.into();
                let gamma_dt: [T; PARAMETER_COUNT] = self.gamma_dt.into();
                let direction: [T; PARAMETER_COUNT] = ev.regressor_transpose_r.into();
                let mut finite = T::zero();
                for ((x, g), y) in next.iter_mut().zip(gamma_dt).zip(direction) {
                    *x += g * y;
                    finite += *x * T::zero();
                }
                if finite != T::zero() {
                    return Err(StepError::Numerical);
                }
                if let Some(b) = &a.bounds {
                    let (lower, upper): ([T; PARAMETER_COUNT], [T; PARAMETER_COUNT]) =
                        (b.lower.into(), b.upper.into());
                    for ((x, lo), hi) in next.iter_mut().zip(lower).zip(upper) {
                        flags.adaptation_limited |= (*x < lo) | (*x > hi);
                        *x = if *x < lo {
                            lo
                        } else if *x > hi {
                            hi
                        } else {
                            *x
                        };
                    }
                }
                self.parameters = ParameterVector::from(next);
            }
        }
        Ok(StepOutput {
            torque,
            task_error: ev.task_error,
            filtered_error: ev.filtered_error,
            subtask_value: ev.subtask_value,
            manipulability_sq: ev.manipulability_sq,
            flags,
        })
    }

    /// [`Self::step`] with x_d, ẋ_d, ẍ_d sampled from `trajectory` at time `t` (s).
    pub fn step_at<R: Trajectory<T>>(
        &mut self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        t: T,
        trajectory: &R,
    ) -> Result<StepOutput<T>, StepError> {
        if !t.finite() {
            return Err(StepError::NonFinite(Input::Time));
        }
        self.step(theta, theta_dot, &trajectory.sample(t))
    }
}
