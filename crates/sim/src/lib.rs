//! # mochi-sim — the digital twin of a MochiSwarm
//!
//! Runs the real blimp brain (`mochi-blimp`) and the real bridge logic (`mochi-dongle`) in
//! software against a physical model of the blimps and their arena, and talks to hosts with
//! the same serial bytes a USB dongle would: through an in-process byte duplex or a
//! pseudo-terminal.
//!
//! Layers: [`physics`] (the paper's Newton–Euler model), [`wind`], [`world`] (arena,
//! balloons, hoops, collisions, events), [`sensors`], [`camera`] (geometric pinhole camera
//! speaking the original iBus frames).
//!
//! May depend on: mochi-proto, mochi-params, mochi-blimp, mochi-dongle, mochi-perception,
//! nalgebra, rand/rand_chacha, tokio, nix. Nothing in the station or the CLI.

pub mod air;
pub mod camera;
pub mod physics;
pub mod pty;
pub mod rng;
pub mod sensors;
pub mod stream;
pub mod twin;
pub mod wind;
pub mod world;

pub use twin::{Twin, TwinConfig, TwinEvent};
