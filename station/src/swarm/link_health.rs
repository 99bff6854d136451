//! Link health of one blimp, sans-IO: the receive side of its stream (seq tracking, the
//! acknowledgement fields of the station's frames, duplicates, reboots) on
//! [`mochi_proto::peer::PeerLink`], the station's own transmissions and which of them the
//! blimp acknowledged, and the loss both ways over a sliding window beside the totals since
//! start. Time is a parameter of [`LinkHealth::handle`]; nothing here does IO.
//!
//! Loss counts:
//! - receive side: a gap in the blimp's seqs is `lost` frames, every received or lost frame
//!   is `expected`; a late frame gives its gap back. A reboot (new epoch, or a seq restart
//!   within an epoch, see [`PeerLink::receive`]) starts a new stream: never loss.
//! - send side: each unicast transmission (retries included) is `expected`; one the blimp
//!   did not acknowledge within [`ACK_HORIZON_MS`] is `lost`. On a link whose blimps never
//!   acknowledge (the legacy link) both stay 0.

use std::collections::VecDeque;

use mochi_api as api;
use mochi_proto::peer::{PeerLink, RxRestart};
use mochi_proto::radio::Header;

use super::Millis;

/// A transmission not acknowledged this long after it was sent counts as lost.
pub const ACK_HORIZON_MS: Millis = 1000;

/// Transmissions tracked at once; the oldest is resolved when a new one arrives.
const SENT_TRACKED: usize = 64;

/// Buckets a window is kept in (its resolution is a tenth of its length).
const BUCKETS: u64 = 10;

/// What happens to one blimp's link.
#[derive(Debug, Clone, Copy)]
pub enum Input<'a> {
    /// An authentic, replay-checked frame of the blimp, with the RSSI it arrived at.
    Received {
        /// Its header (seq, ack fields, epoch, counter).
        header: &'a Header,
        /// RSSI, dBm.
        rssi: i8,
    },
    /// A frame of the blimp refused as a replay.
    Replayed,
    /// A unicast transmission to the blimp with this seq (a retry repeats the seq).
    Sent {
        /// Its seq.
        seq: u16,
    },
    /// The dongle reported a unicast to the blimp as not MAC-acknowledged.
    MacFail,
    /// Time passes: transmissions older than [`ACK_HORIZON_MS`] are resolved.
    Tick,
}

/// What the link health reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// The blimp's stream started again (it rebooted): the receive window was reset.
    Restarted(RxRestart),
}

/// Counts over a sliding window, kept in [`BUCKETS`] buckets of a tenth of its length.
#[derive(Debug, Clone)]
struct Window {
    bucket_ms: Millis,
    /// (bucket number, lost, expected); a late frame may make a bucket's `lost` negative.
    buckets: VecDeque<(u64, i64, i64)>,
}

impl Window {
    fn new(len_ms: Millis) -> Self {
        Window {
            bucket_ms: (len_ms / BUCKETS).max(1),
            buckets: VecDeque::new(),
        }
    }

    fn len_ms(&self) -> Millis {
        self.bucket_ms * BUCKETS
    }

    /// First bucket number still inside the window at `now`.
    fn first(&self, now: Millis) -> u64 {
        (now / self.bucket_ms).saturating_sub(BUCKETS - 1)
    }

    fn add(&mut self, now: Millis, lost: i64, expected: i64) {
        let k = now / self.bucket_ms;
        match self.buckets.back_mut() {
            Some(b) if b.0 >= k => {
                b.1 += lost;
                b.2 += expected;
            }
            _ => self.buckets.push_back((k, lost, expected)),
        }
        let first = self.first(now);
        while self.buckets.front().is_some_and(|b| b.0 < first) {
            self.buckets.pop_front();
        }
    }

    fn counts(&self, now: Millis) -> api::LossCounts {
        let first = self.first(now);
        let (lost, expected) = self
            .buckets
            .iter()
            .filter(|b| b.0 >= first)
            .fold((0i64, 0i64), |(l, e), b| (l + b.1, e + b.2));
        let expected = expected.max(0);
        api::LossCounts {
            lost: lost.clamp(0, expected) as u64,
            expected: expected as u64,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Sent {
    seq: u16,
    at: Millis,
    acked: bool,
}

/// Link health of one blimp (see the module documentation).
#[derive(Debug, Clone)]
pub struct LinkHealth {
    peer: PeerLink,
    last_heard: Option<Millis>,
    rssi: Option<i8>,
    mac_fail: u32,
    duplicates: u64,
    rx_window: Window,
    rx_lost: i64,
    rx_expected: i64,
    sent: VecDeque<Sent>,
    tx_frames: u64,
    tx_acked: u64,
    tx_lost: u64,
    acks_seen: bool,
    tx_window: Window,
    restarts: u64,
}

impl LinkHealth {
    /// A blimp never heard, with loss windows `window_ms` long.
    pub fn new(window_ms: Millis) -> Self {
        LinkHealth {
            peer: PeerLink::new(),
            last_heard: None,
            rssi: None,
            mac_fail: 0,
            duplicates: 0,
            rx_window: Window::new(window_ms),
            rx_lost: 0,
            rx_expected: 0,
            sent: VecDeque::new(),
            tx_frames: 0,
            tx_acked: 0,
            tx_lost: 0,
            acks_seen: false,
            tx_window: Window::new(window_ms),
            restarts: 0,
        }
    }

    /// Handle one input at `now`.
    pub fn handle(&mut self, input: Input<'_>, now: Millis) -> Option<Output> {
        match input {
            Input::Received { header, rssi } => {
                self.last_heard = Some(now);
                self.rssi = Some(rssi);
                let before = self.peer.stats();
                let rx = self.peer.receive(header);
                let after = self.peer.stats();
                let received = i64::from(after.received.wrapping_sub(before.received));
                let lost = i64::from(after.lost) - i64::from(before.lost);
                let dups = after.duplicates.wrapping_sub(before.duplicates);
                self.duplicates += u64::from(dups);
                self.rx_lost += lost;
                self.rx_expected += received + lost;
                self.rx_window.add(now, lost, received + lost);
                if header.ack_bits != 0 {
                    self.acks_seen = true;
                    for s in self.sent.iter_mut().filter(|s| !s.acked) {
                        s.acked = PeerLink::is_acked_by(s.seq, header.ack, header.ack_bits);
                    }
                }
                if rx.restart.is_some() {
                    self.restarts += 1;
                }
                rx.restart.map(Output::Restarted)
            }
            Input::Replayed => {
                self.duplicates += 1;
                None
            }
            Input::Sent { seq } => {
                self.tx_frames += 1;
                if self.sent.len() >= SENT_TRACKED
                    && let Some(s) = self.sent.pop_front()
                {
                    self.resolve(s, now);
                }
                self.sent.push_back(Sent {
                    seq,
                    at: now,
                    acked: false,
                });
                None
            }
            Input::MacFail => {
                self.mac_fail += 1;
                None
            }
            Input::Tick => {
                while self
                    .sent
                    .front()
                    .is_some_and(|s| now.saturating_sub(s.at) > ACK_HORIZON_MS)
                {
                    if let Some(s) = self.sent.pop_front() {
                        self.resolve(s, now);
                    }
                }
                None
            }
        }
    }

    fn resolve(&mut self, s: Sent, now: Millis) {
        if s.acked {
            self.tx_acked += 1;
        } else {
            self.tx_lost += 1;
        }
        self.tx_window.add(now, i64::from(!s.acked), 1);
    }

    /// The seq of a new frame to the blimp.
    pub fn next_seq(&mut self) -> u16 {
        self.peer.next_seq()
    }

    /// The `(ack, ack_bits)` of the station's next frame to the blimp.
    pub fn ack_fields(&self) -> (u16, u32) {
        self.peer.ack_fields()
    }

    /// When the blimp was last heard.
    pub fn last_heard(&self) -> Option<Millis> {
        self.last_heard
    }

    /// Its stream restarts (reboots) seen.
    #[cfg(test)]
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// The API view at `now`, with the blimp's rejection counts.
    pub fn view(&self, now: Millis, rejects: api::RejectCounts) -> api::LinkHealth {
        let total = |lost: i64, expected: i64| {
            let expected = expected.max(0);
            api::LossCounts {
                lost: lost.clamp(0, expected) as u64,
                expected: expected as u64,
            }
        };
        let rx_window = self.rx_window.counts(now);
        let rx_total = total(self.rx_lost, self.rx_expected);
        // A link whose blimps never acknowledge cannot tell delivered from lost.
        let (tx_window, tx_total) = if self.acks_seen {
            (
                self.tx_window.counts(now),
                api::LossCounts {
                    lost: self.tx_lost,
                    expected: self.tx_acked + self.tx_lost,
                },
            )
        } else {
            Default::default()
        };
        api::LinkHealth {
            rx_loss: rx_window.fraction(),
            tx_loss: tx_window.fraction(),
            window_s: self.rx_window.len_ms() as f32 / 1000.0,
            rx_window,
            tx_window,
            rx_total,
            tx_total,
            rssi: self.rssi,
            mac_fail: self.mac_fail,
            rx_frames: u64::try_from(self.rx_expected - self.rx_lost).unwrap_or(0),
            tx_frames: self.tx_frames,
            age_ms: self.last_heard.map(|h| now.saturating_sub(h)),
            duplicates: self.duplicates,
            rejects,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mochi_proto::ids::SwarmId;

    const WINDOW: Millis = 10_000;

    fn header(epoch: u32, counter: u32, seq: u16) -> Header {
        let mut h = Header::new(SwarmId::default(), 1, 0, epoch, counter);
        h.seq = seq;
        h
    }

    /// A blimp stream: `epoch`, with counter and seq moving together.
    struct Stream {
        epoch: u32,
        counter: u32,
        seq: u16,
    }

    impl Stream {
        fn new(epoch: u32) -> Self {
            Stream {
                epoch,
                counter: 0,
                seq: 0,
            }
        }
        /// The next frame's header; `lose` frames before it never arrive.
        fn next(&mut self, lose: u16) -> Header {
            self.counter += u32::from(lose) + 1;
            self.seq = self.seq.wrapping_add(lose + 1);
            header(self.epoch, self.counter, self.seq)
        }
    }

    fn receive(h: &mut LinkHealth, header: &Header, now: Millis) -> Option<Output> {
        h.handle(Input::Received { header, rssi: -50 }, now)
    }

    #[test]
    fn a_loss_burst_leaves_the_window_and_stays_in_the_total() {
        let mut h = LinkHealth::new(WINDOW);
        let mut s = Stream::new(1);
        // 10 frames/s for 60 s; at t = 5 s a burst of 40 frames is lost.
        let mut t = 0;
        let mut at_burst = None;
        while t < 60_000 {
            let lose = if t == 5_000 { 40 } else { 0 };
            receive(&mut h, &s.next(lose), t);
            if t == 6_000 {
                at_burst = Some(h.view(t, Default::default()));
            }
            t += 100;
        }
        let during = at_burst.unwrap();
        assert_eq!(during.rx_window.lost, 40, "{during:?}");
        assert!(
            during.rx_loss > 0.3,
            "the burst dominates the window: {during:?}"
        );
        let after = h.view(t, Default::default());
        assert_eq!(after.window_s, 10.0);
        assert_eq!(
            after.rx_window.lost, 0,
            "the burst left the window: {after:?}"
        );
        assert!((90..=100).contains(&after.rx_window.expected), "{after:?}");
        assert_eq!(after.rx_loss, 0.0);
        assert_eq!(after.rx_total.lost, 40, "the total keeps it: {after:?}");
        assert_eq!(after.rx_total.expected, 600 + 40);
        assert_eq!(after.rx_frames, 600);
    }

    #[test]
    fn a_late_frame_gives_its_gap_back() {
        let mut h = LinkHealth::new(WINDOW);
        receive(&mut h, &header(1, 1, 1), 0);
        receive(&mut h, &header(1, 3, 3), 10);
        assert_eq!(h.view(10, Default::default()).rx_window.lost, 1);
        receive(&mut h, &header(1, 2, 2), 20);
        let v = h.view(20, Default::default());
        assert_eq!((v.rx_window.lost, v.rx_window.expected), (0, 3), "{v:?}");
        assert_eq!((v.rx_total.lost, v.rx_total.expected), (0, 3));
    }

    #[test]
    fn a_reboot_resets_the_receive_window_and_is_an_event() {
        for new_epoch in [true, false] {
            let mut h = LinkHealth::new(WINDOW);
            let mut s = Stream::new(7);
            for k in 0..20_000u64 {
                assert_eq!(receive(&mut h, &s.next(0), k * 10), None);
            }
            // The blimp reboots: its seq starts again (in a new epoch, or the same one with
            // a counter that kept counting).
            let mut r = if new_epoch {
                Stream::new(8)
            } else {
                Stream {
                    epoch: 7,
                    counter: s.counter + 1,
                    seq: 0,
                }
            };
            let first = r.next(0);
            let ev = receive(&mut h, &first, 200_000);
            assert!(
                matches!(ev, Some(Output::Restarted(_))),
                "new epoch {new_epoch}: {ev:?}"
            );
            for k in 1..100u64 {
                assert_eq!(receive(&mut h, &r.next(0), 200_000 + k * 10), None);
            }
            let v = h.view(201_000, Default::default());
            assert_eq!(v.rx_frames, 20_100, "counts keep moving: {v:?}");
            assert_eq!(v.rx_total.lost, 0, "no loss spike: {v:?}");
            assert_eq!(v.rx_window.lost, 0);
            assert_eq!(v.duplicates, 0, "nothing taken for a replay: {v:?}");
            assert_eq!(h.restarts(), 1);
        }
    }

    #[test]
    fn a_long_silence_is_loss_not_a_reboot() {
        // Positive control of the restart test: a real gap (the counter moved as far) is
        // loss, and a late frame a few seqs back fills its place in the gap.
        let mut h = LinkHealth::new(WINDOW);
        let mut s = Stream::new(1);
        for k in 0..100u64 {
            receive(&mut h, &s.next(0), k * 10);
        }
        assert_eq!(receive(&mut h, &s.next(500), 5_000), None);
        let resend = header(1, s.counter + 1, s.seq.wrapping_sub(3));
        assert_eq!(receive(&mut h, &resend, 5_010), None);
        let v = h.view(5_010, Default::default());
        assert_eq!((v.rx_total.lost, v.rx_frames), (499, 102), "{v:?}");
        assert_eq!(h.restarts(), 0);
    }

    #[test]
    fn unacknowledged_sends_are_tx_loss_over_the_window() {
        let mut h = LinkHealth::new(WINDOW);
        let mut s = Stream::new(1);
        // 20 sends at t = 0..1.9 s; the blimp acknowledges every other one.
        for k in 0..20u16 {
            let seq = h.next_seq();
            h.handle(Input::Sent { seq }, u64::from(k) * 100);
            if k % 2 == 0 {
                let mut a = s.next(0);
                a.ack = seq;
                a.ack_bits = 1;
                receive(&mut h, &a, u64::from(k) * 100 + 5);
            }
        }
        h.handle(Input::Tick, 4_000);
        let v = h.view(4_000, Default::default());
        assert_eq!((v.tx_window.lost, v.tx_window.expected), (10, 20), "{v:?}");
        assert_eq!(v.tx_loss, 0.5);
        assert_eq!(v.tx_total, v.tx_window);
        h.handle(Input::Tick, 30_000);
        let v = h.view(30_000, Default::default());
        assert_eq!(v.tx_window, api::LossCounts::default(), "left the window");
        assert_eq!((v.tx_total.lost, v.tx_total.expected), (10, 20));
    }

    #[test]
    fn a_blimp_that_never_acknowledges_shows_no_tx_loss() {
        let mut h = LinkHealth::new(WINDOW);
        for k in 0..10 {
            let seq = h.next_seq();
            h.handle(Input::Sent { seq }, k * 100);
        }
        h.handle(Input::Tick, 5_000);
        let v = h.view(5_000, Default::default());
        assert_eq!(v.tx_frames, 10);
        assert_eq!(v.tx_total, api::LossCounts::default());
        assert_eq!(v.tx_loss, 0.0);
    }
}
