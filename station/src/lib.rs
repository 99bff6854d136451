//! # mochi-station — the ground station daemon, as a library
//!
//! Actors with bounded channels (DESIGN.md decision 8): one task owns each link driver
//! ([`link::Link`], the contract of `mochi_link::driver`, e.g. [`native::NativeLink`] over a
//! serial port, a pty or an in-memory duplex), one owns the swarm state ([`swarm::SwarmState`], sans-IO: `handle(input, now)`),
//! and one serves each API client of the Unix socket ([`server`], bound by [`socket`]).
//! [`Station`] wires them.
//!
//! May depend on mochi-proto, mochi-params, mochi-link, mochi-api, mochi-record, tokio, serde, toml,
//! tracing, thiserror, nix (the user's id, for the socket's checks), schemars, base64, and
//! tokio-tungstenite with futures-util (the live Foxglove view, [`foxglove`]). Never on the twin
//! (mochi-sim), the console or the cli.

pub mod airtime;
pub mod app;
pub mod config;
pub mod fake;
pub mod foxglove;
/// The driver contract ([`mochi_link::driver`]), by the name the station's modules use.
pub use mochi_link::driver as link;
pub mod native;
pub mod recorder;
pub mod replay;
pub mod security;
pub mod server;
pub mod socket;
pub mod station;
pub mod swarm;

pub use link::{Capabilities, Link};
pub use station::{Station, StationHandle, StationOptions};
