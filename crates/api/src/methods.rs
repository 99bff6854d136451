//! The method table: each API method is one type implementing [`Method`] with its wire name,
//! its params and its result (in the spirit of postcard-rpc's `endpoints!`). The station
//! routes by it, [`crate::Client::call`] is typed by it, and [`schema`] emits it as JSON
//! Schema (`docs/api.schema.json`, checked by a test). `docs/api.md` lists the methods.
//!
//! Every params type also says what a valid request is ([`Check`]): a wrong type, a missing
//! required value or a value out of range is refused with -32602 naming the field, and
//! nothing runs.

use schemars::JsonSchema;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::vocab::{Mode, SeriesField};

/// Version of this contract, reported by `station.info` (`api_version`). It grows when a
/// method, a params field or a result field changes meaning or goes away.
pub const API_VERSION: u32 = 1;

/// One API method: its wire name, its params and its result.
pub trait Method {
    /// Wire name, e.g. `swarm.snapshot`.
    const NAME: &'static str;
    /// The params object.
    type Params: Serialize + DeserializeOwned + JsonSchema + Check + Send + Sync;
    /// The result.
    type Result: Serialize + DeserializeOwned + JsonSchema + Send;
}

/// A request field that is wrong: which field, and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct FieldError {
    /// The field's path in the params object, e.g. `index` or `values.kpz`.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}

impl FieldError {
    /// `field` is wrong because of `message`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        FieldError {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// What a valid params object is, beyond its types: ranges, required combinations,
/// non-empty selectors.
pub trait Check {
    /// `Ok` when the request may run.
    fn check(&self) -> Result<(), FieldError> {
        Ok(())
    }
}

/// The word that selects every blimp where a command takes blimps.
pub const ALL: &str = "all";

/// A `blimp` field of a command that takes one blimp or `"all"`.
pub fn check_blimp_or_all(field: &str, s: &str) -> Result<(), FieldError> {
    check_selector(field, s)
}

/// A `blimp` field that names exactly one blimp (`"all"` refused).
pub fn check_one_blimp(field: &str, s: &str) -> Result<(), FieldError> {
    check_selector(field, s)?;
    if s.trim() == ALL {
        return Err(FieldError::new(field, "names one blimp here, not \"all\""));
    }
    Ok(())
}

fn check_selector(field: &str, s: &str) -> Result<(), FieldError> {
    if s.split(',').any(|p| p.trim().is_empty()) {
        return Err(FieldError::new(
            field,
            "empty blimp name (give a roster name, radio id, MAC or \"all\")",
        ));
    }
    Ok(())
}

/// A `blimps` list: at least one element, none empty.
pub fn check_blimps(field: &str, list: &[String]) -> Result<(), FieldError> {
    if list.is_empty() {
        return Err(FieldError::new(
            field,
            "no blimps selected (give names, ids, MACs or \"all\")",
        ));
    }
    for (k, s) in list.iter().enumerate() {
        check_selector(&format!("{field}[{k}]"), s)?;
    }
    Ok(())
}

fn check_range(field: &str, v: f32, lo: f32, hi: f32) -> Result<(), FieldError> {
    if v.is_nan() {
        return Err(FieldError::new(field, "is NaN"));
    }
    if !(lo..=hi).contains(&v) {
        return Err(FieldError::new(
            field,
            format!("{v} is out of range [{lo}, {hi}]"),
        ));
    }
    Ok(())
}

fn check_mode(field: &str, m: Mode) -> Result<(), FieldError> {
    match m {
        Mode::Manual => Err(FieldError::new(
            field,
            "manual is entered with manual.take, not asked for",
        )),
        Mode::Unknown => Err(FieldError::new(
            field,
            "unknown mode (stop, auto, auto_balloon, auto_goal, land)",
        )),
        _ => Ok(()),
    }
}

/// The manual input rule, one for every setpoint: a finite number inside its range, or the
/// request is refused (never clamped).
pub mod manual {
    /// Height setpoint range, m.
    pub const HEIGHT_M: (f32, f32) = (0.0, 50.0);
    /// Yaw setpoint range, rad (−π…π, rounded out).
    #[allow(clippy::approx_constant)] // just above π, so that ±π itself is in range
    pub const YAW_RAD: (f32, f32) = (-3.1416, 3.1416);
    /// Forward thrust range.
    pub const FORWARD: (f32, f32) = (-1.0, 1.0);
    /// Auxiliary (reel) range.
    pub const AUX: (f32, f32) = (-1.0, 1.0);
}

/// No params (`{}` or absent).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct NoParams {}
impl Check for NoParams {}

/// `client.hello`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct HelloParams {
    /// A name for this client (e.g. `console@laptop`).
    pub name: String,
}
impl Check for HelloParams {
    fn check(&self) -> Result<(), FieldError> {
        if self.name.trim().is_empty() || self.name.chars().any(char::is_control) {
            return Err(FieldError::new("name", "must be printable and not empty"));
        }
        Ok(())
    }
}

/// Answer of `client.hello`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct HelloResult {
    /// How other clients see this one (e.g. as a lease holder).
    pub client: String,
}

/// `swarm.subscribe`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct SubscribeParams {
    /// Snapshot rate, Hz (0 = no snapshots). Capped at 50.
    #[serde(default)]
    pub rate_hz: f32,
    /// Also deliver events.
    #[serde(default)]
    pub events: bool,
}
impl Check for SubscribeParams {
    fn check(&self) -> Result<(), FieldError> {
        if !(self.rate_hz.is_finite() && self.rate_hz >= 0.0) {
            return Err(FieldError::new("rate_hz", "must be a number >= 0"));
        }
        Ok(())
    }
}

/// `swarm.unsubscribe`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct UnsubscribeParams {
    /// Subscription id from `swarm.subscribe`.
    pub subscription: u64,
}
impl Check for UnsubscribeParams {}

/// `swarm.series`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct SeriesParams {
    /// Blimp (one).
    pub blimp: String,
    /// Only points newer than this station time (ms); 0 (the default): every point.
    #[serde(default)]
    pub since_ms: u64,
    /// Fields to carry in each point's `values`, besides its named members (empty: none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fields: Vec<SeriesField>,
}
impl Check for SeriesParams {
    fn check(&self) -> Result<(), FieldError> {
        check_one_blimp("blimp", &self.blimp)?;
        if self.fields.contains(&SeriesField::Unknown) {
            let known: Vec<_> = SeriesField::KNOWN.iter().map(|f| f.as_str()).collect();
            return Err(FieldError::new(
                "fields",
                format!(
                    "names a field this station does not know (known: {})",
                    known.join(", ")
                ),
            ));
        }
        Ok(())
    }
}

/// `swarm.events`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct EventsParams {
    /// Only events newer than this station time (ms); 0 (the default): every event.
    #[serde(default)]
    pub since_ms: u64,
}
impl Check for EventsParams {}

/// Params naming one blimp, or every blimp with `"all"` (`blimp.stop`, `blimp.land`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct BlimpParam {
    /// Blimp name, radio id or MAC, or `"all"`.
    pub blimp: String,
}
impl Check for BlimpParam {
    fn check(&self) -> Result<(), FieldError> {
        check_blimp_or_all("blimp", &self.blimp)
    }
}

/// Params naming exactly one blimp (`manual.take`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct OneBlimpParam {
    /// Blimp name, radio id or MAC.
    pub blimp: String,
}
impl Check for OneBlimpParam {
    fn check(&self) -> Result<(), FieldError> {
        check_one_blimp("blimp", &self.blimp)
    }
}

/// `blimp.set_mode`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct SetModeParams {
    /// Blimp, or `"all"`.
    pub blimp: String,
    /// `stop`, `auto`, `auto_balloon`, `auto_goal`, `land` (Manual goes through `manual.take`).
    pub mode: Mode,
}
impl Check for SetModeParams {
    fn check(&self) -> Result<(), FieldError> {
        check_blimp_or_all("blimp", &self.blimp)?;
        check_mode("mode", self.mode)
    }
}

/// A maintenance service.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Service {
    /// Calibrate the ESCs.
    EscCalibrate,
    /// Run one actuator (`index`, `level`, `ms`).
    ActuatorTest,
}

/// `blimp.service`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ServiceParams {
    /// Blimp, or `"all"`.
    pub blimp: String,
    /// The service.
    pub service: Service,
    /// Must be `true`: these commands spin motors.
    #[serde(default)]
    pub confirm: bool,
    /// `actuator_test`: the actuator, 0–3 (required).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub index: Option<u8>,
    /// `actuator_test`: the level, 0–1 (required).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level: Option<f32>,
    /// `actuator_test`: how long, 1–10000 ms (required).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ms: Option<u16>,
}
impl Check for ServiceParams {
    fn check(&self) -> Result<(), FieldError> {
        check_blimp_or_all("blimp", &self.blimp)?;
        if self.service == Service::ActuatorTest {
            let need = |f: &str| FieldError::new(f, "required for actuator_test");
            let index = self.index.ok_or_else(|| need("index"))?;
            let level = self.level.ok_or_else(|| need("level"))?;
            let ms = self.ms.ok_or_else(|| need("ms"))?;
            if index > 3 {
                return Err(FieldError::new("index", format!("{index} is not 0–3")));
            }
            check_range("level", level, 0.0, 1.0)?;
            if !(1..=10_000).contains(&ms) {
                return Err(FieldError::new("ms", format!("{ms} is not 1–10000")));
            }
        }
        Ok(())
    }
}

/// `manual.input`: absolute setpoints, each a finite number inside its range ([`manual`]).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ManualInputParams {
    /// Blimp (one).
    pub blimp: String,
    /// Height setpoint, m (0…50).
    pub height: f32,
    /// Yaw setpoint, rad (−π…π).
    pub yaw: f32,
    /// Forward thrust, −1…1.
    pub forward: f32,
    /// Auxiliary (reel), −1…1.
    #[serde(default)]
    pub aux: f32,
}
impl Check for ManualInputParams {
    fn check(&self) -> Result<(), FieldError> {
        check_one_blimp("blimp", &self.blimp)?;
        let r = |f: &str, v: f32, (lo, hi): (f32, f32)| check_range(f, v, lo, hi);
        r("height", self.height, manual::HEIGHT_M)?;
        r("yaw", self.yaw, manual::YAW_RAD)?;
        r("forward", self.forward, manual::FORWARD)?;
        r("aux", self.aux, manual::AUX)
    }
}

/// `manual.release`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ReleaseParams {
    /// Blimp (one).
    pub blimp: String,
    /// Mode to hand back to (default `auto`; not `manual`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode: Option<Mode>,
}
impl Check for ReleaseParams {
    fn check(&self) -> Result<(), FieldError> {
        check_one_blimp("blimp", &self.blimp)?;
        match self.mode {
            Some(m) => check_mode("mode", m),
            None => Ok(()),
        }
    }
}

/// `estop.release`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ConfirmParams {
    /// Must be `true`.
    #[serde(default)]
    pub confirm: bool,
}
impl Check for ConfirmParams {}

/// `param.get`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ParamGetParams {
    /// Blimps (names, ids, MACs or `"all"`).
    pub blimps: Vec<String>,
    /// Only these parameters (default: all).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub names: Option<Vec<String>>,
}
impl Check for ParamGetParams {
    fn check(&self) -> Result<(), FieldError> {
        check_blimps("blimps", &self.blimps)
    }
}

/// `param.set`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ParamSetParams {
    /// Blimps (names, ids, MACs or `"all"`).
    pub blimps: Vec<String>,
    /// Values by name.
    pub values: serde_json::Map<String, Value>,
    /// Also commit to flash.
    #[serde(default)]
    pub commit: bool,
}
impl Check for ParamSetParams {
    fn check(&self) -> Result<(), FieldError> {
        check_blimps("blimps", &self.blimps)?;
        if self.values.is_empty() {
            return Err(FieldError::new("values", "no values given"));
        }
        Ok(())
    }
}

/// `param.push`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ParamPushParams {
    /// Blimps (names, ids, MACs or `"all"`).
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
impl Check for ParamPushParams {
    fn check(&self) -> Result<(), FieldError> {
        check_blimps("blimps", &self.blimps)
    }
}

fn yes() -> bool {
    true
}

/// `param.diff`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ParamDiffParams {
    /// Blimps (names, ids, MACs or `"all"`).
    pub blimps: Vec<String>,
    /// Reference profile TOML (default: the table defaults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<String>,
    /// Its file name, for error messages.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
}
impl Check for ParamDiffParams {
    fn check(&self) -> Result<(), FieldError> {
        check_blimps("blimps", &self.blimps)
    }
}

/// Where `param.revert` goes back to.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RevertTo {
    /// Drop uncommitted changes (the stored bank).
    #[default]
    Stored,
    /// The factory values (the table defaults).
    Default,
}

/// `param.revert`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ParamRevertParams {
    /// Blimps (names, ids, MACs or `"all"`).
    pub blimps: Vec<String>,
    /// `stored` (drop uncommitted changes) or `default` (factory values).
    pub to: RevertTo,
    /// Also commit (only meaningful for `default`).
    #[serde(default)]
    pub commit: bool,
}
impl Check for ParamRevertParams {
    fn check(&self) -> Result<(), FieldError> {
        check_blimps("blimps", &self.blimps)
    }
}

/// `roster.add`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct RosterAddParams {
    /// MAC of the (heard) blimp.
    pub mac: String,
    /// Name (default `blimp-<id>`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
}
impl Check for RosterAddParams {}

/// `swarm.subscribe` answer.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct Subscription {
    /// Subscription id.
    pub subscription: u64,
}

/// `replay.pause`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ReplayPauseParams {
    /// Pause (`true`) or play (`false`).
    pub paused: bool,
}
impl Check for ReplayPauseParams {}

/// `replay.speed`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ReplaySpeedParams {
    /// Speed factor, 0.1…64 (1 = the recorded pace).
    pub speed: f32,
}
impl Check for ReplaySpeedParams {}

/// `replay.seek`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ReplaySeekParams {
    /// Target, ms from the start of the recording (past the end: the end).
    pub t_ms: u64,
}
impl Check for ReplaySeekParams {}

/// `swarm.snapshot` notification.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct SnapshotNote {
    /// The subscription it belongs to.
    pub subscription: u64,
    /// The swarm now.
    pub snapshot: crate::types::SwarmSnapshot,
}

/// `swarm.event` notification.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct EventNote {
    /// The subscription it belongs to.
    pub subscription: u64,
    /// What happened.
    pub event: crate::types::Event,
}

/// One entry of the table, for the schema and the doc check.
pub struct Entry {
    /// Wire name.
    pub name: &'static str,
    /// JSON Schema of the params.
    pub params: fn(&mut schemars::SchemaGenerator) -> schemars::Schema,
    /// JSON Schema of the result.
    pub result: fn(&mut schemars::SchemaGenerator) -> schemars::Schema,
}

macro_rules! methods {
    ($($(#[$m:meta])* $ty:ident $konst:ident = $name:literal : $params:ty => $result:ty;)*) => {
        $(
            $(#[$m])*
            #[derive(Debug, Clone, Copy)]
            pub struct $ty;
            impl Method for $ty {
                const NAME: &'static str = $name;
                type Params = $params;
                type Result = $result;
            }
        )*

        /// Method names, as constants.
        pub mod name {
            $(
                #[doc = concat!("`", $name, "`.")]
                pub const $konst: &str = $name;
            )*
            /// Every method, in the order `docs/api.md` lists them.
            pub const ALL: &[&str] = &[$($konst,)*];
        }

        /// The whole table, in the order `docs/api.md` lists the methods.
        pub const TABLE: &[Entry] = &[$(
            Entry {
                name: $name,
                params: |g| g.subschema_for::<$params>(),
                result: |g| g.subschema_for::<$result>(),
            },
        )*];
    };
}

methods! {
    /// `station.info` → [`crate::StationInfo`].
    StationInfo STATION_INFO = "station.info": NoParams => crate::types::StationInfo;
    /// `client.hello {name}`: name this client.
    Hello CLIENT_HELLO = "client.hello": HelloParams => HelloResult;
    /// `swarm.snapshot` → [`crate::SwarmSnapshot`].
    Snapshot SNAPSHOT = "swarm.snapshot": NoParams => crate::types::SwarmSnapshot;
    /// `swarm.subscribe {rate_hz, events}` → `{subscription}`.
    Subscribe SUBSCRIBE = "swarm.subscribe": SubscribeParams => Subscription;
    /// `swarm.unsubscribe {subscription}` → whether it existed.
    Unsubscribe UNSUBSCRIBE = "swarm.unsubscribe": UnsubscribeParams => bool;
    /// `swarm.series {blimp, since_ms, fields}` → the ring buffer.
    Series SERIES = "swarm.series": SeriesParams => Vec<crate::types::SeriesPoint>;
    /// `swarm.events {since_ms}` → recent events.
    Events EVENTS = "swarm.events": EventsParams => Vec<crate::types::Event>;
    /// `blimp.set_mode {blimp, mode}` → one confirmation per blimp.
    SetMode SET_MODE = "blimp.set_mode": SetModeParams => Vec<crate::types::CommandResult>;
    /// `blimp.stop {blimp}` → one confirmation per blimp.
    Stop STOP = "blimp.stop": BlimpParam => Vec<crate::types::CommandResult>;
    /// `blimp.land {blimp}` → one confirmation per blimp.
    Land LAND = "blimp.land": BlimpParam => Vec<crate::types::CommandResult>;
    /// `blimp.service {blimp, service, confirm: true, …}` → one confirmation per blimp.
    ServiceCall SERVICE = "blimp.service": ServiceParams => Vec<crate::types::CommandResult>;
    /// `manual.take {blimp}` → the confirmation; refused with
    /// [`crate::codes::LEASE_HELD`] naming the holder.
    ManualTake MANUAL_TAKE = "manual.take": OneBlimpParam => crate::types::CommandResult;
    /// `manual.input {blimp, height, yaw, forward, aux}` → `true`.
    ManualInput MANUAL_INPUT = "manual.input": ManualInputParams => bool;
    /// `manual.release {blimp, mode?}` → the confirmation of the mode.
    ManualRelease MANUAL_RELEASE = "manual.release": ReleaseParams => crate::types::CommandResult;
    /// `estop.all` → [`crate::EstopReport`].
    EstopAll ESTOP_ALL = "estop.all": NoParams => crate::types::EstopReport;
    /// `estop.release {confirm: true}` → one confirmation per blimp.
    EstopRelease ESTOP_RELEASE = "estop.release": ConfirmParams => Vec<crate::types::CommandResult>;
    /// `param.list` → the parameter table.
    ParamList PARAM_LIST = "param.list": NoParams => Vec<crate::types::ParamInfo>;
    /// `param.get {blimps, names?}` → values per blimp.
    ParamGet PARAM_GET = "param.get": ParamGetParams => Vec<crate::types::BlimpParams>;
    /// `param.set {blimps, values, commit}` → [`crate::PushReport`].
    ParamSet PARAM_SET = "param.set": ParamSetParams => crate::types::PushReport;
    /// `param.push {blimps, profile, path?, commit}` → [`crate::PushReport`].
    ParamPush PARAM_PUSH = "param.push": ParamPushParams => crate::types::PushReport;
    /// `param.diff {blimps, profile?, path?}` → the differences.
    ParamDiff PARAM_DIFF = "param.diff": ParamDiffParams => Vec<crate::types::ParamDiff>;
    /// `param.revert {blimps, to, commit}` → [`crate::PushReport`].
    ParamRevert PARAM_REVERT = "param.revert": ParamRevertParams => crate::types::PushReport;
    /// `roster.list` → the roster.
    RosterList ROSTER_LIST = "roster.list": NoParams => Vec<crate::types::RosterEntry>;
    /// `roster.add {mac, name?}` → the new entry.
    RosterAdd ROSTER_ADD = "roster.add": RosterAddParams => crate::types::RosterEntry;
    /// `replay.status` → [`crate::ReplayStatus`] (refused with
    /// [`crate::codes::UNSUPPORTED`] on a live link).
    ReplayStatus REPLAY_STATUS = "replay.status": NoParams => crate::types::ReplayStatus;
    /// `replay.pause {paused}` → [`crate::ReplayStatus`].
    ReplayPause REPLAY_PAUSE = "replay.pause": ReplayPauseParams => crate::types::ReplayStatus;
    /// `replay.speed {speed}` (0.1…64) → [`crate::ReplayStatus`].
    ReplaySpeed REPLAY_SPEED = "replay.speed": ReplaySpeedParams => crate::types::ReplayStatus;
    /// `replay.seek {t_ms}` → [`crate::ReplayStatus`] once the replay stands there.
    ReplaySeek REPLAY_SEEK = "replay.seek": ReplaySeekParams => crate::types::ReplayStatus;
}

/// Notification names.
pub mod notify {
    /// A swarm snapshot (subscription with a rate): [`super::SnapshotNote`].
    pub const SNAPSHOT: &str = "swarm.snapshot";
    /// An event (subscription with `events: true`): [`super::EventNote`].
    pub const EVENT: &str = "swarm.event";
    /// Progress of a parameter transaction this client started: [`crate::PushProgress`].
    pub const PARAM_PROGRESS: &str = "param.progress";
}

/// The table as one JSON document (`docs/api.schema.json`):
/// `{api_version, methods: {name: {params, result}}, notifications: {name: {params}}}`, every
/// schema self-contained (no `$ref`), keys sorted.
pub fn schema() -> Value {
    let settings = schemars::generate::SchemaSettings::draft2020_12().with(|s| {
        s.inline_subschemas = true;
    });
    let mut g = settings.into_generator();
    let mut methods = serde_json::Map::new();
    for e in TABLE {
        methods.insert(
            e.name.to_string(),
            serde_json::json!({ "params": (e.params)(&mut g), "result": (e.result)(&mut g) }),
        );
    }
    let mut notes = serde_json::Map::new();
    notes.insert(
        notify::SNAPSHOT.into(),
        serde_json::json!({ "params": g.subschema_for::<SnapshotNote>() }),
    );
    notes.insert(
        notify::EVENT.into(),
        serde_json::json!({ "params": g.subschema_for::<EventNote>() }),
    );
    notes.insert(
        notify::PARAM_PROGRESS.into(),
        serde_json::json!({ "params": g.subschema_for::<crate::types::PushProgress>() }),
    );
    serde_json::json!({
        "api_version": API_VERSION,
        "methods": methods,
        "notifications": notes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn service(v: Value) -> Result<(), String> {
        let p: ServiceParams = serde_json::from_value(v).map_err(|e| e.to_string())?;
        p.check().map_err(|e| e.to_string())
    }

    #[test]
    fn series_fields_are_named_and_an_unknown_one_is_refused_by_name() {
        let parse = |v: Value| -> Result<SeriesParams, String> {
            let p: SeriesParams = serde_json::from_value(v).map_err(|e| e.to_string())?;
            p.check().map_err(|e| e.to_string())?;
            Ok(p)
        };
        let p = parse(serde_json::json!({"blimp": "b1", "fields": ["vz", "battery_v"]})).unwrap();
        assert_eq!(p.fields, [SeriesField::Vz, SeriesField::BatteryV]);
        assert!(
            parse(serde_json::json!({"blimp": "b1"}))
                .unwrap()
                .fields
                .is_empty()
        );
        let e = parse(serde_json::json!({"blimp": "b1", "fields": ["vz", "warp"]})).unwrap_err();
        assert!(e.contains("fields") && e.contains("yaw_rate"), "{e}");
        // Without fields the params serialise as a client that does not know them sends.
        let plain = SeriesParams {
            blimp: "b1".into(),
            since_ms: 5,
            fields: vec![],
        };
        assert_eq!(
            serde_json::to_value(&plain).unwrap(),
            serde_json::json!({"blimp": "b1", "since_ms": 5})
        );
    }

    #[test]
    fn actuator_test_needs_every_value_in_range() {
        let ok = serde_json::json!({"blimp": "b1", "service": "actuator_test", "confirm": true,
            "index": 1, "level": 0.2, "ms": 500});
        assert_eq!(service(ok.clone()), Ok(()));
        let with = |k: &str, v: Value| {
            let mut x = ok.clone();
            x[k] = v;
            x
        };
        assert!(service(with("index", serde_json::json!(-1))).is_err());
        assert!(service(with("index", serde_json::json!("2"))).is_err());
        assert!(
            service(with("index", serde_json::json!(4)))
                .unwrap_err()
                .starts_with("index:")
        );
        assert!(service(with("level", serde_json::json!("x"))).is_err());
        assert!(
            service(with("level", serde_json::json!(1.5)))
                .unwrap_err()
                .starts_with("level:")
        );
        assert!(service(with("ms", serde_json::json!(2.5))).is_err());
        let bare = serde_json::json!({"blimp": "b1", "service": "actuator_test", "confirm": true});
        assert_eq!(
            service(bare).unwrap_err(),
            "index: required for actuator_test"
        );
    }

    #[test]
    fn manual_inputs_outside_their_range_are_refused_at_both_ends() {
        let p = |h: f32, f: f32| ManualInputParams {
            blimp: "b1".into(),
            height: h,
            yaw: 0.0,
            forward: f,
            aux: 0.0,
        };
        assert_eq!(p(2.0, 0.5).check(), Ok(()));
        assert_eq!(p(2.0, 5.0).check().unwrap_err().field, "forward");
        assert_eq!(p(2.0, -5.0).check().unwrap_err().field, "forward");
        assert_eq!(p(-100.0, 0.0).check().unwrap_err().field, "height");
        assert_eq!(p(100.0, 0.0).check().unwrap_err().field, "height");
        assert_eq!(p(f32::NAN, 0.0).check().unwrap_err().message, "is NaN");
    }

    #[test]
    fn empty_selectors_are_refused_and_all_is_one_word() {
        let g = |b: Vec<&str>| ParamGetParams {
            blimps: b.into_iter().map(String::from).collect(),
            names: None,
        };
        assert!(g(vec!["all"]).check().is_ok());
        assert!(g(vec!["b1,b2"]).check().is_ok());
        assert_eq!(g(vec![""]).check().unwrap_err().field, "blimps[0]");
        assert_eq!(g(vec![]).check().unwrap_err().field, "blimps");
        assert!(g(vec!["b1,"]).check().is_err());
        let stop = BlimpParam {
            blimp: "all".into(),
        };
        assert!(stop.check().is_ok());
        let take = OneBlimpParam {
            blimp: "all".into(),
        };
        assert_eq!(take.check().unwrap_err().field, "blimp");
        let r = ReleaseParams {
            blimp: "b1".into(),
            mode: Some(Mode::Manual),
        };
        assert_eq!(r.check().unwrap_err().field, "mode");
        let r = ReleaseParams {
            blimp: "b1".into(),
            mode: Some(Mode::Auto),
        };
        assert!(r.check().is_ok());
    }
}
