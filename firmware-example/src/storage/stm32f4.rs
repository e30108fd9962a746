//! The STM32F4's flash as one blocking `NorFlash` for [`super::FlashStore`]:
//! `stm32f4xx-hal` reads through `LockedFlash` but erases and programs only through the
//! `UnlockedFlash` guard it lends; this wrapper unlocks for each erase or write and locks
//! again when it returns (the guard's drop), so the flash is never left unlocked between
//! saves. It also refuses any erase or write outside its region (the two store sectors,
//! [`super::layout::STM32F405_REGION`]), so no bug in a caller can erase the program.

use core::ops::Range;
use embedded_storage::nor_flash::{ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash};
use stm32f4xx_hal::flash::{Error as HalError, FlashExt, LockedFlash};

/// Why a flash operation failed.
#[derive(Clone, Copy, Debug)]
pub enum FlashError {
    /// Outside the flash (read) or outside the store's region (erase, write).
    OutOfBounds,
    /// An erase not on 128 KB sector boundaries.
    NotAligned,
    /// The flash interface reported an error (programming, write protection, operation).
    Controller(HalError),
}

impl NorFlashError for FlashError {
    fn kind(&self) -> NorFlashErrorKind {
        match self {
            FlashError::OutOfBounds => NorFlashErrorKind::OutOfBounds,
            FlashError::NotAligned => NorFlashErrorKind::NotAligned,
            FlashError::Controller(e) => e.kind(),
        }
    }
}

/// The on-chip flash, writable only in `region` (offsets from the flash's base).
pub struct Stm32f4Flash {
    flash: LockedFlash,
    region: Range<u32>,
}

impl Stm32f4Flash {
    /// Erases and writes are allowed in `region` only (whole 128 KB sectors).
    pub fn new(flash: LockedFlash, region: Range<u32>) -> Self {
        Self { flash, region }
    }

    fn inside(&self, from: u32, len: usize) -> Result<(), FlashError> {
        let end = u32::try_from(len)
            .ok()
            .and_then(|n| from.checked_add(n))
            .ok_or(FlashError::OutOfBounds)?;
        if from < self.region.start || end > self.region.end {
            return Err(FlashError::OutOfBounds);
        }
        Ok(())
    }
}

impl ErrorType for Stm32f4Flash {
    type Error = FlashError;
}

impl ReadNorFlash for Stm32f4Flash {
    const READ_SIZE: usize = 1;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), FlashError> {
        let start = offset as usize;
        let end = start.checked_add(bytes.len()).ok_or(FlashError::OutOfBounds)?;
        let source = self.flash.read().get(start..end).ok_or(FlashError::OutOfBounds)?;
        bytes.copy_from_slice(source);
        Ok(())
    }

    fn capacity(&self) -> usize {
        self.flash.len()
    }
}

impl NorFlash for Stm32f4Flash {
    const WRITE_SIZE: usize = 1;
    /// The HAL's: sectors 5–11 are 128 KB, and the region holds only those.
    const ERASE_SIZE: usize = 128 * 1024;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), FlashError> {
        let size = Self::ERASE_SIZE as u32;
        if from % size != 0 || to % size != 0 || to < from {
            return Err(FlashError::NotAligned);
        }
        self.inside(from, (to - from) as usize)?;
        let mut unlocked = self.flash.unlocked();
        NorFlash::erase(&mut unlocked, from, to).map_err(FlashError::Controller)
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), FlashError> {
        self.inside(offset, bytes.len())?;
        let mut unlocked = self.flash.unlocked();
        NorFlash::write(&mut unlocked, offset, bytes).map_err(FlashError::Controller)
    }
}
