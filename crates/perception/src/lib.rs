//! mochi-perception: the blimp camera's algorithms — the colour-family balloon detector
//! (grid of cells, mean L\*a\*b\*, Mahalanobis distance to trained colour families, per-cell
//! log-odds filter, largest 4-connected cluster), the goal-hoop detector (colour path and IR
//! LED-on/off path, with a corner-counting shape filter), and, with feature `std`, colour
//! training (`mochi colors train`) and the image synthesis the tests and the twin use.
//!
//! Runs on borrowed frames (RGB565 or RGB888, any size) without copying them. Without `std`
//! it is `no_std`, allocates nothing and never panics on any input: it builds for
//! `thumbv7em-none-eabihf` (the Cortex-M7 of NiclaVision / OpenMV H7).
//!
//! May depend on: `mochi-proto` (for [`mochi_proto::Detection`], the output), `libm`, `serde`;
//! with `std` also `image`, `toml`, `serde_json`, `thiserror`. Nothing in mochi depends on it
//! except the twin (`mochi-sim`) and the CLI.
//!
//! The twin calls it like the camera would:
//! ```
//! use mochi_perception::{BalloonDetector, BalloonParams, ColorFamily, Frame};
//! let red = ColorFamily::from_covariance([50.0, 30.0], [[40.0, 0.0], [0.0, 40.0]], 3.0, [5.0, 90.0])
//!     .expect("positive definite");
//! let mut det = BalloonDetector::new(BalloonParams::default(), &[red]).expect("valid grid");
//! let pixels = vec![0u16; 240 * 160];
//! let frame = Frame::rgb565(&pixels, 240, 160).expect("buffer matches size");
//! let out = det.detect(&frame).expect("grid fits frame");
//! assert_eq!(out.detection.kind, mochi_proto::DetectionKind::None);
//! ```
#![cfg_attr(not(feature = "std"), no_std)]

pub mod balloon;
pub mod filter;
pub mod frame;
pub mod goal;
pub mod lab;
pub mod output;
pub mod shape;

#[cfg(feature = "std")]
pub mod config;
#[cfg(feature = "std")]
pub mod synth;
#[cfg(feature = "std")]
pub mod train;

pub use balloon::{
    BalloonDetector, BalloonOutput, BalloonParams, ColorFamily, DetectError, GridSpec,
};
pub use filter::{LogOddsFilter, LogOddsParams};
pub use frame::{Frame, FrameError, Pixels};
pub use goal::{Blob, GoalColour, GoalDetector, GoalOutput, GoalParams, LabBox};
pub use lab::Lab;
pub use output::Emitter;
pub use shape::{HoopShape, ShapeParams, ShapeVerdict};
