//! Where Yφ's parameters come from: known (17), adapted by (35), or adapted by (35) plus the
//! prediction error of the filtered model (composite adaptation). The first type parameter of
//! [`crate::Controller`].

use super::config::ControllerConfig;
use crate::error::{ConfigError, StepError};
use crate::identification::compact_filter::{CompactFilter, CompactSample};
use crate::identification::filtered_regressor::FilterState;
use crate::identification::recursive_least_squares::{absorb, bounded_forgetting, Covariance};
use crate::model::params::{ArmGeometry, DynamicParameters, ParameterVector, PARAMETER_COUNT};
use crate::model::regressor::Regressor;
use crate::model::trig::JointTrig;
use crate::scalar::all_finite;
use crate::scalar::Real;
use nalgebra::Vector3;

/// Box bounds for φ̂ (parameter projection, the standard remedy for drift under noise).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct ParameterBounds<T: Real> {
    /// Lower bounds, per entry of φ.
    pub lower: ParameterVector<T>,
    /// Upper bounds, per entry of φ.
    pub upper: ParameterVector<T>,
}

/// The adaptive law (35) and its discretisation.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(deny_unknown_fields, bound(deserialize = "T: Real + serde::Deserialize<'de>"))
)]
pub struct AdaptationConfig<T: Real> {
    /// Γ = diag(γ₁..γ₁₂), each ≥ 0; γᵢ = 0 holds φ̂ᵢ at its initial value (a parameter known
    /// exactly, e.g. the gravity lumps of a horizontal arm).
    pub gamma: ParameterVector<T>,
    /// φ̂(0).
    pub initial_estimate: ParameterVector<T>,
    /// Anti-windup: hold φ̂ on samples where τ was clipped to its limits.
    #[cfg_attr(feature = "serde", serde(default))]
    pub freeze_when_saturated: bool,
    /// Optional projection of φ̂ into a box after every update.
    #[cfg_attr(feature = "serde", serde(default))]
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

    /// [`Self::paper`] with Γ = P(0) = 20 for the six inertial lumps β, p: the prior of the
    /// least-squares gain ([`CompositeConfig::least_squares`]) — a variance that says "unknown"
    /// (the paper's 0.035..1.5 would hold them near φ̂(0) for minutes); friction and gravity keep
    /// the paper's Γ.
    pub fn composite_prior() -> Self {
        let mut c = Self::paper();
        for g in c.gamma.iter_mut().take(6) {
            *g = T::lit(20.0);
        }
        c
    }

    /// Γ ≥ 0 and finite, φ̂(0) finite, bounds ordered and containing φ̂(0).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !self.gamma.iter().all(|g| g.finite() && *g >= T::zero()) {
            return Err(ConfigError::Negative("model.gamma"));
        }
        if !self.initial_estimate.iter().all(|v| v.finite()) {
            return Err(ConfigError::NotFinite("model.initial_estimate"));
        }
        if let Some(b) = &self.bounds {
            for ((lo, hi), x) in b
                .lower
                .iter()
                .zip(b.upper.iter())
                .zip(self.initial_estimate.iter())
            {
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
        Ok(())
    }
}

/// What a step measured and applied this tick, for a law that needs more than Y and r.
#[derive(Clone, Copy, Debug)]
pub struct StepSignals<'a, T> {
    /// Sines and cosines of the measured θ.
    pub trig: &'a JointTrig<T>,
    /// The measured θ̇, rad/s.
    pub theta_dot: &'a Vector3<T>,
    /// τ after the clip: what the drive holds until the next tick, N·m.
    pub torque: &'a Vector3<T>,
}

/// Where the law's parameter vector comes from, and how it moves.
pub trait ParameterLaw<T: Real> {
    /// `true` if the parameters move (the step then computes Yᵀr).
    const ADAPTIVE: bool;

    /// Checks the law's own settings; the error names the field.
    fn validate(&self) -> Result<(), ConfigError>;

    /// Called once by [`crate::Controller::new`] with the validated configuration (T_s, the
    /// geometry); refused if the law's settings do not fit it.
    fn prepare(&mut self, config: &ControllerConfig<T>) -> Result<(), ConfigError>;

    /// φ (known) or φ̂ (the current estimate).
    fn parameters(&self) -> &ParameterVector<T>;

    /// Replaces φ̂ (e.g. restored from flash); refused, with nothing changed, if not finite or
    /// outside the bounds, and always for a known φ.
    fn set_parameters(&mut self, phi: ParameterVector<T>) -> Result<(), ConfigError>;

    /// φ̂̇ = Γ Yᵀ r (35) at one evaluation; zero when φ is known. (Composite adaptation adds a
    /// term that needs the filter's state: [`Composite::prediction_rate`].)
    fn rate(&self, regressor: &Regressor<T>, filtered_error: &Vector3<T>) -> ParameterVector<T>;

    /// One sample of the discrete update after a step whose τ was (or was not) clipped;
    /// returns whether the adaptation was limited (held or projected). On an error nothing is
    /// changed.
    fn update(
        &mut self,
        regressor: &Regressor<T>,
        filtered_error: &Vector3<T>,
        signals: &StepSignals<'_, T>,
        saturated: bool,
    ) -> Result<bool, StepError>;
}

/// The exact-model controller (17): φ known.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExactModel<T: Real> {
    parameters: ParameterVector<T>,
}

impl<T: Real> ExactModel<T> {
    /// The law with known parameters φ.
    pub fn new(parameters: &DynamicParameters<T>) -> Self {
        Self {
            parameters: parameters.to_vector(),
        }
    }
}

impl<T: Real> ParameterLaw<T> for ExactModel<T> {
    const ADAPTIVE: bool = false;

    fn validate(&self) -> Result<(), ConfigError> {
        if self.parameters.iter().all(|v| v.finite()) {
            Ok(())
        } else {
            Err(ConfigError::NotFinite("model.parameters"))
        }
    }

    fn prepare(&mut self, _: &ControllerConfig<T>) -> Result<(), ConfigError> {
        Ok(())
    }

    #[inline(always)]
    fn parameters(&self) -> &ParameterVector<T> {
        &self.parameters
    }

    fn set_parameters(&mut self, _: ParameterVector<T>) -> Result<(), ConfigError> {
        Err(ConfigError::Inconsistent("parameters"))
    }

    fn rate(&self, _: &Regressor<T>, _: &Vector3<T>) -> ParameterVector<T> {
        ParameterVector::zeros()
    }

    #[inline(always)]
    fn update(
        &mut self,
        _: &Regressor<T>,
        _: &Vector3<T>,
        _: &StepSignals<'_, T>,
        _: bool,
    ) -> Result<bool, StepError> {
        Ok(false)
    }
}

/// The adaptive controller (34) with the update (35).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Adaptive<T: Real> {
    pub(crate) config: AdaptationConfig<T>,
    pub(crate) estimate: ParameterVector<T>,
    /// Γ T_s, the per-sample gain of the discrete update.
    gamma_dt: ParameterVector<T>,
}

impl<T: Real> Adaptive<T> {
    /// The adaptive law, starting at φ̂(0).
    pub fn new(config: AdaptationConfig<T>) -> Self {
        Self {
            estimate: config.initial_estimate,
            gamma_dt: ParameterVector::zeros(),
            config,
        }
    }

    /// Γ, φ̂(0), anti-windup and bounds.
    pub fn config(&self) -> &AdaptationConfig<T> {
        &self.config
    }
}

impl<T: Real> ParameterLaw<T> for Adaptive<T> {
    const ADAPTIVE: bool = true;

    fn validate(&self) -> Result<(), ConfigError> {
        self.config.validate()
    }

    fn prepare(&mut self, config: &ControllerConfig<T>) -> Result<(), ConfigError> {
        self.gamma_dt = self.config.gamma * config.sample_period;
        Ok(())
    }

    #[inline(always)]
    fn parameters(&self) -> &ParameterVector<T> {
        &self.estimate
    }

    fn set_parameters(&mut self, phi: ParameterVector<T>) -> Result<(), ConfigError> {
        if !phi.iter().all(|v| v.finite()) {
            return Err(ConfigError::NotFinite("parameters"));
        }
        if let Some(b) = &self.config.bounds {
            let outside = phi
                .iter()
                .zip(b.lower.iter().zip(b.upper.iter()))
                .any(|(x, (lo, hi))| x < lo || x > hi);
            if outside {
                return Err(ConfigError::Inconsistent("parameters"));
            }
        }
        self.estimate = phi;
        Ok(())
    }

    fn rate(&self, regressor: &Regressor<T>, filtered_error: &Vector3<T>) -> ParameterVector<T> {
        self.config
            .gamma
            .component_mul(&regressor.transpose_times(filtered_error))
    }

    /// Forward Euler, φ̂ₖ₊₁ = φ̂ₖ + T_s Γ Yₖᵀ rₖ: τₖ uses only data of sample k (what a zero-order
    /// hold applies), it costs one multiply-add per parameter, and φ̂ moves slowly compared
    /// with any stable servo rate. Then the projection onto the box, if any: for a diagonal Γ,
    /// clipping the Euler step to the box is the projection in the Γ⁻¹-weighted norm, so when
    /// the true φ lies in the box it can only shrink ½φ̃ᵀΓ⁻¹φ̃.
    #[inline(always)]
    fn update(
        &mut self,
        regressor: &Regressor<T>,
        filtered_error: &Vector3<T>,
        _: &StepSignals<'_, T>,
        saturated: bool,
    ) -> Result<bool, StepError> {
        if saturated && self.config.freeze_when_saturated {
            return Ok(true);
        }
        let direction: [T; PARAMETER_COUNT] = regressor.transpose_times(filtered_error).into();
        self.advance(direction)
    }
}

impl<T: Real> Adaptive<T> {
    /// φ̂ ← φ̂ + Γ T_s · `direction`, projected onto the box if any; refused, with φ̂ unchanged,
    /// if the result is not finite. Returns whether the projection acted.
    #[inline(always)]
    fn advance(&mut self, direction: [T; PARAMETER_COUNT]) -> Result<bool, StepError> {
        // One pass over plain arrays (nalgebra's strided iterators are not reliably unrolled),
        // with the Σ x·0 finiteness check of `all_finite` riding along.
        let mut next: [T; PARAMETER_COUNT] = self.estimate.into();
        let gamma_dt: [T; PARAMETER_COUNT] = self.gamma_dt.into();
        let mut finite = T::zero();
        for ((x, g), y) in next.iter_mut().zip(gamma_dt).zip(direction) {
            *x += g * y;
            finite += *x * T::zero();
        }
        if finite != T::zero() {
            return Err(StepError::Numerical);
        }
        let (next, limited) = self.project_array(next);
        self.estimate = ParameterVector::from(next);
        Ok(limited)
    }

    /// Clips `estimate` into the box, if any; returns whether it acted.
    #[inline(always)]
    pub(crate) fn project(&self, estimate: &mut ParameterVector<T>) -> bool {
        let (next, limited) = self.project_array((*estimate).into());
        *estimate = ParameterVector::from(next);
        limited
    }

    /// [`Self::project`] on a plain array.
    #[inline(always)]
    fn project_array(&self, mut next: [T; PARAMETER_COUNT]) -> ([T; PARAMETER_COUNT], bool) {
        let mut limited = false;
        if let Some(b) = &self.config.bounds {
            let (lower, upper): ([T; PARAMETER_COUNT], [T; PARAMETER_COUNT]) =
                (b.lower.into(), b.upper.into());
            for ((x, lo), hi) in next.iter_mut().zip(lower).zip(upper) {
                limited |= (*x < lo) | (*x > hi);
                *x = if *x < lo {
                    lo
                } else if *x > hi {
                    hi
                } else {
                    *x
                };
            }
        }
        (next, limited)
    }
}

/// Composite adaptation's own settings (Slotine & Li 1989): the filter W(s) = λ/(s+λ) of the
/// prediction error and its weight against the tracking error.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(deny_unknown_fields, bound(deserialize = "T: serde::Deserialize<'de>"))
)]
pub struct CompositeConfig<T> {
    /// λ, rad/s. Keep it small (a few rad/s): Y_f = λY_p + Z passes the measured θ̇ straight
    /// through, so velocity noise σ enters the regressor as λσ (a bias on the inertial lumps
    /// that grows with λ²), and a servo loop cannot smooth θ̇ without looking ahead.
    pub filter_bandwidth: T,
    /// κ ≥ 0, rad/(N·m·s): how much the prediction error counts against the tracking error.
    pub prediction_weight: T,
    /// `None`: the gain is Γ. `Some`: the gain of recursive least squares (Slotine & Li),
    /// φ̂̇ = P(Yᵀr − κY_fᵀ(Y_fφ̂ − W\[τ\])) with d(P⁻¹)/dt = −μP⁻¹ + κY_fᵀY_f from P(0) = Γ —
    /// a gain that follows the excitation, so ill-conditioned directions converge as fast as
    /// well-conditioned ones (README "Composite adaptation").
    #[cfg_attr(feature = "serde", serde(default))]
    pub least_squares_gain: Option<LeastSquaresGain<T>>,
    /// `None`: the whole update runs in the servo tick ([`Composite`]). `Some(N)`: it is split
    /// ([`crate::control::split_composite`]): the servo tick only sums, and a background task
    /// runs the filter and the prediction (or least-squares) update once per block of N ticks.
    #[cfg_attr(feature = "serde", serde(default))]
    pub background_ticks: Option<u32>,
}

/// The least-squares gain P of composite adaptation, with bounded-gain forgetting
/// (μ = (1 − tr P/tr_max)/memory, so P cannot wind up when the motion stops exciting).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct LeastSquaresGain<T> {
    /// s, > 0: how long the data is remembered while P is small (the forgetting time constant).
    pub memory: T,
    /// tr_max ≥ tr Γ: the bound on tr P, where forgetting stops.
    pub max_trace: T,
}

impl<T: Real> CompositeConfig<T> {
    /// The least-squares gain as host-sim's composite scenarios run it (with
    /// [`AdaptationConfig::composite_prior`]): λ = 5 rad/s, κ = 1, memory 2 s, tr_max 10⁴, the
    /// update split off to a background task once per 10 servo ticks (1 kHz at 10 kHz; set
    /// `background_ticks = None` for the per-tick [`Composite`]).
    /// λ is faster than identification's 2 rad/s because the prediction error is weighed
    /// against a tracking error that moves at the motion's own rates (host-sim/COMPOSITE.md
    /// and the README's "Composite adaptation" give the sweep behind the choice).
    pub fn least_squares() -> Self {
        Self {
            filter_bandwidth: T::lit(5.0),
            prediction_weight: T::one(),
            least_squares_gain: Some(LeastSquaresGain {
                memory: T::lit(2.0),
                max_trace: T::lit(1e4),
            }),
            background_ticks: Some(10),
        }
    }

    /// λ finite and > 0, κ finite and ≥ 0.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let lam = self.filter_bandwidth;
        if !(lam.finite() && lam > T::zero()) {
            return Err(ConfigError::NotPositive(
                "model.composite.prediction.filter_bandwidth",
            ));
        }
        let k = self.prediction_weight;
        if !(k.finite() && k >= T::zero()) {
            return Err(ConfigError::Negative(
                "model.composite.prediction.prediction_weight",
            ));
        }
        if self.background_ticks == Some(0) {
            return Err(ConfigError::NotPositive(
                "model.composite.prediction.background_ticks",
            ));
        }
        if let Some(g) = &self.least_squares_gain {
            if !(g.memory.finite() && g.memory > T::zero()) {
                return Err(ConfigError::NotPositive(
                    "model.composite.prediction.least_squares_gain.memory",
                ));
            }
            if !(g.max_trace.finite() && g.max_trace > T::zero()) {
                return Err(ConfigError::NotPositive(
                    "model.composite.prediction.least_squares_gain.max_trace",
                ));
            }
        }
        Ok(())
    }

    /// [`Self::validate`], and P(0) = Γ of `adaptation` inside the least-squares gain's trace
    /// bound.
    pub fn validate_with(&self, adaptation: &AdaptationConfig<T>) -> Result<(), ConfigError> {
        self.validate()?;
        match &self.least_squares_gain {
            Some(g) if adaptation.gamma.sum() > g.max_trace => Err(ConfigError::Inconsistent(
                "model.composite.prediction.least_squares_gain.max_trace",
            )),
            _ => Ok(()),
        }
    }

    /// 7/λ, s: after this the filter's start-up mismatch is down to e⁻⁷ and the prediction
    /// term is switched on (the sampled law counts ticks; a continuous-time simulation uses
    /// this time).
    pub fn settle_time(&self) -> T {
        T::lit(7.0) / self.filter_bandwidth
    }
}

/// Composite adaptation: the update (35) driven by the prediction error of the filtered
/// model as well as by the tracking error,
///
/// φ̂̇ = Γ(Yᵀr − κ Y_fᵀ(Y_f φ̂ − W\[τ\])),
///
/// with Y_f, W\[τ\] the filtered regressor and torque of [`crate::identification`]. It keeps the
/// paper's Lyapunov argument: with V₂ = V₁ + ½φ̃ᵀΓ⁻¹φ̃ and the filter identity W\[τ\] = Y_f φ,
/// V̇₂ = −eᵀαe − rᵀK_r r − k_s y_s² − κ‖Y_f φ̃‖² ≤ 0 (the steps:
/// [`crate::identification::composite`]). Unlike the plain law it drives φ̃ → 0 whenever Y_f
/// is exciting, whether or not the tracking error carries the information.
///
/// Per tick it filters the measured θ, θ̇ and the clipped τ it returned the tick before (so it
/// assumes that τ is what the drive held over the period: no computational delay); the
/// prediction term is switched on once the filter has settled (7/λ after the first tick).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Composite<T: Real> {
    adaptive: Adaptive<T>,
    composite: CompositeConfig<T>,
    /// The controller's geometry (set by `prepare`), for the continuous-time rate.
    geometry: ArmGeometry<T>,
    filter: CompactFilter<T>,
    /// −κ.
    weight: T,
    /// P of the least-squares gain (diag Γ, unused, with the Γ gain).
    covariance: Covariance<T>,
    /// T_s, s.
    period: T,
    /// The measurement update's weights, for updates that stand for two periods (set by
    /// `prepare` with the least-squares gain).
    measurement: MeasurementWeights<T>,
}

impl<T: Real> Composite<T> {
    /// The composite law, starting at φ̂(0) with the filter at rest.
    pub fn new(adaptation: AdaptationConfig<T>, composite: CompositeConfig<T>) -> Self {
        Self {
            adaptive: Adaptive::new(adaptation),
            composite,
            geometry: ArmGeometry::paper(),
            filter: CompactFilter::unprepared(),
            weight: -composite.prediction_weight,
            covariance: Covariance::from_diagonal(&adaptation.gamma),
            period: T::zero(),
            measurement: MeasurementWeights::unprepared(),
        }
    }

    /// Γ, φ̂(0), anti-windup and bounds.
    pub fn config(&self) -> &AdaptationConfig<T> {
        self.adaptive.config()
    }

    /// λ and κ.
    pub fn composite(&self) -> &CompositeConfig<T> {
        &self.composite
    }

    /// The filter (its tick count, whether it has settled).
    pub fn filter(&self) -> &CompactFilter<T> {
        &self.filter
    }

    /// P of the least-squares gain now (diag Γ, constant, with the Γ gain).
    pub fn gain(&self) -> &Covariance<T> {
        &self.covariance
    }

    /// The prediction part of φ̂̇, −Γκ Y_fᵀ(Y_f φ̂ − W\[τ\]) (−Pκ Y_fᵀ(…) with the least-squares
    /// gain, at the current P), at the continuous-time filter state
    /// (for a simulation that integrates the filter with the plant; add it to
    /// [`ParameterLaw::rate`]).
    pub fn prediction_rate(
        &self,
        state: &FilterState<T>,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        estimate: &ParameterVector<T>,
    ) -> ParameterVector<T> {
        let term = state.composite_term(
            &self.geometry,
            self.composite.filter_bandwidth,
            theta,
            theta_dot,
            estimate,
            self.composite.prediction_weight,
        );
        self.gain_times(&term)
    }

    /// Γ v, or P v with the least-squares gain.
    fn gain_times(&self, v: &ParameterVector<T>) -> ParameterVector<T> {
        if self.composite.least_squares_gain.is_some() {
            self.covariance * v
        } else {
            self.adaptive.config.gamma.component_mul(v)
        }
    }
}

impl<T: Real> Composite<T> {
    /// The update with the least-squares gain: φ̂ₖ₊₁ = φ̂ₖ + T_s Pₖ Yₖᵀrₖ every tick, and on a
    /// prediction tick of a settled filter the measurement update of (P, φ̂) by Y_f, W\[τ\] of
    /// the filter tick before it — the exact discrete form of −κPY_fᵀ(Y_fφ̂ − W\[τ\]) and of
    /// d(P⁻¹)/dt = −μP⁻¹ + κY_fᵀY_f over the two ticks it stands for (each row weighted
    /// 1/σ² = 2T_sκ), after P ← P/μ (bounded-gain forgetting).
    #[inline(always)]
    fn update_least_squares(
        &mut self,
        regressor: &Regressor<T>,
        filtered_error: &Vector3<T>,
        signals: &StepSignals<'_, T>,
        saturated: bool,
    ) -> Result<bool, StepError> {
        let filter_tick = self.filter.is_filter_tick();
        self.filter.stage(signals.trig, signals.theta_dot, signals.torque);
        if saturated && self.adaptive.config.freeze_when_saturated {
            self.filter.commit();
            return Ok(true);
        }
        // φ̂ + T_s P Yᵀr, P's columns (its rows) one after the other.
        let direction: [T; PARAMETER_COUNT] = regressor.transpose_times(filtered_error).into();
        let mut rate = [T::zero(); PARAMETER_COUNT];
        for (column, d) in self
            .covariance
            .as_slice()
            .chunks_exact(PARAMETER_COUNT)
            .zip(direction)
        {
            for (acc, p) in rate.iter_mut().zip(column) {
                *acc += *p * d;
            }
        }
        let mut estimate = self.adaptive.estimate;
        for (x, r) in estimate.iter_mut().zip(rate) {
            *x += r * self.period;
        }
        if !filter_tick && self.filter.settled() && self.composite.prediction_weight > T::zero() {
            // In place (a 576-byte copy would sit on every composite step's stack).
            self.measurement.update_out_of_line(
                &mut self.covariance,
                &mut estimate,
                self.filter.latest(),
                &self.adaptive.config.gamma,
            )?;
        }
        if !all_finite(estimate.iter().copied()) {
            return Err(StepError::Numerical);
        }
        let limited = self.adaptive.project(&mut estimate);
        self.adaptive.estimate = estimate;
        self.filter.commit();
        Ok(limited)
    }
}

/// What one measurement update of composite adaptation's least-squares gain weighs with, for
/// updates that each stand for `span` seconds: each row's equation-error variance
/// σ² = 1/(span·κ), the forgetting μ_min = e^{−span/memory} while P is small, and tr_max.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct MeasurementWeights<T> {
    row_variance: T,
    min_forgetting: T,
    max_trace: T,
}

impl<T: Real> MeasurementWeights<T> {
    /// The weights of `gain` with prediction weight κ for updates `span` seconds apart.
    pub(crate) fn new(gain: &LeastSquaresGain<T>, kappa: T, span: f64) -> Self {
        let kappa = kappa.to_f64();
        Self {
            row_variance: T::lit(if kappa > 0.0 { 1.0 / (span * kappa) } else { 1.0 }),
            min_forgetting: T::lit(libm::exp(-span / gain.memory.to_f64())),
            max_trace: gain.max_trace,
        }
    }

    /// Placeholders until the period is known (no update runs before `prepare`).
    fn unprepared() -> Self {
        Self {
            row_variance: T::one(),
            min_forgetting: T::one(),
            max_trace: T::one(),
        }
    }

    /// P ← P/μ (bounded-gain forgetting), then the measurement update of (P, φ̂) by Y_f, W\[τ\]
    /// of `sample` ([`absorb`], each row weighted 1/σ²). A refused update can leave P part-way:
    /// P is then reset to P(0) = diag(`prior`) (covariance resetting), so that a law that goes
    /// on is in a defined state, and the error is returned. Inlined into its caller (the
    /// background's job: measured 192 B less stack than a call); the servo-tick law calls
    /// [`Self::update_out_of_line`].
    #[inline(always)]
    pub(crate) fn update(
        &self,
        covariance: &mut Covariance<T>,
        estimate: &mut ParameterVector<T>,
        sample: &CompactSample<T>,
        prior: &ParameterVector<T>,
    ) -> Result<(), StepError> {
        let forgetting = bounded_forgetting(covariance.trace(), self.max_trace, self.min_forgetting);
        let absorbed = absorb(
            covariance,
            estimate,
            &sample.regressor.matrix(),
            &sample.torque,
            [self.row_variance; 3],
            forgetting,
        );
        if absorbed.is_err() {
            covariance.fill(T::zero());
            covariance.set_diagonal(prior);
            return Err(StepError::Numerical);
        }
        Ok(())
    }
    /// [`Self::update`] in a frame of its own: its 3×12 regressor and row temporaries then do
    /// not sit in that of every composite step (measured: the gain-Γ step's stack 752 B with
    /// them inlined).
    #[inline(never)]
    pub(crate) fn update_out_of_line(
        &self,
        covariance: &mut Covariance<T>,
        estimate: &mut ParameterVector<T>,
        sample: &CompactSample<T>,
        prior: &ParameterVector<T>,
    ) -> Result<(), StepError> {
        self.update(covariance, estimate, sample, prior)
    }
}

impl<T: Real> ParameterLaw<T> for Composite<T> {
    const ADAPTIVE: bool = true;

    fn validate(&self) -> Result<(), ConfigError> {
        self.adaptive.validate()?;
        self.composite.validate_with(self.adaptive.config())
    }

    fn prepare(&mut self, config: &ControllerConfig<T>) -> Result<(), ConfigError> {
        let filter = CompactFilter::new(
            config.geometry.gravity,
            self.composite.filter_bandwidth,
            config.sample_period,
        )
        .map_err(|_| ConfigError::Inconsistent("model.composite.prediction.filter_bandwidth"))?;
        self.adaptive.prepare(config)?;
        self.geometry = config.geometry;
        self.filter = filter;
        self.weight = -self.composite.prediction_weight;
        self.period = config.sample_period;
        self.covariance = Covariance::from_diagonal(&self.adaptive.config.gamma);
        if let Some(g) = &self.composite.least_squares_gain {
            let two_periods = 2.0 * config.sample_period.to_f64();
            self.measurement = MeasurementWeights::new(g, self.composite.prediction_weight, two_periods);
        }
        Ok(())
    }

    #[inline(always)]
    fn parameters(&self) -> &ParameterVector<T> {
        self.adaptive.parameters()
    }

    fn set_parameters(&mut self, phi: ParameterVector<T>) -> Result<(), ConfigError> {
        self.adaptive.set_parameters(phi)
    }

    /// The tracking part Γ Yᵀr (P Yᵀr with the least-squares gain, at the current P); the
    /// prediction part is [`Composite::prediction_rate`].
    fn rate(&self, regressor: &Regressor<T>, filtered_error: &Vector3<T>) -> ParameterVector<T> {
        self.gain_times(&regressor.transpose_times(filtered_error))
    }

    /// φ̂ₖ₊₁ = φ̂ₖ + T_s Γ(Yₖᵀrₖ − κY_fₖᵀ(Y_fₖφ̂ₖ − W\[τ\]ₖ)) (forward Euler as for the plain
    /// law, then the same projection), and the filter advanced by this tick's θ, θ̇ and τ. With
    /// anti-windup on and τ clipped φ̂ is held, but the filter still runs (its identity is
    /// about the clipped torque the arm received).
    #[inline(always)]
    fn update(
        &mut self,
        regressor: &Regressor<T>,
        filtered_error: &Vector3<T>,
        signals: &StepSignals<'_, T>,
        saturated: bool,
    ) -> Result<bool, StepError> {
        if self.composite.least_squares_gain.is_some() {
            return self.update_least_squares(regressor, filtered_error, signals, saturated);
        }
        let term = self.filter.prediction_term(
            signals.trig,
            signals.theta_dot,
            signals.torque,
            &self.adaptive.estimate,
            self.weight,
        );
        if saturated && self.adaptive.config.freeze_when_saturated {
            self.filter.commit();
            return Ok(true);
        }
        let mut direction: [T; PARAMETER_COUNT] = regressor.transpose_times(filtered_error).into();
        for (d, t) in direction.iter_mut().zip(<[T; PARAMETER_COUNT]>::from(term)) {
            *d += t;
        }
        let limited = self.adaptive.advance(direction)?;
        self.filter.commit();
        Ok(limited)
    }
}
