//! # mochi-blimp — the blimp brain
//!
//! Every decision a blimp makes: state estimation, control, mixing, autonomy, the Manual
//! lease and failsafes, and the flash parameter store. `no_std`, no allocation, no IO:
//! sensors, detections, radio frames and the time come in as arguments; actuator commands and
//! radio frames go out. It runs unchanged in the firmware, in the twin and in host tests.
//! May depend on mochi-proto, mochi-params, heapless, libm, postcard and crc.
//!
//! Entry point: [`Blimp`] (`new(config, flash)`, `step(now_ms, sensors, camera_in,
//! radio_in) -> StepOutput`, `provision_usb`). The modules underneath are usable alone:
//! - [`estimate`]: barometer calibration, height / vertical-speed filter, attitude, faults;
//! - [`control`]: height PID, yaw cascade, visual servo, fusion into a body wrench;
//! - [`mix`]: bicopter and differential mixers, thrust model, servo mapping;
//! - [`autonomy`]: RandomWalk, MoveToGoal, PassThroughGoal, mission, PRNG;
//! - [`camera`]: iBus camera link and camera-mode handshake;
//! - [`supervisor`]: arming, Manual lease, stop / e-stop / land, service, low battery;
//! - [`config`]: construction config and the parameter-table → tuning mapping;
//! - [`store`]: the two-slot NOR-flash parameter and epoch store.
#![cfg_attr(not(feature = "std"), no_std)]

pub mod autonomy;
pub mod blimp;
pub mod camera;
pub mod config;
pub mod control;
pub mod estimate;
pub mod math;
pub mod mix;
pub mod store;
pub mod supervisor;

pub use blimp::{Actuators, Blimp, DropStats, RadioRx, RadioTx, StepOutput};
pub use config::{Airframe, BlimpConfig, MixerKind};
pub use estimate::Sensors;
