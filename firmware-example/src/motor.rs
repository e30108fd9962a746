//! One joint's motor output: torque → current → duty on an `embedded_hal::pwm::SetDutyCycle`
//! with direction and enable `OutputPin`s (a sign–magnitude H-bridge driver).
//!
//! A brushed or single-axis-equivalent motor behind a gearbox: joint torque τ needs motor
//! current i = τ / (N k_t); the bridge must apply u = R i + k_e ω_m with the back-EMF
//! constant k_e = k_t (SI units) and ω_m = N θ̇, so the duty is u / V_bus. The current is
//! clamped to the drive's limit and the duty to the bridge's limit (bootstrap/dead time).

use embedded_hal::digital::OutputPin;
use embedded_hal::pwm::SetDutyCycle;

/// Electrical and mechanical constants of one joint's drive.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MotorConfig {
    /// k_t, motor torque per ampere, N·m/A (also the back-EMF constant, V·s/rad).
    pub torque_constant: f32,
    /// N, motor turns per joint turn.
    pub gear_ratio: f32,
    /// R, winding resistance (phase to phase), Ω.
    pub winding_resistance: f32,
    /// V_bus, V.
    pub bus_voltage: f32,
    /// |i| limit, A.
    pub current_limit: f32,
    /// |duty| limit, 0..=1.
    pub max_duty: f32,
    /// +1 or −1: the sign of the joint torque for a positive duty with direction high.
    pub direction: f32,
    /// Add k_e ω_m to the voltage (needs the velocity estimate).
    pub back_emf_compensation: bool,
}

impl MotorConfig {
    /// `true` if every constant is finite and positive, max_duty ≤ 1 and direction is ±1.
    pub fn is_valid(&self) -> bool {
        let pos = |v: f32| v.is_finite() && v > 0.0;
        pos(self.torque_constant)
            && pos(self.gear_ratio)
            && pos(self.winding_resistance)
            && pos(self.bus_voltage)
            && pos(self.current_limit)
            && pos(self.max_duty)
            && self.max_duty <= 1.0
            && (self.direction == 1.0 || self.direction == -1.0)
    }

    /// The joint torque at the current limit, N·m.
    pub fn max_joint_torque(&self) -> f32 {
        self.current_limit * self.torque_constant * self.gear_ratio
    }

    /// Signed duty (−max_duty..=max_duty) for joint torque `torque` (N·m) at joint velocity
    /// `velocity` (rad/s), with the current it asks for; `true` if a limit was hit.
    pub fn duty_for(&self, torque: f32, velocity: f32) -> (f32, f32, bool) {
        self.constants().duty_for(torque, velocity)
    }

    /// The constants of [`Self::duty_for`], folded once (no division per tick).
    pub fn constants(&self) -> DriveConstants {
        let ktn = self.torque_constant * self.gear_ratio;
        DriveConstants {
            amps_per_newton_metre: self.direction / ktn,
            current_limit: self.current_limit,
            duty_per_amp: self.winding_resistance / self.bus_voltage,
            duty_per_joint_speed: if self.back_emf_compensation {
                ktn * self.direction / self.bus_voltage
            } else {
                0.0
            },
            // At most 1, so that a duty never scales past the PWM's full scale.
            max_duty: if self.max_duty < 1.0 { self.max_duty } else { 1.0 },
        }
    }
}

/// [`MotorConfig`] folded for the per-tick conversion: duty = R/V_bus · i + k_e N/V_bus · θ̇
/// with i = clip(τ/(k_t N)).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct DriveConstants {
    /// direction / (k_t N), A per N·m.
    pub amps_per_newton_metre: f32,
    /// |i| limit, A.
    pub current_limit: f32,
    /// R / V_bus, per A.
    pub duty_per_amp: f32,
    /// k_e N · direction / V_bus (0 without back-EMF compensation), per rad/s.
    pub duty_per_joint_speed: f32,
    /// |duty| limit (≤ 1).
    pub max_duty: f32,
}

impl DriveConstants {
    /// See [`MotorConfig::duty_for`].
    #[inline(always)]
    pub fn duty_for(&self, torque: f32, velocity: f32) -> (f32, f32, bool) {
        let (duty, current, limited, _) = self.command(torque, velocity);
        (duty, current, limited)
    }

    /// Duty, current, whether a limit bound, and the joint torque that duty delivers by this
    /// model (N·m: `torque` itself unless a limit bound).
    #[inline(always)]
    fn command(&self, torque: f32, velocity: f32) -> (f32, f32, bool, f32) {
        let current = torque * self.amps_per_newton_metre;
        let duty = current * self.duty_per_amp + self.duty_per_joint_speed * velocity;
        // Within both limits (false for NaN): nothing to clip, the common case in two
        // compares.
        if current.abs() <= self.current_limit && duty.abs() <= self.max_duty {
            (duty, current, false, torque)
        } else {
            self.limited(current, velocity)
        }
    }

    /// [`Self::command`] when a limit binds or an input is NaN.
    #[cold]
    #[inline(never)]
    fn limited(&self, want: f32, velocity: f32) -> (f32, f32, bool, f32) {
        let current = clip(want, self.current_limit);
        let duty = clip(
            current * self.duty_per_amp + self.duty_per_joint_speed * velocity,
            self.max_duty,
        );
        // NaN in → zero out (`clip` passes NaN through; ±∞ torque is clipped to the limit).
        if !duty.is_nan() {
            (duty, current, true, self.torque_at(duty, velocity))
        } else {
            (0.0, 0.0, true, 0.0)
        }
    }

    /// The joint torque the drive gives at `duty` and joint velocity `velocity` by this model
    /// (what a limited command really delivers), N·m.
    pub fn torque_at(&self, duty: f32, velocity: f32) -> f32 {
        (duty - self.duty_per_joint_speed * velocity) / (self.duty_per_amp * self.amps_per_newton_metre)
    }
}

/// `v` limited to ±`limit` by compare and select: unlike `f32::clamp` it has no panic path
/// (clamp panics when its bounds are NaN or crossed), and it compiles to two compares.
#[inline]
fn clip(v: f32, limit: f32) -> f32 {
    if v > limit {
        limit
    } else if v < -limit {
        -limit
    } else {
        v
    }
}

/// Which output failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum MotorError<P, D, E> {
    /// Setting the duty failed.
    Pwm(P),
    /// Setting the direction pin failed.
    Direction(D),
    /// Setting the enable pin failed.
    Enable(E),
}

/// What was written on the last [`Motor::apply`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MotorCommand {
    /// The joint torque the drive delivers by its model, N·m: the torque asked for, or what
    /// a current or duty limit leaves of it (what the supervisor's observer is told).
    pub torque: f32,
    /// Signed duty, −1..=1.
    pub duty: f32,
    /// Commanded current, A.
    pub current: f32,
    /// The compare value written.
    pub compare: u16,
    /// A current or duty limit was hit.
    pub limited: bool,
}

/// One H-bridge: PWM magnitude, direction pin, enable pin.
#[derive(Debug)]
pub struct Motor<PWM, DIR, EN> {
    pwm: PWM,
    dir: DIR,
    en: EN,
    config: MotorConfig,
    constants: DriveConstants,
}

/// The error type of a [`Motor`] over these pins.
pub type MotorErrorOf<PWM, DIR, EN> = MotorError<
    <PWM as embedded_hal::pwm::ErrorType>::Error,
    <DIR as embedded_hal::digital::ErrorType>::Error,
    <EN as embedded_hal::digital::ErrorType>::Error,
>;

impl<PWM: SetDutyCycle, DIR: OutputPin, EN: OutputPin> Motor<PWM, DIR, EN> {
    /// Wraps the outputs; call [`Self::disable`] before anything else to reach a known state.
    pub fn new(pwm: PWM, dir: DIR, en: EN, config: MotorConfig) -> Self {
        Self {
            pwm,
            dir,
            en,
            constants: config.constants(),
            config,
        }
    }

    /// The drive's constants.
    pub fn config(&self) -> &MotorConfig {
        &self.config
    }

    /// The PWM output (for simulation and diagnostics).
    pub fn pwm_mut(&mut self) -> &mut PWM {
        &mut self.pwm
    }

    /// The direction and enable pins (for simulation and diagnostics).
    pub fn pins_mut(&mut self) -> (&mut DIR, &mut EN) {
        (&mut self.dir, &mut self.en)
    }

    /// Safe state: zero duty, driver disabled. Tries every write even if one fails and
    /// reports the first failure.
    pub fn disable(&mut self) -> Result<(), MotorErrorOf<PWM, DIR, EN>> {
        let duty = self.pwm.set_duty_cycle_fully_off().map_err(MotorError::Pwm);
        let en = self.en.set_low().map_err(MotorError::Enable);
        duty.and(en)
    }

    /// Zero duty, then the driver enabled.
    pub fn enable(&mut self) -> Result<(), MotorErrorOf<PWM, DIR, EN>> {
        self.pwm.set_duty_cycle_fully_off().map_err(MotorError::Pwm)?;
        self.en.set_high().map_err(MotorError::Enable)
    }

    /// Writes the duty for `torque` (N·m) at joint velocity `velocity` (rad/s).
    #[inline(always)]
    pub fn apply(&mut self, torque: f32, velocity: f32) -> Result<MotorCommand, MotorErrorOf<PWM, DIR, EN>> {
        let (duty, current, limited, torque) = self.constants.command(torque, velocity);
        let full = f32::from(self.pwm.max_duty_cycle());
        // |duty| ≤ 1 (NaN was zeroed), so |duty|·full + ½ rounds to at most full: no clamp,
        // and the cast cannot wrap.
        let compare = (duty.abs() * full + 0.5) as u32 as u16;
        if duty >= 0.0 {
            self.dir.set_high().map_err(MotorError::Direction)?;
        } else {
            self.dir.set_low().map_err(MotorError::Direction)?;
        }
        self.pwm.set_duty_cycle(compare).map_err(MotorError::Pwm)?;
        Ok(MotorCommand {
            torque,
            duty,
            current,
            compare,
            limited,
        })
    }
}
