//! `servoctl excite` against the emulated board: the committed exciting trajectory
//! (host-sim/scenarios/excite.toml) is read from its scenario file, the board accepts it
//! while armed, and the telemetry's x_d (x from θ plus e) is the series itself after the
//! blend, with the tip tracking it (φ̂(0) = 0, as the board boots); and the recording of it is
//! a log `host-sim identify` reads.

use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::{ArmGeometry, Trajectory};
use firmware_example::board;
use firmware_example::protocol::messages::{Request, Response, ServoState, SubTaskSpec, Telemetry};
use nalgebra::{Vector2, Vector3};
use servoctl::client::Client;
use servoctl::emulator::Emulator;
use servoctl::excite::fourier_from_scenario;
use servoctl::record::CsvRecorder;
use servoctl::transport;
use std::time::Duration;

const SPEED: f64 = 10.0;
const LEAD_IN: f32 = 2.0;

fn scenario() -> String {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../host-sim/scenarios/excite.toml"
    );
    std::fs::read_to_string(path).expect("host-sim/scenarios/excite.toml")
}

#[test]
fn the_board_follows_the_excite_scenario() {
    let spec = fourier_from_scenario(&scenario(), LEAD_IN).expect("excite.toml has a series");
    let series = spec.fourier_series().expect("a Fourier spec");
    let e = Emulator::spawn("127.0.0.1:0", SPEED).expect("listens");
    let mut c = Client::new(transport::tcp(&e.addr().to_string()).expect("connects"));
    c.timeout = Duration::from_millis(1000);
    let Response::Status(status) = c.request(&Request::Status).expect("status") else {
        panic!("status");
    };
    let geometry = ArmGeometry {
        link_lengths: status.link_lengths,
        gravity: 0.0,
    };
    // The series was designed along the minimum-norm joint path, with no sub-task
    // (`null_space = "none"`): a band at the design's joint limits (excite.toml's header)
    // keeps the null-space law out of it, as PORTING.md says. With the board's default
    // sub-task (θ₂ → 1 rad) the joints leave the design's path and the drives saturate
    // (measured: fault 0x0304, overload, at t = 5.9 s).
    c.command(&Request::SetSubTask(SubTaskSpec::JointLimitBand {
        lower: [-1.2, 0.15, 0.15],
        upper: [1.6, 2.4, 2.4],
    }))
    .expect("band");
    assert!(matches!(
        c.command(&Request::Arm {
            home: Some(board::HOME)
        }),
        Ok(Response::Armed { .. })
    ));
    assert_eq!(
        c.command(&Request::SetTrajectory(spec)).expect("accepted"),
        Response::Done
    );
    c.command(&Request::Telemetry { decimation: 10 })
        .expect("telemetry");
    // The blend, the series' ramp (9.1 s) and a few seconds of the full series: 16 s of the
    // board's time, however long the emulator (10× real time at most) takes on this machine.
    let mut frames = Vec::new();
    let give_up = std::time::Instant::now() + Duration::from_secs(60);
    while frames.last().is_none_or(|t: &Telemetry| t.time < 16.0) {
        assert!(
            std::time::Instant::now() < give_up,
            "{} frames in 60 s, the last {:?}",
            frames.len(),
            frames.last()
        );
        frames.extend(c.telemetry_for(Duration::from_millis(200)).expect("telemetry"));
    }
    c.command(&Request::Telemetry { decimation: 0 })
        .expect("telemetry off");
    // What `servoctl record` writes from these frames is a log `host-sim identify` reads
    // (evenly sampled to its tolerance, measured columns present).
    let mut recorder = CsvRecorder::new(Vec::new(), status.link_lengths, status.sample_period).expect("csv");
    for t in &frames {
        recorder.write(t).expect("row");
    }
    let csv = String::from_utf8(recorder.finish().expect("csv")).expect("utf-8");
    let log = host_sim::identification::log::parse(&csv, "recording").expect("host-sim reads the recording");
    assert_eq!(log.t.len(), frames.len());
    assert_eq!(log.state, host_sim::identification::log::StateColumns::Measured);
    assert!((log.period - 1e-3).abs() < 1e-12, "{}", log.period);
    assert!(frames.len() > 15_000, "{} frames", frames.len());
    let mut worst_desired = 0.0f32;
    let mut worst_error = 0.0f32;
    let mut series_frames = 0;
    let (mut low, mut high) = (Vector2::repeat(f32::INFINITY), Vector2::repeat(f32::NEG_INFINITY));
    for t in &frames {
        assert_eq!(
            t.state,
            ServoState::Armed,
            "at {} s: fault {:#06x}",
            t.time,
            t.fault
        );
        if t.time < LEAD_IN {
            continue;
        }
        let theta = Vector3::from(t.theta);
        let x = Kinematics::new(&geometry, &JointTrig::new(&theta), &Vector3::zeros()).position;
        let e = Vector2::from(t.task_error);
        let x_d = x + e;
        let expected = series.sample(t.time - LEAD_IN).position;
        worst_desired = worst_desired.max((x_d - expected).norm());
        worst_error = worst_error.max(e.norm());
        low = low.inf(&x_d);
        high = high.sup(&x_d);
        series_frames += 1;
    }
    let span = high - low;
    eprintln!(
        "excite on the emulated board: {series_frames} frames after the blend (t up to {:.1} s); \
         max |x_d − series(t − lead-in)| = {:.2e} m, max |e| = {:.3} mm, x_d spans {:.3} × {:.3} m",
        frames.last().map_or(0.0, |t| t.time),
        worst_desired,
        worst_error * 1e3,
        span.x,
        span.y
    );
    assert!(series_frames > 8_000, "{series_frames}");
    // The series moves (the tip does not just hold the centre) …
    assert!(span.x > 0.1 && span.y > 0.3, "{span}");
    // … x_d is the series at the telemetry's time (to the f32 rounding of x from θ and e) …
    assert!(worst_desired < 1e-4, "{worst_desired} m");
    // … and the tip follows it.
    assert!(worst_error < 5e-3, "{worst_error} m");
}
