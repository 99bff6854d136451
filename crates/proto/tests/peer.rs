//! Per-peer seq/ack bookkeeping, duplicate suppression, loss estimate and backoff timing.

#![allow(clippy::unwrap_used)] // tests may unwrap

use mochi_proto::auth::{Key, ReplayWindow, TxCounter, open_checked};
use mochi_proto::ids::STATION_ID;
use mochi_proto::peer::*;
use mochi_proto::radio::{Body, Header, MAX_RADIO_FRAME};
use proptest::prelude::*;

fn hdr(seq: u16, ack: u16, ack_bits: u32) -> Header {
    let mut h = Header::new(1, 7, STATION_ID, 1, 0);
    h.seq = seq;
    h.ack = ack;
    h.ack_bits = ack_bits;
    h
}

#[test]
fn ack_fields_describe_what_was_received() {
    let mut rx = PeerLink::new();
    assert_eq!(rx.ack_fields(), (0, 0), "nothing received: no acks");
    for s in [0u16, 1, 2, 4] {
        assert_eq!(rx.on_seq(s), RxVerdict::New);
    }
    let (ack, bits) = rx.ack_fields();
    assert_eq!(ack, 4);
    assert_eq!(bits, 0b11101, "4, 2, 1, 0 received; 3 missing");
    assert!(PeerLink::is_acked_by(2, ack, bits));
    assert!(!PeerLink::is_acked_by(3, ack, bits));
    assert!(
        !PeerLink::is_acked_by(5, ack, bits),
        "future seq never acked"
    );
    // The late seq 3 fills the hole.
    assert_eq!(rx.on_seq(3), RxVerdict::New);
    assert_eq!(rx.ack_fields(), (4, 0b11111));
    assert_eq!(rx.stats().lost, 0);
}

#[test]
fn duplicates_and_stale_seqs_are_suppressed() {
    let mut rx = PeerLink::new();
    assert_eq!(rx.on_seq(10), RxVerdict::New);
    assert_eq!(rx.on_seq(10), RxVerdict::Duplicate);
    assert_eq!(rx.on_seq(50), RxVerdict::New);
    assert_eq!(rx.on_seq(10), RxVerdict::TooOld);
    assert_eq!(rx.stats().duplicates, 2);
}

#[test]
fn seq_wraps_around() {
    let mut tx = PeerLink::new();
    let mut rx = PeerLink::new();
    let mut last = 0;
    for _ in 0..70_000u32 {
        last = tx.next_seq();
        assert_eq!(rx.on_seq(last), RxVerdict::New);
    }
    assert_eq!(last, (70_000u32 - 1) as u16);
    assert_eq!(rx.ack_fields(), (last, u32::MAX));
    assert_eq!(rx.stats().lost, 0);
    assert!(seq_newer(0, 65535));
    assert!(!seq_newer(65535, 0));
}

#[test]
fn a_rebooted_peer_restarting_at_seq_0_is_heard() {
    let mut rx = PeerLink::new();
    let mut h = hdr(0, 0, 0);
    h.epoch = 4;
    for s in 0..500u16 {
        h.seq = s;
        assert_eq!(rx.receive(&h).verdict, RxVerdict::New);
    }
    // Same epoch, old seq: a duplicate.
    h.seq = 0;
    assert_eq!(rx.receive(&h).verdict, RxVerdict::TooOld);
    // The peer reboots: new epoch, seq from 0 again.
    h.epoch = 5;
    assert_eq!(rx.receive(&h).verdict, RxVerdict::New);
    assert_eq!(rx.ack_fields(), (0, 1));
    h.seq = 1;
    assert_eq!(rx.receive(&h).verdict, RxVerdict::New);
}

#[test]
fn acks_release_outstanding_frames() {
    let mut a = PeerLink::new();
    let mut b = PeerLink::new();
    let mut seqs = Vec::new();
    for _ in 0..6 {
        let s = a.next_seq();
        a.track(s, 0).unwrap();
        seqs.push(s);
    }
    for s in [0u16, 2, 4] {
        b.on_seq(s);
    }
    let (ack, bits) = b.ack_fields();
    let out = a.receive(&hdr(b.next_seq(), ack, bits));
    assert_eq!(out.verdict, RxVerdict::New);
    let mut acked: Vec<u16> = out.acked.iter().copied().collect();
    acked.sort();
    assert_eq!(acked, vec![0, 2, 4]);
    let mut left: Vec<u16> = a.outstanding().collect();
    left.sort();
    assert_eq!(left, vec![1, 3, 5]);
    assert_eq!(a.stats().acked, 3);
}

#[test]
fn retransmission_backs_off_exponentially_then_gives_up() {
    let backoff = Backoff {
        base_ms: 40,
        max_ms: 200,
        max_attempts: 4,
    };
    let mut a = PeerLink::with_backoff(backoff);
    let s = a.next_seq();
    a.track(s, 1000).unwrap();
    assert_eq!(a.next_deadline(), Some(1040));
    assert_eq!(a.poll(1039), None);
    assert_eq!(a.poll(1040), Some(TxEvent::Resend { seq: s, attempt: 2 }));
    assert_eq!(a.poll(1040), None, "not due again yet");
    assert_eq!(a.next_deadline(), Some(1040 + 80));
    assert_eq!(a.poll(1120), Some(TxEvent::Resend { seq: s, attempt: 3 }));
    assert_eq!(a.next_deadline(), Some(1120 + 160));
    assert_eq!(a.poll(1280), Some(TxEvent::Resend { seq: s, attempt: 4 }));
    assert_eq!(a.next_deadline(), Some(1280 + 200), "capped at max_ms");
    assert_eq!(a.poll(1480), Some(TxEvent::GiveUp { seq: s }));
    assert_eq!(a.next_deadline(), None);
    assert_eq!(a.stats().resent, 3);
    assert_eq!(a.stats().given_up, 1);
    assert_eq!(backoff.delay(1), 40);
    assert_eq!(backoff.delay(200), 200, "no overflow for large attempts");
}

#[test]
fn outstanding_table_is_bounded() {
    let mut a = PeerLink::new();
    for _ in 0..MAX_OUTSTANDING {
        let s = a.next_seq();
        a.track(s, 0).unwrap();
    }
    let s = a.next_seq();
    assert_eq!(a.track(s, 0), Err(TrackError::Full));
}

#[test]
fn loss_is_estimated_from_sequence_gaps() {
    let mut rx = PeerLink::new();
    for s in (0u16..400).step_by(2) {
        rx.on_seq(s);
    }
    assert_eq!(rx.stats().lost, 199);
    assert!((rx.loss() - 0.5).abs() < 0.1, "loss {}", rx.loss());
    let mut good = PeerLink::new();
    for s in 0u16..400 {
        good.on_seq(s);
    }
    assert!(good.loss() < 0.01);
}

fn key() -> Key {
    Key::new([7; 32])
}

proptest! {
    /// Over a lossy link, with retransmissions driven by `poll`, every reliable message is
    /// acted on exactly once and every one is eventually acknowledged.
    #[test]
    fn reliable_delivery_over_a_lossy_link(
        loss in proptest::collection::vec(any::<bool>(), 400),
        n_msgs in 1usize..12,
    ) {
        let mut loss = loss.into_iter().cycle();
        let mut drop = move || loss.next().unwrap_or(false);
        let mut st = PeerLink::with_backoff(Backoff { base_ms: 10, max_ms: 40, max_attempts: 50 });
        let mut bl = PeerLink::new();
        let mut st_ctr = TxCounter::new(1);
        let mut bl_ctr = TxCounter::new(1);
        let mut bl_window = ReplayWindow::new();
        let mut st_window = ReplayWindow::new();
        let mut acted = Vec::new();
        let mut bodies = std::collections::HashMap::new();
        let mut acked = Vec::new();
        let mut out = [0u8; MAX_RADIO_FRAME];

        for i in 0..n_msgs {
            let body = Body::ParamTable { page: i as u8 };
            let (n, seq) = st.seal_new(&key().keyed(), &mut st_ctr, 1, STATION_ID, 7, &body, &mut out).unwrap();
            st.track(seq, 0).unwrap();
            bodies.insert(seq, body);
            if !drop() {
                let (h, b) = open_checked(&key(), &out[..n], &mut bl_window).unwrap();
                if bl.receive(&h).verdict == RxVerdict::New {
                    acted.push(b);
                }
            }
        }
        let mut now = 0u64;
        for _ in 0..2000 {
            now += 5;
            // Blimp answers with an Ack frame every tick (it may be lost too).
            let (n, _) = bl.seal_new(&key().keyed(), &mut bl_ctr, 1, 7, STATION_ID, &Body::Ack, &mut out).unwrap();
            if !drop() {
                let (h, _) = open_checked(&key(), &out[..n], &mut st_window).unwrap();
                acked.extend(st.receive(&h).acked.iter().copied());
            }
            while let Some(ev) = st.poll(now) {
                match ev {
                    TxEvent::Resend { seq, .. } => {
                        let body = &bodies[&seq];
                        let n = st.seal_resend(&key().keyed(), &mut st_ctr, 1, STATION_ID, 7, seq, body, &mut out).unwrap();
                        if !drop() {
                            let (h, b) = open_checked(&key(), &out[..n], &mut bl_window).unwrap();
                            prop_assert_eq!(h.seq, seq);
                            if bl.receive(&h).verdict == RxVerdict::New {
                                acted.push(b);
                            }
                        }
                    }
                    TxEvent::GiveUp { seq } => prop_assert!(false, "gave up on {}", seq),
                }
            }
            if st.outstanding().next().is_none() {
                break;
            }
        }
        prop_assert_eq!(st.outstanding().count(), 0, "all acknowledged");
        acked.sort();
        acked.dedup();
        prop_assert_eq!(acked.len(), n_msgs);
        let mut pages: Vec<u8> = acted.iter().map(|b| match b {
            Body::ParamTable { page } => *page,
            _ => 255,
        }).collect();
        let total = pages.len();
        pages.sort();
        pages.dedup();
        prop_assert_eq!(total, n_msgs, "each message acted on exactly once");
        prop_assert_eq!(pages.len(), n_msgs);
    }
}

/// A header of a stream whose counter and seq move together (every new seq a new counter).
fn counted(epoch: u32, counter: u32, seq: u16) -> Header {
    let mut h = hdr(seq, 0, 0);
    h.epoch = epoch;
    h.counter = counter;
    h
}

#[test]
fn a_restart_resets_the_receive_window_and_says_why() {
    // A new epoch.
    let mut rx = PeerLink::new();
    for s in 1..=1000u16 {
        assert_eq!(rx.receive(&counted(4, u32::from(s), s)).restart, None);
    }
    let o = rx.receive(&counted(5, 1, 1));
    assert_eq!(o.restart, Some(RxRestart::Epoch { from: 4, to: 5 }));
    assert_eq!(o.verdict, RxVerdict::New);
    assert_eq!(rx.stats().lost, 0, "a reboot is no loss");
    // The same epoch, the seq far behind with a newer counter: the numbering started again.
    let mut rx = PeerLink::new();
    for s in 1..=1000u16 {
        rx.receive(&counted(4, u32::from(s), s));
    }
    let o = rx.receive(&counted(4, 1001, 1));
    assert_eq!(o.restart, Some(RxRestart::Sequence { from: 1000, to: 1 }));
    assert_eq!(rx.stats().duplicates, 0);
    // The seq far ahead of what the counter moved: also a restart, not 30 000 lost frames.
    let mut rx = PeerLink::new();
    for s in 1..=10u16 {
        rx.receive(&counted(4, u32::from(s), s));
    }
    let o = rx.receive(&counted(4, 12, 30_000));
    assert!(
        matches!(o.restart, Some(RxRestart::Sequence { .. })),
        "{o:?}"
    );
    assert_eq!(rx.stats().lost, 0);
}

#[test]
fn gaps_and_retransmissions_are_no_restart() {
    let mut rx = PeerLink::new();
    for s in 1..=100u16 {
        rx.receive(&counted(4, u32::from(s), s));
    }
    // 50 frames lost: the counter moved as far as the seq.
    let o = rx.receive(&counted(4, 151, 151));
    assert_eq!(o.restart, None);
    assert_eq!(rx.stats().lost, 50);
    // A retransmission of a seq a little behind, with a fresh counter: a duplicate.
    let o = rx.receive(&counted(4, 152, 140));
    assert_eq!((o.restart, o.verdict), (None, RxVerdict::New));
    let o = rx.receive(&counted(4, 153, 140));
    assert_eq!((o.restart, o.verdict), (None, RxVerdict::Duplicate));
}
