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
//! The host link (PROTOCOL.md): USART1 at 115200 8N1; its interrupt (priority 2)
//! moves bytes through lock-free queues, the command task (priority 1, `firmware_example::link`)
//! owns the command handler and the flash store and reaches the loop, a shared resource,
//! through its lock (ceiling: the tick's priority) for short sections; telemetry samples go
//! from the tick through a queue. Settings and φ̂ live in sectors 10–11 (`storage::layout`,
//! `memory/stm32f405.x` keeps the program below them); at boot they are loaded and applied,
//! or the build's defaults are kept and the reason logged.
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
//! | USART1 TX / RX (host link) | PB6 / PB7 |
//!
//! This assumes three sign–magnitude (PH/EN) DC-motor bridges; ODrive's own three-phase
//! stage would need field-oriented current control underneath, which this example does not
//! provide (see PORTING.md).
#![no_std]
#![no_main]

use core::sync::atomic::{AtomicU32, Ordering};
use embedded_hal_bus::spi::{AtomicDevice, NoDelay};
use embedded_hal_bus::util::AtomicCell;
use firmware_example::link::Wake;
use firmware_example::protocol::{Plan, TelemetryControl};
use firmware_example::storage::stm32f4::Stm32f4Flash;
use firmware_example::storage::FlashStore;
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
type Servo = firmware_example::board::Servo<Encoders, Motors, Plan>;
type Store = FlashStore<Stm32f4Flash>;
type Uart = pac::USART1;

/// The host link's baud rate.
const BAUD: u32 = 115_200;

/// The telemetry switches, shared by the tick (sampling) and the command task (decimation).
static TELEMETRY: TelemetryControl = TelemetryControl::new();
/// Work queued for the command task.
static WAKE: Wake = Wake::new();
/// Bytes lost on the way in: a full receive queue, or the UART's overrun, framing, noise.
static RX_LOST: AtomicU32 = AtomicU32::new(0);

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
    use firmware_example::link::{self, CommandTask, Locked, RxQueue, TelemetryQueue, TxQueue};
    use firmware_example::protocol::messages::Telemetry;
    use firmware_example::protocol::plan::Path;
    use firmware_example::protocol::TelemetryTap;
    use firmware_example::storage::fingerprint;
    use firmware_example::storage::layout::STM32F405_REGION;
    use firmware_example::{board, Inactive, State, Status};
    use heapless::spsc::{Consumer, Producer, Queue};
    use stm32f4xx_hal::flash::LockedFlash;
    use stm32f4xx_hal::pac::{Interrupt, TIM1};
    use stm32f4xx_hal::prelude::*;
    use stm32f4xx_hal::rcc::Config;
    use stm32f4xx_hal::serial::{Rx, Tx};
    use stm32f4xx_hal::spi::{Mode, Phase, Polarity};
    use stm32f4xx_hal::timer::{Event, Flag, PwmHzManager};

    /// AS5047P: SPI mode 1, ≤ 10 MHz.
    const SPI_MODE: Mode = Mode {
        polarity: Polarity::IdleLow,
        phase: Phase::CaptureOnSecondTransition,
    };

    #[shared]
    struct Shared {
        /// The servo loop: run by the tick, reached by the command handler between ticks.
        servo: Servo,
        /// The servo tick's last snapshot, for the status task.
        status: Status,
    }

    #[local]
    struct Local {
        pwm: PwmHzManager<TIM1>,
        samples_in: Producer<'static, Telemetry, { link::TELEMETRY_CAPACITY }>,
        uart_tx: Tx<Uart>,
        uart_rx: Rx<Uart>,
        rx_in: Producer<'static, u8, { link::RX_CAPACITY }>,
        tx_out: Consumer<'static, u8, { link::TX_CAPACITY }>,
        task: CommandTask<'static, Store>,
    }

    #[init(local = [
        bus: MaybeUninit<AtomicCell<Bus>> = MaybeUninit::uninit(),
        rx_queue: RxQueue = Queue::new(),
        tx_queue: TxQueue = Queue::new(),
        sample_queue: TelemetryQueue = Queue::new(),
    ])]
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
        let trajectory = board::trajectory();
        let mut servo = match ServoLoop::new(
            config,
            board::adaptation(),
            board::null_space(),
            Plan::path(Path::Circle(trajectory)),
            encoders,
            motors,
        ) {
            Ok(s) => s,
            Err(e) => defmt::panic!("configuration refused: {}", e),
        };

        // The command handler, and the settings and φ̂ saved in sectors 10–11, if any.
        let flash = Stm32f4Flash::new(LockedFlash::new(dp.FLASH), STM32F405_REGION);
        let Ok(mut store) = FlashStore::new(flash, STM32F405_REGION, fingerprint(&config)) else {
            defmt::panic!("the flash region is not two whole sectors")
        };
        let mut handler = link::board_handler(SYSCLK_HZ, config.controller.torque_limit);
        link::restore_at_boot(&mut handler, &mut store, &mut servo, &TELEMETRY);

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

        // USART1 on PB6/PB7: RX interrupt on; TX-empty interrupts while bytes wait.
        let serial = match dp
            .USART1
            .serial::<u8>((gpiob.pb6, gpiob.pb7), BAUD.bps(), &mut rcc)
        {
            Ok(s) => s,
            Err(_) => defmt::panic!("USART1 cannot run at {=u32} baud", BAUD),
        };
        let (uart_tx, mut uart_rx) = serial.split();
        uart_rx.listen();
        let (rx_in, rx_out) = cx.local.rx_queue.split();
        let (tx_in, tx_out) = cx.local.tx_queue.split();
        let (samples_in, samples_out) = cx.local.sample_queue.split();
        let task = CommandTask::new(handler, store, rx_out, tx_in, samples_out);

        pwm.listen(Event::Update);
        let status = servo.status(Err(Inactive::Disarmed));
        (
            Shared { servo, status },
            Local {
                pwm,
                samples_in,
                uart_tx,
                uart_rx,
                rx_in,
                tx_out,
                task,
            },
        )
    }

    /// The servo tick: TIM1's update (20 kHz), a step on every second one. Highest priority;
    /// runs the loop, takes telemetry samples.
    #[task(binds = TIM1_UP_TIM10, priority = 3, local = [pwm, samples_in, tap: TelemetryTap = TelemetryTap::new(), odd: bool = false, ticks: u32 = 0], shared = [servo, status])]
    fn servo_tick(mut cx: servo_tick::Context) {
        let l = cx.local;
        l.pwm.clear_flags(Flag::Update);
        *l.odd = !*l.odd;
        if !*l.odd {
            return;
        }
        // At the ceiling of `servo` and `status`: these locks mask nothing.
        cx.shared.servo.lock(|servo| {
            let report = servo.tick_timed(DWT::cycle_count).copied();
            if let Some(sample) = l.tap.after_tick(&TELEMETRY, servo, &report) {
                if link::offer(l.samples_in, &TELEMETRY, sample) {
                    WAKE.set();
                }
            }
            cx.shared.status.lock(|s| *s = servo.status(report));
        });
        if WAKE.is_set() {
            // Also recovers a wake-up lost while the command task was returning.
            let _ = command::spawn();
        }
        *l.ticks = l.ticks.wrapping_add(1);
        if *l.ticks % RATE_HZ == 0 {
            let _ = status_report::spawn();
        }
    }

    /// USART1: moves bytes between the UART and the queues until neither has any to move; TX
    /// interrupts are on while bytes wait to be sent.
    #[task(binds = USART1, priority = 2, local = [uart_tx, uart_rx, rx_in, tx_out])]
    fn uart(cx: uart::Context) {
        let l = cx.local;
        let (mut received, mut sent) = (false, false);
        loop {
            if l.uart_rx.is_rx_not_empty() {
                match _embedded_hal_serial_nb_Read::read(l.uart_rx) {
                    Ok(byte) if l.rx_in.enqueue(byte).is_ok() => {}
                    // A full queue, or overrun / framing / noise: the frame's CRC or COBS
                    // check drops what the byte belonged to.
                    _ => {
                        RX_LOST.fetch_add(1, Ordering::Relaxed);
                    }
                }
                received = true;
            } else if l.uart_tx.is_tx_empty() && l.tx_out.ready() {
                if let Some(b) = l.tx_out.dequeue() {
                    let _ = _embedded_hal_serial_nb_Write::write(l.uart_tx, b);
                    sent = true;
                }
            } else {
                break;
            }
        }
        if l.tx_out.ready() {
            l.uart_tx.listen();
        } else {
            l.uart_tx.unlisten();
        }
        if received || sent {
            WAKE.set();
            let _ = command::spawn();
        }
    }

    /// The command task: frames in, replies and telemetry out, flash (saves and loads only
    /// while disarmed: an erase stalls the flash for 1–2 s); below the UART and the tick.
    #[task(priority = 1, local = [task], shared = [servo])]
    async fn command(cx: command::Context) {
        let mut servo = Locked(cx.shared.servo);
        loop {
            WAKE.take();
            let progress = cx.local.task.run(&mut servo, &TELEMETRY);
            if progress.queued > 0 {
                rtic::pend(Interrupt::USART1);
            }
            if !WAKE.is_set() {
                break;
            }
        }
    }

    /// Once a second: the status line, from the tick's snapshot.
    #[task(priority = 1, shared = [status])]
    async fn status_report(mut cx: status_report::Context) {
        let s = cx.shared.status.lock(|s| *s);
        defmt::info!(
            "{} step last {=u32} max {=u32} cycles (deadline {=u32}); dropped {=u32} faults {=u32}; \
             telemetry overflows {=u32}, bytes lost {=u32}",
            s.state,
            s.timer.last,
            s.timer.max,
            DEADLINE_CYCLES,
            s.counters.dropped_frames,
            s.counters.faults,
            TELEMETRY.overflows(),
            RX_LOST.load(Ordering::Relaxed)
        );
        if let State::Faulted(f) = s.state {
            // Cleared by the host (`servoctl clear-fault`), then armed again (`servoctl arm`).
            defmt::warn!("fault {=u16:#x} latched: {}", f.code(), f);
        }
    }
}
