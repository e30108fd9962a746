//! Composite adaptation split between the servo tick and a background task: the servo tick
//! runs the adaptive torque (34) with the estimate it holds and only *sums* what the update
//! needs; once per block of N ticks a lower-priority task (an RTIC software task, a thread,
//! or simply the next call in a simulation) turns the block into an increment of φ̂.
//!
//! | half | type | per call |
//! |---|---|---|
//! | servo tick, inside [`crate::Controller`] | [`SplitComposite`] (a [`ParameterLaw`]) | Σ of the fifteen filter signals, of τ and of Yᵀr |
//! | background, once per block | [`CompositeBackground`] | W of the block averages ([`crate::identification::block_filter`]), φ̂ += T_s·gain·ΣYᵀr, the prediction term or the least-squares measurement update |
//!
//! The messages are plain values: [`SplitComposite::take_block`] hands over a
//! [`CompositeBlock`] (with the φ̂ it was taken at), [`CompositeBackground::process`] returns
//! an [`EstimateIncrement`], [`SplitComposite::apply_increment`] adds it. Between two
//! increments φ̂ does not move (the servo tick never writes it), so an increment computed
//! from the block's φ̂ applies exactly; one computed before [`ParameterLaw::set_parameters`]
//! is ignored (the block's `generation`).
//!
//! # The law it samples
//!
//! Per block of h = N·T_s: φ̂ ← φ̂ + T_s·G·Σₖ Yₖᵀrₖ (the same sum of tracking terms the
//! per-tick law applies one by one), then with the filtered block data the prediction part:
//! −hκ G Y_fᵀ(Y_fφ̂ − W\[τ\]) for the gain G = Γ, or the least-squares measurement update (each
//! row weighted 1/σ² = hκ, forgetting per block e^{−h/memory}, bounded) for G = P. It is
//! [`super::adaptation::Composite`]'s law with the tracking term applied once per block
//! instead of once per tick and W preceded by the block average B (the identity W\[B\[τ\]\] =
//! Y_f φ, hence the Lyapunov argument, is unchanged: see the block filter). What it costs: φ̂
//! moves once per block, up to one block late. Under anti-windup the ticks with τ clipped add no
//! Yᵀr, but the prediction part of their block still runs (its identity is about the clipped
//! torque the arm received), where the per-tick law holds φ̂ entirely on such a tick.
//!
//! # Overruns
//!
//! If the background has not taken a block when the next one is due to close, the block
//! being built grows until it can close (its sums lose nothing). The background sees a block
//! longer than N, applies its tracking sum, restarts the filter from that block (the
//! prediction term pauses for 7/λ) and counts it ([`CompositeBackground::restarts`]).

mod background;

pub use background::CompositeBackground;

use super::adaptation::{AdaptationConfig, Adaptive, CompositeConfig, ParameterLaw, StepSignals};
use super::config::ControllerConfig;
use super::controller::Controller;
use super::null_space::NullSpace;
use crate::error::{ConfigError, StepError};
use crate::identification::compact_filter::{inputs, SIGNALS};
use crate::model::params::{ParameterVector, PARAMETER_COUNT};
use crate::model::regressor::Regressor;
use crate::scalar::{all_finite, Real};
use nalgebra::Vector3;

/// What the servo ticks of one block hand to the background.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompositeBlock<T: Real> {
    /// Σ of the fifteen filter signals over the block's ticks: by the midpoint rule the
    /// integral ∫u dt / T_s over the block's span, from half a period before its first tick to
    /// half a period after its last.
    pub signals: [T; SIGNALS],
    /// ∫τ dt / T_s over the same span, N·m: the torques held over the block's periods, the
    /// one of its last tick and the one before its first tick each counted half (exact for a
    /// held torque).
    pub torque: Vector3<T>,
    /// Σ Yₖᵀrₖ over the block's ticks (ticks with τ clipped left out under anti-windup).
    pub tracking: [T; PARAMETER_COUNT],
    /// Servo ticks in the block: N, or more after an overrun.
    pub ticks: u32,
    /// φ̂ when the block was taken.
    pub estimate: ParameterVector<T>,
    /// How many times φ̂ had been replaced when the block was taken.
    pub generation: u32,
}

/// What the background hands back: φ̂ ← φ̂ + `delta`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimateIncrement<T: Real> {
    /// The change of φ̂.
    pub delta: ParameterVector<T>,
    /// The block's `generation`: an increment of an older generation is ignored.
    pub generation: u32,
}

/// The sums of one block.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Sums<T> {
    signals: [T; SIGNALS],
    torque: Vector3<T>,
    tracking: [T; PARAMETER_COUNT],
    ticks: u32,
}

impl<T: Real> Sums<T> {
    fn zero() -> Self {
        Self {
            signals: [T::zero(); SIGNALS],
            torque: Vector3::zeros(),
            tracking: [T::zero(); PARAMETER_COUNT],
            ticks: 0,
        }
    }
}

/// The servo half of split composite adaptation (see the module): the adaptive controller
/// (34) with φ̂ held between increments, and per tick the sums of a [`CompositeBlock`].
///
/// Two buffers of sums: the tick adds to one; closing a block switches to the other (zeroed
/// when the background took its last block), so a closing tick does hardly more than any
/// other. If the other still waits (the background overran), the block being built grows
/// instead (see the module).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SplitComposite<T: Real> {
    adaptive: Adaptive<T>,
    composite: CompositeConfig<T>,
    /// g, m/s² (set by `prepare`).
    gravity: T,
    /// N (`composite.background_ticks`, unwrapped once for the tick).
    block_ticks: u32,
    sums: [Sums<T>; 2],
    /// Which of `sums` is being built: the second (`true`) or the first.
    second: bool,
    /// The other holds a closed block the background has not taken.
    waiting: bool,
    generation: u32,
}

impl<T: Real> SplitComposite<T> {
    /// The servo half, starting at φ̂(0); `composite.background_ticks` must be set.
    pub fn new(adaptation: AdaptationConfig<T>, composite: CompositeConfig<T>) -> Self {
        Self {
            adaptive: Adaptive::new(adaptation),
            composite,
            gravity: T::zero(),
            block_ticks: composite.background_ticks.unwrap_or(0),
            sums: [Sums::zero(); 2],
            second: false,
            waiting: false,
            generation: 0,
        }
    }

    /// Γ, φ̂(0), anti-windup and bounds.
    pub fn config(&self) -> &AdaptationConfig<T> {
        self.adaptive.config()
    }

    /// λ, κ, the gain and N.
    pub fn composite(&self) -> &CompositeConfig<T> {
        &self.composite
    }

    /// The closed block, if one is waiting, with the φ̂ of now (the background's input); its
    /// buffer is cleared for the block after the one being built.
    pub fn take_block(&mut self) -> Option<CompositeBlock<T>> {
        if !self.waiting {
            return None;
        }
        self.waiting = false;
        let (_, closed) = self.buffers();
        let s = core::mem::replace(closed, Sums::zero());
        Some(CompositeBlock {
            signals: s.signals,
            torque: s.torque,
            tracking: s.tracking,
            ticks: s.ticks,
            estimate: self.adaptive.estimate,
            generation: self.generation,
        })
    }

    /// φ̂ ← φ̂ + δ, projected onto the box if any; returns whether the projection acted. An
    /// increment of an older generation (φ̂ replaced since its block was taken) is ignored;
    /// a non-finite result is refused with φ̂ unchanged.
    pub fn apply_increment(&mut self, increment: &EstimateIncrement<T>) -> Result<bool, StepError> {
        if increment.generation != self.generation {
            return Ok(false);
        }
        let mut next = self.adaptive.estimate + increment.delta;
        if !all_finite(next.iter().copied()) {
            return Err(StepError::Numerical);
        }
        let limited = self.adaptive.project(&mut next);
        self.adaptive.estimate = next;
        Ok(limited)
    }

    /// Ticks in the block being built.
    pub fn ticks_in_block(&self) -> u32 {
        let [first, second] = &self.sums;
        if self.second {
            second.ticks
        } else {
            first.ticks
        }
    }

    /// (the block being built, the other).
    #[inline(always)]
    fn buffers(&mut self) -> (&mut Sums<T>, &mut Sums<T>) {
        let [first, second] = &mut self.sums;
        if self.second {
            (second, first)
        } else {
            (first, second)
        }
    }

    /// Whether a closed block waits for the background.
    pub fn block_waiting(&self) -> bool {
        self.waiting
    }

    /// Closes the block being built after its last tick, whose torque τ is then split: half
    /// to this block, half to the next (see [`CompositeBlock::torque`]). With the other buffer
    /// still waiting, nothing happens: the block grows.
    #[inline(always)]
    fn close(&mut self, torque: &Vector3<T>) {
        if self.waiting {
            return;
        }
        let half = torque * T::lit(0.5);
        let (done, next) = self.buffers();
        done.torque -= half;
        next.torque = half;
        self.second = !self.second;
        self.waiting = true;
    }
}

impl<T: Real, N: NullSpace<T>> Controller<T, SplitComposite<T>, N> {
    /// [`SplitComposite::take_block`] of this controller's law: for the background.
    pub fn take_composite_block(&mut self) -> Option<CompositeBlock<T>> {
        self.parameter_law_mut().take_block()
    }

    /// [`SplitComposite::apply_increment`] of this controller's law: the background's answer.
    pub fn apply_composite_increment(&mut self, increment: &EstimateIncrement<T>) -> Result<bool, StepError> {
        self.parameter_law_mut().apply_increment(increment)
    }
}

impl<T: Real> ParameterLaw<T> for SplitComposite<T> {
    const ADAPTIVE: bool = true;

    fn validate(&self) -> Result<(), ConfigError> {
        self.adaptive.validate()?;
        self.composite.validate_with(self.adaptive.config())?;
        match self.composite.background_ticks {
            Some(_) => Ok(()),
            None => Err(ConfigError::Inconsistent(
                "model.composite.prediction.background_ticks",
            )),
        }
    }

    fn prepare(&mut self, config: &ControllerConfig<T>) -> Result<(), ConfigError> {
        // The background's settings must fit the period too: checked here, once.
        CompositeBackground::new(self.adaptive.config(), &self.composite, config)?;
        self.adaptive.prepare(config)?;
        self.gravity = config.geometry.gravity;
        Ok(())
    }

    #[inline(always)]
    fn parameters(&self) -> &ParameterVector<T> {
        self.adaptive.parameters()
    }

    /// Replaces φ̂; an increment in flight is then ignored.
    fn set_parameters(&mut self, phi: ParameterVector<T>) -> Result<(), ConfigError> {
        self.adaptive.set_parameters(phi)?;
        self.generation = self.generation.wrapping_add(1);
        Ok(())
    }

    /// Γ Yᵀr: the tracking part with the gain Γ (the least-squares P lives in the background;
    /// the continuous-time law is [`super::adaptation::Composite`]'s).
    fn rate(&self, regressor: &Regressor<T>, filtered_error: &Vector3<T>) -> ParameterVector<T> {
        self.adaptive.rate(regressor, filtered_error)
    }

    /// Adds this tick to the block: its fifteen signals (from the measured θ, θ̇), the τ it
    /// returns (held until the next tick) and Yᵀr (left out when τ was clipped and anti-windup
    /// is on: returns `true` then); the N-th tick closes the block. φ̂ does not move here
    /// ([`Self::apply_increment`]).
    #[inline(always)]
    fn update(
        &mut self,
        regressor: &Regressor<T>,
        filtered_error: &Vector3<T>,
        signals: &StepSignals<'_, T>,
        saturated: bool,
    ) -> Result<bool, StepError> {
        let frozen = saturated && self.adaptive.config.freeze_when_saturated;
        let u = inputs(signals.trig, signals.theta_dot, self.gravity);
        let direction: [T; PARAMETER_COUNT] = regressor.transpose_times(filtered_error).into();
        let (b, _) = self.buffers();
        for (s, x) in b.signals.iter_mut().zip(u) {
            *s += x;
        }
        b.torque += signals.torque;
        if !frozen {
            for (s, d) in b.tracking.iter_mut().zip(direction) {
                *s += d;
            }
        }
        b.ticks = b.ticks.saturating_add(1);
        if b.ticks >= self.block_ticks {
            self.close(signals.torque);
        }
        Ok(frozen)
    }
}
