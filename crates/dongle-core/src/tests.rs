//! Host tests: a fake radio (a driver peer table with esp-radio's limits) and a fake serial
//! stream (bytes framed by mochi-proto, decoded back by the host's decoder).

extern crate std;

use super::*;
use mochi_proto::frame::{FrameDecoder, encode_to_array};
use mochi_proto::serial::Priority;
use std::collections::BTreeSet;
use std::vec::Vec;

fn mac(i: u8) -> Mac {
    Mac([0x02, 0, 0, 0, 1, i])
}

fn payload(b: &[u8]) -> Payload {
    let mut p = Payload::new();
    let _ = p.extend_from_slice(b);
    p
}

fn send(dst: Dest, priority: Priority, seq: u16) -> HostToDongle {
    HostToDongle::Send(SendRequest {
        dst,
        priority,
        seq,
        payload: payload(&[seq as u8; 20]),
    })
}

/// The host's side of the serial line.
struct Host {
    dec: FrameDecoder<DongleToHost>,
}

impl Host {
    fn new() -> Self {
        Self {
            dec: FrameDecoder::new(),
        }
    }
    fn write(&self, d: &mut Dongle, m: &HostToDongle, now: u64) {
        let (buf, n) = encode_to_array(m).unwrap();
        d.on_serial(&buf[..n], now);
    }
    fn read(&mut self, d: &mut Dongle) -> Vec<DongleToHost> {
        let mut out = Vec::new();
        let mut buf = [0u8; MAX_FRAME];
        while let Some(n) = d.poll_serial(&mut buf) {
            self.dec.feed_slice(&buf[..n], |r| out.push(r.unwrap()));
        }
        out
    }
}

/// esp-radio's peer table: at most 20 entries, one of them the broadcast peer.
struct FakeRadio {
    peers: BTreeSet<Mac>,
    sent: Vec<Transmit>,
    channel: u8,
    /// Which MACs acknowledge.
    present: BTreeSet<Mac>,
}

impl FakeRadio {
    fn new() -> Self {
        Self {
            peers: BTreeSet::new(),
            sent: Vec::new(),
            channel: 0,
            present: BTreeSet::new(),
        }
    }
    /// Runs the radio until the dongle has nothing more to send.
    fn drain(&mut self, d: &mut Dongle, now: u64) {
        while let Some(op) = d.poll_radio(now) {
            match op {
                RadioOp::SetChannel(c) => self.channel = c,
                RadioOp::ClearPeers => self.peers.clear(),
                RadioOp::RemovePeer(m) => {
                    assert!(
                        self.peers.remove(&m),
                        "removed a peer the driver does not have"
                    );
                }
                RadioOp::Transmit(t) => {
                    if let Some(m) = t.remove_peer {
                        assert!(self.peers.remove(&m));
                    }
                    if let Some(m) = t.add_peer {
                        self.peers.insert(m);
                    }
                    assert!(self.peers.len() <= PEER_SLOTS, "driver table overflow");
                    let result = if t.is_broadcast() {
                        RadioResult::Ok
                    } else {
                        assert!(
                            self.peers.contains(&t.dst),
                            "unicast to a peer not in the driver table"
                        );
                        if self.present.contains(&t.dst) {
                            RadioResult::Ok
                        } else {
                            RadioResult::NoAck
                        }
                    };
                    self.sent.push(t);
                    d.on_radio_done(result);
                }
            }
        }
    }
}

fn dongle() -> Dongle {
    Dongle::new(DongleConfig::new(Mac([0x02, 0xd0, 0, 0, 0, 1])), 0)
}

#[test]
fn says_hello_at_boot_and_on_request_and_answers_ping_and_stats() {
    let mut d = dongle();
    let mut h = Host::new();
    let m = h.read(&mut d);
    assert!(
        matches!(m.as_slice(), [DongleToHost::Hello(hello)] if hello.peer_slots == 19 && hello.channel == 1)
    );
    h.write(&mut d, &HostToDongle::HelloRequest, 5);
    h.write(&mut d, &HostToDongle::Ping { nonce: 77 }, 5);
    h.write(&mut d, &HostToDongle::StatsRequest, 1234);
    let m = h.read(&mut d);
    assert!(matches!(m[0], DongleToHost::Hello(_)));
    assert_eq!(m[1], DongleToHost::Pong { nonce: 77 });
    assert!(matches!(m[2], DongleToHost::Stats(s) if s.uptime_ms == 1234));
}

#[test]
fn full_queue_drops_and_counts_per_class() {
    let mut d = dongle();
    let mut h = Host::new();
    h.read(&mut d);
    for seq in 0..(QUEUE_DEPTH as u16 + 3) {
        h.write(&mut d, &send(Dest::Broadcast, Priority::Bulk, seq), 0);
    }
    h.write(&mut d, &send(Dest::Broadcast, Priority::Param, 100), 0);
    let m = h.read(&mut d);
    let full: Vec<u16> = m
        .iter()
        .filter_map(|x| match x {
            DongleToHost::SendStatus {
                seq,
                status: SendStatusCode::QueueFull,
            } => Some(*seq),
            _ => None,
        })
        .collect();
    assert_eq!(full, [8, 9, 10]);
    let s = d.stats(0);
    assert_eq!(s.queue_drops, [0, 0, 0, 0, 3]);
    assert_eq!(d.queue_lengths(), [0, 0, 0, 1, QUEUE_DEPTH]);
}

#[test]
fn higher_classes_go_first_and_estop_preempts() {
    let mut d = dongle();
    let mut h = Host::new();
    let mut r = FakeRadio::new();
    r.drain(&mut d, 0);
    h.read(&mut d);
    h.write(&mut d, &send(Dest::Broadcast, Priority::Bulk, 1), 0);
    h.write(&mut d, &send(Dest::Broadcast, Priority::Param, 2), 0);
    h.write(&mut d, &send(Dest::Broadcast, Priority::Manual, 3), 0);
    h.write(&mut d, &send(Dest::Broadcast, Priority::EStop, 4), 0);
    h.write(&mut d, &send(Dest::Broadcast, Priority::Command, 5), 0);
    r.drain(&mut d, 1);
    let order: Vec<u8> = r.sent.iter().map(|t| t.payload[0]).collect();
    assert_eq!(order, [4, 3, 5, 2, 1]);
}

#[test]
fn radio_results_map_to_send_status() {
    let mut d = dongle();
    let mut h = Host::new();
    let mut r = FakeRadio::new();
    r.present.insert(mac(1));
    r.drain(&mut d, 0);
    h.read(&mut d);
    h.write(
        &mut d,
        &send(Dest::Unicast(mac(1)), Priority::Command, 1),
        0,
    );
    h.write(
        &mut d,
        &send(Dest::Unicast(mac(2)), Priority::Command, 2),
        0,
    );
    h.write(&mut d, &send(Dest::Broadcast, Priority::Command, 3), 0);
    r.drain(&mut d, 0);
    // A driver error.
    h.write(&mut d, &send(Dest::Broadcast, Priority::Command, 4), 0);
    if let Some(RadioOp::Transmit(_)) = d.poll_radio(0) {
        d.on_radio_done(RadioResult::Error);
    }
    let st: Vec<_> = h
        .read(&mut d)
        .into_iter()
        .filter_map(|m| match m {
            DongleToHost::SendStatus { seq, status } => Some((seq, status)),
            _ => None,
        })
        .collect();
    assert_eq!(
        st,
        [
            (1, SendStatusCode::Acked),
            (2, SendStatusCode::NoAck),
            (3, SendStatusCode::Acked),
            (4, SendStatusCode::RadioError)
        ]
    );
    let s = d.stats(0);
    assert_eq!((s.tx, s.tx_fail), (2, 2));
    // Only one transmission at a time.
    h.write(&mut d, &send(Dest::Broadcast, Priority::Command, 5), 0);
    h.write(&mut d, &send(Dest::Broadcast, Priority::Command, 6), 0);
    assert!(matches!(d.poll_radio(0), Some(RadioOp::Transmit(_))));
    assert!(d.busy());
    assert_eq!(d.poll_radio(0), None);
}

#[test]
fn peer_cache_under_forty_blimps() {
    let mut d = dongle();
    let mut h = Host::new();
    let mut r = FakeRadio::new();
    for i in 0..40 {
        r.present.insert(mac(i));
    }
    r.present.insert(mac(200));
    r.drain(&mut d, 0);
    h.read(&mut d);
    // Pin blimp 39 (a blimp in Manual).
    h.write(&mut d, &HostToDongle::PinPeer { mac: mac(39) }, 0);
    // Ten rounds of one frame to each of 40 blimps, 40 frames every 100 ms.
    let mut now = 0;
    let mut seq = 0u16;
    let mut acked = 0;
    let mut count_acked = |m: Vec<DongleToHost>| {
        acked += m
            .iter()
            .filter(|m| {
                matches!(
                    m,
                    DongleToHost::SendStatus {
                        status: SendStatusCode::Acked,
                        ..
                    }
                )
            })
            .count();
    };
    for _round in 0..10 {
        for i in 0..40u8 {
            h.write(
                &mut d,
                &send(Dest::Unicast(mac(i)), Priority::Bulk, seq),
                now,
            );
            seq = seq.wrapping_add(1);
            r.drain(&mut d, now);
            count_acked(h.read(&mut d));
            now += 2;
        }
        now += 20;
        assert!(d.peers().count() <= PEER_SLOTS);
        assert!(
            d.peers().any(|(m, pinned)| m == mac(39) && pinned),
            "pinned peer kept"
        );
    }
    // Everything was sent, each frame either by unicast to a cached peer or by broadcast.
    assert_eq!(r.sent.len(), 400);
    let unicast = r.sent.iter().filter(|t| !t.is_broadcast()).count();
    let fallback = d.extra_stats().broadcast_fallbacks as usize;
    assert_eq!(unicast + fallback, 400);
    assert!(unicast >= 19 * 10 / 2, "the cache is used: {unicast}");
    assert!(fallback > 0, "the rest goes by broadcast");
    // Pinned 39 always went by unicast.
    assert_eq!(r.sent.iter().filter(|t| t.dst == mac(39)).count(), 10);
    // Eviction: an idle cached peer gives its slot to a newcomer.
    let before = d.extra_stats().evictions;
    now += 10_000;
    h.write(
        &mut d,
        &send(Dest::Unicast(mac(200)), Priority::Bulk, 9999),
        now,
    );
    r.drain(&mut d, now);
    assert_eq!(d.extra_stats().evictions, before + 1);
    assert_eq!(r.sent.last().map(|t| t.dst), Some(mac(200)));
    count_acked(h.read(&mut d));
    assert_eq!(acked, 401);
    assert_eq!(d.extra_stats().serial_out_drops, 0);
}

#[test]
fn pins_fill_the_cache_and_then_refuse() {
    let mut d = dongle();
    let mut h = Host::new();
    h.read(&mut d);
    for i in 0..20u8 {
        h.write(&mut d, &HostToDongle::PinPeer { mac: mac(i) }, 0);
    }
    assert_eq!(d.peers().filter(|p| p.1).count(), PEER_SLOTS);
    let m = h.read(&mut d);
    assert!(matches!(
        m.as_slice(),
        [DongleToHost::Log {
            level: LogLevel::Warn,
            ..
        }]
    ));
    // Unpin one: a newcomer can take its slot once it is idle.
    h.write(&mut d, &HostToDongle::UnpinPeer { mac: mac(3) }, 0);
    let mut r = FakeRadio::new();
    h.write(
        &mut d,
        &send(Dest::Unicast(mac(100)), Priority::Command, 1),
        10_000,
    );
    r.drain(&mut d, 10_000);
    assert_eq!(r.sent[0].dst, mac(100));
    assert!(!d.peers().any(|p| p.0 == mac(3)));
}

#[test]
fn burst_of_serial_garbage_is_counted_and_survived() {
    let mut d = dongle();
    let mut h = Host::new();
    h.read(&mut d);
    // Pseudo-random garbage, with and without delimiters, then a valid request.
    let mut x: u32 = 12345;
    let mut junk = Vec::new();
    for _ in 0..5000 {
        x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
        junk.push((x >> 16) as u8);
    }
    d.on_serial(&junk, 0);
    d.on_serial(&[0], 0);
    h.write(&mut d, &HostToDongle::Ping { nonce: 9 }, 0);
    let m = h.read(&mut d);
    assert!(m.contains(&DongleToHost::Pong { nonce: 9 }));
    assert!(d.stats(0).serial_errors > 0);
}

#[test]
fn received_frames_are_forwarded_unchanged() {
    let mut d = dongle();
    let mut h = Host::new();
    h.read(&mut d);
    d.on_radio_rx(mac(5), -40, &[1, 2, 3]);
    d.on_radio_rx(mac(5), -40, &[0u8; 251]);
    let m = h.read(&mut d);
    assert_eq!(
        m[0],
        DongleToHost::Received {
            src: mac(5),
            rssi: -40,
            payload: payload(&[1, 2, 3])
        }
    );
    assert!(matches!(
        m[1],
        DongleToHost::Log {
            level: LogLevel::Warn,
            ..
        }
    ));
    assert_eq!(d.stats(0).rx, 2);
}

#[test]
fn reboot_clears_cache_and_queues_and_says_hello_again() {
    let mut d = dongle();
    let mut h = Host::new();
    let mut r = FakeRadio::new();
    r.drain(&mut d, 0);
    h.read(&mut d);
    h.write(&mut d, &HostToDongle::SetChannel { channel: 6 }, 0);
    h.write(&mut d, &send(Dest::Unicast(mac(1)), Priority::Bulk, 1), 0);
    r.drain(&mut d, 0);
    assert_eq!(r.channel, 6);
    for s in 2..6 {
        h.write(&mut d, &send(Dest::Unicast(mac(1)), Priority::Bulk, s), 0);
    }
    h.read(&mut d);
    h.write(&mut d, &HostToDongle::Reboot, 500);
    let m = h.read(&mut d);
    assert!(matches!(m.as_slice(), [DongleToHost::Hello(hl)] if hl.channel == 1));
    assert_eq!(d.queue_lengths(), [0; 5]);
    assert_eq!(d.peers().count(), 0);
    r.drain(&mut d, 500);
    assert!(r.peers.is_empty());
    assert_eq!(r.channel, 1);
    assert_eq!(d.stats(600).uptime_ms, 100);
    assert_eq!(d.extra_stats().reboots, 1);
}

#[test]
fn bad_channel_is_refused() {
    let mut d = dongle();
    let mut h = Host::new();
    h.read(&mut d);
    h.write(&mut d, &HostToDongle::SetChannel { channel: 14 }, 0);
    assert_eq!(d.channel(), 1);
    assert!(matches!(
        h.read(&mut d).as_slice(),
        [DongleToHost::Log { .. }]
    ));
}

proptest::proptest! {
    #[test]
    fn never_panics_on_any_serial_input(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..2000)) {
        let mut d = dongle();
        d.on_serial(&bytes, 0);
        let mut r = FakeRadio::new();
        r.drain(&mut d, 1);
        let mut buf = [0u8; MAX_FRAME];
        while d.poll_serial(&mut buf).is_some() {}
    }
}

/// A host that falls behind while the channel is busy: the serial out queue fills with
/// received frames. The outcome of every send still reaches the host (the station's pacer
/// counts its frames in flight by them); a received frame makes room, the oldest first.
#[test]
fn a_full_serial_queue_drops_received_frames_never_send_outcomes() {
    let mut d = dongle();
    let mut h = Host::new();
    let mut r = FakeRadio::new();
    h.read(&mut d);
    // Positive control: with room, a receive and an outcome both arrive, nothing is dropped.
    d.on_radio_rx(mac(1), -40, &[0xAA; 30]);
    h.write(&mut d, &send(Dest::Broadcast, Priority::Manual, 1), 0);
    r.drain(&mut d, 0);
    let m = h.read(&mut d);
    assert!(matches!(m[0], DongleToHost::Received { .. }));
    assert!(matches!(
        m[1],
        DongleToHost::SendStatus {
            seq: 1,
            status: SendStatusCode::Acked
        }
    ));
    assert_eq!(d.extra_stats().serial_out_drops, 0);

    // The flood: more received frames than the queue holds, a log line among them.
    d.on_radio_rx(mac(1), -40, &[0u8; 300]); // too long: logged
    for i in 0..(SERIAL_OUT_DEPTH as u8 + 4) {
        d.on_radio_rx(mac(1), -40, &[i; 30]);
    }
    for seq in 10..14u16 {
        h.write(&mut d, &send(Dest::Broadcast, Priority::Manual, seq), 0);
        r.drain(&mut d, 0);
    }
    h.write(&mut d, &HostToDongle::Ping { nonce: 5 }, 0);
    let m = h.read(&mut d);
    assert_eq!(m.len(), SERIAL_OUT_DEPTH);
    let acked: Vec<u16> = m
        .iter()
        .filter_map(|x| match x {
            DongleToHost::SendStatus { seq, .. } => Some(*seq),
            _ => None,
        })
        .collect();
    assert_eq!(acked, [10, 11, 12, 13], "every outcome reaches the host");
    assert_eq!(m.last(), Some(&DongleToHost::Pong { nonce: 5 }));
    // The log line went first, then the oldest received frames; the newest are kept in order.
    assert!(!m.iter().any(|x| matches!(x, DongleToHost::Log { .. })));
    let firsts: Vec<u8> = m
        .iter()
        .filter_map(|x| match x {
            DongleToHost::Received { payload, .. } => payload.first().copied(),
            _ => None,
        })
        .collect();
    let kept = SERIAL_OUT_DEPTH - 5; // 4 outcomes and the pong
    let expected: Vec<u8> =
        ((SERIAL_OUT_DEPTH + 4 - kept) as u8..(SERIAL_OUT_DEPTH as u8 + 4)).collect();
    assert_eq!(firsts, expected);
    // Every message that did not reach the host is counted.
    let offered = 1 + (SERIAL_OUT_DEPTH + 4) + 4 + 1;
    assert_eq!(
        d.extra_stats().serial_out_drops as usize,
        offered - SERIAL_OUT_DEPTH
    );
}
