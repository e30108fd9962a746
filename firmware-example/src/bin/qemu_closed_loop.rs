//! The closed loop on an emulated STM32F405 (QEMU's `netduinoplus2` machine), as an RTIC 2
//! app with the structure of the board binary: the servo tick is a hardware task bound to a
//! timer's update interrupt at the highest priority and owns the loop; a status task at the
//! lowest priority reports once a second from a snapshot. The arm's physics — its rigid-body
//! model in f32 — is simulated on the target inside the tick, ahead of the loop's own work,
//! behind fake encoders and PWM outputs.
//!
//! The machine differs from the board in two ways this binary works around: QEMU 7.2 leaves
//! the RCC unimplemented (reads are 0, so waiting for HSERDY would spin forever: the reset
//! HSI clock is kept and no clock is configured) and it has no TIM1 (the tick comes from
//! TIM2; TIM5 is the free-running step counter). Both timers count at 1 GHz of virtual time.
//!
//! The host link is the board's: USART1, the USART QEMU connects to its first
//! `-serial` (a TCP socket on 127.0.0.1 in `cargo xtask qemu`), bytes moved by its interrupt
//! at priority 2, frames handled by the command task at priority 1 (`firmware_example::link`:
//! commands, telemetry frames, flash), the servo loop a shared resource whose lock ceiling is
//! the tick's priority. The flash is a RAM flash in a `.uninit` section, which neither the
//! start-up code nor a QEMU `system_reset` clears: φ̂ saved before a reset loads after it.
//!
//! After the 20 s tracking run (which alone the tracking, fault and frame figures of the
//! result line judge), the app demonstrates the supervisor: a wall appears at
//! X = 0.49 m (10⁴ N/m, 50 N·s/m), which the circling tip meets at 0.1 m/s; the collision is
//! timed from the first contact and the reflex runs. Then the fault is cleared, the arm put
//! back at rest at home and armed again, and 4 s later joint 2's encoder freezes (its frames
//! repeat bit for bit); the frozen reading is timed and the tip's distance from the path
//! measured at detection. The emulated encoders have ±5 counts of noise, as in the host HIL
//! test (the frozen-reading check needs sensor noise), and the arm a holding brake on a pin.
//!
//! Run with `cargo xtask qemu [--start-time S]` (QEMU with `-icount`, so simulated time is
//! instruction time and the run is deterministic). `--start-time S` reaches the firmware as
//! the semihosting command line `start-time=S`: the trajectory clock starts at S seconds and
//! the arm at rest on the path there. Output: defmt over semihosting; the last line
//! `RESULT …` is what xtask reads. With `session` on the command line the app instead boots
//! disarmed, as a board does, runs until QEMU is stopped and is driven over the UART (the
//! session of `cargo xtask qemu`); every 2500 ticks it logs a `WINDOW` line with the longest
//! step, tick handler and tick latency of those ticks, how many telemetry samples they took,
//! and the longest section the command task held the servo loop's lock (holding the tick off).
#![no_std]
#![no_main]

use core::cell::UnsafeCell;
use core::mem::MaybeUninit;
use core::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use firmware_example::link::Wake;
use firmware_example::protocol::{Plan, TelemetryControl};
use firmware_example::sim::{SimEncoders, SimMotors, SimPin};
use firmware_example::{ServoLoop, Status};

/// Servo rate, Hz of simulated time.
const RATE_HZ: u32 = 10_000;
/// Simulated duration, s.
const DURATION_S: u32 = 20;
/// The error is judged from this time on (after the clock's start), s.
const SETTLE_S: u32 = 10;
/// TIM2 and TIM5 of QEMU's STM32F405 count at 1 GHz of virtual time.
const TIMER_HZ: u32 = 1_000_000_000;
/// Must match `-icount shift=N` (virtual time per instruction = 2^N ns).
const ICOUNT_SHIFT: u32 = 1;
/// The deadline is what one period holds on an STM32F405 at 168 MHz at 1.25 cycles per
/// instruction (13 440 instructions at 10 kHz), expressed in timer counts of this machine.
const DEADLINE_INSTRUCTIONS: u32 = 168_000_000 / RATE_HZ * 4 / 5;
const COUNTS_PER_INSTRUCTION: u32 = (1 << ICOUNT_SHIFT) * (TIMER_HZ / 1_000_000_000);
const DEADLINE_COUNTS: u32 = DEADLINE_INSTRUCTIONS * COUNTS_PER_INSTRUCTION;
/// A bad encoder frame is injected every this many ticks.
const INJECT_EVERY: u32 = 1000;

/// Ticks per `WINDOW` line of a session.
const WINDOW_TICKS: u32 = 2500;

/// Encoder noise of the emulated encoders, counts (±, uniform), as in the host HIL test.
const ENCODER_NOISE: u16 = 5;
/// The demonstration's wall: X of its surface (normal +X), m; stiffness, N/m; damping, N·s/m.
const WALL_X: f32 = 0.49;
const WALL_STIFFNESS: f32 = 1e4;
const WALL_DAMPING: f32 = 50.0;
/// How long the demonstration waits for contact and an event, then for the reaction, ticks.
const WALL_TIMEOUT: u32 = 8 * RATE_HZ;
const REACTION_TICKS: u32 = RATE_HZ / 2;
/// Ticks after the re-arm at which joint 2's encoder freezes (past the supervisor's 2 s
/// arming time and the start-up transient), and how long the demonstration waits for it.
const FREEZE_AFTER: u32 = 4 * RATE_HZ;
const FROZEN_TIMEOUT: u32 = 2 * RATE_HZ;

/// One detection of the demonstration.
#[derive(Clone, Copy)]
pub struct Detection {
    /// Ticks from the fault (first contact; the freeze) to the tick the event came in.
    after: u32,
    /// The code of the fault the event latched (0: it latched none).
    code: u16,
    /// The true tip's distance from the path then, m.
    tip_error: f32,
}

/// Where the demonstration is.
#[derive(Clone, Copy, Default, PartialEq, Eq)]
enum Phase {
    /// The tracking run.
    #[default]
    Tracking,
    /// The wall is there; waiting for contact, the collision and its reaction.
    Wall,
    /// Re-armed at home; joint 2's encoder freezes at `FREEZE_AFTER`.
    Rearmed,
    /// Finished.
    Done,
}

/// The supervisor demonstration after the tracking run (see the module documentation).
#[derive(Clone, Copy, Default)]
pub struct Demo {
    phase: Phase,
    /// Ticks since the phase began.
    ticks: u32,
    /// The status and judgement at the end of the tracking run (the result line's tracking
    /// figures).
    tracking: Option<(Status, Judged)>,
    /// Supervisor events when the phase began.
    events: u32,
    /// Ticks into the wall phase of the first contact.
    contact: Option<u32>,
    collision: Option<Detection>,
    /// Ticks into the re-armed phase at which the encoder froze.
    frozen_at: Option<u32>,
    stuck: Option<Detection>,
    /// Events before the fault of their phase (before contact; before the freeze).
    false_alarms: u32,
    /// The re-arm was refused.
    rearm_failed: bool,
}

/// The drives with the arm's holding brake on a pin (high releases it).
type Drives = firmware_example::WithBrake<SimMotors, SimPin>;
type Servo = firmware_example::board::Servo<SimEncoders, Drives, Plan>;
/// The emulated brake grips this many ticks after it is commanded (30 ms). It holds the
/// arm while the loop is disarmed — in a session the board boots disarmed and is armed
/// over the UART later, at the home pose it was held at, as on a board (without it the
/// arm fell and swung while disarmed, and `arm(home)` declared a swinging arm at rest at
/// home: a model error the supervisor once read as a collision at the end of its arming
/// time).
const BRAKE_PERIODS: u32 = 300;

/// The telemetry switches, shared by the tick (sampling) and the command task (decimation).
static TELEMETRY: TelemetryControl = TelemetryControl::new();
/// Work queued for the command task.
static WAKE: Wake = Wake::new();
/// Received bytes dropped because the command task fell behind by a whole receive queue.
static RX_DROPPED: AtomicU32 = AtomicU32::new(0);
/// The longest the command task held the servo loop's lock (which holds the tick off), in
/// step-counter counts, since the last `WINDOW` line.
static LOCK_MAX: AtomicU32 = AtomicU32::new(0);

/// The step counter (TIM5), read where its owner, the tick, cannot lend it.
fn step_count() -> u32 {
    // SAFETY: a read of the free-running counter's CNT register, which has no side effect.
    unsafe { (*stm32f4xx_hal::pac::TIM5::ptr()).cnt().read().bits() }
}

/// The servo loop's RTIC lock for the command handler, timing each section it holds.
struct TimedLock<M>(M);

impl<M: rtic::Mutex> firmware_example::protocol::Exclusive for TimedLock<M> {
    type Target = M::T;

    fn lock<R>(&mut self, f: impl FnOnce(&mut M::T) -> R) -> R {
        self.0.lock(|target| {
            let start = step_count();
            let r = f(target);
            LOCK_MAX.fetch_max(step_count().wrapping_sub(start), Ordering::Relaxed);
            r
        })
    }
}

/// The emulated flash: two 2 KB pages (sequential-storage needs two; a saved image takes
/// ≈ 146 bytes).
const FLASH_PAGE: usize = 2048;
const FLASH_BYTES: usize = 2 * FLASH_PAGE;
type Flash = firmware_example::storage::ram::RamFlash<&'static mut [u8; FLASH_BYTES], FLASH_PAGE>;
type Store = firmware_example::storage::FlashStore<Flash>;
/// Marks a retained region that holds flash contents ("FLSH").
const RETAINED_MAGIC: u32 = 0x4853_4C46;

/// RAM that the start-up code leaves alone (`.uninit`, not zeroed, not loaded) and that a
/// QEMU `system_reset` keeps, as flash keeps its contents across a reset.
#[repr(C)]
struct Retained {
    magic: MaybeUninit<u32>,
    bytes: MaybeUninit<[u8; FLASH_BYTES]>,
}

struct RetainedCell(UnsafeCell<Retained>);

// SAFETY: the contents are handed out once (`retained_flash`), during init.
unsafe impl Sync for RetainedCell {}

#[link_section = ".uninit.retained_flash"]
static RETAINED: RetainedCell = RetainedCell(UnsafeCell::new(Retained {
    magic: MaybeUninit::uninit(),
    bytes: MaybeUninit::uninit(),
}));

/// The retained flash bytes, once: erased (0xFF) at power-on (QEMU starts with zeroed RAM,
/// so no magic), as the previous run left them after a reset.
fn retained_flash() -> Option<&'static mut [u8; FLASH_BYTES]> {
    static TAKEN: AtomicBool = AtomicBool::new(false);
    if TAKEN.swap(true, Ordering::AcqRel) {
        return None;
    }
    let cell = RETAINED.0.get();
    // SAFETY: taken once (the flag above), so this is the only reference; every bit pattern
    // is a valid u32 and u8, and the bytes are written in full before use when the magic is
    // missing; volatile accesses because their values come from before this run.
    unsafe {
        let magic = core::ptr::addr_of_mut!((*cell).magic).cast::<u32>();
        let bytes = core::ptr::addr_of_mut!((*cell).bytes).cast::<u8>();
        if magic.read_volatile() != RETAINED_MAGIC {
            for i in 0..FLASH_BYTES {
                bytes.add(i).write_volatile(0xFF);
            }
            magic.write_volatile(RETAINED_MAGIC);
        }
        Some(&mut *bytes.cast::<[u8; FLASH_BYTES]>())
    }
}

/// One `WINDOW` of a session: the longest step, tick and tick latency, in counts.
#[derive(Clone, Copy, Default)]
pub struct Window {
    ticks: u32,
    samples: u32,
    step_max: u32,
    isr_max: u32,
    latency_max: u32,
}

/// What the servo tick measures of the true (simulated) arm.
#[derive(Clone, Copy, Default)]
pub struct Judged {
    ticks: u32,
    error_now: f32,
    max_error_after_settle: f32,
    max_subtask_after_settle: f32,
    max_isr_counts: u32,
    isr_overruns: u32,
    plant_failures: u32,
}

fn to_instructions(counts: u32) -> u32 {
    counts / COUNTS_PER_INSTRUCTION
}

/// The semihosting command line: `start-time=S` (seconds, decimals allowed) in ticks, 0
/// without one, `None` if it is not a number; and whether it says `session`.
fn command_line() -> (Option<u64>, bool) {
    let mut buf = [0u8; 96];
    let mut block = [buf.as_mut_ptr() as usize, buf.len()];
    // SAFETY: SYS_GET_CMDLINE writes at most `block[1]` bytes into `buf` and the length back
    // into `block[1]`; both outlive the call.
    let status = unsafe {
        cortex_m_semihosting::syscall1(cortex_m_semihosting::nr::GET_CMDLINE, block.as_mut_ptr() as usize)
    };
    let len = block[1].min(buf.len());
    match (status, buf.get(..len)) {
        (0, Some(line)) => (
            parse_start_ticks(line),
            line.split(|c| c.is_ascii_whitespace()).any(|w| w == b"session"),
        ),
        _ => (Some(0), false),
    }
}

fn parse_start_ticks(line: &[u8]) -> Option<u64> {
    const KEY: &[u8] = b"start-time=";
    let Some(at) = line.windows(KEY.len()).position(|w| w == KEY) else {
        return Some(0);
    };
    let value = line.get(at + KEY.len()..)?;
    let (mut whole, mut fraction, mut scale, mut in_fraction) = (0u64, 0u64, 1u64, false);
    for &c in value.iter().take_while(|c| !c.is_ascii_whitespace()) {
        match c {
            b'.' if !in_fraction => in_fraction = true,
            b'0'..=b'9' if in_fraction => {
                if scale < 1_000_000_000 {
                    fraction = fraction * 10 + u64::from(c - b'0');
                    scale *= 10;
                }
            }
            b'0'..=b'9' => whole = whole.checked_mul(10)?.checked_add(u64::from(c - b'0'))?,
            _ => return None,
        }
    }
    let rate = u64::from(RATE_HZ);
    Some(whole.checked_mul(rate)? + (fraction * rate + scale / 2) / scale)
}

#[cortex_m_rt::exception]
unsafe fn HardFault(frame: &cortex_m_rt::ExceptionFrame) -> ! {
    firmware_example::runtime::report_hard_fault(frame);
    exit(false)
}

fn exit(ok: bool) -> ! {
    use cortex_m_semihosting::debug::{self, EXIT_FAILURE, EXIT_SUCCESS};
    debug::exit(if ok { EXIT_SUCCESS } else { EXIT_FAILURE });
    loop {
        cortex_m::asm::wfi();
    }
}

/// What the tick saw at the end of one period of the demonstration.
pub struct Seen {
    /// The loop's status snapshot.
    status: Status,
    /// The tracking judgement so far.
    judged: Judged,
    /// The true tip, m.
    tip: [f64; 2],
}

impl Demo {
    /// One tick of the demonstration after the tracking run; true when it is over.
    fn tick(
        &mut self,
        servo: &mut Servo,
        rig: &mut firmware_example::sim::Rig<f32>,
        seen: &Seen,
        reference: &controller_core::Circle<f64>,
        start: u64,
        home: [f32; 3],
    ) -> bool {
        use controller_core::Trajectory;
        let events = servo.counters().events;
        let new_event = events != self.events;
        self.events = events;
        let code = |servo: &Servo| servo.fault().map_or(0, |f| f.code());
        match self.phase {
            Phase::Tracking => {
                self.tracking = Some((seen.status, seen.judged));
                rig.plant.faults.wall = Some(controller_core::plant::Wall {
                    time: 0.0,
                    point: [WALL_X, 0.0],
                    normal: [1.0, 0.0],
                    stiffness: WALL_STIFFNESS,
                    damping: WALL_DAMPING,
                });
                self.enter(Phase::Wall);
                defmt::info!("demonstration: a wall at X = {=f32} m", WALL_X);
            }
            Phase::Wall => {
                if self.contact.is_none() && seen.tip[0] < f64::from(WALL_X) {
                    self.contact = Some(self.ticks);
                }
                if new_event && self.collision.is_none() {
                    match self.contact {
                        Some(c) => {
                            self.collision = Some(Detection {
                                after: self.ticks - c,
                                code: code(servo),
                                tip_error: seen.judged.error_now,
                            });
                            self.ticks = 0;
                        }
                        None => self.false_alarms += 1,
                    }
                }
                let reacted = self.collision.is_some() && self.ticks >= REACTION_TICKS;
                if reacted || self.ticks >= WALL_TIMEOUT {
                    // Back at home at rest, the wall gone, armed again, the path from its start.
                    let _ = servo.clear_fault();
                    *rig = firmware_example::sim::Rig::at_rest(
                        controller_core::plant::Plant::new(
                            firmware_example::board::ARM.geometry,
                            firmware_example::board::ARM.parameters,
                        ),
                        nalgebra::Vector3::from(home),
                        rig.shaft_offsets,
                        rig.substeps,
                    )
                    .with_brake(BRAKE_PERIODS);
                    rig.sense(servo.encoders_mut());
                    if servo.arm(Some(home)).is_err() {
                        self.rearm_failed = true;
                        self.phase = Phase::Done;
                        return true;
                    }
                    servo.set_clock(start);
                    self.events = servo.counters().events;
                    self.enter(Phase::Rearmed);
                    defmt::info!("demonstration: re-armed at home; joint 2's encoder freezes in 4 s");
                }
            }
            Phase::Rearmed => {
                // The true tip against x_d at the loop's own clock (restarted at `start`).
                let t = (start + u64::from(self.ticks)) as f64 / f64::from(RATE_HZ);
                let t = reference.recurrence().reduce(t);
                let x = reference.sample(t).position;
                let error = (x - nalgebra::Vector2::new(seen.tip[0], seen.tip[1])).norm() as f32;
                if self.ticks == FREEZE_AFTER {
                    servo.encoders_mut().1.spi_mut().inject.frozen = true;
                    self.frozen_at = Some(self.ticks);
                }
                if new_event && self.stuck.is_none() {
                    match self.frozen_at {
                        Some(f) => {
                            self.stuck = Some(Detection {
                                after: self.ticks - f,
                                code: code(servo),
                                tip_error: error,
                            })
                        }
                        None => self.false_alarms += 1,
                    }
                }
                let waited = self.frozen_at.is_some_and(|f| self.ticks >= f + FROZEN_TIMEOUT);
                let reacted = match (self.frozen_at, self.stuck) {
                    (Some(f), Some(d)) => self.ticks >= f + d.after + REACTION_TICKS,
                    _ => false,
                };
                if reacted || waited {
                    self.phase = Phase::Done;
                }
            }
            Phase::Done => return true,
        }
        self.ticks += 1;
        false
    }

    fn enter(&mut self, phase: Phase) {
        self.phase = phase;
        self.ticks = 0;
    }
}

#[rtic::app(device = stm32f4xx_hal::pac, dispatchers = [SDIO, FSMC])]
mod app {
    use super::*;
    use controller_core::model::kinematics::Kinematics;
    use controller_core::model::trig::JointTrig;
    use controller_core::plant::Plant;
    use controller_core::stability::ActuationDelay;
    use controller_core::{ArmGeometry, Circle, Joint, Trajectory};
    use defmt_semihosting as _;
    use firmware_example::board;
    use firmware_example::link::{self, CommandTask, RxQueue, TelemetryQueue, TxQueue};
    use firmware_example::pose::pose_with_theta2;
    use firmware_example::protocol::plan::Path;
    use firmware_example::protocol::TelemetryTap;
    use firmware_example::sim::SimEncoder;
    use firmware_example::sim::{sim_encoders, sim_motors, Rig};
    use firmware_example::storage::ram::RamFlash;
    use firmware_example::storage::{fingerprint, FlashStore};
    use firmware_example::{Inactive, Status, TickReport};
    use heapless::spsc::{Consumer, Producer, Queue};
    use nalgebra::{Vector2, Vector3};
    use stm32f4xx_hal::pac::{Interrupt, TIM2, TIM5, USART1};

    #[shared]
    struct Shared {
        /// The servo loop: run by the tick, reached by the command handler between ticks.
        servo: Servo,
        /// The servo tick's last snapshot, for the status task.
        status: Status,
        /// What the tick measured of the true arm.
        judged: Judged,
        /// The session's timing window.
        window: Window,
        /// The supervisor demonstration after the tracking run.
        demo: Demo,
    }

    #[local]
    struct Local {
        rig: Rig<f32>,
        /// Where the arm started (and is put back for the demonstration's second part).
        home: [f32; 3],
        tick_timer: TIM2,
        step_counter: TIM5,
        /// The trajectory clock's start, ticks.
        start: u64,
        /// Driven over the UART, no end (see the module documentation).
        session: bool,
        /// The controlled geometry and trajectory in f64, to judge the true arm exactly.
        geometry: ArmGeometry<f64>,
        reference: Circle<f64>,
        samples_in: Producer<'static, firmware_example::protocol::Telemetry, { link::TELEMETRY_CAPACITY }>,
        usart: USART1,
        rx_in: Producer<'static, u8, { link::RX_CAPACITY }>,
        tx_out: Consumer<'static, u8, { link::TX_CAPACITY }>,
        task: CommandTask<'static, Store>,
    }

    #[init(local = [
        rx_queue: RxQueue = Queue::new(),
        tx_queue: TxQueue = Queue::new(),
        sample_queue: TelemetryQueue = Queue::new(),
    ])]
    fn init(cx: init::Context) -> (Shared, Local) {
        let dp = cx.device;
        // TIM5: free-running 32-bit step counter (PSC 0, full-range ARR).
        let step_counter = dp.TIM5;
        step_counter.arr().write(|w| unsafe { w.bits(u32::MAX) });
        step_counter.cr1().write(|w| w.cen().set_bit());
        let (start, session) = command_line();
        let Some(start) = start else {
            defmt::error!("start-time on the semihosting command line is not a number of seconds");
            exit(false)
        };
        let trajectory = board::trajectory();
        let config = board::servo_config(RATE_HZ as f32, DEADLINE_COUNTS, ActuationDelay::None);
        let g = config.controller.geometry;
        let geometry = ArmGeometry {
            link_lengths: g.link_lengths.map(f64::from),
            gravity: f64::from(g.gravity),
        };
        let reference = Circle {
            center: trajectory.center.map(f64::from),
            radius: f64::from(trajectory.radius),
            angular_rate: f64::from(trajectory.angular_rate),
            ramp_rate: f64::from(trajectory.ramp_rate),
        };
        // A fresh start begins at home; a later one at rest on the path, with θ₂ where the
        // sub-task wants it (or at home).
        let arm = board::ARM;
        let theta2 = match arm.subtask.joint {
            Joint::Second => arm.subtask.target,
            _ => arm.home[1],
        };
        let home = if start == 0 {
            arm.home
        } else {
            let x = reference.sample(start as f64 / f64::from(RATE_HZ)).position;
            let (theta2, near) = (f64::from(theta2), f64::from(arm.home[2]));
            match pose_with_theta2(&geometry, Vector2::new(x.x, x.y), theta2, near) {
                Some(q) => q.map(|v| v as f32),
                None => {
                    defmt::error!("the path is out of reach at the start time");
                    exit(false)
                }
            }
        };
        // The emulated arm is the configured one.
        let rig = Rig::at_rest(
            Plant::new(arm.geometry, arm.parameters),
            Vector3::from(home),
            [0.7, -2.1, 3.0],
            1,
        )
        .with_brake(BRAKE_PERIODS);
        let mut encoders = sim_encoders(board::encoder());
        *encoders.0.spi_mut() = SimEncoder::new().with_noise(ENCODER_NOISE, 1);
        *encoders.1.spi_mut() = SimEncoder::new().with_noise(ENCODER_NOISE, 2);
        *encoders.2.spi_mut() = SimEncoder::new().with_noise(ENCODER_NOISE, 3);
        let mut servo = match ServoLoop::new(
            config,
            board::adaptation(),
            board::null_space(),
            Plan::path(Path::Circle(trajectory)),
            encoders,
            firmware_example::WithBrake {
                motors: sim_motors(board::motor(), board::PWM_MAX),
                brake: SimPin::default(),
            },
        ) {
            Ok(s) => s,
            Err(e) => {
                defmt::error!("configuration refused: {}", e);
                exit(false)
            }
        };
        rig.sense(servo.encoders_mut());

        // The command handler and the flash; at boot the saved settings and φ̂, if any.
        let Some(bytes) = retained_flash() else {
            exit(false)
        };
        let mut store =
            match FlashStore::new(RamFlash::new(bytes), 0..FLASH_BYTES as u32, fingerprint(&config)) {
                Ok(s) => s,
                Err(_) => {
                    defmt::error!("the emulated flash cannot hold the store");
                    exit(false)
                }
            };
        let mut handler = link::board_handler(TIMER_HZ, config.controller.torque_limit);
        link::restore_at_boot(&mut handler, &mut store, &mut servo, &TELEMETRY);

        if !session {
            match servo.arm(Some(home)) {
                Ok(r) => defmt::info!(
                    "armed: {=u32} Hz, sampled-data loop gain {=f32} < {=f32} (λ_min(M) = {=f32} kg·m², \
                     T_s max {=f32} s); deadline {=u32} instructions; clock starts at {=u64} ticks",
                    RATE_HZ,
                    r.loop_gain,
                    r.limit,
                    r.min_inertia_eigenvalue,
                    r.max_stable_period,
                    DEADLINE_INSTRUCTIONS,
                    start
                ),
                Err(e) => {
                    defmt::error!("refused to arm: {}", e);
                    exit(false)
                }
            }
            servo.set_clock(start);
        } else {
            defmt::info!("session: disarmed, commands on USART1");
        }

        // USART1 (QEMU's first -serial): RX interrupt on; TX interrupt while bytes wait. QEMU
        // leaves RCC and GPIO unmodelled and sends at once, so no clock, pins or baud rate.
        let usart = dp.USART1;
        usart
            .cr1()
            .write(|w| w.ue().set_bit().te().set_bit().re().set_bit().rxneie().set_bit());
        let (rx_in, rx_out) = cx.local.rx_queue.split();
        let (tx_in, tx_out) = cx.local.tx_queue.split();
        let (samples_in, samples_out) = cx.local.sample_queue.split();
        let task = CommandTask::new(handler, store, rx_out, tx_in, samples_out);

        // TIM2: the servo tick, an update interrupt every 1/RATE_HZ s.
        let tick_timer = dp.TIM2;
        tick_timer
            .arr()
            .write(|w| unsafe { w.bits(TIMER_HZ / RATE_HZ - 1) });
        tick_timer.dier().write(|w| w.uie().set_bit());
        tick_timer.cr1().write(|w| w.cen().set_bit());
        let status = servo.status(Err(Inactive::Disarmed));
        (
            Shared {
                servo,
                status,
                judged: Judged::default(),
                window: Window::default(),
                demo: Demo::default(),
            },
            Local {
                rig,
                home,
                tick_timer,
                step_counter,
                start,
                session,
                geometry,
                reference,
                samples_in,
                usart,
                rx_in,
                tx_out,
                task,
            },
        )
    }

    /// The servo tick: highest priority, runs the loop and the simulated world; a telemetry
    /// sample into the queue when one is due.
    #[task(binds = TIM2, priority = 3, local = [rig, home, tick_timer, step_counter, start, session, geometry, reference, samples_in, tap: TelemetryTap = TelemetryTap::new(), started: bool = false], shared = [servo, status, judged, window, demo])]
    fn servo_tick(mut cx: servo_tick::Context) {
        let l = cx.local;
        let now = || l.step_counter.cnt().read().bits();
        let start = now();
        // Counts since the update event: how late the tick started (QEMU's TIM2 keeps
        // counting past ARR, its updates every ARR + 1 counts from the start).
        let latency = l.tick_timer.cnt().read().bits() % (TIMER_HZ / RATE_HZ);
        l.tick_timer.sr().write(|w| unsafe { w.bits(0) });
        let mut p = cx.shared.judged.lock(|j| *j);
        let dt = 1.0 / RATE_HZ as f32;
        let (step, sampled) = cx.shared.servo.lock(|servo| {
            // The world during the period that just ended, under the duty written last tick.
            if *l.started {
                let drives = servo.motors_mut();
                let engaged = !drives.brake.high;
                if !l.rig.actuate_braked(&mut drives.motors, engaged, dt) {
                    p.plant_failures += 1;
                }
                l.rig.sense(servo.encoders_mut());
            }
            *l.started = true;
            // Every 1000th tick one encoder's next frame goes bad (bad parity, error flag or an
            // SPI error in turn): the loop must drop it, hold the last angle and keep going.
            if p.ticks % INJECT_EVERY == INJECT_EVERY / 2 {
                let n = p.ticks / INJECT_EVERY;
                let e = servo.encoders_mut();
                let enc = match n % 3 {
                    0 => &mut e.0,
                    1 => &mut e.1,
                    _ => &mut e.2,
                };
                let inject = &mut enc.spi_mut().inject;
                match (n / 3) % 3 {
                    0 => inject.bad_parity = 1,
                    1 => inject.error_flag = 1,
                    _ => inject.spi_errors = 1,
                }
            }
            let report: Result<TickReport, Inactive> = servo.tick_timed(now).copied();
            let sampled = match l.tap.after_tick(&TELEMETRY, servo, &report) {
                Some(sample) => {
                    if link::offer(l.samples_in, &TELEMETRY, sample) {
                        WAKE.set();
                    }
                    true
                }
                None => false,
            };
            cx.shared.status.lock(|s| *s = servo.status(report));
            (servo.timer().last, sampled)
        });
        if WAKE.is_set() {
            // Also recovers a wake-up lost while the command task was returning.
            let _ = command::spawn();
        }
        // Judge the true arm at the end of this period against x_d in f64 at the exact time
        // (reduced by f64 `fmod`, which is exact, not by the loop's fixed-point clock).
        let trig = JointTrig::new(&l.rig.theta().map(f64::from));
        let x = Kinematics::new(l.geometry, &trig, &Vector3::zeros()).position;
        let t = (*l.start + u64::from(p.ticks) + 1) as f64 / f64::from(RATE_HZ);
        let t = l.reference.recurrence().reduce(t);
        let e = (l.reference.sample(t).position - x).norm() as f32;
        p.error_now = e;
        p.ticks += 1;
        if p.ticks > SETTLE_S * RATE_HZ {
            p.max_error_after_settle = p.max_error_after_settle.max(e);
            p.max_subtask_after_settle = p.max_subtask_after_settle.max((l.rig.theta().y - 1.0).abs());
        }
        let isr = now().wrapping_sub(start);
        p.max_isr_counts = p.max_isr_counts.max(isr);
        if isr >= TIMER_HZ / RATE_HZ {
            p.isr_overruns += 1;
        }
        cx.shared.judged.lock(|j| *j = p);
        if *l.session {
            let ticks = cx.shared.window.lock(|w| {
                w.ticks += 1;
                w.samples += u32::from(sampled);
                w.step_max = w.step_max.max(step);
                w.isr_max = w.isr_max.max(isr);
                w.latency_max = w.latency_max.max(latency);
                w.ticks
            });
            if ticks >= WINDOW_TICKS {
                let _ = window_report::spawn();
            }
        }
        if p.ticks % RATE_HZ == 0 {
            let _ = report::spawn();
        }
        if !*l.session && p.ticks >= DURATION_S * RATE_HZ {
            let status = cx.shared.status.lock(|s| *s);
            let done = cx.shared.demo.lock(|demo| {
                cx.shared.servo.lock(|servo| {
                    demo.tick(
                        servo,
                        l.rig,
                        &Seen {
                            status,
                            judged: p,
                            tip: [x.x, x.y],
                        },
                        l.reference,
                        *l.start,
                        *l.home,
                    )
                })
            });
            if done {
                l.tick_timer.cr1().write(|w| w.cen().clear_bit());
                let _ = finish::spawn();
            }
        }
    }

    /// USART1: moves bytes between the UART and the queues until neither has any to move. A
    /// received byte goes to the command task; while bytes wait to be sent, TX-empty
    /// interrupts are on (QEMU's UART is ready again at once, so one interrupt sends them all).
    /// With the receive queue full the byte is left in the UART and its interrupt turned off
    /// until the command task has made room: QEMU delivers no further byte while one waits, so
    /// the emulated link loses nothing however slowly the emulator runs against the host (a
    /// board's UART would overrun instead, and the frame's CRC drop what was lost).
    #[task(binds = USART1, priority = 2, local = [usart, rx_in, tx_out])]
    fn uart(cx: uart::Context) {
        let l = cx.local;
        let (mut received, mut sent) = (false, false);
        loop {
            let sr = l.usart.sr().read();
            if sr.rxne().bit_is_set() && l.rx_in.ready() {
                let byte = l.usart.dr().read().bits() as u8;
                if l.rx_in.enqueue(byte).is_err() {
                    RX_DROPPED.fetch_add(1, Ordering::Relaxed);
                }
                received = true;
            } else if sr.txe().bit_is_set() && l.tx_out.ready() {
                if let Some(b) = l.tx_out.dequeue() {
                    l.usart.dr().write(|w| unsafe { w.bits(u16::from(b)) });
                    sent = true;
                }
            } else {
                break;
            }
        }
        let waiting = l.tx_out.ready();
        let room = l.rx_in.ready();
        let cr1 = l.usart.cr1().read();
        if waiting != cr1.txeie().bit_is_set() || room != cr1.rxneie().bit_is_set() {
            l.usart
                .cr1()
                .modify(|_, w| w.txeie().bit(waiting).rxneie().bit(room));
        }
        // New bytes, or room made (a command task that stopped for lack of room may go on).
        if received || sent {
            WAKE.set();
            let _ = command::spawn();
        }
    }

    /// The command task: frames in, replies and telemetry out, flash; below the UART's byte
    /// interrupt and the tick. Runs until its queues are empty.
    #[task(priority = 1, local = [task], shared = [servo])]
    async fn command(cx: command::Context) {
        let mut servo = TimedLock(cx.shared.servo);
        loop {
            WAKE.take();
            let _ = cx.local.task.run(&mut servo, &TELEMETRY);
            // The UART's interrupt starts the transmitter for what was queued and takes bytes
            // again if it had stopped for want of room.
            rtic::pend(Interrupt::USART1);
            if !WAKE.is_set() {
                break;
            }
        }
    }

    /// A session's timing window (see the module documentation), in instructions.
    #[task(priority = 1, shared = [window])]
    async fn window_report(mut cx: window_report::Context) {
        let w = cx.shared.window.lock(core::mem::take);
        defmt::println!(
            "WINDOW ticks={=u32} samples={=u32} step_max_instr={=u32} isr_max_instr={=u32} \
             latency_max_instr={=u32} lock_max_instr={=u32} telemetry_overflows={=u32} rx_dropped={=u32}",
            w.ticks,
            w.samples,
            to_instructions(w.step_max),
            to_instructions(w.isr_max),
            to_instructions(w.latency_max),
            to_instructions(LOCK_MAX.swap(0, Ordering::Relaxed)),
            TELEMETRY.overflows(),
            RX_DROPPED.load(Ordering::Relaxed)
        );
    }

    /// Once a second: the status line, from the tick's snapshot.
    #[task(priority = 1, shared = [status, judged])]
    async fn report(mut cx: report::Context) {
        let p = cx.shared.judged.lock(|j| *j);
        let s = cx.shared.status.lock(|s| *s);
        defmt::info!(
            "t = {=u32} s  |e| = {=f32} mm  max ISR {=u32} instructions  {}  step max {=u32} instructions",
            p.ticks / RATE_HZ,
            p.error_now * 1e3,
            to_instructions(p.max_isr_counts),
            s.state,
            to_instructions(s.timer.max)
        );
    }

    /// After the run: the result line, then exit.
    #[task(priority = 1, shared = [status, judged, demo])]
    async fn finish(mut cx: finish::Context) {
        let demo = cx.shared.demo.lock(|d| *d);
        let overall = cx.shared.status.lock(|s| *s);
        let Some((s, p)) = demo.tracking else {
            defmt::error!("the tracking run did not end");
            exit(false)
        };
        if let firmware_example::State::Faulted(f) = s.state {
            defmt::error!("latched fault {=u16:#x}: {}", f.code(), f);
        }
        let ms = |d: Option<Detection>| d.map_or(f32::NAN, |d| d.after as f32 * 1e3 / RATE_HZ as f32);
        let code = |d: Option<Detection>| d.map_or(0, |d| d.code);
        if demo.rearm_failed {
            defmt::error!("the demonstration's re-arm was refused");
        }
        defmt::println!(
            "RESULT max_e_mm={=f32} faults={=u32} dropped={=u32} steps={=u32} \
             step_max_instr={=u32} step_last_instr={=u32} deadline_instr={=u32} \
             subtask_max_rad={=f32} isr_overruns={=u32} plant_failures={=u32} \
             collision_code={=u16} collision_ms={=f32} collision_tip_mm={=f32} stuck_code={=u16} \
             stuck_ms={=f32} stuck_tip_mm={=f32} demo_false_alarms={=u32} demo_step_max_instr={=u32}",
            p.max_error_after_settle * 1e3,
            s.counters.faults,
            s.counters.dropped_frames,
            s.counters.steps,
            to_instructions(s.timer.max),
            to_instructions(s.timer.last),
            DEADLINE_INSTRUCTIONS,
            p.max_subtask_after_settle,
            p.isr_overruns,
            p.plant_failures,
            code(demo.collision),
            ms(demo.collision),
            demo.collision.map_or(f32::NAN, |d| d.tip_error * 1e3),
            code(demo.stuck),
            ms(demo.stuck),
            demo.stuck.map_or(f32::NAN, |d| d.tip_error * 1e3),
            demo.false_alarms + u32::from(demo.rearm_failed),
            to_instructions(overall.timer.max)
        );
        exit(true)
    }
}
