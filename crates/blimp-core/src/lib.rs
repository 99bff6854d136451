//! # mochi-blimp — the blimp brain
//!
//! Every decision a blimp makes: state estimation, control, mixing, autonomy, the Manual
//! lease and failsafes, and the flash parameter store. `no_std`, no allocation, no IO:
//! sensors, detections, radio frames and the time come in as arguments; actuator commands and
//! radio frames go out. May depend on mochi-proto, mochi-params, heapless, libm, serde,
//! postcard and crc.
#![cfg_attr(not(feature = "std"), no_std)]

pub mod autonomy;
pub mod camera;
pub mod config;
pub mod control;
pub mod estimate;
pub mod math;
pub mod mix;
pub mod store;
pub mod supervisor;

pub use estimate::Sensors;
