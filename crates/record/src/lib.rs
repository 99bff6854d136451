//! # mochi-record — flight recordings as MCAP files
//!
//! The station records every run into one MCAP file (see `docs/recording.md`): raw radio
//! frames bit-exact, per-blimp telemetry as JSON with JSON Schema so Foxglove plots it, the
//! command audit trail, events as `foxglove.Log`, swarm snapshots, and whatever extra channels
//! the embedder adds (the twin's ground truth as a `foxglove.SceneUpdate`).
//!
//! - [`topics`]: topic, schema and metadata names of the layout (the contract with readers).
//! - [`frame`]: the record of one raw radio frame (`mochi.Frame` JSON; `mochi.frame.v1`
//!   binary in older files).
//! - [`link`]: the `/mochi/link` link events and the `roster` metadata records.
//! - [`schemas`]: the JSON Schemas of the JSON channels (Foxglove's official files verbatim;
//!   mochi's derived from the Rust types).
//! - [`foxglove`]: the Foxglove message types the recording writes.
//! - [`writer`]: the MCAP writer (zstd chunks, periodic flush, time as a parameter).
//! - [`read`], [`export`]: reading, seeking and CSV export.
//!
//! It may depend only on mcap, serde, serde_json, schemars, base64 and thiserror: never on the station, the
//! protocol crates or the twin (the station depends on it, not the other way round).

pub mod export;
pub mod foxglove;
pub mod frame;
pub mod link;
pub mod read;
pub mod schemas;
pub mod topics;
pub mod writer;

pub use frame::{FrameDir, FrameJson, FrameRecord, FrameRecordError, FrameVerdict, RadioHeader};
/// The mcap crate this layout is written with, for readers and tests.
pub use mcap;
pub use writer::{ChannelId, ChannelSpec, Finished, RecordError, Writer, WriterOptions};
