//! The API calls the console makes, as plain data: the app decides *what* to ask (sans-IO), the
//! connection sends it and hands the answer back as a [`crate::StationMsg::Reply`].

use mochi_api::methods::{self, name};
use serde_json::{Value, json};

/// One request to the station.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// `manual.take {blimp}`.
    TakeManual {
        /// Blimp MAC.
        blimp: String,
    },
    /// `manual.input` (absolute setpoints; latest wins).
    ManualInput(methods::ManualInputParams),
    /// `manual.release {blimp, mode}`.
    Release {
        /// Blimp MAC.
        blimp: String,
        /// Mode to hand back to.
        mode: String,
    },
    /// `blimp.set_mode {blimp, mode}`.
    SetMode {
        /// Blimp MAC.
        blimp: String,
        /// Mode name.
        mode: String,
    },
    /// `blimp.stop {blimp}`.
    Stop {
        /// Blimp MAC.
        blimp: String,
    },
    /// `blimp.land {blimp: "all"}`.
    LandAll,
    /// `estop.all`.
    EstopAll,
    /// `estop.release {confirm: true}`.
    EstopRelease,
    /// `param.list`.
    ParamList,
    /// `param.get {blimps: [blimp]}`.
    ParamGet {
        /// Blimp MAC.
        blimp: String,
    },
    /// `param.set {blimps: [blimp], values, commit}`.
    ParamSet {
        /// Blimp MAC.
        blimp: String,
        /// Values by name.
        values: serde_json::Map<String, Value>,
        /// Commit to flash.
        commit: bool,
    },
    /// `param.push {blimps, profile, path, commit: true}`.
    ParamPush {
        /// Blimp MACs.
        blimps: Vec<String>,
        /// Profile TOML text.
        profile: String,
        /// File name (for error messages).
        path: String,
    },
    /// `swarm.series {blimp, since_ms}`.
    Series {
        /// Blimp MAC.
        blimp: String,
        /// Only newer points.
        since_ms: u64,
    },
    /// `swarm.events {since_ms}`.
    Events {
        /// Only newer events.
        since_ms: u64,
    },
    /// `replay.pause {paused}` → the replay's status.
    ReplayPause {
        /// Pause (true) or resume.
        paused: bool,
    },
    /// `replay.speed {speed}` (0.1…64) → the replay's status.
    ReplaySpeed {
        /// Speed factor.
        speed: f32,
    },
    /// `replay.seek {t_ms}` → the replay's status once it stands there.
    ReplaySeek {
        /// Target, ms from the start of the recording.
        t_ms: u64,
    },
}

impl Request {
    /// The JSON-RPC method name.
    pub fn method(&self) -> &'static str {
        match self {
            Request::TakeManual { .. } => name::MANUAL_TAKE,
            Request::ManualInput(_) => name::MANUAL_INPUT,
            Request::Release { .. } => name::MANUAL_RELEASE,
            Request::SetMode { .. } => name::SET_MODE,
            Request::Stop { .. } => name::STOP,
            Request::LandAll => name::LAND,
            Request::EstopAll => name::ESTOP_ALL,
            Request::EstopRelease => name::ESTOP_RELEASE,
            Request::ParamList => name::PARAM_LIST,
            Request::ParamGet { .. } => name::PARAM_GET,
            Request::ParamSet { .. } => name::PARAM_SET,
            Request::ParamPush { .. } => name::PARAM_PUSH,
            Request::Series { .. } => name::SERIES,
            Request::Events { .. } => name::EVENTS,
            Request::ReplayPause { .. } => name::REPLAY_PAUSE,
            Request::ReplaySpeed { .. } => name::REPLAY_SPEED,
            Request::ReplaySeek { .. } => name::REPLAY_SEEK,
        }
    }

    /// The JSON-RPC params object.
    pub fn params(&self) -> Value {
        match self {
            Request::TakeManual { blimp } | Request::Stop { blimp } => json!({ "blimp": blimp }),
            Request::ManualInput(p) => serde_json::to_value(p).unwrap_or(Value::Null),
            Request::Release { blimp, mode } => json!({ "blimp": blimp, "mode": mode }),
            Request::SetMode { blimp, mode } => json!({ "blimp": blimp, "mode": mode }),
            Request::LandAll => json!({ "blimp": "all" }),
            Request::EstopAll | Request::ParamList => json!({}),
            Request::EstopRelease => json!({ "confirm": true }),
            Request::ParamGet { blimp } => json!({ "blimps": [blimp] }),
            Request::ParamSet {
                blimp,
                values,
                commit,
            } => {
                json!({ "blimps": [blimp], "values": values, "commit": commit })
            }
            Request::ParamPush {
                blimps,
                profile,
                path,
            } => {
                json!({ "blimps": blimps, "profile": profile, "path": path, "commit": true })
            }
            Request::Series { blimp, since_ms } => json!({ "blimp": blimp, "since_ms": since_ms }),
            Request::Events { since_ms } => json!({ "since_ms": since_ms }),
            Request::ReplayPause { paused } => json!({ "paused": paused }),
            Request::ReplaySpeed { speed } => json!({ "speed": speed }),
            Request::ReplaySeek { t_ms } => json!({ "t_ms": t_ms }),
        }
    }

    /// True for commands that need a link able to transmit (shown unavailable in replay).
    pub fn transmits(&self) -> bool {
        !matches!(
            self,
            Request::ParamList
                | Request::ParamGet { .. }
                | Request::Series { .. }
                | Request::Events { .. }
                | Request::ReplayPause { .. }
                | Request::ReplaySpeed { .. }
                | Request::ReplaySeek { .. }
        )
    }
}

/// Why a request failed, as the console shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct CallError {
    /// JSON-RPC error code, when the station answered with one.
    pub code: Option<i64>,
    /// Message.
    pub message: String,
    /// `data.holder` of a lease refusal.
    pub holder: Option<String>,
}

impl CallError {
    /// An error that is not from the station (disconnected, decode).
    pub fn local(message: impl Into<String>) -> Self {
        CallError {
            code: None,
            message: message.into(),
            holder: None,
        }
    }
}

impl From<mochi_api::ClientError> for CallError {
    fn from(e: mochi_api::ClientError) -> Self {
        match e {
            mochi_api::ClientError::Rpc(r) => CallError {
                code: Some(r.code),
                holder: r
                    .data
                    .as_ref()
                    .and_then(|d| d.get("holder"))
                    .and_then(|h| h.as_str())
                    .map(String::from),
                message: r.message,
            },
            other => CallError::local(other.to_string()),
        }
    }
}
