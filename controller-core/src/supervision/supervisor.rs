//! The supervisor: one call per tick turns the measurement, the applied torque and the model
//! into events that name a joint.
//!
//! # How the residual is judged, and why so
//!
//! The observer's r_o is low-passed once more (r_o passes the velocity noise at gain K_O·M;
//! the second pole removes most of it) and compared, per joint, not with zero but with its
//! own slow *baseline* (a 2 rad/s low-pass): the change d = r_f − b is what appeared
//! suddenly. The baseline is the measured error of the model handed to the observer along the
//! motion — with ±20 % parameters about 2.5 N·m on joint 1, varying over seconds — so it
//! plays the part of "thresholds scaled by the model's uncertainty" without a bound on that
//! uncertainty, which neither an identified φ nor the adaptive φ̂ comes with (φ̂ does not
//! converge to φ on a path that does not excite it). Collisions, drive faults and frozen
//! sensors change r_o within milliseconds; the baseline moves by 4 % in 20 ms, so they stand
//! out. What it cannot see: a force that grows slower than the baseline follows (a slow
//! squeeze, ≳ 1 s); the controller's tracking-error and torque limits must catch those.
//!
//! An *arming time* keeps residual events off at the start, while the filters and baseline
//! settle and the arm's start-up transient passes (with φ̂ handed in: until φ̂ has converged
//! along the path). Limits and the frozen check are armed from the first tick.
//!
//! A detection is a leaky counter per joint (+1 over the threshold, −1 under) reaching
//! `debounce_ticks`; the change is then classified once ([`crate::supervision::classify`]).
//! A load change is a change of the model, so it is taken into the model: the residual is
//! not judged for `load_settle_time` while the payload's transient passes, then the load is
//! fitted as a point mass at the tip (d ≈ −w·∂z/∂θ, least squares) and added to the φ the
//! observer uses, with p̂ re-seeded so that the residual carries on from its baseline. Without
//! that, the load's gravity would stay in the residual and vary along the path faster than
//! the baseline follows (seen: a false drive fault on joint 3 3.6 s after a 1 kg payload).
//!
//! # Cost (f32, per tick, no event)
//!
//! Observer ≈ 75 FPU operations; filter, baseline, change and thresholds ≈ 24; limits 9
//! compares; the frozen check 3 fingerprints and compares; counters; with a load taken in,
//! 9 multiply-adds more for the model. State: 64 B ([`Supervisor::STATE_BYTES`]).

use super::classify::{Classifier, Evidence};
use super::config::{LimitConfig, SupervisorConfig};
use super::event::{Event, EventKind, SensorFault};
use super::observer::ObserverGains;
use crate::error::ConfigError;
use crate::joint::Joint;
use crate::model::kinematics::Kinematics;
use crate::model::params::{ArmGeometry, ParameterVector};
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use nalgebra::Vector3;

/// One tick's measurement and what was applied.
#[derive(Clone, Copy, Debug)]
pub struct TickInput<'a, T: Real> {
    /// Sines and cosines at the measured θ (the controller step's).
    pub trig: &'a JointTrig<T>,
    /// Measured θ, rad.
    pub position: &'a Vector3<T>,
    /// Measured θ̇, rad/s.
    pub velocity: &'a Vector3<T>,
    /// The torque applied over the coming period (after clipping), N·m.
    pub applied_torque: &'a Vector3<T>,
    /// The model for the observer: an identified φ, the known φ, or the adaptive φ̂.
    pub parameters: &'a ParameterVector<T>,
}

/// What one tick found.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TickOutput<T: Real> {
    /// The filtered residual r_f ≈ τ_ext (plus the model's error), N·m.
    pub residual: [T; 3],
    /// d = r_f − baseline: what changed suddenly, N·m; compared with the thresholds.
    pub change: [T; 3],
    /// Residual events are armed (the arming time has passed).
    pub armed: bool,
    /// An event that fired on this tick, if any: each frozen reading, joint limit and
    /// over-speed once per joint, one residual incident (collision or drive fault), and every
    /// load change; until [`Supervisor::restart`].
    pub event: Option<Event>,
}

/// Constants prepared once from the configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Prepared<T> {
    observer: ObserverGains<T>,
    /// 1 − e^{−K_f T}.
    filter_gain: T,
    /// 1 − e^{−K_b T}.
    baseline_gain: T,
    threshold: [T; 3],
    debounce: u8,
    arming_ticks: u32,
    settle_ticks: u16,
    limits: LimitConfig<T>,
    /// `None`: no frozen check.
    frozen_ticks: Option<u16>,
    classifier: Classifier<T>,
    /// Take loads into the model.
    load_model: bool,
    /// The lumped parameters of 1 kg at the tip of link 3.
    unit_load: ParameterVector<T>,
}

/// Everything the supervisor carries from tick to tick (64 B in f32).
#[derive(Clone, Copy, Debug, PartialEq)]
struct State<T> {
    /// The observer's p̂.
    momentum_estimate: [T; 3],
    /// r_f.
    filtered: [T; 3],
    /// The baseline b.
    baseline: [T; 3],
    /// Ticks since the start (saturating).
    ticks: u32,
    /// The load taken into the model (a point mass at the tip), kg.
    load: T,
    /// 8-bit fingerprint of each joint's last (θ, θ̇) (a live reading repeats one by chance
    /// once in 256 ticks, three times running once in 1.7·10⁷).
    fingerprint: [u8; 3],
    /// Ticks each joint's reading has been frozen (saturating).
    frozen: [u16; 3],
    /// Ticks left in a load change's settle time.
    settle: u16,
    /// What was reported: frozen (bits 0–2), joint limit (3–5), over-speed (6–8) per joint,
    /// and the residual latch (bit 9).
    reported: u16,
    /// Leaky counters of the residual detection.
    residual_count: [u8; 3],
    /// Leaky counters of the limits (angle or speed).
    limit_count: [u8; 3],
    /// The observer has started.
    observer_started: bool,
}

/// Collision, load-change, sensor, joint-limit and over-speed detection; one
/// [`Supervisor::tick`] per servo tick, after the controller step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Supervisor<T: Real> {
    prepared: Prepared<T>,
    state: State<T>,
}

impl<T: Real> State<T> {
    /// The state before the first tick.
    fn initial() -> Self {
        Self {
            momentum_estimate: [T::zero(); 3],
            filtered: [T::zero(); 3],
            baseline: [T::zero(); 3],
            ticks: 0,
            load: T::zero(),
            fingerprint: [0; 3],
            frozen: [0; 3],
            settle: 0,
            reported: 0,
            residual_count: [0; 3],
            limit_count: [0; 3],
            observer_started: false,
        }
    }
}

/// Ticks in `seconds` at period `t`, rounded up, saturated to `max`.
fn ticks_of<T: Real>(seconds: T, t: T, max: u32) -> u32 {
    let n = libm::ceil((seconds / t).to_f64() - 1e-9);
    if n <= 0.0 {
        0
    } else if n >= f64::from(max) {
        max
    } else {
        n as u32
    }
}

/// The residual latch in `State::reported`.
const RESIDUAL_LATCH: u16 = 1 << 9;

/// This joint's bit among the frozen-reading bits (0–2).
#[inline(always)]
fn frozen_bit(joint: Joint) -> u16 {
    1 << joint.index()
}

/// This joint's joint-limit bit (3–5); its over-speed bit is this << 3.
#[inline(always)]
fn limit_bit(joint: Joint) -> u16 {
    1 << (3 + joint.index())
}

/// +1 (saturating at `limit`) if `over`, else −1 (floor 0).
#[inline(always)]
fn leaky(count: u8, over: bool, limit: u8) -> u8 {
    if over {
        if count < limit {
            count + 1
        } else {
            limit
        }
    } else {
        count.saturating_sub(1)
    }
}

/// 8 bits that change whenever θᵢ's or θ̇ᵢ's bits change.
#[inline(always)]
fn reading_fingerprint<T: Real>(angle: T, speed: T) -> u8 {
    let x = angle.fingerprint() ^ speed.fingerprint().rotate_left(16);
    let x = x ^ (x >> 16);
    (x ^ (x >> 8)) as u8
}

/// The lumped parameters a point mass of 1 kg at the tip of link 3 adds (the physical map of
/// `PhysicalParameters::to_lumped` with m₃ += m at lc₃ = l₃): β += (l₁²+l₂²+l₃², l₂²+l₃², l₃²),
/// p += (l₁l₂, l₁l₃, l₂l₃), a += (l₁, l₂, l₃).
fn unit_tip_load<T: Real>(geometry: &ArmGeometry<T>) -> ParameterVector<T> {
    let [l1, l2, l3] = geometry.link_lengths;
    let z = T::zero();
    ParameterVector::from([
        l1 * l1 + l2 * l2 + l3 * l3,
        l2 * l2 + l3 * l3,
        l3 * l3,
        l1 * l2,
        l1 * l3,
        l2 * l3,
        z,
        z,
        z,
        l1,
        l2,
        l3,
    ])
}

impl<T: Real> Supervisor<T> {
    /// Bytes of state carried from tick to tick (the configuration is constant).
    pub const STATE_BYTES: usize = core::mem::size_of::<State<T>>();

    /// Validates `config` and builds a supervisor whose first tick is tick 0.
    pub fn new(config: &SupervisorConfig<T>) -> Result<Self, ConfigError> {
        config.validate()?;
        let t = config.observer.sample_period;
        let r = &config.residual;
        let pole = |bandwidth: T| T::one() - (-bandwidth * t).exp_fast();
        let frozen_ticks = config
            .frozen_time
            .map(|s| ticks_of(s, t, u32::from(u16::MAX - 1)).max(2) as u16);
        Ok(Self {
            prepared: Prepared {
                observer: ObserverGains::new(&config.observer, config.geometry)?,
                filter_gain: pole(r.filter_bandwidth),
                baseline_gain: pole(r.baseline_bandwidth),
                threshold: r.threshold,
                debounce: r.debounce_ticks,
                arming_ticks: ticks_of(r.arming_time, t, u32::MAX),
                settle_ticks: ticks_of(r.load_settle_time, t, u32::from(u16::MAX - 1)).max(1) as u16,
                limits: config.limits,
                frozen_ticks,
                classifier: Classifier {
                    geometry: config.geometry,
                    threshold: r.threshold,
                    fit_squared: r.tip_force_fit * r.tip_force_fit,
                    cone_cos_squared: r.load_cone.cos() * r.load_cone.cos(),
                    isolation_ratio: r.isolation_ratio,
                    // A live reading changes every tick; three repeats are not chance.
                    frozen_evidence: 3,
                },
                load_model: r.load_model,
                unit_load: unit_tip_load(&config.geometry),
            },
            state: State::initial(),
        })
    }

    /// Starts over: the observer, filters, counters and reported events are cleared and the
    /// arming time runs again (after a stop, before the arm moves again).
    pub fn restart(&mut self) {
        self.state = State::initial();
    }

    /// The load taken into the observer's model so far, kg (0 unless a load change was
    /// detected with `load_model` on).
    pub fn load(&self) -> T {
        self.state.load
    }

    /// One servo tick, after the controller step (see [`TickInput`]). Never panics; a
    /// non-finite angle or speed counts as a limit violation.
    pub fn tick(&mut self, input: &TickInput<'_, T>) -> TickOutput<T> {
        let p = &self.prepared;
        let s = &mut self.state;
        let k = s.ticks;
        if s.settle == 1 {
            take_in_load(p, s, input);
        }
        let loaded;
        let model = if s.load != T::zero() {
            loaded = input.parameters + p.unit_load * s.load;
            &loaded
        } else {
            input.parameters
        };
        let raw = p.observer.update(
            &mut s.momentum_estimate,
            &mut s.observer_started,
            input.trig,
            input.velocity,
            input.applied_torque,
            model,
        );
        let mut filtered = Vector3::from(s.filtered);
        filtered += (raw - filtered) * p.filter_gain;
        let mut baseline = Vector3::from(s.baseline);
        let settling = s.settle > 0;
        if !settling {
            baseline += (filtered - baseline) * p.baseline_gain;
        }
        let change = filtered - baseline;
        let armed = k >= p.arming_ticks && !settling;

        // Leaky counters: residual change over its threshold, angle or speed out of limits.
        let l = &p.limits;
        let mut residual_fired = false;
        let mut limit_fired: Option<Joint> = None;
        for joint in Joint::ALL {
            let i = joint.index();
            let over = armed && joint.of(&change).abs() > joint.of_array(&p.threshold);
            let angle = joint.of(input.position);
            let speed = joint.of(input.velocity);
            let inside = joint.of_array(&l.lower) <= angle
                && angle <= joint.of_array(&l.upper)
                && speed.abs() <= joint.of_array(&l.max_speed);
            if let (Some(count), Some(limit)) = (s.residual_count.get_mut(i), s.limit_count.get_mut(i)) {
                let before = *count;
                *count = leaky(before, over, p.debounce);
                residual_fired |= before < p.debounce && *count == p.debounce;
                *limit = leaky(*limit, !inside, l.debounce_ticks);
                let unreported = s.reported & (limit_bit(joint) | limit_bit(joint) << 3) == 0;
                if *limit == l.debounce_ticks && unreported && limit_fired.is_none() {
                    limit_fired = Some(joint);
                }
            }
        }

        // Frozen readings.
        let mut frozen_fired: Option<Joint> = None;
        if let Some(n) = p.frozen_ticks {
            for joint in Joint::ALL {
                let i = joint.index();
                let fp = reading_fingerprint(joint.of(input.position), joint.of(input.velocity));
                if let (Some(last), Some(count)) = (s.fingerprint.get_mut(i), s.frozen.get_mut(i)) {
                    *count = if k > 0 && fp == *last {
                        count.saturating_add(1)
                    } else {
                        0
                    };
                    *last = fp;
                    if *count >= n && s.reported & frozen_bit(joint) == 0 && frozen_fired.is_none() {
                        frozen_fired = Some(joint);
                    }
                }
            }
        }

        // At most one event per tick; one that waits is reported on a later tick (its
        // condition holds until then: counters saturate, the frozen count keeps counting).
        let mut event = None;
        if let Some(joint) = frozen_fired {
            s.reported |= frozen_bit(joint);
            event = Some(Event {
                kind: EventKind::SensorInconsistent(SensorFault::FrozenReading),
                joint,
                tick: k,
            });
        }
        if event.is_none() {
            if let Some(joint) = limit_fired {
                let angle = joint.of(input.position);
                let within = joint.of_array(&l.lower) <= angle && angle <= joint.of_array(&l.upper);
                let (kind, bit) = if within {
                    (EventKind::OverSpeed, limit_bit(joint) << 3)
                } else {
                    (EventKind::JointLimit, limit_bit(joint))
                };
                if s.reported & bit == 0 {
                    s.reported |= bit;
                    event = Some(Event { kind, joint, tick: k });
                }
            }
        }
        if residual_fired {
            let (kind, joint) = p.classifier.classify(&Evidence {
                change: &change,
                torque: input.applied_torque,
                trig: input.trig,
                frozen: &s.frozen,
            });
            if kind == EventKind::LoadChange {
                // Not judged again within the settle time, so reported every time.
                s.residual_count = [0; 3];
                s.settle = p.settle_ticks.saturating_add(1);
                if event.is_none() {
                    event = Some(Event { kind, joint, tick: k });
                }
            } else if s.reported & RESIDUAL_LATCH == 0 && event.is_none() {
                // One residual incident until restart: what follows it (the contact's
                // release, the reaction's own motion) is a change too, not a new event.
                s.reported |= RESIDUAL_LATCH;
                if kind == EventKind::SensorInconsistent(SensorFault::FrozenReading) {
                    s.reported |= frozen_bit(joint);
                }
                event = Some(Event { kind, joint, tick: k });
            }
        }

        s.settle = s.settle.saturating_sub(1);
        s.filtered = filtered.into();
        s.baseline = baseline.into();
        s.ticks = k.saturating_add(1);
        TickOutput {
            residual: filtered.into(),
            change: change.into(),
            armed,
            event,
        }
    }
}

/// The end of a load change's settle time: the change since the event, d = r_f − b (the
/// baseline was held), is fitted as the weight w of a point mass at the tip, d ≈ −w ∂z/∂θ;
/// the mass w/g is added to the observer's model and p̂ re-seeded so that the residual is the
/// baseline again (what the old model gave without the load). With `load_model` off, the
/// change is only taken into the baseline.
fn take_in_load<T: Real>(p: &Prepared<T>, s: &mut State<T>, input: &TickInput<'_, T>) {
    let filtered = Vector3::from(s.filtered);
    let baseline = Vector3::from(s.baseline);
    let g = p.classifier.geometry.gravity;
    if !(p.load_model && g > T::zero()) {
        s.baseline = s.filtered;
        return;
    }
    let j = Kinematics::new(&p.classifier.geometry, input.trig, &Vector3::zeros()).jacobian;
    let dz = Vector3::new(j.m21, j.m22, j.m23);
    let weight = -dz.dot(&(filtered - baseline)) / dz.norm_squared();
    let load = s.load + weight / g;
    // A negative mass could make M indefinite; a lost load is not modelled.
    s.load = if load.finite() && load > T::zero() {
        load
    } else {
        T::zero()
    };
    let model = input.parameters + p.unit_load * s.load;
    p.observer.seed(
        &mut s.momentum_estimate,
        input.trig,
        input.velocity,
        &model,
        &baseline,
    );
    s.observer_started = true;
    s.filtered = s.baseline;
}
