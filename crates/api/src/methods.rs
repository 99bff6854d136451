//! Method names and their parameter objects. `docs/api.md` lists them with examples.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Method names.
pub mod name {
    /// `station.info` → [`crate::StationInfo`].
    pub const STATION_INFO: &str = "station.info";
    /// `client.hello {name}` → `{client}`: tell the station who you are (shown to others
    /// as the lease holder).
    pub const CLIENT_HELLO: &str = "client.hello";
    /// `swarm.snapshot` → [`crate::SwarmSnapshot`].
    pub const SNAPSHOT: &str = "swarm.snapshot";
    /// `swarm.subscribe {rate_hz, events}` → `{subscription}`.
    pub const SUBSCRIBE: &str = "swarm.subscribe";
    /// `swarm.unsubscribe {subscription}` → `true`.
    pub const UNSUBSCRIBE: &str = "swarm.unsubscribe";
    /// `swarm.series {blimp, since_ms}` → `[SeriesPoint]`.
    pub const SERIES: &str = "swarm.series";
    /// `swarm.events {since_ms}` → `[Event]` (recent events).
    pub const EVENTS: &str = "swarm.events";
    /// `blimp.set_mode {blimp, mode}` → [`crate::CommandResult`].
    pub const SET_MODE: &str = "blimp.set_mode";
    /// `blimp.stop {blimp}` → [`crate::CommandResult`].
    pub const STOP: &str = "blimp.stop";
    /// `blimp.land {blimp}` (`"all"` allowed) → `[CommandResult]`.
    pub const LAND: &str = "blimp.land";
    /// `blimp.service {blimp, service, confirm: true}` → [`crate::CommandResult`].
    pub const SERVICE: &str = "blimp.service";
    /// `manual.take {blimp}` → [`crate::CommandResult`]; refused with
    /// [`crate::codes::LEASE_HELD`] naming the holder.
    pub const MANUAL_TAKE: &str = "manual.take";
    /// `manual.input {blimp, height, yaw, forward, aux}` → `true` (absolute setpoints; the
    /// station renews the lease at ≥ 20 Hz with the latest input while this client holds it).
    pub const MANUAL_INPUT: &str = "manual.input";
    /// `manual.release {blimp, mode?}` → [`crate::CommandResult`] (hands back to `mode`,
    /// default `auto`).
    pub const MANUAL_RELEASE: &str = "manual.release";
    /// `estop.all` → [`crate::EstopReport`].
    pub const ESTOP_ALL: &str = "estop.all";
    /// `estop.release {confirm: true}` → `[CommandResult]`.
    pub const ESTOP_RELEASE: &str = "estop.release";
    /// `param.list` → `[ParamInfo]`.
    pub const PARAM_LIST: &str = "param.list";
    /// `param.get {blimps, names?}` → `[BlimpParams]`.
    pub const PARAM_GET: &str = "param.get";
    /// `param.set {blimps, values, commit}` → [`crate::PushReport`].
    pub const PARAM_SET: &str = "param.set";
    /// `param.push {blimps, profile, path?, commit}` → [`crate::PushReport`].
    pub const PARAM_PUSH: &str = "param.push";
    /// `param.diff {blimps, profile?, path?}` → `[ParamDiff]`.
    pub const PARAM_DIFF: &str = "param.diff";
    /// `param.revert {blimps, to: "stored"|"default", commit}` → [`crate::PushReport`].
    pub const PARAM_REVERT: &str = "param.revert";
    /// `roster.list` → `[RosterEntry]`.
    pub const ROSTER_LIST: &str = "roster.list";
    /// `roster.add {mac, name?}` → [`crate::RosterEntry`].
    pub const ROSTER_ADD: &str = "roster.add";
    /// `replay.status` → [`crate::ReplayStatus`] (refused with [`crate::codes::UNSUPPORTED`]
    /// on a live link).
    pub const REPLAY_STATUS: &str = "replay.status";
    /// `replay.pause {paused}` → [`crate::ReplayStatus`].
    pub const REPLAY_PAUSE: &str = "replay.pause";
    /// `replay.speed {speed}` (0.1…64) → [`crate::ReplayStatus`].
    pub const REPLAY_SPEED: &str = "replay.speed";
    /// `replay.seek {t_ms}` (ms from the start of the recording) → [`crate::ReplayStatus`]
    /// once the replay stands there.
    pub const REPLAY_SEEK: &str = "replay.seek";

    /// Every method, in the order `docs/api.md` lists them (a test keeps the two in step).
    pub const ALL: &[&str] = &[
        STATION_INFO,
        CLIENT_HELLO,
        SNAPSHOT,
        SUBSCRIBE,
        UNSUBSCRIBE,
        SERIES,
        EVENTS,
        SET_MODE,
        STOP,
        LAND,
        SERVICE,
        MANUAL_TAKE,
        MANUAL_INPUT,
        MANUAL_RELEASE,
        ESTOP_ALL,
        ESTOP_RELEASE,
        PARAM_LIST,
        PARAM_GET,
        PARAM_SET,
        PARAM_PUSH,
        PARAM_DIFF,
        PARAM_REVERT,
        ROSTER_LIST,
        ROSTER_ADD,
        REPLAY_STATUS,
        REPLAY_PAUSE,
        REPLAY_SPEED,
        REPLAY_SEEK,
    ];
}

/// Notification names.
pub mod notify {
    /// A swarm snapshot (subscription with a rate): `{subscription, snapshot}`.
    pub const SNAPSHOT: &str = "swarm.snapshot";
    /// An event (subscription with `events: true`): `{subscription, event}`.
    pub const EVENT: &str = "swarm.event";
    /// Progress of a parameter transaction this client started: [`crate::PushProgress`].
    pub const PARAM_PROGRESS: &str = "param.progress";
}

/// `client.hello`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct HelloParams {
    /// A name for this client (e.g. `console@laptop`).
    pub name: String,
}

/// `swarm.subscribe`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct SubscribeParams {
    /// Snapshot rate, Hz (0 = no snapshots). Capped at 50.
    #[serde(default)]
    pub rate_hz: f32,
    /// Also deliver events.
    #[serde(default)]
    pub events: bool,
}

/// `swarm.unsubscribe`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct UnsubscribeParams {
    /// Subscription id from `swarm.subscribe`.
    pub subscription: u64,
}

/// `swarm.series`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct SeriesParams {
    /// Blimp.
    pub blimp: String,
    /// Only points newer than this station time (ms).
    #[serde(default)]
    pub since_ms: u64,
}

/// `swarm.events`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct EventsParams {
    /// Only events newer than this station time (ms).
    #[serde(default)]
    pub since_ms: u64,
}

/// Parameters naming one blimp.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct BlimpParam {
    /// Blimp name, radio id or MAC (`"all"` where a method allows it).
    pub blimp: String,
}

/// `blimp.set_mode`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct SetModeParams {
    /// Blimp.
    pub blimp: String,
    /// `stop`, `auto`, `auto_balloon`, `auto_goal`, `land` (Manual goes through `manual.take`).
    pub mode: String,
}

/// `blimp.service`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ServiceParams {
    /// Blimp.
    pub blimp: String,
    /// `esc_calibrate` or `actuator_test`.
    pub service: String,
    /// Must be `true`: these commands spin motors.
    #[serde(default)]
    pub confirm: bool,
}

/// `manual.input`: absolute setpoints.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ManualInputParams {
    /// Blimp.
    pub blimp: String,
    /// Height setpoint, m.
    pub height: f32,
    /// Yaw setpoint, rad.
    pub yaw: f32,
    /// Forward thrust, -1…1.
    pub forward: f32,
    /// Auxiliary (reel), -1…1.
    #[serde(default)]
    pub aux: f32,
}

/// `manual.release`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ReleaseParams {
    /// Blimp.
    pub blimp: String,
    /// Mode to hand back to (default `auto`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode: Option<String>,
}

/// `estop.release`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ConfirmParams {
    /// Must be `true`.
    #[serde(default)]
    pub confirm: bool,
}

/// `param.get`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ParamGetParams {
    /// Blimps (names, ids, MACs or `"all"`).
    pub blimps: Vec<String>,
    /// Only these parameters (default: all).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub names: Option<Vec<String>>,
}

/// `param.set`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ParamSetParams {
    /// Blimps.
    pub blimps: Vec<String>,
    /// Values by name.
    pub values: serde_json::Map<String, Value>,
    /// Also commit to flash.
    #[serde(default)]
    pub commit: bool,
}

/// `param.push`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ParamPushParams {
    /// Blimps.
    pub blimps: Vec<String>,
    /// The profile's TOML text.
    pub profile: String,
    /// The profile's file name, used in error messages (`file:line`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    /// Commit to flash (default true).
    #[serde(default = "yes")]
    pub commit: bool,
}

fn yes() -> bool {
    true
}

/// `param.diff`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ParamDiffParams {
    /// Blimps.
    pub blimps: Vec<String>,
    /// Reference profile TOML (default: the table defaults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<String>,
    /// Its file name, for error messages.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
}

/// `param.revert`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ParamRevertParams {
    /// Blimps.
    pub blimps: Vec<String>,
    /// `stored` (drop uncommitted changes) or `default` (factory values).
    pub to: String,
    /// Also commit (only meaningful for `default`).
    #[serde(default)]
    pub commit: bool,
}

/// `roster.add`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct RosterAddParams {
    /// MAC of the (heard) blimp.
    pub mac: String,
    /// Name (default `blimp-<id>`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
}

/// `swarm.subscribe` answer and notification wrapper.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Subscription {
    /// Subscription id.
    pub subscription: u64,
}

/// `replay.pause`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ReplayPauseParams {
    /// Pause (`true`) or play (`false`).
    pub paused: bool,
}

/// `replay.speed`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ReplaySpeedParams {
    /// Speed factor, 0.1…64 (1 = the recorded pace).
    pub speed: f32,
}

/// `replay.seek`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ReplaySeekParams {
    /// Target, ms from the start of the recording (past the end: the end).
    pub t_ms: u64,
}
