//! The command task's work between the UART's queues and the loop (`firmware_example::link`),
//! as the RTIC apps run it: replies queued for the transmitter, telemetry framed beside them,
//! a full transmit queue stops the task without losing a received byte, telemetry the link
//! cannot carry is counted and its sequence number skipped.

mod common;

use common::{decode_uplink, Bench};
use firmware_example::link::{offer, CommandTask, RxQueue, TelemetryQueue, TxQueue, TX_CAPACITY};
use firmware_example::protocol::frame::MAX_UPLINK_FRAME;
use firmware_example::protocol::messages::{Request, Response, ServoState, Uplink};
use firmware_example::protocol::{Direct, TelemetryTap};

/// Splits the transmit queue's bytes into frames.
fn frames(bytes: &[u8]) -> Vec<Vec<u8>> {
    bytes.split_inclusive(|b| *b == 0).map(<[u8]>::to_vec).collect()
}

#[test]
fn replies_and_telemetry_share_the_transmit_queue_and_nothing_received_is_lost() {
    let mut bench = Bench::new();
    let (mut rx, mut tx, mut samples) = (RxQueue::new(), TxQueue::new(), TelemetryQueue::new());
    let (mut rx_in, rx_out) = rx.split();
    let (tx_in, mut tx_out) = tx.split();
    let (mut samples_in, samples_out) = samples.split();
    let handler = bench.handler.clone();
    let store = common::new_flash();
    let store = firmware_example::storage::FlashStore::new(store, 0..4096, 1).expect("two pages");
    let mut task = CommandTask::new(handler, store, rx_out, tx_in, samples_out);

    // A status request, byte by byte as the UART interrupt queues them: one reply.
    for b in Bench::frame(1, &Request::Status) {
        rx_in.enqueue(b).expect("room");
    }
    let p = task.run(&mut Direct(&mut bench.servo), &bench.telemetry);
    assert!(!p.blocked && p.received > 0 && p.queued > 0);
    let mut sent = Vec::new();
    while let Some(b) = tx_out.dequeue() {
        sent.push(b);
    }
    let replies = frames(&sent);
    assert_eq!(replies.len(), 1);
    assert!(matches!(
        decode_uplink(&replies[0]),
        (1, Uplink::Reply(Response::Status(s))) if s.state == ServoState::Disarmed
    ));

    // Telemetry on, armed: samples from the tap become frames with consecutive numbers.
    let arm = Bench::frame(
        2,
        &Request::Arm {
            home: Some(firmware_example::board::HOME),
        },
    );
    let on = Bench::frame(3, &Request::Telemetry { decimation: 1 });
    for b in arm.iter().chain(on.iter()) {
        rx_in.enqueue(*b).expect("room");
    }
    task.run(&mut Direct(&mut bench.servo), &bench.telemetry);
    let mut tap = TelemetryTap::new();
    for _ in 0..3 {
        let result = bench.servo.tick().copied();
        let sample = tap
            .after_tick(&bench.telemetry, &bench.servo, &result)
            .expect("every tick");
        assert!(offer(&mut samples_in, &bench.telemetry, sample));
    }
    let p = task.run(&mut Direct(&mut bench.servo), &bench.telemetry);
    assert_eq!(p.telemetry, 3);
    sent.clear();
    while let Some(b) = tx_out.dequeue() {
        sent.push(b);
    }
    let decoded: Vec<_> = frames(&sent).iter().map(|f| decode_uplink(f)).collect();
    let replies = decoded
        .iter()
        .filter(|(_, u)| matches!(u, Uplink::Reply(_)))
        .count();
    let telemetry: Vec<u16> = decoded
        .iter()
        .filter(|(_, u)| matches!(u, Uplink::Telemetry(_)))
        .map(|(s, _)| *s)
        .collect();
    assert_eq!(replies, 2, "arm and telemetry answered");
    assert_eq!(telemetry, vec![0, 1, 2]);

    // The transmitter stalls (nothing drains the queue): telemetry that does not fit beside
    // room for a reply is dropped, counted and its number skipped; a request waits in the
    // receive queue until there is room for its reply.
    let overflows = bench.telemetry.overflows();
    let mut queued = 0;
    for _ in 0..40 {
        let result = bench.servo.tick().copied();
        if let Some(sample) = tap.after_tick(&bench.telemetry, &bench.servo, &result) {
            let _ = offer(&mut samples_in, &bench.telemetry, sample);
        }
        queued += task
            .run(&mut Direct(&mut bench.servo), &bench.telemetry)
            .telemetry;
    }
    let dropped = bench.telemetry.overflows() - overflows;
    assert_eq!(queued + dropped as usize, 40, "every sample framed or counted");
    assert!(dropped > 0 && tx_out.len() <= TX_CAPACITY);
    for b in Bench::frame(4, &Request::Status) {
        rx_in.enqueue(b).expect("room");
    }
    // Telemetry always leaves room for a reply, so the request is answered at once.
    let room = tx_out.capacity() - tx_out.len();
    assert!(room >= MAX_UPLINK_FRAME, "{room} bytes of room");
    let p = task.run(&mut Direct(&mut bench.servo), &bench.telemetry);
    assert!(!p.blocked);
    // Fill what is left: the next request waits, unread, until the queue drains.
    while tx_out.capacity() - tx_out.len() >= MAX_UPLINK_FRAME {
        let b = Bench::frame(5, &Request::Status);
        b.iter().for_each(|b| rx_in.enqueue(*b).expect("room"));
        task.run(&mut Direct(&mut bench.servo), &bench.telemetry);
    }
    for b in Bench::frame(6, &Request::Status) {
        rx_in.enqueue(b).expect("room");
    }
    let p = task.run(&mut Direct(&mut bench.servo), &bench.telemetry);
    assert!(p.blocked && p.received == 0);
    // Drain, and the waiting request is answered; the next telemetry number shows the gap.
    sent.clear();
    while let Some(b) = tx_out.dequeue() {
        sent.push(b);
    }
    let early: Vec<_> = frames(&sent).iter().map(|f| decode_uplink(f)).collect();
    assert!(early
        .iter()
        .any(|(s, u)| *s == 4 && matches!(u, Uplink::Reply(Response::Status(_)))));
    task.run(&mut Direct(&mut bench.servo), &bench.telemetry);
    let result = bench.servo.tick().copied();
    let sample = tap
        .after_tick(&bench.telemetry, &bench.servo, &result)
        .expect("every tick");
    assert!(offer(&mut samples_in, &bench.telemetry, sample));
    task.run(&mut Direct(&mut bench.servo), &bench.telemetry);
    let mut rest = Vec::new();
    while let Some(b) = tx_out.dequeue() {
        rest.push(b);
    }
    let decoded: Vec<_> = frames(&rest).iter().map(|f| decode_uplink(f)).collect();
    assert!(decoded
        .iter()
        .any(|(s, u)| *s == 6 && matches!(u, Uplink::Reply(Response::Status(_)))));
    let last = decoded
        .iter()
        .rev()
        .find(|(_, u)| matches!(u, Uplink::Telemetry(_)))
        .expect("a telemetry frame");
    assert_eq!(usize::from(last.0), 3 + 40, "numbers count dropped samples too");
}

#[test]
fn a_full_sample_queue_counts_an_overflow() {
    let mut bench = Bench::new();
    let mut samples = TelemetryQueue::new();
    let (mut samples_in, _out) = samples.split();
    bench.send(Request::Arm {
        home: Some(firmware_example::board::HOME),
    });
    bench.telemetry.set_decimation(1);
    let mut tap = TelemetryTap::new();
    let mut taken = 0;
    for _ in 0..20 {
        let result = bench.servo.tick().copied();
        if let Some(s) = tap.after_tick(&bench.telemetry, &bench.servo, &result) {
            taken += usize::from(offer(&mut samples_in, &bench.telemetry, s));
        }
    }
    assert_eq!(taken, samples_in.capacity());
    assert_eq!(bench.telemetry.overflows() as usize, 20 - taken);
}
