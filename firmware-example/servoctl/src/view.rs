//! The status as a few lines of text (`servoctl status`, and redrawn by `--watch`).

use firmware_example::protocol::messages::{ServoState, Status, Telemetry};
use std::fmt::Write;

fn micros(counts: u32, hz: u32) -> f64 {
    if hz == 0 {
        f64::NAN
    } else {
        f64::from(counts) * 1e6 / f64::from(hz)
    }
}

/// The status, and the latest telemetry sample if there is one.
pub fn render(s: &Status, sample: Option<&Telemetry>) -> String {
    let mut o = String::new();
    let state = match s.state {
        ServoState::Disarmed => "disarmed",
        ServoState::Armed => "ARMED",
        ServoState::Faulted => "FAULTED",
    };
    let _ = writeln!(o, "state     {state}   t = {:.3} s   steps {}", s.time, s.steps);
    match &s.fault {
        Some(f) => {
            let _ = writeln!(o, "fault     {:#06x}  {}", f.code, f.text);
        }
        None => {
            let _ = writeln!(o, "fault     none");
        }
    }
    let _ = writeln!(
        o,
        "step      last {:.1} µs   max {:.1} µs   deadline {:.1} µs   (T_s {:.1} µs)",
        micros(s.step_last, s.counter_hz),
        micros(s.step_max, s.counter_hz),
        micros(s.deadline, s.counter_hz),
        f64::from(s.sample_period) * 1e6
    );
    let _ = writeln!(
        o,
        "counters  dropped encoder frames {}   faults {}   telemetry every {} ticks (overflows {})",
        s.dropped_frames, s.faults, s.telemetry_decimation, s.link.telemetry_overflows
    );
    let l = &s.link;
    let _ = writeln!(
        o,
        "link      frames {}  refused {}  repeats {}  | dropped: crc {} cobs {} oversized {} truncated {} | answered: unknown {} malformed {}",
        l.frames, l.refused, l.duplicates, l.crc, l.cobs, l.oversized, l.truncated, l.unknown, l.malformed
    );
    if let Some(t) = sample {
        let e = (t.task_error[0].hypot(t.task_error[1])) * 1e3;
        let _ = writeln!(
            o,
            "θ         {:+.4} {:+.4} {:+.4} rad   θ̇ {:+.3} {:+.3} {:+.3} rad/s",
            t.theta[0], t.theta[1], t.theta[2], t.theta_dot[0], t.theta_dot[1], t.theta_dot[2]
        );
        let _ = writeln!(
            o,
            "|e|       {e:.3} mm   y_s {:+.5}   τ {:+.2} {:+.2} {:+.2} N·m   flags {:#04x}",
            t.subtask, t.torque[0], t.torque[1], t.torque[2], t.flags
        );
    }
    o
}
