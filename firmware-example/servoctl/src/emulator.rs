//! A board simulated on this computer: the firmware's command handler, telemetry tap and
//! `ServoLoop` (over the simulated rig of `firmware_example::sim`), with a RAM flash,
//! served on a TCP socket as the board's UART would be. For the tool's tests, and to try
//! the tool without hardware (`servoctl sim`).
//!
//! One thread does what the firmware's two tasks do, in turn: run the ticks that are due
//! (at `speed` × real time), take telemetry, serve the bytes that arrived. Like the UART's
//! transmit queue, the output buffer is bounded: telemetry that does not fit is dropped
//! and counted as an overflow.

use controller_core::stability::ActuationDelay;
use controller_core::{Adaptive, AnySubTask, Asymptotic, Circle, Joint, JointTarget};
use firmware_example::board;
use firmware_example::protocol::frame::MAX_UPLINK_FRAME;
use firmware_example::protocol::messages::{Refusal, StorageFailure, SubTaskSpec, TrajectorySpec};
use firmware_example::protocol::plan::Path;
use firmware_example::protocol::{
    CommandHandler, Direct, HandlerConfig, Link, Plan, TelemetryControl, TelemetrySender, TelemetryTap,
};
use firmware_example::sim::{sim_encoders, sim_motors, Rig, SimEncoders, SimMotors};
use firmware_example::storage::ram::RamFlash;
use firmware_example::storage::{fingerprint, FlashStore, ParameterStore};
use firmware_example::ServoLoop;
use std::io::{self, ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The emulated loop.
pub type Servo = ServoLoop<SimEncoders, SimMotors, Adaptive<f32>, Asymptotic<AnySubTask<f32>>, Plan>;
/// The emulated flash: 4 pages of 1 KB.
pub type Flash = RamFlash<Vec<u8>, 1024>;
/// Servo rate, Hz.
pub const RATE_HZ: f32 = 10_000.0;
/// Output buffered at most (what the UART's queue would hold), bytes.
const OUTPUT_LIMIT: usize = 64 * 1024;

/// The sub-task at boot (the paper's θ₂ → 1 rad).
pub fn default_subtask() -> SubTaskSpec {
    SubTaskSpec::JointTarget {
        joint: 2,
        target: 1.0,
    }
}

/// The path at boot: the paper's circle, blended to in 2 s from where the arm is armed.
pub fn default_trajectory() -> TrajectorySpec {
    let c = Circle::<f32>::paper();
    TrajectorySpec::Circle {
        center: c.center,
        radius: c.radius,
        angular_rate: c.angular_rate,
        ramp_rate: c.ramp_rate,
        lead_in: 2.0,
    }
}

/// Everything on the emulated board.
pub struct Board {
    /// The servo loop.
    pub servo: Servo,
    /// The simulated arm.
    pub rig: Rig<f64>,
    /// The command handler.
    pub handler: CommandHandler,
    /// Flash.
    pub store: FlashStore<Flash>,
    /// Telemetry switches.
    pub telemetry: TelemetryControl,
    tap: TelemetryTap,
    sender: TelemetrySender,
    /// What loading the flash at boot said.
    pub boot: Result<(), Refusal>,
    /// Ticks run since boot.
    pub ticks: u64,
}

impl Board {
    /// Boots on `flash`: the build's defaults, then the saved image if it is valid.
    pub fn boot(flash: Flash) -> Self {
        let home = board::HOME;
        let rig = Rig::paper_at(home);
        let mut config = board::servo_config(RATE_HZ, u32::MAX, ActuationDelay::None);
        // The emulated encoders have no noise: the supervisor's frozen-reading check (it
        // needs sensor noise) would take a still joint for a stuck sensor.
        config = config.for_noise_free_encoders();
        let subtask = AnySubTask::JointTarget(JointTarget {
            joint: Joint::Second,
            target: 1.0,
        });
        let mut servo = match ServoLoop::new(
            config,
            board::adaptation(),
            Asymptotic(subtask),
            Plan::path(Path::Circle(Circle::paper())),
            sim_encoders(board::encoder()),
            sim_motors(board::motor(), board::PWM_MAX),
        ) {
            Ok(s) => s,
            Err(e) => panic!("the example rig's configuration is valid: {e}"),
        };
        rig.sense(servo.encoders_mut());
        let mut store = match FlashStore::new(flash, 0..4096, fingerprint(&config)) {
            Ok(s) => s,
            Err(e) => panic!("the emulator's flash layout is valid: {e:?}"),
        };
        let limits = HandlerConfig::example(1_000_000, config.controller.torque_limit);
        let mut handler = CommandHandler::new(limits, default_subtask(), default_trajectory());
        let telemetry = TelemetryControl::new();
        let boot = match store.load() {
            Ok(image) => {
                let mut direct = Direct(&mut servo);
                let mut link = Link {
                    servo: &mut direct,
                    store: &mut store,
                    telemetry: &telemetry,
                };
                handler.restore(&image, &mut link)
            }
            Err(StorageFailure::Empty) => Ok(()),
            Err(f) => Err(Refusal::new(
                "flash",
                firmware_example::protocol::messages::Reason::Storage(f),
            )),
        };
        Self {
            servo,
            rig,
            handler,
            store,
            telemetry,
            tap: TelemetryTap::new(),
            sender: TelemetrySender::new(),
            boot,
            ticks: 0,
        }
    }

    /// A reset: everything boots again except the flash.
    pub fn reset(&mut self) {
        let flash = std::mem::replace(self.store.flash_mut(), RamFlash::new(Vec::new()));
        *self = Self::boot(flash);
    }

    /// One servo period; a telemetry frame into `out` if one is due (its length).
    fn tick(&mut self, out: &mut [u8]) -> Option<usize> {
        let dt = f64::from(self.servo.config().controller.sample_period);
        let result = self.servo.tick().copied();
        self.ticks += 1;
        let sample = self.tap.after_tick(&self.telemetry, &self.servo, &result);
        if result.is_ok() {
            // A model failure leaves the plant where it was; the loop's checks see the rest.
            let _ = self.rig.actuate(self.servo.motors_mut(), dt);
            self.rig.sense(self.servo.encoders_mut());
        }
        self.sender.encode(&sample?, out)
    }

    /// Handles received bytes; replies appended to `output`.
    fn receive(&mut self, bytes: &[u8], output: &mut Vec<u8>) {
        let mut out = [0u8; MAX_UPLINK_FRAME];
        for &b in bytes {
            let mut direct = Direct(&mut self.servo);
            let mut link = Link {
                servo: &mut direct,
                store: &mut self.store,
                telemetry: &self.telemetry,
            };
            if let Some(n) = self.handler.receive(b, &mut link, &mut out) {
                output.extend_from_slice(&out[..n]);
            }
        }
    }
}

type Job = Box<dyn FnOnce(&mut Board) + Send>;

/// The emulator's thread and socket.
pub struct Emulator {
    addr: SocketAddr,
    jobs: mpsc::Sender<Job>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Emulator {
    /// Listens on `addr` (e.g. `127.0.0.1:0` for any free port) and runs the board at
    /// `speed` × real time.
    pub fn spawn(addr: &str, speed: f64) -> io::Result<Self> {
        let listener = TcpListener::bind(addr)?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let (jobs, inbox) = mpsc::channel::<Job>();
        let stop = Arc::new(AtomicBool::new(false));
        let halt = stop.clone();
        let thread = std::thread::spawn(move || serve(listener, inbox, &halt, speed));
        Ok(Self {
            addr,
            jobs,
            stop,
            thread: Some(thread),
        })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Runs `f` on the board between two ticks and returns its result.
    pub fn with<R: Send + 'static>(&self, f: impl FnOnce(&mut Board) -> R + Send + 'static) -> R {
        let (tx, rx) = mpsc::channel();
        let job: Job = Box::new(move |b| {
            let _ = tx.send(f(b));
        });
        if self.jobs.send(job).is_err() {
            panic!("the emulator thread has stopped");
        }
        match rx.recv() {
            Ok(r) => r,
            Err(_) => panic!("the emulator thread has stopped"),
        }
    }

    /// Resets the board (the flash keeps its contents).
    pub fn reset(&self) {
        self.with(Board::reset);
    }

    /// Stops the thread and waits for it.
    pub fn stop(mut self) {
        self.halt();
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }

    /// Serves until the process ends (for `servoctl sim`).
    pub fn wait(mut self) {
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.halt();
    }
}

fn serve(listener: TcpListener, inbox: mpsc::Receiver<Job>, stop: &AtomicBool, speed: f64) {
    let mut board = Board::boot(RamFlash::new(vec![0xFF; 4096]));
    let mut client: Option<TcpStream> = None;
    let mut output: Vec<u8> = Vec::new();
    let mut frame = [0u8; MAX_UPLINK_FRAME];
    let start = Instant::now();
    let mut done: u64 = 0;
    let mut input = [0u8; 4096];
    while !stop.load(Ordering::Relaxed) {
        while let Ok(job) = inbox.try_recv() {
            job(&mut board);
        }
        if let Ok((s, _)) = listener.accept() {
            // A new connection replaces the old one, as a serial port reopened.
            if s.set_nonblocking(true).is_ok() && s.set_nodelay(true).is_ok() {
                client = Some(s);
                output.clear();
            }
        }
        let due = (start.elapsed().as_secs_f64() * f64::from(RATE_HZ) * speed) as u64;
        let mut budget = 20_000;
        while done < due && budget > 0 {
            if let Some(n) = board.tick(&mut frame) {
                if output.len() + n <= OUTPUT_LIMIT && client.is_some() {
                    output.extend_from_slice(&frame[..n]);
                } else {
                    board.telemetry.count_overflow();
                }
            }
            done += 1;
            budget -= 1;
        }
        if budget == 0 {
            // Behind real time (a slow machine): let it go rather than catch up in a burst.
            done = due;
        }
        let mut closed = false;
        if let Some(s) = client.as_mut() {
            match s.read(&mut input) {
                Ok(0) => closed = true,
                Ok(n) => board.receive(&input[..n], &mut output),
                Err(e) if e.kind() == ErrorKind::WouldBlock => {}
                Err(_) => closed = true,
            }
            while !output.is_empty() {
                match s.write(&output) {
                    Ok(n) => {
                        output.drain(..n);
                    }
                    Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                    Err(_) => {
                        closed = true;
                        break;
                    }
                }
            }
        }
        if closed {
            client = None;
            output.clear();
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}
