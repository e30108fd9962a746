//! Stop categories 1 and 2 (IEC 60204-1; SS1 / SS2 of IEC 61800-5-2): decelerate every joint
//! to rest with bounded torque while compensating gravity with the model handed in; then
//! brake and torque off (Stop1), or hold the position (Stop2).
//!
//! All joints follow one synchronized ramp from their measured speeds v₀ to rest in
//! T_s = maxᵢ |v₀ᵢ|/aᵢ (so the arm keeps its instantaneous direction of motion and stops
//! where v₀T_s/2 takes it), tracked by τ = G(θ) + K_p(θ_ref − θ) + K_v(v_ref − θ̇), clipped to the
//! torque limits. No inertia feed-forward: the model handed in may be the adaptive φ̂, whose
//! inertia is not identified on a non-exciting path (its gravity is).
//!
//! A sensor stop (`distrusted`): that joint's reading is replaced by its value at the start
//! (its last trusted one) and zero speed, it gets only the gravity torque at that angle, rest
//! is judged on the other joints, and the stop always ends in brake and torque off (holding
//! needs the sensor).
//!
//! Phases: `Decelerating` → (ramp done and at rest for `rest_time`) → Stop1: `Braking` (hold
//! while the brake engages) → `Off`; Stop2: `Holding`. Not at rest `max_settle_time` after the
//! ramp: `Off` (Stop0).

use super::{Command, ReactionInput};
use crate::joint::Joint;
use crate::model::dynamics::gravity;
use crate::model::params::{ArmGeometry, DynamicParameters};
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use nalgebra::Vector3;

/// Gains and times of the controlled stops.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StopConfig<T> {
    /// Largest deceleration per joint, rad/s².
    pub deceleration: [T; 3],
    /// K_p, N·m/rad.
    pub position_gain: [T; 3],
    /// K_v, N·m·s/rad (mind the sampled-data limit T_s·K_v/λ_min(M) < 2).
    pub velocity_gain: [T; 3],
    /// At rest: every trusted |θ̇ᵢ| below this, rad/s (well above the velocity noise, or
    /// rest is never seen and the stop ends in Stop0 after `max_settle_time`) ...
    pub rest_speed: T,
    /// ... for this long, s.
    pub rest_time: T,
    /// Not at rest this long after the ramp ended: Stop0, s.
    pub max_settle_time: T,
    /// Stop1 holds this long after commanding the brake, before torque off, s.
    pub brake_engage_time: T,
}

/// Which controlled stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum StopCategory {
    /// Decelerate, brake, torque off.
    One,
    /// Decelerate and hold.
    Two,
}

/// Where a controlled stop is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum StopPhase {
    /// Following the ramp to rest.
    Decelerating,
    /// At rest, holding while the brake engages (Stop1).
    Braking,
    /// Torque off, brake on (the end of Stop1, or a stop that did not settle).
    Off,
    /// At rest, holding the position (Stop2).
    Holding,
}

/// The constants a stop runs on, prepared once.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub(crate) struct StopGains<T> {
    pub config: StopConfig<T>,
    pub geometry: ArmGeometry<T>,
    pub torque_limit: [T; 3],
    pub sample_period: T,
    pub rest_ticks: u32,
    pub brake_ticks: u32,
}

/// A controlled stop (category 1 or 2) in progress.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ControlledStop<T: Real> {
    category: StopCategory,
    distrusted: Option<Joint>,
    phase: StopPhase,
    start_position: [T; 3],
    start_velocity: [T; 3],
    /// T_s, s (≥ one period).
    ramp_time: T,
    /// Time since the start, s (kept as a float: no integer → float conversion per tick).
    time: T,
    /// Ticks at rest in a row.
    rest: u32,
    /// Ticks in the current phase.
    in_phase: u32,
}

/// τ = G(θ) + K_p(θ_ref − θ) + K_v(v_ref − θ̇), clipped; joints in `no_feedback` get G only.
#[allow(clippy::too_many_arguments)]
pub(crate) fn servo_torque<T: Real>(
    geometry: &ArmGeometry<T>,
    parameters: &DynamicParameters<T>,
    trig: &JointTrig<T>,
    position: &Vector3<T>,
    velocity: &Vector3<T>,
    reference: (&[T; 3], &[T; 3]),
    gains: (&[T; 3], &[T; 3]),
    torque_limit: &[T; 3],
    no_feedback: Option<Joint>,
) -> Vector3<T> {
    let g = gravity(geometry, parameters, trig);
    let (theta_ref, v_ref) = reference;
    let (k_p, k_v) = gains;
    Vector3::from(Joint::ALL.map(|j| {
        let feedback = if no_feedback == Some(j) {
            T::zero()
        } else {
            j.of_array(k_p) * (j.of_array(theta_ref) - j.of(position))
                + j.of_array(k_v) * (j.of_array(v_ref) - j.of(velocity))
        };
        (j.of(&g) + feedback).clip(j.of_array(torque_limit)).0
    }))
}

impl<T: Real> ControlledStop<T> {
    /// Starts from the measurement in `input` (θ₀, v₀; the distrusted joint's v₀ is 0).
    pub(crate) fn start(
        gains: &StopGains<T>,
        category: StopCategory,
        distrusted: Option<Joint>,
        input: &ReactionInput<'_, T>,
    ) -> Self {
        let start_velocity = Joint::ALL.map(|j| {
            if distrusted == Some(j) {
                T::zero()
            } else {
                j.of(input.velocity)
            }
        });
        let ramp_time = Joint::ALL.into_iter().fold(gains.sample_period, |t, j| {
            let need = (j.of_array(&start_velocity) / j.of_array(&gains.config.deceleration)).abs();
            if need > t {
                need
            } else {
                t
            }
        });
        Self {
            category,
            distrusted,
            phase: StopPhase::Decelerating,
            start_position: (*input.position).into(),
            start_velocity,
            ramp_time,
            time: T::zero(),
            rest: 0,
            in_phase: 0,
        }
    }

    /// Where the stop is.
    pub fn phase(&self) -> StopPhase {
        self.phase
    }

    /// The joint whose sensor is not used, if any.
    pub fn distrusted(&self) -> Option<Joint> {
        self.distrusted
    }

    /// The stop's ramp duration T_s, s.
    pub fn ramp_time(&self) -> T {
        self.ramp_time
    }

    /// The reference (θ_ref, v_ref) at time t into the stop.
    fn reference(&self, t: T) -> ([T; 3], [T; 3]) {
        let ts = self.ramp_time;
        let half = T::lit(0.5);
        let (done, left) = if t < ts {
            (t - half * t * t / ts, T::one() - t / ts)
        } else {
            (half * ts, T::zero())
        };
        let theta =
            Joint::ALL.map(|j| j.of_array(&self.start_position) + j.of_array(&self.start_velocity) * done);
        let v = Joint::ALL.map(|j| j.of_array(&self.start_velocity) * left);
        (theta, v)
    }

    /// One tick: the command, and the phase moves on.
    pub(crate) fn tick(&mut self, gains: &StopGains<T>, input: &ReactionInput<'_, T>) -> Command<T> {
        if self.phase == StopPhase::Off {
            return Command::off();
        }
        let t = self.time;
        self.time += gains.sample_period;
        self.in_phase = self.in_phase.saturating_add(1);
        // The distrusted joint: its start angle and zero speed instead of its reading.
        let (position, velocity, trig) = match self.distrusted {
            Some(j) => {
                let mut p = *input.position;
                let mut v = *input.velocity;
                let held = j.of_array(&self.start_position);
                p = j.add_to(&p, held - j.of(&p));
                v = j.add_to(&v, -j.of(&v));
                (p, v, JointTrig::new(&p))
            }
            None => (*input.position, *input.velocity, *input.trig),
        };
        let at_rest = Joint::ALL
            .into_iter()
            .filter(|j| self.distrusted != Some(*j))
            .all(|j| j.of(&velocity).abs() < gains.config.rest_speed);
        self.rest = if at_rest { self.rest.saturating_add(1) } else { 0 };
        let ramp_done = t >= self.ramp_time;
        match self.phase {
            StopPhase::Decelerating if ramp_done && self.rest >= gains.rest_ticks => {
                self.phase = match (self.category, self.distrusted) {
                    (StopCategory::Two, None) => StopPhase::Holding,
                    _ => StopPhase::Braking,
                };
                self.in_phase = 0;
            }
            StopPhase::Decelerating if t >= self.ramp_time + gains.config.max_settle_time => {
                self.phase = StopPhase::Off;
                return Command::off();
            }
            StopPhase::Braking if self.in_phase >= gains.brake_ticks => {
                self.phase = StopPhase::Off;
                return Command::off();
            }
            _ => {}
        }
        let (theta_ref, v_ref) = self.reference(t);
        let parameters = DynamicParameters::from_vector(input.parameters);
        let torque = servo_torque(
            &gains.geometry,
            &parameters,
            &trig,
            &position,
            &velocity,
            (&theta_ref, &v_ref),
            (&gains.config.position_gain, &gains.config.velocity_gain),
            &gains.torque_limit,
            self.distrusted,
        );
        Command {
            torque,
            brake: self.phase == StopPhase::Braking,
            drive_enabled: true,
        }
    }
}
