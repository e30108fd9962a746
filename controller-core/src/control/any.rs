//! The one place where the structural choices are values: a controller described at run time
//! (a scenario file, a user's command line) and built into the matching typed controller.

use super::adaptation::{AdaptationConfig, Adaptive, Composite, CompositeConfig, ExactModel};
use super::config::ControllerConfig;
use super::controller::{Controller, StepDiagnostics, StepOutput};
use super::law::Evaluation;
use super::null_space::{Asymptotic, NoSubTask, Remark4};
use super::split_composite::{CompositeBackground, EstimateIncrement, SplitComposite};
use crate::error::{ConfigError, StepError};
use crate::identification::filtered_regressor::FilterState;
use crate::joint::{self, Joint};
use crate::model::params::{DynamicParameters, ParameterVector};
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use crate::subtask::{AnySubTask, JointTarget};
use crate::trajectory::{DesiredSample, Trajectory};
use nalgebra::Vector3;

/// Where Yφ's parameters come from, as a value.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case", deny_unknown_fields))]
pub enum ModelKnowledge<T: Real> {
    /// Exact-model controller (17): φ known.
    Exact(DynamicParameters<T>),
    /// Adaptive controller (34) with update (35).
    Adaptive(AdaptationConfig<T>),
    /// Adaptive controller (34) with composite adaptation ([`Composite`]).
    Composite {
        /// Γ, φ̂(0), anti-windup, bounds: as for the plain law.
        adaptation: AdaptationConfig<T>,
        /// λ and κ of the prediction error.
        prediction: CompositeConfig<T>,
    },
}

impl<T: Real> ModelKnowledge<T> {
    /// The adaptation settings of the plain or composite law (`None` for the exact model).
    pub fn adaptation(&self) -> Option<&AdaptationConfig<T>> {
        match self {
            ModelKnowledge::Exact(_) => None,
            ModelKnowledge::Adaptive(a) | ModelKnowledge::Composite { adaptation: a, .. } => Some(a),
        }
    }

    /// λ and κ of composite adaptation (`None` otherwise).
    pub fn composite(&self) -> Option<&CompositeConfig<T>> {
        match self {
            ModelKnowledge::Composite { prediction, .. } => Some(prediction),
            _ => None,
        }
    }
}

/// Which null-space law, with its sub-task, as a value.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum NullSpaceChoice<T> {
    /// h = 0, no sub-task ([`NoSubTask`]).
    None,
    /// The paper's law (23) ([`Asymptotic`]).
    Asymptotic {
        /// y_s.
        subtask: AnySubTask<T>,
    },
    /// Remark 4's law for comparison ([`Remark4`]).
    Remark4 {
        /// y_s.
        subtask: AnySubTask<T>,
    },
}

impl<T> NullSpaceChoice<T> {
    /// The sub-task, if the law has one.
    pub fn subtask(&self) -> Option<&AnySubTask<T>> {
        match self {
            NullSpaceChoice::None => None,
            NullSpaceChoice::Asymptotic { subtask } | NullSpaceChoice::Remark4 { subtask } => Some(subtask),
        }
    }
}

/// A whole controller as a value: its numbers and its structural choices.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct ControllerSpec<T: Real> {
    /// Gains, geometry, limits.
    pub config: ControllerConfig<T>,
    /// Exact or adaptive.
    pub model: ModelKnowledge<T>,
    /// Which h, with which sub-task.
    pub null_space: NullSpaceChoice<T>,
}

impl<T: Real> ControllerSpec<T> {
    /// The paper's adaptive controller with its sub-task y_s = θ₂ − 1 (Section V, set 2) at
    /// the given sample period.
    pub fn paper_adaptive(sample_period: T) -> Self {
        Self {
            config: ControllerConfig::paper(sample_period),
            model: ModelKnowledge::Adaptive(AdaptationConfig::paper()),
            null_space: NullSpaceChoice::Asymptotic {
                subtask: AnySubTask::JointTarget(JointTarget {
                    joint: Joint::Second,
                    target: T::one(),
                }),
            },
        }
    }
}

/// The typed controller for a [`ControllerSpec`] chosen at run time. A joint target under law
/// (23) gets the same compiled step as firmware that names its joint as a type.
#[derive(Clone, Debug)]
#[allow(missing_docs, clippy::large_enum_variant)]
pub enum AnyController<T: Real> {
    ExactNone(Controller<T, ExactModel<T>, NoSubTask>),
    ExactFirst(Controller<T, ExactModel<T>, Asymptotic<JointTarget<T, joint::First>>>),
    ExactSecond(Controller<T, ExactModel<T>, Asymptotic<JointTarget<T, joint::Second>>>),
    ExactThird(Controller<T, ExactModel<T>, Asymptotic<JointTarget<T, joint::Third>>>),
    ExactAsymptotic(Controller<T, ExactModel<T>, Asymptotic<AnySubTask<T>>>),
    ExactRemark4(Controller<T, ExactModel<T>, Remark4<AnySubTask<T>>>),
    AdaptiveNone(Controller<T, Adaptive<T>, NoSubTask>),
    AdaptiveFirst(Controller<T, Adaptive<T>, Asymptotic<JointTarget<T, joint::First>>>),
    AdaptiveSecond(Controller<T, Adaptive<T>, Asymptotic<JointTarget<T, joint::Second>>>),
    AdaptiveThird(Controller<T, Adaptive<T>, Asymptotic<JointTarget<T, joint::Third>>>),
    AdaptiveAsymptotic(Controller<T, Adaptive<T>, Asymptotic<AnySubTask<T>>>),
    AdaptiveRemark4(Controller<T, Adaptive<T>, Remark4<AnySubTask<T>>>),
    CompositeNone(Controller<T, Composite<T>, NoSubTask>),
    CompositeFirst(Controller<T, Composite<T>, Asymptotic<JointTarget<T, joint::First>>>),
    CompositeSecond(Controller<T, Composite<T>, Asymptotic<JointTarget<T, joint::Second>>>),
    CompositeThird(Controller<T, Composite<T>, Asymptotic<JointTarget<T, joint::Third>>>),
    CompositeAsymptotic(Controller<T, Composite<T>, Asymptotic<AnySubTask<T>>>),
    CompositeRemark4(Controller<T, Composite<T>, Remark4<AnySubTask<T>>>),
    SplitNone(Controller<T, SplitComposite<T>, NoSubTask>),
    SplitFirst(Controller<T, SplitComposite<T>, Asymptotic<JointTarget<T, joint::First>>>),
    SplitSecond(Controller<T, SplitComposite<T>, Asymptotic<JointTarget<T, joint::Second>>>),
    SplitThird(Controller<T, SplitComposite<T>, Asymptotic<JointTarget<T, joint::Third>>>),
    SplitAsymptotic(Controller<T, SplitComposite<T>, Asymptotic<AnySubTask<T>>>),
    SplitRemark4(Controller<T, SplitComposite<T>, Remark4<AnySubTask<T>>>),
}

/// Calls the same method on whichever typed controller is inside.
macro_rules! each {
    ($self:expr, $c:ident => $body:expr) => {
        match $self {
            AnyController::ExactNone($c) => $body,
            AnyController::ExactFirst($c) => $body,
            AnyController::ExactSecond($c) => $body,
            AnyController::ExactThird($c) => $body,
            AnyController::ExactAsymptotic($c) => $body,
            AnyController::ExactRemark4($c) => $body,
            AnyController::AdaptiveNone($c) => $body,
            AnyController::AdaptiveFirst($c) => $body,
            AnyController::AdaptiveSecond($c) => $body,
            AnyController::AdaptiveThird($c) => $body,
            AnyController::AdaptiveAsymptotic($c) => $body,
            AnyController::AdaptiveRemark4($c) => $body,
            AnyController::CompositeNone($c) => $body,
            AnyController::CompositeFirst($c) => $body,
            AnyController::CompositeSecond($c) => $body,
            AnyController::CompositeThird($c) => $body,
            AnyController::CompositeAsymptotic($c) => $body,
            AnyController::CompositeRemark4($c) => $body,
            AnyController::SplitNone($c) => $body,
            AnyController::SplitFirst($c) => $body,
            AnyController::SplitSecond($c) => $body,
            AnyController::SplitThird($c) => $body,
            AnyController::SplitAsymptotic($c) => $body,
            AnyController::SplitRemark4($c) => $body,
        }
    };
}

/// Builds one variant for a parameter law, given its constructor names for each null space.
macro_rules! build {
    ($config:expr, $law:expr, $null_space:expr,
     $none:ident, $first:ident, $second:ident, $third:ident, $asymptotic:ident, $remark4:ident) => {{
        let (config, law) = ($config, $law);
        Ok(match $null_space {
            NullSpaceChoice::None => AnyController::$none(Controller::new(config, law, NoSubTask)?),
            NullSpaceChoice::Asymptotic {
                subtask: AnySubTask::JointTarget(JointTarget { joint, target: t }),
            } => match joint {
                Joint::First => AnyController::$first(Controller::new(
                    config,
                    law,
                    Asymptotic(JointTarget {
                        joint: joint::First,
                        target: t,
                    }),
                )?),
                Joint::Second => AnyController::$second(Controller::new(
                    config,
                    law,
                    Asymptotic(JointTarget {
                        joint: joint::Second,
                        target: t,
                    }),
                )?),
                Joint::Third => AnyController::$third(Controller::new(
                    config,
                    law,
                    Asymptotic(JointTarget {
                        joint: joint::Third,
                        target: t,
                    }),
                )?),
            },
            NullSpaceChoice::Asymptotic { subtask } => {
                AnyController::$asymptotic(Controller::new(config, law, Asymptotic(subtask))?)
            }
            NullSpaceChoice::Remark4 { subtask } => {
                AnyController::$remark4(Controller::new(config, law, Remark4(subtask))?)
            }
        })
    }};
}

impl<T: Real> AnyController<T> {
    /// Validates the spec and builds the matching typed controller; the error names the field.
    pub fn new(spec: ControllerSpec<T>) -> Result<Self, ConfigError> {
        match spec.model {
            ModelKnowledge::Exact(p) => build!(
                spec.config,
                ExactModel::new(&p),
                spec.null_space,
                ExactNone,
                ExactFirst,
                ExactSecond,
                ExactThird,
                ExactAsymptotic,
                ExactRemark4
            ),
            ModelKnowledge::Adaptive(a) => build!(
                spec.config,
                Adaptive::new(a),
                spec.null_space,
                AdaptiveNone,
                AdaptiveFirst,
                AdaptiveSecond,
                AdaptiveThird,
                AdaptiveAsymptotic,
                AdaptiveRemark4
            ),
            ModelKnowledge::Composite {
                adaptation,
                prediction,
            } if prediction.background_ticks.is_some() => build!(
                spec.config,
                SplitComposite::new(adaptation, prediction),
                spec.null_space,
                SplitNone,
                SplitFirst,
                SplitSecond,
                SplitThird,
                SplitAsymptotic,
                SplitRemark4
            ),
            ModelKnowledge::Composite {
                adaptation,
                prediction,
            } => build!(
                spec.config,
                Composite::new(adaptation, prediction),
                spec.null_space,
                CompositeNone,
                CompositeFirst,
                CompositeSecond,
                CompositeThird,
                CompositeAsymptotic,
                CompositeRemark4
            ),
        }
    }

    /// `true` for the adaptive law, plain or composite.
    pub fn is_adaptive(&self) -> bool {
        !matches!(
            self,
            AnyController::ExactNone(_)
                | AnyController::ExactFirst(_)
                | AnyController::ExactSecond(_)
                | AnyController::ExactThird(_)
                | AnyController::ExactAsymptotic(_)
                | AnyController::ExactRemark4(_)
        )
    }

    /// The composite law inside, if it is one.
    pub fn composite(&self) -> Option<&Composite<T>> {
        match self {
            AnyController::CompositeNone(c) => Some(c.parameter_law()),
            AnyController::CompositeFirst(c) => Some(c.parameter_law()),
            AnyController::CompositeSecond(c) => Some(c.parameter_law()),
            AnyController::CompositeThird(c) => Some(c.parameter_law()),
            AnyController::CompositeAsymptotic(c) => Some(c.parameter_law()),
            AnyController::CompositeRemark4(c) => Some(c.parameter_law()),
            _ => None,
        }
    }

    /// The split composite law's servo half inside, if it is one.
    pub fn split_composite(&self) -> Option<&SplitComposite<T>> {
        match self {
            AnyController::SplitNone(c) => Some(c.parameter_law()),
            AnyController::SplitFirst(c) => Some(c.parameter_law()),
            AnyController::SplitSecond(c) => Some(c.parameter_law()),
            AnyController::SplitThird(c) => Some(c.parameter_law()),
            AnyController::SplitAsymptotic(c) => Some(c.parameter_law()),
            AnyController::SplitRemark4(c) => Some(c.parameter_law()),
            _ => None,
        }
    }

    fn split_composite_mut(&mut self) -> Option<&mut SplitComposite<T>> {
        match self {
            AnyController::SplitNone(c) => Some(c.parameter_law_mut()),
            AnyController::SplitFirst(c) => Some(c.parameter_law_mut()),
            AnyController::SplitSecond(c) => Some(c.parameter_law_mut()),
            AnyController::SplitThird(c) => Some(c.parameter_law_mut()),
            AnyController::SplitAsymptotic(c) => Some(c.parameter_law_mut()),
            AnyController::SplitRemark4(c) => Some(c.parameter_law_mut()),
            _ => None,
        }
    }

    /// The background half for this controller's split composite law (`None` for any other
    /// law).
    pub fn composite_background(&self) -> Option<CompositeBackground<T>> {
        let law = self.split_composite()?;
        CompositeBackground::new(law.config(), law.composite(), self.config()).ok()
    }

    /// For a single-threaded caller (a simulation, a test): hands a closed block, if any, to
    /// `background` and applies its increment at once. Returns whether a block was processed.
    /// Does nothing for any other law.
    pub fn serve_background(&mut self, background: &mut CompositeBackground<T>) -> Result<bool, StepError> {
        let Some(law) = self.split_composite_mut() else {
            return Ok(false);
        };
        let Some(block) = law.take_block() else {
            return Ok(false);
        };
        let increment: EstimateIncrement<T> = background.process(&block)?;
        law.apply_increment(&increment)?;
        Ok(true)
    }

    /// The prediction part of φ̂̇ at a continuous-time filter state
    /// ([`Composite::prediction_rate`]); zero unless the law is composite.
    pub fn prediction_rate(
        &self,
        state: &FilterState<T>,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        estimate: &ParameterVector<T>,
    ) -> ParameterVector<T> {
        self.composite().map_or(ParameterVector::zeros(), |c| {
            c.prediction_rate(state, theta, theta_dot, estimate)
        })
    }

    /// See [`Controller::config`].
    pub fn config(&self) -> &ControllerConfig<T> {
        each!(self, c => c.config())
    }

    /// See [`Controller::parameters`].
    pub fn parameters(&self) -> &ParameterVector<T> {
        each!(self, c => c.parameters())
    }

    /// See [`Controller::set_parameters`].
    pub fn set_parameters(&mut self, phi: ParameterVector<T>) -> Result<(), ConfigError> {
        each!(self, c => c.set_parameters(phi))
    }

    /// See [`Controller::set_torque_limit`].
    pub fn set_torque_limit(&mut self, limit: [T; 3]) -> Result<(), ConfigError> {
        each!(self, c => c.set_torque_limit(limit))
    }

    /// See [`Controller::validate_inputs`].
    pub fn validate_inputs(
        &self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<(), StepError> {
        each!(self, c => c.validate_inputs(theta, theta_dot, desired))
    }

    /// See [`Controller::evaluate_with`].
    pub fn evaluate_with(
        &self,
        phi: &ParameterVector<T>,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<Evaluation<T>, StepError> {
        each!(self, c => c.evaluate_with(phi, theta, theta_dot, desired))
    }

    /// See [`Controller::parameter_rate`] (for the composite law, the tracking part only; add
    /// [`Self::prediction_rate`]).
    pub fn parameter_rate(&self, ev: &Evaluation<T>) -> ParameterVector<T> {
        each!(self, c => c.parameter_rate(ev))
    }

    /// See [`Controller::saturate`].
    pub fn saturate(&self, torque: &Vector3<T>) -> Result<(Vector3<T>, bool), StepError> {
        each!(self, c => c.saturate(torque))
    }

    /// See [`Controller::step`].
    pub fn step(
        &mut self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<StepOutput<T>, StepError> {
        each!(self, c => c.step(theta, theta_dot, desired))
    }

    /// See [`Controller::step_diagnosed`].
    pub fn step_diagnosed(
        &mut self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<(StepOutput<T>, StepDiagnostics<T>), StepError> {
        each!(self, c => c.step_diagnosed(theta, theta_dot, desired))
    }

    /// See [`Controller::step_with_trig`].
    pub fn step_with_trig(
        &mut self,
        trig: &JointTrig<T>,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<StepOutput<T>, StepError> {
        each!(self, c => c.step_with_trig(trig, theta, theta_dot, desired))
    }

    /// See [`Controller::step_at`].
    pub fn step_at<R: Trajectory<T>>(
        &mut self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        t: T,
        trajectory: &R,
    ) -> Result<StepOutput<T>, StepError> {
        each!(self, c => c.step_at(theta, theta_dot, t, trajectory))
    }
}

impl<T: Real> super::controller::TaskController<T> for AnyController<T> {
    fn config(&self) -> &ControllerConfig<T> {
        AnyController::config(self)
    }
    fn parameters(&self) -> &ParameterVector<T> {
        AnyController::parameters(self)
    }
    fn set_parameters(&mut self, phi: ParameterVector<T>) -> Result<(), ConfigError> {
        AnyController::set_parameters(self, phi)
    }
    fn set_torque_limit(&mut self, limit: [T; 3]) -> Result<(), ConfigError> {
        AnyController::set_torque_limit(self, limit)
    }
    fn step(
        &mut self,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<StepOutput<T>, StepError> {
        AnyController::step(self, theta, theta_dot, desired)
    }
    fn step_with_trig(
        &mut self,
        trig: &JointTrig<T>,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        desired: &DesiredSample<T>,
    ) -> Result<StepOutput<T>, StepError> {
        AnyController::step_with_trig(self, trig, theta, theta_dot, desired)
    }
}
