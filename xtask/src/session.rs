//! The QEMU session of `cargo xtask qemu`: the emulated firmware (its `session` mode, booted
//! disarmed) driven through `servoctl`'s client over its USART, which QEMU serves on a TCP
//! socket on 127.0.0.1, and reset through QEMU's monitor (a second socket). It arms, reads
//! telemetry, sends bad frames of every kind (each must be dropped or answered with an error
//! and counted, nothing else changing), changes the path mid-run and checks that the new
//! path is tracked, measures the servo tick with telemetry at full rate against none, provokes
//! a fault (torque limits cut to 1 mN·m: the arm falls), reads and clears it, saves φ̂,
//! resets the emulator (`system_reset`: the firmware's flash is RAM the reset keeps) and
//! checks that φ̂ comes back bit-identical, at boot and from `load`.

use crate::emulator::Qemu;
use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::ArmGeometry;
use firmware_example::protocol::frame::{self, MAX_REQUEST_BODY};
use firmware_example::protocol::messages::{
    LinkCounters, Request, Response, ServoState, Status, Telemetry, TrajectorySpec,
};
use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};
use servoctl::client::Client;
use std::io::Write;
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The path switched to mid-run: a smaller, faster circle elsewhere, blended to in 0.5 s,
/// its radius ramp (k = 20 s⁻³) done within 1 s.
const NEW_CENTER: [f32; 2] = [0.55, 0.45];
const NEW_RADIUS: f32 = 0.05;
const NEW_RATE: f32 = 2.0;
const NEW_RAMP: f32 = 20.0;
const NEW_LEAD_IN: f32 = 0.5;
/// Tracking of the new path is judged over this window of its time, s (the ramp's
/// e^(−k(t − lead-in)³) is below 1e-8 from 1.5 s).
const JUDGE_FROM: f32 = 1.5;
const JUDGE_TO: f32 = 2.0;
/// `cargo xtask test` bounds: ‖e‖ over the window, and how far x_d may be from the circle.
pub const MAX_TRACKING_ERROR_MM: f64 = 2.0;
pub const MAX_OFF_CIRCLE_MM: f64 = 0.01;
/// Timer counts per instruction (`-icount shift=1` and a 1 GHz timer: 2 ns per instruction).
const COUNTS_PER_INSTRUCTION: u32 = 2;
/// Ticks per `WINDOW` line of the firmware.
const WINDOW_TICKS: u64 = 2500;
/// A session that takes longer than this in wall time is killed.
const WALL_LIMIT: Duration = Duration::from_secs(400);

/// What the session measured.
#[derive(Debug, Default, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionOutcome {
    /// Requests answered as asked.
    pub commands_ok: u64,
    /// Requests refused or failed (must be 0).
    pub commands_failed: u64,
    /// Telemetry frames received.
    pub telemetry_frames: u64,
    /// Telemetry frames missing from the sequence (full rate on the emulator's link).
    pub telemetry_lost: u64,
    /// Bad frames sent, and how many the board's counters say it dropped or answered.
    pub bad_frames_sent: u64,
    pub bad_frames_rejected: u64,
    /// Whether the bad frames changed anything but the counters.
    pub bad_frames_harmless: bool,
    /// New path, over [`JUDGE_FROM`, `JUDGE_TO`] of its time: max ‖e‖ and max |‖x_d − c‖ − R|.
    pub tracking_max_error_mm: f64,
    pub tracking_off_circle_mm: f64,
    pub tracking_samples: u64,
    /// The fault provoked, and whether it cleared.
    pub fault_code: u16,
    pub fault_text: String,
    pub fault_cleared: bool,
    /// φ̂ saved, and read back after the reset (at boot and after `load`).
    pub phi_saved: Vec<u32>,
    pub phi_restored_bit_identical: bool,
    /// The reset happened (the step counter started again).
    pub reset_seen: bool,
    /// Servo tick with telemetry at full rate (every tick) and with none, while armed, in
    /// instructions: the longest step (the loop's own timer, from `status`, and per window),
    /// the longest tick handler (plant, step, judge, telemetry tap), the longest delay
    /// from the timer's update to the handler's first instruction (defmt's critical section
    /// while a log line is written counts here too) and the longest lock section of the
    /// command task.
    pub full_rate: Timing,
    pub no_telemetry: Timing,
    pub wall_seconds: f64,
}

/// The tick's timing over some windows.
#[derive(Debug, Default, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    pub windows: u64,
    pub step_max_status: u64,
    pub step_max: u64,
    pub isr_max: u64,
    pub latency_max: u64,
    /// The longest section the command task held the loop's lock (the tick waits for it).
    pub lock_max: u64,
}

impl SessionOutcome {
    /// The line `cargo xtask qemu` prints before its last.
    pub fn line(&self) -> String {
        format!(
            "qemu session: {} commands ok, {} telemetry frames, {} bad frames rejected, phi restored \
             bit-identical = {}",
            self.commands_ok,
            self.telemetry_frames,
            self.bad_frames_rejected,
            if self.phi_restored_bit_identical {
                "yes"
            } else {
                "no"
            }
        )
    }

    /// Why the session is not all good (empty when it is).
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        if self.commands_failed != 0 {
            p.push(format!("{} commands failed", self.commands_failed));
        }
        if self.bad_frames_rejected != self.bad_frames_sent || !self.bad_frames_harmless {
            p.push(format!(
                "{} of {} bad frames rejected (harmless: {})",
                self.bad_frames_rejected, self.bad_frames_sent, self.bad_frames_harmless
            ));
        }
        if self.tracking_samples == 0
            || self.tracking_max_error_mm.is_nan()
            || self.tracking_max_error_mm >= MAX_TRACKING_ERROR_MM
            || self.tracking_off_circle_mm >= MAX_OFF_CIRCLE_MM
        {
            p.push(format!(
                "new path: max‖e‖ {:.3} mm (bound {MAX_TRACKING_ERROR_MM}), x_d {:.4} mm off the circle \
                 (bound {MAX_OFF_CIRCLE_MM}), {} samples",
                self.tracking_max_error_mm, self.tracking_off_circle_mm, self.tracking_samples
            ));
        }
        if self.fault_code == 0 || !self.fault_cleared {
            p.push(format!(
                "fault {:#06x} (cleared: {})",
                self.fault_code, self.fault_cleared
            ));
        }
        if !self.reset_seen || !self.phi_restored_bit_identical {
            p.push(format!(
                "reset seen {}, φ̂ bit-identical {}",
                self.reset_seen, self.phi_restored_bit_identical
            ));
        }
        if self.full_rate.windows == 0 || self.no_telemetry.windows == 0 {
            p.push(format!(
                "timing windows: {} at full rate, {} without telemetry",
                self.full_rate.windows, self.no_telemetry.windows
            ));
        }
        p
    }
}

/// A free TCP port on 127.0.0.1 (bound and released; QEMU binds it next).
fn free_port() -> Result<u16, String> {
    let l = TcpListener::bind("127.0.0.1:0").map_err(|e| format!("no free port: {e}"))?;
    l.local_addr().map(|a| a.port()).map_err(|e| e.to_string())
}

fn connect(addr: &str, wait: Duration) -> Result<TcpStream, String> {
    let end = Instant::now() + wait;
    loop {
        match TcpStream::connect(addr) {
            Ok(s) => return Ok(s),
            Err(e) if Instant::now() > end => return Err(format!("cannot connect to {addr}: {e}")),
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    }
}

/// QEMU's human monitor over TCP.
struct Monitor(TcpStream);

impl Monitor {
    fn send(&mut self, command: &str) -> Result<(), String> {
        self.0
            .write_all(format!("{command}\n").as_bytes())
            .and_then(|_| self.0.flush())
            .map_err(|e| format!("QEMU monitor: {e}"))
    }
}

/// The requests of the session, counted.
struct Board {
    client: Client,
    ok: u64,
    failed: u64,
}

impl Board {
    fn request(&mut self, r: &Request) -> Result<Response, String> {
        match self.client.request(r) {
            Ok(Response::Refused(f)) => {
                self.failed += 1;
                Err(format!("{r:?} refused: {f}"))
            }
            Ok(resp) => {
                self.ok += 1;
                Ok(resp)
            }
            Err(e) => {
                self.failed += 1;
                Err(format!("{r:?}: {e}"))
            }
        }
    }

    fn command(&mut self, r: &Request) -> Result<(), String> {
        match self.request(r)? {
            Response::Done | Response::Armed { .. } => Ok(()),
            other => Err(format!("{r:?}: unexpected reply {other:?}")),
        }
    }

    fn status(&mut self) -> Result<Status, String> {
        match self.request(&Request::Status)? {
            Response::Status(s) => Ok(s),
            other => Err(format!("status: unexpected reply {other:?}")),
        }
    }

    fn phi(&mut self) -> Result<[f32; 12], String> {
        match self.request(&Request::GetParameters)? {
            Response::Parameters(p) => Ok(p),
            other => Err(format!("parameters: unexpected reply {other:?}")),
        }
    }

    /// Waits (polling the status) until `until` holds, up to `wall`.
    fn wait_for(&mut self, wall: Duration, until: impl Fn(&Status) -> bool) -> Result<Status, String> {
        let end = Instant::now() + wall;
        loop {
            let s = self.status()?;
            if until(&s) {
                return Ok(s);
            }
            if Instant::now() > end {
                return Err(format!(
                    "gave up waiting after {} s; status {s:?}",
                    wall.as_secs()
                ));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Telemetry until a frame with trajectory time ≥ `until` s arrives, up to `wall`.
    fn telemetry_until(&mut self, until: f32, wall: Duration) -> Result<Vec<Telemetry>, String> {
        let end = Instant::now() + wall;
        let mut frames = Vec::new();
        while Instant::now() < end {
            let got = self
                .client
                .telemetry_for(Duration::from_millis(100))
                .map_err(|e| format!("telemetry: {e}"))?;
            let done = got.iter().any(|t| t.time >= until);
            frames.extend(got);
            if done {
                return Ok(frames);
            }
        }
        Err(format!(
            "no telemetry frame reached t = {until} s within {} s ({} frames)",
            wall.as_secs(),
            frames.len()
        ))
    }
}

fn rejected(c: &LinkCounters) -> u64 {
    u64::from(c.cobs + c.oversized + c.crc + c.truncated + c.unknown + c.malformed)
}

/// Frames of every kind the board must reject: (wire bytes, what it is).
fn bad_frames() -> Vec<Vec<u8>> {
    let mut good = [0u8; 2 * MAX_REQUEST_BODY];
    // A command that would trip the loop had it been taken.
    let n = frame::encode::<_, MAX_REQUEST_BODY>(900, &Request::SetTorqueLimit([0.001; 3]), &mut good)
        .unwrap_or(0);
    let good = &good[..n];
    let raw = |message: &[u8]| -> Vec<u8> {
        let mut body = vec![0x85, 0x03];
        body.extend_from_slice(message);
        let crc = frame::checksum(&body);
        body.extend_from_slice(&crc.to_le_bytes());
        let mut wire = vec![0u8; cobs::max_encoding_length(body.len())];
        let len = cobs::encode(&body, &mut wire);
        wire.truncate(len);
        wire.push(0);
        wire
    };
    let mut frames = Vec::new();
    for k in 0..4u8 {
        // CRC: one bit flipped.
        let mut crc = good.to_vec();
        crc[2 + usize::from(k)] ^= 0x10;
        frames.push(crc);
        // Truncated: the first part, delimited.
        let mut cut = good[..3 + usize::from(k)].to_vec();
        cut.push(0);
        frames.push(cut);
        // Oversized: 100 bytes before a delimiter.
        let mut long = vec![0x42u8 + k; 100];
        long.push(0);
        frames.push(long);
        // Invalid COBS: a code byte pointing past the delimiter.
        frames.push(vec![0x30, 1 + k, 2, 0]);
        // Unknown command number, valid CRC (answered with an error).
        frames.push(raw(&[120 + k]));
        // Malformed: a status request with bytes after it (answered with an error).
        frames.push(raw(&[0, k, k]));
    }
    frames
}

fn tip(link_lengths: [f32; 3], theta: [f32; 3]) -> Vector2<f64> {
    let geometry = ArmGeometry {
        link_lengths: link_lengths.map(f64::from),
        gravity: 0.0,
    };
    let theta = Vector3::from(theta.map(f64::from));
    Kinematics::new(&geometry, &JointTrig::new(&theta), &Vector3::zeros()).position
}

/// Parses `WINDOW` lines: (ticks, samples, step, isr, latency, lock) in instructions.
fn window(line: &str) -> Option<[u64; 6]> {
    let at = line.find("WINDOW ")?;
    let get = |key: &str| -> Option<u64> {
        line[at..]
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(key)?.strip_prefix('='))?
            .parse()
            .ok()
    };
    Some([
        get("ticks")?,
        get("samples")?,
        get("step_max_instr")?,
        get("isr_max_instr")?,
        get("latency_max_instr")?,
        get("lock_max_instr")?,
    ])
}

fn timing(windows: &[[u64; 6]], step_max_status: u64) -> Timing {
    let max = |i: usize| windows.iter().map(|w| w[i]).max().unwrap_or(0);
    Timing {
        windows: windows.len() as u64,
        step_max_status,
        step_max: max(2),
        isr_max: max(3),
        latency_max: max(4),
        lock_max: max(5),
    }
}

/// Runs the session on the firmware `elf` (already built).
pub fn run(elf: &Path, icount_shift: u32, bin: &str) -> Result<SessionOutcome, String> {
    let (serial_port, monitor_port) = (free_port()?, free_port()?);
    let serial = format!("tcp:127.0.0.1:{serial_port},server=on,wait=off");
    let monitor = format!("tcp:127.0.0.1:{monitor_port},server=on,wait=off");
    let lines: Arc<Mutex<Vec<String>>> = Arc::default();
    let (elf_owned, bin_owned, log) = (elf.to_path_buf(), bin.to_string(), lines.clone());
    let started = Instant::now();
    let qemu = std::thread::spawn(move || {
        let args = [bin_owned.as_str(), "session"];
        let extra = ["-serial", serial.as_str(), "-monitor", monitor.as_str()];
        Qemu {
            machine: "netduinoplus2",
            kernel: &elf_owned,
            icount_shift: Some(icount_shift),
            args: &args,
            extra: &extra,
            defmt: true,
            wall_limit: WALL_LIMIT,
        }
        .run(&mut |line| {
            if line.contains("WINDOW ") {
                if let Ok(mut l) = log.lock() {
                    l.push(line.to_string());
                }
            } else {
                eprintln!("  {line}");
            }
        })
    });
    let mut monitor = Monitor(connect(
        &format!("127.0.0.1:{monitor_port}"),
        Duration::from_secs(20),
    )?);
    let result = drive(serial_port, &mut monitor, &lines);
    // Whatever happened, stop QEMU and collect its output.
    let _ = monitor.send("quit");
    let finished = qemu.join().map_err(|_| "the QEMU thread panicked".to_string())?;
    let mut outcome = result?;
    finished?;
    outcome.wall_seconds = started.elapsed().as_secs_f64();
    Ok(outcome)
}

fn drive(
    serial_port: u16,
    monitor: &mut Monitor,
    lines: &Mutex<Vec<String>>,
) -> Result<SessionOutcome, String> {
    let stream = connect(&format!("127.0.0.1:{serial_port}"), Duration::from_secs(20))?;
    stream
        .set_read_timeout(Some(servoctl::transport::READ_SLICE))
        .and_then(|_| stream.set_nodelay(true))
        .map_err(|e| e.to_string())?;
    let mut client = Client::new(Box::new(stream));
    // The emulator runs slower than real time on a loaded machine; the stability gate of a
    // gain or limit change takes ~10 ms of its time.
    client.timeout = Duration::from_millis(3000);
    let mut b = Board {
        client,
        ok: 0,
        failed: 0,
    };
    let mut o = SessionOutcome::default();
    let wall = Duration::from_secs(120);
    let windows_so_far = || lines.lock().map(|l| l.len()).unwrap_or(0);

    // Boot: disarmed, nothing latched; arm at the home pose, telemetry at 100 Hz.
    let s = b.wait_for(wall, |_| true)?;
    if s.state != ServoState::Disarmed || s.fault.is_some() {
        return Err(format!("the board did not boot disarmed: {s:?}"));
    }
    let settings = match b.request(&Request::GetSettings)? {
        Response::Settings(s) => s,
        other => return Err(format!("settings: unexpected reply {other:?}")),
    };
    // φ̂ written first (to the arm's nominal parameters, as after an identification): the
    // tracking judged below then does not depend on how long, in the emulator's time, the
    // adaptation has run when the new path arrives — which wall-clock timing decides.
    let nominal = firmware_example::board::ARM.parameters.to_vector();
    b.command(&Request::SetParameters(nominal.into()))?;
    if b.phi()? != <[f32; 12]>::from(nominal) {
        return Err("φ̂ written before arming did not read back".into());
    }
    b.command(&Request::Arm {
        home: Some(firmware_example::board::HOME),
    })?;
    b.command(&Request::Telemetry { decimation: 100 })?;
    b.telemetry_until(0.3, wall)?;

    // Bad frames while armed: all dropped or answered with an error, and counted.
    let before = b.status()?;
    let bad = bad_frames();
    for f in &bad {
        b.client.send_raw(f).map_err(|e| e.to_string())?;
    }
    o.bad_frames_sent = bad.len() as u64;
    let after = b.wait_for(wall, |s| {
        rejected(&s.link) >= rejected(&before.link) + o.bad_frames_sent
    })?;
    o.bad_frames_rejected = rejected(&after.link) - rejected(&before.link);
    let limits_after = match b.request(&Request::GetSettings)? {
        Response::Settings(s) => s.torque_limit,
        other => return Err(format!("settings: unexpected reply {other:?}")),
    };
    // The bit-flipped frames carried a torque limit that would have tripped the loop.
    o.bad_frames_harmless = after.state == ServoState::Armed
        && after.faults == before.faults
        && after.link.refused == before.link.refused
        && limits_after == settings.torque_limit;

    // A new path mid-run: blended to from the x_d in force, then tracked.
    b.command(&Request::SetTrajectory(TrajectorySpec::Circle {
        center: NEW_CENTER,
        radius: NEW_RADIUS,
        angular_rate: NEW_RATE,
        ramp_rate: NEW_RAMP,
        lead_in: NEW_LEAD_IN,
    }))?;
    let _old = b
        .client
        .telemetry_for(Duration::ZERO)
        .map_err(|e| e.to_string())?;
    let frames = b.telemetry_until(JUDGE_TO, wall)?;
    let (mut worst, mut off, mut n) = (0.0f64, 0.0f64, 0u64);
    let center = Vector2::new(f64::from(NEW_CENTER[0]), f64::from(NEW_CENTER[1]));
    for t in frames
        .iter()
        .filter(|t| (JUDGE_FROM..=JUDGE_TO).contains(&t.time))
    {
        let x = tip(s.link_lengths, t.theta);
        let e = Vector2::new(f64::from(t.task_error[0]), f64::from(t.task_error[1]));
        let xd = x + e;
        worst = worst.max(e.norm());
        off = off.max(((xd - center).norm() - f64::from(NEW_RADIUS)).abs());
        n += 1;
    }
    (
        o.tracking_max_error_mm,
        o.tracking_off_circle_mm,
        o.tracking_samples,
    ) = (worst * 1e3, off * 1e3, n);

    // The tick with telemetry at full rate, then with none: two windows' worth each.
    let phase = |b: &mut Board, decimation: u32| -> Result<(usize, usize, u64), String> {
        b.command(&Request::ResetMaxStepTime)?;
        b.command(&Request::Telemetry { decimation })?;
        let first = windows_so_far();
        let start = b.status()?.steps;
        let s = b.wait_for(wall, |s| {
            u64::from(s.steps) >= u64::from(start) + 3 * WINDOW_TICKS
        })?;
        Ok((
            first,
            windows_so_far(),
            u64::from(s.step_max / COUNTS_PER_INSTRUCTION),
        ))
    };
    let (full_from, full_to, full_status) = phase(&mut b, 1)?;
    let _ = b.client.telemetry_for(Duration::from_millis(100));
    let (none_from, none_to, none_status) = phase(&mut b, 0)?;
    let parsed: Vec<Option<[u64; 6]>> = lines
        .lock()
        .map(|l| l.iter().map(|x| window(x)).collect())
        .unwrap_or_default();
    let pick = |from: usize, to: usize, full: bool| -> Vec<[u64; 6]> {
        parsed
            .get(from..to)
            .unwrap_or(&[])
            .iter()
            .flatten()
            .filter(|w| if full { w[1] == w[0] } else { w[1] == 0 })
            .copied()
            .collect()
    };
    o.full_rate = timing(&pick(full_from, full_to, true), full_status);
    o.no_telemetry = timing(&pick(none_from + 1, none_to, false), none_status);

    // A fault: torque limits cut to 1 mN·m while armed; the arm falls until the loop trips.
    b.command(&Request::SetTorqueLimit([0.001; 3]))?;
    let s = b.wait_for(wall, |s| s.state == ServoState::Faulted)?;
    if let Some(f) = &s.fault {
        o.fault_code = f.code;
        o.fault_text = f.text.to_string();
    }
    b.command(&Request::ClearFault)?;
    let s = b.status()?;
    o.fault_cleared = s.state == ServoState::Disarmed && s.fault.is_none();
    b.command(&Request::SetTorqueLimit(settings.torque_limit))?;

    // φ̂ saved, the emulator reset, φ̂ back at boot and from flash.
    let saved = b.phi()?;
    b.command(&Request::Save)?;
    let steps_before = b.status()?.steps;
    monitor.send("system_reset")?;
    std::thread::sleep(Duration::from_millis(300));
    let s = b.wait_for(wall, |s| s.steps < steps_before)?;
    o.reset_seen = s.state == ServoState::Disarmed && s.steps < steps_before;
    let at_boot = b.phi()?;
    b.command(&Request::Load)?;
    let loaded = b.phi()?;
    let bits = |p: &[f32; 12]| p.map(f32::to_bits).to_vec();
    o.phi_saved = bits(&saved);
    o.phi_restored_bit_identical =
        saved.iter().any(|v| *v != 0.0) && bits(&at_boot) == o.phi_saved && bits(&loaded) == o.phi_saved;

    let c = b.client.counters();
    (o.telemetry_frames, o.telemetry_lost) = (c.telemetry, c.telemetry_lost);
    (o.commands_ok, o.commands_failed) = (b.ok, b.failed);
    Ok(o)
}

/// Where the last session's numbers are kept.
pub fn outcome_path() -> std::path::PathBuf {
    crate::setup::target_dir().join("qemu").join("session.json")
}

/// Writes the outcome where [`outcome_path`] says.
pub fn save(o: &SessionOutcome) -> Result<(), String> {
    let path = outcome_path();
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(o).map_err(|e| e.to_string())?;
    std::fs::write(&path, text + "\n").map_err(|e| format!("cannot write {}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_window_lines_and_reports_problems() {
        let w = window(
            "WINDOW ticks=2500 samples=2500 step_max_instr=2300 isr_max_instr=36000 \
             latency_max_instr=40 lock_max_instr=300 telemetry_overflows=0 rx_dropped=0",
        );
        assert_eq!(w, Some([2500, 2500, 2300, 36000, 40, 300]));
        assert_eq!(window("WINDOW ticks=2500"), None);
        let good = SessionOutcome {
            commands_ok: 20,
            bad_frames_sent: 24,
            bad_frames_rejected: 24,
            bad_frames_harmless: true,
            tracking_max_error_mm: 0.5,
            tracking_off_circle_mm: 0.001,
            tracking_samples: 50,
            fault_code: 0x0301,
            fault_cleared: true,
            reset_seen: true,
            phi_restored_bit_identical: true,
            full_rate: Timing {
                windows: 1,
                ..Timing::default()
            },
            no_telemetry: Timing {
                windows: 1,
                ..Timing::default()
            },
            ..SessionOutcome::default()
        };
        assert!(good.problems().is_empty(), "{:?}", good.problems());
        assert!(good.line().ends_with("bit-identical = yes"));
        let bad = SessionOutcome {
            phi_restored_bit_identical: false,
            bad_frames_rejected: 23,
            ..good.clone()
        };
        assert_eq!(bad.problems().len(), 2);
        assert!(bad.line().ends_with("= no"));
    }
}
