//! A simulated board for the protocol tests: the real `ServoLoop` over the simulated rig,
//! the command handler, a RAM flash store and the telemetry tap, wired as the firmware's
//! command task and tick would be.
#![allow(dead_code)]

use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::stability::ActuationDelay;
use controller_core::{Adaptive, AnySubTask, Asymptotic, Circle, Joint, JointTarget, Trajectory};
use firmware_example::board;
use firmware_example::protocol::frame::{self, MAX_REQUEST_BODY, MAX_UPLINK_FRAME};
use firmware_example::protocol::messages::{
    Request, SubTaskSpec, Telemetry, TrajectorySpec, Uplink, UPLINK_KINDS,
};
use firmware_example::protocol::plan::Path;
use firmware_example::protocol::{
    CommandHandler, Direct, HandlerConfig, Link, Plan, TelemetryControl, TelemetrySender, TelemetryTap,
};
use firmware_example::sim::{sim_encoders, sim_motors, Rig, SimEncoders, SimMotors};
use firmware_example::storage::ram::RamFlash;
use firmware_example::storage::{fingerprint, FlashStore};
use firmware_example::{ServoLoop, State};
use nalgebra::{Vector2, Vector3};

/// The loop with law (23) and a sub-task chosen at run time (the protocol may change it).
pub type Servo = ServoLoop<SimEncoders, SimMotors, Adaptive<f32>, Asymptotic<AnySubTask<f32>>, Plan>;
pub type Flash = RamFlash<Vec<u8>, 1024>;

pub const RATE_HZ: f32 = 10_000.0;

pub fn subtask_spec() -> SubTaskSpec {
    SubTaskSpec::JointTarget {
        joint: 2,
        target: 1.0,
    }
}

pub fn circle_spec() -> TrajectorySpec {
    let c = Circle::<f32>::paper();
    TrajectorySpec::Circle {
        center: c.center,
        radius: c.radius,
        angular_rate: c.angular_rate,
        ramp_rate: c.ramp_rate,
        lead_in: 2.0,
    }
}

pub struct Bench {
    pub servo: Servo,
    pub rig: Rig<f64>,
    pub handler: CommandHandler,
    pub store: FlashStore<Flash>,
    pub telemetry: TelemetryControl,
    pub tap: TelemetryTap,
    pub sender: TelemetrySender,
    pub seq: u16,
    /// Telemetry frames produced by the tick, decoded as the host would.
    pub frames: Vec<Telemetry>,
}

pub fn new_flash() -> Flash {
    RamFlash::new(vec![0xFF; 4 * 1024])
}

impl Bench {
    pub fn new() -> Self {
        Self::with_flash(new_flash())
    }

    pub fn with_flash(flash: Flash) -> Self {
        let home = board::HOME;
        let rig = Rig::paper_at(home);
        let subtask = AnySubTask::JointTarget(JointTarget {
            joint: Joint::Second,
            target: 1.0,
        });
        let mut config = board::servo_config(RATE_HZ, u32::MAX, ActuationDelay::None);
        // Noise-free encoders: a still joint repeats its reading, which the supervisor's
        // frozen-reading check (it needs sensor noise) would take for a stuck sensor.
        config = config.for_noise_free_encoders();
        let mut servo = ServoLoop::new(
            config,
            board::adaptation(),
            Asymptotic(subtask),
            Plan::path(Path::Circle(Circle::paper())),
            sim_encoders(board::encoder()),
            sim_motors(board::motor(), board::PWM_MAX),
        )
        .expect("valid configuration");
        rig.sense(servo.encoders_mut());
        let limits = HandlerConfig::example(1_000_000, config.controller.torque_limit);
        let store = FlashStore::new(flash, 0..4096, fingerprint(&config)).expect("two pages");
        Self {
            servo,
            rig,
            handler: CommandHandler::new(limits, subtask_spec(), circle_spec()),
            store,
            telemetry: TelemetryControl::new(),
            tap: TelemetryTap::new(),
            sender: TelemetrySender::new(),
            seq: 0,
            frames: Vec::new(),
        }
    }

    /// Feeds `bytes` to the handler as the UART would; the replies' frames.
    pub fn feed(&mut self, bytes: &[u8]) -> Vec<Vec<u8>> {
        let mut replies = Vec::new();
        let mut out = [0u8; MAX_UPLINK_FRAME];
        for &b in bytes {
            let mut servo = Direct(&mut self.servo);
            let mut link = Link {
                servo: &mut servo,
                store: &mut self.store,
                telemetry: &self.telemetry,
            };
            if let Some(n) = self.handler.receive(b, &mut link, &mut out) {
                replies.push(out[..n].to_vec());
            }
        }
        replies
    }

    pub fn frame(seq: u16, request: &Request) -> Vec<u8> {
        let mut out = [0u8; MAX_REQUEST_BODY * 2];
        let n = frame::encode::<_, MAX_REQUEST_BODY>(seq, request, &mut out).expect("fits");
        out[..n].to_vec()
    }

    /// Sends one request and returns the one reply.
    pub fn send(&mut self, request: Request) -> Uplink {
        self.seq = self.seq.wrapping_add(1);
        let seq = self.seq;
        let replies = self.feed(&Self::frame(seq, &request));
        assert_eq!(replies.len(), 1, "one reply to {request:?}");
        let (got, uplink) = decode_uplink(&replies[0]);
        assert_eq!(got, seq, "the reply carries the request's sequence number");
        uplink
    }

    /// Runs the closed loop for `seconds`, collecting telemetry; `each` sees the tick count.
    pub fn run(&mut self, seconds: f64) {
        let dt = f64::from(self.servo.config().controller.sample_period);
        let n = (seconds / dt).round() as u32;
        let mut out = [0u8; MAX_UPLINK_FRAME];
        for _ in 0..n {
            let result = self.servo.tick().copied();
            if let Some(sample) = self.tap.after_tick(&self.telemetry, &self.servo, &result) {
                let len = self.sender.encode(&sample, &mut out).expect("fits");
                match decode_uplink(&out[..len]).1 {
                    Uplink::Telemetry(t) => self.frames.push(t),
                    other => panic!("not telemetry: {other:?}"),
                }
            }
            if result.is_ok() {
                assert!(self.rig.actuate(self.servo.motors_mut(), dt));
                self.rig.sense(self.servo.encoders_mut());
            }
        }
    }

    /// The true tip's distance from the x_d the loop follows now, m.
    pub fn true_error(&self) -> f64 {
        let trig = JointTrig::new(&self.rig.theta());
        let x = Kinematics::new(
            &controller_core::ArmGeometry::<f64>::paper(),
            &trig,
            &Vector3::zeros(),
        )
        .position;
        let xd = self
            .servo
            .trajectory()
            .sample(self.servo.clock().time_f32())
            .position;
        (Vector2::new(f64::from(xd.x), f64::from(xd.y)) - x).norm()
    }

    /// Runs `seconds` and returns the largest true error over the last `window` s of them.
    pub fn run_measuring(&mut self, seconds: f64, window: f64) -> f64 {
        let dt = 1e-3;
        let steps = (seconds / dt).round() as u32;
        let from = ((seconds - window) / dt).round() as u32;
        let mut worst = 0.0f64;
        for k in 0..steps {
            self.run(dt);
            if k >= from {
                worst = worst.max(self.true_error());
            }
        }
        worst
    }
}

pub fn decode_uplink(wire: &[u8]) -> (u16, Uplink) {
    let mut buf = wire.to_vec();
    assert_eq!(buf.pop(), Some(0), "frames end with the delimiter");
    let n = cobs::decode_in_place(&mut buf).expect("valid COBS");
    frame::decode::<Uplink>(&buf[..n], UPLINK_KINDS).expect("a valid uplink frame")
}

/// Everything a command can change (the plan's samples stand for the plan).
#[derive(Debug, PartialEq)]
pub struct Snapshot {
    pub state: State,
    pub config: firmware_example::ServoConfig,
    pub phi: Vec<u32>,
    pub time: u32,
    pub plan: Vec<[u32; 6]>,
    pub settings: firmware_example::protocol::Settings,
    pub decimation: u32,
}

pub fn snapshot(b: &mut Bench) -> Snapshot {
    let plan = (0..50)
        .map(|i| {
            let s = b.servo.trajectory().sample(i as f32 * 0.37);
            [
                s.position.x,
                s.position.y,
                s.velocity.x,
                s.velocity.y,
                s.acceleration.x,
                s.acceleration.y,
            ]
            .map(f32::to_bits)
        })
        .collect();
    let settings = {
        let mut servo = firmware_example::protocol::Direct(&mut b.servo);
        let mut link = firmware_example::protocol::Link {
            servo: &mut servo,
            store: &mut b.store,
            telemetry: &b.telemetry,
        };
        b.handler.settings(&mut link)
    };
    Snapshot {
        state: b.servo.state(),
        config: *b.servo.config(),
        phi: b
            .servo
            .controller()
            .parameters()
            .iter()
            .map(|p| p.to_bits())
            .collect(),
        time: (b.servo.time() as f32).to_bits(),
        plan,
        settings,
        decimation: b.telemetry.decimation(),
    }
}
