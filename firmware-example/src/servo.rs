//! The board-independent servo loop: sample encoders → estimate velocity → controller step →
//! motor outputs → supervisor, with fault latching, reactions that stop the arm, a deadline
//! and the start-up stability gate.

use crate::encoders::{Encoders, Error as _};
use crate::fault::{ArmError, ConfigureError, Fault, SampleError};
use crate::motor::MotorCommand;
use crate::motors::{Error as _, Motors};
use crate::supervision::{fault_of, Supervised, Supervision};
use crate::timing::TaskTimer;
use crate::velocity::TrackingObserver;
use controller_core::model::trig::JointTrig;
use controller_core::stability::{check_sampled_data, ActuationDelay, JointRange, SampledDataReport};
use controller_core::supervision::{Event, EventKind, ReactionInput, SensorFault, Supervisor, TickInput};
use controller_core::{
    CompositeBlock, ConfigError, Controller, ControllerConfig, DesiredSample, DynamicParameters,
    EstimateIncrement, Flags, Joint, NullSpace, ParameterLaw, ParameterVector, SplitComposite, StepError,
    StepOutput, Trajectory, TrajectoryClock,
};
use nalgebra::{Vector2, Vector3};

/// The servo period the trajectory clock counts in, s. An f32 cannot hold 1/10 000 s (it
/// holds 1.000000047·10⁻⁴, which would put x_d 0.12 s ahead after 30 days), so when T_s is
/// the f32 rounding of 1/N s for a whole rate of N Hz — what a timer gives — the clock uses
/// 1/N exactly; any other T_s as it is.
pub fn clock_period(sample_period: f32) -> f64 {
    let period = f64::from(sample_period);
    let rate = libm::round(1.0 / period);
    if rate >= 1.0 && (1.0 / rate) as f32 == sample_period {
        1.0 / rate
    } else {
        period
    }
}

/// How the start-up gate checks the gains against the rate (see
/// [`controller_core::stability`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StabilityGate {
    /// The arm's nominal dynamic parameters (the plant's, not the adaptive estimate φ̂).
    pub nominal: DynamicParameters<f32>,
    /// The joint range the arm can reach (where λ_min(M) is searched).
    pub range: JointRange<f32>,
    /// When τ takes effect relative to its sample.
    pub delay: ActuationDelay,
    /// Safety factor ≥ 1 on the loop gain.
    pub margin: f32,
}

/// The stall check: a joint whose torque sits at its limit while it does not move.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StallCheck {
    /// |θ̇| (estimated) below this counts as not moving, rad/s (≥ 0).
    pub speed: f32,
    /// This many ticks in a row at the limit and not moving latch [`Fault::Stalled`] (≥ 1).
    pub ticks: u32,
}

/// Everything the servo loop needs besides the hardware; one source of truth per number.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoConfig {
    /// The controller (its `sample_period` is the servo period T_s).
    pub controller: ControllerConfig<f32>,
    /// The start-up sampled-data check.
    pub stability: StabilityGate,
    /// Bandwidth of the velocity observers, rad/s (b·T_s ≤ 0.5).
    pub velocity_bandwidth: f32,
    /// This many bad frames in a row on one joint latch [`Fault::EncoderLost`] (≥ 1).
    pub max_consecutive_bad_frames: u8,
    /// The step deadline in counts of the board's cycle counter (≥ 1).
    pub deadline: u32,
    /// |x_d − x| above this (m, > 0; `f32::INFINITY` disables) latches
    /// [`Fault::TrackingError`].
    pub max_task_error: f32,
    /// The fastest a joint can really move, rad/s (> 0; `f32::INFINITY` disables): a valid
    /// frame whose angle is further than this × the time since the last good sample from it
    /// is dropped as [`SampleError::Implausible`], like a bad frame.
    pub max_joint_speed: f32,
    /// Latch [`Fault::Stalled`] when a joint's torque sits at its limit while it does not
    /// move (`None` disables).
    pub stall: Option<StallCheck>,
    /// The model-based supervisor and its reactions (`None`: none; the other checks stay).
    pub supervision: Option<Supervision>,
}

impl ServoConfig {
    /// The same without the supervisor's frozen-reading check: for encoders without noise (a
    /// simulated rig), where a still joint repeats its reading and the check, which needs
    /// sensor noise, would take it for a stuck sensor.
    pub fn for_noise_free_encoders(mut self) -> Self {
        if let Some(s) = self.supervision.as_mut() {
            s.supervisor.frozen_time = None;
        }
        self
    }
}

/// Where the loop is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum State {
    /// Drivers disabled; [`ServoLoop::arm`] to start.
    Disarmed,
    /// Running.
    Armed,
    /// A fault latched; outputs safe.
    Faulted(Fault),
}

/// What one tick measured and commanded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickReport {
    /// Ticks since the trajectory started (exact; see [`TrajectoryClock`]).
    pub ticks: u64,
    /// The time the trajectory was sampled at, s: reduced to its period once it repeats.
    pub time: f32,
    /// x_d, ẋ_d, ẍ_d of this tick.
    pub desired: DesiredSample<f32>,
    /// Joint angles used (last good samples), rad.
    pub theta: Vector3<f32>,
    /// Estimated joint velocities, rad/s.
    pub theta_dot: Vector3<f32>,
    /// Torque commanded (after the controller's clip), N·m.
    pub torque: Vector3<f32>,
    /// e = x_d − x, m.
    pub task_error: Vector2<f32>,
    /// y_s.
    pub subtask_value: f32,
    /// Controller flags.
    pub flags: Flags,
    /// Joints whose sample was dropped this tick (bit j for joint j).
    pub dropped: u8,
    /// The motor commands written.
    pub commands: [MotorCommand; 3],
}

/// What a status or telemetry task reads of the loop: copied out by the servo tick, so a
/// lower-priority task never holds the loop itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Status {
    /// Disarmed, armed or faulted.
    pub state: State,
    /// Step, dropped-frame and fault counters.
    pub counters: Counters,
    /// Last and maximum step duration.
    pub timer: TaskTimer,
    /// Ticks since the trajectory started.
    pub ticks: u64,
    /// The last tick that ran the controller, if the last tick did.
    pub last: Option<TickReport>,
}

/// Why a tick did nothing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Inactive {
    /// Not armed.
    Disarmed,
    /// A fault is latched (possibly raised by this tick).
    Faulted(Fault),
}

/// Counters since construction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Counters {
    /// Ticks that ran the controller.
    pub steps: u32,
    /// Encoder samples dropped (held at the last good value).
    pub dropped_frames: u32,
    /// Faults latched.
    pub faults: u32,
    /// Supervisor events (those that latched a fault and those that did not, such as a
    /// load change).
    pub events: u32,
}

/// The servo loop over encoders `E`, motors `M`, the controller's parameter law `L` and
/// null-space law `N` (see [`controller_core::Controller`]), and trajectory `R`.
pub struct ServoLoop<E, M, L, N, R> {
    controller: Controller<f32, L, N>,
    trajectory: R,
    encoders: E,
    motors: M,
    config: ServoConfig,
    /// Per joint: θ̇ from the angles; each also holds the joint's last good angle.
    observers: [TrackingObserver; 3],
    bad_frames: [u8; 3],
    stall_ticks: [u32; 3],
    /// Some stall count is running (checked on every tick until it is not).
    stalling: bool,
    /// max_joint_speed · T_s: the largest plausible change of an angle in one tick, rad.
    max_step: f32,
    /// max_task_error², m² (compared with |e|², so the tick needs no square root).
    max_task_error_squared: f32,
    state: State,
    clock: TrajectoryClock,
    timer: TaskTimer,
    counters: Counters,
    /// The last tick's report, written in place (returning it by value costs a copy).
    report: TickReport,
    supervision: Option<Supervised>,
    /// The supervisor's last event.
    last_event: Option<Event>,
}

/// One joint's sample: a good frame updates the angle and the observer; a bad one, or a
/// valid frame further from the last good angle than the joint can move since then (a
/// corrupt value with good parity), is dropped: the angle is held and the observer coasts.
/// The velocity estimate, and why the frame was dropped.
#[inline(always)]
fn sample_joint<X: crate::encoders::Error>(
    read: Result<f32, X>,
    observer: &mut TrackingObserver,
    bad: &mut u8,
    max_step: f32,
) -> (f32, Option<SampleError>) {
    let error = match read {
        Ok(a) => {
            let jump = (a - observer.measured()).abs();
            // The common case is one compare; after dropped frames the joint had longer.
            if jump <= max_step || jump <= max_step * f32::from(bad.saturating_add(1)) {
                *bad = 0;
                return (observer.update(a), None);
            }
            SampleError::Implausible
        }
        Err(e) => e.kind(),
    };
    *bad = bad.saturating_add(1);
    (observer.predict(), Some(error))
}

impl TickReport {
    /// Before the first tick.
    const EMPTY: Self = Self {
        ticks: 0,
        time: 0.0,
        desired: DesiredSample {
            position: Vector2::new(0.0, 0.0),
            velocity: Vector2::new(0.0, 0.0),
            acceleration: Vector2::new(0.0, 0.0),
        },
        theta: Vector3::new(0.0, 0.0, 0.0),
        theta_dot: Vector3::new(0.0, 0.0, 0.0),
        torque: Vector3::new(0.0, 0.0, 0.0),
        task_error: Vector2::new(0.0, 0.0),
        subtask_value: 0.0,
        flags: Flags {
            singular: false,
            subtask_degenerate: false,
            saturated: false,
            adaptation_limited: false,
        },
        dropped: 0,
        commands: [MotorCommand {
            torque: 0.0,
            duty: 0.0,
            current: 0.0,
            compare: 0,
            limited: false,
        }; 3],
    };
}

impl<E: Encoders, M: Motors, L: ParameterLaw<f32>, N: NullSpace<f32>, R: Trajectory<f32>>
    ServoLoop<E, M, L, N, R>
{
    /// Validates the configuration (controller, observer, limits, every encoder mounting and
    /// drive) and puts the outputs in the safe state; refuses if any check or the safe state
    /// fails.
    pub fn new(
        config: ServoConfig,
        law: L,
        null_space: N,
        trajectory: R,
        encoders: E,
        mut motors: M,
    ) -> Result<Self, ConfigureError> {
        let controller =
            Controller::new(config.controller, law, null_space).map_err(ConfigureError::Controller)?;
        let observer = TrackingObserver::new(config.velocity_bandwidth, config.controller.sample_period)
            .map_err(ConfigureError::Velocity)?;
        let error_limit_ok = config.max_task_error > 0.0 && !config.max_task_error.is_nan();
        let speed_limit_ok = config.max_joint_speed > 0.0 && !config.max_joint_speed.is_nan();
        let stall_ok = config
            .stall
            .is_none_or(|s| s.speed >= 0.0 && s.speed.is_finite() && s.ticks >= 1);
        if config.max_consecutive_bad_frames == 0
            || config.deadline == 0
            || !error_limit_ok
            || !speed_limit_ok
            || !stall_ok
        {
            return Err(ConfigureError::Limits);
        }
        let supervision = match &config.supervision {
            Some(s) => Some(Supervised::new(s, &config.controller).map_err(ConfigureError::Supervision)?),
            None => None,
        };
        encoders.check_config().map_err(ConfigureError::Encoder)?;
        motors.check_config().map_err(ConfigureError::Motor)?;
        let disabled = motors.disable();
        disabled
            .and(motors.set_brake(true))
            .map_err(|e| ConfigureError::SafeState {
                joint: e.joint,
                output: e.error.kind(),
            })?;
        let clock = TrajectoryClock::new(
            clock_period(config.controller.sample_period),
            trajectory.recurrence(),
        );
        Ok(Self {
            controller,
            trajectory,
            encoders,
            motors,
            config,
            observers: [observer; 3],
            bad_frames: [0; 3],
            stall_ticks: [0; 3],
            stalling: false,
            max_step: config.max_joint_speed * config.controller.sample_period,
            max_task_error_squared: config.max_task_error * config.max_task_error,
            state: State::Disarmed,
            clock,
            timer: TaskTimer::default(),
            counters: Counters::default(),
            report: TickReport::EMPTY,
            supervision,
            last_event: None,
        })
    }

    /// The start-up sampled-data check of the configured gains and rate.
    pub fn stability_report(&self) -> SampledDataReport<f32> {
        let g = &self.config.stability;
        check_sampled_data(&self.config.controller, &g.nominal, &g.range, g.delay, g.margin)
    }

    /// Runs the stability check, reads every encoder (homing to `home` if given), resets the
    /// velocity observers and the trajectory clock, and enables the drivers. Refuses (outputs
    /// left safe) if a fault is latched or any check fails.
    pub fn arm(&mut self, home: Option<[f32; 3]>) -> Result<SampledDataReport<f32>, ArmError> {
        if let State::Faulted(f) = self.state {
            return Err(ArmError::Faulted(f));
        }
        let report = self.stability_report();
        if !report.stable {
            return Err(ArmError::Unstable(report));
        }
        for joint in Joint::ALL {
            let mut last = SampleError::Parity;
            let mut got = None;
            for _ in 0..self.config.max_consecutive_bad_frames {
                match self.encoders.read(joint) {
                    Ok(a) => {
                        got = Some(a);
                        break;
                    }
                    Err(e) => last = e.kind(),
                }
            }
            let Some(mut angle) = got else {
                return Err(ArmError::Encoder { joint, last });
            };
            if let Some(h) = home {
                let target = joint.of_array(&h);
                if !self.encoders.home(joint, target) {
                    return Err(ArmError::Homing(joint));
                }
                angle = target;
            }
            if let Some(obs) = self.observers.get_mut(joint.index()) {
                obs.reset(angle);
            }
        }
        // Drives on (holding zero torque), then the brake released.
        if let Err(e) = self.motors.enable().and_then(|()| self.motors.set_brake(false)) {
            self.safe_state();
            return Err(ArmError::Motor {
                joint: e.joint,
                output: e.error.kind(),
            });
        }
        let angles = self.angles();
        if let Some(s) = self.supervision.as_mut() {
            s.restart(angles);
        }
        self.bad_frames = [0; 3];
        self.stall_ticks = [0; 3];
        self.stalling = false;
        self.clock.set_ticks(0);
        self.state = State::Armed;
        Ok(report)
    }

    /// Outputs safe (a running reaction ends there), state [`State::Disarmed`] (a latched
    /// fault stays latched).
    pub fn disarm(&mut self) {
        self.safe_state();
        if self.state == State::Armed {
            self.state = State::Disarmed;
        }
    }

    /// The safe state, Stop0: drives disabled (duty 0, enable low), brake engaged; nothing
    /// runs or is supervised any more. Every write is tried.
    fn safe_state(&mut self) {
        let _ = self.motors.disable();
        let _ = self.motors.set_brake(true);
        if let Some(s) = self.supervision.as_mut() {
            s.stop();
        }
    }

    /// Latches `fault`: outputs safe at once (Stop0, also ending any reaction).
    pub fn trip(&mut self, fault: Fault) {
        self.safe_state();
        if !matches!(self.state, State::Faulted(_)) {
            self.counters.faults = self.counters.faults.wrapping_add(1);
            #[cfg(feature = "defmt")]
            defmt::error!("servo fault {=u16:#x}: {}", fault.code(), fault);
        }
        self.state = State::Faulted(fault);
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<Fault> {
        match self.state {
            State::Faulted(f) => Some(f),
            _ => None,
        }
    }

    /// Clears a latched fault (returning it); the loop is then disarmed and must be armed
    /// again, which reruns every start-up check. A reaction still running (a Stop2 or the
    /// reflex holding the arm) ends in the safe state.
    pub fn clear_fault(&mut self) -> Option<Fault> {
        let f = self.fault();
        if f.is_some() {
            if self.reacting() {
                self.safe_state();
            }
            self.state = State::Disarmed;
        }
        f
    }

    /// A reaction drives the motors (the loop is [`State::Faulted`] meanwhile): a controlled
    /// stop decelerating or holding, or the collision reflex.
    pub fn reacting(&self) -> bool {
        self.supervision.as_ref().is_some_and(|s| s.reacting)
    }

    /// The supervisor (its residual, its load estimate), if the loop has one.
    pub fn supervisor(&self) -> Option<&Supervisor<f32>> {
        self.supervision.as_ref().map(|s| &s.supervisor)
    }

    /// The supervisor's residual change d = r_f − baseline of the last tick it ran (what its
    /// thresholds judge), N·m.
    pub fn residual_change(&self) -> Option<[f32; 3]> {
        self.supervision.as_ref().map(|s| s.change)
    }

    /// The supervisor's last event, if any (a fault, or a load change that latched none).
    pub fn last_event(&self) -> Option<Event> {
        self.last_event
    }

    /// Disarmed, armed or faulted.
    pub fn state(&self) -> State {
        self.state
    }

    /// Step counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Last and maximum step duration.
    pub fn timer(&self) -> TaskTimer {
        self.timer
    }

    /// Forgets the maximum step duration.
    pub fn reset_max_duration(&mut self) {
        self.timer.reset_max();
    }

    /// The controller (for φ̂ and its configuration).
    pub fn controller(&self) -> &Controller<f32, L, N> {
        &self.controller
    }

    /// A snapshot for a status task; `last` is the result of the latest tick.
    pub fn status(&self, last: Result<TickReport, Inactive>) -> Status {
        Status {
            state: self.state,
            counters: self.counters,
            timer: self.timer,
            ticks: self.clock.ticks(),
            last: last.ok(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &ServoConfig {
        &self.config
    }

    /// Seconds since the trajectory started (arming starts it), ticks · T_s in f64.
    pub fn time(&self) -> f64 {
        self.clock.elapsed()
    }

    /// The trajectory clock.
    pub fn clock(&self) -> &TrajectoryClock {
        &self.clock
    }

    /// Sets the trajectory clock to `ticks` ticks since the trajectory started (after
    /// [`Self::arm`], which restarts it at 0): to resume a trajectory, or to check the loop
    /// at any uptime.
    pub fn set_clock(&mut self, ticks: u64) {
        self.clock.set_ticks(ticks);
    }

    /// The encoders (for simulation and diagnostics).
    pub fn encoders_mut(&mut self) -> &mut E {
        &mut self.encoders
    }

    /// The motors (for simulation and diagnostics).
    pub fn motors_mut(&mut self) -> &mut M {
        &mut self.motors
    }

    // Run-time changes, made between ticks by the command handler (`protocol::handler`).

    /// The desired trajectory.
    pub fn trajectory(&self) -> &R {
        &self.trajectory
    }

    /// Replaces the desired trajectory and restarts its clock (t = 0 at the next tick).
    pub fn set_trajectory(&mut self, trajectory: R) {
        self.clock = TrajectoryClock::new(
            clock_period(self.config.controller.sample_period),
            trajectory.recurrence(),
        );
        self.trajectory = trajectory;
    }

    /// The last good joint angles, rad.
    pub fn angles(&self) -> [f32; 3] {
        self.observers.map(|o| o.measured())
    }

    /// Sets φ̂ (see [`Controller::set_parameters`]).
    pub fn set_parameters(&mut self, phi: ParameterVector<f32>) -> Result<(), ConfigError> {
        self.controller.set_parameters(phi)
    }

    /// Replaces the controller (new gains, torque limits or sub-task; φ̂ is the new one's):
    /// its configuration becomes the loop's. Refused if its sample period is not the loop's.
    pub fn replace_controller(&mut self, controller: Controller<f32, L, N>) -> Result<(), ConfigureError> {
        if controller.config().sample_period != self.config.controller.sample_period {
            return Err(ConfigureError::Controller(ConfigError::Inconsistent(
                "sample_period",
            )));
        }
        self.config.controller = *controller.config();
        self.controller = controller;
        Ok(())
    }

    /// One servo period, measured with the board's free-running counter `now`; a step longer
    /// than the deadline latches [`Fault::DeadlineMissed`] (after its outputs were written,
    /// which then go safe).
    pub fn tick_timed(&mut self, mut now: impl FnMut() -> u32) -> Result<&TickReport, Inactive> {
        let start = now();
        let ran = self.tick().map(|_| ());
        let end = now();
        if self.record_duration(start, end) {
            ran.map(|()| &self.report)
        } else {
            Err(self.inactive())
        }
    }

    /// Records a step measured by the board between counter values `start` and `end`;
    /// `false` (and the fault latched) if it exceeded the deadline.
    pub fn record_duration(&mut self, start: u32, end: u32) -> bool {
        let d = self.timer.record(start, end);
        if d > self.config.deadline && self.state == State::Armed {
            self.trip(Fault::DeadlineMissed {
                duration: d,
                deadline: self.config.deadline,
            });
            return false;
        }
        true
    }

    /// Latches `fault` (outputs safe) and says so: the end of a tick that failed.
    #[cold]
    #[inline(never)]
    fn fail(&mut self, fault: Fault) -> Inactive {
        self.trip(fault);
        self.inactive()
    }

    /// Counts this tick's dropped frames (`errors`, per joint); latches
    /// [`Fault::EncoderLost`] for the first joint with too many bad frames in a row. The
    /// joints whose frame was dropped, bit j for joint j.
    #[cold]
    #[inline(never)]
    fn count_dropped(&mut self, errors: [Option<SampleError>; 3]) -> Result<u8, Inactive> {
        let mut dropped = 0u8;
        let mut lost = None;
        for ((joint, error), bad) in Joint::ALL.into_iter().zip(errors).zip(self.bad_frames) {
            if let Some(e) = error {
                dropped |= 1 << joint.index();
                self.counters.dropped_frames = self.counters.dropped_frames.wrapping_add(1);
                if bad >= self.config.max_consecutive_bad_frames && lost.is_none() {
                    lost = Some(Fault::EncoderLost { joint, last: e });
                }
            }
        }
        match lost {
            Some(fault) => Err(self.fail(fault)),
            None => Ok(dropped),
        }
    }

    /// A supervisor event: its reaction starts (or escalates the running one); unless that
    /// is `Continue` (a load change, by default), its fault latches now and the reaction
    /// drives the motors from the next tick — at once if it is Stop0.
    #[cold]
    #[inline(never)]
    fn on_event(
        &mut self,
        event: Event,
        trig: &JointTrig<f32>,
        theta: &Vector3<f32>,
        theta_dot: &Vector3<f32>,
    ) {
        self.counters.events = self.counters.events.wrapping_add(1);
        self.last_event = Some(event);
        #[cfg(feature = "defmt")]
        defmt::warn!("supervisor: {}", event);
        let Some(s) = self.supervision.as_mut() else {
            return;
        };
        let input = ReactionInput {
            trig,
            position: theta,
            velocity: theta_dot,
            parameters: &s.model,
            change: &s.change,
        };
        let before = *s.reactions.active();
        s.reactions.on_event(&event, &input);
        let drive_fault = event.kind == EventKind::SensorInconsistent(SensorFault::TorqueMismatch);
        let stop0 = drive_fault && s.stop0_on_torque_mismatch;
        if !(s.reactions.is_active() || stop0) {
            return;
        }
        s.reacting = true;
        let off = s.reactions.is_off() || stop0;
        // The fault latched names what the arm is doing now: the event that started the
        // reaction, or one that escalated it (a frozen sensor found after the collision its
        // freezing looked like, say).
        let escalated = *s.reactions.active() != before || stop0;
        if self.state == State::Armed || escalated {
            let fault = fault_of(&event);
            self.state = State::Faulted(fault);
            self.counters.faults = self.counters.faults.wrapping_add(1);
            #[cfg(feature = "defmt")]
            defmt::error!("servo fault {=u16:#x}: {}", fault.code(), fault);
        }
        if off {
            self.safe_state();
        }
    }

    /// One tick of the running reaction: sample, its command to the drives and the brake,
    /// the supervisor while the drives deliver (a later event escalates); the drives off and
    /// the brake engaged when it ends. Any other fault (an encoder lost, an output that
    /// fails) is Stop0.
    #[inline(never)]
    fn react(&mut self) -> Inactive {
        let (theta, theta_dot, dropped) = match self.sample() {
            Ok(sampled) => sampled,
            Err(inactive) => return inactive,
        };
        let trig = JointTrig::new(&theta);
        let Some(s) = self.supervision.as_mut() else {
            return self.inactive();
        };
        let input = ReactionInput {
            trig: &trig,
            position: &theta,
            velocity: &theta_dot,
            parameters: &s.model,
            change: &s.change,
        };
        let command = match s.reactions.tick(&input) {
            Some(c) if c.drive_enabled => c,
            _ => {
                self.safe_state();
                return self.inactive();
            }
        };
        let applied = match self.motors.apply(&command.torque, &theta_dot) {
            Ok([c1, c2, c3]) => Vector3::new(c1.torque, c2.torque, c3.torque),
            Err(e) => {
                return self.fail(Fault::MotorOutput {
                    joint: e.joint,
                    output: e.error.kind(),
                })
            }
        };
        if let Err(e) = self.motors.set_brake(command.brake) {
            return self.fail(Fault::MotorOutput {
                joint: e.joint,
                output: e.error.kind(),
            });
        }
        let Some(s) = self.supervision.as_mut() else {
            return self.inactive();
        };
        let velocity = s.velocity(&theta, dropped);
        s.watching &= !command.brake;
        if s.watching {
            self.supervise(&trig, &theta, &theta_dot, &velocity, &applied);
        }
        self.inactive()
    }

    /// One supervisor tick on this tick's measurements (`velocity`: the supervisor's own
    /// estimate) and the torque the drives applied; an event starts its reaction. Nothing
    /// without a supervisor.
    #[inline(always)]
    fn supervise(
        &mut self,
        trig: &JointTrig<f32>,
        theta: &Vector3<f32>,
        theta_dot: &Vector3<f32>,
        velocity: &Vector3<f32>,
        applied: &Vector3<f32>,
    ) {
        let Some(s) = self.supervision.as_mut() else {
            return;
        };
        let seen = s.supervisor.tick(&TickInput {
            trig,
            position: theta,
            velocity,
            applied_torque: applied,
            parameters: &s.model,
        });
        s.change = seen.change;
        if let Some(event) = seen.event {
            self.on_event(event, trig, theta, theta_dot);
        }
    }

    fn inactive(&self) -> Inactive {
        match self.state {
            State::Faulted(f) => Inactive::Faulted(f),
            _ => Inactive::Disarmed,
        }
    }

    /// Counts, per joint, the ticks in a row with |τ| at its limit and |θ̇| below the stall
    /// speed; the first joint whose count reaches the limit.
    #[inline(always)]
    fn stalled(&mut self, torque: &Vector3<f32>, theta_dot: &Vector3<f32>) -> Option<Joint> {
        let check = self.config.stall?;
        let limits = self.config.controller.torque_limit;
        let mut hit = None;
        let mut counting = false;
        for (j, ((count, limit), (t, w))) in Joint::ALL.into_iter().zip(
            self.stall_ticks
                .iter_mut()
                .zip(limits)
                .zip(torque.iter().zip(theta_dot.iter())),
        ) {
            // τ is clipped to exactly its limit; the factor only absorbs rounding.
            if t.abs() >= 0.999 * limit && w.abs() < check.speed {
                *count = count.saturating_add(1);
                counting = true;
                if *count >= check.ticks && hit.is_none() {
                    hit = Some(j);
                }
            } else {
                *count = 0;
            }
        }
        self.stalling = counting;
        hit
    }

    /// The last tick's report (see [`Self::tick`]).
    pub fn report(&self) -> &TickReport {
        &self.report
    }

    /// Samples the three encoders: θ, θ̇ and the joints whose frame was dropped (bit j for
    /// joint j); latches [`Fault::EncoderLost`] on too many bad frames in a row.
    #[inline(always)]
    fn sample(&mut self) -> Result<(Vector3<f32>, Vector3<f32>, u8), Inactive> {
        let max_step = self.max_step;
        let [o1, o2, o3] = &mut self.observers;
        let [b1, b2, b3] = &mut self.bad_frames;
        let (w1, e1) = sample_joint(self.encoders.read(Joint::First), o1, b1, max_step);
        let (w2, e2) = sample_joint(self.encoders.read(Joint::Second), o2, b2, max_step);
        let (w3, e3) = sample_joint(self.encoders.read(Joint::Third), o3, b3, max_step);
        let dropped = if e1.is_some() | e2.is_some() | e3.is_some() {
            self.count_dropped([e1, e2, e3])?
        } else {
            0
        };
        let [o1, o2, o3] = &self.observers;
        let theta = Vector3::new(o1.measured(), o2.measured(), o3.measured());
        Ok((theta, Vector3::new(w1, w2, w3), dropped))
    }

    /// One servo period: sample, estimate, step, write the outputs, supervise. The report is
    /// the loop's own (written in place; `.copied()` to keep it past the next call). While a
    /// reaction runs (see [`Self::reacting`]) the tick runs it instead of the controller and
    /// returns `Err(Inactive::Faulted(..))`.
    pub fn tick(&mut self) -> Result<&TickReport, Inactive> {
        if self.state != State::Armed {
            if self.reacting() {
                return Err(self.react());
            }
            return Err(self.inactive());
        }
        let (theta, theta_dot, dropped) = self.sample()?;
        let trig = JointTrig::new(&theta);
        let time = self.clock.time_f32();
        let desired = self.trajectory.sample(time);
        let out: StepOutput<f32> = match self
            .controller
            .step_with_trig(&trig, &theta, &theta_dot, &desired)
        {
            Ok(o) => o,
            Err(e) => return Err(self.fail(Fault::Controller(e))),
        };
        if out.task_error.norm_squared() > self.max_task_error_squared {
            let error_um = (out.task_error.norm() * 1e6) as u32;
            return Err(self.fail(Fault::TrackingError { error_um }));
        }
        // A stall needs a torque at its limit, which the step flags as `saturated`.
        if out.flags.saturated | self.stalling {
            if let Some(joint) = self.stalled(&out.torque, &theta_dot) {
                return Err(self.fail(Fault::Stalled { joint }));
            }
        }
        let commands = match self.motors.apply(&out.torque, &theta_dot) {
            Ok(c) => c,
            Err(e) => {
                return Err(self.fail(Fault::MotorOutput {
                    joint: e.joint,
                    output: e.error.kind(),
                }))
            }
        };
        if let Some(s) = self.supervision.as_mut() {
            let velocity = s.velocity(&theta, dropped);
            let [c1, c2, c3] = &commands;
            let applied = Vector3::new(c1.torque, c2.torque, c3.torque);
            self.supervise(&trig, &theta, &theta_dot, &velocity, &applied);
        }
        let ticks = self.clock.ticks();
        self.clock.advance();
        self.counters.steps = self.counters.steps.wrapping_add(1);
        self.report = TickReport {
            ticks,
            time,
            desired,
            theta,
            theta_dot,
            torque: out.torque,
            task_error: out.task_error,
            subtask_value: out.subtask_value,
            flags: out.flags,
            dropped,
            commands,
        };
        Ok(&self.report)
    }
}

/// The split composite law's hand-over, for the background task that owns its
/// `CompositeBackground` (PORTING.md §8, step 7).
impl<E: Encoders, M: Motors, N: NullSpace<f32>, R: Trajectory<f32>>
    ServoLoop<E, M, SplitComposite<f32>, N, R>
{
    /// The closed block, if one waits ([`Controller::take_composite_block`]).
    pub fn take_composite_block(&mut self) -> Option<CompositeBlock<f32>> {
        self.controller.take_composite_block()
    }

    /// The background's answer ([`Controller::apply_composite_increment`]).
    pub fn apply_composite_increment(
        &mut self,
        increment: &EstimateIncrement<f32>,
    ) -> Result<bool, StepError> {
        self.controller.apply_composite_increment(increment)
    }
}
