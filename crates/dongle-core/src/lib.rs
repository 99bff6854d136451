//! the ESP-NOW bridge logic: peer cache, priority queues, send status, stats.
//!
//! (skeleton: filled in by its issue)
#![cfg_attr(not(feature = "std"), no_std)]
