//! The stateful controller: one `step` per servo tick (inputs validated, state kept).
//!
//! `Controller<T, L, N>` carries its structural choices as types, the way typestate driver
//! crates carry their mode: `L` the parameter law ([`ExactModel`](super::adaptation::ExactModel)
//! or [`Adaptive`](super::adaptation::Adaptive)), `N` the null-space law
//! ([`NoSubTask`](super::null_space::NoSubTask), [`Asymptotic`](super::null_space::Asymptotic)
//! or [`Remark4`](super::null_space::Remark4)) with its sub-task. Every combination compiles to
//! its own step in which those choices are constants.

use super::adaptation::{ParameterLaw, StepSignals};
use super::config::ControllerConfig;
use super::law::{evaluate, Evaluation, Flags, LawParameters};
use super::null_space::NullSpace;
use crate::error::{ConfigError, Input, StepError};
use crate::model::params::ParameterVector;
use crate::model::trig::JointTrig;
use crate::scalar::{all_finite, Real};
use crate::trajectory::{DesiredSample, Trajectory};
use nalgebra::{Vector2, Vector3};

/// What a step returns: the torque to apply and the errors the law drives to zero.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutput<T: Real> {
    /// τ, clipped to the torque limits, N·m.
    pub torque: Vector3<T>,
    /// e = x_d − x (9), m.
    pub task_error: Vector2<T>,
    /// r = r_a − θ̇ (14), rad/s.
    pub filtered_error: Vector3<T>,
    /// y_s (0 without a sub-task).
    pub subtask_value: T,
    /// det(JJᵀ), m⁴.
    pub manipulability_sq: T,
    /// Singularity, degeneracy, saturation and adaptation flags.
    pub flags: Flags,
}

/// What the law computed on its way to τ, for whoever debugs a servo
/// ([`Controller::step_diagnosed`]): no need to evaluate the law again. Not part of
/// [`StepOutput`] because keeping these values live to the end of the step costs the plain
/// step 40–55 instructions on an M4F.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepDiagnostics<T: Real> {
    /// τ as the law demanded it, before the clip, N·m.
    pub demanded_torque: Vector3<T>,
    /// r_a (13), rad/s.
    pub reference_velocity: Vector3<T>,
    /// ṙ_a, rad/s².
    pub reference_acceleration: Vector3<T>,
    /// h, the null-space input of (23) or Remark 4 (zero without a sub-task), rad/s.
    pub null_space_input: Vector3<T>,
}

/// The task-space controller (17) or (34)–(35) with null-space law `N`.
#[derive(Clone, Debug)]
pub struct Controller<T: Real, L, N> {
    config: ControllerConfig<T>,
    law: LawParameters<T>,
    parameters: L,
    null_space: N,
    /// 1/L² for the input limits L (angle, joint speed, x_d, ẋ_d, ẍ_d).
    range_weights: [T; 5],
    /// 1/Lᵢ for the torque limits.
    inverse_torque_limit: [T; 3],
    /// [`Real::resolved_overload`]².
    resolved_overload_sq: T,
}

impl<T: Real, L: ParameterLaw<T>, N: NullSpace<T>> Controller<T, L, N> {
    /// Validates the configuration, the parameter law and the sub-task, and builds the
    /// controller (φ̂ = φ̂(0) for the adaptive law). The error names the first bad field.
    pub fn new(config: ControllerConfig<T>, mut parameters: L, null_space: N) -> Result<Self, ConfigError> {
        config.validate()?;
        parameters.validate()?;
        null_space.validate()?;
        parameters.prepare(&config)?;
        let l = &config.limits;
        let range_weights = [
            l.joint_angle,
            l.joint_velocity,
            l.desired_position,
            l.desired_velocity,
            l.desired_acceleration,
        ]
        .map(|limit| T::one() / (limit * limit));
        Ok(Self {
            law: LawParameters::new(&config),
            config,
            parameters,
            null_space,
            range_weights,
            inverse_torque_limit: config.torque_limit.map(|l| T::one() / l),
            resolved_overload_sq: T::resolved_overload() * T::resolved_overload(),
        })
    }

    /// The configuration in force.
    pub fn config(&self) -> &ControllerConfig<T> {
        &self.config
    }

    /// The parameter law (φ known, or the adaptation and its estimate).
    pub fn parameter_law(&self) -> &L {
        &self.parameters
    }

    /// The parameter law, to change (for the laws' own typed methods, e.g. the split composite
    /// law's block hand-over).
    pub(crate) fn parameter_law_mut(&mut self) -> &mut L {
        &mut self.parameters
    }

    /// The null-space law and its sub-task.
    pub fn null_space(&self) -> &N {
        &self.null_space
    }

    /// Replaces the null-space law (e.g. a new sub-task target); refused, with nothing
    /// changed, if its settings are invalid.
    pub fn set_null_space(&mut self, null_space: N) -> Result<(), ConfigError> {
        null_space.validate()?;
        self.null_space = null_space;
        Ok(())
    }

    /// φ (exact model) or the current estimate φ̂ (adaptive).
    pub fn parameters(&self) -> &ParameterVector<T> {
        self.parameters.parameters()
    }

    /// Sets φ̂ (e.g. restored from flash). Refused, with φ̂ unchanged, if non-finite or outside
    /// the configured bounds, and always for the exact-model law.
    pub fn set_parameters(&mut self, phi: ParameterVector<T>) -> Result<(), ConfigError> {
        self.parameters.set_parameters(phi)
    }

    /// Changes the torque limits at run time (e.g. a drive's thermal current foldback), so
    /// that clipping — and with it anti-windup — happens here rather than unseen in the drive.
    /// Refused, with the limits unchanged, unless every limit is finite and positive.
    pub fn set_torque_limit(&mut self, limit: [T; 3]) -> Result<(), ConfigError> {
        if limit.iter().all(|l| l.finite() && *l > T::zero()) {
            self.config.torque_limit = limit;
            self.inverse_torque_limit = limit.map(|l| T::one() / l);
            Ok(())
        } else {
            Err(ConfigError::NotPositive("torque_limit"))
        }
    }

    /// Checks a measurement and a desired sample against the configured ranges.
    #[inline(always)]
    pub fn validate_inputs(
        &self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<(), StepError> {
        // Fast path: every |vᵢ| ≤ L holds if Σ (vᵢ/L)² ≤ 1 over all the inputs; with ½ as the
        // threshold no rounding can let a value past its limit. One compare, false for NaN and
        // ∞ — also when a limit so large or so small that 1/L² under- or overflows makes a
        // product 0·∞ or ∞ — so the ranges, wide in normal operation, cost one compare. Only
        // when it fails does the exact check below decide, and name the input.
        let [w_angle, w_speed, w_position, w_velocity, w_acceleration] = self.range_weights;
        let load = theta.norm_squared() * w_angle
            + theta_dot.norm_squared() * w_speed
            + desired.position.norm_squared() * w_position
            + desired.velocity.norm_squared() * w_velocity
            + desired.acceleration.norm_squared() * w_acceleration;
        if load <= T::lit(0.5) {
            return Ok(());
        }
        validate_exactly(&self.config, theta, theta_dot, desired)
    }

    /// Evaluates the law at `phi` without changing any state (continuous-time simulation,
    /// where φ̂ is part of the ODE state). The same law as [`Self::step`], before the clip.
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
        let trig = JointTrig::new(theta);
        let ev = evaluate(&self.law, &self.null_space, phi, &trig, theta, theta_dot, desired);
        if all_finite(<[T; 3]>::from(ev.torque)) {
            Ok(ev)
        } else {
            Err(StepError::Numerical)
        }
    }

    /// φ̂̇ = Γ Yᵀ r (35) at an evaluation; zero for the exact-model law.
    pub fn parameter_rate(&self, ev: &Evaluation<T>) -> ParameterVector<T> {
        self.parameters.rate(&ev.regressor, &ev.filtered_error)
    }

    /// τ clipped to the torque limits, and whether it was clipped; an error if τ is not
    /// finite or its overload is beyond what `T` resolves.
    ///
    /// Each component is clipped to its limit — unless the demand's overload
    /// q = √Σ(τᵢ/Lᵢ)² exceeds [`OVERLOAD`], which happens only far from normal operation (joint
    /// speeds of tens of rad/s near a singularity or a degenerate sub-task, demands of
    /// 10³–10⁷ N·m). There the rounding of the demand's large, cancelling terms can exceed a
    /// small component and flip its sign, and a plain clip would push that joint the wrong
    /// way at full torque. So:
    /// - q ≤ [`OVERLOAD`]: clip each component (normal saturation);
    /// - q up to [`Real::resolved_overload`] (10⁻⁴/ε: 839 in f32, 4.5·10¹¹ in f64): scale τ
    ///   down, its direction kept, to q = [`OVERLOAD`], then clip — continuous with the first
    ///   rule, and the scaling shrinks the rounding error with the demand;
    /// - beyond: [`StepError::Overload`]. There the f32 demand's relative error was measured
    ///   at up to 130 % (`tests/f32_precision.rs`): its direction is not known, so no torque
    ///   computed from it is safe, and the caller must stop the arm.
    #[inline(always)]
    pub fn saturate(&self, torque: &Vector3<T>) -> Result<(Vector3<T>, bool), StepError> {
        let w = &self.inverse_torque_limit;
        let (a, b, c) = (torque.x * w[0], torque.y * w[1], torque.z * w[2]);
        let overload_sq = a * a + b * b + c * c;
        // One compare decides: false for NaN and ∞ as well.
        let resolved = overload_sq <= self.resolved_overload_sq;
        if !resolved {
            return Err(if all_finite(<[T; 3]>::from(*torque)) {
                StepError::Overload
            } else {
                StepError::Numerical
            });
        }
        let l = &self.config.torque_limit;
        let limit = T::lit(OVERLOAD);
        if overload_sq > limit * limit {
            let scale = limit / overload_sq.sqrt();
            return Ok((clip(&(torque * scale), l).0, true));
        }
        Ok(clip(torque, l))
    }

    /// One servo tick: validates the inputs, evaluates the law with the current φ̂, clips τ,
    /// and advances φ̂ by one sample period (the law `L` says how). On any error nothing is
    /// changed.
    #[inline(never)]
    pub fn step(
        &mut self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<StepOutput<T>, StepError> {
        self.validate_inputs(theta, theta_dot, desired)?;
        let trig = JointTrig::new(theta);
        self.step_validated(&trig, theta, theta_dot, desired, None)
    }

    /// [`Self::step`] that also returns the unclipped τ, r_a, ṙ_a and h.
    #[inline(never)]
    pub fn step_diagnosed(
        &mut self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<(StepOutput<T>, StepDiagnostics<T>), StepError> {
        self.validate_inputs(theta, theta_dot, desired)?;
        let trig = JointTrig::new(theta);
        let mut diagnostics = StepDiagnostics {
            demanded_torque: Vector3::zeros(),
            reference_velocity: Vector3::zeros(),
            reference_acceleration: Vector3::zeros(),
            null_space_input: Vector3::zeros(),
        };
        let out = self.step_validated(&trig, theta, theta_dot, desired, Some(&mut diagnostics))?;
        Ok((out, diagnostics))
    }

    /// [`Self::step`] with the sines and cosines of θ computed by the caller, who shares them
    /// with other per-tick work (a momentum observer, say). `trig` must be `JointTrig::new(θ)`.
    #[inline(never)]
    pub fn step_with_trig(
        &mut self,
        trig: &JointTrig<T>,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<StepOutput<T>, StepError> {
        self.validate_inputs(theta, theta_dot, desired)?;
        self.step_validated(trig, theta, theta_dot, desired, None)
    }

    /// The step after validation; the diagnostics are written only if asked for (a constant
    /// `None` lets the optimiser drop the work of keeping them).
    #[inline(always)]
    fn step_validated(
        &mut self,
        trig: &JointTrig<T>,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
        diagnostics: Option<&mut StepDiagnostics<T>>,
    ) -> Result<StepOutput<T>, StepError> {
        // φ̂ is finite by construction (checked on every update and in `set_parameters`), so
        // only the inputs and the outputs need checking here.
        let ev = evaluate(
            &self.law,
            &self.null_space,
            self.parameters.parameters(),
            trig,
            theta,
            theta_dot,
            desired,
        );
        let (torque, saturated) = self.saturate(&ev.torque)?;
        let mut flags = ev.flags();
        flags.saturated = saturated;
        if L::ADAPTIVE {
            let signals = StepSignals {
                trig,
                theta_dot,
                torque: &torque,
            };
            flags.adaptation_limited =
                self.parameters
                    .update(&ev.regressor, &ev.filtered_error, &signals, saturated)?;
        }
        let reference = &ev.reference;
        if let Some(d) = diagnostics {
            *d = StepDiagnostics {
                demanded_torque: ev.torque,
                reference_velocity: reference.velocity,
                reference_acceleration: reference.acceleration,
                null_space_input: reference.null_space_input,
            };
        }
        Ok(StepOutput {
            torque,
            task_error: ev.task_error,
            filtered_error: ev.filtered_error,
            subtask_value: reference.subtask_value,
            manipulability_sq: reference.manipulability_sq,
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

/// How far over its limit a demand may be before the clip keeps τ's direction (see
/// [`Controller::saturate`]).
pub const OVERLOAD: f64 = 8.0;

/// Each component clipped to its limit, and whether any was.
#[inline(always)]
fn clip<T: Real>(t: &Vector3<T>, l: &[T; 3]) -> (Vector3<T>, bool) {
    let (x, clipped_x) = t.x.clip(l[0]);
    let (y, clipped_y) = t.y.clip(l[1]);
    let (z, clipped_z) = t.z.clip(l[2]);
    (Vector3::new(x, y, z), clipped_x | clipped_y | clipped_z)
}

/// The exact range check, when the one-compare fast path could not decide. Components are
/// compared with their limit as they are; a norm ‖v‖ ≤ L as Σ (vᵢ/L)² ≤ 1 after checking
/// max |vᵢ| ≤ L, so that no square overflows or underflows whatever the (finite, positive) L.
#[inline(never)]
fn validate_exactly<T: Real>(
    config: &ControllerConfig<T>,
    theta: &Vector3<T>,
    theta_dot: &Vector3<T>,
    desired: &DesiredSample<T>,
) -> Result<(), StepError> {
    let l = &config.limits;
    let within = |v: &Vector3<T>, limit: T, input: Input| {
        if !v.iter().all(|x| x.finite()) {
            Err(StepError::NonFinite(input))
        } else if v.iter().any(|x| x.abs() > limit) {
            Err(StepError::OutOfRange(input))
        } else {
            Ok(())
        }
    };
    within(theta, l.joint_angle, Input::JointPosition)?;
    within(theta_dot, l.joint_velocity, Input::JointVelocity)?;
    let norm_within = |v: &Vector2<T>, limit: T, input: Input| {
        if !(v.x.finite() && v.y.finite()) {
            return Err(StepError::NonFinite(input));
        }
        if v.x.abs() > limit || v.y.abs() > limit {
            return Err(StepError::OutOfRange(input));
        }
        let (a, b) = (v.x / limit, v.y / limit);
        if a * a + b * b > T::one() {
            Err(StepError::OutOfRange(input))
        } else {
            Ok(())
        }
    };
    norm_within(&desired.position, l.desired_position, Input::DesiredPosition)?;
    norm_within(&desired.velocity, l.desired_velocity, Input::DesiredVelocity)?;
    norm_within(
        &desired.acceleration,
        l.desired_acceleration,
        Input::DesiredAcceleration,
    )
}

/// What a servo loop needs of a controller, whichever its type parameters: implemented by
/// every [`Controller`] and by [`crate::AnyController`].
pub trait TaskController<T: Real> {
    /// The configuration in force.
    fn config(&self) -> &ControllerConfig<T>;
    /// φ or φ̂.
    fn parameters(&self) -> &ParameterVector<T>;
    /// Sets φ̂; see [`Controller::set_parameters`].
    fn set_parameters(&mut self, phi: ParameterVector<T>) -> Result<(), ConfigError>;
    /// See [`Controller::set_torque_limit`].
    fn set_torque_limit(&mut self, limit: [T; 3]) -> Result<(), ConfigError>;
    /// See [`Controller::step`].
    fn step(
        &mut self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<StepOutput<T>, StepError>;
    /// See [`Controller::step_with_trig`].
    fn step_with_trig(
        &mut self,
        trig: &JointTrig<T>,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<StepOutput<T>, StepError>;
}

impl<T: Real, L: ParameterLaw<T>, N: NullSpace<T>> TaskController<T> for Controller<T, L, N> {
    fn config(&self) -> &ControllerConfig<T> {
        Controller::config(self)
    }
    fn parameters(&self) -> &ParameterVector<T> {
        Controller::parameters(self)
    }
    fn set_parameters(&mut self, phi: ParameterVector<T>) -> Result<(), ConfigError> {
        Controller::set_parameters(self, phi)
    }
    fn set_torque_limit(&mut self, limit: [T; 3]) -> Result<(), ConfigError> {
        Controller::set_torque_limit(self, limit)
    }
    #[inline(always)]
    fn step(
        &mut self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<StepOutput<T>, StepError> {
        Controller::step(self, theta, theta_dot, desired)
    }
    #[inline(always)]
    fn step_with_trig(
        &mut self,
        trig: &JointTrig<T>,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<StepOutput<T>, StepError> {
        Controller::step_with_trig(self, trig, theta, theta_dot, desired)
    }
}
