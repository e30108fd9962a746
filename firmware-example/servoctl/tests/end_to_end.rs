//! The tool against the firmware's handler and `ServoLoop` on the simulated rig, over TCP
//! on 127.0.0.1 (the emulator at 10× real time): every command, telemetry recorded to
//! host-sim's CSV schema, a new path tracked, a fault read and cleared, φ̂ saved, the board
//! reset and φ̂ loaded back bit-identical, and bad frames and a flood rejected and counted.

use firmware_example::protocol::frame::{self, MAX_REQUEST_BODY};
use firmware_example::protocol::messages::{
    GainSettings, Reason, Request, Response, ServoState, SubTaskSpec, TrajectorySpec,
};
use firmware_example::{board, Fault};
use servoctl::client::{Client, ClientError};
use servoctl::emulator::Emulator;
use servoctl::record::{format_number, CsvRecorder, CSV_COLUMNS};
use servoctl::transport;
use std::time::Duration;

const SPEED: f64 = 10.0;

fn connect(e: &Emulator) -> Client {
    let mut c = Client::new(transport::tcp(&e.addr().to_string()).expect("connects"));
    c.timeout = Duration::from_millis(1000);
    c
}

fn status(c: &mut Client) -> firmware_example::protocol::messages::Status {
    match c.request(&Request::Status).expect("status") {
        Response::Status(s) => s,
        other => panic!("{other:?}"),
    }
}

fn phi(c: &mut Client) -> [f32; 12] {
    match c.request(&Request::GetParameters).expect("φ̂") {
        Response::Parameters(p) => p,
        other => panic!("{other:?}"),
    }
}

/// Wall time for `sim` seconds of simulated time.
fn sim(seconds: f64) -> Duration {
    Duration::from_secs_f64(seconds / SPEED)
}

#[test]
fn a_session_with_every_command() {
    let e = Emulator::spawn("127.0.0.1:0", SPEED).expect("listens");
    let mut c = connect(&e);
    let s = status(&mut c);
    assert_eq!(s.state, ServoState::Disarmed);
    let mut ok = 1;
    assert!(matches!(
        c.command(&Request::Arm {
            home: Some(board::HOME)
        }),
        Ok(Response::Armed { .. })
    ));
    ok += 1;
    c.command(&Request::Telemetry { decimation: 10 }).unwrap();
    ok += 1;
    // Blend 2 s + ramp + circle: record 8 s and check tracking over its last 3 s.
    let frames = c.telemetry_for(sim(8.0)).unwrap();
    assert!(frames.len() > 6000, "{} frames", frames.len());
    let late = &frames[frames.len() - 3000..];
    let worst = late
        .iter()
        .map(|t| t.task_error[0].hypot(t.task_error[1]))
        .fold(0.0, f32::max);
    eprintln!(
        "circle via the tool: {} frames, max|e| last 3 s = {:.3} mm",
        frames.len(),
        worst * 1e3
    );
    assert!(worst < 1e-3);
    // Change the path mid-run; telemetry shows the new one tracked.
    c.command(&Request::SetTrajectory(TrajectorySpec::MoveTo {
        target: [0.6, 0.35],
        duration: 1.5,
    }))
    .unwrap();
    ok += 1;
    let frames = c.telemetry_for(sim(3.0)).unwrap();
    let last = frames.last().unwrap();
    let worst = frames[frames.len() - 1000..]
        .iter()
        .map(|t| t.task_error[0].hypot(t.task_error[1]))
        .fold(0.0, f32::max);
    eprintln!(
        "move via the tool: max|e| over the last 1 s = {:.3} mm",
        worst * 1e3
    );
    assert!(worst < 1e-3);
    let x = e.with(|b| {
        let t = b.servo.clock().time_f32();
        controller_core::Trajectory::sample(b.servo.trajectory(), t).position
    });
    assert!((x - nalgebra::Vector2::new(0.6, 0.35)).norm() < 1e-6);
    assert_eq!(last.state, ServoState::Armed);
    // Sub-task, gains, torque limits; refusals name the field.
    c.command(&Request::SetSubTask(SubTaskSpec::JointTarget {
        joint: 2,
        target: 1.05,
    }))
    .unwrap();
    c.command(&Request::SetGains(GainSettings {
        alpha: [10.0, 10.0],
        k_r: [22.0, 22.0, 20.0],
        k_s: 5.0,
    }))
    .unwrap();
    c.command(&Request::SetTorqueLimit([80.0, 80.0, 80.0])).unwrap();
    c.command(&Request::ResetMaxStepTime).unwrap();
    ok += 4;
    match c.command(&Request::SetGains(GainSettings {
        alpha: [10.0, 10.0],
        k_r: [200.0; 3],
        k_s: 5.0,
    })) {
        Err(ClientError::Refused(r)) => {
            assert_eq!(r.field.as_str(), "gains.k_r");
            assert!(matches!(r.reason, Reason::Unstable { .. }));
        }
        other => panic!("{other:?}"),
    }
    let Response::Settings(settings) = c.request(&Request::GetSettings).unwrap() else {
        panic!()
    };
    ok += 1;
    assert_eq!(settings.gains.k_r, [22.0, 22.0, 20.0]);
    assert_eq!(settings.torque_limit, [80.0; 3]);
    // Inject a fault: the next telemetry frame carries it; read it, clear it.
    c.telemetry_for(sim(0.2)).unwrap();
    e.with(|b| {
        b.servo.trip(Fault::Stalled {
            joint: controller_core::Joint::Third,
        })
    });
    let frames = c.telemetry_for(sim(0.5)).unwrap();
    assert_eq!(
        frames.last().map(|t| (t.state, t.fault)),
        Some((ServoState::Faulted, 0x0602))
    );
    let s = status(&mut c);
    ok += 1;
    assert_eq!(s.fault.as_ref().map(|f| f.code), Some(0x0602));
    c.command(&Request::ClearFault).unwrap();
    ok += 1;
    assert_eq!(status(&mut c).state, ServoState::Disarmed);
    // Save φ̂, reset the board, load φ̂: bit-identical.
    let saved = phi(&mut c);
    c.command(&Request::Save).unwrap();
    ok += 2;
    e.reset();
    let mut c = connect(&e);
    let booted = phi(&mut c);
    assert_eq!(
        booted.map(f32::to_bits),
        saved.map(f32::to_bits),
        "restored at boot"
    );
    c.command(&Request::SetParameters([0.0; 12])).unwrap();
    c.command(&Request::Load).unwrap();
    let loaded = phi(&mut c);
    ok += 4;
    let identical = loaded.map(f32::to_bits) == saved.map(f32::to_bits);
    assert!(identical);
    c.command(&Request::Telemetry { decimation: 0 }).unwrap();
    c.command(&Request::Disarm).unwrap();
    ok += 2;
    eprintln!(
        "tool session: {ok} commands ok, phi restored bit-identical = {}",
        if identical { "yes" } else { "no" }
    );
}

#[test]
fn bad_frames_and_a_flood_over_tcp_are_rejected_and_counted() {
    let e = Emulator::spawn("127.0.0.1:0", SPEED).expect("listens");
    let mut c = connect(&e);
    c.command(&Request::Arm {
        home: Some(board::HOME),
    })
    .unwrap();
    let before = status(&mut c);
    let mut good = [0u8; 128];
    let n = frame::encode::<_, MAX_REQUEST_BODY>(999, &Request::SetTorqueLimit([1.0, 1.0, 1.0]), &mut good)
        .unwrap();
    let good = &good[..n];
    // CRC: a bit flipped inside (the limits would have tripped the arm had it been taken).
    let mut bad = good.to_vec();
    bad[3] ^= 0x10;
    c.send_raw(&bad).unwrap();
    // Truncated: the first half, delimited.
    let mut cut = good[..n / 2].to_vec();
    cut.push(0);
    c.send_raw(&cut).unwrap();
    // Oversized: 300 bytes without a delimiter.
    let mut long = vec![0x42u8; 300];
    long.push(0);
    c.send_raw(&long).unwrap();
    // A flood: 20,000 garbage frames and 200 status requests among them.
    let mut flood = Vec::new();
    let mut seed = 7u32;
    for k in 0..20_000u32 {
        for _ in 0..(1 + k % 30) {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            flood.push((seed as u8).max(1));
        }
        flood.push(0);
    }
    c.send_raw(&flood).unwrap();
    let mut answered = 0;
    for _ in 0..200 {
        if matches!(c.request(&Request::Status), Ok(Response::Status(_))) {
            answered += 1;
        }
    }
    let after = status(&mut c);
    let l = after.link;
    let b = before.link;
    let dropped = (l.crc + l.cobs + l.truncated + l.oversized) - (b.crc + b.cobs + b.truncated + b.oversized);
    let answered_errors = (l.unknown + l.malformed) - (b.unknown + b.malformed);
    eprintln!(
        "over TCP: {answered}/200 requests answered in the flood; {dropped} bad frames dropped, {answered_errors} answered with an error; {:?}",
        l
    );
    assert_eq!(answered, 200);
    assert_eq!(dropped + answered_errors, 20_003);
    assert!(l.oversized > b.oversized && l.crc > b.crc && l.truncated > b.truncated);
    assert_eq!(after.state, ServoState::Armed, "nothing tripped the loop");
    assert_eq!(after.faults, 0);
    let limits = e.with(|b| b.servo.config().controller.torque_limit);
    assert_ne!(limits, [1.0; 3], "the corrupted command was not applied");
}

#[test]
fn the_csv_has_host_sims_schema_and_numbers() {
    assert_eq!(CSV_COLUMNS, host_sim::output::CSV_COLUMNS);
    for v in [
        0.0,
        1.0,
        -4.37e-2,
        5.334187e-5,
        20.016000000000002,
        123456.789,
        f64::NAN,
        1e-9,
    ] {
        assert_eq!(format_number(v), host_sim::output::format_number(v));
    }
    let e = Emulator::spawn("127.0.0.1:0", SPEED).expect("listens");
    let mut c = connect(&e);
    let s = status(&mut c);
    c.command(&Request::Arm {
        home: Some(board::HOME),
    })
    .unwrap();
    c.command(&Request::Telemetry { decimation: 10 }).unwrap();
    let frames = c.telemetry_frames(500, Duration::from_secs(10)).unwrap();
    let mut rec = CsvRecorder::new(Vec::new(), s.link_lengths, s.sample_period).unwrap();
    for t in &frames {
        rec.write(t).unwrap();
    }
    let text = String::from_utf8(rec.finish().unwrap()).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), host_sim::output::CSV_COLUMNS.join(","));
    let first: Vec<f64> = lines
        .next()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(first.len(), CSV_COLUMNS.len());
    assert_eq!(first[0], 0.0);
    // x from θ with the board's geometry, x_d = x + e.
    let theta = nalgebra::Vector3::new(first[1], first[2], first[3]);
    let geometry = controller_core::ArmGeometry::<f64>::paper();
    let trig = controller_core::model::trig::JointTrig::new(&theta);
    let expected =
        controller_core::model::kinematics::Kinematics::new(&geometry, &trig, &nalgebra::Vector3::zeros())
            .position;
    let (x, z, xd, zd, ex, ez) = (first[7], first[8], first[9], first[10], first[11], first[12]);
    assert!(
        (x - expected.x).abs() < 1e-6 && (z - expected.y).abs() < 1e-6,
        "x = {x}, z = {z}"
    );
    assert!((xd - x - ex).abs() < 1e-8 && (zd - z - ez).abs() < 1e-8);
    assert!(
        first[29..34].iter().all(|v| v.is_nan()),
        "V, V1, r: not observable on a board"
    );
    assert_eq!(
        first[34..40],
        first[1..7],
        "the measured columns are θ, θ̇ as measured"
    );
    let second: Vec<f64> = lines
        .next()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    assert!(
        (second[0] - 1e-3).abs() < 1e-9,
        "t in steps of 10 ticks (T_s in f32)"
    );
}

#[test]
fn the_binary_runs_commands_and_records() {
    let e = Emulator::spawn("127.0.0.1:0", SPEED).expect("listens");
    let addr = e.addr().to_string();
    let tool = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_servoctl"))
            .args(["--tcp", &addr])
            .args(args)
            .output()
            .expect("runs")
    };
    let out = tool(&["arm", "--home", "0.1,0.5,1.5"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("armed"));
    let out = tool(&["gains", "--k-r", "200,200,200"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{err}");
    assert!(err.contains("gains.k_r") && err.contains("stability gate"));
    let csv = std::env::temp_dir().join(format!("servoctl-e2e-{}.csv", std::process::id()));
    let out = tool(&[
        "record",
        "--out",
        csv.to_str().unwrap(),
        "--decimation",
        "10",
        "--seconds",
        "0.3",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    eprintln!("{}", String::from_utf8_lossy(&out.stdout));
    let text = std::fs::read_to_string(&csv).unwrap();
    let _ = std::fs::remove_file(&csv);
    assert!(text.lines().count() > 100);
    let out = tool(&["status", "--watch", "--count", "2", "--interval-ms", "50"]);
    let view = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && view.contains("ARMED") && view.contains("link"));
    let out = tool(&["circle", "--center", "0.5,0.5", "--radius", "0.1", "--rate", "1"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = tool(&["move", "--to", "3,3", "--duration", "1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("trajectory.target"));
    for args in [
        &["subtask", "joint", "2", "1.02"][..],
        &["torque-limit", "80,80,80"],
        &["telemetry", "0"],
        &["reset-max"],
        &["disarm"],
        &["phi"],
        &["save"],
        &["load"],
        &["settings"],
        &["clear-fault"],
        &["status"],
    ] {
        let out = tool(args);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
