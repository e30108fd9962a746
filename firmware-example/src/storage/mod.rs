//! Settings and φ̂ in flash, through the `embedded-storage` NOR flash traits, with
//! `sequential-storage`'s map (append-only items with CRCs, pages used in turn: wear
//! levelling, and a save cut by a power loss leaves the previous value readable).
//!
//! | module | what |
//! |---|---|
//! | [`image`] | the saved bytes: magic, version, arm fingerprint, φ̂, settings, CRC-32C |
//! | [`ram`] | a NOR flash in RAM that can lose power on purpose (tests, emulator) |
//! | [`layout`] | where the region sits on the STM32F405 |
//! | `stm32f4` | (MCU builds) the STM32F4's flash as a `NorFlash` that unlocks per call |
//!
//! [`FlashStore`] works on any blocking `embedded_storage::nor_flash::NorFlash` (the
//! STM32F4 HAL's flash is one); `sequential-storage` is async, and is driven here to
//! completion by [`block_on`], which returns at once over a blocking flash.

pub mod image;
pub mod layout;
pub mod ram;
#[cfg(all(feature = "rt", target_os = "none"))]
pub mod stm32f4;

pub use image::{fingerprint, Image, MAX_IMAGE};

use crate::protocol::messages::StorageFailure;
use core::future::Future;
use core::ops::Range;
use core::pin::pin;
use core::task::{Context, Poll, Waker};
use sequential_storage::cache::{Cache, Uncached};
use sequential_storage::map::{MapConfig, MapStorage};

/// Where the command handler saves and loads (a trait, so that an application may keep
/// its images elsewhere).
pub trait ParameterStore {
    /// Saves `image`; the previous one stays readable until this one is complete.
    fn save(&mut self, image: &Image) -> Result<(), StorageFailure>;
    /// The last image saved, or why there is none to use.
    fn load(&mut self) -> Result<Image, StorageFailure>;
}

/// No cache: every operation reads the state from flash (a save or load is rare).
type Uncache = Cache<Uncached, Uncached, Uncached, u8>;

/// The map key of the image.
const KEY: u8 = 1;
/// sequential-storage's work buffer: key, value and padding.
const BUFFER: usize = MAX_IMAGE + 16;
/// Polls before [`block_on`] gives up on a future that never completes.
const MAX_POLLS: u32 = 1 << 20;

/// Runs `future` to completion by polling it; `None` if it is still pending after
/// 2²⁰ polls (over a blocking flash every future completes on its first poll).
pub fn block_on<F: Future>(future: F) -> Option<F::Output> {
    let mut future = pin!(future);
    let mut cx = Context::from_waker(Waker::noop());
    for _ in 0..MAX_POLLS {
        if let Poll::Ready(v) = future.as_mut().poll(&mut cx) {
            return Some(v);
        }
    }
    None
}

/// A blocking NOR flash seen through the async traits `sequential-storage` uses.
#[derive(Debug)]
pub struct Blocking<F>(pub F);

impl<F: embedded_storage::nor_flash::ErrorType> embedded_storage_async::nor_flash::ErrorType for Blocking<F> {
    type Error = F::Error;
}

impl<F: embedded_storage::nor_flash::ReadNorFlash> embedded_storage_async::nor_flash::ReadNorFlash
    for Blocking<F>
{
    const READ_SIZE: usize = F::READ_SIZE;

    async fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
        self.0.read(offset, bytes)
    }

    fn capacity(&self) -> usize {
        self.0.capacity()
    }
}

impl<F: embedded_storage::nor_flash::NorFlash> embedded_storage_async::nor_flash::NorFlash for Blocking<F> {
    const WRITE_SIZE: usize = F::WRITE_SIZE;
    const ERASE_SIZE: usize = F::ERASE_SIZE;

    async fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
        self.0.erase(from, to)
    }

    async fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
        self.0.write(offset, bytes)
    }
}

/// Why a [`FlashStore`] cannot use a region.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RegionError {
    /// The region must start and end on erase-page boundaries and span at least two pages
    /// (one is always kept free, so that a save never erases the only copy).
    Layout,
}

/// The image in a region of a NOR flash, tied to the arm fingerprint `arm`.
#[derive(Debug)]
pub struct FlashStore<F> {
    flash: F,
    range: Range<u32>,
    arm: u32,
}

fn failure<E>(e: sequential_storage::Error<E>) -> StorageFailure {
    match e {
        sequential_storage::Error::FullStorage => StorageFailure::Full,
        _ => StorageFailure::Flash,
    }
}

impl<F: embedded_storage::nor_flash::NorFlash> FlashStore<F> {
    /// A store in `range` of `flash` for images of arm `arm` ([`fingerprint`]).
    pub fn new(flash: F, range: Range<u32>, arm: u32) -> Result<Self, RegionError> {
        MapConfig::<Blocking<F>>::try_new(range.clone()).map_err(|_| RegionError::Layout)?;
        Ok(Self { flash, range, arm })
    }

    /// The flash (e.g. to inspect or corrupt it in a test).
    pub fn flash_mut(&mut self) -> &mut F {
        &mut self.flash
    }

    /// Gives the flash back.
    pub fn into_flash(self) -> F {
        self.flash
    }

    fn map(&mut self) -> Option<MapStorage<u8, Blocking<&mut F>, Uncache>> {
        let config = MapConfig::try_new(self.range.clone()).ok()?;
        Some(MapStorage::new(
            Blocking(&mut self.flash),
            config,
            Cache::new_uncached(),
        ))
    }

    /// Whether every byte of the region reads erased (`0xFF`).
    pub fn blank(&mut self) -> Result<bool, StorageFailure> {
        let mut chunk = [0u8; 64];
        let mut at = self.range.start;
        while at < self.range.end {
            let n = ((self.range.end - at) as usize).min(chunk.len());
            let part = chunk.get_mut(..n).ok_or(StorageFailure::Flash)?;
            self.flash.read(at, part).map_err(|_| StorageFailure::Flash)?;
            if part.iter().any(|b| *b != 0xFF) {
                return Ok(false);
            }
            at += n as u32;
        }
        Ok(true)
    }

    /// Erases the whole region.
    pub fn erase(&mut self) -> Result<(), StorageFailure> {
        let mut map = self.map().ok_or(StorageFailure::Flash)?;
        block_on(map.erase_all())
            .ok_or(StorageFailure::Flash)?
            .map_err(failure)
    }
}

impl<F: embedded_storage::nor_flash::NorFlash> ParameterStore for FlashStore<F> {
    fn save(&mut self, image: &Image) -> Result<(), StorageFailure> {
        let mut bytes = [0u8; MAX_IMAGE];
        let n = image.encode(self.arm, &mut bytes)?;
        let value = bytes.get(..n).ok_or(StorageFailure::Full)?;
        let mut buffer = [0u8; BUFFER];
        let mut map = self.map().ok_or(StorageFailure::Flash)?;
        match block_on(map.store_item(&mut buffer, &KEY, &value)).ok_or(StorageFailure::Flash)? {
            Ok(()) => Ok(()),
            // A region sequential-storage cannot repair (a foreign image, say) is erased
            // and written afresh: it held nothing this firmware could load.
            Err(sequential_storage::Error::Corrupted { .. }) => {
                block_on(map.erase_all())
                    .ok_or(StorageFailure::Flash)?
                    .map_err(failure)?;
                block_on(map.store_item(&mut buffer, &KEY, &value))
                    .ok_or(StorageFailure::Flash)?
                    .map_err(failure)
            }
            Err(e) => Err(failure(e)),
        }
    }

    fn load(&mut self) -> Result<Image, StorageFailure> {
        let arm = self.arm;
        // sequential-storage repairs (erases) pages it cannot read and then finds nothing:
        // whether the region was blank before tells "nothing saved" from "foreign data".
        let blank = self.blank()?;
        let mut buffer = [0u8; BUFFER];
        let mut map = self.map().ok_or(StorageFailure::Flash)?;
        match block_on(map.fetch_item::<&[u8]>(&mut buffer, &KEY)).ok_or(StorageFailure::Flash)? {
            Ok(Some(bytes)) => Image::decode(bytes, arm),
            Ok(None) if blank => Err(StorageFailure::Empty),
            Ok(None) => Err(StorageFailure::Foreign),
            Err(e) => Err(failure(e)),
        }
    }
}
