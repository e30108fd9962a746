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
//! A detection is one leaky counter (+1 on a tick where any joint's change is over its
//! threshold, −1 otherwise) reaching `debounce_ticks`; the change is then classified once
//! ([`crate::supervision::classify`]), which names the joint.
//! A load change is a change of the model, so it is taken into the model: the residual is
//! not judged for `load_settle_time` while the payload's transient passes, then the load is
//! fitted as a point mass at the tip (d ≈ −w·∂z/∂θ, least squares) and added to the φ the
//! observer uses, with p̂ re-seeded so that the residual carries on from its baseline. Without
//! that, the load's gravity would stay in the residual and vary along the path faster than
//! the baseline follows (seen: a false drive fault on joint 3 3.6 s after a 1 kg payload).
//!
//! # Cost (f32, per tick, no event)
//!
//! Every tick: the observer (≈ 60 FPU operations and ≈ 35 loads), the residual filter and
//! change on three joints, one compare per threshold (an integer compare on the bits), one
//! debounce counter. One joint per tick, in four slots (joints 1, 2, 3, none): its baseline,
//! angle and speed limits and frozen check. The event logic is out of line (`#[cold]`).
//! Estimated with a throwaway QEMU (mps2-an386) harness at this commit, not yet a benchmark:
//! ≈ 300 instructions, about 115 of them the observer — over the 200. State: 64 B
//! ([`Supervisor::STATE_BYTES`], asserted by the tests).

use super::classify::{Classifier, Evidence};
use super::config::SupervisorConfig;
use super::event::{Event, EventKind, SensorFault};
use super::observer::{not_started, ObserverGains};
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
    /// 1 − e^{−4 K_b T}: each joint's baseline is updated every fourth tick.
    baseline_gain: T,
    threshold: [T; 3],
    debounce: u8,
    arming_ticks: u32,
    settle_ticks: u32,
    /// Centre and half-width of each joint's angle range: inside ⇔ |θ − centre| ≤ half.
    limit_centre: [T; 3],
    limit_half: [T; 3],
    max_speed: [T; 3],
    /// Visits (every fourth tick) a limit must be violated.
    limit_debounce: u8,
    /// Visits a reading must repeat to be frozen (`u16::MAX`: no frozen check).
    frozen_visits: u16,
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
    /// Ticks since the start, modulo 2³² (4.97 days at 10 kHz): wrapping, so that the slots
    /// keep turning (a saturated count would stop the visits on slot 3 for good).
    ticks: u32,
    /// Ticks until residual events are armed: the arming time at the start, a load change's
    /// settle time after one (one countdown, so an armed tick checks one word).
    hold: u32,
    /// The load taken into the model (a point mass at the tip), kg.
    load: T,
    /// Visits (every fourth tick) each joint's reading has repeated (saturating).
    frozen: [u16; 3],
    /// Flags: frozen (bits 0–2), joint limit (3–5) and over-speed (6–8) reported per joint;
    /// the residual latch (9); a load taken in (11).
    flags: u16,
    /// 8-bit fingerprint of each joint's (θ, θ̇) at its last visit (a live reading repeats
    /// one by chance once in 256 visits, three times running once in 1.7·10⁷).
    fingerprint: [u8; 3],
    /// Leaky counter of the residual detection: +1 on a tick with any joint over its
    /// threshold, −1 otherwise (the classification names the joint).
    residual_count: u8,
    /// Leaky counters of the limits (angle or speed; per visit).
    limit_count: [u8; 3],
}

impl<T: Real> State<T> {
    /// The state before the first tick, armed after `arming_ticks`.
    fn initial(arming_ticks: u32) -> Self {
        Self {
            momentum_estimate: not_started(),
            filtered: [T::zero(); 3],
            baseline: [T::zero(); 3],
            ticks: 0,
            hold: arming_ticks,
            load: T::zero(),
            frozen: [0; 3],
            flags: 0,
            fingerprint: [0; 3],
            residual_count: 0,
            limit_count: [0; 3],
        }
    }
}

/// Collision, load-change, sensor, joint-limit and over-speed detection; one
/// [`Supervisor::tick`] per servo tick, after the controller step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Supervisor<T: Real> {
    prepared: Prepared<T>,
    state: State<T>,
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

/// The residual latch in `State::flags`.
const RESIDUAL_LATCH: u16 = 1 << 9;
/// A load change's settle time is running (`State::hold` counts it down).
const SETTLING: u16 = 1 << 10;
/// A load is in the model.
const LOADED: u16 = 1 << 11;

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
        let l = &config.limits;
        let pole = |bandwidth: T| T::one() - (-bandwidth * t).exp_fast();
        let half = T::lit(0.5);
        let visit = t * T::lit(4.0);
        // A visit every fourth tick: times in visits, rounded up.
        let frozen_visits = match config.frozen_time {
            Some(s) => ticks_of(s, visit, u32::from(u16::MAX - 1)).max(2) as u16,
            None => u16::MAX,
        };
        Ok(Self {
            prepared: Prepared {
                observer: ObserverGains::new(&config.observer, config.geometry)?,
                filter_gain: pole(r.filter_bandwidth),
                baseline_gain: T::one() - (-r.baseline_bandwidth * visit).exp_fast(),
                threshold: r.threshold,
                debounce: r.debounce_ticks,
                arming_ticks: ticks_of(r.arming_time, t, u32::MAX),
                settle_ticks: ticks_of(r.load_settle_time, t, u32::MAX).max(1),
                limit_centre: Joint::ALL.map(|j| half * (j.of_array(&l.lower) + j.of_array(&l.upper))),
                limit_half: Joint::ALL.map(|j| half * (j.of_array(&l.upper) - j.of_array(&l.lower))),
                max_speed: l.max_speed,
                limit_debounce: l.debounce_visits,
                frozen_visits,
                classifier: Classifier {
                    geometry: config.geometry,
                    threshold: r.threshold,
                    fit_squared: r.tip_force_fit * r.tip_force_fit,
                    cone_cos_squared: r.load_cone.cos() * r.load_cone.cos(),
                    isolation_ratio: r.isolation_ratio,
                    // A live reading changes every visit; two repeats are not chance. With the
                    // check off (a sensor without noise) a still joint is not evidence.
                    frozen_evidence: if config.frozen_time.is_some() { 2 } else { u16::MAX },
                },
                load_model: r.load_model,
                unit_load: unit_tip_load(&config.geometry),
            },
            state: State::initial(ticks_of(r.arming_time, t, u32::MAX)),
        })
    }

    /// Starts over: the observer, filters, counters and reported events are cleared and the
    /// arming time runs again (after a stop, before the arm moves again).
    pub fn restart(&mut self) {
        self.state = State::initial(self.prepared.arming_ticks);
    }

    /// The filtered residual r_f ≈ τ_ext plus the model's error, N·m (after the last tick).
    pub fn residual(&self) -> [T; 3] {
        self.state.filtered
    }

    /// The load taken into the observer's model so far, kg (0 unless a load change was
    /// detected with `load_model` on).
    pub fn load(&self) -> T {
        self.state.load
    }

    /// One servo tick, after the controller step (see [`TickInput`]), while the drives
    /// deliver the torque passed in: once they are off and a brake holds the arm, the brake is
    /// an external torque to the observer — stop calling, and [`Supervisor::restart`] before
    /// the drives are enabled again. Never panics; a non-finite angle or speed counts as a
    /// limit violation.
    ///
    /// The residual is filtered and judged on every joint every tick; the slow baseline, the
    /// angle and speed limits and the frozen check visit one joint per tick in four slots
    /// (joints 1, 2, 3, none), so their debounce counts visits of 4 ticks.
    #[inline(always)]
    pub fn tick(&mut self, input: &TickInput<'_, T>) -> TickOutput<T> {
        let p = &self.prepared;
        let s = &mut self.state;
        let k = s.ticks;
        let hold = s.hold;
        let settling = s.flags & SETTLING != 0;
        if hold != 0 {
            if hold == 1 && settling {
                take_in_load(p, s, input.trig, input.velocity, input.parameters);
            }
            s.hold = hold - 1;
        }
        let armed = hold == 0;
        // One copy of the rest per model (with a load taken in or not): no merge of the two
        // observer updates in the middle of the tick.
        if s.flags & LOADED != 0 {
            self.judge::<true>(input, k, armed, settling)
        } else {
            self.judge::<false>(input, k, armed, settling)
        }
    }

    /// The tick after the countdown: observer, filter, the slot's visit, the residual test.
    #[inline(always)]
    fn judge<const LOADED_MODEL: bool>(
        &mut self,
        input: &TickInput<'_, T>,
        k: u32,
        armed: bool,
        settling: bool,
    ) -> TickOutput<T> {
        let p = &self.prepared;
        let s = &mut self.state;
        let raw = observe::<T, LOADED_MODEL>(p, s, input);

        let [f1, f2, f3] = s.filtered;
        let a = p.filter_gain;
        let (f1, f2, f3) = (
            f1 + (raw.x - f1) * a,
            f2 + (raw.y - f2) * a,
            f3 + (raw.z - f3) * a,
        );
        s.filtered = [f1, f2, f3];
        // This tick's joint: its baseline, angle and speed limits, frozen reading; one copy
        // of the visit per joint, so that every index in it is a constant.
        let slot = k & 3;
        let pending = match slot {
            0 => visit::<T, 0>(p, s, input, settling),
            1 => visit::<T, 1>(p, s, input, settling),
            2 => visit::<T, 2>(p, s, input, settling),
            _ => false,
        };
        let [b1, b2, b3] = s.baseline;
        let change = [f1 - b1, f2 - b2, f3 - b3];
        let [t1, t2, t3] = p.threshold;
        let [d1, d2, d3] = change;
        let over = (d1.beyond_bit(t1) | d2.beyond_bit(t2) | d3.beyond_bit(t3)) >> 31 != 0;
        // As in the visit: only a count that goes up can fire.
        let before = s.residual_count;
        let mut residual_fired = false;
        if armed & over {
            s.residual_count = leaky(before, true, p.debounce);
            residual_fired = s.residual_count == p.debounce && before < p.debounce;
        } else {
            s.residual_count = before.saturating_sub(1);
        }
        let event = if residual_fired || pending {
            let visited = Joint::from_index(slot as usize);
            let seen = Seen {
                trig: input.trig,
                position: input.position,
                applied_torque: input.applied_torque,
            };
            events(p, s, seen, visited, residual_fired)
        } else {
            None
        };
        s.ticks = k.wrapping_add(1);
        TickOutput { change, armed, event }
    }
}

/// Component `J` (a constant: no index computation, no bounds check).
#[inline(always)]
fn at<V: Copy, const J: usize>(v: &[V; 3]) -> V {
    let [a, b, c] = *v;
    match J {
        0 => a,
        1 => b,
        _ => c,
    }
}

/// Component `J`, to write.
#[inline(always)]
fn at_mut<V, const J: usize>(v: &mut [V; 3]) -> &mut V {
    let [a, b, c] = v;
    match J {
        0 => a,
        1 => b,
        _ => c,
    }
}

/// Component `J` of a vector.
#[inline(always)]
fn at_vector<T: Real, const J: usize>(v: &Vector3<T>) -> T {
    match J {
        0 => v.x,
        1 => v.y,
        _ => v.z,
    }
}

/// The visit of joint `J` (tick slot `J`): its baseline moves towards the filtered residual
/// (not while a load settles), its angle and speed are checked against the limits and its
/// reading against the last visit's. Returns whether an event may be due.
#[inline(always)]
fn visit<T: Real, const J: usize>(
    p: &Prepared<T>,
    s: &mut State<T>,
    input: &TickInput<'_, T>,
    settling: bool,
) -> bool {
    if !settling {
        let f = at::<T, J>(&s.filtered);
        let b = at_mut::<T, J>(&mut s.baseline);
        *b += (f - *b) * p.baseline_gain;
    }
    let angle = at_vector::<T, J>(input.position);
    let speed = at_vector::<T, J>(input.velocity);
    let outside = (angle - at::<T, J>(&p.limit_centre)).beyond_bit(at::<T, J>(&p.limit_half));
    let violated = (outside | speed.beyond_bit(at::<T, J>(&p.max_speed))) >> 31 != 0;
    // An event can only be due on a visit that counts up (a violation, a repeat).
    let count = at_mut::<u8, J>(&mut s.limit_count);
    let mut due = false;
    if violated {
        *count = leaky(*count, true, p.limit_debounce);
        due = *count == p.limit_debounce;
    } else {
        *count = count.saturating_sub(1);
    }
    // A joint's first visit compares with the initial fingerprint 0: a match by chance
    // (1 in 256) counts one repeat, which the next live reading clears. With the check off
    // (`frozen_visits` = u16::MAX) the count stops one short of it.
    let fp = reading_fingerprint(angle, speed);
    let last = at_mut::<u8, J>(&mut s.fingerprint);
    let frozen = at_mut::<u16, J>(&mut s.frozen);
    if fp == *last {
        if *frozen < u16::MAX - 1 {
            *frozen += 1;
        }
        due |= *frozen >= p.frozen_visits;
    } else {
        *frozen = 0;
    }
    *last = fp;
    due
}

/// The observer's residual with the model handed in, plus the load taken in (if any).
#[inline(always)]
fn observe<T: Real, const LOADED_MODEL: bool>(
    p: &Prepared<T>,
    s: &mut State<T>,
    input: &TickInput<'_, T>,
) -> Vector3<T> {
    if LOADED_MODEL {
        let loaded = input.parameters + p.unit_load * s.load;
        p.observer.update(
            &mut s.momentum_estimate,
            input.trig,
            input.velocity,
            input.applied_torque,
            &loaded,
        )
    } else {
        p.observer.update(
            &mut s.momentum_estimate,
            input.trig,
            input.velocity,
            input.applied_torque,
            input.parameters,
        )
    }
}

/// What the event path reads of the tick's input (passed by value: the inlined tick keeps
/// its input in registers, not as a `TickInput` in memory for this call).
#[derive(Clone, Copy)]
struct Seen<'a, T: Real> {
    trig: &'a JointTrig<T>,
    position: &'a Vector3<T>,
    applied_torque: &'a Vector3<T>,
}

/// The event (if any) of a tick on which a detection fired or a visited joint's limit or
/// frozen count is full. At most one per tick; one that waits is reported on a later tick
/// (its condition holds until then: counters saturate, the frozen count keeps counting).
#[cold]
#[inline(never)]
fn events<T: Real>(
    p: &Prepared<T>,
    s: &mut State<T>,
    input: Seen<'_, T>,
    visited: Option<Joint>,
    residual_fired: bool,
) -> Option<Event> {
    let k = s.ticks;
    if let Some(joint) = visited {
        let i = joint.index();
        let frozen = s.frozen.get(i).copied().unwrap_or(0);
        let limit = s.limit_count.get(i).copied().unwrap_or(0);
        if frozen >= p.frozen_visits && s.flags & frozen_bit(joint) == 0 {
            s.flags |= frozen_bit(joint);
            return Some(Event {
                kind: EventKind::SensorInconsistent(SensorFault::FrozenReading),
                joint,
                tick: k,
            });
        }
        if limit == p.limit_debounce {
            // Which limit: the angle's is checked again here, off the per-tick path.
            let outside = (joint.of(input.position) - joint.of_array(&p.limit_centre))
                .beyond(joint.of_array(&p.limit_half));
            let (kind, bit) = if outside {
                (EventKind::JointLimit, limit_bit(joint))
            } else {
                (EventKind::OverSpeed, limit_bit(joint) << 3)
            };
            if s.flags & bit == 0 {
                s.flags |= bit;
                return Some(Event { kind, joint, tick: k });
            }
        }
    }
    if !residual_fired {
        return None;
    }
    // This tick's change, d = r_f − b, from the state (as the tick computed it).
    let change = Vector3::from(s.filtered) - Vector3::from(s.baseline);
    let (kind, joint) = p.classifier.classify(&Evidence {
        change: &change,
        torque: input.applied_torque,
        trig: input.trig,
        frozen: &s.frozen,
    });
    if kind == EventKind::LoadChange {
        // Not judged again within the settle time, so reported every time.
        s.residual_count = 0;
        s.hold = p.settle_ticks;
        s.flags |= SETTLING;
        return Some(Event { kind, joint, tick: k });
    }
    if s.flags & RESIDUAL_LATCH != 0 {
        return None;
    }
    // One residual incident until restart: what follows it (the contact's release, the
    // reaction's own motion) is a change too, not a new event.
    s.flags |= RESIDUAL_LATCH;
    let is_frozen = kind == EventKind::SensorInconsistent(SensorFault::FrozenReading);
    let already = is_frozen && s.flags & frozen_bit(joint) != 0;
    if is_frozen {
        s.flags |= frozen_bit(joint);
    }
    (!already).then_some(Event { kind, joint, tick: k })
}
/// The end of a load change's settle time: the change since the event, d = r_f − b (the
/// baseline was held), is fitted as the weight w of a point mass at the tip, d ≈ −w ∂z/∂θ;
/// the mass w/g is added to the observer's model and p̂ re-seeded so that the residual is the
/// baseline again (what the old model gave without the load). With `load_model` off, the
/// change is only taken into the baseline.
#[cold]
#[inline(never)]
fn take_in_load<T: Real>(
    p: &Prepared<T>,
    s: &mut State<T>,
    trig: &JointTrig<T>,
    velocity: &Vector3<T>,
    parameters: &ParameterVector<T>,
) {
    s.flags &= !SETTLING;
    let filtered = Vector3::from(s.filtered);
    let baseline = Vector3::from(s.baseline);
    let g = p.classifier.geometry.gravity;
    if !(p.load_model && g > T::zero()) {
        s.baseline = s.filtered;
        return;
    }
    let j = Kinematics::new(&p.classifier.geometry, trig, &Vector3::zeros()).jacobian;
    let dz = Vector3::new(j.m21, j.m22, j.m23);
    let weight = -dz.dot(&(filtered - baseline)) / dz.norm_squared();
    let load = s.load + weight / g;
    // A negative mass could make M indefinite; a lost load is not modelled.
    s.load = if load.finite() && load > T::zero() {
        load
    } else {
        T::zero()
    };
    s.flags = if s.load > T::zero() {
        s.flags | LOADED
    } else {
        s.flags & !LOADED
    };
    let model = parameters + p.unit_load * s.load;
    p.observer
        .seed(&mut s.momentum_estimate, trig, velocity, &model, &baseline);
    s.filtered = s.baseline;
}
