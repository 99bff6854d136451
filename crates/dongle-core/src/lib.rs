//! # mochi-dongle — the ESP-NOW bridge logic, sans-IO
//!
//! The dongle sits between the station (USB serial, [`mochi_proto::serial`] frames) and the
//! blimps (ESP-NOW). It is transparent: radio payloads pass unchanged both ways. This crate
//! holds every decision the bridge makes, with no I/O and no clock of its own (time is a
//! parameter), so the same code runs in `dongle-fw` on an ESP32 and in the twin:
//!
//! * serial frames in and out (framing and decoding by mochi-proto; garbage is counted);
//! * a cache of 19 unicast peers (esp-radio keeps the 20th slot for broadcast) with pins;
//!   a frame to a blimp outside the cache, when no slot can be freed, goes out by broadcast
//!   (its sealed header already carries the destination id, so only that blimp keeps it);
//! * five priority queues toward the radio ([`mochi_proto::serial::Priority`]), strict priority, with per-class
//!   drop counters;
//! * radio send results mapped to [`SendStatusCode`]; [`DongleStats`]; `Hello` at boot and
//!   on request; reboot (cache and queues cleared, `Hello` again).
//!
//! Driving it: feed serial bytes with [`Dongle::on_serial`], radio receptions with
//! [`Dongle::on_radio_rx`]; when the radio is idle take [`Dongle::poll_radio`] and report its
//! outcome with [`Dongle::on_radio_done`]; drain frames for the host with
//! [`Dongle::poll_serial`].
//!
//! no_std, no alloc, never panics on any input. May depend on mochi-proto and heapless only.

#![cfg_attr(not(feature = "std"), no_std)]

use heapless::Deque;
use mochi_proto::frame::{self, FrameDecoder, MAX_FRAME};
use mochi_proto::ids::Mac;
use mochi_proto::serial::{
    DONGLE_PEER_SLOTS, Dest, DongleStats, DongleToHost, Hello, HostToDongle, LogLevel, Payload,
    SendRequest, SendStatusCode, log_text,
};

/// Depth of each priority queue.
pub const QUEUE_DEPTH: usize = 8;
/// Frames waiting for the host (the USB side is much faster than the air: small is fine).
pub const SERIAL_OUT_DEPTH: usize = 32;
/// Number of unicast peer slots.
pub const PEER_SLOTS: usize = DONGLE_PEER_SLOTS as usize;

/// Static configuration of a dongle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DongleConfig {
    /// The dongle's own MAC.
    pub mac: Mac,
    /// Wi-Fi channel at boot.
    pub channel: u8,
    /// Firmware version reported in `Hello`.
    pub fw_version: (u8, u8, u8),
    /// An unpinned peer idle this long (ms) may be evicted for a new one; a peer used more
    /// recently keeps its slot and the newcomer goes by broadcast (no thrashing when more
    /// than 19 blimps share the channel).
    pub evict_idle_ms: u64,
}

impl DongleConfig {
    /// Defaults for a dongle with this MAC.
    pub const fn new(mac: Mac) -> Self {
        Self {
            mac,
            channel: 1,
            fw_version: (0, 1, 0),
            evict_idle_ms: 500,
        }
    }
}

/// What the radio driver must do next.
#[derive(Clone, Debug, PartialEq, Eq)]
#[allow(clippy::large_enum_variant)] // no_std, no alloc: the frame travels by value
pub enum RadioOp {
    /// Move to this channel.
    SetChannel(u8),
    /// Forget every unicast peer (after a reboot).
    ClearPeers,
    /// Remove one unicast peer from the driver's table (evicted by a pin).
    RemovePeer(Mac),
    /// Transmit one frame; report the outcome with [`Dongle::on_radio_done`].
    Transmit(Transmit),
}

/// One transmission.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Transmit {
    /// Remove this peer from the driver's peer table first.
    pub remove_peer: Option<Mac>,
    /// Add this peer to the driver's peer table first.
    pub add_peer: Option<Mac>,
    /// Destination MAC ([`Mac::BROADCAST`] for broadcast).
    pub dst: Mac,
    /// The radio payload, unchanged from the host's request.
    pub payload: Payload,
}

impl Transmit {
    /// Is this a broadcast (no MAC-layer acknowledgement)?
    pub fn is_broadcast(&self) -> bool {
        self.dst == Mac::BROADCAST
    }
}

/// Outcome of a transmission as the radio driver reports it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RadioResult {
    /// Sent; for unicast, acknowledged.
    Ok,
    /// Unicast sent but never acknowledged (after the MAC-layer retries).
    NoAck,
    /// The driver failed to send.
    Error,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Slot {
    mac: Mac,
    pinned: bool,
    in_driver: bool,
    last_used_ms: u64,
}

#[derive(Clone, Debug)]
struct Queued {
    seq: u16,
    dst: Dest,
    payload: Payload,
}

/// Extra counters beyond [`DongleStats`] (for tests and the twin).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExtraStats {
    /// Unicast requests sent by broadcast because no slot could be freed.
    pub broadcast_fallbacks: u32,
    /// Peers evicted from the cache.
    pub evictions: u32,
    /// Frames for the host dropped because the serial out queue was full.
    pub serial_out_drops: u32,
    /// Reboots since power-on.
    pub reboots: u32,
}

/// The bridge state machine.
pub struct Dongle {
    cfg: DongleConfig,
    channel: u8,
    boot_ms: u64,
    decoder: FrameDecoder<HostToDongle>,
    queues: [Deque<Queued, QUEUE_DEPTH>; 5],
    slots: [Option<Slot>; PEER_SLOTS],
    in_flight: Option<(u16, bool)>,
    pending_ops: Deque<RadioOp, 4>,
    out: Deque<DongleToHost, SERIAL_OUT_DEPTH>,
    stats: DongleStats,
    extra: ExtraStats,
}

impl Dongle {
    /// A dongle that has just booted at `now_ms`: it has queued its `Hello`.
    pub fn new(cfg: DongleConfig, now_ms: u64) -> Self {
        let mut d = Self {
            cfg,
            channel: cfg.channel,
            boot_ms: now_ms,
            decoder: FrameDecoder::new(),
            queues: Default::default(),
            slots: [None; PEER_SLOTS],
            in_flight: None,
            pending_ops: Deque::new(),
            out: Deque::new(),
            stats: DongleStats::default(),
            extra: ExtraStats::default(),
        };
        d.boot(now_ms);
        d
    }

    fn boot(&mut self, now_ms: u64) {
        self.boot_ms = now_ms;
        self.channel = self.cfg.channel;
        self.decoder.reset();
        for q in &mut self.queues {
            q.clear();
        }
        self.slots = [None; PEER_SLOTS];
        self.in_flight = None;
        self.pending_ops.clear();
        self.out.clear();
        self.stats = DongleStats::default();
        let _ = self.pending_ops.push_back(RadioOp::ClearPeers);
        let _ = self
            .pending_ops
            .push_back(RadioOp::SetChannel(self.channel));
        self.emit(DongleToHost::Hello(self.hello()));
    }

    /// Restart as after a power cycle: caches, queues and counters cleared, `Hello` queued.
    pub fn reboot(&mut self, now_ms: u64) {
        let extra = self.extra;
        self.boot(now_ms);
        self.extra = ExtraStats {
            reboots: extra.reboots.wrapping_add(1),
            ..extra
        };
    }

    /// The `Hello` this dongle says.
    pub fn hello(&self) -> Hello {
        Hello {
            proto_major: mochi_proto::PROTO_MAJOR,
            proto_minor: mochi_proto::PROTO_MINOR,
            fw_version: self.cfg.fw_version,
            mac: self.cfg.mac,
            channel: self.channel,
            peer_slots: DONGLE_PEER_SLOTS,
        }
    }

    /// Current channel.
    pub fn channel(&self) -> u8 {
        self.channel
    }

    /// Counters as `Stats` would report them at `now_ms`.
    pub fn stats(&self, now_ms: u64) -> DongleStats {
        let mut s = self.stats;
        s.serial_errors = self.decoder.stats().dropped();
        s.peers = self.slots.iter().filter(|s| s.is_some()).count() as u8;
        s.uptime_ms = now_ms.saturating_sub(self.boot_ms) as u32;
        s
    }

    /// Extra counters.
    pub fn extra_stats(&self) -> ExtraStats {
        self.extra
    }

    /// MACs in the unicast cache, with their pin flag.
    pub fn peers(&self) -> impl Iterator<Item = (Mac, bool)> + '_ {
        self.slots.iter().flatten().map(|s| (s.mac, s.pinned))
    }

    /// Frames waiting in each priority queue.
    pub fn queue_lengths(&self) -> [usize; 5] {
        let mut l = [0; 5];
        for (i, q) in self.queues.iter().enumerate() {
            l[i] = q.len();
        }
        l
    }

    /// Queues `m` for the host. On a full queue the least valuable message goes, the oldest of
    /// its kind: a log line first, then a received radio frame (the radio loses frames anyway,
    /// and the blimps send again, so the newest are the ones worth keeping); never a
    /// `SendStatus`, `Hello`, `Stats` or `Pong`, which the host has no other way to learn (a
    /// lost `SendStatus` holds a pacer slot until it expires).
    fn emit(&mut self, m: DongleToHost) {
        let Err(m) = self.out.push_back(m) else {
            return;
        };
        self.extra.serial_out_drops = self.extra.serial_out_drops.wrapping_add(1);
        let rank = |m: &DongleToHost| match m {
            DongleToHost::Log { .. } => 0,
            DongleToHost::Received { .. } => 1,
            _ => 2,
        };
        let incoming = rank(&m);
        // The lowest rank queued, not above the incoming one's; control messages are not evicted.
        let Some(victim) = (0..=incoming.min(1)).find(|&r| self.out.iter().any(|q| rank(q) == r))
        else {
            return;
        };
        // Rotate the queue once, leaving the victim out: the order of the others is kept.
        let mut dropped = false;
        for _ in 0..self.out.len() {
            let Some(q) = self.out.pop_front() else {
                break;
            };
            if !dropped && rank(&q) == victim {
                dropped = true;
                continue;
            }
            let _ = self.out.push_back(q);
        }
        let _ = self.out.push_back(m);
    }

    fn log(&mut self, level: LogLevel, text: &str) {
        self.emit(DongleToHost::Log {
            level,
            text: log_text(text),
        });
    }

    /// Bytes from the host's serial line (any chunking; garbage is counted and skipped).
    pub fn on_serial(&mut self, bytes: &[u8], now_ms: u64) {
        for &b in bytes {
            if let Some(Ok(msg)) = self.decoder.feed(b) {
                self.handle(msg, now_ms);
            }
        }
    }

    /// Handles one decoded host message.
    pub fn handle(&mut self, msg: HostToDongle, now_ms: u64) {
        match msg {
            HostToDongle::HelloRequest => self.emit(DongleToHost::Hello(self.hello())),
            HostToDongle::PinPeer { mac } => self.pin(mac, now_ms),
            HostToDongle::UnpinPeer { mac } => {
                for s in self.slots.iter_mut().flatten() {
                    if s.mac == mac {
                        s.pinned = false;
                    }
                }
            }
            HostToDongle::Send(req) => self.enqueue(req),
            HostToDongle::StatsRequest => self.emit(DongleToHost::Stats(self.stats(now_ms))),
            HostToDongle::SetChannel { channel } => {
                if (1..=13).contains(&channel) {
                    self.channel = channel;
                    let _ = self.pending_ops.push_back(RadioOp::SetChannel(channel));
                } else {
                    self.log(LogLevel::Warn, "SetChannel: channel must be 1..=13");
                }
            }
            HostToDongle::Ping { nonce } => self.emit(DongleToHost::Pong { nonce }),
            HostToDongle::Reboot => self.reboot(now_ms),
        }
    }

    fn pin(&mut self, mac: Mac, now_ms: u64) {
        if let Some(s) = self.slots.iter_mut().flatten().find(|s| s.mac == mac) {
            s.pinned = true;
            return;
        }
        // Free slot, else evict the least recently used unpinned peer (pins win over age).
        let idx = self
            .slots
            .iter()
            .position(|s| s.is_none())
            .or_else(|| self.lru_unpinned(None));
        match idx {
            Some(i) => {
                if let Some(old) = self.slots[i] {
                    self.extra.evictions = self.extra.evictions.wrapping_add(1);
                    if old.in_driver {
                        let _ = self.pending_ops.push_back(RadioOp::RemovePeer(old.mac));
                    }
                }
                // The driver learns about the new peer at its first transmission.
                self.slots[i] = Some(Slot {
                    mac,
                    pinned: true,
                    in_driver: false,
                    last_used_ms: now_ms,
                });
            }
            None => self.log(LogLevel::Warn, "PinPeer: all 19 peer slots are pinned"),
        }
    }

    fn lru_unpinned(&self, older_than: Option<(u64, u64)>) -> Option<usize> {
        let mut best: Option<(usize, u64)> = None;
        for (i, s) in self.slots.iter().enumerate() {
            if let Some(s) = s {
                if s.pinned {
                    continue;
                }
                if let Some((now, idle)) = older_than
                    && now.saturating_sub(s.last_used_ms) < idle
                {
                    continue;
                }
                if best.is_none_or(|(_, t)| s.last_used_ms < t) {
                    best = Some((i, s.last_used_ms));
                }
            }
        }
        best.map(|b| b.0)
    }

    fn enqueue(&mut self, req: SendRequest) {
        // A payload over 250 bytes cannot decode (heapless capacity): it is a serial error.
        let class = req.priority.index();
        let q = Queued {
            seq: req.seq,
            dst: req.dst,
            payload: req.payload,
        };
        if self.queues[class].push_back(q).is_err() {
            self.stats.queue_drops[class] = self.stats.queue_drops[class].wrapping_add(1);
            self.emit(DongleToHost::SendStatus {
                seq: req.seq,
                status: SendStatusCode::QueueFull,
            });
        }
    }

    /// A frame arrived over the air: forwarded to the host unchanged.
    pub fn on_radio_rx(&mut self, src: Mac, rssi: i8, payload: &[u8]) {
        self.stats.rx = self.stats.rx.wrapping_add(1);
        let mut p = Payload::new();
        if p.extend_from_slice(payload).is_err() {
            self.log(LogLevel::Warn, "radio frame longer than 250 bytes dropped");
            return;
        }
        self.emit(DongleToHost::Received {
            src,
            rssi,
            payload: p,
        });
    }

    /// Is a transmission outstanding?
    pub fn busy(&self) -> bool {
        self.in_flight.is_some()
    }

    /// The next thing the radio should do, if it is idle. A `Transmit` stays outstanding
    /// until [`on_radio_done`](Self::on_radio_done).
    pub fn poll_radio(&mut self, now_ms: u64) -> Option<RadioOp> {
        if let Some(op) = self.pending_ops.pop_front() {
            return Some(op);
        }
        if self.in_flight.is_some() {
            return None;
        }
        let q = self.queues.iter_mut().find_map(|q| q.pop_front())?;
        let (dst, remove_peer, add_peer) = match q.dst {
            Dest::Broadcast => (Mac::BROADCAST, None, None),
            Dest::Unicast(mac) => self.route(mac, now_ms),
        };
        let broadcast = dst == Mac::BROADCAST;
        self.in_flight = Some((q.seq, broadcast));
        Some(RadioOp::Transmit(Transmit {
            remove_peer,
            add_peer,
            dst,
            payload: q.payload,
        }))
    }

    /// Chooses unicast (with any peer-table change) or the broadcast fallback for `mac`.
    fn route(&mut self, mac: Mac, now_ms: u64) -> (Mac, Option<Mac>, Option<Mac>) {
        if mac == Mac::BROADCAST {
            return (Mac::BROADCAST, None, None);
        }
        if let Some(s) = self.slots.iter_mut().flatten().find(|s| s.mac == mac) {
            s.last_used_ms = now_ms;
            // A peer placed by PinPeer reaches the driver at its first send.
            let add = (!s.in_driver).then_some(mac);
            s.in_driver = true;
            return (mac, None, add);
        }
        if let Some(i) = self.slots.iter().position(|s| s.is_none()) {
            self.slots[i] = Some(Slot {
                mac,
                pinned: false,
                in_driver: true,
                last_used_ms: now_ms,
            });
            return (mac, None, Some(mac));
        }
        if let Some(i) = self.lru_unpinned(Some((now_ms, self.cfg.evict_idle_ms))) {
            let old = self.slots[i].filter(|s| s.in_driver).map(|s| s.mac);
            self.slots[i] = Some(Slot {
                mac,
                pinned: false,
                in_driver: true,
                last_used_ms: now_ms,
            });
            self.extra.evictions = self.extra.evictions.wrapping_add(1);
            return (mac, old, Some(mac));
        }
        self.extra.broadcast_fallbacks = self.extra.broadcast_fallbacks.wrapping_add(1);
        (Mac::BROADCAST, None, None)
    }

    /// The radio finished the outstanding transmission.
    pub fn on_radio_done(&mut self, result: RadioResult) {
        let Some((seq, broadcast)) = self.in_flight.take() else {
            return;
        };
        let status = match (result, broadcast) {
            (RadioResult::Ok, _) => SendStatusCode::Acked,
            (RadioResult::NoAck, false) => SendStatusCode::NoAck,
            // A broadcast is never acknowledged: transmitted is all it can be.
            (RadioResult::NoAck, true) => SendStatusCode::Acked,
            (RadioResult::Error, _) => SendStatusCode::RadioError,
        };
        if status == SendStatusCode::Acked {
            self.stats.tx = self.stats.tx.wrapping_add(1);
        } else {
            self.stats.tx_fail = self.stats.tx_fail.wrapping_add(1);
        }
        self.emit(DongleToHost::SendStatus { seq, status });
    }

    /// Next message for the host, decoded (for in-process hosts and tests).
    pub fn poll_message(&mut self) -> Option<DongleToHost> {
        self.out.pop_front()
    }

    /// Next frame for the host, encoded into `buf`; returns its length.
    pub fn poll_serial(&mut self, buf: &mut [u8; MAX_FRAME]) -> Option<usize> {
        loop {
            let m = self.out.pop_front()?;
            if let Ok(n) = frame::encode(&m, buf) {
                return Some(n);
            }
        }
    }
}

#[cfg(test)]
mod tests;
