//! Per-peer link state (sans-IO): sequence numbers, acknowledgements, duplicate
//! suppression, loss estimate and retransmission timing. Time is always a parameter
//! (`now_ms`, any monotonic millisecond clock).
//!
//! Every frame of a stream gets a new `seq` from [`PeerLink::next_seq`], except a
//! retransmission, which repeats the seq of the original (with a fresh auth counter). A
//! receiver acknowledges the seqs it received in its next header: `ack` = highest seq
//! received, `ack_bits` bit i = seq `ack − i` received. A seq seen twice is a duplicate: the
//! receiver acknowledges it again but does not act on it again.

use crate::auth::{AuthKey, SealError, TxCounter, seal_with};
use crate::ids::{RadioId, SwarmId};
use crate::radio::{Body, Header};

/// Reliable frames a link tracks at once.
pub const MAX_OUTSTANDING: usize = 16;

/// Seqs the receive side remembers (the ack bitmap width).
pub const ACK_WINDOW: u16 = 32;

/// `a` is newer than `b` in 16-bit serial-number arithmetic.
pub const fn seq_newer(a: u16, b: u16) -> bool {
    a != b && a.wrapping_sub(b) < 0x8000
}

/// Retransmission timing: attempt k (0 = the first retransmission) waits
/// `min(base_ms · 2^k, max_ms)` after the previous transmission.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Backoff {
    /// Delay before the first retransmission.
    pub base_ms: u64,
    /// Cap on the delay.
    pub max_ms: u64,
    /// Transmissions in total (original included) before giving up.
    pub max_attempts: u8,
}

impl Backoff {
    /// 40 ms doubling to at most 640 ms, 6 transmissions.
    pub const DEFAULT: Backoff = Backoff {
        base_ms: 40,
        max_ms: 640,
        max_attempts: 6,
    };

    /// Delay after transmission number `sent` (1 = the original) before the next one.
    pub fn delay(&self, sent: u8) -> u64 {
        let k = sent.saturating_sub(1).min(32) as u32;
        self.base_ms
            .saturating_mul(1u64.checked_shl(k).unwrap_or(u64::MAX))
            .min(self.max_ms)
    }
}

impl Default for Backoff {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// What [`PeerLink::receive`] concluded about a frame's seq.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RxVerdict {
    /// First time seen: act on it.
    New,
    /// Seen before (a retransmission whose ack was lost): acknowledge, do not act.
    Duplicate,
    /// Older than the ack window: cannot tell; treated as duplicate (do not act).
    TooOld,
}

/// Result of processing a received header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RxOutcome {
    /// About the frame's own seq.
    pub verdict: RxVerdict,
    /// Outstanding seqs of mine that this header acknowledged (no longer tracked).
    pub acked: heapless::Vec<u16, MAX_OUTSTANDING>,
    /// The peer's stream started again with this frame (it rebooted): the receive window
    /// was reset first, so the jump is neither loss nor a duplicate.
    pub restart: Option<RxRestart>,
}

/// Why [`PeerLink::receive`] reset the receive window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RxRestart {
    /// A newer epoch: the peer rebooted (or restarted) and numbers from scratch.
    Epoch {
        /// The epoch heard until then.
        from: u32,
        /// The new epoch.
        to: u32,
    },
    /// Same epoch, but the seq jumped further than the peer's frame counter moved (ahead),
    /// or fell [`RESTART_BEHIND`] or more behind: its numbering started again.
    Sequence {
        /// The highest seq heard until then.
        from: u16,
        /// The seq that restarted the stream.
        to: u16,
    },
}

/// A seq this far behind the highest one received, in a frame with a newer counter, is a
/// restarted stream, never a late retransmission (no sender keeps a frame unacknowledged
/// that long).
pub const RESTART_BEHIND: u16 = 256;

/// A retransmission or give-up decision from [`PeerLink::poll`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TxEvent {
    /// Send this seq again now (this is transmission number `attempt`, 2 = first retry).
    Resend {
        /// The seq to resend.
        seq: u16,
        /// Transmission number.
        attempt: u8,
    },
    /// Gave up on this seq after the maximum number of attempts.
    GiveUp {
        /// The seq abandoned.
        seq: u16,
    },
}

/// Counters of a link.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames received with a new seq.
    pub received: u32,
    /// Frames received again (duplicates or too old).
    pub duplicates: u32,
    /// Seqs skipped by the peer's stream (never received; estimate).
    pub lost: u32,
    /// Outstanding frames acknowledged.
    pub acked: u32,
    /// Retransmissions requested.
    pub resent: u32,
    /// Outstanding frames given up.
    pub given_up: u32,
}

#[derive(Clone, Copy, Debug)]
struct Outstanding {
    seq: u16,
    sent: u8,
    due_ms: u64,
}

/// Link state towards one peer (one stream each way).
#[derive(Clone, Debug)]
pub struct PeerLink {
    next_seq: u16,
    rx_top: u16,
    rx_bits: u32,
    rx_any: bool,
    rx_epoch: u32,
    rx_counter: u32,
    outstanding: heapless::Vec<Outstanding, MAX_OUTSTANDING>,
    backoff: Backoff,
    stats: LinkStats,
    loss_ewma: f32,
}

impl Default for PeerLink {
    fn default() -> Self {
        Self::new()
    }
}

/// Error from [`PeerLink::track`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrackError {
    /// Already [`MAX_OUTSTANDING`] reliable frames in flight.
    Full,
}

impl core::fmt::Display for TrackError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("too many reliable frames in flight")
    }
}

#[cfg(feature = "std")]
impl std::error::Error for TrackError {}

impl PeerLink {
    /// A fresh link with [`Backoff::DEFAULT`].
    pub const fn new() -> Self {
        Self::with_backoff(Backoff::DEFAULT)
    }

    /// A fresh link with the given retransmission timing.
    pub const fn with_backoff(backoff: Backoff) -> Self {
        Self {
            next_seq: 0,
            rx_top: 0,
            rx_bits: 0,
            rx_any: false,
            rx_epoch: 0,
            rx_counter: 0,
            outstanding: heapless::Vec::new(),
            backoff,
            stats: LinkStats {
                received: 0,
                duplicates: 0,
                lost: 0,
                acked: 0,
                resent: 0,
                given_up: 0,
            },
            loss_ewma: 0.0,
        }
    }

    /// Counters.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// Estimated fraction of the peer's frames lost (EWMA over received frames, 0..1).
    pub fn loss(&self) -> f32 {
        self.loss_ewma
    }

    /// Allocate the seq of a new outgoing frame.
    pub fn next_seq(&mut self) -> u16 {
        let s = self.next_seq;
        self.next_seq = self.next_seq.wrapping_add(1);
        s
    }

    /// The `(ack, ack_bits)` to put in my next header (`ack_bits` 0 = nothing received).
    pub fn ack_fields(&self) -> (u16, u32) {
        if self.rx_any {
            (self.rx_top, self.rx_bits)
        } else {
            (0, 0)
        }
    }

    /// Fill `seq`, `ack` and `ack_bits` of a header for a new frame.
    pub fn fill_header(&mut self, header: &mut Header) -> u16 {
        let seq = self.next_seq();
        self.fill_header_resend(header, seq);
        seq
    }

    /// Fill a header for a retransmission of `seq` (current ack fields).
    pub fn fill_header_resend(&self, header: &mut Header, seq: u16) {
        header.seq = seq;
        let (a, b) = self.ack_fields();
        header.ack = a;
        header.ack_bits = b;
    }

    /// Remember `seq` as a reliable frame sent at `now_ms`, to be retransmitted until acked.
    pub fn track(&mut self, seq: u16, now_ms: u64) -> Result<(), TrackError> {
        if self.outstanding.iter().any(|o| o.seq == seq) {
            return Ok(());
        }
        self.outstanding
            .push(Outstanding {
                seq,
                sent: 1,
                due_ms: now_ms.saturating_add(self.backoff.delay(1)),
            })
            .map_err(|_| TrackError::Full)
    }

    /// Stop tracking `seq` (e.g. the answer arrived by other means).
    pub fn forget(&mut self, seq: u16) {
        self.outstanding.retain(|o| o.seq != seq);
    }

    /// Seqs still waiting for an ack.
    pub fn outstanding(&self) -> impl Iterator<Item = u16> + '_ {
        self.outstanding.iter().map(|o| o.seq)
    }

    /// Is `seq` acknowledged by these header fields?
    pub fn is_acked_by(seq: u16, ack: u16, ack_bits: u32) -> bool {
        let behind = ack.wrapping_sub(seq);
        behind < ACK_WINDOW && ack_bits & (1u32 << behind) != 0
    }

    /// Process the ack fields of a received (authentic) header; returns the outstanding
    /// seqs they acknowledged, which are no longer tracked.
    pub fn on_acks(&mut self, ack: u16, ack_bits: u32) -> heapless::Vec<u16, MAX_OUTSTANDING> {
        let mut done = heapless::Vec::new();
        self.outstanding.retain(|o| {
            if Self::is_acked_by(o.seq, ack, ack_bits) {
                let _ = done.push(o.seq);
                false
            } else {
                true
            }
        });
        self.stats.acked = self.stats.acked.wrapping_add(done.len() as u32);
        done
    }

    /// Record the seq of a received frame; `New` means act on it.
    pub fn on_seq(&mut self, seq: u16) -> RxVerdict {
        if !self.rx_any {
            self.rx_any = true;
            self.rx_top = seq;
            self.rx_bits = 1;
            self.count_rx(0);
            return RxVerdict::New;
        }
        if seq_newer(seq, self.rx_top) {
            let gap = seq.wrapping_sub(self.rx_top);
            self.rx_bits = if gap >= ACK_WINDOW {
                0
            } else {
                self.rx_bits << gap
            } | 1;
            self.rx_top = seq;
            self.count_rx(u32::from(gap) - 1);
            return RxVerdict::New;
        }
        let behind = self.rx_top.wrapping_sub(seq);
        if behind >= ACK_WINDOW {
            self.stats.duplicates = self.stats.duplicates.wrapping_add(1);
            return RxVerdict::TooOld;
        }
        let bit = 1u32 << behind;
        if self.rx_bits & bit != 0 {
            self.stats.duplicates = self.stats.duplicates.wrapping_add(1);
            RxVerdict::Duplicate
        } else {
            // A late (reordered) frame: it was counted as lost when the gap opened.
            self.rx_bits |= bit;
            self.stats.received = self.stats.received.wrapping_add(1);
            self.stats.lost = self.stats.lost.saturating_sub(1);
            RxVerdict::New
        }
    }

    fn count_rx(&mut self, skipped: u32) {
        self.stats.received = self.stats.received.wrapping_add(1);
        self.stats.lost = self.stats.lost.wrapping_add(skipped);
        // EWMA with weight 1/16 per frame; `skipped` missing frames count as losses.
        const A: f32 = 1.0 / 16.0;
        for _ in 0..skipped.min(64) {
            self.loss_ewma += A * (1.0 - self.loss_ewma);
        }
        self.loss_ewma += A * (0.0 - self.loss_ewma);
    }

    /// Forget the receive-side state (the peer restarted its seq numbering).
    pub fn reset_rx(&mut self) {
        self.rx_any = false;
        self.rx_top = 0;
        self.rx_bits = 0;
    }

    /// Process a received, authenticated (and replay-checked) header: its acks and its seq.
    /// A newer epoch than the last one seen means the peer rebooted or restarted and began
    /// numbering again, so the receive-side state is reset first.
    ///
    /// Within an epoch, a seq that moved ahead further than the frame counter did (every
    /// new seq takes a new counter), or that fell [`RESTART_BEHIND`] or more behind, means
    /// the peer's numbering started again: reset too. Either reset is reported in
    /// [`RxOutcome::restart`], and the frame counts as received, never as a gap.
    pub fn receive(&mut self, header: &Header) -> RxOutcome {
        let mut restart = None;
        if header.epoch > self.rx_epoch {
            if self.rx_any {
                restart = Some(RxRestart::Epoch {
                    from: self.rx_epoch,
                    to: header.epoch,
                });
            }
            self.reset_rx();
            self.rx_epoch = header.epoch;
        } else if self.rx_any && header.epoch == self.rx_epoch {
            let moved = header.counter.wrapping_sub(self.rx_counter);
            // A counter that did not move forward says nothing (a sender without counters).
            let counted = moved != 0 && moved < 0x8000_0000;
            let restarted = counted
                && if seq_newer(header.seq, self.rx_top) {
                    u32::from(header.seq.wrapping_sub(self.rx_top)) > moved
                } else {
                    self.rx_top.wrapping_sub(header.seq) >= RESTART_BEHIND
                };
            if restarted {
                restart = Some(RxRestart::Sequence {
                    from: self.rx_top,
                    to: header.seq,
                });
                self.reset_rx();
            }
        }
        if !self.rx_any || header.counter.wrapping_sub(self.rx_counter) < 0x8000_0000 {
            self.rx_counter = header.counter;
        }
        let acked = self.on_acks(header.ack, header.ack_bits);
        let verdict = self.on_seq(header.seq);
        RxOutcome {
            verdict,
            acked,
            restart,
        }
    }

    /// The next time [`poll`](Self::poll) has something to do, if anything is outstanding.
    pub fn next_deadline(&self) -> Option<u64> {
        self.outstanding.iter().map(|o| o.due_ms).min()
    }

    /// At `now_ms`, the next retransmission due or give-up decision, if any. Call until it
    /// returns `None`.
    pub fn poll(&mut self, now_ms: u64) -> Option<TxEvent> {
        let i = self
            .outstanding
            .iter()
            .enumerate()
            .filter(|(_, o)| o.due_ms <= now_ms)
            .min_by_key(|(_, o)| o.due_ms)
            .map(|(i, _)| i)?;
        let max = self.backoff.max_attempts;
        let o = &mut self.outstanding[i];
        if o.sent >= max {
            let seq = o.seq;
            self.outstanding.swap_remove(i);
            self.stats.given_up = self.stats.given_up.wrapping_add(1);
            return Some(TxEvent::GiveUp { seq });
        }
        o.sent += 1;
        o.due_ms = now_ms.saturating_add(self.backoff.delay(o.sent));
        self.stats.resent = self.stats.resent.wrapping_add(1);
        Some(TxEvent::Resend {
            seq: o.seq,
            attempt: o.sent,
        })
    }

    /// Seal a new frame to this peer: allocates the seq, fills the ack fields, takes the
    /// next counter. Returns (frame length, seq).
    #[allow(clippy::too_many_arguments)]
    pub fn seal_new(
        &mut self,
        key: &AuthKey,
        counter: &mut TxCounter,
        swarm: SwarmId,
        src: RadioId,
        dst: RadioId,
        body: &Body,
        out: &mut [u8],
    ) -> Result<(usize, u16), SealError> {
        self.seal_new_as(
            crate::version::PROTO_BYTE,
            key,
            counter,
            swarm,
            src,
            dst,
            body,
            out,
        )
    }

    /// [`PeerLink::seal_new`] with the header's version byte `proto` (a peer that speaks
    /// another minor version of the same major, e.g. the twin's mixed-version swarms).
    #[allow(clippy::too_many_arguments)]
    pub fn seal_new_as(
        &mut self,
        proto: u8,
        key: &AuthKey,
        counter: &mut TxCounter,
        swarm: SwarmId,
        src: RadioId,
        dst: RadioId,
        body: &Body,
        out: &mut [u8],
    ) -> Result<(usize, u16), SealError> {
        let (epoch, c) = counter.take()?;
        let mut h = Header::new(swarm, src, dst, epoch, c);
        h.proto = proto;
        let seq = self.fill_header(&mut h);
        let n = seal_with(key, &h, body, out)?;
        Ok((n, seq))
    }

    /// Seal a retransmission of `seq` (same seq, fresh counter, current acks).
    #[allow(clippy::too_many_arguments)]
    pub fn seal_resend(
        &self,
        key: &AuthKey,
        counter: &mut TxCounter,
        swarm: SwarmId,
        src: RadioId,
        dst: RadioId,
        seq: u16,
        body: &Body,
        out: &mut [u8],
    ) -> Result<usize, SealError> {
        let (epoch, c) = counter.take()?;
        let mut h = Header::new(swarm, src, dst, epoch, c);
        self.fill_header_resend(&mut h, seq);
        seal_with(key, &h, body, out)
    }
}
