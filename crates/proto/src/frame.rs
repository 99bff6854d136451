//! Serial framing: `COBS(postcard(body) ‖ CRC-32C little-endian)` followed by one `0x00`.
//!
//! Used on every byte stream of mochi: station ↔ dongle, host ↔ a blimp's USB, camera ↔
//! blimp (mochi's own perception frame). The CRC is CRC-32C (Castagnoli, the `crc` crate's
//! `CRC_32_ISCSI`) over the postcard bytes. A decoder resynchronises at every `0x00`, so a
//! receiver joining mid-stream loses at most one frame.

use core::fmt;
use core::marker::PhantomData;

use serde::Serialize;
use serde::de::DeserializeOwned;

/// CRC-32C (Castagnoli), as used by the frame trailer.
pub const CRC32C: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// The same CRC with a slice-by-16 table (16 KiB, computed at compile time): about eight
/// times faster than the byte-wise table on the station's ingest path. A `static`, so the
/// table exists once.
static CRC32C_FAST: crc::Crc<u32, crc::Table<16>> =
    crc::Crc::<u32, crc::Table<16>>::new(&crc::CRC_32_ISCSI);

/// Length of the CRC trailer.
pub const CRC_LEN: usize = 4;

/// Largest postcard body a frame may carry (every message of this crate fits).
pub const MAX_BODY: usize = 300;

/// Largest unencoded frame content: body plus CRC.
pub const MAX_RAW: usize = MAX_BODY + CRC_LEN;

/// Largest encoded frame, including the trailing `0x00` delimiter.
pub const MAX_FRAME: usize = cobs::max_encoding_length(MAX_RAW) + 1;

/// Why a message could not be framed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EncodeError {
    /// The serialised body is longer than [`MAX_BODY`] (or could not be serialised).
    TooLong,
    /// The output buffer is too small; [`MAX_FRAME`] bytes always suffice.
    BufferTooSmall,
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EncodeError::TooLong => write!(f, "message body longer than {MAX_BODY} bytes"),
            EncodeError::BufferTooSmall => f.write_str("output buffer too small for the frame"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for EncodeError {}

/// Why a received frame was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// More than [`MAX_FRAME`] bytes without a delimiter.
    TooLong,
    /// The bytes between two delimiters are not valid COBS.
    Cobs,
    /// Valid COBS, but shorter than a CRC plus one body byte.
    TooShort,
    /// The CRC-32C does not match: the frame was damaged.
    BadCrc,
    /// CRC correct, but the body is not a message of the expected type (or of a newer
    /// minor version this build does not know).
    Decode,
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            FrameError::TooLong => "frame too long (no delimiter)",
            FrameError::Cobs => "invalid COBS encoding",
            FrameError::TooShort => "frame too short",
            FrameError::BadCrc => "CRC mismatch",
            FrameError::Decode => "CRC ok but body does not decode",
        })
    }
}

#[cfg(feature = "std")]
impl std::error::Error for FrameError {}

/// Counters of a decoder: good frames and dropped frames per error kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct FrameStats {
    /// Frames decoded successfully.
    pub frames: u32,
    /// Dropped: too long.
    pub too_long: u32,
    /// Dropped: bad COBS.
    pub cobs: u32,
    /// Dropped: too short.
    pub too_short: u32,
    /// Dropped: CRC mismatch.
    pub bad_crc: u32,
    /// Dropped: body did not decode.
    pub decode: u32,
}

impl FrameStats {
    /// Total dropped frames.
    pub fn dropped(&self) -> u32 {
        self.too_long
            .wrapping_add(self.cobs)
            .wrapping_add(self.too_short)
            .wrapping_add(self.bad_crc)
            .wrapping_add(self.decode)
    }

    fn count(&mut self, e: FrameError) {
        let c = match e {
            FrameError::TooLong => &mut self.too_long,
            FrameError::Cobs => &mut self.cobs,
            FrameError::TooShort => &mut self.too_short,
            FrameError::BadCrc => &mut self.bad_crc,
            FrameError::Decode => &mut self.decode,
        };
        *c = c.wrapping_add(1);
    }
}

/// Frame an already-serialised body: append the CRC, COBS-encode, append `0x00`.
/// Returns the number of bytes written to `out`.
pub fn encode_raw(body: &[u8], out: &mut [u8]) -> Result<usize, EncodeError> {
    if body.len() > MAX_BODY {
        return Err(EncodeError::TooLong);
    }
    let mut raw = [0u8; MAX_RAW];
    let n = body.len();
    raw[..n].copy_from_slice(body);
    raw[n..n + CRC_LEN].copy_from_slice(&CRC32C_FAST.checksum(body).to_le_bytes());
    let enc =
        cobs::try_encode(&raw[..n + CRC_LEN], out).map_err(|_| EncodeError::BufferTooSmall)?;
    let slot = out.get_mut(enc).ok_or(EncodeError::BufferTooSmall)?;
    *slot = 0;
    Ok(enc + 1)
}

/// Serialise `msg` with postcard and frame it (see the module doc). Writes the frame,
/// including the trailing `0x00`, to `out` and returns its length (≤ [`MAX_FRAME`]).
pub fn encode<T: Serialize>(msg: &T, out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut body = [0u8; MAX_BODY];
    let used = postcard::to_slice(msg, &mut body)
        .map_err(|_| EncodeError::TooLong)?
        .len();
    encode_raw(&body[..used], out)
}

/// Encode into a fixed buffer and return it with the frame length (convenience).
pub fn encode_to_array<T: Serialize>(msg: &T) -> Result<([u8; MAX_FRAME], usize), EncodeError> {
    let mut out = [0u8; MAX_FRAME];
    let n = encode(msg, &mut out)?;
    Ok((out, n))
}

/// Decode one frame given without its delimiter (the COBS bytes between two `0x00`),
/// in place; returns the verified postcard body.
pub fn decode_raw_in_place(frame: &mut [u8]) -> Result<&[u8], FrameError> {
    if frame.len() > MAX_FRAME {
        return Err(FrameError::TooLong);
    }
    let n = cobs_decode_in_place(frame).ok_or(FrameError::Cobs)?;
    if n < CRC_LEN + 1 {
        return Err(FrameError::TooShort);
    }
    let (body, crc) = frame[..n].split_at(n - CRC_LEN);
    let want = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    if CRC32C_FAST.checksum(body) != want {
        return Err(FrameError::BadCrc);
    }
    Ok(body)
}

/// COBS-decode `buf` in place (the bytes up to its first `0x00`, if any); returns the
/// decoded length, or `None` when a block's code points past the end. Same results as
/// `cobs::decode_in_place`, with runs moved whole instead of byte by byte.
fn cobs_decode_in_place(buf: &mut [u8]) -> Option<usize> {
    if buf.is_empty() {
        return None;
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    let (mut src, mut dst) = (0usize, 0usize);
    while src < end {
        let code = usize::from(buf[src]);
        if src + code > end && code != 1 {
            return None;
        }
        let run = code - 1;
        if run <= 8 {
            for k in 0..run {
                buf[dst + k] = buf[src + 1 + k];
            }
        } else {
            buf.copy_within(src + 1..src + code, dst);
        }
        src += code;
        dst += run;
        if code != 0xff && src < end {
            buf[dst] = 0;
            dst += 1;
        }
    }
    Some(dst)
}

/// Decode a postcard body into `T`. Trailing bytes after the message are ignored (a later
/// minor version may append fields).
pub fn decode_body<T: DeserializeOwned>(body: &[u8]) -> Result<T, FrameError> {
    postcard::take_from_bytes::<T>(body)
        .map(|(m, _rest)| m)
        .map_err(|_| FrameError::Decode)
}

/// Decode one frame given without its delimiter, in place.
pub fn decode<T: DeserializeOwned>(frame: &mut [u8]) -> Result<T, FrameError> {
    decode_body(decode_raw_in_place(frame)?)
}

/// Streaming frame splitter that yields verified raw bodies (CRC checked, not deserialised).
///
/// Useful when the message type is chosen after looking at the bytes (e.g. `mochi decode`).
pub struct RawFrameDecoder {
    buf: [u8; MAX_FRAME],
    len: usize,
    overflow: bool,
    stats: FrameStats,
}

impl Default for RawFrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl RawFrameDecoder {
    /// A decoder waiting for the first byte.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_FRAME],
            len: 0,
            overflow: false,
            stats: FrameStats {
                frames: 0,
                too_long: 0,
                cobs: 0,
                too_short: 0,
                bad_crc: 0,
                decode: 0,
            },
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> FrameStats {
        self.stats
    }

    /// Forget a partial frame (e.g. after the port was reopened).
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflow = false;
    }

    /// Feed one byte. At a delimiter returns the verified body of the frame it closes, or
    /// the reason it was dropped; empty frames (two delimiters in a row) are skipped.
    pub fn feed(&mut self, byte: u8) -> Option<Result<&[u8], FrameError>> {
        if byte != 0 {
            self.push(&[byte]);
            return None;
        }
        self.close()
    }

    /// Feed bytes up to and including the first delimiter in `bytes`: returns how many
    /// bytes were used and, if a delimiter was among them, what [`feed`](Self::feed) would
    /// have returned for it. Call again with the rest. Same results as feeding the bytes
    /// one by one, copied a run at a time.
    pub fn feed_chunk(&mut self, bytes: &[u8]) -> (usize, Option<Result<&[u8], FrameError>>) {
        match find_zero(bytes) {
            None => {
                self.push(bytes);
                (bytes.len(), None)
            }
            Some(z) => {
                self.push(&bytes[..z]);
                (z + 1, self.close())
            }
        }
    }

    /// Append non-delimiter bytes (what does not fit marks the frame as too long).
    fn push(&mut self, part: &[u8]) {
        let room = MAX_FRAME - self.len;
        let n = part.len().min(room);
        self.buf[self.len..self.len + n].copy_from_slice(&part[..n]);
        self.len += n;
        if part.len() > room {
            self.overflow = true;
        }
    }

    /// A delimiter arrived: the frame it closes, if any.
    fn close(&mut self) -> Option<Result<&[u8], FrameError>> {
        let len = core::mem::replace(&mut self.len, 0);
        if core::mem::replace(&mut self.overflow, false) {
            self.stats.count(FrameError::TooLong);
            return Some(Err(FrameError::TooLong));
        }
        if len == 0 {
            return None;
        }
        match decode_raw_in_place(&mut self.buf[..len]) {
            Ok(body) => {
                self.stats.frames = self.stats.frames.wrapping_add(1);
                Some(Ok(body))
            }
            Err(e) => {
                self.stats.count(e);
                Some(Err(e))
            }
        }
    }

    /// Record that a body yielded by [`feed`](Self::feed) then failed to deserialise.
    pub fn count_decode_error(&mut self) {
        self.stats.frames = self.stats.frames.wrapping_sub(1);
        self.stats.count(FrameError::Decode);
    }
}

/// Index of the first `0x00` in `bytes`, eight bytes at a time.
fn find_zero(bytes: &[u8]) -> Option<usize> {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    let mut words = bytes.chunks_exact(8);
    let mut at = 0usize;
    for w in words.by_ref() {
        let x = u64::from_le_bytes([w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]]);
        if x.wrapping_sub(LO) & !x & HI != 0 {
            break;
        }
        at += 8;
    }
    bytes[at..].iter().position(|&b| b == 0).map(|i| at + i)
}

/// Streaming decoder of framed messages of type `T`.
///
/// Feed it bytes as they arrive, in chunks of any size. It never panics, bounds its buffer
/// to [`MAX_FRAME`], resynchronises at the next `0x00` after any damage and counts every
/// dropped frame by cause ([`stats`](Self::stats)).
pub struct FrameDecoder<T> {
    raw: RawFrameDecoder,
    _t: PhantomData<fn() -> T>,
}

impl<T: DeserializeOwned> Default for FrameDecoder<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: DeserializeOwned> FrameDecoder<T> {
    /// A decoder waiting for the first byte.
    pub const fn new() -> Self {
        Self {
            raw: RawFrameDecoder::new(),
            _t: PhantomData,
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> FrameStats {
        self.raw.stats()
    }

    /// Forget a partial frame.
    pub fn reset(&mut self) {
        self.raw.reset();
    }

    /// Feed one byte; at a delimiter returns the decoded message or why it was dropped.
    pub fn feed(&mut self, byte: u8) -> Option<Result<T, FrameError>> {
        let res = match self.raw.feed(byte)? {
            Ok(body) => decode_body::<T>(body),
            Err(e) => return Some(Err(e)),
        };
        if res.is_err() {
            self.raw.count_decode_error();
        }
        Some(res)
    }

    /// Feed a chunk of bytes, calling `f` for every frame (or error) it completes.
    pub fn feed_slice<F: FnMut(Result<T, FrameError>)>(&mut self, mut bytes: &[u8], mut f: F) {
        while !bytes.is_empty() {
            let (used, got) = self.raw.feed_chunk(bytes);
            bytes = &bytes[used..];
            let res = match got {
                None => continue,
                Some(Ok(body)) => decode_body::<T>(body),
                Some(Err(e)) => Err(e),
            };
            if matches!(res, Err(FrameError::Decode)) {
                self.raw.count_decode_error();
            }
            f(res);
        }
    }
}
