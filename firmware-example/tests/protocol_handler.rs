//! Commands applied by the command handler to the real `ServoLoop` on the simulated rig:
//! each changes what it should, is refused with the field named when invalid, and a bad
//! frame changes nothing.

mod common;

use common::{circle_spec, snapshot, Bench};
use controller_core::{Joint, Trajectory};
use firmware_example::protocol::frame::{self, MAX_REQUEST_BODY};
use firmware_example::protocol::messages::{
    FrameError, GainSettings, Reason, Refusal, Request, Response, ServoState, StorageFailure, SubTaskSpec,
    TrajectorySpec, Uplink,
};
use firmware_example::{board, Fault, State};

fn done(u: Uplink) {
    assert_eq!(u, Uplink::Reply(Response::Done));
}

fn refused(u: Uplink) -> Refusal {
    match u {
        Uplink::Reply(Response::Refused(r)) => r,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

fn armed(bench: &mut Bench) {
    let reply = bench.send(Request::Arm {
        home: Some(board::HOME),
    });
    assert!(
        matches!(reply, Uplink::Reply(Response::Armed { .. })),
        "{reply:?}"
    );
    assert_eq!(bench.servo.state(), State::Armed);
}

#[test]
fn status_reports_the_loop_and_the_arm() {
    let mut b = Bench::new();
    let Uplink::Reply(Response::Status(s)) = b.send(Request::Status) else {
        panic!("status")
    };
    assert_eq!(s.state, ServoState::Disarmed);
    assert_eq!(s.link_lengths, [0.4, 0.36, 0.30]);
    assert_eq!(s.sample_period, 1.0 / common::RATE_HZ);
    assert_eq!(s.link.frames, 1);
    armed(&mut b);
    b.run(0.5);
    let Uplink::Reply(Response::Status(s)) = b.send(Request::Status) else {
        panic!("status")
    };
    assert_eq!(s.state, ServoState::Armed);
    assert_eq!(s.steps, 5000);
    assert!((s.time - 0.5).abs() < 1e-3, "t = {}", s.time);
}

#[test]
fn arming_starts_the_path_where_the_arm_is_and_tracks_it() {
    let mut b = Bench::new();
    armed(&mut b);
    // x_d(0) is the tip at home: no initial error to speak of (one encoder count).
    assert!(b.true_error() < 1e-4, "e(0) = {} m", b.true_error());
    // Blend (2 s) to the centre, the circle's ramp, then the circle: tracked within 1 mm.
    let worst = b.run_measuring(12.0, 4.0);
    eprintln!("circle after arming: max|e| 8-12 s = {:.3} mm", worst * 1e3);
    assert!(worst < 1e-3, "max|e| = {worst} m");
    assert_eq!(b.servo.counters().faults, 0);
    // Arming twice is refused (it would re-home a moving arm).
    let r = refused(b.send(Request::Arm { home: None }));
    assert_eq!((r.field.as_str(), r.reason), ("state", Reason::NotWhileArmed));
}

#[test]
fn a_new_path_mid_run_is_blended_and_tracked() {
    let mut b = Bench::new();
    armed(&mut b);
    b.run(6.0);
    let before = b.servo.trajectory().sample(b.servo.clock().time_f32());
    // Move to a point 10 cm away in 1.5 s: x_d continuous in position, velocity, acceleration.
    done(b.send(Request::SetTrajectory(TrajectorySpec::MoveTo {
        target: [0.6, 0.35],
        duration: 1.5,
    })));
    let after = b.servo.trajectory().sample(b.servo.clock().time_f32());
    assert!((after.position - before.position).norm() < 1e-6);
    assert!((after.velocity - before.velocity).norm() < 1e-5);
    assert!((after.acceleration - before.acceleration).norm() < 1e-4);
    let worst = b.run_measuring(3.0, 1.0);
    let xd = b.servo.trajectory().sample(b.servo.clock().time_f32()).position;
    assert!(
        (xd - nalgebra::Vector2::new(0.6, 0.35)).norm() < 1e-6,
        "held at the target"
    );
    eprintln!("move: max|e| over the last second = {:.3} mm", worst * 1e3);
    assert!(worst < 1e-3);
    // A circle elsewhere: blend 2 s to its centre, ramp, track.
    done(b.send(Request::SetTrajectory(TrajectorySpec::Circle {
        center: [0.55, 0.45],
        radius: 0.05,
        angular_rate: 1.5,
        ramp_rate: 0.3,
        lead_in: 2.0,
    })));
    let worst = b.run_measuring(10.0, 4.0);
    eprintln!(
        "new circle: max|e| 6-10 s after the change = {:.3} mm",
        worst * 1e3
    );
    assert!(worst < 1e-3);
    assert_eq!(b.servo.counters().faults, 0);
}

#[test]
fn paths_out_of_reach_too_fast_or_jumping_are_refused_by_field() {
    let mut b = Bench::new();
    armed(&mut b);
    b.run(0.1);
    let circle = |center: [f32; 2], radius: f32, angular_rate: f32, lead_in: f32| {
        Request::SetTrajectory(TrajectorySpec::Circle {
            center,
            radius,
            angular_rate,
            ramp_rate: 0.3,
            lead_in,
        })
    };
    let cases: Vec<(Request, &str)> = vec![
        (circle([1.5, 0.0], 0.1, 1.0, 2.0), "trajectory.center"),
        (circle([0.5, 0.5], 0.5, 1.0, 2.0), "trajectory.radius"),
        (circle([0.5, 0.5], -0.1, 1.0, 2.0), "trajectory.radius"),
        (circle([0.5, f32::NAN], 0.1, 1.0, 2.0), "trajectory.center"),
        (circle([0.5, 0.5], 0.1, 50.0, 2.0), "trajectory.angular_rate"),
        // 11 cm from x_d (the tip at home): a jump without lead-in, a lead-in far too short.
        (circle([0.45, 0.42], 0.1, 1.0, 0.0), "trajectory.lead_in"),
        (circle([0.45, 0.42], 0.1, 1.0, 0.01), "trajectory.lead_in"),
        (
            Request::SetTrajectory(TrajectorySpec::MoveTo {
                target: [0.0, 1.2],
                duration: 1.0,
            }),
            "trajectory.target",
        ),
        (
            Request::SetTrajectory(TrajectorySpec::MoveTo {
                target: [0.6, 0.3],
                duration: 0.0,
            }),
            "trajectory.duration",
        ),
        (
            Request::SetTrajectory(TrajectorySpec::MoveTo {
                target: [0.6, 0.3],
                duration: 0.05,
            }),
            "trajectory.duration",
        ),
    ];
    for (request, field) in cases {
        let before = snapshot(&mut b);
        let r = refused(b.send(request));
        eprintln!("{request:?} → {r}");
        assert_eq!(r.field.as_str(), field, "{request:?}");
        assert_eq!(snapshot(&mut b), before, "a refused path changes nothing");
    }
    // The too-short move says how long it must be, and that long passes.
    let r = refused(b.send(Request::SetTrajectory(TrajectorySpec::MoveTo {
        target: [0.6, 0.3],
        duration: 0.05,
    })));
    let Reason::OutOfRange { min, .. } = r.reason else {
        panic!("{r:?}")
    };
    done(b.send(Request::SetTrajectory(TrajectorySpec::MoveTo {
        target: [0.6, 0.3],
        duration: min,
    })));
}

#[test]
fn gains_are_checked_by_the_core_and_the_stability_gate() {
    let mut b = Bench::new();
    armed(&mut b);
    b.run(1.0);
    let paper = GainSettings {
        alpha: [10.0, 10.0],
        k_r: [20.0, 20.0, 20.0],
        k_s: 5.0,
    };
    let cases = [
        (
            GainSettings {
                k_r: [20.0, -1.0, 20.0],
                ..paper
            },
            "gains.k_r",
            Reason::NotPositive,
        ),
        (
            GainSettings {
                alpha: [10.0, f32::NAN],
                ..paper
            },
            "gains.alpha",
            Reason::NotPositive,
        ),
        (
            GainSettings { k_s: 0.0, ..paper },
            "gains.k_s",
            Reason::NotPositive,
        ),
        (
            GainSettings {
                alpha: [20_000.0, 10.0],
                ..paper
            },
            "gains.alpha",
            Reason::OutOfRange {
                min: 0.0,
                max: 10_000.0,
            },
        ),
    ];
    for (gains, field, reason) in cases {
        let before = snapshot(&mut b);
        let r = refused(b.send(Request::SetGains(gains)));
        assert_eq!((r.field.as_str(), r.reason), (field, reason), "{gains:?}");
        assert_eq!(snapshot(&mut b), before);
    }
    // K_r = 200 fails the sampled-data gate over the whole joint space at 10 kHz.
    let before = snapshot(&mut b);
    let r = refused(b.send(Request::SetGains(GainSettings {
        k_r: [200.0; 3],
        ..paper
    })));
    eprintln!("K_r = 200: {r}");
    assert_eq!(r.field.as_str(), "gains.k_r");
    assert!(matches!(r.reason, Reason::Unstable { loop_gain, limit, .. } if loop_gain * 1.25 >= limit));
    assert_eq!(snapshot(&mut b), before);
    // K_r = 25 just fails it (a·1.25 = 1.95·1.25 ≥ 2); 24 passes and is applied while armed,
    // φ̂ carried over exactly.
    let r = refused(b.send(Request::SetGains(GainSettings {
        k_r: [25.0, 20.0, 20.0],
        ..paper
    })));
    assert!(matches!(r.reason, Reason::Unstable { .. }));
    let phi = *b.servo.controller().parameters();
    done(b.send(Request::SetGains(GainSettings {
        k_r: [24.0, 22.0, 20.0],
        ..paper
    })));
    assert_eq!(b.servo.config().controller.gains.k_r, [24.0, 22.0, 20.0]);
    assert_eq!(*b.servo.controller().parameters(), phi);
    assert_eq!(b.servo.controller().config().gains.k_r, [24.0, 22.0, 20.0]);
    let worst = b.run_measuring(6.0, 2.0);
    assert!(worst < 1e-3, "still tracks: {worst}");
    let Uplink::Reply(Response::Settings(s)) = b.send(Request::GetSettings) else {
        panic!()
    };
    assert_eq!(s.gains.k_r, [24.0, 22.0, 20.0]);
}

#[test]
fn torque_limits_within_the_drives_only() {
    let mut b = Bench::new();
    let max = b.servo.config().controller.torque_limit;
    for (limit, field) in [
        ([0.0, 10.0, 10.0], "torque_limit"),
        ([10.0, f32::INFINITY, 10.0], "torque_limit"),
        ([10.0, 10.0, max[2] * 2.0], "torque_limit"),
    ] {
        let before = snapshot(&mut b);
        let r = refused(b.send(Request::SetTorqueLimit(limit)));
        assert_eq!(r.field.as_str(), field);
        assert_eq!(snapshot(&mut b), before);
    }
    done(b.send(Request::SetTorqueLimit([50.0, 40.0, 30.0])));
    assert_eq!(b.servo.config().controller.torque_limit, [50.0, 40.0, 30.0]);
    assert_eq!(b.servo.controller().config().torque_limit, [50.0, 40.0, 30.0]);
}

#[test]
fn the_subtask_target_moves_in_small_steps_while_armed() {
    let mut b = Bench::new();
    armed(&mut b);
    b.run(8.0);
    for (spec, field) in [
        (
            SubTaskSpec::JointTarget {
                joint: 4,
                target: 1.0,
            },
            "subtask.joint",
        ),
        (
            SubTaskSpec::JointTarget {
                joint: 0,
                target: 1.0,
            },
            "subtask.joint",
        ),
        (
            SubTaskSpec::JointTarget {
                joint: 2,
                target: f32::NAN,
            },
            "subtask.target",
        ),
        (
            SubTaskSpec::JointTarget {
                joint: 2,
                target: 1.5,
            },
            "subtask.target",
        ),
        (
            SubTaskSpec::JointTarget {
                joint: 3,
                target: 1.0,
            },
            "subtask",
        ),
        (SubTaskSpec::ToolOrientation { target: 1.0 }, "subtask"),
    ] {
        let before = snapshot(&mut b);
        let r = refused(b.send(Request::SetSubTask(spec)));
        assert_eq!(r.field.as_str(), field, "{spec:?}: {r}");
        assert_eq!(snapshot(&mut b), before);
    }
    done(b.send(Request::SetSubTask(SubTaskSpec::JointTarget {
        joint: 2,
        target: 1.08,
    })));
    b.run(4.0);
    let theta2 = b.rig.theta().y;
    eprintln!("θ₂ after moving the target to 1.08: {theta2:.5}");
    assert!((theta2 - 1.08).abs() < 2e-3, "θ₂ = {theta2}");
    // Disarmed, the kind may change.
    done(b.send(Request::Disarm));
    done(b.send(Request::SetSubTask(SubTaskSpec::ToolOrientation { target: 2.8 })));
}

#[test]
fn parameters_read_and_write_disarmed_only_bit_identical() {
    let mut b = Bench::new();
    armed(&mut b);
    b.run(2.0);
    let Uplink::Reply(Response::Parameters(phi)) = b.send(Request::GetParameters) else {
        panic!()
    };
    assert_eq!(phi, <[f32; 12]>::from(*b.servo.controller().parameters()));
    assert!(phi.iter().any(|p| *p != 0.0), "φ̂ adapted");
    let r = refused(b.send(Request::SetParameters([1.0; 12])));
    assert_eq!((r.field.as_str(), r.reason), ("state", Reason::NotWhileArmed));
    done(b.send(Request::Disarm));
    let mut odd = phi;
    odd[0] = f32::from_bits(1); // the smallest subnormal
    odd[1] = -0.0;
    done(b.send(Request::SetParameters(odd)));
    let Uplink::Reply(Response::Parameters(back)) = b.send(Request::GetParameters) else {
        panic!()
    };
    assert_eq!(back.map(f32::to_bits), odd.map(f32::to_bits));
    let mut bad = odd;
    bad[5] = f32::NAN;
    let r = refused(b.send(Request::SetParameters(bad)));
    assert_eq!((r.field.as_str(), r.reason), ("parameters", Reason::NotFinite));
}

#[test]
fn save_and_load_restore_settings_and_phi_bit_identical() {
    let mut b = Bench::new();
    let r = refused(b.send(Request::Load));
    assert_eq!(r.reason, Reason::Storage(StorageFailure::Empty));
    armed(&mut b);
    b.run(3.0);
    let r = refused(b.send(Request::Save));
    assert_eq!((r.field.as_str(), r.reason), ("state", Reason::NotWhileArmed));
    done(b.send(Request::SetGains(GainSettings {
        alpha: [12.0, 11.0],
        k_r: [22.0, 21.0, 20.0],
        k_s: 4.0,
    })));
    done(b.send(Request::Disarm));
    done(b.send(Request::SetSubTask(SubTaskSpec::JointTarget {
        joint: 2,
        target: 0.9,
    })));
    let saved = snapshot(&mut b);
    done(b.send(Request::Save));
    // A fresh board on the same flash (a reset): defaults until loaded, then exactly the saved.
    let flash = std::mem::replace(
        &mut b.store,
        firmware_example::storage::FlashStore::new(common::new_flash(), 0..4096, 0).unwrap(),
    );
    let mut fresh = Bench::with_flash(flash.into_flash());
    assert_ne!(snapshot(&mut fresh).phi, saved.phi);
    done(fresh.send(Request::Load));
    let loaded = snapshot(&mut fresh);
    assert_eq!(loaded.phi, saved.phi, "φ̂ bit-identical");
    assert_eq!(loaded.config, saved.config);
    assert_eq!(loaded.settings, saved.settings);
}

#[test]
fn a_corrupt_or_foreign_image_is_refused_and_nothing_changes() {
    let mut b = Bench::new();
    done(b.send(Request::Save));
    let before = snapshot(&mut b);
    // Another arm's build: the fingerprint differs.
    let flash = b.store.flash_mut().clone();
    let mut other = firmware_example::storage::FlashStore::new(flash, 0..4096, 0xDEAD_BEEF).unwrap();
    let mut servo = firmware_example::protocol::Direct(&mut b.servo);
    let mut link = firmware_example::protocol::Link {
        servo: &mut servo,
        store: &mut other,
        telemetry: &b.telemetry,
    };
    let reply = b.handler.execute(&Request::Load, &mut link);
    let Response::Refused(r) = reply else {
        panic!("{reply:?}")
    };
    eprintln!("other arm: {r}");
    assert!(matches!(
        r.reason,
        Reason::Storage(StorageFailure::OtherArm { .. })
    ));
    // Random bytes over the whole region: refused, defaults kept.
    let mut seed = 0x1234_5678u32;
    for byte in b.store.flash_mut().bytes_mut() {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        *byte = seed as u8;
    }
    let r = refused(b.send(Request::Load));
    eprintln!("random flash: {r}");
    assert_eq!(r.field.as_str(), "flash");
    assert_eq!(r.reason, Reason::Storage(StorageFailure::Foreign));
    assert_eq!(snapshot(&mut b), before);
    // And a save over it works again.
    done(b.send(Request::Save));
    done(b.send(Request::Load));
}

#[test]
fn telemetry_at_a_decimation_then_the_fault_frame_then_clear() {
    let mut b = Bench::new();
    armed(&mut b);
    done(b.send(Request::Telemetry { decimation: 100 }));
    b.run(0.9901);
    assert_eq!(b.frames.len(), 100);
    let last = *b.frames.last().unwrap();
    assert_eq!(last.tick, 9901);
    assert_eq!(last.state, ServoState::Armed);
    assert_eq!(
        last.parameters,
        <[f32; 12]>::from(*b.servo.controller().parameters()),
        "φ̂ after the sampled step (the last one)"
    );
    assert!(b.frames.windows(2).all(|w| w[1].tick - w[0].tick == 100));
    b.run(0.0099);
    assert_eq!(b.frames.len(), 100);
    done(b.send(Request::Telemetry { decimation: 0 }));
    b.run(0.1);
    assert_eq!(b.frames.len(), 100);
    done(b.send(Request::Telemetry { decimation: 1000 }));
    b.run(0.25);
    let n = b.frames.len();
    b.servo.trip(Fault::Stalled { joint: Joint::Second });
    b.run(0.5);
    assert_eq!(b.frames.len(), n + 1, "one frame when the loop stops");
    let f = b.frames.last().unwrap();
    assert_eq!((f.state, f.fault), (ServoState::Faulted, 0x0601));
    let Uplink::Reply(Response::Status(s)) = b.send(Request::Status) else {
        panic!()
    };
    assert_eq!(s.fault.as_ref().map(|f| f.code), Some(0x0601));
    eprintln!("fault text: {}", s.fault.as_ref().unwrap().text);
    let r = refused(b.send(Request::Arm { home: None }));
    assert_eq!(
        (r.field.as_str(), r.reason),
        ("state", Reason::Faulted { code: 0x0601 })
    );
    done(b.send(Request::ClearFault));
    assert_eq!(b.servo.state(), State::Disarmed);
    armed(&mut b);
}

#[test]
fn a_repeated_request_is_answered_again_not_applied_again() {
    let mut b = Bench::new();
    let arm = Bench::frame(
        7,
        &Request::Arm {
            home: Some(board::HOME),
        },
    );
    let first = b.feed(&arm);
    let again = b.feed(&arm);
    assert_eq!(first, again, "the same reply");
    assert_eq!(b.handler.counters().duplicates, 1);
    // The same number with another request is a new request.
    let other = b.feed(&Bench::frame(7, &Request::Arm { home: None }));
    let (_, u) = common::decode_uplink(&other[0]);
    assert!(matches!(u, Uplink::Reply(Response::Refused(_))));
}

#[test]
fn every_kind_of_bad_frame_is_dropped_or_answered_and_counted() {
    let mut b = Bench::new();
    armed(&mut b);
    b.run(0.2);
    let before = snapshot(&mut b);
    // A command that changes nothing when applied (the limits in force).
    let limits = b.servo.config().controller.torque_limit;
    let good = Bench::frame(3, &Request::SetTorqueLimit(limits));
    // CRC: one bit flipped in every position of the frame.
    let mut crc_or_cobs = 0;
    for i in 0..good.len() - 1 {
        for bit in 0..8 {
            let mut f = good.clone();
            f[i] ^= 1 << bit;
            if f[i] == 0 {
                continue; // a new delimiter splits the frame: covered by truncation below
            }
            assert!(b.feed(&f).is_empty(), "dropped silently");
            crc_or_cobs += 1;
        }
    }
    let c = b.handler.counters();
    assert_eq!(c.crc + c.cobs + c.truncated, crc_or_cobs);
    assert_eq!(snapshot(&mut b), before);
    // Truncated on the wire: every prefix of the frame, then a delimiter.
    let c0 = b.handler.counters();
    for len in 1..good.len() - 1 {
        let mut f = good[..len].to_vec();
        f.push(0);
        assert!(b.feed(&f).is_empty());
    }
    let c = b.handler.counters();
    let dropped = (c.crc + c.cobs + c.truncated) - (c0.crc + c0.cobs + c0.truncated);
    assert_eq!(dropped as usize, good.len() - 2);
    // Oversized: 500 non-zero bytes, then a valid frame still gets through.
    let mut flood = vec![0x55u8; 500];
    flood.push(0);
    assert!(b.feed(&flood).is_empty());
    assert_eq!(b.handler.counters().oversized, 1);
    assert_eq!(snapshot(&mut b), before);
    // With a valid CRC: unknown command, message cut short, trailing bytes, a bad value encoding.
    let signed = |seq: u16, message: &[u8]| {
        let mut body = seq.to_le_bytes().to_vec();
        body.extend_from_slice(message);
        body.extend_from_slice(&frame::checksum(&body).to_le_bytes());
        let mut wire = vec![0u8; body.len() * 2 + 2];
        let n = cobs::encode(&body, &mut wire);
        wire.truncate(n);
        wire.push(0);
        wire
    };
    let mut message = [0u8; MAX_REQUEST_BODY];
    let full = postcard::to_slice(&Request::SetTorqueLimit(limits), &mut message)
        .unwrap()
        .to_vec();
    let mut trailing = full.clone();
    trailing.push(1);
    let cases: Vec<(Vec<u8>, FrameError)> = vec![
        (vec![15], FrameError::UnknownCommand { kind: 15 }),
        (vec![200, 1], FrameError::UnknownCommand { kind: 200 }),
        (full[..full.len() - 3].to_vec(), FrameError::Truncated),
        (trailing, FrameError::Malformed),
        (vec![1, 7], FrameError::Malformed), // Arm's Option tag 7
        (
            vec![13, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x01],
            FrameError::Malformed,
        ), // varint too long
    ];
    for (i, (message, expected)) in cases.into_iter().enumerate() {
        let seq = 100 + i as u16;
        let replies = b.feed(&signed(seq, &message));
        assert_eq!(replies.len(), 1);
        assert_eq!(common::decode_uplink(&replies[0]), (seq, Uplink::Error(expected)));
    }
    let c = b.handler.counters();
    assert_eq!(
        (c.unknown, c.truncated - c0.truncated >= 1, c.malformed),
        (2, true, 3)
    );
    assert_eq!(snapshot(&mut b), before, "no bad frame changed anything");
    // The good frame still works, and the loop kept running throughout.
    let replies = b.feed(&good);
    assert_eq!(
        common::decode_uplink(&replies[0]),
        (3, Uplink::Reply(Response::Done))
    );
    b.run(0.5);
    assert_eq!(b.servo.state(), State::Armed);
}

#[test]
fn a_flood_of_frames_is_handled_one_by_one() {
    let mut b = Bench::new();
    armed(&mut b);
    let before = snapshot(&mut b);
    let c0 = b.handler.counters();
    let mut stream = Vec::new();
    let mut seed = 99u32;
    let n = 2000;
    for k in 0..n {
        stream.extend(Bench::frame(k as u16, &Request::Status));
        // Garbage between frames: random bytes ending in a delimiter.
        for _ in 0..(k % 40) {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            stream.push((seed as u8).max(1));
        }
        stream.push(0);
    }
    let replies = b.feed(&stream);
    assert_eq!(replies.len(), n, "every Status answered");
    let c = b.handler.counters();
    let garbage = (1..n).filter(|k| k % 40 != 0).count() as u32;
    assert_eq!(c.frames - c0.frames, n as u32);
    assert_eq!(
        c.crc + c.cobs + c.truncated + c.oversized + c.unknown + c.malformed,
        garbage
    );
    assert_eq!(snapshot(&mut b), before);
    eprintln!("flood: {n} requests answered, {garbage} garbage frames dropped: {c:?}");
}

#[test]
fn the_path_given_at_arming_must_start_near_the_arm() {
    let mut b = Bench::new();
    // Disarmed: a circle with no lead-in far from home is accepted as a setting, but
    // arming checks it from where the arm is, refuses, and leaves the drivers off.
    done(b.send(Request::SetTrajectory(TrajectorySpec::Circle {
        center: [0.45, 0.42],
        radius: 0.1,
        angular_rate: 1.0,
        ramp_rate: 0.3,
        lead_in: 0.0,
    })));
    let r = refused(b.send(Request::Arm {
        home: Some(board::HOME),
    }));
    assert_eq!(r.field.as_str(), "trajectory.lead_in");
    assert_eq!(b.servo.state(), State::Disarmed);
    done(b.send(Request::SetTrajectory(circle_spec())));
    armed(&mut b);
}
