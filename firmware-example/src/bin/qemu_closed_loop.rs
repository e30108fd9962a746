//! The closed loop on an emulated Cortex-M4F (QEMU mps2-an386): the servo loop drives fake
//! encoders and PWM outputs whose physics — the arm's rigid-body model in f32 — is simulated
//! on the target itself, at a fixed rate of simulated time set by SysTick.
//!
//! Run with `cargo xtask qemu` (QEMU with `-icount`, so simulated time is instruction time
//! and the run is deterministic). Output: defmt over semihosting, decoded on the host; the
//! last line `RESULT …` is what xtask reads.
#![no_std]
#![no_main]

use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::plant::Plant;
use controller_core::stability::ActuationDelay;
use controller_core::{AnySubTask, ArmGeometry, Circle, Joint, JointTarget, Trajectory};
use core::cell::{Cell, RefCell};
use cortex_m::interrupt::{free, Mutex};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{entry, exception};
use cortex_m_semihosting::debug::{self, EXIT_FAILURE, EXIT_SUCCESS};
use defmt_semihosting as _;
use firmware_example::board;
use firmware_example::sim::{sim_encoders, sim_motors, Rig, SimEncoders, SimMotors};
use firmware_example::ServoLoop;
use nalgebra::Vector3;

/// Servo rate, Hz of simulated time.
const RATE_HZ: u32 = 10_000;
/// Simulated duration, s.
const DURATION_S: u32 = 20;
/// The error is judged from this time on, s.
const SETTLE_S: f32 = 10.0;
/// SysTick and APB timer 0 run at 25 MHz of virtual time on mps2-an386.
const CLOCK_HZ: u32 = 25_000_000;
/// Must match `-icount shift=N` (virtual time per instruction = 2^N ns).
const ICOUNT_SHIFT: u32 = 1;
/// The deadline is what one period holds on an STM32F405 at 168 MHz at 1.25 cycles per
/// instruction (13 440 instructions at 10 kHz), expressed in timer counts of this machine.
const DEADLINE_INSTRUCTIONS: u32 = 168_000_000 / RATE_HZ * 4 / 5;
const DEADLINE_COUNTS: u32 = DEADLINE_INSTRUCTIONS * (1 << ICOUNT_SHIFT) / 40;

/// A bad encoder frame is injected every this many ticks.
const INJECT_EVERY: u32 = 1000;

type Servo = ServoLoop<SimEncoders, SimMotors, AnySubTask<f32>, Circle<f32>>;

struct App {
    servo: Servo,
    rig: Rig<f32>,
    started: bool,
}

/// What the interrupt tells the main loop.
#[derive(Clone, Copy, Default)]
struct Progress {
    ticks: u32,
    error_now: f32,
    max_error_after_settle: f32,
    max_subtask_after_settle: f32,
    max_isr_counts: u32,
    isr_overruns: u32,
    plant_failures: u32,
    done: bool,
}

static APP: Mutex<RefCell<Option<App>>> = Mutex::new(RefCell::new(None));
static PROGRESS: Mutex<Cell<Progress>> = Mutex::new(Cell::new(Progress {
    ticks: 0,
    error_now: 0.0,
    max_error_after_settle: 0.0,
    max_subtask_after_settle: 0.0,
    max_isr_counts: 0,
    isr_overruns: 0,
    plant_failures: 0,
    done: false,
}));

/// CMSDK APB timer 0: a free-running 32-bit down-counter at 25 MHz; read as counting up.
const TIMER0: usize = 0x4000_0000;

fn timer0_start() {
    // SAFETY: TIMER0 is the mps2-an386 CMSDK timer's register block; only this binary uses it.
    unsafe {
        core::ptr::write_volatile((TIMER0 + 0x8) as *mut u32, u32::MAX); // RELOAD
        core::ptr::write_volatile((TIMER0 + 0x4) as *mut u32, u32::MAX); // VALUE
        core::ptr::write_volatile(TIMER0 as *mut u32, 1); // CTRL: enable, no interrupt
    }
}

fn now() -> u32 {
    // SAFETY: a read of the timer's VALUE register.
    !unsafe { core::ptr::read_volatile((TIMER0 + 0x4) as *const u32) }
}

fn exit(ok: bool) -> ! {
    debug::exit(if ok { EXIT_SUCCESS } else { EXIT_FAILURE });
    loop {
        cortex_m::asm::wfi();
    }
}

#[entry]
fn main() -> ! {
    let Some(mut cp) = cortex_m::Peripherals::take() else {
        exit(false)
    };
    timer0_start();
    let home = board::HOME;
    let rig = Rig::at_rest(Plant::<f32>::paper(), Vector3::from(home), [0.7, -2.1, 3.0], 1);
    let subtask = AnySubTask::JointTarget(JointTarget {
        joint: Joint::Second,
        target: 1.0,
    });
    let config = board::servo_config(RATE_HZ as f32, DEADLINE_COUNTS, ActuationDelay::None);
    let mut servo = match ServoLoop::new(
        config,
        subtask,
        Circle::paper(),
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
             T_s max {=f32} s); deadline {=u32} instructions",
            RATE_HZ,
            r.loop_gain,
            r.limit,
            r.min_inertia_eigenvalue,
            r.max_stable_period,
            DEADLINE_INSTRUCTIONS
        ),
        Err(e) => {
            defmt::error!("refused to arm: {}", e);
            exit(false)
        }
    }
    free(|cs| {
        APP.borrow(cs).replace(Some(App {
            servo,
            rig,
            started: false,
        }))
    });
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(CLOCK_HZ / RATE_HZ - 1);
    cp.SYST.clear_current();
    cp.SYST.enable_interrupt();
    cp.SYST.enable_counter();

    let mut last_second = 0;
    loop {
        cortex_m::asm::wfi();
        let p = free(|cs| PROGRESS.borrow(cs).get());
        let second = p.ticks / RATE_HZ;
        if second != last_second {
            last_second = second;
            defmt::info!(
                "t = {=u32} s  |e| = {=f32} mm  max ISR {=u32} instructions",
                second,
                p.error_now * 1e3,
                (p.max_isr_counts * 40) >> ICOUNT_SHIFT
            );
        }
        if p.done {
            cp.SYST.disable_counter();
            let (counters, timer, fault) = free(|cs| {
                let app = APP.borrow(cs).borrow();
                app.as_ref()
                    .map(|a| (a.servo.counters(), a.servo.timer(), a.servo.fault()))
                    .unwrap_or_default()
            });
            if let Some(f) = fault {
                defmt::error!("latched fault {=u16:#x}: {}", f.code(), f);
            }
            let to_instr = |c: u32| (c * 40) >> ICOUNT_SHIFT;
            defmt::println!(
                "RESULT max_e_mm={=f32} faults={=u32} dropped={=u32} steps={=u32} \
                 step_max_instr={=u32} step_last_instr={=u32} deadline_instr={=u32} \
                 subtask_max_rad={=f32} isr_overruns={=u32} plant_failures={=u32}",
                p.max_error_after_settle * 1e3,
                counters.faults,
                counters.dropped_frames,
                counters.steps,
                to_instr(timer.max),
                to_instr(timer.last),
                DEADLINE_INSTRUCTIONS,
                p.max_subtask_after_settle,
                p.isr_overruns,
                p.plant_failures
            );
            exit(true)
        }
    }
}

#[exception]
fn SysTick() {
    let start = now();
    free(|cs| {
        let mut guard = APP.borrow(cs).borrow_mut();
        let Some(app) = guard.as_mut() else { return };
        let cell = PROGRESS.borrow(cs);
        let mut p = cell.get();
        if p.done {
            return;
        }
        let dt = 1.0 / RATE_HZ as f32;
        // The world during the period that just ended, under the duty written last tick.
        if app.started {
            if !app.rig.actuate(app.servo.motors_mut(), dt) {
                p.plant_failures += 1;
            }
            app.rig.sense(app.servo.encoders_mut());
        }
        app.started = true;
        // Every 1000th tick one encoder's next frame goes bad (bad parity, error flag or an
        // SPI error in turn): the loop must drop it, hold the last angle and keep going.
        if p.ticks % INJECT_EVERY == INJECT_EVERY / 2 {
            let n = p.ticks / INJECT_EVERY;
            let e = app.servo.encoders_mut();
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
        let t = app.servo.time();
        let _ = app.servo.tick_timed(now);
        // Judge the true arm, not what the encoders say.
        let trig = JointTrig::new(&app.rig.theta());
        let x = Kinematics::new(&ArmGeometry::paper(), &trig, &Vector3::zeros()).position;
        let e = (Circle::<f32>::paper().sample(t).position - x).norm();
        p.error_now = e;
        if t >= SETTLE_S {
            p.max_error_after_settle = p.max_error_after_settle.max(e);
            p.max_subtask_after_settle = p.max_subtask_after_settle.max((app.rig.theta().y - 1.0).abs());
        }
        p.ticks += 1;
        if p.ticks >= DURATION_S * RATE_HZ {
            p.done = true;
        }
        let isr = now().wrapping_sub(start);
        p.max_isr_counts = p.max_isr_counts.max(isr);
        if isr >= CLOCK_HZ / RATE_HZ {
            p.isr_overruns += 1;
        }
        cell.set(p);
    });
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    defmt::error!("panic");
    exit(false)
}
