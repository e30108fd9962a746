//! Messages and frames: every message survives a round trip bit for bit and fits the
//! buffers; the frame decoder never panics on any byte stream, finds every frame in
//! garbage, and the command handler fed bad bytes changes nothing and counts each frame.

mod common;

use common::{snapshot, Bench};
use firmware_example::protocol::frame::{
    self, FrameDecoder, MAX_REQUEST_BODY, MAX_REQUEST_FRAME, MAX_REQUEST_WIRE, MAX_UPLINK_BODY,
    MAX_UPLINK_FRAME,
};
use firmware_example::protocol::messages::*;
use proptest::prelude::*;

fn f() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -1e3f32..1e3,
        1 => any::<u32>().prop_map(f32::from_bits),
        1 => Just(f32::MAX),
        1 => Just(f32::NAN),
    ]
}

fn a2() -> impl Strategy<Value = [f32; 2]> {
    [f(), f()]
}

fn a3() -> impl Strategy<Value = [f32; 3]> {
    [f(), f(), f()]
}

fn a12() -> impl Strategy<Value = [f32; 12]> {
    [f(), f(), f(), f(), f(), f(), f(), f(), f(), f(), f(), f()]
}

fn gains() -> impl Strategy<Value = GainSettings> {
    (a2(), a3(), f()).prop_map(|(alpha, k_r, k_s)| GainSettings { alpha, k_r, k_s })
}

fn subtask() -> impl Strategy<Value = SubTaskSpec> {
    prop_oneof![
        (any::<u8>(), f()).prop_map(|(joint, target)| SubTaskSpec::JointTarget { joint, target }),
        f().prop_map(|target| SubTaskSpec::ToolOrientation { target }),
        (a3(), a3()).prop_map(|(lower, upper)| SubTaskSpec::JointLimitBand { lower, upper }),
    ]
}

fn trajectory() -> impl Strategy<Value = TrajectorySpec> {
    prop_oneof![
        (a2(), f(), f(), f(), f()).prop_map(|(center, radius, angular_rate, ramp_rate, lead_in)| {
            TrajectorySpec::Circle {
                center,
                radius,
                angular_rate,
                ramp_rate,
                lead_in,
            }
        }),
        (a2(), f()).prop_map(|(target, duration)| TrajectorySpec::MoveTo { target, duration }),
        // One flat vector (a nested strategy of 25 values overflows the test thread's stack).
        proptest::collection::vec(f(), 25).prop_map(|v| TrajectorySpec::Fourier {
            center: [v[0], v[1]],
            base_frequency: v[2],
            sine: core::array::from_fn(|n| [v[3 + 2 * n], v[4 + 2 * n]]),
            cosine: core::array::from_fn(|n| [v[13 + 2 * n], v[14 + 2 * n]]),
            ramp_rate: v[23],
            lead_in: v[24],
        }),
    ]
}

fn settings() -> impl Strategy<Value = Settings> {
    (gains(), a3(), subtask(), trajectory()).prop_map(|(gains, torque_limit, subtask, trajectory)| Settings {
        gains,
        torque_limit,
        subtask,
        trajectory,
    })
}

fn request() -> impl Strategy<Value = Request> {
    prop_oneof![
        Just(Request::Status),
        proptest::option::of(a3()).prop_map(|home| Request::Arm { home }),
        Just(Request::Disarm),
        Just(Request::ClearFault),
        trajectory().prop_map(Request::SetTrajectory),
        subtask().prop_map(Request::SetSubTask),
        gains().prop_map(Request::SetGains),
        a3().prop_map(Request::SetTorqueLimit),
        Just(Request::GetParameters),
        a12().prop_map(Request::SetParameters),
        Just(Request::GetSettings),
        Just(Request::Save),
        Just(Request::Load),
        any::<u32>().prop_map(|decimation| Request::Telemetry { decimation }),
        Just(Request::ResetMaxStepTime),
    ]
}

fn state() -> impl Strategy<Value = ServoState> {
    prop_oneof![
        Just(ServoState::Disarmed),
        Just(ServoState::Armed),
        Just(ServoState::Faulted)
    ]
}

fn text<const N: usize>() -> impl Strategy<Value = heapless::String<N>> {
    "\\PC{0,60}".prop_map(|s| truncated::<N>(&s))
}

fn counters() -> impl Strategy<Value = LinkCounters> {
    proptest::array::uniform10(any::<u32>()).prop_map(|c| LinkCounters {
        frames: c[0],
        cobs: c[1],
        oversized: c[2],
        crc: c[3],
        truncated: c[4],
        unknown: c[5],
        malformed: c[6],
        refused: c[7],
        duplicates: c[8],
        telemetry_overflows: c[9],
    })
}

fn status() -> impl Strategy<Value = Status> {
    (
        state(),
        proptest::option::of(
            (any::<u16>(), text::<TEXT_LEN>()).prop_map(|(code, text)| FaultReport { code, text }),
        ),
        f(),
        proptest::array::uniform8(any::<u32>()),
        f(),
        a3(),
        counters(),
    )
        .prop_map(
            |(state, fault, time, n, sample_period, link_lengths, link)| Status {
                state,
                fault,
                time,
                steps: n[0],
                dropped_frames: n[1],
                faults: n[2],
                step_last: n[3],
                step_max: n[4],
                deadline: n[5],
                counter_hz: n[6],
                sample_period,
                link_lengths,
                telemetry_decimation: n[7],
                link,
            },
        )
}

fn storage_failure() -> impl Strategy<Value = StorageFailure> {
    prop_oneof![
        Just(StorageFailure::Empty),
        Just(StorageFailure::Foreign),
        any::<u16>().prop_map(|found| StorageFailure::Version { found }),
        any::<u32>().prop_map(|found| StorageFailure::OtherArm { found }),
        Just(StorageFailure::Checksum),
        Just(StorageFailure::Malformed),
        Just(StorageFailure::Flash),
        Just(StorageFailure::Full),
    ]
}

fn reason() -> impl Strategy<Value = Reason> {
    prop_oneof![
        Just(Reason::NotPositive),
        Just(Reason::Negative),
        Just(Reason::NotFinite),
        Just(Reason::Inconsistent),
        (f(), f()).prop_map(|(min, max)| Reason::OutOfRange { min, max }),
        (f(), f(), f()).prop_map(|(loop_gain, limit, max_stable_period)| Reason::Unstable {
            loop_gain,
            limit,
            max_stable_period
        }),
        Just(Reason::NotWhileArmed),
        any::<u16>().prop_map(|code| Reason::Faulted { code }),
        any::<u8>().prop_map(|joint| Reason::Encoder { joint }),
        any::<u8>().prop_map(|joint| Reason::Homing { joint }),
        any::<u8>().prop_map(|joint| Reason::Motor { joint }),
        Just(Reason::Unsupported),
        storage_failure().prop_map(Reason::Storage),
    ]
}

fn response() -> impl Strategy<Value = Response> {
    prop_oneof![
        Just(Response::Done),
        (f(), f(), f()).prop_map(|(loop_gain, limit, max_stable_period)| Response::Armed {
            loop_gain,
            limit,
            max_stable_period
        }),
        status().prop_map(Response::Status),
        settings().prop_map(Response::Settings),
        a12().prop_map(Response::Parameters),
        (text::<FIELD_LEN>(), reason())
            .prop_map(|(field, reason)| Response::Refused(Refusal { field, reason })),
    ]
}

fn telemetry() -> impl Strategy<Value = Telemetry> {
    (
        (any::<u32>(), f(), a3(), a3(), a2(), a3(), f()),
        (
            a12(),
            any::<u8>(),
            any::<u8>(),
            state(),
            any::<u16>(),
            any::<u32>(),
            any::<u32>(),
        ),
    )
        .prop_map(
            |(
                (tick, time, theta, theta_dot, task_error, torque, subtask),
                (parameters, flags, dropped, state, fault, step_last, step_max),
            )| Telemetry {
                tick,
                time,
                theta,
                theta_dot,
                task_error,
                torque,
                subtask,
                parameters,
                flags,
                dropped,
                state,
                fault,
                step_last,
                step_max,
            },
        )
}

fn uplink() -> impl Strategy<Value = Uplink> {
    prop_oneof![
        response().prop_map(Uplink::Reply),
        prop_oneof![
            Just(FrameError::Truncated),
            any::<u8>().prop_map(|kind| FrameError::UnknownCommand { kind }),
            Just(FrameError::Malformed)
        ]
        .prop_map(Uplink::Error),
        telemetry().prop_map(Uplink::Telemetry),
    ]
}

/// The frame of `m` and the COBS-decoded body (delimiter stripped).
fn wire<T: serde::Serialize, const B: usize>(seq: u16, m: &T, max: usize) -> (Vec<u8>, Vec<u8>) {
    let mut out = vec![0u8; max];
    let n = frame::encode::<_, B>(seq, m, &mut out).expect("every message fits its buffer");
    out.truncate(n);
    assert_eq!(
        out.iter().filter(|b| **b == 0).count(),
        1,
        "one delimiter, at the end"
    );
    assert_eq!(out.last(), Some(&0));
    let mut body = out[..n - 1].to_vec();
    let len = cobs::decode_in_place(&mut body).expect("COBS");
    body.truncate(len);
    (out, body)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn every_request_round_trips_bit_for_bit_and_fits(seq in any::<u16>(), m in request()) {
        let (out, body) = wire::<_, MAX_REQUEST_BODY>(seq, &m, MAX_REQUEST_FRAME);
        prop_assert!(out.len() <= MAX_REQUEST_FRAME);
        let (s, back): (u16, Request) = frame::decode(&body, REQUEST_KINDS).expect("decodes");
        prop_assert_eq!(s, seq);
        // Bit for bit: the same frame again (f32 compared by bit pattern, NaN included).
        prop_assert_eq!(wire::<_, MAX_REQUEST_BODY>(seq, &back, MAX_REQUEST_FRAME).0, out.clone());
        // And the board's decoder takes it whole.
        let mut d = FrameDecoder::<MAX_REQUEST_WIRE>::new();
        let mut got = None;
        for b in &out {
            if let Some(r) = d.push(*b) {
                got = Some(r.map(<[u8]>::to_vec));
            }
        }
        prop_assert_eq!(got, Some(Ok(body)));
    }

    #[test]
    fn every_uplink_round_trips_bit_for_bit_and_fits(seq in any::<u16>(), m in uplink()) {
        let (out, body) = wire::<_, MAX_UPLINK_BODY>(seq, &m, MAX_UPLINK_FRAME);
        prop_assert!(out.len() <= MAX_UPLINK_FRAME);
        let (s, back): (u16, Uplink) = frame::decode(&body, UPLINK_KINDS).expect("decodes");
        prop_assert_eq!(s, seq);
        prop_assert_eq!(wire::<_, MAX_UPLINK_BODY>(seq, &back, MAX_UPLINK_FRAME).0, out);
    }

    #[test]
    fn the_decoder_never_panics_and_sees_every_delimited_frame(bytes in proptest::collection::vec(any::<u8>(), 0..2000)) {
        let mut d = FrameDecoder::<MAX_REQUEST_WIRE>::new();
        let mut seen = 0usize;
        for b in &bytes {
            if d.push(*b).is_some() {
                seen += 1;
            }
        }
        // One result per non-empty run of bytes that a delimiter ends.
        let expected = bytes
            .split(|b| *b == 0)
            .rev()
            .skip(1)
            .filter(|run| !run.is_empty())
            .count();
        prop_assert_eq!(seen, expected);
    }

    #[test]
    fn frames_are_found_again_in_garbage(
        parts in proptest::collection::vec((request(), proptest::collection::vec(1u8..=255, 0..100)), 1..20),
    ) {
        let mut stream = Vec::new();
        let mut expected = Vec::new();
        for (k, (m, garbage)) in parts.iter().enumerate() {
            let (out, _) = wire::<_, MAX_REQUEST_BODY>(k as u16, m, MAX_REQUEST_FRAME);
            stream.extend_from_slice(garbage);
            stream.push(0);
            stream.extend_from_slice(&out);
            expected.push((k as u16, out));
        }
        let mut d = FrameDecoder::<MAX_REQUEST_WIRE>::new();
        let mut found = Vec::new();
        for b in &stream {
            if let Some(Ok(body)) = d.push(*b) {
                if let Ok((seq, m)) = frame::decode::<Request>(body, REQUEST_KINDS) {
                    found.push((seq, wire::<_, MAX_REQUEST_BODY>(seq, &m, MAX_REQUEST_FRAME).0));
                }
            }
        }
        // Garbage may end up a frame too, but never a valid one (CRC-32C), and never hides one.
        prop_assert_eq!(found, expected);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// Random bytes and valid frames with up to three bits flipped (CRC-32C detects every such
    /// error at these lengths), fed to the handler of an armed loop: nothing changes, no
    /// panic, and every delimited frame is counted exactly once.
    #[test]
    fn bad_bytes_never_change_the_loop_and_are_all_counted(
        noise in proptest::collection::vec(any::<u8>(), 0..600),
        mutated in proptest::collection::vec((request(), proptest::collection::vec((any::<usize>(), 0u8..8), 1..=3)), 0..10),
    ) {
        let mut b = Bench::new();
        let reply = b.send(Request::Arm { home: Some(firmware_example::board::HOME) });
        let is_armed = matches!(reply, Uplink::Reply(Response::Armed { .. }));
        prop_assert!(is_armed);
        b.run(0.01);
        let before = snapshot(&mut b);
        let c0 = b.handler.counters();
        let mut stream = noise.clone();
        stream.push(0);
        for (k, (m, flips)) in mutated.iter().enumerate() {
            let (mut out, _) = wire::<_, MAX_REQUEST_BODY>(1000 + k as u16, m, MAX_REQUEST_FRAME);
            let len = out.len() - 1;
            let mut flipped = std::collections::BTreeSet::new();
            for (at, bit) in flips {
                flipped.insert((at % len, *bit));
            }
            for (at, bit) in flipped {
                out[at] ^= 1 << bit;
            }
            stream.extend_from_slice(&out);
        }
        let replies = b.feed(&stream);
        let frames = stream
            .split(|x| *x == 0)
            .rev()
            .skip(1)
            .filter(|run| !run.is_empty())
            .count() as u32;
        let c = b.handler.counters();
        let bad = (c.cobs + c.oversized + c.crc + c.truncated + c.unknown + c.malformed)
            - (c0.cobs + c0.oversized + c0.crc + c0.truncated + c0.unknown + c0.malformed);
        prop_assert_eq!(c.frames, c0.frames, "no frame was taken as a command");
        prop_assert_eq!(bad, frames);
        // A reply can only be an error reply (a random frame with a good CRC).
        for r in &replies {
            let is_error = matches!(common::decode_uplink(r).1, Uplink::Error(_));
            prop_assert!(is_error);
        }
        prop_assert_eq!(snapshot(&mut b), before);
    }
}

#[test]
fn the_largest_messages_fit_with_room() {
    let worst_request = [
        Request::SetParameters([f32::MAX; 12]),
        Request::SetSubTask(SubTaskSpec::JointLimitBand {
            lower: [1.0; 3],
            upper: [1.0; 3],
        }),
        Request::Telemetry { decimation: u32::MAX },
        Request::SetTrajectory(TrajectorySpec::Fourier {
            center: [f32::MAX; 2],
            base_frequency: f32::MAX,
            sine: [[f32::MAX; 2]; HARMONICS],
            cosine: [[f32::MAX; 2]; HARMONICS],
            ramp_rate: f32::MAX,
            lead_in: f32::MAX,
        }),
    ];
    for m in worst_request {
        let (_, body) = wire::<_, MAX_REQUEST_BODY>(u16::MAX, &m, MAX_REQUEST_FRAME);
        eprintln!("{m:?}: {} bytes decoded", body.len());
        // frame.rs says the largest request needs 108 bytes.
        assert!(body.len() <= 108);
    }
    let largest_settings = Uplink::Reply(Response::Settings(Settings {
        gains: GainSettings {
            alpha: [1.0; 2],
            k_r: [1.0; 3],
            k_s: 1.0,
        },
        torque_limit: [1.0; 3],
        subtask: SubTaskSpec::JointLimitBand {
            lower: [1.0; 3],
            upper: [1.0; 3],
        },
        trajectory: TrajectorySpec::Fourier {
            center: [1.0; 2],
            base_frequency: 1.0,
            sine: [[1.0; 2]; HARMONICS],
            cosine: [[1.0; 2]; HARMONICS],
            ramp_rate: 1.0,
            lead_in: 1.0,
        },
    }));
    let (_, body) = wire::<_, MAX_UPLINK_BODY>(u16::MAX, &largest_settings, MAX_UPLINK_FRAME);
    eprintln!("largest settings reply: {} bytes decoded", body.len());
    assert!(body.len() <= MAX_UPLINK_BODY);
    let status = Status {
        state: ServoState::Faulted,
        fault: Some(FaultReport {
            code: u16::MAX,
            text: truncated(&"é".repeat(40)),
        }),
        time: 1.0,
        steps: u32::MAX,
        dropped_frames: u32::MAX,
        faults: u32::MAX,
        step_last: u32::MAX,
        step_max: u32::MAX,
        deadline: u32::MAX,
        counter_hz: u32::MAX,
        sample_period: 1.0,
        link_lengths: [1.0; 3],
        telemetry_decimation: u32::MAX,
        link: LinkCounters {
            frames: u32::MAX,
            cobs: u32::MAX,
            oversized: u32::MAX,
            crc: u32::MAX,
            truncated: u32::MAX,
            unknown: u32::MAX,
            malformed: u32::MAX,
            refused: u32::MAX,
            duplicates: u32::MAX,
            telemetry_overflows: u32::MAX,
        },
    };
    let (_, body) = wire::<_, MAX_UPLINK_BODY>(1, &Uplink::Reply(Response::Status(status)), MAX_UPLINK_FRAME);
    eprintln!(
        "largest status: {} bytes decoded (buffer {MAX_UPLINK_BODY})",
        body.len()
    );
    assert!(body.len() <= MAX_UPLINK_BODY);
}

#[test]
fn the_command_numbers_are_the_documented_ones() {
    // PROTOCOL.md's table: the first message byte of each command.
    let numbered = [
        (Request::Status, 0u8),
        (Request::Arm { home: None }, 1),
        (Request::Disarm, 2),
        (Request::ClearFault, 3),
        (
            Request::SetTrajectory(TrajectorySpec::MoveTo {
                target: [0.0; 2],
                duration: 1.0,
            }),
            4,
        ),
        (
            Request::SetSubTask(SubTaskSpec::ToolOrientation { target: 0.0 }),
            5,
        ),
        (
            Request::SetGains(GainSettings {
                alpha: [1.0; 2],
                k_r: [1.0; 3],
                k_s: 1.0,
            }),
            6,
        ),
        (Request::SetTorqueLimit([1.0; 3]), 7),
        (Request::GetParameters, 8),
        (Request::SetParameters([0.0; 12]), 9),
        (Request::GetSettings, 10),
        (Request::Save, 11),
        (Request::Load, 12),
        (Request::Telemetry { decimation: 1 }, 13),
        (Request::ResetMaxStepTime, 14),
    ];
    assert_eq!(numbered.len(), usize::from(REQUEST_KINDS));
    for (m, k) in numbered {
        let mut buf = [0u8; 64];
        assert_eq!(postcard::to_slice(&m, &mut buf).unwrap()[0], k, "{m:?}");
    }
}

/// PROTOCOL.md's trajectory kinds, and the saved images: the Fourier series came last, so a
/// circle or a move keeps the number older firmware and older flash images use.
#[test]
fn the_trajectory_numbers_are_the_documented_ones() {
    let numbered = [
        (
            TrajectorySpec::Circle {
                center: [0.0; 2],
                radius: 0.0,
                angular_rate: 0.0,
                ramp_rate: 1.0,
                lead_in: 0.0,
            },
            0u8,
        ),
        (
            TrajectorySpec::MoveTo {
                target: [0.0; 2],
                duration: 1.0,
            },
            1,
        ),
        (
            TrajectorySpec::Fourier {
                center: [0.0; 2],
                base_frequency: 1.0,
                sine: [[0.0; 2]; HARMONICS],
                cosine: [[0.0; 2]; HARMONICS],
                ramp_rate: 1.0,
                lead_in: 0.0,
            },
            2,
        ),
    ];
    for (m, k) in numbered {
        let mut buf = [0u8; 128];
        assert_eq!(postcard::to_slice(&m, &mut buf).unwrap()[0], k, "{m:?}");
    }
}
