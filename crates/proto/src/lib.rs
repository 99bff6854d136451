//! # mochi-proto — the interface control document of mochi
//!
//! Every process of mochi (station, console, twin, bridge firmware, blimp firmware) shares
//! the types of this crate. It is `no_std` and allocation-free and may depend only on
//! `serde`, `postcard`, `heapless`, `cobs`, `crc`, `hmac` and `sha2` (and, behind the host-only
//! feature `schemars`, `schemars`: JSON Schemas of the radio bodies). The byte layouts are
//! documented in `docs/protocol.md`, whose hex examples are golden tests.
//!
//! * [`ids`] — MAC, radio id, swarm id.
//! * [`version`] — protocol major/minor.
//! * [`frame`] — `COBS(postcard ‖ CRC-32C)` serial framing and its streaming decoder.
//! * [`serial`] — station ↔ dongle messages.
//! * [`usb`] — host ↔ blimp USB (provisioning).
//! * [`radio`] — station ↔ blimp radio header and bodies.
//! * [`auth`] — sealing, opening, replay windows.
//! * [`peer`] — per-peer seq/ack state and retransmission timing.
//! * [`ibus`] — camera UART (original iBus and mochi's perception frame).

#![cfg_attr(not(feature = "std"), no_std)]

pub mod auth;
pub mod detection;
pub mod frame;
pub mod ibus;
pub mod ids;
pub mod peer;
pub mod radio;
pub mod serial;
pub mod usb;
pub mod version;

pub use auth::{
    AuthKey, Key, OpenError, ReplayWindow, SealError, TxCounter, open, open_checked, seal,
};
pub use detection::{Detection, DetectionKind};
pub use frame::{FrameDecoder, FrameError, MAX_FRAME};
pub use ibus::{CameraMode, IbusParser, NiclaReport, PerceptionFrame};
pub use ids::{BROADCAST_ID, Mac, RadioId, STATION_ID, SwarmId};
pub use peer::PeerLink;
pub use radio::{Body, Header, MAX_RADIO_FRAME};
pub use version::{PROTO_MAJOR, PROTO_MINOR, VersionError};
