//! A NOR flash in RAM, for tests and the emulator, that can lose power on purpose.
//!
//! It behaves as NOR flash does: erase sets whole pages to `0xFF`, a write can only clear
//! bits. With [`RamFlash::cut_after`] the power fails after that many units of work (one
//! byte programmed, or one page erase, is a unit): the unit in progress is torn (a byte
//! keeps only some of its new zero bits; an erase reaches half its range), and every
//! later operation fails until [`RamFlash::restore_power`].

use embedded_storage::nor_flash::{ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash};

/// Why a RAM flash operation failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RamFlashError {
    /// Outside the flash.
    OutOfBounds,
    /// Not on a page boundary (erase).
    NotAligned,
    /// The power is off (see [`RamFlash::cut_after`]).
    PowerLost,
}

impl NorFlashError for RamFlashError {
    fn kind(&self) -> NorFlashErrorKind {
        match self {
            RamFlashError::OutOfBounds => NorFlashErrorKind::OutOfBounds,
            RamFlashError::NotAligned => NorFlashErrorKind::NotAligned,
            RamFlashError::PowerLost => NorFlashErrorKind::Other,
        }
    }
}

/// NOR flash over the bytes `B`, pages of `PAGE` bytes, byte-wide writes (as the
/// STM32F4's flash interface with `stm32f4xx-hal`).
#[derive(Clone, Debug)]
pub struct RamFlash<B, const PAGE: usize> {
    bytes: B,
    budget: Option<u32>,
    dead: bool,
    /// Units of work done since creation (bytes programmed + pages erased).
    pub work: u32,
}

impl<B: AsRef<[u8]> + AsMut<[u8]>, const PAGE: usize> RamFlash<B, PAGE> {
    /// A flash over `bytes` as they are (use `0xFF` for an erased part).
    pub fn new(bytes: B) -> Self {
        Self {
            bytes,
            budget: None,
            dead: false,
            work: 0,
        }
    }

    /// The power fails after `units` more units of work.
    pub fn cut_after(&mut self, units: u32) {
        self.budget = Some(units);
    }

    /// Power back on, no cut planned.
    pub fn restore_power(&mut self) {
        self.budget = None;
        self.dead = false;
    }

    /// Whether a cut happened.
    pub fn power_lost(&self) -> bool {
        self.dead
    }

    /// The contents.
    pub fn bytes(&self) -> &[u8] {
        self.bytes.as_ref()
    }

    /// The contents, to corrupt them on purpose.
    pub fn bytes_mut(&mut self) -> &mut [u8] {
        self.bytes.as_mut()
    }

    /// Takes one unit of work; `false` if the power fails on it.
    fn spend(&mut self) -> bool {
        self.work = self.work.wrapping_add(1);
        match &mut self.budget {
            Some(0) => {
                self.dead = true;
                false
            }
            Some(n) => {
                *n -= 1;
                true
            }
            None => true,
        }
    }

    fn range(&self, offset: u32, len: usize) -> Result<core::ops::Range<usize>, RamFlashError> {
        let start = offset as usize;
        let end = start.checked_add(len).ok_or(RamFlashError::OutOfBounds)?;
        if end > self.bytes.as_ref().len() {
            return Err(RamFlashError::OutOfBounds);
        }
        Ok(start..end)
    }
}

impl<B, const PAGE: usize> ErrorType for RamFlash<B, PAGE> {
    type Error = RamFlashError;
}

impl<B: AsRef<[u8]> + AsMut<[u8]>, const PAGE: usize> ReadNorFlash for RamFlash<B, PAGE> {
    const READ_SIZE: usize = 1;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), RamFlashError> {
        if self.dead {
            return Err(RamFlashError::PowerLost);
        }
        let r = self.range(offset, bytes.len())?;
        bytes.copy_from_slice(self.bytes.as_ref().get(r).ok_or(RamFlashError::OutOfBounds)?);
        Ok(())
    }

    fn capacity(&self) -> usize {
        self.bytes.as_ref().len()
    }
}

impl<B: AsRef<[u8]> + AsMut<[u8]>, const PAGE: usize> NorFlash for RamFlash<B, PAGE> {
    const WRITE_SIZE: usize = 1;
    const ERASE_SIZE: usize = PAGE;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), RamFlashError> {
        if self.dead {
            return Err(RamFlashError::PowerLost);
        }
        if from % PAGE as u32 != 0 || to % PAGE as u32 != 0 || to < from {
            return Err(RamFlashError::NotAligned);
        }
        let r = self.range(from, (to - from) as usize)?;
        for page in r.step_by(PAGE.max(1)) {
            let alive = self.spend();
            let span = if alive { PAGE } else { PAGE / 2 };
            if let Some(p) = self.bytes.as_mut().get_mut(page..page + span) {
                p.fill(0xFF);
            }
            if !alive {
                return Err(RamFlashError::PowerLost);
            }
        }
        Ok(())
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), RamFlashError> {
        if self.dead {
            return Err(RamFlashError::PowerLost);
        }
        let r = self.range(offset, bytes.len())?;
        for (i, b) in r.zip(bytes) {
            let alive = self.spend();
            if let Some(cell) = self.bytes.as_mut().get_mut(i) {
                // A torn byte: only the low half of its new zero bits got programmed.
                *cell &= if alive { *b } else { *b | 0xF0 };
            }
            if !alive {
                return Err(RamFlashError::PowerLost);
            }
        }
        Ok(())
    }
}
