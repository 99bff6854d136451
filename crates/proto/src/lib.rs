//! # mochi-proto — the interface control document of mochi
//!
//! Every process of mochi (station, console, twin, bridge firmware, blimp firmware) shares
//! the types of this crate. It is `no_std` and allocation-free and may depend only on
//! `serde`, `postcard`, `heapless`, `cobs`, `crc`, `hmac` and `sha2`.

#![cfg_attr(not(feature = "std"), no_std)]

pub mod detection;

pub use detection::{Detection, DetectionKind};
