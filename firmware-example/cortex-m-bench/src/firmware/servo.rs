//! The firmware's servo loop (`firmware_example::ServoLoop`) over in-memory hardware: an SPI
//! device that answers every frame with a preset AS5047P frame (what a DMA'd SPI register
//! read would give), a PWM that only stores its duty, and the simulated rig's `SimPin`. So one measured tick
//! is the firmware's own work: three encoder reads through the real driver (parity, turn
//! counting, gear), three velocity observers, the trajectory sample, `Controller::step`,
//! three motor outputs (current limit, back-EMF, duty) and the deadline bookkeeping.

use controller_core::stability::ActuationDelay;
use controller_core::Circle;
use core::convert::Infallible;
use core::f32::consts::TAU;
use cortex_m_bench::BenchState;
use embedded_hal::pwm::{ErrorType as PwmErrorType, SetDutyCycle};
use embedded_hal::spi::{ErrorType as SpiErrorType, Operation, SpiDevice};
use firmware_example::as5047::answer_frame;
use firmware_example::sim::SimPin;
use firmware_example::{board, As5047, Inactive, Motor, ServoLoop};

/// Servo rate of the measured loop (the QEMU closed loop's), Hz.
pub const RATE_HZ: f32 = 10_000.0;
/// Ticks run before the measured one, so the observers report the state's θ̇.
pub const WARM_UP_TICKS: u32 = 40;

/// An SPI device whose every transfer returns `answer`.
#[derive(Debug, Default)]
pub struct FrameSpi {
    /// The 16-bit frame clocked out on the next transfers.
    pub answer: u16,
}

impl SpiErrorType for FrameSpi {
    type Error = Infallible;
}

impl SpiDevice<u8> for FrameSpi {
    fn transaction(&mut self, operations: &mut [Operation<'_, u8>]) -> Result<(), Infallible> {
        let bytes = self.answer.to_be_bytes();
        for op in operations {
            let buf: &mut [u8] = match op {
                Operation::TransferInPlace(b) | Operation::Read(b) => b,
                Operation::Transfer(r, _) => r,
                Operation::Write(_) | Operation::DelayNs(_) => continue,
            };
            for (d, s) in buf.iter_mut().zip(bytes) {
                *d = s;
            }
        }
        Ok(())
    }
}

/// A PWM channel that stores its duty.
#[derive(Debug, Default)]
pub struct StorePwm {
    /// The last duty written.
    pub duty: u16,
}

impl PwmErrorType for StorePwm {
    type Error = Infallible;
}

impl SetDutyCycle for StorePwm {
    fn max_duty_cycle(&self) -> u16 {
        board::PWM_MAX
    }

    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Infallible> {
        self.duty = duty;
        Ok(())
    }
}

type Enc = As5047<FrameSpi>;
type Drive = Motor<StorePwm, SimPin, SimPin>;
/// The measured servo loop.
pub type Servo = board::Servo<(Enc, Enc, Enc), (Drive, Drive, Drive), Circle<f32>>;
/// What one tick returns.
pub type TickResult = Result<(), Inactive>;

/// Shaft angle of each encoder when its joint is at the homing angle, rad (arbitrary).
const SHAFT_AT_HOME: [f32; 3] = [0.7, 2.1, 4.0];

/// The answer frame of a shaft at `shaft` rad.
fn frame_at(shaft: f32) -> u16 {
    let turns = shaft / TAU;
    let frac = turns - (turns as i32) as f32;
    let frac = if frac < 0.0 { frac + 1.0 } else { frac };
    answer_frame(((frac * 16384.0) as u16) & 0x3FFF, false)
}

fn set_shafts(s: &mut Servo, state: &BenchState, elapsed: f32) {
    let g = board::GEAR_RATIO;
    let shaft = |j: usize| {
        let w = state.theta_dot.get(j).copied().unwrap_or(0.0) as f32;
        SHAFT_AT_HOME.get(j).copied().unwrap_or(0.0) + g * w * elapsed
    };
    let e = s.encoders_mut();
    e.0.spi_mut().answer = frame_at(shaft(0));
    e.1.spi_mut().answer = frame_at(shaft(1));
    e.2.spi_mut().answer = frame_at(shaft(2));
}

/// A servo loop homed at `state`'s θ, run for [`WARM_UP_TICKS`] with the joints moving at
/// its θ̇, and its encoders set for the next (measured) tick; with the board's supervisor or
/// without. (The scripted joints move whatever the torque, which the residual would call a
/// collision: the measured tick falls in the supervisor's arming time, where the residual is
/// computed, filtered and compared on every tick as later, only its debounce does not count.)
pub fn prepared(state: &BenchState, supervised: bool) -> Result<Servo, &'static str> {
    let mut config = board::servo_config(RATE_HZ, u32::MAX, ActuationDelay::None);
    // The benchmark states start far from the circle (state 4 by design): measure the
    // tick, not the tracking-error fault.
    config.max_task_error = 10.0;
    if !supervised {
        config.supervision = None;
    }
    let enc = || As5047::new(FrameSpi::default(), board::encoder());
    let drive = || {
        Motor::new(
            StorePwm::default(),
            SimPin::default(),
            SimPin::default(),
            board::motor(),
        )
    };
    let mut s: Servo = ServoLoop::new(
        config,
        board::adaptation(),
        board::null_space(),
        Circle::paper(),
        (enc(), enc(), enc()),
        (drive(), drive(), drive()),
    )
    .map_err(|_| "servo configuration refused")?;
    set_shafts(&mut s, state, 0.0);
    s.arm(Some(state.theta.map(|v| v as f32)))
        .map_err(|_| "the servo loop refused to arm")?;
    let dt = 1.0 / RATE_HZ;
    for k in 1..=WARM_UP_TICKS {
        set_shafts(&mut s, state, k as f32 * dt);
        if let Err(e) = s.tick() {
            cortex_m_semihosting::hprintln!("warm-up tick {}: {:?}", k, e);
            return Err("a warm-up tick of the servo loop failed");
        }
    }
    set_shafts(&mut s, state, (WARM_UP_TICKS + 1) as f32 * dt);
    Ok(s)
}

/// The counter the loop's deadline check reads (SysTick as an up-counter; the deadline is
/// off, so a wrap cannot trip it).
pub fn now() -> u32 {
    const SYST_CVR: *const u32 = 0xE000_E018 as *const u32;
    // SAFETY: a read of SysTick's current-value register.
    0x00FF_FFFF - unsafe { SYST_CVR.read_volatile() }
}
