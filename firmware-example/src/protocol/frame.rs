//! Frames on the byte stream: `COBS(seq ‖ message ‖ crc) 0x00`, where `seq` is a u16
//! (little-endian), `message` a postcard-encoded [`super::Request`] or [`super::Uplink`],
//! and `crc` the CRC-32C (Castagnoli) of `seq ‖ message`, little-endian.

use serde::{Deserialize, Serialize};

/// Bytes of the sequence number.
pub const HEADER_LEN: usize = 2;
/// Bytes of the CRC.
pub const CRC_LEN: usize = 4;
/// Largest decoded request frame (header, message, CRC); the largest request, a Fourier
/// trajectory, needs 108.
pub const MAX_REQUEST_BODY: usize = 128;
/// Largest decoded uplink frame.
pub const MAX_UPLINK_BODY: usize = 256;
/// Largest request on the wire, delimiter excluded: a longer run of bytes is dropped as
/// oversized.
pub const MAX_REQUEST_WIRE: usize = cobs::max_encoding_length(MAX_REQUEST_BODY);
/// Largest uplink frame on the wire, delimiter included.
pub const MAX_UPLINK_FRAME: usize = cobs::max_encoding_length(MAX_UPLINK_BODY) + 1;
/// Largest request frame on the wire, delimiter included.
pub const MAX_REQUEST_FRAME: usize = MAX_REQUEST_WIRE + 1;

const CASTAGNOLI: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// CRC-32C of `bytes` (also the flash image's checksum).
pub fn checksum(bytes: &[u8]) -> u32 {
    CASTAGNOLI.checksum(bytes)
}

/// Why a frame was not taken as a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BadFrame {
    /// Invalid COBS (dropped).
    Cobs,
    /// More bytes than the largest frame before a delimiter (dropped).
    Oversized,
    /// Too short for the header and the CRC (dropped).
    Short,
    /// CRC mismatch (dropped).
    Crc,
    /// CRC good, message ends early (error reply).
    Truncated,
    /// CRC good, unknown message number (error reply).
    Unknown(u8),
    /// CRC good, a field does not decode or bytes follow the message (error reply).
    Malformed,
}

/// The message did not fit the buffers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TooLarge;

/// Encodes `message` under `seq` into `out` (delimiter included) using a `BODY`-byte scratch
/// buffer; returns the frame's length.
pub fn encode<T: Serialize, const BODY: usize>(
    seq: u16,
    message: &T,
    out: &mut [u8],
) -> Result<usize, TooLarge> {
    let mut body = [0u8; BODY];
    let message_len = postcard::to_slice(message, body.get_mut(HEADER_LEN..).ok_or(TooLarge)?)
        .map_err(|_| TooLarge)?
        .len();
    let signed = HEADER_LEN + message_len;
    body.get_mut(..HEADER_LEN)
        .ok_or(TooLarge)?
        .copy_from_slice(&seq.to_le_bytes());
    let crc = checksum(body.get(..signed).ok_or(TooLarge)?);
    body.get_mut(signed..signed + CRC_LEN)
        .ok_or(TooLarge)?
        .copy_from_slice(&crc.to_le_bytes());
    let n = cobs::try_encode(body.get(..signed + CRC_LEN).ok_or(TooLarge)?, out).map_err(|_| TooLarge)?;
    *out.get_mut(n).ok_or(TooLarge)? = 0;
    Ok(n + 1)
}

/// A decoded frame: its sequence number, its message bytes and its CRC.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Opened<'a> {
    /// The sequence number.
    pub seq: u16,
    /// The postcard message.
    pub message: &'a [u8],
    /// The CRC (identifies a repeated frame).
    pub crc: u32,
}

/// Checks a COBS-decoded frame's length and CRC.
pub fn open(body: &[u8]) -> Result<Opened<'_>, BadFrame> {
    if body.len() < HEADER_LEN + 1 + CRC_LEN {
        return Err(BadFrame::Short);
    }
    let (signed, crc) = body
        .split_at_checked(body.len() - CRC_LEN)
        .ok_or(BadFrame::Short)?;
    let crc = u32::from_le_bytes(crc.try_into().map_err(|_| BadFrame::Short)?);
    if checksum(signed) != crc {
        return Err(BadFrame::Crc);
    }
    let (seq, message) = signed.split_at_checked(HEADER_LEN).ok_or(BadFrame::Short)?;
    let seq = u16::from_le_bytes(seq.try_into().map_err(|_| BadFrame::Short)?);
    Ok(Opened { seq, message, crc })
}

/// Decodes a message of an enum with `kinds` variants; the whole of `message` must be used.
pub fn decode_message<'a, T: Deserialize<'a>>(message: &'a [u8], kinds: u8) -> Result<T, BadFrame> {
    // The variant index is postcard's first varint: one byte below 128.
    match message.first() {
        None => return Err(BadFrame::Truncated),
        Some(&k) if k >= kinds => return Err(BadFrame::Unknown(k)),
        Some(_) => {}
    }
    match postcard::take_from_bytes::<T>(message) {
        Ok((m, [])) => Ok(m),
        Ok(_) => Err(BadFrame::Malformed),
        Err(postcard::Error::DeserializeUnexpectedEnd) => Err(BadFrame::Truncated),
        Err(_) => Err(BadFrame::Malformed),
    }
}

/// Opens and decodes one COBS-decoded frame.
pub fn decode<'a, T: Deserialize<'a>>(body: &'a [u8], kinds: u8) -> Result<(u16, T), BadFrame> {
    let opened = open(body)?;
    Ok((opened.seq, decode_message(opened.message, kinds)?))
}

/// Splits a byte stream into frames, one byte at a time, in a fixed `N`-byte buffer (no
/// allocation): bytes up to each `0x00` are one frame; a frame longer than `N` is dropped
/// whole as [`BadFrame::Oversized`]; an empty frame (two delimiters in a row) is ignored,
/// so a sender may start with `0x00` to resynchronise.
#[derive(Clone, Debug)]
pub struct FrameDecoder<const N: usize> {
    buffer: [u8; N],
    len: usize,
    overflowed: bool,
}

impl<const N: usize> Default for FrameDecoder<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> FrameDecoder<N> {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            buffer: [0; N],
            len: 0,
            overflowed: false,
        }
    }

    /// Feeds one byte; at a delimiter, the COBS-decoded frame or why it was dropped.
    pub fn push(&mut self, byte: u8) -> Option<Result<&[u8], BadFrame>> {
        if byte != 0 {
            match self.buffer.get_mut(self.len) {
                Some(slot) if !self.overflowed => {
                    *slot = byte;
                    self.len += 1;
                }
                _ => self.overflowed = true,
            }
            return None;
        }
        let len = core::mem::take(&mut self.len);
        if core::mem::take(&mut self.overflowed) {
            return Some(Err(BadFrame::Oversized));
        }
        if len == 0 {
            return None;
        }
        let frame = self.buffer.get_mut(..len)?;
        match cobs::decode_in_place(frame) {
            Ok(n) => frame.get(..n).map(Ok),
            Err(_) => Some(Err(BadFrame::Cobs)),
        }
    }

    /// Bytes of the frame being received.
    pub fn pending(&self) -> usize {
        self.len
    }
}
