//! Serial protocol between the station and its dongle (USB CDC, framed with [`crate::frame`]).
//!
//! One enum per direction: [`HostToDongle`] and [`DongleToHost`]. The dongle is transparent:
//! it never opens or changes a radio payload, and it forwards every radio frame it receives
//! as [`DongleToHost::Received`] as soon as it arrives, whether or not the host has spoken.

use serde::{Deserialize, Serialize};

use crate::ids::Mac;

/// Largest ESP-NOW payload the dongle carries (and [`crate::radio::MAX_RADIO_FRAME`]).
pub const MAX_PAYLOAD: usize = 250;

/// A radio payload as carried over serial.
pub type Payload = heapless::Vec<u8, MAX_PAYLOAD>;

/// Longest log line carried by a `Log` frame.
pub const MAX_LOG: usize = 96;

/// Number of unicast peer slots the dongle offers (esp-radio keeps one of 20 for broadcast).
pub const DONGLE_PEER_SLOTS: u8 = 19;

/// Station → dongle.
#[allow(clippy::large_enum_variant)] // no_std, no alloc: messages live by value
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum HostToDongle {
    /// Ask for a [`DongleToHost::Hello`].
    HelloRequest,
    /// Keep this peer in the dongle's unicast peer cache (e.g. a blimp in Manual).
    PinPeer {
        /// The blimp's MAC.
        mac: Mac,
    },
    /// Let the dongle evict this peer again when it needs the slot.
    UnpinPeer {
        /// The blimp's MAC.
        mac: Mac,
    },
    /// Transmit a radio frame.
    Send(SendRequest),
    /// Ask for a [`DongleToHost::Stats`].
    StatsRequest,
    /// Move the radio to another Wi-Fi channel (1–13).
    SetChannel {
        /// Wi-Fi channel.
        channel: u8,
    },
    /// Liveness check; answered by `Pong` with the same nonce.
    Ping {
        /// Echoed back.
        nonce: u32,
    },
    /// Restart the dongle (it says `Hello` again when it is back).
    Reboot,
}

/// A radio frame to send.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SendRequest {
    /// Where to.
    pub dst: Dest,
    /// Queue class; higher classes go first, [`Priority::EStop`] pre-empts everything.
    pub priority: Priority,
    /// Host-chosen tag echoed in [`DongleToHost::SendStatus`] (not the radio seq).
    pub seq: u16,
    /// The sealed radio frame, ≤ 250 bytes, sent unchanged.
    pub payload: Payload,
}

/// Destination of a radio frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Dest {
    /// One peer, acknowledged at the MAC layer; the dongle adds it to its peer cache.
    Unicast(Mac),
    /// Every listener on the channel; never acknowledged at the MAC layer.
    Broadcast,
}

/// Transmit queue classes, highest priority first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Priority {
    /// Emergency stop: pre-empts every queue.
    EStop,
    /// Manual control of a blimp.
    Manual,
    /// Mode changes, land, service.
    Command,
    /// Parameter traffic.
    Param,
    /// Everything else (table listing, telemetry-rate changes).
    Bulk,
}

impl Priority {
    /// Every class, highest priority first (index order).
    pub const ALL: [Priority; 5] = [
        Priority::EStop,
        Priority::Manual,
        Priority::Command,
        Priority::Param,
        Priority::Bulk,
    ];

    /// 0 for `EStop` … 4 for `Bulk`; the index into per-class arrays such as
    /// [`DongleStats::queue_drops`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Inverse of [`index`](Self::index).
    pub const fn from_index(i: usize) -> Option<Priority> {
        match i {
            0 => Some(Priority::EStop),
            1 => Some(Priority::Manual),
            2 => Some(Priority::Command),
            3 => Some(Priority::Param),
            4 => Some(Priority::Bulk),
            _ => None,
        }
    }
}

/// Dongle → station.
#[allow(clippy::large_enum_variant)] // no_std, no alloc: messages live by value
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum DongleToHost {
    /// Identity and version, sent at boot and on `HelloRequest`.
    Hello(Hello),
    /// Outcome of a `Send`.
    SendStatus {
        /// The `seq` of the `SendRequest`.
        seq: u16,
        /// What happened.
        status: SendStatusCode,
    },
    /// A radio frame was received (forwarded unchanged).
    Received {
        /// Sender's MAC.
        src: Mac,
        /// Received signal strength, dBm.
        rssi: i8,
        /// The sealed radio frame.
        payload: Payload,
    },
    /// Counters, on `StatsRequest`.
    Stats(DongleStats),
    /// A log line of the dongle firmware (never raw text on the stream).
    Log {
        /// Severity.
        level: LogLevel,
        /// The message, truncated to 96 bytes.
        text: heapless::String<MAX_LOG>,
    },
    /// Answer to `Ping`.
    Pong {
        /// The ping's nonce.
        nonce: u32,
    },
}

/// The dongle's identity and capabilities.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Hello {
    /// Protocol major version of the dongle firmware.
    pub proto_major: u8,
    /// Protocol minor version of the dongle firmware.
    pub proto_minor: u8,
    /// Firmware version (major, minor, patch).
    pub fw_version: (u8, u8, u8),
    /// The dongle's own MAC.
    pub mac: Mac,
    /// Current Wi-Fi channel.
    pub channel: u8,
    /// Number of unicast peer slots (19 on esp-radio).
    pub peer_slots: u8,
}

impl Hello {
    /// Check the dongle's major version against this build.
    pub const fn check_version(&self) -> Result<(), crate::version::VersionError> {
        crate::version::check_major(self.proto_major)
    }
}

/// Outcome of a `Send`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SendStatusCode {
    /// Unicast: the peer acknowledged at the MAC layer. Broadcast: transmitted.
    Acked,
    /// Unicast: transmitted but not acknowledged.
    NoAck,
    /// Dropped: the queue of its class was full.
    QueueFull,
    /// Dropped: no peer slot free (all pinned).
    NoPeerSlot,
    /// Dropped: payload longer than 250 bytes.
    TooLong,
    /// The radio driver reported an error.
    RadioError,
}

/// Dongle counters (all wrap around).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DongleStats {
    /// Frames dropped per queue class, indexed by [`Priority::index`].
    pub queue_drops: [u32; 5],
    /// Radio frames transmitted.
    pub tx: u32,
    /// Radio frames received.
    pub rx: u32,
    /// Radio transmissions that failed or were not acknowledged.
    pub tx_fail: u32,
    /// Serial frames from the host dropped (bad CRC, COBS, decode, too long).
    pub serial_errors: u32,
    /// Peers currently in the cache.
    pub peers: u8,
    /// Milliseconds since boot.
    pub uptime_ms: u32,
}

/// Log severity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum LogLevel {
    /// Something failed.
    Error,
    /// Something is off.
    Warn,
    /// Normal operation.
    Info,
    /// Details.
    Debug,
    /// Everything.
    Trace,
}

/// Build a log text, truncating at a character boundary to fit.
pub fn log_text<const N: usize>(s: &str) -> heapless::String<N> {
    let mut out = heapless::String::new();
    for c in s.chars() {
        if out.push(c).is_err() {
            break;
        }
    }
    out
}
