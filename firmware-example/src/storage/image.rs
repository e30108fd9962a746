//! The saved image: settings and φ̂, versioned, tied to the arm it was saved for, and
//! checksummed.
//!
//! ```text
//! offset  bytes  field
//!      0      4  magic "ASC1"
//!      4      2  format version (u16 LE), 1
//!      6      2  length of the whole image incl. CRC (u16 LE)
//!      8      4  arm fingerprint (u32 LE, see `fingerprint`)
//!     12     48  φ̂: 12 × f32 bit patterns (u32 LE), β₁ … a₃
//!     60      n  settings (postcard)
//!   60+n      4  CRC-32C of bytes 0 .. 60+n (u32 LE)
//! ```

use crate::protocol::frame::checksum;
use crate::protocol::messages::{Parameters, Settings, StorageFailure};
use crate::servo::ServoConfig;

/// Identifies this firmware's images.
pub const MAGIC: [u8; 4] = *b"ASC1";
/// The layout above.
pub const FORMAT_VERSION: u16 = 1;
/// Bytes before the settings.
const HEADER_LEN: usize = 60;
/// The largest settings encoding (162 bytes, with a Fourier trajectory and a joint-limit
/// band) with room to spare. Only the buffer grows with it: the layout above, and so the
/// images saved before the Fourier trajectory existed, are unchanged (its variant is the
/// last, so the others keep their postcard numbers).
pub const MAX_SETTINGS: usize = 180;
/// The largest image.
pub const MAX_IMAGE: usize = HEADER_LEN + MAX_SETTINGS + 4;

/// What is saved: the settings and φ̂.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Image {
    /// Gains, torque limits, sub-task, trajectory.
    pub settings: Settings,
    /// φ̂.
    pub parameters: Parameters,
}

/// The fingerprint of the arm a build controls: CRC-32C of the bit patterns of l₁, l₂, l₃,
/// g and T_s. An image saved under another one is refused (another arm, or another rate).
pub fn fingerprint(config: &ServoConfig) -> u32 {
    let g = &config.controller.geometry;
    let mut bytes = [0u8; 20];
    let values = [
        g.link_lengths[0],
        g.link_lengths[1],
        g.link_lengths[2],
        g.gravity,
        config.controller.sample_period,
    ];
    for (chunk, v) in bytes.chunks_exact_mut(4).zip(values) {
        chunk.copy_from_slice(&v.to_bits().to_le_bytes());
    }
    checksum(&bytes)
}

fn put(out: &mut [u8], at: usize, bytes: &[u8]) -> Result<(), StorageFailure> {
    out.get_mut(at..at + bytes.len())
        .ok_or(StorageFailure::Full)?
        .copy_from_slice(bytes);
    Ok(())
}

fn get<const N: usize>(bytes: &[u8], at: usize) -> Option<[u8; N]> {
    bytes.get(at..at + N)?.try_into().ok()
}

impl Image {
    /// Writes the image for arm `arm` into `out` (≥ [`MAX_IMAGE`] bytes); its length.
    pub fn encode(&self, arm: u32, out: &mut [u8]) -> Result<usize, StorageFailure> {
        let settings_len = {
            let space = out
                .get_mut(HEADER_LEN..HEADER_LEN + MAX_SETTINGS)
                .ok_or(StorageFailure::Full)?;
            postcard::to_slice(&self.settings, space)
                .map_err(|_| StorageFailure::Full)?
                .len()
        };
        let signed = HEADER_LEN + settings_len;
        let total = signed + 4;
        put(out, 0, &MAGIC)?;
        put(out, 4, &FORMAT_VERSION.to_le_bytes())?;
        put(out, 6, &(total as u16).to_le_bytes())?;
        put(out, 8, &arm.to_le_bytes())?;
        for (i, p) in self.parameters.iter().enumerate() {
            put(out, 12 + 4 * i, &p.to_bits().to_le_bytes())?;
        }
        let crc = checksum(out.get(..signed).ok_or(StorageFailure::Full)?);
        put(out, signed, &crc.to_le_bytes())?;
        Ok(total)
    }

    /// Reads an image saved for arm `arm`: refused if it is not this firmware's (magic),
    /// of another version, corrupt (length, CRC), saved for another arm, or undecodable.
    pub fn decode(bytes: &[u8], arm: u32) -> Result<Self, StorageFailure> {
        if get::<4>(bytes, 0) != Some(MAGIC) {
            return Err(StorageFailure::Foreign);
        }
        let version = get::<2>(bytes, 4).map(u16::from_le_bytes);
        if version != Some(FORMAT_VERSION) {
            return Err(StorageFailure::Version {
                found: version.unwrap_or(0),
            });
        }
        let total = get::<2>(bytes, 6).map_or(0, |b| usize::from(u16::from_le_bytes(b)));
        if total != bytes.len() || total < HEADER_LEN + 4 {
            return Err(StorageFailure::Checksum);
        }
        let signed = total - 4;
        let crc = get::<4>(bytes, signed).map(u32::from_le_bytes);
        if crc != bytes.get(..signed).map(checksum) {
            return Err(StorageFailure::Checksum);
        }
        let found = get::<4>(bytes, 8).map_or(0, u32::from_le_bytes);
        if found != arm {
            return Err(StorageFailure::OtherArm { found });
        }
        let mut parameters = [0.0f32; controller_core::PARAMETER_COUNT];
        for (i, p) in parameters.iter_mut().enumerate() {
            let b = get::<4>(bytes, 12 + 4 * i).ok_or(StorageFailure::Checksum)?;
            *p = f32::from_bits(u32::from_le_bytes(b));
        }
        let settings_bytes = bytes.get(HEADER_LEN..signed).ok_or(StorageFailure::Checksum)?;
        let settings = match postcard::take_from_bytes::<Settings>(settings_bytes) {
            Ok((s, [])) => s,
            _ => return Err(StorageFailure::Malformed),
        };
        Ok(Self { settings, parameters })
    }
}
