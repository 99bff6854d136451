//! # mochi-tui — the operator console
//!
//! A ratatui console that is a client of the station's local API (`mochi-api`) only, never of
//! the station's internals; generic over the ratatui backend, so tests draw on `TestBackend`.
//! Structure after tokio-console, in one direction (`tests/layers.rs` fails on a cycle):
//! - [`state`]: what the station said (connection, info, snapshots, events, series,
//!   parameters), changed only by station messages and answers;
//! - [`view`]: what is on screen (selection, pane, popup, the swarm's order, filters and
//!   layout) and the keys → [`view::Action`]s (the intents); reads the state;
//! - [`conn`]: the Connection (connect, subscribe, reconnect with capped backoff); feeds
//!   [`state::StationMsg`]s;
//! - [`gamepad`]: pad → drive and actions, read through evdev on Linux (pure Rust, no system
//!   library) behind a kernel trait that tests replace with scripted event streams;
//! - [`app`]: joins state and view with this console's own doings; sans-IO (`on_action`,
//!   `on_station`, `on_tick`, `on_pad`, `on_drive` take the time and return
//!   [`request::Request`]s). `app/mod.rs` holds [`App`], those entry points (each hands its
//!   input to the file of its concern), the status line and the queries; one file per
//!   concern: `selection`, `screen` (pane, order, filters, layout), `plot` (the plotted
//!   fields and the prefs file), `links` (what a link can do), `manual` (Manual control:
//!   take, drive, release), `commands` (stop, land all), `estop`, `params` (the pane, staged
//!   edits), `push` (commit and profile pushes), `replay`, `events`, `modals` (the keys in
//!   a popup);
//! - [`ui`]: drawing, one module per part of the screen; [`runner`]: the
//!   `select! { biased; input, station, tick }` loop and the terminal set-up that restores
//!   it on exit and on panic; [`frames`]: each frame to the terminal in one write, as a
//!   synchronized update;
//! - [`fake`]: a deterministic fake station for snapshot tests and the frame-rate bench.
//!
//! It may depend on mochi-api, ratatui, crossterm, tokio, serde, serde_json, toml, thiserror
//! and tracing, evdev on Linux (the kernel's input devices, no system library), and gilrs
//! behind the `gamepad` feature (off by default: it needs libudev on Linux).

pub mod app;
pub mod conn;
pub mod fake;
pub mod frames;
pub mod gamepad;
pub mod prefs;
pub mod request;
pub mod runner;
pub mod state;
pub mod ui;
pub mod view;

pub use app::App;
pub use request::Request;
pub use runner::{BenchReport, ConsoleError, ConsoleOptions, bench, run, run_loop};
pub use state::{State, StationMsg};
pub use view::{Action, View, map_key};
