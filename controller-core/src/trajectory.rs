//! Desired task-space trajectories x_d(t) with ẋ_d and ẍ_d (assumed bounded, Section III),
//! and the clock a servo loop samples them by.
//!
//! A loop that computes t = k·T_s in f32 loses time with uptime (past 2²⁴ ticks x_d moves in
//! stair-steps, and a 32-bit tick counter wraps after 4.97 days at 10 kHz). So each trajectory
//! says when it starts to repeat ([`Recurrence`]), and [`TrajectoryClock`] keeps integer ticks
//! and, past that point, only the phase within the period in fixed point: the time it hands to
//! [`Trajectory::sample`] is as precise after 30 days as after 10 s.

use crate::identification::excitation::FourierTrajectory;
use crate::scalar::Real;
use nalgebra::Vector2;

/// x_d, ẋ_d, ẍ_d at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesiredSample<T: Real> {
    /// x_d in m.
    pub position: Vector2<T>,
    /// ẋ_d in m/s.
    pub velocity: Vector2<T>,
    /// ẍ_d in m/s².
    pub acceleration: Vector2<T>,
}

impl<T: Real> DesiredSample<T> {
    /// A point held still.
    pub fn hold(position: Vector2<T>) -> Self {
        Self {
            position,
            velocity: Vector2::zeros(),
            acceleration: Vector2::zeros(),
        }
    }
}

/// A desired trajectory, sampled at time t (s).
pub trait Trajectory<T: Real> {
    /// x_d(t), ẋ_d(t), ẍ_d(t).
    fn sample(&self, t: T) -> DesiredSample<T>;

    /// When x_d starts to repeat, so that a [`TrajectoryClock`] can keep long times exact.
    /// The default, [`Recurrence::Never`], is always true but loses precision with uptime.
    fn recurrence(&self) -> Recurrence {
        Recurrence::Never
    }
}

/// From when on a trajectory repeats itself (times in s, in f64: computed once at set-up).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Recurrence {
    /// Nothing is known: the clock hands out t itself, whose f32 precision falls with uptime.
    Never,
    /// x_d(t + period) = x_d(t) for every t ≥ `from` (to rounding).
    Periodic {
        /// s, ≥ 0.
        from: f64,
        /// s, > 0.
        period: f64,
    },
    /// x_d(t) = x_d(`from`) for every t ≥ `from`.
    Constant {
        /// s, ≥ 0.
        from: f64,
    },
}

impl Recurrence {
    /// The time in [0, from + period) (or [0, from]) at which x_d equals x_d(t); t itself when
    /// nothing repeats. For host code that samples at f64 seconds.
    pub fn reduce(&self, t: f64) -> f64 {
        match *self {
            Recurrence::Periodic { from, period } if t > from => from + libm::fmod(t - from, period),
            Recurrence::Constant { from } if t > from => from,
            _ => t,
        }
    }
}

/// Fractional bits of the clock's fixed-point phase (units of 2⁻³² tick).
const PHASE_BITS: u32 = 32;
const ONE_TICK: u64 = 1 << PHASE_BITS;

/// How the clock reduces time, in ticks (fixed from the trajectory's [`Recurrence`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
enum Reduction {
    /// t = ticks · T_s.
    None,
    /// From tick `from` on, t = from·T_s + phase·2⁻³²·T_s with phase < `period` (2⁻³² tick).
    Periodic { from: u64, period: u64 },
    /// From tick `from` on, t = from·T_s.
    Constant { from: u64 },
}

/// The servo loop's time base: whole ticks of the sample period since the trajectory started
/// (a `u64`: no wrap within 58 million years at 10 kHz), and the time at which to sample the
/// trajectory, reduced exactly to its period (integer arithmetic, one add and one compare per
/// tick). Its only approximation is the period itself, rounded to 2⁻³² tick.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TrajectoryClock {
    sample_period: f64,
    sample_period_f32: f32,
    reduction: Reduction,
    ticks: u64,
    /// Ticks since the reduction's `from`, modulo its period, in 2⁻³² tick.
    phase: u64,
}

impl TrajectoryClock {
    /// A clock at tick 0 for sample period `sample_period` (s, > 0) and a trajectory that
    /// repeats as `recurrence` says. A period that is not finite, not positive or longer than
    /// 2³¹ ticks (2.5 days at 10 kHz) is not reduced ([`Recurrence::Never`]).
    pub fn new(sample_period: f64, recurrence: Recurrence) -> Self {
        let ticks_of = |s: f64| s / sample_period;
        let valid_start = |from: f64| from.is_finite() && from >= 0.0 && ticks_of(from) < 1e18;
        let reduction = if !(sample_period.is_finite() && sample_period > 0.0) {
            Reduction::None
        } else {
            match recurrence {
                Recurrence::Periodic { from, period }
                    if valid_start(from)
                        && period.is_finite()
                        && period > 0.0
                        && ticks_of(period) < 2_147_483_648.0 =>
                {
                    // Whole ticks at or after `from`; the period in fixed point, rounded.
                    let period = libm::round(ticks_of(period) * ONE_TICK as f64) as u64;
                    if period == 0 {
                        Reduction::None
                    } else {
                        Reduction::Periodic {
                            from: libm::ceil(ticks_of(from)) as u64,
                            period,
                        }
                    }
                }
                Recurrence::Constant { from } if valid_start(from) => Reduction::Constant {
                    from: libm::ceil(ticks_of(from)) as u64,
                },
                _ => Reduction::None,
            }
        };
        Self {
            sample_period,
            sample_period_f32: sample_period as f32,
            reduction,
            ticks: 0,
            phase: 0,
        }
    }

    /// Sets the clock to `ticks` ticks since the trajectory started (e.g. to resume, or to
    /// check a long uptime); one 128-bit remainder, not for every tick.
    pub fn set_ticks(&mut self, ticks: u64) {
        self.ticks = ticks;
        self.phase = match self.reduction {
            Reduction::Periodic { from, period } if ticks > from => {
                let since = u128::from(ticks - from) << PHASE_BITS;
                // The remainder is below `period`, a u64.
                (since % u128::from(period)) as u64
            }
            _ => 0,
        };
    }

    /// One tick later: integer adds, exact.
    #[inline]
    pub fn advance(&mut self) {
        self.ticks = self.ticks.wrapping_add(1);
        if let Reduction::Periodic { from, period } = self.reduction {
            if self.ticks > from {
                // phase < period < 2⁶³, so the sum cannot overflow.
                self.phase += ONE_TICK;
                if self.phase >= period {
                    self.phase -= period;
                }
            }
        }
    }

    /// Ticks since the trajectory started.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The sample period, s.
    pub fn sample_period(&self) -> f64 {
        self.sample_period
    }

    /// Seconds since the trajectory started (not reduced), ticks · T_s in f64.
    pub fn elapsed(&self) -> f64 {
        self.ticks as f64 * self.sample_period
    }

    /// The time to sample the trajectory at (reduced), s, in f64.
    pub fn time_f64(&self) -> f64 {
        match self.reduction {
            Reduction::Periodic { from, .. } if self.ticks >= from => {
                (from as f64 + self.phase as f64 / ONE_TICK as f64) * self.sample_period
            }
            Reduction::Constant { from } if self.ticks >= from => from as f64 * self.sample_period,
            _ => self.elapsed(),
        }
    }

    /// The time to sample the trajectory at (reduced), s, in f32 without any f64 arithmetic
    /// once the trajectory repeats (what the servo tick calls).
    #[inline]
    pub fn time_f32(&self) -> f32 {
        let t_s = self.sample_period_f32;
        match self.reduction {
            Reduction::Periodic { from, .. } if self.ticks >= from => {
                let whole = ticks_f32(from + (self.phase >> PHASE_BITS));
                let fraction = (self.phase as u32) as f32 * (1.0 / ONE_TICK as f32);
                (whole + fraction) * t_s
            }
            Reduction::Constant { from } if self.ticks >= from => ticks_f32(from) * t_s,
            _ => ticks_f32(self.ticks) * t_s,
        }
    }
}

/// `n as f32` through a 32-bit conversion (one instruction on an M4F) when it fits.
#[inline(always)]
fn ticks_f32(n: u64) -> f32 {
    match u32::try_from(n) {
        Ok(n) => n as f32,
        Err(_) => n as f32,
    }
}

/// The paper's circle (Section V), with its smooth start:
/// x_d = c + R (cos ωt, sin ωt)(1 − e^(−k t³)).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Circle<T> {
    /// Centre c in m.
    pub center: [T; 2],
    /// Radius R in m.
    pub radius: T,
    /// ω in rad/s.
    pub angular_rate: T,
    /// k in s⁻³ of the start-up ramp 1 − e^(−k t³) (0.3 in the paper).
    pub ramp_rate: T,
}

impl<T: Real> Circle<T> {
    /// c = (0.5, 0.5) m, R = 0.1 m, ω = 1 rad/s, k = 0.3 s⁻³.
    pub fn paper() -> Self {
        Self {
            center: [T::lit(0.5), T::lit(0.5)],
            radius: T::lit(0.1),
            angular_rate: T::one(),
            ramp_rate: T::lit(0.3),
        }
    }
}

/// k t³ past which e^(−k t³) underflows to exactly 0 in f64 (below −745.13) and in f32: the
/// ramp's g = 1, g′ = g″ = 0 exactly, so the circle repeats exactly, not just to rounding.
pub(crate) const RAMP_DONE: f64 = 746.0;

impl<T: Real> Trajectory<T> for Circle<T> {
    /// Periodic with 2π/|ω| once the start-up ramp is over (k t³ ≥ 746: 13.6 s for the
    /// paper's k = 0.3 s⁻³).
    fn recurrence(&self) -> Recurrence {
        let (k, w) = (self.ramp_rate.to_f64(), self.angular_rate.to_f64());
        if !(k.is_finite() && w.is_finite()) || k < 0.0 {
            return Recurrence::Never;
        }
        if k == 0.0 {
            // No ramp: 1 − e⁰ = 0, the circle never leaves its centre.
            return Recurrence::Constant { from: 0.0 };
        }
        let from = libm::cbrt(RAMP_DONE / k);
        if w == 0.0 {
            Recurrence::Constant { from }
        } else {
            Recurrence::Periodic {
                from,
                period: core::f64::consts::TAU / libm::fabs(w),
            }
        }
    }

    fn sample(&self, t: T) -> DesiredSample<T> {
        let k = self.ramp_rate;
        let w = self.angular_rate;
        let t2 = t * t;
        let ex = (-k * t2 * t).exp_fast();
        // g(t) = 1 − e^(−kt³) and its first two derivatives.
        let g = T::one() - ex;
        let g1 = T::lit(3.0) * k * t2 * ex;
        let g2 = (T::lit(6.0) * k * t - T::lit(9.0) * k * k * t2 * t2) * ex;
        let (s, c) = (w * t).sin_cos_fast();
        let r = self.radius;
        let u = Vector2::new(c, s);
        let u1 = Vector2::new(-s, c) * w;
        let u2 = -u * (w * w);
        DesiredSample {
            position: Vector2::new(self.center[0], self.center[1]) + u * (r * g),
            velocity: (u1 * g + u * g1) * r,
            acceleration: (u2 * g + u1 * (T::lit(2.0) * g1) + u * g2) * r,
        }
    }
}

/// A point-to-point move with quintic timing s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (zero velocity and
/// acceleration at both ends), holding `start` before `start_time` and `end` after.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct QuinticMove<T> {
    /// Start point in m.
    pub start: [T; 2],
    /// End point in m.
    pub end: [T; 2],
    /// Time the move begins, s.
    pub start_time: T,
    /// Duration of the move, s (> 0).
    pub duration: T,
}

impl<T: Real> Trajectory<T> for QuinticMove<T> {
    /// Constant from the end of the move on.
    fn recurrence(&self) -> Recurrence {
        let (start, d) = (self.start_time.to_f64(), self.duration.to_f64());
        if !(d > 0.0 && d.is_finite()) {
            Recurrence::Constant { from: 0.0 }
        } else if start.is_finite() {
            Recurrence::Constant {
                from: (start + d).max(0.0),
            }
        } else {
            Recurrence::Never
        }
    }

    fn sample(&self, t: T) -> DesiredSample<T> {
        let a = Vector2::new(self.start[0], self.start[1]);
        let b = Vector2::new(self.end[0], self.end[1]);
        let d = self.duration;
        if d <= T::zero() || !d.finite() {
            return DesiredSample::hold(b);
        }
        let tau = ((t - self.start_time) / d).max(T::zero()).min(T::one());
        let t2 = tau * tau;
        let t3 = t2 * tau;
        let s = t3 * (T::lit(10.0) - T::lit(15.0) * tau + T::lit(6.0) * t2);
        let s1 = t2 * (T::lit(30.0) - T::lit(60.0) * tau + T::lit(30.0) * t2) / d;
        let s2 = tau * (T::lit(60.0) - T::lit(180.0) * tau + T::lit(120.0) * t2) / (d * d);
        let delta = b - a;
        DesiredSample {
            position: a + delta * s,
            velocity: delta * s1,
            acceleration: delta * s2,
        }
    }
}

/// Any of the shipped trajectories, chosen at run time (externally tagged in serde:
/// `{ circle = { .. } }`, `{ hold = [x, z] }`).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum AnyTrajectory<T> {
    /// See [`Circle`].
    Circle(Circle<T>),
    /// See [`QuinticMove`].
    Quintic(QuinticMove<T>),
    /// Hold one point [x, z] in m.
    Hold([T; 2]),
    /// See [`FourierTrajectory`] (exciting motion for identification).
    Fourier(FourierTrajectory<T>),
}

impl<T: Real> Trajectory<T> for AnyTrajectory<T> {
    fn recurrence(&self) -> Recurrence {
        match self {
            AnyTrajectory::Circle(c) => c.recurrence(),
            AnyTrajectory::Quintic(q) => q.recurrence(),
            AnyTrajectory::Hold(_) => Recurrence::Constant { from: 0.0 },
            AnyTrajectory::Fourier(f) => f.recurrence(),
        }
    }

    fn sample(&self, t: T) -> DesiredSample<T> {
        match self {
            AnyTrajectory::Circle(c) => c.sample(t),
            AnyTrajectory::Quintic(q) => q.sample(t),
            AnyTrajectory::Hold(p) => DesiredSample::hold(Vector2::new(p[0], p[1])),
            AnyTrajectory::Fourier(f) => f.sample(t),
        }
    }
}

#[cfg(test)]
#[allow(clippy::panic, clippy::indexing_slicing)]
mod tests {
    use super::*;

    const T_S: f64 = 1e-4;
    const DAY: u64 = 86_400 * 10_000;

    fn circle_f32() -> Circle<f32> {
        Circle::paper()
    }

    /// |x_d(f32 circle at the clock's time) − x_d(f64 circle at ticks·T_s)|: position,
    /// velocity, acceleration.
    fn deviation(clock: &TrajectoryClock, time_f32: f32) -> [f64; 3] {
        let a = circle_f32().sample(time_f32);
        let b = Circle::<f64>::paper().sample(clock.elapsed());
        let d = |x: Vector2<f32>, y: Vector2<f64>| (x.map(f64::from) - y).norm();
        [
            d(a.position, b.position),
            d(a.velocity, b.velocity),
            d(a.acceleration, b.acceleration),
        ]
    }

    fn worst(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        [a[0].max(b[0]), a[1].max(b[1]), a[2].max(b[2])]
    }

    #[test]
    fn advancing_tick_by_tick_equals_setting_the_clock() {
        let mut clock = TrajectoryClock::new(T_S, circle_f32().recurrence());
        let mut reference = clock;
        // Across the ramp's end, several period wraps, and at 30 days and the u32 wrap.
        for start in [0, 30 * DAY, (1u64 << 32) - 10_000] {
            clock.set_ticks(start);
            for _ in 0..200_000 {
                clock.advance();
            }
            reference.set_ticks(start + 200_000);
            assert_eq!(clock, reference, "from tick {start}");
        }
    }

    #[test]
    fn the_circle_after_30_days_and_across_the_u32_wrap_is_as_precise_as_after_ten_seconds() {
        let mut clock = TrajectoryClock::new(T_S, circle_f32().recurrence());
        let mut fresh = [0.0; 3];
        for n in 0..200_000u64 {
            clock.set_ticks(n);
            fresh = worst(fresh, deviation(&clock, clock.time_f32()));
        }
        // f32 rounding of ‖x_d‖ ≈ 0.7 m is 6e-8 m; of the phase ω t at t ≈ 20 s, 2e-6 rad.
        assert!(fresh[0] < 3e-7 && fresh[1] < 3e-7 && fresh[2] < 3e-7, "{fresh:?}");
        for start in [30 * DAY, (1u64 << 32) - 10_000, 365 * DAY, 1u64 << 40] {
            let mut late = [0.0; 3];
            clock.set_ticks(start);
            for _ in 0..100_000 {
                clock.advance();
                late = worst(late, deviation(&clock, clock.time_f32()));
            }
            for i in 0..3 {
                assert!(
                    late[i] <= 1.5 * fresh[i] + 1e-8,
                    "at tick {start}: {late:?} vs fresh {fresh:?}"
                );
            }
            // What `ticks as f32 · T_s` gave instead (the bug this clock removes).
            let naive = deviation(&clock, clock.ticks() as f32 * T_S as f32);
            assert!(naive[0] > 1e-4, "{naive:?}");
        }
    }

    #[test]
    fn a_circle_sampled_at_t_and_at_t_plus_k_periods_agrees_to_f32_rounding() {
        let c = circle_f32();
        let r = c.recurrence();
        let Recurrence::Periodic { from, period } = r else {
            panic!("{r:?}")
        };
        assert!((from - libm::cbrt(RAMP_DONE / f64::from(c.ramp_rate))).abs() < 1e-12);
        assert_eq!(period, core::f64::consts::TAU);
        for i in 0..200 {
            let t = 6.0 + 0.37 * f64::from(i);
            let base = c.sample(r.reduce(t) as f32);
            for k in [1.0, 7.0, 1e3, 412_530.0, 1e7] {
                let later = c.sample(r.reduce(t + k * period) as f32);
                let d = (base.position - later.position).norm() + (base.velocity - later.velocity).norm();
                // t + k·P carries f64 rounding of 1e-16·kP: 1e-9 s at k = 10⁷.
                assert!(d < 4e-7, "t = {t}, k = {k}: {d}");
            }
        }
    }

    #[test]
    fn moves_and_holds_are_constant_after_their_end() {
        let q = QuinticMove {
            start: [0.5f32, 0.5],
            end: [0.6, 0.4],
            start_time: 1.0,
            duration: 2.0,
        };
        assert_eq!(q.recurrence(), Recurrence::Constant { from: 3.0 });
        let mut clock = TrajectoryClock::new(T_S, q.recurrence());
        clock.set_ticks(30 * DAY);
        assert_eq!(clock.time_f32(), 3.0);
        assert_eq!(
            q.sample(clock.time_f32()),
            DesiredSample::hold(Vector2::new(0.6, 0.4))
        );
        assert_eq!(
            AnyTrajectory::<f32>::Hold([0.1, 0.2]).recurrence(),
            Recurrence::Constant { from: 0.0 }
        );
        // Nothing known: the clock hands out t itself.
        let mut clock = TrajectoryClock::new(T_S, Recurrence::Never);
        clock.set_ticks(12_345);
        assert!((clock.time_f64() - 1.2345).abs() < 1e-12);
    }
}
