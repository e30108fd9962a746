//! The servo loop on an STM32F405 (the ODrive v3 MCU) through stm32f4xx-hal.
//!
//! TIM1 makes the PWM at [`PWM_HZ`]; its update interrupt runs one servo step on every
//! second period ([`RATE_HZ`]): three AS5047P on SPI3, the controller, three TIM1 channels
//! with direction and enable pins. TIM1's compare registers are preloaded, so a duty written
//! during the step takes effect at the next update, half a servo period after the samples
//! (see [`DEADLINE_CYCLES`]). The DWT cycle counter times every step (last and maximum, as
//! ODrive's task timers do); a step longer than the deadline latches
//! `Fault::DeadlineMissed` and the drivers go off. Logging over defmt-rtt; `cargo run`
//! flashes it through probe-rs (see `.cargo/config.toml`).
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

use controller_core::stability::ActuationDelay;
use controller_core::Circle;
use core::cell::RefCell;
use cortex_m::interrupt::{free, Mutex};
use cortex_m::peripheral::DWT;
use cortex_m_rt::entry;
use defmt_rtt as _;
use embedded_hal_bus::spi::{CriticalSectionDevice, NoDelay};
use firmware_example::{board, As5047, Motor, ServoLoop, State};
use panic_probe as _;
use stm32f4xx_hal::gpio::{Output, Pin};
use stm32f4xx_hal::pac::{self, interrupt, Interrupt, TIM1};
use stm32f4xx_hal::prelude::*;
use stm32f4xx_hal::rcc::Config;
use stm32f4xx_hal::spi::{Mode, Phase, Polarity, Spi};
use stm32f4xx_hal::timer::{Event, Flag, PwmChannel, PwmHzManager};

/// PWM frequency of TIM1 (inaudible; one update event every 50 µs).
const PWM_HZ: u32 = 20_000;
/// Servo rate: one step every second PWM period.
const RATE_HZ: u32 = PWM_HZ / 2;
const SYSCLK_HZ: u32 = 168_000_000;
/// The step must end before the PWM update in the middle of its servo period (50 µs after
/// it started), so that its duty acts with a delay of exactly half a period: for the fast
/// mode v ← v − a((1−d)vₖ + d vₖ₋₁) with d = ½ the bound is a < 2, the same as without
/// delay, which is why the gate below uses `ActuationDelay::None`. 45 µs leaves 5 µs for
/// interrupt entry. A step that misses it would act a full period late (bound a < 1, which
/// K_r = 20 at 10 kHz does not meet over the whole joint space), so it is a fault.
const DEADLINE_CYCLES: u32 = SYSCLK_HZ / 1_000_000 * 45;
/// AS5047P: SPI mode 1, ≤ 10 MHz.
const SPI_MODE: Mode = Mode {
    polarity: Polarity::IdleLow,
    phase: Phase::CaptureOnSecondTransition,
};

type Bus = Spi<pac::SPI3>;
type BusCell = critical_section::Mutex<RefCell<Bus>>;
type Cs<const P: char, const N: u8> = Pin<P, N, Output>;
type Enc<const P: char, const N: u8> = As5047<CriticalSectionDevice<'static, Bus, Cs<P, N>, NoDelay>>;
type Encoders = (Enc<'A', 2>, Enc<'A', 3>, Enc<'C', 4>);
type Drive<const C: u8, const DP: char, const DN: u8, const EP: char, const EN: u8> =
    Motor<PwmChannel<pac::TIM1, C>, Pin<DP, DN, Output>, Pin<EP, EN, Output>>;
type Motors = (
    Drive<0, 'B', 0, 'C', 6>,
    Drive<1, 'B', 1, 'C', 7>,
    Drive<2, 'B', 2, 'C', 8>,
);
type Servo = board::Servo<Encoders, Motors, Circle<f32>>;

static SERVO: Mutex<RefCell<Option<Servo>>> = Mutex::new(RefCell::new(None));
static PWM: Mutex<RefCell<Option<PwmHzManager<TIM1>>>> = Mutex::new(RefCell::new(None));

fn halt() -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}

#[entry]
fn main() -> ! {
    let (Some(dp), Some(mut cp)) = (pac::Peripherals::take(), cortex_m::Peripherals::take()) else {
        halt()
    };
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
    // The three encoders share SPI3; each device takes the bus in a critical section.
    let Some(bus) = cortex_m::singleton!(: BusCell = critical_section::Mutex::new(RefCell::new(spi))) else {
        halt()
    };
    let bus: &'static BusCell = bus;
    let Ok(cs1) = CriticalSectionDevice::new(bus, gpioa.pa2.into_push_pull_output(), NoDelay);
    let Ok(cs2) = CriticalSectionDevice::new(bus, gpioa.pa3.into_push_pull_output(), NoDelay);
    let Ok(cs3) = CriticalSectionDevice::new(bus, gpioc.pc4.into_push_pull_output(), NoDelay);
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
        Circle::paper(),
        encoders,
        motors,
    ) {
        Ok(s) => s,
        Err(e) => {
            defmt::error!("configuration refused: {}", e);
            halt()
        }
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
        Err(e) => {
            defmt::error!("refused to arm: {}", e);
            halt()
        }
    }

    pwm.listen(Event::Update);
    free(|cs| {
        SERVO.borrow(cs).replace(Some(servo));
        PWM.borrow(cs).replace(Some(pwm));
    });
    // SAFETY: the handler's shared state is initialised above.
    unsafe { cortex_m::peripheral::NVIC::unmask(Interrupt::TIM1_UP_TIM10) };

    let mut last_report = DWT::cycle_count();
    loop {
        cortex_m::asm::wfi();
        if DWT::cycle_count().wrapping_sub(last_report) < SYSCLK_HZ {
            continue;
        }
        last_report = DWT::cycle_count();
        let snapshot = free(|cs| {
            SERVO
                .borrow(cs)
                .borrow()
                .as_ref()
                .map(|s| (s.state(), s.timer(), s.counters()))
        });
        if let Some((state, timer, counters)) = snapshot {
            defmt::info!(
                "{} step last {=u32} max {=u32} cycles (deadline {=u32}); dropped {=u32} faults {=u32}",
                state,
                timer.last,
                timer.max,
                DEADLINE_CYCLES,
                counters.dropped_frames,
                counters.faults
            );
            if let State::Faulted(f) = state {
                // The application decides what clears a fault (a button, a host command);
                // this example only reports it.
                defmt::warn!("fault {=u16:#x} latched: {}", f.code(), f);
            }
        }
    }
}

#[interrupt]
fn TIM1_UP_TIM10() {
    static mut ODD: bool = false;
    *ODD = !*ODD;
    free(|cs| {
        if let Some(p) = PWM.borrow(cs).borrow_mut().as_mut() {
            p.clear_flags(Flag::Update);
        }
        if !*ODD {
            return;
        }
        if let Some(servo) = SERVO.borrow(cs).borrow_mut().as_mut() {
            let _ = servo.tick_timed(DWT::cycle_count);
        }
    });
}
