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
//! Run with `cargo xtask qemu [--start-time S]` (QEMU with `-icount`, so simulated time is
//! instruction time and the run is deterministic). `--start-time S` reaches the firmware as
//! the semihosting command line `start-time=S`: the trajectory clock starts at S seconds and
//! the arm at rest on the path there. Output: defmt over semihosting; the last line
//! `RESULT …` is what xtask reads.
#![no_std]
#![no_main]

use controller_core::Circle;
use firmware_example::sim::{SimEncoders, SimMotors};
use firmware_example::ServoLoop;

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

type Servo = firmware_example::board::Servo<SimEncoders, SimMotors, Circle<f32>>;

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

/// The semihosting command line's `start-time=S` (seconds, decimals allowed) in ticks: 0
/// without one, `None` if it is not a number.
fn start_ticks() -> Option<u64> {
    let mut buf = [0u8; 96];
    let mut block = [buf.as_mut_ptr() as usize, buf.len()];
    // SAFETY: SYS_GET_CMDLINE writes at most `block[1]` bytes into `buf` and the length back
    // into `block[1]`; both outlive the call.
    let status = unsafe {
        cortex_m_semihosting::syscall1(cortex_m_semihosting::nr::GET_CMDLINE, block.as_mut_ptr() as usize)
    };
    let len = block[1].min(buf.len());
    match (status, buf.get(..len)) {
        (0, Some(line)) => parse_start_ticks(line),
        _ => Some(0),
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

#[rtic::app(device = stm32f4xx_hal::pac, dispatchers = [SDIO, FSMC])]
mod app {
    use super::*;
    use controller_core::model::kinematics::Kinematics;
    use controller_core::model::trig::JointTrig;
    use controller_core::plant::Plant;
    use controller_core::stability::ActuationDelay;
    use controller_core::{ArmGeometry, Joint, Trajectory};
    use defmt_semihosting as _;
    use firmware_example::board;
    use firmware_example::pose::pose_with_theta2;
    use firmware_example::sim::{sim_encoders, sim_motors, Rig};
    use firmware_example::{Inactive, Status, TickReport};
    use nalgebra::{Vector2, Vector3};
    use stm32f4xx_hal::pac::{TIM2, TIM5};

    #[shared]
    struct Shared {
        /// The servo tick's last snapshot, for the status task.
        status: Status,
        /// What the tick measured of the true arm.
        judged: Judged,
    }

    #[local]
    struct Local {
        servo: Servo,
        rig: Rig<f32>,
        tick_timer: TIM2,
        step_counter: TIM5,
        /// The trajectory clock's start, ticks.
        start: u64,
        /// The controlled geometry and trajectory in f64, to judge the true arm exactly.
        geometry: ArmGeometry<f64>,
        reference: Circle<f64>,
    }

    #[init]
    fn init(cx: init::Context) -> (Shared, Local) {
        let dp = cx.device;
        // TIM5: free-running 32-bit step counter (PSC 0, full-range ARR).
        let step_counter = dp.TIM5;
        step_counter.arr().write(|w| unsafe { w.bits(u32::MAX) });
        step_counter.cr1().write(|w| w.cen().set_bit());
        let Some(start) = start_ticks() else {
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
        );
        let mut servo = match ServoLoop::new(
            config,
            board::adaptation(),
            board::null_space(),
            trajectory,
            sim_encoders(board::encoder()),
            sim_motors(board::motor(), board::PWM_MAX),
        ) {
            Ok(s) => s,
            Err(e) => {
                defmt::error!("configuration refused: {}", e);
                exit(false)
            }
        };
        rig.sense(servo.encoders_mut());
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
                status,
                judged: Judged::default(),
            },
            Local {
                servo,
                rig,
                tick_timer,
                step_counter,
                start,
                geometry,
                reference,
            },
        )
    }

    /// The servo tick: highest priority, owns the loop and the simulated world.
    #[task(binds = TIM2, priority = 3, local = [servo, rig, tick_timer, step_counter, start, geometry, reference, started: bool = false], shared = [status, judged])]
    fn servo_tick(mut cx: servo_tick::Context) {
        let l = cx.local;
        let now = || l.step_counter.cnt().read().bits();
        let start = now();
        l.tick_timer.sr().write(|w| unsafe { w.bits(0) });
        let mut p = cx.shared.judged.lock(|j| *j);
        let dt = 1.0 / RATE_HZ as f32;
        // The world during the period that just ended, under the duty written last tick.
        if *l.started {
            if !l.rig.actuate(l.servo.motors_mut(), dt) {
                p.plant_failures += 1;
            }
            l.rig.sense(l.servo.encoders_mut());
        }
        *l.started = true;
        // Every 1000th tick one encoder's next frame goes bad (bad parity, error flag or an
        // SPI error in turn): the loop must drop it, hold the last angle and keep going.
        if p.ticks % INJECT_EVERY == INJECT_EVERY / 2 {
            let n = p.ticks / INJECT_EVERY;
            let e = l.servo.encoders_mut();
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
        let report: Result<TickReport, Inactive> = l.servo.tick_timed(now).copied();
        cx.shared.status.lock(|s| *s = l.servo.status(report));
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
        if p.ticks % RATE_HZ == 0 {
            let _ = report::spawn();
        }
        if p.ticks >= DURATION_S * RATE_HZ {
            l.tick_timer.cr1().write(|w| w.cen().clear_bit());
            let _ = finish::spawn();
        }
    }

    // Slots for the I/O tasks (issue 13 §3–§4), below the servo tick so that they can never
    // delay it: a command task at priority 2 (UART frames in, requests to the servo tick
    // through a queue it drains between ticks, replies out), telemetry at priority 1 (the
    // snapshot below, decimated), flash writes at priority 1.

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
    #[task(priority = 1, shared = [status, judged])]
    async fn finish(mut cx: finish::Context) {
        let p = cx.shared.judged.lock(|j| *j);
        let s = cx.shared.status.lock(|s| *s);
        if let firmware_example::State::Faulted(f) = s.state {
            defmt::error!("latched fault {=u16:#x}: {}", f.code(), f);
        }
        defmt::println!(
            "RESULT max_e_mm={=f32} faults={=u32} dropped={=u32} steps={=u32} \
             step_max_instr={=u32} step_last_instr={=u32} deadline_instr={=u32} \
             subtask_max_rad={=f32} isr_overruns={=u32} plant_failures={=u32}",
            p.max_error_after_settle * 1e3,
            s.counters.faults,
            s.counters.dropped_frames,
            s.counters.steps,
            to_instructions(s.timer.max),
            to_instructions(s.timer.last),
            DEADLINE_INSTRUCTIONS,
            p.max_subtask_after_settle,
            p.isr_overruns,
            p.plant_failures
        );
        exit(true)
    }
}
