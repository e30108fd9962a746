//! The three motor outputs as the servo loop drives them, in embedded-hal's error pattern:
//! an implementation picks its own [`ErrorType::Error`], and a failure names its joint
//! ([`JointError`]) and which output failed ([`Error::kind`]).

use crate::motor::{Motor, MotorCommand, MotorError};
use controller_core::Joint;
use embedded_hal::digital::{self, OutputPin};
use embedded_hal::pwm::{self, SetDutyCycle};
use nalgebra::Vector3;

/// Which output of a drive failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum OutputKind {
    /// The PWM duty.
    Pwm,
    /// The direction pin.
    Direction,
    /// The driver-enable pin.
    Enable,
    /// Anything else a drive reports (a current-loop drive's bus, say).
    Other,
    /// The holding brake's output.
    Brake,
}

/// A motor error the loop can classify.
pub trait Error: core::fmt::Debug {
    /// Which output failed.
    fn kind(&self) -> OutputKind;
}

impl Error for OutputKind {
    fn kind(&self) -> OutputKind {
        *self
    }
}

impl<P: core::fmt::Debug, D: core::fmt::Debug, E: core::fmt::Debug> Error for MotorError<P, D, E> {
    fn kind(&self) -> OutputKind {
        match self {
            MotorError::Pwm(_) => OutputKind::Pwm,
            MotorError::Direction(_) => OutputKind::Direction,
            MotorError::Enable(_) => OutputKind::Enable,
        }
    }
}

/// The error type of a [`Motors`] implementation.
pub trait ErrorType {
    /// What a failed write returns.
    type Error: Error;
}

/// A failure on one joint's drive.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct JointError<E> {
    /// The joint whose drive failed.
    pub joint: Joint,
    /// Its error.
    pub error: E,
}

/// The three motor outputs. Implemented for a tuple of three [`Motor`].
pub trait Motors: ErrorType {
    /// Writes the duty for each joint's torque (N·m) at its velocity (rad/s).
    fn apply(
        &mut self,
        torque: &Vector3<f32>,
        velocity: &Vector3<f32>,
    ) -> Result<[MotorCommand; 3], JointError<Self::Error>>;
    /// Zero duty and drivers enabled.
    fn enable(&mut self) -> Result<(), JointError<Self::Error>>;
    /// Safe state on every joint (all are tried); the first joint that failed.
    fn disable(&mut self) -> Result<(), JointError<Self::Error>>;
    /// The first joint whose drive configuration is invalid.
    fn check_config(&self) -> Result<(), Joint>;
    /// Engages (`true`) or releases the holding brake(s); drives without a brake have
    /// nothing to do (the default). The loop engages it with every safe state and releases
    /// it after enabling the drives.
    fn set_brake(&mut self, engaged: bool) -> Result<(), JointError<Self::Error>> {
        let _ = engaged;
        Ok(())
    }
}

/// A drive's HAL errors reduced to their kinds, so three drives of different pin and
/// channel types share one error type.
pub type DriveError = MotorError<pwm::ErrorKind, digital::ErrorKind, digital::ErrorKind>;

fn reduce<P: pwm::Error, D: digital::Error, E: digital::Error>(
    joint: Joint,
) -> impl Fn(MotorError<P, D, E>) -> JointError<DriveError> {
    move |e| JointError {
        joint,
        error: match e {
            MotorError::Pwm(p) => MotorError::Pwm(p.kind()),
            MotorError::Direction(d) => MotorError::Direction(d.kind()),
            MotorError::Enable(n) => MotorError::Enable(n.kind()),
        },
    }
}

impl<P1, D1, E1, P2, D2, E2, P3, D3, E3> ErrorType
    for (Motor<P1, D1, E1>, Motor<P2, D2, E2>, Motor<P3, D3, E3>)
where
    P1: SetDutyCycle,
    D1: OutputPin,
    E1: OutputPin,
    P2: SetDutyCycle,
    D2: OutputPin,
    E2: OutputPin,
    P3: SetDutyCycle,
    D3: OutputPin,
    E3: OutputPin,
{
    type Error = DriveError;
}

impl<P1, D1, E1, P2, D2, E2, P3, D3, E3> Motors for (Motor<P1, D1, E1>, Motor<P2, D2, E2>, Motor<P3, D3, E3>)
where
    P1: SetDutyCycle,
    D1: OutputPin,
    E1: OutputPin,
    P2: SetDutyCycle,
    D2: OutputPin,
    E2: OutputPin,
    P3: SetDutyCycle,
    D3: OutputPin,
    E3: OutputPin,
{
    fn apply(
        &mut self,
        torque: &Vector3<f32>,
        velocity: &Vector3<f32>,
    ) -> Result<[MotorCommand; 3], JointError<DriveError>> {
        let a = self.0.apply(torque.x, velocity.x).map_err(reduce(Joint::First))?;
        let b = self
            .1
            .apply(torque.y, velocity.y)
            .map_err(reduce(Joint::Second))?;
        let c = self.2.apply(torque.z, velocity.z).map_err(reduce(Joint::Third))?;
        Ok([a, b, c])
    }

    fn enable(&mut self) -> Result<(), JointError<DriveError>> {
        self.0.enable().map_err(reduce(Joint::First))?;
        self.1.enable().map_err(reduce(Joint::Second))?;
        self.2.enable().map_err(reduce(Joint::Third))
    }

    fn disable(&mut self) -> Result<(), JointError<DriveError>> {
        let a = self.0.disable().map_err(reduce(Joint::First));
        let b = self.1.disable().map_err(reduce(Joint::Second));
        let c = self.2.disable().map_err(reduce(Joint::Third));
        a.and(b).and(c)
    }

    fn check_config(&self) -> Result<(), Joint> {
        let valid = [self.0.config(), self.1.config(), self.2.config()].map(|c| c.is_valid());
        match Joint::ALL.into_iter().zip(valid).find(|(_, ok)| !ok) {
            Some((joint, _)) => Err(joint),
            None => Ok(()),
        }
    }
}

/// Motors with one holding brake for the arm on an `OutputPin`, driven fail-safe: the pin
/// **high releases** the brake (powers its coil), low engages it, so a reset, a cut supply or
/// a pin left floating low holds the arm. (For a brake per joint, implement [`Motors`] with
/// your own [`Motors::set_brake`].)
#[derive(Debug)]
pub struct WithBrake<M, B> {
    /// The drives.
    pub motors: M,
    /// The brake-release pin.
    pub brake: B,
}

/// A drive's error or the brake pin's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BrakedError<E> {
    /// A drive failed.
    Drive(E),
    /// The brake pin failed (`embedded_hal::digital::ErrorKind` has no kind but `Other`).
    Brake,
}

impl<E: Error> Error for BrakedError<E> {
    fn kind(&self) -> OutputKind {
        match self {
            BrakedError::Drive(e) => e.kind(),
            BrakedError::Brake => OutputKind::Brake,
        }
    }
}

impl<M: Motors, B: OutputPin> ErrorType for WithBrake<M, B> {
    type Error = BrakedError<M::Error>;
}

fn drive<E>(e: JointError<E>) -> JointError<BrakedError<E>> {
    JointError {
        joint: e.joint,
        error: BrakedError::Drive(e.error),
    }
}

impl<M: Motors, B: OutputPin> Motors for WithBrake<M, B> {
    #[inline(always)]
    fn apply(
        &mut self,
        torque: &Vector3<f32>,
        velocity: &Vector3<f32>,
    ) -> Result<[MotorCommand; 3], JointError<Self::Error>> {
        self.motors.apply(torque, velocity).map_err(drive)
    }

    fn enable(&mut self) -> Result<(), JointError<Self::Error>> {
        self.motors.enable().map_err(drive)
    }

    fn disable(&mut self) -> Result<(), JointError<Self::Error>> {
        self.motors.disable().map_err(drive)
    }

    fn check_config(&self) -> Result<(), Joint> {
        self.motors.check_config()
    }

    fn set_brake(&mut self, engaged: bool) -> Result<(), JointError<Self::Error>> {
        let written = if engaged {
            self.brake.set_low()
        } else {
            self.brake.set_high()
        };
        written.map_err(|_| JointError {
            // One brake for the arm: reported on the first joint.
            joint: Joint::First,
            error: BrakedError::Brake,
        })
    }
}
