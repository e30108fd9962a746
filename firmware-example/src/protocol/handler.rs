//! The command handler: owned by the low-priority command task, fed the UART's bytes one
//! at a time, it decodes each frame, checks the command, applies it to the servo loop, and
//! encodes the reply.
//!
//! The servo loop is reached only through [`Exclusive::lock`] (an RTIC resource lock, or
//! `Direct` on the host), and only for short, bounded sections: copying a snapshot in,
//! swapping a checked controller or plan in. Everything slow — the stability gate (a
//! 64 × 64 search for λ_min(M)), building a controller, planning a path, flash — runs
//! outside the lock. The one exception is arming, which holds the lock while the loop is
//! disarmed (its tick has nothing to do then).

use super::frame::{self, BadFrame, MAX_REQUEST_BODY, MAX_REQUEST_WIRE, MAX_UPLINK_BODY};
use super::messages::{
    FaultReport, FrameError, GainSettings, LinkCounters, Parameters, Reason, Refusal, Request, Response,
    Settings, Status, SubTaskSpec, TrajectorySpec, Uplink, REQUEST_KINDS,
};
use super::plan::{plan, Plan, PlanLimits};
use super::telemetry::{state_of, TelemetryControl};
use crate::encoders::Encoders;
use crate::fault::{ArmError, ConfigureError};
use crate::motors::Motors;
use crate::servo::{ServoConfig, ServoLoop, State};
use crate::storage::{Image, ParameterStore};
use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::stability::check_sampled_data;
use controller_core::{
    AnySubTask, Asymptotic, ConfigError, Controller, ControllerConfig, DesiredSample, Gains, Joint,
    JointLimitBand, JointSelector, JointTarget, NullSpace, ParameterLaw, ParameterVector, ToolOrientation,
    Trajectory,
};
use core::f32::consts::{PI, TAU};
use core::fmt::Write;
use nalgebra::{Vector2, Vector3};

/// Exclusive access to the servo loop for the duration of `f` (RTIC: the resource's
/// `lock`; its ceiling is the servo tick's priority, so keep `f` short).
pub trait Exclusive {
    /// What is locked.
    type Target;
    /// Runs `f` with the target locked.
    fn lock<R>(&mut self, f: impl FnOnce(&mut Self::Target) -> R) -> R;
}

/// No lock needed: the caller already has the loop to itself (host tests, or between
/// ticks in a single-threaded loop).
#[derive(Debug)]
pub struct Direct<'a, T>(pub &'a mut T);

impl<T> Exclusive for Direct<'_, T> {
    type Target = T;

    fn lock<R>(&mut self, f: impl FnOnce(&mut T) -> R) -> R {
        f(self.0)
    }
}

/// A null-space law the handler can build from a [`SubTaskSpec`].
pub trait FromSpec: Sized {
    /// `None` if this type cannot be that sub-task.
    fn from_spec(spec: &SubTaskSpec) -> Option<Self>;
}

/// Law (23) with any sub-task.
impl FromSpec for Asymptotic<AnySubTask<f32>> {
    fn from_spec(spec: &SubTaskSpec) -> Option<Self> {
        Some(Asymptotic(match *spec {
            SubTaskSpec::JointTarget { joint, target } => AnySubTask::JointTarget(JointTarget {
                joint: Joint::from_number(joint)?,
                target,
            }),
            SubTaskSpec::ToolOrientation { target } => {
                AnySubTask::ToolOrientation(ToolOrientation { target })
            }
            SubTaskSpec::JointLimitBand { lower, upper } => {
                AnySubTask::JointLimitBand(JointLimitBand { lower, upper })
            }
        }))
    }
}

/// Law (23) with a target for the joint the firmware was built for (`J`, a type): only the
/// target can change.
impl<J: JointSelector + Default> FromSpec for Asymptotic<JointTarget<f32, J>> {
    fn from_spec(spec: &SubTaskSpec) -> Option<Self> {
        let joint = J::default();
        match *spec {
            SubTaskSpec::JointTarget {
                joint: number,
                target,
            } if Joint::from_number(number)? == joint.joint() => {
                Some(Asymptotic(JointTarget { joint, target }))
            }
            _ => None,
        }
    }
}

/// The limits commands are checked against, besides the core's validation and the gate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandlerConfig {
    /// Counts per second of the step-time counter (reported in [`Status`]).
    pub counter_hz: u32,
    /// Largest torque limit a command may set, per joint, N·m (what the drives give).
    pub max_torque: [f32; 3],
    /// Paths stay this far inside the arm's reach, m.
    pub reach_margin: f32,
    /// Largest ‖ẋ_d‖ of a commanded path, m/s.
    pub max_speed: f32,
    /// Largest ‖ẍ_d‖ of a commanded path, m/s².
    pub max_acceleration: f32,
    /// Largest jump of x_d a circle without lead-in may make, m (the paper starts 4.4 cm
    /// off its circle).
    pub max_jump: f32,
    /// Largest move of a sub-task target while armed, rad (a step Δ in y_s kicks τ by about
    /// K_r k_s Δ).
    pub max_subtask_step: f32,
}

impl HandlerConfig {
    /// Defaults for the example rig: 1 m/s, 10 m/s², 2 cm from the reach, 5 cm jump,
    /// 0.1 rad sub-task step, torque limits up to `max_torque`.
    pub fn example(counter_hz: u32, max_torque: [f32; 3]) -> Self {
        Self {
            counter_hz,
            max_torque,
            reach_margin: 0.02,
            max_speed: 1.0,
            max_acceleration: 10.0,
            max_jump: 0.05,
            max_subtask_step: 0.1,
        }
    }
}

/// The servo loop the handler drives.
pub type Servo<E, M, L, N> = ServoLoop<E, M, L, N, Plan>;

/// What the handler reaches while it handles a frame.
pub struct Link<'a, X, P> {
    /// The servo loop, behind its lock.
    pub servo: &'a mut X,
    /// Flash.
    pub store: &'a mut P,
    /// The telemetry switches shared with the tick.
    pub telemetry: &'a TelemetryControl,
}

/// The last reply, for a request repeated with the same sequence number and CRC.
#[derive(Clone, Debug)]
struct LastReply {
    seq: u16,
    crc: u32,
    response: Response,
}

/// Decodes, checks and applies commands; see the module documentation.
#[derive(Clone, Debug)]
pub struct CommandHandler {
    config: HandlerConfig,
    decoder: frame::FrameDecoder<MAX_REQUEST_WIRE>,
    subtask: SubTaskSpec,
    trajectory: TrajectorySpec,
    counters: LinkCounters,
    last: Option<LastReply>,
}

fn refuse(field: &str, reason: Reason) -> Refusal {
    Refusal::new(field, reason)
}

/// The core's configuration error as a refusal of the same field.
pub fn config_refusal(e: ConfigError) -> Refusal {
    let reason = match e {
        ConfigError::NotPositive(_) => Reason::NotPositive,
        ConfigError::Negative(_) => Reason::Negative,
        ConfigError::NotFinite(_) => Reason::NotFinite,
        ConfigError::Inconsistent(_) => Reason::Inconsistent,
        _ => Reason::Unsupported,
    };
    refuse(e.field(), reason)
}

fn configure_refusal(e: ConfigureError) -> Refusal {
    match e {
        ConfigureError::Controller(c) => config_refusal(c),
        _ => refuse("controller", Reason::Inconsistent),
    }
}

fn arm_refusal(e: ArmError) -> Refusal {
    match e {
        ArmError::Faulted(f) => refuse("state", Reason::Faulted { code: f.code() }),
        ArmError::Unstable(r) => refuse(
            "gains.k_r",
            Reason::Unstable {
                loop_gain: r.loop_gain,
                limit: r.limit,
                max_stable_period: r.max_stable_period,
            },
        ),
        ArmError::Encoder { joint, .. } => refuse(
            "encoder",
            Reason::Encoder {
                joint: joint.number(),
            },
        ),
        ArmError::Homing(j) => refuse("arm.home", Reason::Homing { joint: j.number() }),
        ArmError::Motor { joint, .. } => refuse(
            "motor",
            Reason::Motor {
                joint: joint.number(),
            },
        ),
    }
}

fn joint_of(joint: u8) -> Result<Joint, Refusal> {
    Joint::from_number(joint)
        .ok_or_else(|| refuse("subtask.joint", Reason::OutOfRange { min: 1.0, max: 3.0 }))
}

fn within(value: f32, bound: f32, field: &str) -> Result<(), Refusal> {
    if !value.is_finite() {
        return Err(refuse(field, Reason::NotFinite));
    }
    if value.abs() > bound {
        return Err(refuse(
            field,
            Reason::OutOfRange {
                min: -bound,
                max: bound,
            },
        ));
    }
    Ok(())
}

/// Checks a sub-task's values: joint 1..=3, a joint target within ±π, an orientation within
/// ±2π, band edges finite, within ±π and ordered.
pub fn check_subtask(spec: &SubTaskSpec) -> Result<(), Refusal> {
    match *spec {
        SubTaskSpec::JointTarget { joint, target } => {
            joint_of(joint)?;
            within(target, PI, "subtask.target")
        }
        SubTaskSpec::ToolOrientation { target } => within(target, TAU, "subtask.target"),
        SubTaskSpec::JointLimitBand { lower, upper } => {
            for (lo, hi) in lower.iter().zip(upper.iter()) {
                within(*lo, PI, "subtask.lower")?;
                within(*hi, PI, "subtask.upper")?;
                if lo > hi {
                    return Err(refuse("subtask.upper", Reason::Inconsistent));
                }
            }
            Ok(())
        }
    }
}

/// The target a sub-task change moves while armed, if it keeps the kind (and joint).
fn target_step(from: &SubTaskSpec, to: &SubTaskSpec) -> Option<f32> {
    match (*from, *to) {
        (
            SubTaskSpec::JointTarget { joint: a, target: x },
            SubTaskSpec::JointTarget { joint: b, target: y },
        ) if a == b => Some((y - x).abs()),
        (SubTaskSpec::ToolOrientation { target: x }, SubTaskSpec::ToolOrientation { target: y }) => {
            Some((y - x).abs())
        }
        _ => None,
    }
}

/// Where a path begins (after its blend).
fn path_start(spec: &TrajectorySpec) -> Vector2<f32> {
    let p = match *spec {
        TrajectorySpec::Circle { center, .. } | TrajectorySpec::Fourier { center, .. } => center,
        TrajectorySpec::MoveTo { target, .. } => target,
    };
    Vector2::new(p[0], p[1])
}

/// Where the tip is at `theta`.
fn tip(config: &ServoConfig, theta: [f32; 3]) -> Vector2<f32> {
    let theta = Vector3::from(theta);
    Kinematics::new(
        &config.controller.geometry,
        &JointTrig::new(&theta),
        &Vector3::zeros(),
    )
    .position
}

/// A `core::fmt::Write` that keeps what fits.
struct Cut<const N: usize>(heapless::String<N>);

impl<const N: usize> Write for Cut<N> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        for c in s.chars() {
            if self.0.push(c).is_err() {
                break;
            }
        }
        Ok(())
    }
}

impl CommandHandler {
    /// A handler whose loop was built with `subtask` and a plan from `trajectory`.
    pub fn new(config: HandlerConfig, subtask: SubTaskSpec, trajectory: TrajectorySpec) -> Self {
        Self {
            config,
            decoder: frame::FrameDecoder::new(),
            subtask,
            trajectory,
            counters: LinkCounters::default(),
            last: None,
        }
    }

    /// The link's counters (telemetry overflows are the tick's, see [`TelemetryControl`]).
    pub fn counters(&self) -> LinkCounters {
        self.counters
    }

    /// The limits in force.
    pub fn config(&self) -> &HandlerConfig {
        &self.config
    }

    /// The limits of a commanded path for the loop configured with `config`.
    pub fn plan_limits(&self, config: &ServoConfig) -> PlanLimits {
        let c = &config.controller;
        PlanLimits::new(
            &c.geometry,
            self.config.reach_margin,
            self.config.max_speed.min(c.limits.desired_velocity),
            self.config.max_acceleration.min(c.limits.desired_acceleration),
            self.config.max_jump,
        )
    }

    /// Feeds one received byte. When it ends a frame, the frame is handled and its reply, if
    /// any, encoded into `reply` (≥ [`frame::MAX_UPLINK_FRAME`] bytes): its length.
    pub fn receive<X, E, M, L, N, P>(
        &mut self,
        byte: u8,
        link: &mut Link<'_, X, P>,
        reply: &mut [u8],
    ) -> Option<usize>
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32> + Clone,
        N: NullSpace<f32> + FromSpec,
        P: ParameterStore,
    {
        let mut body = [0u8; MAX_REQUEST_BODY];
        let len = match self.decoder.push(byte)? {
            Ok(frame) => {
                let n = frame.len().min(MAX_REQUEST_BODY);
                body.get_mut(..n)?.copy_from_slice(frame.get(..n)?);
                n
            }
            Err(e) => {
                self.count(e);
                return None;
            }
        };
        self.handle_frame(body.get(..len)?, link, reply)
    }

    fn count(&mut self, e: BadFrame) {
        let c = &mut self.counters;
        let n = match e {
            BadFrame::Cobs => &mut c.cobs,
            BadFrame::Oversized => &mut c.oversized,
            BadFrame::Crc => &mut c.crc,
            BadFrame::Short | BadFrame::Truncated => &mut c.truncated,
            BadFrame::Unknown(_) => &mut c.unknown,
            BadFrame::Malformed => &mut c.malformed,
        };
        *n = n.wrapping_add(1);
    }

    /// Handles one COBS-decoded frame (what [`Self::receive`] does at a delimiter).
    pub fn handle_frame<X, E, M, L, N, P>(
        &mut self,
        body: &[u8],
        link: &mut Link<'_, X, P>,
        reply: &mut [u8],
    ) -> Option<usize>
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32> + Clone,
        N: NullSpace<f32> + FromSpec,
        P: ParameterStore,
    {
        let opened = match frame::open(body) {
            Ok(o) => o,
            Err(e) => {
                self.count(e);
                return None;
            }
        };
        let seq = opened.seq;
        if let Some(last) = &self.last {
            if last.seq == seq && last.crc == opened.crc {
                self.counters.duplicates = self.counters.duplicates.wrapping_add(1);
                self.counters.frames = self.counters.frames.wrapping_add(1);
                let again = Uplink::Reply(last.response.clone());
                return frame::encode::<_, MAX_UPLINK_BODY>(seq, &again, reply).ok();
            }
        }
        let request = match frame::decode_message::<Request>(opened.message, REQUEST_KINDS) {
            Ok(r) => r,
            Err(e) => {
                self.count(e);
                let error = match e {
                    BadFrame::Unknown(kind) => FrameError::UnknownCommand { kind },
                    BadFrame::Truncated => FrameError::Truncated,
                    _ => FrameError::Malformed,
                };
                return frame::encode::<_, MAX_UPLINK_BODY>(seq, &Uplink::Error(error), reply).ok();
            }
        };
        self.counters.frames = self.counters.frames.wrapping_add(1);
        let response = self.execute(&request, link);
        let n = frame::encode::<_, MAX_UPLINK_BODY>(seq, &Uplink::Reply(response.clone()), reply).ok();
        self.last = Some(LastReply {
            seq,
            crc: opened.crc,
            response,
        });
        n
    }

    /// Applies one decoded command and says what happened; a refusal changes nothing.
    pub fn execute<X, E, M, L, N, P>(&mut self, request: &Request, link: &mut Link<'_, X, P>) -> Response
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32> + Clone,
        N: NullSpace<f32> + FromSpec,
        P: ParameterStore,
    {
        let outcome = match *request {
            Request::Status => Ok(Response::Status(self.status(link))),
            Request::Arm { home } => self.arm(home, link),
            Request::Disarm => {
                link.servo.lock(|s| s.disarm());
                Ok(Response::Done)
            }
            Request::ClearFault => {
                link.servo.lock(|s| s.clear_fault());
                Ok(Response::Done)
            }
            Request::SetTrajectory(spec) => self.set_trajectory(&spec, link).map(|_| Response::Done),
            Request::SetSubTask(spec) => self.set_subtask(&spec, link).map(|_| Response::Done),
            Request::SetGains(gains) => self.set_gains(&gains, link).map(|_| Response::Done),
            Request::SetTorqueLimit(limit) => self.set_torque_limit(limit, link).map(|_| Response::Done),
            Request::GetParameters => Ok(Response::Parameters(
                link.servo.lock(|s| (*s.controller().parameters()).into()),
            )),
            Request::SetParameters(phi) => self.set_parameters(phi, link).map(|_| Response::Done),
            Request::GetSettings => Ok(Response::Settings(self.settings(link))),
            Request::Save => self.save(link).map(|_| Response::Done),
            Request::Load => self.load(link).map(|_| Response::Done),
            Request::Telemetry { decimation } => {
                link.telemetry.set_decimation(decimation);
                Ok(Response::Done)
            }
            Request::ResetMaxStepTime => {
                link.servo.lock(|s| s.reset_max_duration());
                Ok(Response::Done)
            }
        };
        outcome.unwrap_or_else(|r| {
            self.counters.refused = self.counters.refused.wrapping_add(1);
            Response::Refused(r)
        })
    }

    fn snapshot<X, E, M, L, N, P>(link: &mut Link<'_, X, P>) -> (ServoConfig, State)
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32>,
        N: NullSpace<f32>,
    {
        link.servo.lock(|s| (*s.config(), s.state()))
    }

    /// The parameter law in force (φ known, or the adaptation and its estimate).
    fn law<X, E, M, L, N, P>(link: &mut Link<'_, X, P>) -> L
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32> + Clone,
        N: NullSpace<f32>,
    {
        link.servo.lock(|s| s.controller().parameter_law().clone())
    }

    fn disarmed(state: State) -> Result<(), Refusal> {
        if state == State::Armed {
            Err(refuse("state", Reason::NotWhileArmed))
        } else {
            Ok(())
        }
    }

    /// The settings in force: gains and limits from the loop, sub-task and path as set.
    pub fn settings<X, E, M, L, N, P>(&self, link: &mut Link<'_, X, P>) -> Settings
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32>,
        N: NullSpace<f32>,
    {
        let (config, _) = Self::snapshot(link);
        let g = &config.controller.gains;
        Settings {
            gains: GainSettings {
                alpha: g.alpha,
                k_r: g.k_r,
                k_s: g.k_s,
            },
            torque_limit: config.controller.torque_limit,
            subtask: self.subtask,
            trajectory: self.trajectory,
        }
    }

    fn status<X, E, M, L, N, P>(&self, link: &mut Link<'_, X, P>) -> Status
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32>,
        N: NullSpace<f32>,
    {
        let (state, fault, time, counters, timer, config) = link.servo.lock(|s| {
            (
                s.state(),
                s.fault(),
                s.time(),
                s.counters(),
                s.timer(),
                *s.config(),
            )
        });
        let fault = fault.map(|f| {
            let mut text = Cut::<{ super::messages::TEXT_LEN }>(heapless::String::new());
            let _ = write!(text, "{f}");
            FaultReport {
                code: f.code(),
                text: text.0,
            }
        });
        let mut link_counters = self.counters;
        link_counters.telemetry_overflows = link.telemetry.overflows();
        Status {
            state: state_of(state),
            fault,
            time: time as f32,
            steps: counters.steps,
            dropped_frames: counters.dropped_frames,
            faults: counters.faults,
            step_last: timer.last,
            step_max: timer.max,
            deadline: config.deadline,
            counter_hz: self.config.counter_hz,
            sample_period: config.controller.sample_period,
            link_lengths: config.controller.geometry.link_lengths,
            telemetry_decimation: link.telemetry.decimation(),
            link: link_counters,
        }
    }

    /// Checks gains, limits and sub-task, and builds the controller for them on the loop's
    /// configuration `base`: the core's validation, then the sampled-data stability gate.
    fn prepare<L: ParameterLaw<f32>, N: NullSpace<f32> + FromSpec>(
        &self,
        base: &ServoConfig,
        law: L,
        gains: &GainSettings,
        torque_limit: [f32; 3],
        subtask: &SubTaskSpec,
    ) -> Result<Controller<f32, L, N>, Refusal> {
        let period = base.controller.sample_period;
        // The discrete error dynamics e ← (1 − αT_s)e and y_s ← (1 − k_s T_s)y_s stop being
        // monotone beyond αT_s = 1: refuse gains that fast for the rate.
        let rate = 1.0 / period;
        for a in gains.alpha {
            if a.is_finite() && a > rate {
                return Err(refuse("gains.alpha", Reason::OutOfRange { min: 0.0, max: rate }));
            }
        }
        if gains.k_s.is_finite() && gains.k_s > rate {
            return Err(refuse("gains.k_s", Reason::OutOfRange { min: 0.0, max: rate }));
        }
        for (t, max) in torque_limit.iter().zip(self.config.max_torque) {
            if !(t.is_finite() && *t > 0.0) {
                return Err(refuse("torque_limit", Reason::NotPositive));
            }
            if *t > max {
                return Err(refuse("torque_limit", Reason::OutOfRange { min: 0.0, max }));
            }
        }
        check_subtask(subtask)?;
        let task = N::from_spec(subtask).ok_or_else(|| refuse("subtask", Reason::Unsupported))?;
        let controller_config = ControllerConfig {
            gains: Gains {
                alpha: gains.alpha,
                k_r: gains.k_r,
                k_s: gains.k_s,
            },
            torque_limit,
            ..base.controller
        };
        let controller = Controller::new(controller_config, law, task).map_err(config_refusal)?;
        let g = &base.stability;
        let report = check_sampled_data(&controller_config, &g.nominal, &g.range, g.delay, g.margin);
        if !report.stable {
            return Err(refuse(
                "gains.k_r",
                Reason::Unstable {
                    loop_gain: report.loop_gain,
                    limit: report.limit,
                    max_stable_period: report.max_stable_period,
                },
            ));
        }
        Ok(controller)
    }

    /// Swaps `controller` in, carrying φ̂ over from the one it replaces.
    fn install<X, E, M, L, N, P>(
        link: &mut Link<'_, X, P>,
        mut controller: Controller<f32, L, N>,
    ) -> Result<(), Refusal>
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32>,
        N: NullSpace<f32>,
    {
        link.servo.lock(|s| {
            if L::ADAPTIVE {
                controller
                    .set_parameters(*s.controller().parameters())
                    .map_err(config_refusal)?;
            }
            s.replace_controller(controller).map_err(configure_refusal)
        })
    }

    fn set_gains<X, E, M, L, N, P>(
        &mut self,
        gains: &GainSettings,
        link: &mut Link<'_, X, P>,
    ) -> Result<(), Refusal>
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32> + Clone,
        N: NullSpace<f32> + FromSpec,
    {
        let (config, _) = Self::snapshot(link);
        let controller = self.prepare(
            &config,
            Self::law(link),
            gains,
            config.controller.torque_limit,
            &self.subtask,
        )?;
        Self::install(link, controller)
    }

    fn set_torque_limit<X, E, M, L, N, P>(
        &mut self,
        limit: [f32; 3],
        link: &mut Link<'_, X, P>,
    ) -> Result<(), Refusal>
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32> + Clone,
        N: NullSpace<f32> + FromSpec,
    {
        let (config, _) = Self::snapshot(link);
        let g = &config.controller.gains;
        let gains = GainSettings {
            alpha: g.alpha,
            k_r: g.k_r,
            k_s: g.k_s,
        };
        let controller = self.prepare(&config, Self::law(link), &gains, limit, &self.subtask)?;
        Self::install(link, controller)
    }

    fn set_subtask<X, E, M, L, N, P>(
        &mut self,
        spec: &SubTaskSpec,
        link: &mut Link<'_, X, P>,
    ) -> Result<(), Refusal>
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32> + Clone,
        N: NullSpace<f32> + FromSpec,
    {
        let (config, state) = Self::snapshot(link);
        check_subtask(spec)?;
        if state == State::Armed {
            match target_step(&self.subtask, spec) {
                None => return Err(refuse("subtask", Reason::NotWhileArmed)),
                Some(step) if step > self.config.max_subtask_step => {
                    let m = self.config.max_subtask_step;
                    return Err(refuse("subtask.target", Reason::OutOfRange { min: -m, max: m }));
                }
                Some(_) => {}
            }
        }
        let g = &config.controller.gains;
        let gains = GainSettings {
            alpha: g.alpha,
            k_r: g.k_r,
            k_s: g.k_s,
        };
        let controller = self.prepare(
            &config,
            Self::law(link),
            &gains,
            config.controller.torque_limit,
            spec,
        )?;
        Self::install(link, controller)?;
        self.subtask = *spec;
        Ok(())
    }

    /// Plans `spec` from the x_d in force and swaps the plan in; the plan is computed outside
    /// the lock, so it starts as late as the computation took (`Plan` skips that much).
    fn set_trajectory<X, E, M, L, N, P>(
        &mut self,
        spec: &TrajectorySpec,
        link: &mut Link<'_, X, P>,
    ) -> Result<(), Refusal>
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32>,
        N: NullSpace<f32>,
    {
        let (config, time, from, state) = link.servo.lock(|s| {
            let t = s.clock().time_f32();
            (*s.config(), s.time(), s.trajectory().sample(t), s.state())
        });
        // Disarmed, the plan is made again at arming from where the arm is (and checked
        // then for continuity); here only the path itself is checked.
        let from = if state == State::Armed {
            from
        } else {
            DesiredSample::hold(path_start(spec))
        };
        let new = plan(spec, &from, &self.plan_limits(&config))?;
        link.servo.lock(|s| {
            let late = (s.time() - time) as f32;
            s.set_trajectory(new.starting_at(late));
        });
        self.trajectory = *spec;
        Ok(())
    }

    fn arm<X, E, M, L, N, P>(
        &mut self,
        home: Option<[f32; 3]>,
        link: &mut Link<'_, X, P>,
    ) -> Result<Response, Refusal>
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32>,
        N: NullSpace<f32>,
    {
        let (config, state) = Self::snapshot(link);
        if state == State::Armed {
            return Err(refuse("state", Reason::NotWhileArmed));
        }
        if let Some(h) = home {
            for angle in h {
                within(angle, config.controller.limits.joint_angle.min(TAU), "arm.home")?;
            }
        }
        let limits = self.plan_limits(&config);
        let spec = self.trajectory;
        // Held while disarmed: the tick has nothing to do until this returns.
        link.servo.lock(|s| {
            let report = s.arm(home).map_err(arm_refusal)?;
            // The path starts where the arm is, at rest.
            let x = tip(s.config(), s.angles());
            match plan(&spec, &DesiredSample::hold(x), &limits) {
                Ok(p) => {
                    s.set_trajectory(p);
                    Ok(Response::Armed {
                        loop_gain: report.loop_gain,
                        limit: report.limit,
                        max_stable_period: report.max_stable_period,
                    })
                }
                Err(r) => {
                    s.disarm();
                    Err(r)
                }
            }
        })
    }

    fn set_parameters<X, E, M, L, N, P>(
        &mut self,
        phi: Parameters,
        link: &mut Link<'_, X, P>,
    ) -> Result<(), Refusal>
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32>,
        N: NullSpace<f32>,
    {
        link.servo.lock(|s| {
            Self::disarmed(s.state())?;
            s.set_parameters(ParameterVector::from(phi))
                .map_err(config_refusal)
        })
    }

    fn save<X, E, M, L, N, P>(&mut self, link: &mut Link<'_, X, P>) -> Result<(), Refusal>
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32>,
        N: NullSpace<f32>,
        P: ParameterStore,
    {
        let (state, parameters) = link
            .servo
            .lock(|s| (s.state(), (*s.controller().parameters()).into()));
        Self::disarmed(state)?;
        let image = Image {
            settings: self.settings(link),
            parameters,
        };
        link.store
            .save(&image)
            .map_err(|f| refuse("flash", Reason::Storage(f)))
    }

    fn load<X, E, M, L, N, P>(&mut self, link: &mut Link<'_, X, P>) -> Result<(), Refusal>
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32> + Clone,
        N: NullSpace<f32> + FromSpec,
        P: ParameterStore,
    {
        let (_, state) = Self::snapshot(link);
        Self::disarmed(state)?;
        let image = link
            .store
            .load()
            .map_err(|f| refuse("flash", Reason::Storage(f)))?;
        self.restore(&image, link)
    }

    /// Applies a saved image — gains, limits, sub-task, path and φ̂ — all checked as the
    /// commands are, all or nothing (disarmed only). Also what an application calls at boot
    /// with the image it loaded, keeping its defaults when this refuses.
    pub fn restore<X, E, M, L, N, P>(
        &mut self,
        image: &Image,
        link: &mut Link<'_, X, P>,
    ) -> Result<(), Refusal>
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32> + Clone,
        N: NullSpace<f32> + FromSpec,
    {
        let (config, time, state) = link.servo.lock(|s| (*s.config(), s.time(), s.state()));
        Self::disarmed(state)?;
        let settings = &image.settings;
        let mut controller = self.prepare(
            &config,
            Self::law(link),
            &settings.gains,
            settings.torque_limit,
            &settings.subtask,
        )?;
        controller
            .set_parameters(ParameterVector::from(image.parameters))
            .map_err(config_refusal)?;
        let new = plan(
            &settings.trajectory,
            &DesiredSample::hold(path_start(&settings.trajectory)),
            &self.plan_limits(&config),
        )?;
        link.servo.lock(|s| {
            Self::disarmed(s.state())?;
            s.replace_controller(controller).map_err(configure_refusal)?;
            let late = (s.time() - time) as f32;
            s.set_trajectory(new.starting_at(late));
            Ok(())
        })?;
        self.subtask = settings.subtask;
        self.trajectory = settings.trajectory;
        Ok(())
    }
}
