//! A simulated rig: the arm (`controller_core::plant`, the one plant host-sim and the tests
//! run) and fake AS5047P encoders, PWM outputs and pins that the real servo-loop code drives.
//! Used by the host hardware-in-the-loop tests (plant in f64), the QEMU binary (plant in f32
//! on the target) and the bench firmware. Test doubles only: behind the `sim` feature, so a
//! board build does not compile them.

use crate::as5047::{answer_frame, with_even_parity, ANGLECOM, COUNTS_PER_TURN, ERRFL};
use crate::motor::{Motor, MotorConfig};
use controller_core::plant::{angles, joint_state, velocities, JointState, Plant};
use controller_core::Real;
use core::convert::Infallible;
use embedded_hal::digital::{ErrorType as PinErrorType, OutputPin};
use embedded_hal::pwm::{ErrorType as PwmErrorType, SetDutyCycle};
use embedded_hal::spi::{self, ErrorType as SpiErrorType, Operation, SpiDevice};
use nalgebra::Vector3;

/// The error of the fake SPI bus (injected on purpose).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SimSpiError;

impl spi::Error for SimSpiError {
    fn kind(&self) -> spi::ErrorKind {
        spi::ErrorKind::Other
    }
}

/// Faults to inject into the next frames of a [`SimEncoder`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Injection {
    /// Flip one bit of this many angle answers (bad parity).
    pub bad_parity: u32,
    /// Raise the error flag on this many angle answers.
    pub error_flag: u32,
    /// Fail this many transactions at the bus level.
    pub spi_errors: u32,
    /// Add [`Self::corrupt_offset`] counts to this many angle answers: a wrong angle in a
    /// frame with valid parity and no error flag (a glitch the driver cannot see).
    pub corrupt: u32,
    /// The counts a corrupt answer is off by.
    pub corrupt_offset: i16,
    /// While set, every angle answer repeats the count of the moment it was set, noise
    /// still added (valid frames, frozen angle: a magnet slipped on its shaft).
    pub stuck: bool,
    /// While set, every angle answer repeats the last one bit for bit, noise included (a
    /// sensor whose output stopped updating: a stuck register, a DMA that stopped).
    pub frozen: bool,
}

/// A fake AS5047P: answers each command in the next frame with the quantised angle of a
/// shaft whose angle the simulation sets, plus optional uniform noise of a few counts.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SimEncoder {
    shaft: f32,
    next_answer: u16,
    error_register: u16,
    /// Faults to inject.
    pub inject: Injection,
    /// Frames clocked.
    pub frames: u32,
    /// Each angle answer is off by a uniform integer in −n..=n counts (0: none).
    pub noise_counts: u16,
    noise_state: u32,
    stuck_at: Option<u16>,
    /// The count of the last angle answer.
    last_counts: Option<u16>,
}

impl SimEncoder {
    /// A sensor at shaft angle 0.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds uniform noise of ±`counts` to every angle answer, from a generator seeded with
    /// `seed` (the same seed gives the same noise).
    pub fn with_noise(mut self, counts: u16, seed: u32) -> Self {
        self.noise_counts = counts;
        self.noise_state = seed;
        self
    }

    /// The next noise sample, −n..=n counts (xorshift32).
    fn noise(&mut self) -> i32 {
        if self.noise_counts == 0 {
            return 0;
        }
        let mut x = if self.noise_state == 0 {
            0x9E37_79B9
        } else {
            self.noise_state
        };
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.noise_state = x;
        let span = 2 * u32::from(self.noise_counts) + 1;
        (x % span) as i32 - i32::from(self.noise_counts)
    }

    /// The count an angle answer carries now: quantised angle, noise, injected corruption;
    /// the last one again while frozen.
    fn answer_counts(&mut self) -> u16 {
        if let (true, Some(c)) = (self.inject.frozen, self.last_counts) {
            return c;
        }
        let c = self.fresh_counts();
        self.last_counts = Some(c);
        c
    }

    fn fresh_counts(&mut self) -> u16 {
        let true_counts = match (self.inject.stuck, self.stuck_at) {
            (true, Some(c)) => c,
            (true, None) => {
                let c = self.counts();
                self.stuck_at = Some(c);
                c
            }
            (false, _) => {
                self.stuck_at = None;
                self.counts()
            }
        };
        let mut c = i32::from(true_counts) + self.noise();
        if self.inject.corrupt > 0 {
            self.inject.corrupt -= 1;
            c += i32::from(self.inject.corrupt_offset);
        }
        c.rem_euclid(COUNTS_PER_TURN) as u16
    }

    /// Sets the shaft angle (rad, any value; the sensor sees it modulo one turn).
    pub fn set_shaft_angle(&mut self, angle: f32) {
        self.shaft = angle;
    }

    /// The 14-bit count the sensor would report now.
    pub fn counts(&self) -> u16 {
        let turns = self.shaft / core::f32::consts::TAU;
        let frac = turns - nalgebra::ComplexField::floor(turns);
        ((frac * COUNTS_PER_TURN as f32) as i32).rem_euclid(COUNTS_PER_TURN) as u16
    }

    fn clock(&mut self, command: u16) -> u16 {
        self.frames = self.frames.wrapping_add(1);
        let out = self.next_answer;
        let address = command & 0x3FFF;
        let parity_ok = command.count_ones() % 2 == 0;
        self.next_answer = if !parity_ok {
            self.error_register |= 1 << 2; // PARERR
            answer_frame(0, true)
        } else if address == ANGLECOM {
            let flag = self.inject.error_flag > 0;
            if flag {
                self.inject.error_flag -= 1;
                self.error_register |= 1 << 1; // INVCOMM as a stand-in
            }
            let counts = self.answer_counts();
            let mut answer = answer_frame(counts, flag);
            if self.inject.bad_parity > 0 {
                self.inject.bad_parity -= 1;
                answer ^= 1;
            }
            answer
        } else if address == ERRFL {
            let e = self.error_register;
            self.error_register = 0;
            answer_frame(e, false)
        } else {
            with_even_parity(0)
        };
        out
    }
}

impl SpiErrorType for SimEncoder {
    type Error = SimSpiError;
}

impl SpiDevice<u8> for SimEncoder {
    fn transaction(&mut self, operations: &mut [Operation<'_, u8>]) -> Result<(), SimSpiError> {
        if self.inject.spi_errors > 0 {
            self.inject.spi_errors -= 1;
            return Err(SimSpiError);
        }
        for op in operations {
            match op {
                Operation::TransferInPlace([hi, lo]) => {
                    let answer = self.clock(u16::from_be_bytes([*hi, *lo]));
                    [*hi, *lo] = answer.to_be_bytes();
                }
                _ => return Err(SimSpiError),
            }
        }
        Ok(())
    }
}

/// A fake PWM channel that remembers its compare value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SimPwm {
    /// Full-scale compare value.
    pub max: u16,
    /// The compare value written last.
    pub duty: u16,
}

impl SimPwm {
    /// A channel with full scale `max` (e.g. 4200 for 168 MHz / 2 / 20 kHz centre-aligned).
    pub fn new(max: u16) -> Self {
        Self { max, duty: 0 }
    }
}

impl PwmErrorType for SimPwm {
    type Error = Infallible;
}

impl SetDutyCycle for SimPwm {
    fn max_duty_cycle(&self) -> u16 {
        self.max
    }

    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Infallible> {
        self.duty = duty.min(self.max);
        Ok(())
    }
}

/// A fake push-pull output.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SimPin {
    /// The level written last.
    pub high: bool,
}

impl PinErrorType for SimPin {
    type Error = Infallible;
}

impl OutputPin for SimPin {
    fn set_low(&mut self) -> Result<(), Infallible> {
        self.high = false;
        Ok(())
    }

    fn set_high(&mut self) -> Result<(), Infallible> {
        self.high = true;
        Ok(())
    }
}

/// A simulated joint drive.
pub type SimMotor = Motor<SimPwm, SimPin, SimPin>;

/// The bridge voltage a [`SimMotor`]'s outputs apply, V (0 when disabled).
pub fn bridge_voltage(motor: &mut SimMotor) -> f32 {
    let cfg = *motor.config();
    let (dir, en) = motor.pins_mut();
    let (dir, en) = (dir.high, en.high);
    let pwm = *motor.pwm_mut();
    if !en || pwm.max == 0 {
        return 0.0;
    }
    let v = f32::from(pwm.duty) / f32::from(pwm.max) * cfg.bus_voltage;
    if dir {
        v
    } else {
        -v
    }
}

/// Joint torque of a resistive motor with back-EMF at bridge voltage `volts` and joint
/// velocity `velocity`: i = (u − k_e N θ̇)/R, τ = k_t N i (inductance neglected: its time
/// constant is far below the servo period for the motors this example assumes).
pub fn joint_torque<T: Real>(cfg: &MotorConfig, volts: T, velocity: T) -> T {
    let ktn = T::lit(f64::from(cfg.torque_constant * cfg.gear_ratio));
    let dir = T::lit(f64::from(cfg.direction));
    let r = T::lit(f64::from(cfg.winding_resistance));
    let current = (volts - ktn * dir * velocity) / r;
    ktn * dir * current
}

/// The three simulated encoders as the servo loop holds them.
pub type SimEncoders = (
    crate::As5047<SimEncoder>,
    crate::As5047<SimEncoder>,
    crate::As5047<SimEncoder>,
);
/// The three simulated drives as the servo loop holds them.
pub type SimMotors = (SimMotor, SimMotor, SimMotor);

/// Fake encoders with the rig's mounting; each shaft starts at an arbitrary angle
/// (`shaft_offsets`, rad) that homing must take out.
pub fn sim_encoders(config: crate::EncoderConfig) -> SimEncoders {
    let e = || crate::As5047::new(SimEncoder::new(), config);
    (e(), e(), e())
}

/// Fake drives with PWM full scale `pwm_max`.
pub fn sim_motors(config: MotorConfig, pwm_max: u16) -> SimMotors {
    let m = || Motor::new(SimPwm::new(pwm_max), SimPin::default(), SimPin::default(), config);
    (m(), m(), m())
}

/// The physical world between two servo ticks, for a servo loop over the simulated
/// hardware: the plant, its state and clock, and where each encoder's magnet sits relative to
/// the joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rig<T: Real> {
    /// The arm and the faults of its world.
    pub plant: Plant<T>,
    /// [θ, θ̇] now.
    pub state: JointState<T>,
    /// Servo periods simulated so far (the world's time is `ticks` · dt).
    pub ticks: u32,
    /// Shaft angle at joint angle 0, per encoder, rad (unknown to the firmware).
    pub shaft_offsets: [f32; 3],
    /// RK4 steps per servo period.
    pub substeps: u32,
    /// A holding brake (see [`Self::actuate_braked`]), if the rig has one: it holds once it
    /// has been commanded for this many periods in a row (its engage time).
    pub brake: Option<u32>,
    /// Periods the brake has been commanded in a row.
    pub brake_commanded: u32,
}

/// The shaft offsets of the host tests' rigs, rad: the encoders' zero is not the joint's, so
/// homing has something to take out.
pub const TEST_SHAFT_OFFSETS: [f32; 3] = [0.7, -2.1, 3.0];

impl Rig<f64> {
    /// The paper's arm at rest at `theta` (rad), with [`TEST_SHAFT_OFFSETS`] and one RK4 step
    /// per servo period: the rig of the host tests.
    pub fn paper_at(theta: [f32; 3]) -> Self {
        Self::at_rest(
            Plant::<f64>::paper(),
            Vector3::from(theta.map(f64::from)),
            TEST_SHAFT_OFFSETS,
            1,
        )
    }
}

impl<T: Real> Rig<T> {
    /// `plant` at rest at `theta`, at time 0.
    pub fn at_rest(plant: Plant<T>, theta: Vector3<T>, shaft_offsets: [f32; 3], substeps: u32) -> Self {
        Self {
            plant,
            state: joint_state(&theta, &Vector3::zeros()),
            ticks: 0,
            shaft_offsets,
            substeps,
            brake: None,
            brake_commanded: 0,
        }
    }

    /// `self` with a holding brake that grips `periods` servo periods after it is commanded.
    pub fn with_brake(mut self, periods: u32) -> Self {
        self.brake = Some(periods);
        self
    }

    /// The brake grips (it has been commanded for its engage time).
    pub fn braked(&self) -> bool {
        self.brake.is_some_and(|periods| self.brake_commanded > periods)
    }

    /// [`Self::actuate`] with the holding brake commanded (`engaged`) or released: once it
    /// grips it holds the arm still whatever the drives do (a perfect brake); released, it
    /// lets go at once. A rig without a brake ignores `engaged`.
    pub fn actuate_braked(&mut self, motors: &mut SimMotors, engaged: bool, dt: T) -> bool {
        self.brake_commanded = if engaged {
            self.brake_commanded.saturating_add(1)
        } else {
            0
        };
        if self.braked() {
            self.state = joint_state(&self.theta(), &Vector3::zeros());
            self.ticks = self.ticks.wrapping_add(1);
            return true;
        }
        self.actuate(motors, dt)
    }

    /// θ now, rad.
    pub fn theta(&self) -> Vector3<T> {
        angles(&self.state)
    }

    /// θ̇ now, rad/s.
    pub fn theta_dot(&self) -> Vector3<T> {
        velocities(&self.state)
    }

    /// Writes the shaft angles of the current joint angles into the fake encoders.
    pub fn sense(&self, encoders: &mut SimEncoders) {
        let q = self.theta();
        let shaft = |j: usize, e: &crate::As5047<SimEncoder>| {
            let c = e.config();
            let joint = q.get(j).copied().unwrap_or_else(T::zero);
            let off = self.shaft_offsets.get(j).copied().unwrap_or(0.0);
            (joint * T::lit(f64::from(c.gear_ratio * c.direction))).to_f64() as f32 + off
        };
        let a = shaft(0, &encoders.0);
        let b = shaft(1, &encoders.1);
        let c = shaft(2, &encoders.2);
        encoders.0.spi_mut().set_shaft_angle(a);
        encoders.1.spi_mut().set_shaft_angle(b);
        encoders.2.spi_mut().set_shaft_angle(c);
    }

    /// Advances the world by `dt` under the voltages the drives apply now (held over the
    /// period, as PWM holds them; the torque follows θ̇ through the back-EMF); `false` (state
    /// unchanged) if the plant refused.
    pub fn actuate(&mut self, motors: &mut SimMotors, dt: T) -> bool {
        let volts = [
            bridge_voltage(&mut motors.0),
            bridge_voltage(&mut motors.1),
            bridge_voltage(&mut motors.2),
        ]
        .map(|v| T::lit(f64::from(v)));
        let cfg = [*motors.0.config(), *motors.1.config(), *motors.2.config()];
        let [c0, c1, c2] = &cfg;
        let [v0, v1, v2] = volts;
        let t = T::lit(f64::from(self.ticks)) * dt;
        self.ticks = self.ticks.wrapping_add(1);
        let next = self.plant.advance(t, &self.state, dt, self.substeps, |y| {
            let w = velocities(y);
            Vector3::new(
                joint_torque(c0, v0, w.x),
                joint_torque(c1, v1, w.y),
                joint_torque(c2, v2, w.z),
            )
        });
        match next {
            Ok(y) => {
                self.state = y;
                true
            }
            Err(_) => false,
        }
    }
}
