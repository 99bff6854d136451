//! The air between dongles and blimps: ESP-NOW channels with airtime, loss, duplication,
//! reordering and latency.
//!
//! Each Wi-Fi channel is one shared medium: a transmission starts when the channel is free
//! and occupies it for its airtime, `overhead + 8 µs/byte` at 1 Mbps. The unicast overhead
//! (preamble, MAC header, SIFS, ACK, mean backoff) is chosen so that a typical 100-byte
//! unicast takes ≈ 1.67 ms, i.e. ≈ 600 unicast frames/s per channel. A unicast is retried at
//! the MAC layer when its frame or its ACK is lost; a unicast to a MAC that is not on the
//! channel burns `absent_burn` (≈ 20 ms) of air before it reports no-ACK. A blimp's radio
//! holds a short transmit queue: a blimp frame that would wait more than `queue` (20 ms)
//! for the air is dropped at the sender and counted, so an overloaded channel stays full
//! without a backlog that grows for ever. A dongle sends one frame at a time and waits for
//! its end, so its queue never overflows: its frame waits for the air. Receivers lose
//! frames independently with `loss`; a delivered frame is duplicated with `dup` and delayed
//! by an extra 2–20 ms (so it arrives after later frames) with `reorder`.

use crate::rng::{Rng, RngExt};
use mochi_proto::ids::Mac;
use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};

/// Air configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct AirConfig {
    /// Probability a receiver misses a frame (each attempt).
    pub loss: f64,
    /// Probability a delivered frame is delivered twice.
    pub dup: f64,
    /// Probability a delivered frame is delayed past later ones.
    pub reorder: f64,
    /// Propagation and driver latency, µs.
    pub latency_us: u64,
    /// Per-byte airtime, µs (1 Mbps → 8).
    pub us_per_byte: u64,
    /// Fixed airtime of a unicast attempt including its ACK, µs.
    pub unicast_overhead_us: u64,
    /// Fixed airtime of a broadcast, µs.
    pub broadcast_overhead_us: u64,
    /// MAC-layer attempts of a unicast before giving up.
    pub attempts: u32,
    /// Air burnt by a unicast to an absent MAC before no-ACK, µs.
    pub absent_burn_us: u64,
    /// Longest a blimp's frame waits for the air before the blimp's transmit queue
    /// overflows and drops it, µs.
    pub queue_us: u64,
}

impl Default for AirConfig {
    fn default() -> Self {
        Self {
            loss: 0.0,
            dup: 0.0,
            reorder: 0.0,
            latency_us: 300,
            us_per_byte: 8,
            unicast_overhead_us: 870,
            broadcast_overhead_us: 550,
            attempts: 4,
            absent_burn_us: 20_000,
            queue_us: 20_000,
        }
    }
}

/// A node on the air.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Node {
    /// Simulated dongle (index).
    Dongle(usize),
    /// Simulated blimp (index).
    Blimp(usize),
}

/// Something the air does at a given time.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum AirEvent {
    /// A frame reaches a node.
    Deliver {
        /// Receiver.
        to: Node,
        /// Sender's MAC.
        src: Mac,
        /// Signal strength, dBm.
        rssi: i8,
        /// The frame.
        payload: Vec<u8>,
    },
    /// A node's transmission finished (unicast: `acked` tells whether an ACK came back).
    TxDone {
        /// The sender.
        node: Node,
        /// Acknowledged (broadcast: always true).
        acked: bool,
    },
}

/// Per-channel counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ChannelStats {
    /// Air occupied, µs.
    pub busy_us: u64,
    /// Transmissions (not attempts).
    pub frames: u64,
    /// Unicast attempts, retries included.
    pub attempts: u64,
    /// Unicasts that got no ACK.
    pub no_ack: u64,
    /// Receptions dropped by loss.
    pub lost: u64,
    /// Blimp frames dropped at the sender: the channel was busy for longer than the
    /// transmit queue holds.
    pub dropped: u64,
}

/// The air of the whole arena.
#[derive(Debug)]
pub struct Air {
    /// Configuration.
    pub cfg: AirConfig,
    rng: Rng,
    busy_until: BTreeMap<u8, u64>,
    stats: BTreeMap<u8, ChannelStats>,
    queue: BinaryHeap<Reverse<(u64, u64, AirEvent)>>,
    order: u64,
}

/// Outcome of [`Air::transmit`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TxResult {
    /// When the transmission (retries included) ends, µs.
    pub end_us: u64,
    /// Acknowledged (broadcast: always true).
    pub acked: bool,
}

/// One frame put on the air.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a> {
    /// The sender.
    pub from: Node,
    /// The sender's MAC.
    pub src: Mac,
    /// Destination MAC ([`Mac::BROADCAST`] for broadcast).
    pub dst: Mac,
    /// The bytes.
    pub payload: &'a [u8],
}

/// A listener on a channel.
#[derive(Clone, Copy, Debug)]
pub struct Listener {
    /// Who.
    pub node: Node,
    /// Its MAC.
    pub mac: Mac,
}

impl Air {
    /// A new air.
    pub fn new(cfg: AirConfig, rng: Rng) -> Self {
        Self {
            cfg,
            rng,
            busy_until: BTreeMap::new(),
            stats: BTreeMap::new(),
            queue: BinaryHeap::new(),
            order: 0,
        }
    }

    /// Counters of `channel`.
    pub fn channel_stats(&self, channel: u8) -> ChannelStats {
        self.stats.get(&channel).copied().unwrap_or_default()
    }

    fn push(&mut self, t: u64, e: AirEvent) {
        self.order += 1;
        self.queue.push(Reverse((t, self.order, e)));
    }

    /// Takes the next event due at or before `now_us`.
    pub fn pop_due(&mut self, now_us: u64) -> Option<AirEvent> {
        if self
            .queue
            .peek()
            .is_some_and(|Reverse((t, _, _))| *t <= now_us)
        {
            self.queue.pop().map(|Reverse((_, _, e))| e)
        } else {
            None
        }
    }

    fn deliver(&mut self, t: u64, to: Node, src: Mac, payload: &[u8]) {
        let mut at = t + self.cfg.latency_us;
        if self.rng.chance(self.cfg.reorder) {
            at += (2_000.0 + 18_000.0 * self.rng.unit()) as u64;
        }
        let rssi = -45 - (self.rng.unit() * 20.0) as i8;
        self.push(
            at,
            AirEvent::Deliver {
                to,
                src,
                rssi,
                payload: payload.to_vec(),
            },
        );
        if self.rng.chance(self.cfg.dup) {
            self.push(
                at + 500,
                AirEvent::Deliver {
                    to,
                    src,
                    rssi,
                    payload: payload.to_vec(),
                },
            );
        }
    }

    /// `tx` is sent on `channel` at `now_us`; `listeners` are the nodes on that channel.
    /// Schedules deliveries and the sender's `TxDone`; returns when the transmission ends
    /// and whether it was acknowledged.
    pub fn transmit(
        &mut self,
        now_us: u64,
        channel: u8,
        tx: &Frame,
        listeners: &[Listener],
    ) -> TxResult {
        let Frame {
            from,
            src,
            dst,
            payload,
        } = *tx;
        let start = now_us.max(self.busy_until.get(&channel).copied().unwrap_or(0));
        if matches!(from, Node::Blimp(_)) && start - now_us > self.cfg.queue_us {
            let mut st = self.channel_stats(channel);
            st.dropped += 1;
            self.stats.insert(channel, st);
            self.push(
                now_us,
                AirEvent::TxDone {
                    node: from,
                    acked: false,
                },
            );
            return TxResult {
                end_us: now_us,
                acked: false,
            };
        }
        let bytes = payload.len() as u64 + 40;
        let mut t = start;
        let mut st = self.channel_stats(channel);
        st.frames += 1;
        let acked;
        if dst == Mac::BROADCAST {
            t += self.cfg.broadcast_overhead_us + bytes * self.cfg.us_per_byte;
            for l in listeners {
                if l.node == from {
                    continue;
                }
                if self.rng.chance(self.cfg.loss) {
                    st.lost += 1;
                } else {
                    self.deliver(t, l.node, src, payload);
                }
            }
            acked = true;
        } else if let Some(l) = listeners
            .iter()
            .find(|l| l.mac == dst && l.node != from)
            .copied()
        {
            let per = self.cfg.unicast_overhead_us + bytes * self.cfg.us_per_byte;
            let mut ok = false;
            for _ in 0..self.cfg.attempts.max(1) {
                t += per;
                st.attempts += 1;
                if self.rng.chance(self.cfg.loss) {
                    st.lost += 1;
                    continue;
                }
                self.deliver(t, l.node, src, payload);
                // The ACK can be lost too: the sender retries and the receiver sees a copy.
                if self.rng.chance(self.cfg.loss) {
                    continue;
                }
                ok = true;
                break;
            }
            acked = ok;
        } else {
            st.attempts += u64::from(self.cfg.attempts.max(1));
            t += self.cfg.absent_burn_us;
            acked = false;
        }
        if !acked {
            st.no_ack += 1;
        }
        st.busy_us += t - start;
        self.stats.insert(channel, st);
        self.busy_until.insert(channel, t);
        self.push(t, AirEvent::TxDone { node: from, acked });
        TxResult { end_us: t, acked }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    fn mac(i: u8) -> Mac {
        Mac([2, 0, 0, 0, 0, i])
    }

    fn listeners(n: usize) -> Vec<Listener> {
        let mut v = vec![Listener {
            node: Node::Dongle(0),
            mac: mac(0),
        }];
        for i in 0..n {
            v.push(Listener {
                node: Node::Blimp(i),
                mac: mac(i as u8 + 1),
            });
        }
        v
    }

    fn drain(a: &mut Air) -> Vec<(u64, AirEvent)> {
        let mut out = vec![];
        while let Some(Reverse((t, _, e))) = a.queue.pop() {
            out.push((t, e));
        }
        out
    }

    #[test]
    fn a_channel_carries_about_600_unicast_frames_per_second() {
        let mut a = Air::new(AirConfig::default(), stream(1, 1));
        let l = listeners(4);
        let mut end = 0;
        let mut n = 0;
        while end < 1_000_000 {
            end = a
                .transmit(
                    0,
                    1,
                    &Frame {
                        from: Node::Dongle(0),
                        src: mac(0),
                        dst: mac(1 + (n % 4) as u8),
                        payload: &[0u8; 60],
                    },
                    &l,
                )
                .end_us;
            n += 1;
        }
        assert!((550..=650).contains(&n), "{n} frames/s");
        // Another channel is independent.
        let e2 = a.transmit(
            0,
            6,
            &Frame {
                from: Node::Dongle(1),
                src: mac(9),
                dst: mac(1),
                payload: &[0u8; 60],
            },
            &l,
        );
        assert!(e2.end_us < 5_000);
    }

    #[test]
    fn an_overloaded_channel_drops_blimp_frames_at_the_sender_and_the_dongle_still_gets_on() {
        let mut a = Air::new(AirConfig::default(), stream(1, 4));
        let l = listeners(100);
        let blimp = |i: usize| Frame {
            from: Node::Blimp(i),
            src: mac(i as u8 + 1),
            dst: Mac::BROADCAST,
            payload: &[0u8; 100],
        };
        // A hundred blimps at 13 frames/s each offer twice what the channel carries.
        let mut worst_dongle_wait = 0;
        let mut offered = 0u64;
        for ms in 0..2_000u64 {
            let now = ms * 1000;
            if ms.is_multiple_of(5) {
                let r = a.transmit(
                    now,
                    1,
                    &Frame {
                        from: Node::Dongle(0),
                        src: mac(0),
                        dst: mac(1),
                        payload: &[0u8; 60],
                    },
                    &l,
                );
                worst_dongle_wait = worst_dongle_wait.max(r.end_us - now);
            }
            for i in 0..100 {
                if (ms + i as u64 * 7).is_multiple_of(77) {
                    a.transmit(now, 1, &blimp(i), &l);
                    offered += 1;
                }
            }
        }
        let st = a.channel_stats(1);
        assert!(st.dropped > 0, "{st:?}");
        // The air stays busy, and what waits for it waits at most the queue's length.
        assert!(st.busy_us > 1_900_000, "{st:?}");
        assert!(
            worst_dongle_wait <= AirConfig::default().queue_us + 10_000,
            "the dongle waited {worst_dongle_wait} µs"
        );
        // Every blimp frame is either on the air (and reaches the dongle) or dropped.
        let delivered = drain(&mut a)
            .iter()
            .filter(|(_, e)| {
                matches!(
                    e,
                    AirEvent::Deliver {
                        to: Node::Dongle(0),
                        ..
                    }
                )
            })
            .count() as u64;
        assert!(offered > 2_000, "{offered}");
        assert_eq!(delivered + st.dropped, offered, "{st:?}");
    }

    #[test]
    fn unicast_to_an_absent_blimp_burns_twenty_ms() {
        let mut a = Air::new(AirConfig::default(), stream(1, 2));
        let end = a.transmit(
            0,
            1,
            &Frame {
                from: Node::Dongle(0),
                src: mac(0),
                dst: mac(99),
                payload: &[0u8; 60],
            },
            &listeners(2),
        );
        assert_eq!(
            end,
            TxResult {
                end_us: 20_000,
                acked: false
            }
        );
        let ev = drain(&mut a);
        assert_eq!(
            ev,
            vec![(
                20_000,
                AirEvent::TxDone {
                    node: Node::Dongle(0),
                    acked: false
                }
            )]
        );
        assert_eq!(a.channel_stats(1).no_ack, 1);
    }

    #[test]
    fn loss_duplication_and_reordering() {
        let cfg = AirConfig {
            loss: 0.3,
            dup: 0.2,
            reorder: 0.2,
            ..AirConfig::default()
        };
        let mut a = Air::new(cfg, stream(1, 3));
        let l = listeners(1);
        let mut delivered = 0;
        let mut seqs = vec![];
        for k in 0..1000u32 {
            let t = u64::from(k) * 3_000;
            a.transmit(
                t,
                1,
                &Frame {
                    from: Node::Blimp(0),
                    src: mac(1),
                    dst: Mac::BROADCAST,
                    payload: &k.to_le_bytes(),
                },
                &l,
            );
        }
        for (_, e) in drain(&mut a) {
            if let AirEvent::Deliver { payload, .. } = e {
                delivered += 1;
                seqs.push(u32::from_le_bytes([
                    payload[0], payload[1], payload[2], payload[3],
                ]));
            }
        }
        // ≈ 700 survive loss, ≈ 20 % of them doubled.
        assert!((780..900).contains(&delivered), "{delivered}");
        let out_of_order = seqs.windows(2).filter(|w| w[1] < w[0]).count();
        assert!(out_of_order > 50, "{out_of_order}");
        // Unicast with loss retries: most frames still get acknowledged.
        let mut b = Air::new(
            AirConfig {
                loss: 0.3,
                ..AirConfig::default()
            },
            stream(1, 4),
        );
        for k in 0..200u64 {
            b.transmit(
                k * 10_000,
                1,
                &Frame {
                    from: Node::Dongle(0),
                    src: mac(0),
                    dst: mac(1),
                    payload: &[1],
                },
                &l,
            );
        }
        let acked = drain(&mut b)
            .iter()
            .filter(|(_, e)| matches!(e, AirEvent::TxDone { acked: true, .. }))
            .count();
        assert!(acked > 150, "{acked}");
    }
}
