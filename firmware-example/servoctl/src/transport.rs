//! One byte stream to the board: a serial port or a TCP connection.

use std::io::{self, Read, Write};
use std::net::TcpStream;
use std::time::Duration;

/// A byte stream whose reads time out after a short while (returning `TimedOut` or
/// `WouldBlock`), so that the client can keep its own deadlines.
pub trait Stream: Read + Write + Send {}

impl<T: Read + Write + Send> Stream for T {}

/// How long one read waits for bytes.
pub const READ_SLICE: Duration = Duration::from_millis(5);

/// TCP to `addr` (the emulator, or a board behind a serial-to-TCP bridge).
pub fn tcp(addr: &str) -> io::Result<Box<dyn Stream>> {
    let s = TcpStream::connect(addr)?;
    s.set_read_timeout(Some(READ_SLICE))?;
    s.set_nodelay(true)?;
    Ok(Box::new(s))
}

/// The serial port `path` at `baud` (8N1).
pub fn serial(path: &str, baud: u32) -> io::Result<Box<dyn Stream>> {
    let port = serialport::new(path, baud)
        .timeout(READ_SLICE)
        .open()
        .map_err(io::Error::other)?;
    Ok(Box::new(port))
}
