//! Requests and replies, with sequence numbers and retries; telemetry collected on the way.

use crate::transport::Stream;
use firmware_example::protocol::frame::{
    self, FrameDecoder, MAX_REQUEST_BODY, MAX_REQUEST_FRAME, MAX_UPLINK_FRAME,
};
use firmware_example::protocol::messages::{
    FrameError, Refusal, Request, Response, Telemetry, Uplink, UPLINK_KINDS,
};
use std::collections::VecDeque;
use std::fmt;
use std::io::{self, ErrorKind, Read};
use std::time::{Duration, Instant};

/// Telemetry frames kept while waiting for replies; older ones are dropped.
const TELEMETRY_QUEUE: usize = 100_000;

/// What went wrong with a request.
#[derive(Debug)]
pub enum ClientError {
    /// The link failed.
    Io(io::Error),
    /// No reply within the timeout, after every retry.
    Timeout,
    /// The board did not take the frame as a command.
    Frame(FrameError),
    /// The board refused the command (nothing changed).
    Refused(Refusal),
    /// A reply of another kind than the request asks for.
    Unexpected(Box<Response>),
}

impl fmt::Display for ClientError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ClientError::Io(e) => write!(f, "link: {e}"),
            ClientError::Timeout => write!(f, "no reply from the board"),
            ClientError::Frame(e) => write!(f, "the board rejected the frame: {e}"),
            ClientError::Refused(r) => write!(f, "refused: {r}"),
            ClientError::Unexpected(r) => write!(f, "unexpected reply: {r:?}"),
        }
    }
}

impl std::error::Error for ClientError {}

impl From<io::Error> for ClientError {
    fn from(e: io::Error) -> Self {
        ClientError::Io(e)
    }
}

/// Uplink frames that did not decode, and telemetry frames missing from the sequence.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClientCounters {
    /// Replies matched to requests.
    pub replies: u64,
    /// Requests sent again after a timeout.
    pub retries: u64,
    /// Telemetry frames received.
    pub telemetry: u64,
    /// Telemetry frames missing (gaps in their sequence numbers).
    pub telemetry_lost: u64,
    /// Uplink frames that failed COBS, CRC or decoding.
    pub bad_frames: u64,
    /// Replies to no request in flight (late replies after a retry).
    pub stray_replies: u64,
}

/// A connection to a board.
pub struct Client {
    stream: Box<dyn Stream>,
    decoder: Box<FrameDecoder<MAX_UPLINK_FRAME>>,
    seq: u16,
    telemetry: VecDeque<Telemetry>,
    last_telemetry_seq: Option<u16>,
    /// How long to wait for a reply before sending again.
    pub timeout: Duration,
    /// How many times a request is sent again.
    pub retries: u32,
    counters: ClientCounters,
}

impl Client {
    /// A client over `stream`; the first request is sent with sequence number 1.
    pub fn new(stream: Box<dyn Stream>) -> Self {
        Self {
            stream,
            decoder: Box::new(FrameDecoder::new()),
            seq: 0,
            telemetry: VecDeque::new(),
            last_telemetry_seq: None,
            timeout: Duration::from_millis(500),
            retries: 3,
            counters: ClientCounters::default(),
        }
    }

    /// What the client has seen.
    pub fn counters(&self) -> ClientCounters {
        self.counters
    }

    /// Writes raw bytes (for tests of the board's handling of bad input).
    pub fn send_raw(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.stream.write_all(bytes)?;
        self.stream.flush()
    }

    /// Reads what has arrived for up to `wait`; replies go to `reply` when they carry `seq`.
    fn pump(
        &mut self,
        wait: Duration,
        seq: Option<u16>,
    ) -> Result<Option<Result<Response, FrameError>>, ClientError> {
        let deadline = Instant::now() + wait;
        let mut buf = [0u8; 4096];
        loop {
            let n = match self.stream.read(&mut buf) {
                Ok(0) => {
                    return Err(ClientError::Io(io::Error::new(
                        ErrorKind::UnexpectedEof,
                        "the board closed the link",
                    )))
                }
                Ok(n) => n,
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                    ) =>
                {
                    0
                }
                Err(e) => return Err(e.into()),
            };
            let mut answer = None;
            for &b in &buf[..n] {
                let Some(frame) = self.decoder.push(b) else {
                    continue;
                };
                let Ok(body) = frame else {
                    self.counters.bad_frames += 1;
                    continue;
                };
                match frame::decode::<Uplink>(body, UPLINK_KINDS) {
                    Ok((s, Uplink::Telemetry(t))) => {
                        self.counters.telemetry += 1;
                        if let Some(last) = self.last_telemetry_seq {
                            self.counters.telemetry_lost += u64::from(s.wrapping_sub(last).wrapping_sub(1));
                        }
                        self.last_telemetry_seq = Some(s);
                        if self.telemetry.len() >= TELEMETRY_QUEUE {
                            self.telemetry.pop_front();
                        }
                        self.telemetry.push_back(t);
                    }
                    Ok((s, Uplink::Reply(r))) if Some(s) == seq && answer.is_none() => answer = Some(Ok(r)),
                    Ok((s, Uplink::Error(e))) if Some(s) == seq && answer.is_none() => answer = Some(Err(e)),
                    Ok(_) => self.counters.stray_replies += 1,
                    Err(_) => self.counters.bad_frames += 1,
                }
            }
            if answer.is_some() {
                return Ok(answer);
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
        }
    }

    /// Sends `request` and waits for its reply (sent again, with the same sequence number,
    /// after each timeout: the board answers a repeat without applying it twice).
    pub fn request(&mut self, request: &Request) -> Result<Response, ClientError> {
        self.seq = self.seq.wrapping_add(1);
        let seq = self.seq;
        let mut out = [0u8; MAX_REQUEST_FRAME];
        let n = frame::encode::<_, MAX_REQUEST_BODY>(seq, request, &mut out)
            .map_err(|_| ClientError::Io(io::Error::other("request too large")))?;
        for attempt in 0..=self.retries {
            if attempt > 0 {
                self.counters.retries += 1;
            }
            self.send_raw(&out[..n])?;
            match self.pump(self.timeout, Some(seq))? {
                Some(Ok(Response::Refused(r))) => return Err(ClientError::Refused(r)),
                Some(Ok(r)) => {
                    self.counters.replies += 1;
                    return Ok(r);
                }
                Some(Err(e)) => return Err(ClientError::Frame(e)),
                None => {}
            }
        }
        Err(ClientError::Timeout)
    }

    /// `request`, expecting [`Response::Done`] (or `Armed`).
    pub fn command(&mut self, request: &Request) -> Result<Response, ClientError> {
        match self.request(request)? {
            r @ (Response::Done | Response::Armed { .. }) => Ok(r),
            other => Err(ClientError::Unexpected(Box::new(other))),
        }
    }

    /// Collects telemetry for `wait`, then hands over everything queued.
    pub fn telemetry_for(&mut self, wait: Duration) -> Result<Vec<Telemetry>, ClientError> {
        self.pump(wait, None)?;
        Ok(self.telemetry.drain(..).collect())
    }

    /// Waits up to `wait` for at least `n` telemetry frames; everything queued.
    pub fn telemetry_frames(&mut self, n: usize, wait: Duration) -> Result<Vec<Telemetry>, ClientError> {
        let deadline = Instant::now() + wait;
        while self.telemetry.len() < n && Instant::now() < deadline {
            self.pump(Duration::from_millis(20), None)?;
        }
        Ok(self.telemetry.drain(..).collect())
    }
}
