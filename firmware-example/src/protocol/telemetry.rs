//! Telemetry: the servo tick takes a sample every `decimation` ticks (a copy, no encoding,
//! no waiting), hands it to a queue, and the command task encodes and sends it.
//!
//! ```text
//! servo tick (highest priority)          command task (low priority)
//!   tick() → TelemetryTap::after_tick ─┐   TelemetrySender::encode → UART
//!                 │ Some(sample)       └─► queue (e.g. heapless::spsc, full: count_overflow)
//!   TelemetryControl (atomics) ◄──────── CommandHandler sets the decimation
//! ```

use super::frame::{self, MAX_UPLINK_BODY};
use super::messages::{
    ServoState, Telemetry, Uplink, FLAG_ADAPTATION_LIMITED, FLAG_SATURATED, FLAG_SINGULAR,
    FLAG_SUBTASK_DEGENERATE,
};
use crate::encoders::Encoders;
use crate::motors::Motors;
use crate::servo::{Inactive, ServoLoop, State, TickReport};
use controller_core::{Flags, NullSpace, ParameterLaw, Trajectory};
use core::sync::atomic::{AtomicU32, Ordering};

/// What the command task tells the tick, and what the tick's side counts: atomics, so
/// that neither ever waits for the other.
#[derive(Debug, Default)]
pub struct TelemetryControl {
    decimation: AtomicU32,
    overflows: AtomicU32,
}

impl TelemetryControl {
    /// Telemetry off.
    pub const fn new() -> Self {
        Self {
            decimation: AtomicU32::new(0),
            overflows: AtomicU32::new(0),
        }
    }

    /// One sample every `decimation` ticks; 0 stops.
    pub fn set_decimation(&self, decimation: u32) {
        self.decimation.store(decimation, Ordering::Relaxed);
    }

    /// The decimation in force (0 = off).
    pub fn decimation(&self) -> u32 {
        self.decimation.load(Ordering::Relaxed)
    }

    /// Counts a sample the queue had no room for.
    pub fn count_overflow(&self) {
        self.overflows.fetch_add(1, Ordering::Relaxed);
    }

    /// Samples lost to a full queue since boot.
    pub fn overflows(&self) -> u32 {
        self.overflows.load(Ordering::Relaxed)
    }
}

/// Controller flags as the telemetry's bits.
pub fn flag_bits(flags: &Flags) -> u8 {
    let mut bits = 0;
    if flags.singular {
        bits |= FLAG_SINGULAR;
    }
    if flags.subtask_degenerate {
        bits |= FLAG_SUBTASK_DEGENERATE;
    }
    if flags.saturated {
        bits |= FLAG_SATURATED;
    }
    if flags.adaptation_limited {
        bits |= FLAG_ADAPTATION_LIMITED;
    }
    bits
}

/// The loop's state on the wire.
pub fn state_of(state: State) -> ServoState {
    match state {
        State::Disarmed => ServoState::Disarmed,
        State::Armed => ServoState::Armed,
        State::Faulted(_) => ServoState::Faulted,
    }
}

/// The tick's side: counts ticks down to the next sample. Owned by the servo tick.
#[derive(Clone, Copy, Debug, Default)]
pub struct TelemetryTap {
    countdown: u32,
    last: Option<Telemetry>,
    running: bool,
}

impl TelemetryTap {
    /// No sample taken yet.
    pub const fn new() -> Self {
        Self {
            countdown: 0,
            last: None,
            running: false,
        }
    }

    /// Call right after every tick with its result: a sample every `decimation` ticks that
    /// ran, and one more on the first tick that did not (its state and fault are current,
    /// the rest is the last sample's), so the host sees a fault at once. Costs an atomic
    /// load and a compare on the other ticks.
    pub fn after_tick<E: Encoders, M: Motors, L: ParameterLaw<f32>, N: NullSpace<f32>, R: Trajectory<f32>>(
        &mut self,
        control: &TelemetryControl,
        servo: &ServoLoop<E, M, L, N, R>,
        result: &Result<TickReport, Inactive>,
    ) -> Option<Telemetry> {
        let decimation = control.decimation();
        if decimation == 0 {
            self.countdown = 0;
            return None;
        }
        let timer = servo.timer();
        match result {
            Ok(report) => {
                self.running = true;
                if self.countdown > 1 {
                    self.countdown -= 1;
                    return None;
                }
                self.countdown = decimation;
                let sample = Telemetry {
                    tick: servo.counters().steps,
                    time: report.time,
                    theta: report.theta.into(),
                    theta_dot: report.theta_dot.into(),
                    task_error: report.task_error.into(),
                    torque: report.torque.into(),
                    subtask: report.subtask_value,
                    parameters: (*servo.controller().parameters()).into(),
                    flags: flag_bits(&report.flags),
                    dropped: report.dropped,
                    state: state_of(servo.state()),
                    fault: servo.fault().map_or(0, |f| f.code()),
                    step_last: timer.last,
                    step_max: timer.max,
                };
                self.last = Some(sample);
                Some(sample)
            }
            Err(_) if self.running => {
                self.running = false;
                self.countdown = 0;
                let mut sample = self.last?;
                sample.state = state_of(servo.state());
                sample.fault = servo.fault().map_or(0, |f| f.code());
                sample.step_last = timer.last;
                sample.step_max = timer.max;
                Some(sample)
            }
            Err(_) => None,
        }
    }
}

/// The command task's side: frames samples with their own sequence numbers (which count
/// telemetry frames, so the host sees what was lost).
#[derive(Clone, Copy, Debug, Default)]
pub struct TelemetrySender {
    seq: u16,
}

impl TelemetrySender {
    /// Sequence numbers from 0.
    pub const fn new() -> Self {
        Self { seq: 0 }
    }

    /// Encodes `sample` into `out` (at least [`frame::MAX_UPLINK_FRAME`] bytes); its length.
    pub fn encode(&mut self, sample: &Telemetry, out: &mut [u8]) -> Option<usize> {
        let n = frame::encode::<_, MAX_UPLINK_BODY>(self.seq, &Uplink::Telemetry(*sample), out).ok()?;
        self.seq = self.seq.wrapping_add(1);
        Some(n)
    }

    /// Passes over a sample the link had no room for: its sequence number is not reused, so
    /// the host counts it as lost.
    pub fn skip(&mut self) {
        self.seq = self.seq.wrapping_add(1);
    }
}
