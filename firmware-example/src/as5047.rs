//! AS5047P-style 14-bit magnetic encoder over `embedded_hal::spi::SpiDevice`.
//!
//! Frames are 16 bits, MSB first, one frame per chip-select cycle. A command frame is
//! `parity(15) | read(14) | address(13:0)`; an answer frame is `parity(15) | error flag(14) |
//! data(13:0)`; both use even parity over all 16 bits. The answer to a command arrives in
//! the *next* frame, which [`ReadMode`] deals with. A set error flag is cleared by reading
//! the ERRFL register, which the driver does at once.

use embedded_hal::spi::{self, SpiDevice};

/// Counts per revolution of a 14-bit encoder.
pub const COUNTS_PER_TURN: i32 = 1 << 14;
/// Address of ANGLECOM (angle with dynamic angle-error compensation).
pub const ANGLECOM: u16 = 0x3FFF;
/// Address of ERRFL (error flags; reading clears them).
pub const ERRFL: u16 = 0x0001;
/// Address 0, read as a no-operation to clock out the previous command's answer.
pub const NOP: u16 = 0x0000;

const DATA_MASK: u16 = 0x3FFF;
const READ_BIT: u16 = 1 << 14;
const ERROR_FLAG: u16 = 1 << 14;

/// A 16-bit frame with bit 15 set so that the frame has even parity.
pub const fn with_even_parity(frame: u16) -> u16 {
    let low = frame & 0x7FFF;
    if low.count_ones() % 2 == 1 {
        low | 0x8000
    } else {
        low
    }
}

/// The command frame that reads register `address`.
pub const fn read_command(address: u16) -> u16 {
    with_even_parity(READ_BIT | (address & DATA_MASK))
}

/// An answer frame carrying `data` (for simulated sensors and tests: feature `sim`).
#[cfg(any(test, feature = "sim"))]
pub const fn answer_frame(data: u16, error_flag: bool) -> u16 {
    let flag = if error_flag { ERROR_FLAG } else { 0 };
    with_even_parity(flag | (data & DATA_MASK))
}

/// Why a sample was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Error<E> {
    /// The SPI transfer failed.
    Communication(E),
    /// The answer frame has odd parity.
    Parity,
    /// The sensor set its error flag; the ERRFL value read to clear it (0 if that read failed).
    Sensor(u16),
}

impl<E: spi::Error> Error<E> {
    /// The SPI error kind, for the SPI case.
    pub fn spi_kind(&self) -> Option<spi::ErrorKind> {
        match self {
            Error::Communication(e) => Some(e.kind()),
            _ => None,
        }
    }
}

impl<E: core::fmt::Debug> core::fmt::Display for Error<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::Communication(e) => write!(f, "SPI error: {e:?}"),
            Error::Parity => f.write_str("encoder frame with bad parity"),
            Error::Sensor(flags) => write!(f, "encoder error flag set (ERRFL = {flags:#06x})"),
        }
    }
}

impl<E: core::fmt::Debug> core::error::Error for Error<E> {}

/// How a sample is read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ReadMode {
    /// Two frames per sample (READ ANGLECOM, then NOP): the angle is as fresh as one frame.
    #[default]
    Fresh,
    /// One READ ANGLECOM frame per sample; its answer is the angle read one sample earlier,
    /// so the measurement lags by one sample period (half the SPI traffic).
    Pipelined,
}

/// Mounting of one encoder: how its shaft relates to the joint.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct EncoderConfig {
    /// Encoder shaft turns per joint turn (1 for an output-side encoder), > 0.
    pub gear_ratio: f32,
    /// +1 or −1: the sign of the encoder count for a positive joint motion.
    pub direction: f32,
    /// Joint angle at encoder count 0 of the first turn, rad (set by homing).
    pub zero_offset: f32,
    /// How samples are read.
    pub mode: ReadMode,
}

impl EncoderConfig {
    /// A motor-side encoder behind a gearbox of `gear_ratio`, positive direction, no offset.
    pub fn motor_side(gear_ratio: f32) -> Self {
        Self {
            gear_ratio,
            direction: 1.0,
            zero_offset: 0.0,
            mode: ReadMode::Fresh,
        }
    }

    /// `true` if the ratio is finite and positive and the direction is ±1.
    pub fn is_valid(&self) -> bool {
        self.gear_ratio.is_finite()
            && self.gear_ratio > 0.0
            && (self.direction == 1.0 || self.direction == -1.0)
            && self.zero_offset.is_finite()
    }
}

/// One AS5047P on its own `SpiDevice` (chip select included), with turn counting.
#[derive(Debug)]
pub struct As5047<SPI> {
    spi: SPI,
    config: EncoderConfig,
    /// Count of the last good sample within its turn, 0..16383.
    last_raw: Option<u16>,
    /// Unwrapped count since the first good sample (first sample's raw count included).
    total_counts: i32,
    /// The last ERRFL value read.
    last_error_flags: u16,
    /// Pipelined mode: a READ ANGLECOM is outstanding, so the next answer is an angle.
    primed: bool,
    /// Joint radians per count: 2π/16384 · direction / gear ratio (folded once).
    radians_per_count: f32,
}

/// Joint radians per encoder count of a mounting.
fn radians_per_count(config: &EncoderConfig) -> f32 {
    core::f32::consts::TAU / COUNTS_PER_TURN as f32 * config.direction / config.gear_ratio
}

/// The signed difference `raw − prev` of two 14-bit counts, wrapped to −8192..=8191 (the
/// shortest way round, so turns are counted while the shaft moves < ½ turn per sample).
#[inline(always)]
pub fn wrap_counts(raw: u16, prev: u16) -> i32 {
    // The 14-bit difference sign-extended: one bit-field extract on an M4.
    const SHIFT: u32 = 32 - 14;
    ((i32::from(raw) - i32::from(prev)) << SHIFT) >> SHIFT
}

impl<SPI: SpiDevice<u8>> As5047<SPI> {
    /// Wraps `spi`; no transfer happens until the first [`Self::read_angle`].
    pub fn new(spi: SPI, config: EncoderConfig) -> Self {
        Self {
            spi,
            config,
            last_raw: None,
            total_counts: 0,
            last_error_flags: 0,
            primed: false,
            radians_per_count: radians_per_count(&config),
        }
    }

    /// The mounting configuration.
    pub fn config(&self) -> &EncoderConfig {
        &self.config
    }

    /// The SPI device (for simulation and diagnostics).
    pub fn spi_mut(&mut self) -> &mut SPI {
        &mut self.spi
    }

    /// Gives the SPI device back.
    pub fn release(self) -> SPI {
        self.spi
    }

    /// The last ERRFL value read after an error flag.
    pub fn last_error_flags(&self) -> u16 {
        self.last_error_flags
    }

    /// The unwrapped count (encoder counts since count 0 of the first sample's turn).
    pub fn total_counts(&self) -> i32 {
        self.total_counts
    }

    /// Sets the zero offset so that the current position reads `joint_angle` (homing at a
    /// known pose). Needs one good sample first.
    pub fn home(&mut self, joint_angle: f32) -> bool {
        if self.last_raw.is_none() || !joint_angle.is_finite() {
            return false;
        }
        self.config.zero_offset = 0.0;
        let now = self.angle();
        self.config.zero_offset = joint_angle - now;
        true
    }

    /// The joint angle of the last good sample, rad.
    pub fn angle(&self) -> f32 {
        self.total_counts as f32 * self.radians_per_count + self.config.zero_offset
    }

    /// One 16-bit frame in its own chip-select cycle; returns the answer clocked out.
    fn frame(&mut self, command: u16) -> Result<u16, Error<SPI::Error>> {
        let mut buf = command.to_be_bytes();
        self.spi
            .transfer_in_place(&mut buf)
            .map_err(Error::Communication)?;
        Ok(u16::from_be_bytes(buf))
    }

    /// Checks parity and the error flag of an answer frame; returns its 14 data bits.
    fn check(&mut self, answer: u16) -> Result<u16, Error<SPI::Error>> {
        if answer.count_ones() % 2 != 0 {
            return Err(Error::Parity);
        }
        if answer & ERROR_FLAG != 0 {
            // Reading ERRFL clears the flag; its answer comes with the following NOP.
            let flags = self
                .frame(read_command(ERRFL))
                .and_then(|_| self.frame(read_command(NOP)))
                .map(|f| f & DATA_MASK)
                .unwrap_or(0);
            self.last_error_flags = flags;
            return Err(Error::Sensor(flags));
        }
        Ok(answer & DATA_MASK)
    }

    fn read_raw(&mut self) -> Result<u16, Error<SPI::Error>> {
        let answer = match self.config.mode {
            ReadMode::Fresh => {
                self.frame(read_command(ANGLECOM))?;
                self.frame(read_command(NOP))?
            }
            ReadMode::Pipelined => {
                if !self.primed {
                    self.frame(read_command(ANGLECOM))?;
                }
                self.primed = true;
                self.frame(read_command(ANGLECOM))?
            }
        };
        self.check(answer)
    }

    /// Reads one sample and returns the joint angle in rad. On any error the previous
    /// good sample is kept (and [`Self::angle`] still returns it).
    pub fn read_angle(&mut self) -> Result<f32, Error<SPI::Error>> {
        let raw = self.read_raw();
        if raw.is_err() {
            // The pipeline's next answer is no longer an angle.
            self.primed = false;
        }
        let raw = raw?;
        match self.last_raw {
            Some(prev) => self.total_counts = self.total_counts.wrapping_add(wrap_counts(raw, prev)),
            None => self.total_counts = i32::from(raw),
        }
        self.last_raw = Some(raw);
        Ok(self.angle())
    }
}
