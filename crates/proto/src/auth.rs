//! Authentication of radio frames (sans-IO; used by the station and the blimp alike).
//!
//! `tag = HMAC-SHA256(swarm key, header ‖ body)[0..8]`, appended to the frame. Replay
//! protection: every sender has a persisted `epoch` (bumped at each boot/start, stored
//! before the first frame is sent) and a `counter` per stream that only grows within an
//! epoch; each receiver keeps a [`ReplayWindow`] per stream it accepts.

use core::fmt;

use hmac::digest::KeyInit;
use hmac::{Hmac, Mac as _};
use sha2::Sha256;

use crate::radio::{
    Body, BodyDecodeError, BodyEncodeError, HEADER_LEN, Header, MAX_RADIO_FRAME, TAG_LEN,
};
use crate::version::{PROTO_MAJOR, VersionError, split_proto_byte};

type HmacSha256 = Hmac<Sha256>;

/// A 32-byte swarm key. `Debug` never shows it.
#[derive(Clone, PartialEq, Eq)]
pub struct Key(pub [u8; 32]);

impl fmt::Debug for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Key(<redacted>)")
    }
}

impl Key {
    /// Wrap raw key bytes.
    pub const fn new(bytes: [u8; 32]) -> Self {
        Key(bytes)
    }

    fn mac(&self) -> HmacSha256 {
        // HMAC pads a key shorter than the SHA-256 block (64 bytes) with zeros, so the
        // zero-padded 64-byte key gives the same MAC and makes construction infallible.
        let mut block = [0u8; 64];
        block[..32].copy_from_slice(&self.0);
        <HmacSha256 as KeyInit>::new(&block.into())
    }

    /// The 8-byte tag over `data` (keys the HMAC first: see [`AuthKey`]).
    pub fn tag(&self, data: &[u8]) -> [u8; TAG_LEN] {
        self.keyed().tag(data)
    }

    /// Constant-time check of an 8-byte tag over `data` (keys the HMAC first).
    pub fn verify(&self, data: &[u8], tag: &[u8]) -> bool {
        self.keyed().verify(data, tag)
    }

    /// The HMAC state keyed once with this key, for the fast paths ([`seal_with`],
    /// [`open_checked_with`], …). Build it once per key and keep it.
    pub fn keyed(&self) -> AuthKey {
        AuthKey::new(self)
    }
}

/// A swarm key with its HMAC-SHA256 state already keyed (the inner and outer pads
/// absorbed), so each frame costs only the compressions of its own bytes: [`Key::tag`]
/// absorbs both pads again on every call (two extra SHA-256 blocks per frame).
///
/// Cloning copies the keyed state (about 200 bytes, no allocation). `Debug` never shows
/// the key. Tags are identical to [`Key::tag`]'s.
#[derive(Clone)]
pub struct AuthKey {
    mac: HmacSha256,
}

impl fmt::Debug for AuthKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("AuthKey(<redacted>)")
    }
}

impl From<&Key> for AuthKey {
    fn from(key: &Key) -> Self {
        AuthKey::new(key)
    }
}

impl AuthKey {
    /// Key the HMAC state with `key`.
    pub fn new(key: &Key) -> Self {
        AuthKey { mac: key.mac() }
    }

    /// The 8-byte tag over `data` (same as [`Key::tag`]).
    pub fn tag(&self, data: &[u8]) -> [u8; TAG_LEN] {
        let mut m = self.mac.clone();
        m.update(data);
        let full = m.finalize().into_bytes();
        let mut t = [0u8; TAG_LEN];
        t.copy_from_slice(&full[..TAG_LEN]);
        t
    }

    /// Constant-time check of an 8-byte tag over `data` (same as [`Key::verify`]).
    pub fn verify(&self, data: &[u8], tag: &[u8]) -> bool {
        let mut m = self.mac.clone();
        m.update(data);
        tag.len() == TAG_LEN && m.verify_truncated_left(tag).is_ok()
    }
}

/// Why a frame could not be sealed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SealError {
    /// The sealed frame would exceed 250 bytes (or the output buffer).
    TooLong,
    /// The counter reached `u32::MAX`: bump the epoch.
    CounterExhausted,
}

impl fmt::Display for SealError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SealError::TooLong => "sealed frame longer than 250 bytes",
            SealError::CounterExhausted => "frame counter exhausted; bump the epoch",
        })
    }
}

#[cfg(feature = "std")]
impl std::error::Error for SealError {}

/// Why a received frame was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OpenError {
    /// Shorter than header + tag.
    Truncated,
    /// Longer than 250 bytes.
    TooLong,
    /// Another major protocol version (nothing else was read).
    Version(VersionError),
    /// The tag does not match: forged, damaged, or sealed with another key.
    BadTag,
    /// Authentic but already seen, or older than the replay window.
    Replayed(ReplayError),
    /// Authentic, but a kind this build does not know (newer minor version): skip, count.
    UnknownKind(u8),
    /// Authentic, known kind, but the body does not decode.
    Decode,
}

impl fmt::Display for OpenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OpenError::Truncated => f.write_str("radio frame truncated"),
            OpenError::TooLong => f.write_str("radio frame longer than 250 bytes"),
            OpenError::Version(v) => write!(f, "{v}"),
            OpenError::BadTag => f.write_str("authentication tag mismatch (forged or wrong key)"),
            OpenError::Replayed(r) => write!(f, "replayed frame: {r}"),
            OpenError::UnknownKind(k) => write!(f, "unknown message kind 0x{k:02x}"),
            OpenError::Decode => f.write_str("radio body does not decode"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for OpenError {}

impl From<BodyDecodeError> for OpenError {
    fn from(e: BodyDecodeError) -> Self {
        match e {
            BodyDecodeError::UnknownKind(k) => OpenError::UnknownKind(k),
            BodyDecodeError::Decode => OpenError::Decode,
        }
    }
}

/// Seal `body` under `header` into `out`: writes header (with `kind` taken from the body),
/// body and tag; returns the frame length (≤ 250). Keys the HMAC on every call: a sender
/// of many frames keeps an [`AuthKey`] and calls [`seal_with`].
pub fn seal(key: &Key, header: &Header, body: &Body, out: &mut [u8]) -> Result<usize, SealError> {
    seal_with(&key.keyed(), header, body, out)
}

/// [`seal`] with a pre-keyed HMAC state (same bytes, less work).
pub fn seal_with(
    key: &AuthKey,
    header: &Header,
    body: &Body,
    out: &mut [u8],
) -> Result<usize, SealError> {
    let mut h = *header;
    h.kind = body.kind() as u8;
    let cap = out.len().min(MAX_RADIO_FRAME);
    if cap < HEADER_LEN + TAG_LEN {
        return Err(SealError::TooLong);
    }
    out[..HEADER_LEN].copy_from_slice(&h.to_bytes());
    let n = body
        .encode(&mut out[HEADER_LEN..cap - TAG_LEN])
        .map_err(|_: BodyEncodeError| SealError::TooLong)?;
    let end = HEADER_LEN + n;
    let tag = key.tag(&out[..end]);
    out[end..end + TAG_LEN].copy_from_slice(&tag);
    Ok(end + TAG_LEN)
}

/// Read the version byte and header of a frame without authenticating it (for logging and
/// routing only: nothing in it is trustworthy before [`open`]).
pub fn peek_header(frame: &[u8]) -> Result<Header, OpenError> {
    let first = *frame.first().ok_or(OpenError::Truncated)?;
    let (major, _) = split_proto_byte(first);
    if major != PROTO_MAJOR {
        return Err(OpenError::Version(VersionError::VersionNotSupported {
            found: major,
            supported: PROTO_MAJOR,
        }));
    }
    if frame.len() < HEADER_LEN + TAG_LEN {
        return Err(OpenError::Truncated);
    }
    if frame.len() > MAX_RADIO_FRAME {
        return Err(OpenError::TooLong);
    }
    let mut hb = [0u8; HEADER_LEN];
    hb.copy_from_slice(&frame[..HEADER_LEN]);
    Ok(Header::from_bytes(&hb))
}

/// Authenticate a frame; returns its header and raw body bytes (not yet decoded).
pub fn authenticate<'a>(key: &Key, frame: &'a [u8]) -> Result<(Header, &'a [u8]), OpenError> {
    authenticate_with(&key.keyed(), frame)
}

/// [`authenticate`] with a pre-keyed HMAC state.
pub fn authenticate_with<'a>(
    key: &AuthKey,
    frame: &'a [u8],
) -> Result<(Header, &'a [u8]), OpenError> {
    let h = peek_header(frame)?;
    let (signed, tag) = frame.split_at(frame.len() - TAG_LEN);
    if !key.verify(signed, tag) {
        return Err(OpenError::BadTag);
    }
    Ok((h, &signed[HEADER_LEN..]))
}

/// Authenticate and decode a frame (no replay check: see [`open_checked`]).
pub fn open(key: &Key, frame: &[u8]) -> Result<(Header, Body), OpenError> {
    open_with(&key.keyed(), frame)
}

/// [`open`] with a pre-keyed HMAC state.
pub fn open_with(key: &AuthKey, frame: &[u8]) -> Result<(Header, Body), OpenError> {
    let (h, b) = authenticate_with(key, frame)?;
    Ok((h, Body::decode(h.kind, b)?))
}

/// Authenticate, check and update `window`, then decode. A frame of an unknown kind still
/// advances the window (it is authentic) before `UnknownKind` is returned.
pub fn open_checked(
    key: &Key,
    frame: &[u8],
    window: &mut ReplayWindow,
) -> Result<(Header, Body), OpenError> {
    open_checked_with(&key.keyed(), frame, window)
}

/// [`open_checked`] with a pre-keyed HMAC state.
pub fn open_checked_with(
    key: &AuthKey,
    frame: &[u8],
    window: &mut ReplayWindow,
) -> Result<(Header, Body), OpenError> {
    let (h, b) = authenticate_with(key, frame)?;
    window
        .accept(h.epoch, h.counter)
        .map_err(OpenError::Replayed)?;
    Ok((h, Body::decode(h.kind, b)?))
}

/// A sender's `epoch ‖ counter` for one stream.
///
/// The epoch must be persisted and bumped (and stored) at every boot or station start
/// before the first frame is sealed; the counter restarts at 0 in each epoch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TxCounter {
    epoch: u32,
    next: u32,
}

impl TxCounter {
    /// Start a stream in `epoch`.
    pub const fn new(epoch: u32) -> Self {
        Self { epoch, next: 0 }
    }

    /// Resume a stream at a given counter (e.g. a simulation restoring state). Never
    /// resume below a counter already used in this epoch: receivers would refuse it.
    pub const fn resume(epoch: u32, next: u32) -> Self {
        Self { epoch, next }
    }

    /// The epoch.
    pub const fn epoch(&self) -> u32 {
        self.epoch
    }

    /// The counter the next frame will get.
    pub const fn peek(&self) -> u32 {
        self.next
    }

    /// Start a new epoch (after persisting it); the counter restarts at 0. Refuses to go
    /// backwards (returns false and changes nothing).
    pub fn bump_epoch(&mut self, epoch: u32) -> bool {
        if epoch <= self.epoch {
            return false;
        }
        self.epoch = epoch;
        self.next = 0;
        true
    }

    /// Take the next (epoch, counter).
    pub fn take(&mut self) -> Result<(u32, u32), SealError> {
        if self.next == u32::MAX {
            return Err(SealError::CounterExhausted);
        }
        let c = self.next;
        self.next += 1;
        Ok((self.epoch, c))
    }
}

/// Width of the replay bitmap.
pub const REPLAY_WINDOW: u32 = 64;

/// Why a replay window refused a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReplayError {
    /// From an epoch older than the newest seen (or the persisted floor).
    OldEpoch,
    /// 64 or more counters behind the newest seen (or below a restored floor).
    TooOld,
    /// This (epoch, counter) was already accepted.
    Duplicate,
}

impl fmt::Display for ReplayError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ReplayError::OldEpoch => "older epoch",
            ReplayError::TooOld => "counter behind the window",
            ReplayError::Duplicate => "duplicate counter",
        })
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ReplayError {}

/// Per-stream anti-replay state: the newest (epoch, counter) accepted and a 64-bit bitmap
/// of the counters just below it.
///
/// * a higher epoch resets the window (the peer rebooted or restarted);
/// * a lower epoch is refused;
/// * within the epoch, a counter is accepted once, if not more than 63 behind the newest.
///
/// Across the receiver's own reboot, persist [`floor_epoch`](Self::floor_epoch) and start
/// again with [`with_floor`](Self::with_floor): frames of older epochs stay refused, frames
/// of the floor epoch and newer are accepted, and once the first frame of the floor epoch
/// has been accepted every lower counter of that epoch counts as already seen.
///
/// Residual risk (docs/protocol.md, "Replay protection"): between the receiver's reboot and
/// the first fresh frame of the peer's current epoch, an attacker who recorded frames of
/// that epoch can replay them (in increasing counter order). The station closes this
/// window by starting a new epoch as soon as it sees that a blimp's epoch increased.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReplayWindow {
    epoch: u32,
    top: u32,
    bits: u64,
    seen: bool,
    restored: bool,
    /// Restored windows: counters below this in the floor epoch are refused until the first
    /// frame is accepted.
    floor_counter: u32,
}

impl Default for ReplayWindow {
    fn default() -> Self {
        Self::new()
    }
}

impl ReplayWindow {
    /// A window for a peer never heard from: accepts any first frame.
    pub const fn new() -> Self {
        Self {
            epoch: 0,
            top: 0,
            bits: 0,
            seen: false,
            restored: false,
            floor_counter: 0,
        }
    }

    /// A window restored after the receiver's reboot from the persisted
    /// [`floor_epoch`](Self::floor_epoch): refuses epochs below `epoch`.
    pub const fn with_floor(epoch: u32) -> Self {
        Self::resume_at(epoch, 0)
    }

    /// A window restored from a persisted [`floor`](Self::floor) `(epoch, next)`: refuses
    /// epochs below `epoch` and, in `epoch`, counters below `next`; the first frame accepted
    /// in `epoch` marks every lower counter as already seen (as [`with_floor`](Self::with_floor)).
    pub const fn resume_at(epoch: u32, next: u32) -> Self {
        Self {
            epoch,
            top: 0,
            bits: 0,
            seen: false,
            restored: true,
            floor_counter: next,
        }
    }

    /// The epoch to persist: the newest epoch of the peer accepted (or the floor).
    pub const fn floor_epoch(&self) -> u32 {
        self.epoch
    }

    /// The floor to persist for [`resume_at`](Self::resume_at): the newest epoch accepted
    /// and the counter after the newest one accepted in it.
    pub const fn floor(&self) -> (u32, u32) {
        if self.seen {
            (self.epoch, self.top.saturating_add(1))
        } else {
            (self.epoch, self.floor_counter)
        }
    }

    /// The newest (epoch, counter) accepted, if any.
    pub const fn newest(&self) -> Option<(u32, u32)> {
        if self.seen {
            Some((self.epoch, self.top))
        } else {
            None
        }
    }

    /// Would this (epoch, counter) be accepted? Does not change the window.
    pub fn check(&self, epoch: u32, counter: u32) -> Result<(), ReplayError> {
        if epoch < self.epoch {
            return Err(ReplayError::OldEpoch);
        }
        if !self.seen && epoch == self.epoch && counter < self.floor_counter {
            return Err(ReplayError::TooOld);
        }
        if epoch > self.epoch || !self.seen || counter > self.top {
            return Ok(());
        }
        let behind = self.top - counter;
        if behind >= REPLAY_WINDOW {
            return Err(ReplayError::TooOld);
        }
        if self.bits & (1u64 << behind) != 0 {
            Err(ReplayError::Duplicate)
        } else {
            Ok(())
        }
    }

    /// Check and, if accepted, record this (epoch, counter). Call only for authentic frames.
    pub fn accept(&mut self, epoch: u32, counter: u32) -> Result<(), ReplayError> {
        self.check(epoch, counter)?;
        if epoch > self.epoch || !self.seen {
            // First frame of the floor epoch after a reboot: everything before it in this
            // epoch may have been accepted before the reboot, so treat it as seen.
            let restored_epoch = self.restored && !self.seen && epoch == self.epoch;
            self.epoch = epoch;
            self.top = counter;
            self.bits = if restored_epoch { u64::MAX } else { 1 };
            self.seen = true;
        } else if counter > self.top {
            let shift = counter - self.top;
            self.bits = if shift >= REPLAY_WINDOW {
                0
            } else {
                self.bits << shift
            } | 1;
            self.top = counter;
        } else {
            self.bits |= 1u64 << (self.top - counter);
        }
        Ok(())
    }
}
