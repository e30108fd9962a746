//! The encoder driver and the motor outputs against embedded-hal-mock: the exact SPI
//! frames (including bad parity, the error flag and SPI errors) and PWM/pin writes.

use core::f32::consts::TAU;
use embedded_hal::spi::{ErrorKind, ErrorType, Operation, SpiDevice};
use embedded_hal_mock::eh1::digital::{Mock as PinMock, State, Transaction as Pin};
use embedded_hal_mock::eh1::pwm::{Mock as PwmMock, Transaction as Pwm};
use embedded_hal_mock::eh1::spi::{Mock as SpiMock, Transaction as Spi};
use embedded_hal_mock::eh1::MockError;
use firmware_example::as5047::{answer_frame, read_command, wrap_counts, Error, ANGLECOM, ERRFL, NOP};
use firmware_example::motor::MotorError;
use firmware_example::{As5047, EncoderConfig, Motor, MotorConfig, ReadMode};

/// One frame in its own chip-select cycle.
fn frame(command: u16, answer: u16) -> [Spi<u8>; 3] {
    [
        Spi::transaction_start(),
        Spi::transfer_in_place(command.to_be_bytes().to_vec(), answer.to_be_bytes().to_vec()),
        Spi::transaction_end(),
    ]
}

/// A fresh-mode sample: READ ANGLECOM (answer ignored), then NOP carrying `answer`.
fn sample(answer: u16) -> Vec<Spi<u8>> {
    let mut v = frame(read_command(ANGLECOM), answer_frame(0, false)).to_vec();
    v.extend(frame(read_command(NOP), answer));
    v
}

fn direct() -> EncoderConfig {
    EncoderConfig {
        gear_ratio: 1.0,
        direction: 1.0,
        zero_offset: 0.0,
        mode: ReadMode::Fresh,
    }
}

fn counts_to_rad(c: f32) -> f32 {
    c * TAU / 16384.0
}

#[test]
fn command_frames_carry_even_parity() {
    assert_eq!(read_command(ANGLECOM), 0xFFFF);
    assert_eq!(read_command(ERRFL), 0x4001);
    assert_eq!(read_command(NOP), 0xC000);
    assert_eq!(answer_frame(0x1234, false), 0x9234); // five ones: parity bit set
    assert_eq!(answer_frame(0, true) & 0x4000, 0x4000);
    assert_eq!(wrap_counts(100, 16_300), 184);
    assert_eq!(wrap_counts(16_300, 100), -184);
}

#[test]
fn reads_an_angle_and_counts_turns() {
    let mut expect = sample(answer_frame(16_000, false));
    expect.extend(sample(answer_frame(300, false))); // crossed zero going up: +684 counts
    expect.extend(sample(answer_frame(16_200, false))); // and back down: −484
    let mut spi = SpiMock::new(&expect);
    let mut enc = As5047::new(spi.clone(), direct());
    let a = enc.read_angle().unwrap();
    assert!((a - counts_to_rad(16_000.0)).abs() < 1e-6);
    let b = enc.read_angle().unwrap();
    assert_eq!(enc.total_counts(), 16_684);
    assert!((b - counts_to_rad(16_684.0)).abs() < 1e-5);
    enc.read_angle().unwrap();
    assert_eq!(enc.total_counts(), 16_200);
    spi.done();
}

#[test]
fn applies_gear_ratio_direction_and_homing() {
    let mut expect = sample(answer_frame(4096, false));
    expect.extend(sample(answer_frame(8192, false)));
    let mut spi = SpiMock::new(&expect);
    let config = EncoderConfig {
        gear_ratio: 50.0,
        direction: -1.0,
        zero_offset: 0.0,
        mode: ReadMode::Fresh,
    };
    let mut enc = As5047::new(spi.clone(), config);
    enc.read_angle().unwrap();
    assert!(enc.home(0.5));
    assert!((enc.angle() - 0.5).abs() < 1e-6);
    // A quarter motor turn further: −(π/2)/50 at the joint.
    let a = enc.read_angle().unwrap();
    assert!(
        (a - (0.5 - core::f32::consts::FRAC_PI_2 / 50.0)).abs() < 1e-6,
        "{a}"
    );
    spi.done();
}

#[test]
fn bad_parity_is_rejected_and_the_last_good_angle_kept() {
    let good = answer_frame(1000, false);
    let mut expect = sample(good);
    expect.extend(sample(good ^ 0x0001)); // one flipped bit: odd parity
    let mut spi = SpiMock::new(&expect);
    let mut enc = As5047::new(spi.clone(), direct());
    let a = enc.read_angle().unwrap();
    assert_eq!(enc.read_angle(), Err(Error::Parity));
    assert_eq!(enc.angle(), a);
    spi.done();
}

#[test]
fn error_flag_reads_and_clears_errfl() {
    let mut expect = sample(answer_frame(1000, true));
    // The driver clears the flag at once: READ ERRFL, then NOP clocks out its value.
    expect.extend(frame(read_command(ERRFL), answer_frame(0, false)));
    expect.extend(frame(read_command(NOP), answer_frame(0x0004, false)));
    expect.extend(sample(answer_frame(1001, false)));
    let mut spi = SpiMock::new(&expect);
    let mut enc = As5047::new(spi.clone(), direct());
    assert_eq!(enc.read_angle(), Err(Error::Sensor(0x0004)));
    assert_eq!(enc.last_error_flags(), 0x0004);
    assert!((enc.read_angle().unwrap() - counts_to_rad(1001.0)).abs() < 1e-6);
    spi.done();
}

/// Fails the `fail_at`-th transaction (0-based) with `ErrorKind::Overrun`, else defers to
/// the mock (embedded-hal-mock's SPI mock has no error injection).
struct FailingSpi {
    inner: SpiMock<u8>,
    count: usize,
    fail_at: usize,
}

impl ErrorType for FailingSpi {
    type Error = ErrorKind;
}

impl SpiDevice<u8> for FailingSpi {
    fn transaction(&mut self, ops: &mut [Operation<'_, u8>]) -> Result<(), ErrorKind> {
        let n = self.count;
        self.count += 1;
        if n == self.fail_at {
            Err(ErrorKind::Overrun)
        } else {
            self.inner.transaction(ops)
        }
    }
}

#[test]
fn spi_errors_are_reported_with_their_kind() {
    let mut expect = sample(answer_frame(2000, false));
    // Transaction 2 (the next sample's READ ANGLECOM) fails; transaction 3 is a new sample.
    expect.extend(sample(answer_frame(2001, false)));
    let mut spi = SpiMock::new(&expect);
    let mut enc = As5047::new(
        FailingSpi {
            inner: spi.clone(),
            count: 0,
            fail_at: 2,
        },
        direct(),
    );
    enc.read_angle().unwrap();
    let e = enc.read_angle().unwrap_err();
    assert_eq!(e, Error::Communication(ErrorKind::Overrun));
    assert_eq!(e.spi_kind(), Some(ErrorKind::Overrun));
    assert!((enc.angle() - counts_to_rad(2000.0)).abs() < 1e-6);
    assert!((enc.read_angle().unwrap() - counts_to_rad(2001.0)).abs() < 1e-6);
    spi.done();
}

#[test]
fn pipelined_mode_primes_once_then_reads_one_frame_per_sample() {
    let cmd = read_command(ANGLECOM);
    let mut expect = frame(cmd, 0).to_vec(); // priming: answer to whatever came before
    expect.extend(frame(cmd, answer_frame(500, false)));
    expect.extend(frame(cmd, answer_frame(510, false)));
    expect.extend(frame(cmd, answer_frame(520, false) ^ 0x0100)); // bad parity: re-prime
    expect.extend(frame(cmd, answer_frame(0, false)));
    expect.extend(frame(cmd, answer_frame(530, false)));
    let mut spi = SpiMock::new(&expect);
    let mut config = direct();
    config.mode = ReadMode::Pipelined;
    let mut enc = As5047::new(spi.clone(), config);
    enc.read_angle().unwrap();
    assert_eq!(enc.total_counts(), 500);
    enc.read_angle().unwrap();
    assert_eq!(enc.total_counts(), 510);
    assert_eq!(enc.read_angle(), Err(Error::Parity));
    enc.read_angle().unwrap();
    assert_eq!(enc.total_counts(), 530);
    spi.done();
}

fn motor_config() -> MotorConfig {
    MotorConfig {
        torque_constant: 0.1,
        gear_ratio: 30.0,
        winding_resistance: 0.5,
        bus_voltage: 24.0,
        current_limit: 30.0,
        max_duty: 0.95,
        direction: 1.0,
        back_emf_compensation: false,
    }
}

#[test]
fn torque_becomes_current_then_duty_with_direction() {
    // 6 N·m / (0.1 N·m/A · 30) = 2 A; 2 A · 0.5 Ω = 1 V; 1/24 of full scale 1000 → 42.
    let pwm_expect = [
        Pwm::max_duty_cycle(1000),
        Pwm::set_duty_cycle(42),
        Pwm::max_duty_cycle(1000),
        Pwm::set_duty_cycle(42),
    ];
    let dir_expect = [Pin::set(State::High), Pin::set(State::Low)];
    let (mut pwm, mut dir, mut en) = (
        PwmMock::new(&pwm_expect),
        PinMock::new(&dir_expect),
        PinMock::new(&[]),
    );
    let mut m = Motor::new(pwm.clone(), dir.clone(), en.clone(), motor_config());
    let c = m.apply(6.0, 0.0).unwrap();
    assert!((c.current - 2.0).abs() < 1e-6 && !c.limited && c.compare == 42);
    let c = m.apply(-6.0, 0.0).unwrap();
    assert!(c.duty < 0.0 && c.compare == 42);
    pwm.done();
    dir.done();
    en.done();
}

#[test]
fn back_emf_is_compensated_and_limits_clamp() {
    let mut cfg = motor_config();
    cfg.back_emf_compensation = true;
    // 1 rad/s at the joint = 30 rad/s at the motor: 3 V of back-EMF on top of 1 V.
    let (duty, current, limited) = cfg.duty_for(6.0, 1.0);
    assert!((duty - 4.0 / 24.0).abs() < 1e-6 && (current - 2.0).abs() < 1e-6 && !limited);
    // 200 N·m asks 66.7 A: clamped to 30 A (90 N·m), duty 15 V / 24 V.
    let (duty, current, limited) = cfg.duty_for(200.0, 0.0);
    assert!((current - 30.0).abs() < 1e-5 && (duty - 15.0 / 24.0).abs() < 1e-6 && limited);
    // The duty limit binds at high speed.
    let (duty, _, limited) = cfg.duty_for(80.0, 10.0);
    assert!((duty - 0.95).abs() < 1e-6 && limited);
    assert_eq!(cfg.duty_for(f32::NAN, 0.0), (0.0, 0.0, true));
    assert!((cfg.max_joint_torque() - 90.0).abs() < 1e-4);
}

#[test]
fn enable_and_disable_write_the_safe_state() {
    let pwm_expect = [Pwm::set_duty_cycle(0), Pwm::set_duty_cycle(0)];
    let en_expect = [Pin::set(State::High), Pin::set(State::Low)];
    let (mut pwm, mut dir, mut en) = (
        PwmMock::new(&pwm_expect),
        PinMock::new(&[]),
        PinMock::new(&en_expect),
    );
    let mut m = Motor::new(pwm.clone(), dir.clone(), en.clone(), motor_config());
    m.enable().unwrap();
    m.disable().unwrap();
    pwm.done();
    dir.done();
    en.done();
}

#[test]
fn output_errors_are_reported_and_disable_still_tries_every_write() {
    let io = MockError::Io(std::io::ErrorKind::NotConnected);
    let pwm_expect = [
        Pwm::max_duty_cycle(1000),
        Pwm::set_duty_cycle(42).with_error(io.clone()),
        Pwm::set_duty_cycle(0).with_error(io.clone()),
    ];
    let dir_expect = [Pin::set(State::High)];
    let en_expect = [Pin::set(State::Low)];
    let (mut pwm, mut dir, mut en) = (
        PwmMock::new(&pwm_expect),
        PinMock::new(&dir_expect),
        PinMock::new(&en_expect),
    );
    let mut m = Motor::new(pwm.clone(), dir.clone(), en.clone(), motor_config());
    assert!(matches!(m.apply(6.0, 0.0), Err(MotorError::Pwm(_))));
    // The PWM write fails, yet the enable pin is still pulled low.
    assert!(matches!(m.disable(), Err(MotorError::Pwm(_))));
    pwm.done();
    dir.done();
    en.done();
}
