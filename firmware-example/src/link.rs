//! The board's end of the host link, between the UART's interrupt and the servo loop, the
//! same on every board (and on the host, where it is tested):
//!
//! ```text
//! UART interrupt (priority 2)      command task (priority 1)              servo tick (highest)
//!   RX byte ──► RxQueue ─────────► CommandTask::run ◄── TelemetryQueue ◄── TelemetryTap sample
//!   TX byte ◄── TxQueue ◄────────── replies, telemetry frames
//! ```
//!
//! Every queue is a lock-free single-producer single-consumer ring (`heapless::spsc`), so no
//! side ever waits for or masks another. The command task owns the [`CommandHandler`] and
//! the flash store: the slow work (the stability gate, planning, flash) runs at its priority,
//! below the UART's byte interrupt (which must not lose bytes while a command is checked) and
//! far below the servo tick.

use crate::encoders::Encoders;
use crate::motors::Motors;
use crate::protocol::frame::MAX_UPLINK_FRAME;
use crate::protocol::handler::{CommandHandler, Direct, Exclusive, FromSpec, HandlerConfig, Link, Servo};
use crate::protocol::messages::{Refusal, StorageFailure, SubTaskSpec, Telemetry, TrajectorySpec};
use crate::protocol::{TelemetryControl, TelemetrySender};
use crate::storage::ParameterStore;
use controller_core::{NullSpace, ParameterLaw};
use core::sync::atomic::{AtomicBool, Ordering};
use heapless::spsc::{Consumer, Producer, Queue};

/// Bytes received and not yet handled (one request frame is at most 66 bytes).
pub const RX_CAPACITY: usize = 256;
/// Bytes waiting for the transmitter: a few telemetry frames and a reply.
pub const TX_CAPACITY: usize = 1024;
/// Telemetry samples waiting to be framed (at full rate, one per tick).
pub const TELEMETRY_CAPACITY: usize = 8;

/// Received bytes, UART interrupt → command task.
pub type RxQueue = Queue<u8, RX_CAPACITY>;
/// Bytes to send, command task → UART interrupt.
pub type TxQueue = Queue<u8, TX_CAPACITY>;
/// Samples, servo tick → command task.
pub type TelemetryQueue = Queue<Telemetry, TELEMETRY_CAPACITY>;

/// "The command task has work": set by whoever queues something for it, taken by the task
/// before it looks at its queues, so that work queued while it runs is never left behind
/// (the servo tick checks it every period and spawns the task again if a wake-up was lost
/// in the instant the task was returning).
#[derive(Debug, Default)]
pub struct Wake(AtomicBool);

impl Wake {
    /// Nothing to do.
    pub const fn new() -> Self {
        Self(AtomicBool::new(false))
    }

    /// Marks work queued.
    pub fn set(&self) {
        self.0.store(true, Ordering::Release);
    }

    /// Whether work was queued since the last [`Self::take`], clearing the mark.
    pub fn take(&self) -> bool {
        self.0.swap(false, Ordering::AcqRel)
    }

    /// Whether work is marked.
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::Acquire)
    }
}

/// The servo tick's side of telemetry: queues `sample` for the command task; a full queue
/// counts an overflow and drops it. Returns whether it was queued (then wake the task).
pub fn offer<const N: usize>(
    queue: &mut Producer<'_, Telemetry, N>,
    control: &TelemetryControl,
    sample: Telemetry,
) -> bool {
    if queue.enqueue(sample).is_err() {
        control.count_overflow();
        false
    } else {
        true
    }
}

/// What [`CommandTask::run`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Progress {
    /// Bytes handed to the handler.
    pub received: usize,
    /// Bytes queued for the transmitter.
    pub queued: usize,
    /// Telemetry frames queued.
    pub telemetry: usize,
    /// Received bytes left for later: the transmit queue had no room for another reply.
    pub blocked: bool,
}

/// The command task's state and work: frames in, replies and telemetry out.
pub struct CommandTask<'q, P> {
    /// Decodes, checks and applies commands.
    pub handler: CommandHandler,
    /// Where settings and φ̂ are saved.
    pub store: P,
    sender: TelemetrySender,
    rx: Consumer<'q, u8, RX_CAPACITY>,
    tx: Producer<'q, u8, TX_CAPACITY>,
    samples: Consumer<'q, Telemetry, TELEMETRY_CAPACITY>,
    /// Telemetry frames queued for the transmitter since boot.
    pub telemetry_frames: u32,
}

impl<'q, P: ParameterStore> CommandTask<'q, P> {
    /// The task over its ends of the three queues.
    pub fn new(
        handler: CommandHandler,
        store: P,
        rx: Consumer<'q, u8, RX_CAPACITY>,
        tx: Producer<'q, u8, TX_CAPACITY>,
        samples: Consumer<'q, Telemetry, TELEMETRY_CAPACITY>,
    ) -> Self {
        Self {
            handler,
            store,
            sender: TelemetrySender::new(),
            rx,
            tx,
            samples,
            telemetry_frames: 0,
        }
    }

    fn room(&self) -> usize {
        self.tx.capacity() - self.tx.len()
    }

    fn queue(&mut self, bytes: &[u8]) -> usize {
        let mut n = 0;
        for &b in bytes {
            if self.tx.enqueue(b).is_err() {
                break;
            }
            n += 1;
        }
        n
    }

    /// Handles every byte received (one reply per frame, while the transmit queue has room
    /// for one), then frames every telemetry sample that fits beside room for a reply; the
    /// others are dropped and counted as overflows (their sequence numbers are skipped, so the
    /// host sees the gap). Returns at once when the queues are empty.
    pub fn run<X, E, M, L, N>(&mut self, servo: &mut X, telemetry: &TelemetryControl) -> Progress
    where
        X: Exclusive<Target = Servo<E, M, L, N>>,
        E: Encoders,
        M: Motors,
        L: ParameterLaw<f32> + Clone,
        N: NullSpace<f32> + FromSpec,
    {
        let mut progress = Progress::default();
        let mut reply = [0u8; MAX_UPLINK_FRAME];
        loop {
            if self.room() < MAX_UPLINK_FRAME {
                progress.blocked = self.rx.ready();
                break;
            }
            let Some(byte) = self.rx.dequeue() else {
                break;
            };
            progress.received += 1;
            let mut link = Link {
                servo: &mut *servo,
                store: &mut self.store,
                telemetry,
            };
            if let Some(n) = self.handler.receive(byte, &mut link, &mut reply) {
                progress.queued += self.queue(reply.get(..n).unwrap_or(&[]));
            }
        }
        while let Some(sample) = self.samples.dequeue() {
            // Room for the largest frame and for a reply after it.
            if self.room() < 2 * MAX_UPLINK_FRAME {
                self.sender.skip();
                telemetry.count_overflow();
                continue;
            }
            if let Some(n) = self.sender.encode(&sample, &mut reply) {
                progress.queued += self.queue(reply.get(..n).unwrap_or(&[]));
                progress.telemetry += 1;
                self.telemetry_frames = self.telemetry_frames.wrapping_add(1);
            }
        }
        progress
    }
}

/// [`Exclusive`] over an RTIC shared resource: the handler's short sections run under the
/// resource's lock (its ceiling is the servo tick's priority).
#[cfg(all(feature = "rt", target_os = "none"))]
pub struct Locked<M>(pub M);

#[cfg(all(feature = "rt", target_os = "none"))]
impl<M: rtic::Mutex> Exclusive for Locked<M> {
    type Target = M::T;

    fn lock<R>(&mut self, f: impl FnOnce(&mut M::T) -> R) -> R {
        self.0.lock(f)
    }
}

/// The command handler of a board built from [`crate::board::ARM`]: the arm's sub-task and
/// circle as the settings in force, the handler's checks for a cycle counter of `counter_hz`
/// and the controller's torque limit.
pub fn board_handler(counter_hz: u32, torque_limit: [f32; 3]) -> CommandHandler {
    let arm = crate::board::ARM;
    let circle = arm.trajectory;
    CommandHandler::new(
        HandlerConfig::example(counter_hz, torque_limit),
        SubTaskSpec::JointTarget {
            joint: arm.subtask.joint.number(),
            target: arm.subtask.target,
        },
        TrajectorySpec::Circle {
            center: circle.center,
            radius: circle.radius,
            angular_rate: circle.angular_rate,
            ramp_rate: circle.ramp_rate,
            lead_in: 0.0,
        },
    )
}

/// What the boot found in flash.
#[derive(Clone, Debug, PartialEq)]
pub enum Restored {
    /// The saved settings and φ̂ are in force.
    Loaded,
    /// The saved image was refused; the build's settings stay.
    Refused(Refusal),
    /// Nothing saved yet.
    Empty,
    /// The flash could not be read; the build's settings stay.
    NotLoaded(StorageFailure),
}

/// At boot, before the loop is armed: the settings and φ̂ saved in `store`, if any, put in
/// force through `handler` (with its checks, as a `Load` command would). Logged on defmt.
pub fn restore_at_boot<E, M, L, N, P>(
    handler: &mut CommandHandler,
    store: &mut P,
    servo: &mut Servo<E, M, L, N>,
    telemetry: &TelemetryControl,
) -> Restored
where
    E: Encoders,
    M: Motors,
    L: ParameterLaw<f32> + Clone,
    N: NullSpace<f32> + FromSpec,
    P: ParameterStore,
{
    let restored = match store.load() {
        Ok(image) => {
            let mut direct = Direct(servo);
            let mut link = Link {
                servo: &mut direct,
                store,
                telemetry,
            };
            match handler.restore(&image, &mut link) {
                Ok(()) => Restored::Loaded,
                Err(r) => Restored::Refused(r),
            }
        }
        Err(StorageFailure::Empty) => Restored::Empty,
        Err(f) => Restored::NotLoaded(f),
    };
    #[cfg(feature = "defmt")]
    match &restored {
        Restored::Loaded => defmt::info!("settings and φ̂ loaded from flash"),
        Restored::Refused(r) => defmt::warn!(
            "the image in flash was refused, defaults kept: {}",
            defmt::Display2Format(r)
        ),
        Restored::Empty => defmt::info!("flash empty: the build's settings"),
        Restored::NotLoaded(f) => {
            defmt::warn!("flash not loaded, defaults kept: {}", defmt::Display2Format(f))
        }
    }
    restored
}
