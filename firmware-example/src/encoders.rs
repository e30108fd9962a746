//! The three joint encoders as the servo loop reads them, in embedded-hal's error pattern:
//! an implementation picks its own [`ErrorType::Error`], and the loop acts on its
//! [`Error::kind`] (hold the sample, count it, latch `EncoderLost`) whatever the driver.

use crate::as5047::{self, As5047};
use crate::fault::SampleError;
use controller_core::Joint;
use embedded_hal::spi::{self, SpiDevice};

/// An encoder error the loop can classify.
pub trait Error: core::fmt::Debug {
    /// What kind of sample failure this is.
    fn kind(&self) -> SampleError;
}

impl Error for SampleError {
    fn kind(&self) -> SampleError {
        *self
    }
}

impl<E: spi::Error> Error for as5047::Error<E> {
    fn kind(&self) -> SampleError {
        match self {
            as5047::Error::Communication(c) => SampleError::Communication(c.kind().into()),
            as5047::Error::Parity => SampleError::Parity,
            as5047::Error::Sensor(f) => SampleError::Sensor(*f),
        }
    }
}

/// The error type of an [`Encoders`] implementation.
pub trait ErrorType {
    /// What a failed read returns.
    type Error: Error;
}

/// The three joint encoders. Implemented for a tuple of three [`As5047`] (each may sit on a
/// different SPI device type, e.g. one chip-select pin type each).
pub trait Encoders: ErrorType {
    /// Reads `joint`'s angle, rad.
    fn read(&mut self, joint: Joint) -> Result<f32, Self::Error>;
    /// Sets `joint`'s zero offset so that it reads `angle` now; `false` if it has no good
    /// sample yet or `angle` is not finite.
    fn home(&mut self, joint: Joint, angle: f32) -> bool;
    /// The first joint whose mounting configuration is invalid.
    fn check_config(&self) -> Result<(), Joint>;
}

/// One AS5047P's SPI error reduced to its kind, so three devices of different types share
/// one error type.
pub type As5047Error = as5047::Error<spi::ErrorKind>;

fn reduce<E: spi::Error>(e: as5047::Error<E>) -> As5047Error {
    match e {
        as5047::Error::Communication(c) => as5047::Error::Communication(c.kind()),
        as5047::Error::Parity => as5047::Error::Parity,
        as5047::Error::Sensor(f) => as5047::Error::Sensor(f),
    }
}

impl<A: SpiDevice<u8>, B: SpiDevice<u8>, C: SpiDevice<u8>> ErrorType for (As5047<A>, As5047<B>, As5047<C>) {
    type Error = As5047Error;
}

impl<A: SpiDevice<u8>, B: SpiDevice<u8>, C: SpiDevice<u8>> Encoders for (As5047<A>, As5047<B>, As5047<C>) {
    fn read(&mut self, joint: Joint) -> Result<f32, As5047Error> {
        match joint {
            Joint::First => self.0.read_angle().map_err(reduce),
            Joint::Second => self.1.read_angle().map_err(reduce),
            Joint::Third => self.2.read_angle().map_err(reduce),
        }
    }

    fn home(&mut self, joint: Joint, angle: f32) -> bool {
        match joint {
            Joint::First => self.0.home(angle),
            Joint::Second => self.1.home(angle),
            Joint::Third => self.2.home(angle),
        }
    }

    fn check_config(&self) -> Result<(), Joint> {
        let valid = [self.0.config(), self.1.config(), self.2.config()].map(|c| c.is_valid());
        match Joint::ALL.into_iter().zip(valid).find(|(_, ok)| !ok) {
            Some((joint, _)) => Err(joint),
            None => Ok(()),
        }
    }
}
