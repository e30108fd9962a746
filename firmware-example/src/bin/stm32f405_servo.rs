//! The servo loop on an STM32F405 (the ODrive v3 MCU) as an RTIC 2 app over stm32f4xx-hal.
//!
//! TIM1 makes the PWM at [`PWM_HZ`]; its update interrupt is bound to the servo tick, a
//! hardware task at the highest priority that owns the loop (encoders, motors, controller)
//! and runs one step every second period ([`RATE_HZ`]): three AS5047P on SPI3, the
//! controller, three TIM1 channels with direction and enable pins. TIM1's compare registers
//! are preloaded, so a duty written during the step takes effect at the next update, half a
//! servo period after the samples (see [`DEADLINE_CYCLES`]). The DWT cycle counter times
//! every step (last and maximum, as ODrive's task timers do); a step longer than the
//! deadline latches `Fault::DeadlineMissed` and the drivers go off. Nothing masks every
//! interrupt: the encoders share SPI3 through `AtomicDevice` (only the tick uses it), and
//! lower-priority tasks read a snapshot the tick publishes, locked at the tick's priority
//! for the length of a copy. Logging over defmt-rtt; `cargo run` flashes it through
//! probe-rs (see `.cargo/config.toml`).
//!
//! Example wiring (ODrive v3.x header names in brackets; adapt to your board):
//!
//! | signal | pin |
//! |---|---|
//! | SPI3 SCK / MISO / MOSI | PC10 / PC11 / PC12 |
//! | encoder CS, joints 1–3 | PA2 [GPIO3], PA3 [GPIO4], PC4 [GPIO5] |
//! | PWM joints 1–3 (TIM1 CH1–3, 20 kHz) | PA8, PA9, PA10 |
//! | direction joints 1–3 | PB0, PB1, PB2 |
//! | driver enable joints 1–3 | PC6, PC7, PC8 |
//!
//! This assumes three sign–magnitude (PH/EN) DC-motor bridges; ODrive's own three-phase
//! stage would need field-oriented current control underneath, which this example does not
//! provide (see PORTING.md).
#![no_std]
#![no_main]

use controller_core::Circle;
use embedded_hal_bus::spi::{AtomicDevice, NoDelay};
use embedded_hal_bus::util::AtomicCell;
use firmware_example::{As5047, Motor, ServoLoop};
use stm32f4xx_hal::gpio::{Output, Pin};
use stm32f4xx_hal::pac;
use stm32f4xx_hal::spi::Spi;
use stm32f4xx_hal::timer::PwmChannel;

/// PWM frequency of TIM1 (inaudible; one update event every 50 µs).
const PWM_HZ: u32 = 20_000;
/// Servo rate: one step every second PWM period.
const RATE_HZ: u32 = PWM_HZ / 2;
const SYSCLK_HZ: u32 = 168_000_000;
/// The step must end before the PWM update in the middle of its servo period (50 µs after
/// it started), so that its duty acts with a delay of exactly half a period: for the fast
/// mode v ← v − a((1−d)vₖ + d vₖ₋₁) with d = ½ the bound is a < 2, the same as without
/// delay, which is why the gate uses `ActuationDelay::None`. 45 µs leaves 5 µs for
/// interrupt entry. A step that misses it would act a full period late (bound a < 1, which
/// K_r = 20 at 10 kHz does not meet over the whole joint space), so it is a fault.
const DEADLINE_CYCLES: u32 = SYSCLK_HZ / 1_000_000 * 45;

type Bus = Spi<pac::SPI3>;
type Cs<const P: char, const N: u8> = Pin<P, N, Output>;
type Enc<const P: char, const N: u8> = As5047<AtomicDevice<'static, Bus, Cs<P, N>, NoDelay>>;
type Encoders = (Enc<'A', 2>, Enc<'A', 3>, Enc<'C', 4>);
type Drive<const C: u8, const DP: char, const DN: u8, const EP: char, const EN: u8> =
    Motor<PwmChannel<pac::TIM1, C>, Pin<DP, DN, Output>, Pin<EP, EN, Output>>;
type Motors = (
    Drive<0, 'B', 0, 'C', 6>,
    Drive<1, 'B', 1, 'C', 7>,
    Drive<2, 'B', 2, 'C', 8>,
);
type Servo = firmware_example::board::Servo<Encoders, Motors, Circle<f32>>;

/// Every way the firmware dies (a panic, defmt's panic, a fault exception) ends here:
/// the outputs go safe through the registers themselves (TIM1's main output off, the
/// driver-enable pins low), whatever state the app was in, then the core halts for the
/// debugger.
#[cortex_m_rt::exception]
unsafe fn HardFault(frame: &cortex_m_rt::ExceptionFrame) -> ! {
    // SAFETY: nothing else runs any more; these writes only turn the outputs off.
    let dp = unsafe { pac::Peripherals::steal() };
    dp.TIM1.bdtr().modify(|_, w| w.moe().clear_bit());
    dp.GPIOC
        .bsrr()
        .write(|w| w.br6().set_bit().br7().set_bit().br8().set_bit());
    firmware_example::runtime::report_hard_fault(frame);
    loop {
        cortex_m::asm::bkpt();
    }
}

#[rtic::app(device = stm32f4xx_hal::pac, dispatchers = [SDIO, FSMC])]
mod app {
    use super::*;
    use controller_core::stability::ActuationDelay;
    use core::mem::MaybeUninit;
    use cortex_m::peripheral::DWT;
    use defmt_rtt as _;
    use firmware_example::{board, Inactive, State, Status};
    use stm32f4xx_hal::pac::TIM1;
    use stm32f4xx_hal::prelude::*;
    use stm32f4xx_hal::rcc::Config;
    use stm32f4xx_hal::spi::{Mode, Phase, Polarity};
    use stm32f4xx_hal::timer::{Event, Flag, PwmHzManager};

    /// AS5047P: SPI mode 1, ≤ 10 MHz.
    const SPI_MODE: Mode = Mode {
        polarity: Polarity::IdleLow,
        phase: Phase::CaptureOnSecondTransition,
    };

    #[shared]
    struct Shared {
        /// The servo tick's last snapshot, for the status task (and, later, telemetry).
        status: Status,
    }

    #[local]
    struct Local {
        servo: Servo,
        pwm: PwmHzManager<TIM1>,
    }

    #[init(local = [bus: MaybeUninit<AtomicCell<Bus>> = MaybeUninit::uninit()])]
    fn init(cx: init::Context) -> (Shared, Local) {
        let dp = cx.device;
        let mut cp = cx.core;
        // ODrive v3 has an 8 MHz crystal.
        let mut rcc = dp.RCC.freeze(Config::hse(8.MHz()).sysclk(SYSCLK_HZ.Hz()));
        cp.DCB.enable_trace();
        cp.DWT.enable_cycle_counter();

        let gpioa = dp.GPIOA.split(&mut rcc);
        let gpiob = dp.GPIOB.split(&mut rcc);
        let gpioc = dp.GPIOC.split(&mut rcc);

        let spi = dp.SPI3.spi(
            (Some(gpioc.pc10), Some(gpioc.pc11), Some(gpioc.pc12)),
            SPI_MODE,
            8.MHz(),
            &mut rcc,
        );
        // The three encoders share SPI3; only the servo tick uses it, so the atomic flag
        // never finds it busy, and no transfer masks an interrupt.
        let bus: &'static AtomicCell<Bus> = cx.local.bus.write(AtomicCell::new(spi));
        let Ok(cs1) = AtomicDevice::new_no_delay(bus, gpioa.pa2.into_push_pull_output());
        let Ok(cs2) = AtomicDevice::new_no_delay(bus, gpioa.pa3.into_push_pull_output());
        let Ok(cs3) = AtomicDevice::new_no_delay(bus, gpioc.pc4.into_push_pull_output());
        let enc = board::encoder();
        let encoders = (
            As5047::new(cs1, enc),
            As5047::new(cs2, enc),
            As5047::new(cs3, enc),
        );

        let (mut pwm, (ch1, ch2, ch3, ..)) = dp.TIM1.pwm_hz(PWM_HZ.Hz(), &mut rcc);
        let (mut ch1, mut ch2, mut ch3) = (ch1.with(gpioa.pa8), ch2.with(gpioa.pa9), ch3.with(gpioa.pa10));
        ch1.enable();
        ch2.enable();
        ch3.enable();
        let m = board::motor();
        let motors = (
            Motor::new(
                ch1,
                gpiob.pb0.into_push_pull_output(),
                gpioc.pc6.into_push_pull_output(),
                m,
            ),
            Motor::new(
                ch2,
                gpiob.pb1.into_push_pull_output(),
                gpioc.pc7.into_push_pull_output(),
                m,
            ),
            Motor::new(
                ch3,
                gpiob.pb2.into_push_pull_output(),
                gpioc.pc8.into_push_pull_output(),
                m,
            ),
        );

        let config = board::servo_config(RATE_HZ as f32, DEADLINE_CYCLES, ActuationDelay::None);
        let mut servo = match ServoLoop::new(
            config,
            board::adaptation(),
            board::null_space(),
            board::trajectory(),
            encoders,
            motors,
        ) {
            Ok(s) => s,
            Err(e) => defmt::panic!("configuration refused: {}", e),
        };
        // The arm must be at the home pose at power-up (motor-side encoders are not absolute).
        match servo.arm(Some(board::HOME)) {
            Ok(r) => defmt::info!(
                "armed at {=u32} Hz: loop gain {=f32} < {=f32}, deadline {=u32} cycles",
                RATE_HZ,
                r.loop_gain,
                r.limit,
                DEADLINE_CYCLES
            ),
            // Stays disarmed (outputs safe); the status task reports it.
            Err(e) => defmt::error!("refused to arm: {}", e),
        }
        pwm.listen(Event::Update);
        let status = servo.status(Err(Inactive::Disarmed));
        (Shared { status }, Local { servo, pwm })
    }

    /// The servo tick: TIM1's update (20 kHz), a step on every second one. Highest priority;
    /// owns the loop and the timer.
    #[task(binds = TIM1_UP_TIM10, priority = 3, local = [servo, pwm, odd: bool = false, ticks: u32 = 0], shared = [status])]
    fn servo_tick(mut cx: servo_tick::Context) {
        let l = cx.local;
        l.pwm.clear_flags(Flag::Update);
        *l.odd = !*l.odd;
        if !*l.odd {
            return;
        }
        let report = l.servo.tick_timed(DWT::cycle_count).copied();
        // At the ceiling of `status`: this lock masks nothing.
        cx.shared.status.lock(|s| *s = l.servo.status(report));
        *l.ticks = l.ticks.wrapping_add(1);
        if *l.ticks % RATE_HZ == 0 {
            let _ = status_report::spawn();
        }
    }

    // Slots for the I/O tasks (issue 13 §3–§4), below the servo tick so that they can never
    // delay it: a command task at priority 2 (USART frames in; requests to the servo tick
    // through a queue it drains between ticks; replies out), telemetry at priority 1 (the
    // `status` snapshot, decimated), flash writes at priority 1.

    /// Once a second: the status line, from the tick's snapshot.
    #[task(priority = 1, shared = [status])]
    async fn status_report(mut cx: status_report::Context) {
        let s = cx.shared.status.lock(|s| *s);
        defmt::info!(
            "{} step last {=u32} max {=u32} cycles (deadline {=u32}); dropped {=u32} faults {=u32}",
            s.state,
            s.timer.last,
            s.timer.max,
            DEADLINE_CYCLES,
            s.counters.dropped_frames,
            s.counters.faults
        );
        if let State::Faulted(f) = s.state {
            // The application decides what clears a fault (a button, a host command); this
            // example only reports it.
            defmt::warn!("fault {=u16:#x} latched: {}", f.code(), f);
        }
    }
}
