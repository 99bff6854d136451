//! # mochi-drivers — hardware adapters of the mochi firmwares
//!
//! Small `no_std` drivers and adapters that the firmware binaries (`mochi-blimp-fw`,
//! `mochi-dongle-fw`) wire to esp-hal peripherals, written only against the
//! `embedded-hal` 1.0, `embedded-io` 0.7 and `embedded-storage` 0.3 traits so that every one
//! is tested on the host with mocks:
//!
//! - [`bmp390`]: Bosch BMP390 barometer over I²C (compensation, altitude);
//! - [`bno08x`]: CEVA/Bosch BNO085 9-DoF IMU over I²C (SHTP framing, SH-2 reports);
//! - [`us42`]: GY-US42V2 ultrasonic range finder over I²C (command 0x51);
//! - [`pwm`]: servo and ESC pulse widths to LEDC duty at 50 Hz;
//! - [`battery`]: battery ADC scaling and smoothing;
//! - [`camera`]: the camera UART (iBus in, mode bytes out) as a non-blocking byte pump;
//! - [`hub`]: one control tick's `Sensors` from the above (what is read when);
//! - [`flash`]: an `embedded-storage` NOR flash region as mochi-blimp's [`mochi_blimp::store::Flash`];
//! - [`pacer`]: fixed-rate loop bookkeeping with an overrun counter;
//! - [`usb_link`]: the blimp's USB identity/provisioning session (`Provision` over USB only).
//!
//! Depends on mochi-proto, mochi-params, mochi-blimp (flash trait, brain), heapless, libm and the
//! embedded-hal / embedded-io / embedded-storage traits. No allocation, no panics on any
//! input, no `unsafe`.
#![cfg_attr(not(feature = "std"), no_std)]

#[cfg(any(test, feature = "std"))]
extern crate std;

pub mod battery;
pub mod bmp390;
pub mod bno08x;
pub mod camera;
pub mod flash;
pub mod hub;
pub mod pacer;
pub mod pwm;
pub mod us42;
pub mod usb_link;
