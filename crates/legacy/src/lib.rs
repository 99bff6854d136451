//! # mochi-legacy — drive original MochiSwarm transceivers and Arduino blimps from mochi
//!
//! Labs that fly MochiSwarm with the original Arduino firmware and its `BaseTranseiver`
//! sketch can use mochi's station, console and recorder before they reflash anything
//! (DESIGN.md decision 10). This crate speaks the original serial protocol (115200 baud,
//! opcodes `A R C D G I`, the 13-float control vector, 0x68 preference messages, the 24-byte
//! + CRLF telemetry reply):
//!
//! - [`codec`]: sans-IO encoders of every PC → transceiver frame, typed preferences, the
//!   ground-side refusal of keys over 15 characters;
//! - [`parser`]: the streaming reply parser (text lines and fixed-length telemetry whose
//!   floats may contain 0x0A/0x0D), time as a parameter;
//! - [`control`]: mochi modes and absolute Manual setpoints → the original's vector and
//!   increments, and the original ground station's canned sequences;
//! - [`params`]: `config/legacy.toml`, mochi parameter names → the original's keys and types;
//! - [`fake`]: a byte-exact fake transceiver and fake original blimps, for tests;
//! - [`driver`]: [`LegacyLink`], the driver contract's `Link` (mochi-link) over any byte stream (a serial port
//!   or an in-memory duplex), with honest [`capabilities`](driver::legacy_capabilities).
//!
//! May depend on mochi-proto, mochi-params, mochi-link (the driver contract and the roster),
//! tokio, tokio-serial, serde, toml, thiserror; never on the station. Nothing in mochi depends
//! on it except the cli (and the station's tests, which run it under the station).

pub mod codec;
pub mod control;
pub mod driver;
pub mod fake;
pub mod params;
pub mod parser;

pub use codec::{Frame, LegacyTelemetry, PrefError, PrefValue};
pub use driver::{LegacyBlimp, LegacyLink, LegacyOptions, blimps_from_roster, legacy_capabilities};
pub use params::{LegacyConfig, ParamMap};
pub use parser::{Reply, ReplyParser};
