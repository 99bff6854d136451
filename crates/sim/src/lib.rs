//! # mochi-sim — the digital twin of a MochiSwarm
//!
//! Runs the real blimp brain (`mochi-blimp`) and the real bridge logic (`mochi-dongle`) in
//! software against a physical model of the blimps and their arena, and talks to hosts with
//! the same serial bytes a USB dongle would: through an in-process byte duplex or a
//! pseudo-terminal.
//!
//! Layers: [`physics`] (the paper's Newton–Euler model, constants derived from the paper's
//! numbers), [`wind`], [`world`] (arena, balloons, hoops, collisions, events), [`sensors`]
//! (noise, drift, faults), [`camera`] (geometric pinhole camera speaking the original iBus
//! frames), [`air`] (ESP-NOW channels with airtime, loss, duplication, reordering), [`twin`]
//! (everything together, the real brains and bridge cores), and two ways in: [`stream`]
//! (tokio duplex streams, in process) and [`pty`] (pseudo-terminals). `docs/sim.md` has the
//! derivations and figures. [`render`] is the rendered camera (rasterised 240 × 160 views
//! through the real mochi-perception balloon and goal detectors, chosen per run with
//! `TwinConfig::camera_kind`); [`scenario`] builds, boots and commands a twin the way the
//! paper's experiments do (the runner, its plots and progress bars are in
//! `mochi-experiments`). `Twin::set_profiling` measures where the time goes ([`PhaseTimes`]).
//!
//! Embedding: `Twin::new(TwinConfig { .. })`, then `twin.step_until(t_us)` with
//! `write_serial`/`take_serial`, or `stream::TwinHandle::spawn(twin, Pace::RealTime(1.0))`
//! and `dongle_streams()`; ground truth through `blimp_truth()`, `balloons()`, `hoops()`,
//! `drain_events()`.
//!
//! May depend on: mochi-proto, mochi-params, mochi-blimp, mochi-dongle, mochi-perception,
//! nalgebra, rand/rand_chacha, tokio, nix. Nothing in the station or the CLI, and no
//! plotting or terminal crates.

pub mod air;
pub mod camera;
pub mod physics;
pub mod pty;
pub mod render;
pub mod rng;
pub mod scenario;
pub mod sensors;
pub mod stream;
pub mod twin;
pub mod wind;
pub mod world;

pub use camera::CameraKind;
pub use twin::{PhaseTimes, Twin, TwinConfig, TwinEvent};
