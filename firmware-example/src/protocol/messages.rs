//! The messages of the host protocol: one set of `no_std` types, serialised with postcard,
//! used by the board and by the host tool alike (PROTOCOL.md documents every one).
//!
//! Joints are numbered 1..=3 on the wire, as people and the paper number them; angles in
//! rad, lengths in m, times in s, torques in N·m, step times in counts of the board's
//! cycle counter ([`Status::counter_hz`] converts).

use controller_core::identification::excitation::FourierTrajectory;
pub use controller_core::identification::excitation::HARMONICS;
use core::fmt;
use heapless::String;
use serde::{Deserialize, Serialize};

/// φ̂ on the wire, in the order β₁ β₂ β₃ p₁ p₂ p₃ f_d1 f_d2 f_d3 a₁ a₂ a₃.
pub type Parameters = [f32; controller_core::PARAMETER_COUNT];

/// Longest field name in a [`Refusal`], bytes.
pub const FIELD_LEN: usize = 32;
/// Longest fault description in a [`FaultReport`], bytes.
pub const TEXT_LEN: usize = 48;

/// α, K_r and k_s (eqs. 11, 17, 23).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GainSettings {
    /// α = diag(α₁, α₂), 1/s.
    pub alpha: [f32; 2],
    /// K_r = diag, N·m·s/rad.
    pub k_r: [f32; 3],
    /// k_s, 1/s.
    pub k_s: f32,
}

/// A sub-task y_s(θ) (eqs. 20, 49).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum SubTaskSpec {
    /// y_s = θ_joint − target; `joint` numbered 1..=3.
    JointTarget {
        /// Joint number 1..=3.
        joint: u8,
        /// θ*, rad, within ±π.
        target: f32,
    },
    /// y_s = θ₁ + θ₂ + θ₃ − target: the tool's orientation in the plane.
    ToolOrientation {
        /// φ*, rad, within ±2π.
        target: f32,
    },
    /// y_s = Σ (distance of θᵢ outside [lowerᵢ, upperᵢ])².
    JointLimitBand {
        /// Lower edges, rad.
        lower: [f32; 3],
        /// Upper edges, rad.
        upper: [f32; 3],
    },
}

/// A desired path for the tip. Every change starts from the x_d, ẋ_d, ẍ_d in force with a
/// quintic blend (C²), so x_d never jumps unless a zero lead-in is asked for.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum TrajectorySpec {
    /// Blend to `center` in `lead_in` s, then the paper's circle around it:
    /// x_d = c + R (cos ωt, sin ωt)(1 − e^(−k t³)).
    Circle {
        /// c, m.
        center: [f32; 2],
        /// R, m (≥ 0).
        radius: f32,
        /// ω, rad/s.
        angular_rate: f32,
        /// k of the radius ramp, s⁻³ (> 0; the paper's 0.3).
        ramp_rate: f32,
        /// Duration of the blend to the centre, s (0: start at once, if x_d is near c).
        lead_in: f32,
    },
    /// Blend to `target` in `duration` s and hold it there.
    MoveTo {
        /// End point, m.
        target: [f32; 2],
        /// s (> 0).
        duration: f32,
    },
    /// Blend to `center` in `lead_in` s, then the exciting series of `host-sim excite`
    /// (controller-core's `FourierTrajectory`, its `[trajectory.fourier]` table):
    /// x_d = c + (1 − e^(−k t³)) Σₙ (aₙ sin nω_f t + bₙ cos nω_f t), n = 1..=5.
    Fourier {
        /// c, m: where the series starts and its mean.
        center: [f32; 2],
        /// ω_f, rad/s (> 0; period 2π/ω_f).
        base_frequency: f32,
        /// aₙ, (X, Z) amplitudes of sin nω_f t, m.
        sine: [[f32; 2]; HARMONICS],
        /// bₙ, (X, Z) amplitudes of cos nω_f t, m.
        cosine: [[f32; 2]; HARMONICS],
        /// k of the ramp, s⁻³ (> 0).
        ramp_rate: f32,
        /// Duration of the blend to the centre, s (0: start at once, if x_d is near c).
        lead_in: f32,
    },
}

impl TrajectorySpec {
    /// The series of a [`TrajectorySpec::Fourier`] (what the board follows after the blend);
    /// `None` for the other paths.
    pub fn fourier_series(&self) -> Option<FourierTrajectory<f32>> {
        match *self {
            TrajectorySpec::Fourier {
                center,
                base_frequency,
                sine,
                cosine,
                ramp_rate,
                ..
            } => Some(FourierTrajectory {
                center,
                base_frequency,
                sine,
                cosine,
                ramp_rate,
            }),
            _ => None,
        }
    }
}

/// What the host can change and save: gains, torque limits, sub-task, trajectory.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// α, K_r, k_s.
    pub gains: GainSettings,
    /// |τᵢ| limits, N·m.
    pub torque_limit: [f32; 3],
    /// The sub-task.
    pub subtask: SubTaskSpec,
    /// The desired path.
    pub trajectory: TrajectorySpec,
}

/// A command from the host. The postcard variant index is the command's number on the
/// wire (PROTOCOL.md); new commands are added at the end.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Request {
    /// 0: reply [`Response::Status`].
    Status,
    /// 1: run the start-up checks and enable the drivers; `home`: the joint angles the arm
    /// is at now (homing), or keep the encoders' offsets.
    Arm {
        /// θ at the home pose, rad.
        home: Option<[f32; 3]>,
    },
    /// 2: outputs safe, disarmed (always accepted).
    Disarm,
    /// 3: clear a latched fault (the loop stays disarmed).
    ClearFault,
    /// 4: a new path, blended from the one in force.
    SetTrajectory(TrajectorySpec),
    /// 5: a new sub-task (while armed: the same kind, the target moved at most
    /// `HandlerConfig::max_subtask_step`).
    SetSubTask(SubTaskSpec),
    /// 6: new gains, checked by the core and by the sampled-data stability gate.
    SetGains(GainSettings),
    /// 7: new torque limits, N·m (within what the drives give).
    SetTorqueLimit([f32; 3]),
    /// 8: reply [`Response::Parameters`] with φ̂.
    GetParameters,
    /// 9: set φ̂ (disarmed only).
    SetParameters(Parameters),
    /// 10: reply [`Response::Settings`].
    GetSettings,
    /// 11: save the settings and φ̂ to flash (disarmed only).
    Save,
    /// 12: load the settings and φ̂ from flash and apply them (disarmed only).
    Load,
    /// 13: one telemetry frame every `decimation` servo ticks (0 stops).
    Telemetry {
        /// Ticks per frame; 0 = off.
        decimation: u32,
    },
    /// 14: forget the maximum step time.
    ResetMaxStepTime,
}

/// Number of [`Request`] variants: a first message byte at or above it is an unknown command.
pub const REQUEST_KINDS: u8 = 15;

/// Where the loop is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ServoState {
    /// Drivers off.
    Disarmed,
    /// Running.
    Armed,
    /// A fault is latched, outputs safe.
    Faulted,
}

/// A latched fault: its stable code (PORTING.md §5) and its description.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FaultReport {
    /// `Fault::code()`.
    pub code: u16,
    /// `Fault`'s Display, cut to [`TEXT_LEN`] bytes.
    pub text: String<TEXT_LEN>,
}

/// What the link has seen since boot.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkCounters {
    /// Frames decoded and handled (duplicates included).
    pub frames: u32,
    /// Dropped: bad COBS encoding.
    pub cobs: u32,
    /// Dropped: longer than the largest request before a delimiter.
    pub oversized: u32,
    /// Dropped: CRC mismatch.
    pub crc: u32,
    /// Too short for header and CRC (dropped), or the message ends early (error reply).
    pub truncated: u32,
    /// Error reply: unknown command number.
    pub unknown: u32,
    /// Error reply: the message does not decode (bad value encoding, trailing bytes).
    pub malformed: u32,
    /// Commands refused (out-of-range values, wrong state, failed checks).
    pub refused: u32,
    /// Repeats of the last request (same sequence number and CRC): answered again, not
    /// applied again.
    pub duplicates: u32,
    /// Telemetry frames the servo tick produced but the queue to the sender was full.
    pub telemetry_overflows: u32,
}

/// The reply to [`Request::Status`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// Disarmed, armed or faulted.
    pub state: ServoState,
    /// The latched fault.
    pub fault: Option<FaultReport>,
    /// Trajectory time t, s (restarts at arming and at every new path).
    pub time: f32,
    /// Servo steps run since boot.
    pub steps: u32,
    /// Encoder samples dropped since boot.
    pub dropped_frames: u32,
    /// Faults latched since boot.
    pub faults: u32,
    /// Last step time, counts.
    pub step_last: u32,
    /// Longest step time since boot or [`Request::ResetMaxStepTime`], counts.
    pub step_max: u32,
    /// The step deadline, counts.
    pub deadline: u32,
    /// Counts per second of the step-time counter.
    pub counter_hz: u32,
    /// T_s, s.
    pub sample_period: f32,
    /// l₁, l₂, l₃ of the controlled arm, m (the host computes x from θ with them).
    pub link_lengths: [f32; 3],
    /// Telemetry decimation in force (0 = off).
    pub telemetry_decimation: u32,
    /// The link's counters.
    pub link: LinkCounters,
}

/// Why a flash image was not loaded or saved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StorageFailure {
    /// Nothing saved yet.
    Empty,
    /// The image is not this firmware's (wrong magic).
    Foreign,
    /// Saved by another format version.
    Version {
        /// The version found.
        found: u16,
    },
    /// Saved for another arm configuration (geometry, rate: the build's fingerprint).
    OtherArm {
        /// The fingerprint found.
        found: u32,
    },
    /// The image's checksum does not match: corrupt.
    Checksum,
    /// The image's checksum matches but its settings do not decode.
    Malformed,
    /// The flash region is corrupt beyond repair, or the flash driver failed.
    Flash,
    /// The flash region is full (cannot happen with one record; a driver error otherwise).
    Full,
}

/// Why a command was refused: which field, and what is wrong with it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Reason {
    /// Must be finite and > 0.
    NotPositive,
    /// Must be finite and ≥ 0.
    Negative,
    /// Must be finite.
    NotFinite,
    /// Contradicts another field.
    Inconsistent,
    /// Outside [min, max].
    OutOfRange {
        /// Smallest accepted value.
        min: f32,
        /// Largest accepted value.
        max: f32,
    },
    /// The sampled-data stability gate fails for these gains at this rate.
    Unstable {
        /// a = T_s · max K_r / λ_min(M).
        loop_gain: f32,
        /// The bound a must stay under.
        limit: f32,
        /// The largest T_s that would pass, s.
        max_stable_period: f32,
    },
    /// Not while armed: disarm first.
    NotWhileArmed,
    /// A fault is latched (code): clear it first.
    Faulted {
        /// `Fault::code()`.
        code: u16,
    },
    /// Arming found no good sample from this joint's encoder (1..=3).
    Encoder {
        /// Joint number.
        joint: u8,
    },
    /// Homing this joint failed (1..=3).
    Homing {
        /// Joint number.
        joint: u8,
    },
    /// Enabling this joint's driver failed (1..=3).
    Motor {
        /// Joint number.
        joint: u8,
    },
    /// This build cannot do that (e.g. a sub-task kind its loop was not built for).
    Unsupported,
    /// Flash storage.
    Storage(StorageFailure),
}

/// A refused command: nothing was changed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Refusal {
    /// The field, e.g. `gains.k_r`, `trajectory.radius`.
    pub field: String<FIELD_LEN>,
    /// What is wrong with it.
    pub reason: Reason,
}

impl Refusal {
    /// A refusal of `field` (cut to [`FIELD_LEN`] bytes).
    pub fn new(field: &str, reason: Reason) -> Self {
        Self {
            field: truncated(field),
            reason,
        }
    }
}

/// `s` cut at a character boundary to fit `N` bytes.
pub fn truncated<const N: usize>(s: &str) -> String<N> {
    let mut out = String::new();
    for c in s.chars() {
        if out.push(c).is_err() {
            break;
        }
    }
    out
}

/// The reply to a command.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Response {
    /// Applied.
    Done,
    /// Armed; the stability gate's numbers.
    Armed {
        /// a = T_s · max K_r / λ_min(M).
        loop_gain: f32,
        /// The bound a stays under.
        limit: f32,
        /// The largest T_s that would pass, s.
        max_stable_period: f32,
    },
    /// See [`Status`].
    Status(Status),
    /// The settings in force.
    Settings(Settings),
    /// φ̂.
    Parameters(Parameters),
    /// Refused; nothing changed.
    Refused(Refusal),
}

/// A frame with a valid CRC that is not a command (answered with [`Uplink::Error`] under
/// the frame's sequence number; nothing changes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum FrameError {
    /// The message ends before its fields do.
    Truncated,
    /// Unknown command number.
    UnknownCommand {
        /// The number received.
        kind: u8,
    },
    /// A field's encoding is invalid, or bytes follow the message.
    Malformed,
}

/// One servo tick, sampled every `decimation` ticks.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Telemetry {
    /// Servo steps since boot at this sample (wraps at 2³²).
    pub tick: u32,
    /// Trajectory time t, s.
    pub time: f32,
    /// θ, rad.
    pub theta: [f32; 3],
    /// θ̇ (estimated), rad/s.
    pub theta_dot: [f32; 3],
    /// e = x_d − x, m.
    pub task_error: [f32; 2],
    /// τ commanded, N·m.
    pub torque: [f32; 3],
    /// y_s.
    pub subtask: f32,
    /// φ̂ after the step.
    pub parameters: Parameters,
    /// Controller flags, bits [`FLAG_SINGULAR`] … [`FLAG_ADAPTATION_LIMITED`].
    pub flags: u8,
    /// Joints whose encoder sample was dropped this tick (bit j−1 for joint j).
    pub dropped: u8,
    /// Where the loop is after this tick.
    pub state: ServoState,
    /// Latched fault code, 0 for none.
    pub fault: u16,
    /// Last step time, counts.
    pub step_last: u32,
    /// Longest step time, counts.
    pub step_max: u32,
}

/// Telemetry flag: det(JJᵀ) below the singularity threshold (damped inverse).
pub const FLAG_SINGULAR: u8 = 1;
/// Telemetry flag: ‖J_s P‖ below the sub-task threshold (h faded out).
pub const FLAG_SUBTASK_DEGENERATE: u8 = 2;
/// Telemetry flag: τ was clipped to its limits.
pub const FLAG_SATURATED: u8 = 4;
/// Telemetry flag: φ̂ held or projected this step.
pub const FLAG_ADAPTATION_LIMITED: u8 = 8;

/// A frame from the board.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Uplink {
    /// The reply to the request with the frame's sequence number.
    Reply(Response),
    /// The request with the frame's sequence number was not a command.
    Error(FrameError),
    /// A telemetry sample; the frame's sequence number counts telemetry frames.
    Telemetry(Telemetry),
}

/// Number of [`Uplink`] variants.
pub const UPLINK_KINDS: u8 = 3;

impl fmt::Display for StorageFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StorageFailure::Empty => write!(f, "nothing saved in flash"),
            StorageFailure::Foreign => write!(f, "the flash holds a foreign image (not this firmware's)"),
            StorageFailure::Version { found } => {
                write!(f, "the image has format version {found}, not this firmware's")
            }
            StorageFailure::OtherArm { found } => {
                write!(
                    f,
                    "the image was saved for another arm configuration ({found:#010x})"
                )
            }
            StorageFailure::Checksum => write!(f, "the image is corrupt (checksum)"),
            StorageFailure::Malformed => write!(f, "the image's settings do not decode"),
            StorageFailure::Flash => write!(f, "the flash region is corrupt or the flash driver failed"),
            StorageFailure::Full => write!(f, "the flash region is full"),
        }
    }
}

impl fmt::Display for Reason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Reason::NotPositive => write!(f, "must be finite and greater than zero"),
            Reason::Negative => write!(f, "must be finite and not negative"),
            Reason::NotFinite => write!(f, "must be finite"),
            Reason::Inconsistent => write!(f, "inconsistent with the rest of the configuration"),
            Reason::OutOfRange { min, max } => write!(f, "must be within [{min}, {max}]"),
            Reason::Unstable {
                loop_gain,
                limit,
                max_stable_period,
            } => write!(
                f,
                "fails the sampled-data stability gate: loop gain {loop_gain} (limit {limit}); \
                 needs T_s below {max_stable_period} s or a lower K_r"
            ),
            Reason::NotWhileArmed => write!(f, "not while armed: disarm first"),
            Reason::Faulted { code } => write!(f, "fault {code:#06x} is latched: clear it first"),
            Reason::Encoder { joint } => write!(f, "no good sample from the encoder of joint {joint}"),
            Reason::Homing { joint } => write!(f, "homing joint {joint} failed"),
            Reason::Motor { joint } => write!(f, "enabling the driver of joint {joint} failed"),
            Reason::Unsupported => write!(f, "not supported by this build"),
            Reason::Storage(s) => write!(f, "{s}"),
        }
    }
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FrameError::Truncated => write!(f, "the message ends before its fields do"),
            FrameError::UnknownCommand { kind } => write!(f, "unknown command {kind}"),
            FrameError::Malformed => write!(f, "the message does not decode"),
        }
    }
}
