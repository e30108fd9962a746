//! Where the image lives on the STM32F405 (1 MB flash: sectors 0–3 of 16 KB, 4 of 64 KB,
//! 5–11 of 128 KB).
//!
//! The region is the last two sectors, 10 and 11 (0x080C_0000 – 0x080F_FFFF): the map
//! needs two erase pages (one is always free, so that no save ever erases the only copy),
//! `stm32f4xx-hal`'s `NorFlash` erases in 128 KB units, and keeping the region at the top
//! leaves the program's flash one contiguous block from 0x0800_0000, so the board's
//! `memory.x` only shrinks `FLASH` to 768 K. A saved item takes about 146 bytes with its
//! overhead (measured: 2,000 saves erased each of four 1 KB pages 71 times), so ~900 fill a
//! sector; the two sectors alternate, so each is erased once per ~1,800 saves (10,000 erase
//! cycles guaranteed: ~18 million saves).
//!
//! Flash programming stalls every fetch from flash on this single-bank part (a sector
//! erase takes 1–2 s), which is why the handler saves and loads only while disarmed.

use core::ops::Range;

/// Start of the flash in the address map.
pub const FLASH_BASE: u32 = 0x0800_0000;
/// The flash's size.
pub const FLASH_SIZE: u32 = 1024 * 1024;
/// The region's erase page (the HAL's `NorFlash::ERASE_SIZE`).
pub const SECTOR_SIZE: u32 = 128 * 1024;
/// The region as offsets from [`FLASH_BASE`] (what `stm32f4xx-hal`'s `NorFlash` takes).
pub const STM32F405_REGION: Range<u32> = (FLASH_SIZE - 2 * SECTOR_SIZE)..FLASH_SIZE;
/// The program's flash must end here (`memory.x`: `FLASH : ORIGIN = 0x08000000, LENGTH = 768K`).
pub const PROGRAM_FLASH_END: u32 = FLASH_BASE + STM32F405_REGION.start;
