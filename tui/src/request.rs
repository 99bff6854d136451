//! The API calls the console makes, as plain data: the app decides *what* to ask (sans-IO), the
//! connection sends it and hands the answer back as a [`crate::StationMsg::Reply`].

use mochi_api::methods::{self, name};
use mochi_api::{Client, ClientError, Method, Mode};
use serde::Serialize;
use serde_json::Value;

fn enc<T: Serialize>(p: &T) -> Value {
    serde_json::to_value(p).unwrap_or(Value::Null)
}

/// `M` with the params `p` (built by [`Request::params`]), its typed answer as JSON.
async fn go<M: Method>(c: &Client, p: Value) -> Result<Value, ClientError> {
    let p: M::Params = mochi_api::client::decode(M::NAME, p)?;
    let r = c.call::<M>(&p).await?;
    serde_json::to_value(r).map_err(|e| ClientError::Decode {
        method: M::NAME.into(),
        error: e.to_string(),
    })
}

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
        mode: Mode,
    },
    /// `blimp.set_mode {blimp, mode}`.
    SetMode {
        /// Blimp MAC.
        blimp: String,
        /// Mode.
        mode: Mode,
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

    /// The params object, built from the method's typed params.
    pub fn params(&self) -> Value {
        use methods as m;
        fn one(blimp: &str) -> m::OneBlimpParam {
            m::OneBlimpParam {
                blimp: blimp.into(),
            }
        }
        fn list(blimp: &str) -> Vec<String> {
            vec![blimp.to_string()]
        }
        match self {
            Request::TakeManual { blimp } => enc(&one(blimp)),
            Request::ManualInput(p) => enc(p),
            Request::Release { blimp, mode } => {
                let p = m::ReleaseParams {
                    blimp: blimp.clone(),
                    mode: Some(*mode),
                };
                enc(&p)
            }
            Request::SetMode { blimp, mode } => {
                let p = m::SetModeParams {
                    blimp: blimp.clone(),
                    mode: *mode,
                };
                enc(&p)
            }
            Request::Stop { blimp } => {
                let p = m::BlimpParam {
                    blimp: blimp.clone(),
                };
                enc(&p)
            }
            Request::LandAll => {
                let p = m::BlimpParam {
                    blimp: m::ALL.into(),
                };
                enc(&p)
            }
            Request::EstopAll => enc(&m::NoParams {}),
            Request::EstopRelease => enc(&m::ConfirmParams { confirm: true }),
            Request::ParamList => enc(&m::NoParams {}),
            Request::ParamGet { blimp } => {
                let p = m::ParamGetParams {
                    blimps: list(blimp),
                    names: None,
                };
                enc(&p)
            }
            Request::ParamSet {
                blimp,
                values,
                commit,
            } => {
                let p = m::ParamSetParams {
                    blimps: list(blimp),
                    values: values.clone(),
                    commit: *commit,
                };
                enc(&p)
            }
            Request::ParamPush {
                blimps,
                profile,
                path,
            } => {
                let p = m::ParamPushParams {
                    blimps: blimps.clone(),
                    profile: profile.clone(),
                    path: Some(path.clone()),
                    commit: true,
                };
                enc(&p)
            }
            Request::Series { blimp, since_ms } => {
                // Every field: the chart may show any of them.
                let p = m::SeriesParams {
                    blimp: blimp.clone(),
                    since_ms: *since_ms,
                    fields: mochi_api::SeriesField::beyond_point(),
                };
                enc(&p)
            }
            Request::Events { since_ms } => {
                let p = m::EventsParams {
                    since_ms: *since_ms,
                };
                enc(&p)
            }
            Request::ReplayPause { paused } => {
                let p = m::ReplayPauseParams { paused: *paused };
                enc(&p)
            }
            Request::ReplaySpeed { speed } => {
                let p = m::ReplaySpeedParams { speed: *speed };
                enc(&p)
            }
            Request::ReplaySeek { t_ms } => {
                let p = m::ReplaySeekParams { t_ms: *t_ms };
                enc(&p)
            }
        }
    }

    /// Send this request on `c` through the method table (`Client::call::<M>`): its typed
    /// params, and an answer that decodes as the method's result (else an error naming the
    /// method), handed to the app as JSON.
    pub async fn call(&self, c: &Client) -> Result<Value, CallError> {
        use methods as m;
        let p = self.params();
        let r = match self {
            Request::TakeManual { .. } => go::<m::ManualTake>(c, p).await,
            Request::ManualInput(_) => go::<m::ManualInput>(c, p).await,
            Request::Release { .. } => go::<m::ManualRelease>(c, p).await,
            Request::SetMode { .. } => go::<m::SetMode>(c, p).await,
            Request::Stop { .. } => go::<m::Stop>(c, p).await,
            Request::LandAll => go::<m::Land>(c, p).await,
            Request::EstopAll => go::<m::EstopAll>(c, p).await,
            Request::EstopRelease => go::<m::EstopRelease>(c, p).await,
            Request::ParamList => go::<m::ParamList>(c, p).await,
            Request::ParamGet { .. } => go::<m::ParamGet>(c, p).await,
            Request::ParamSet { .. } => go::<m::ParamSet>(c, p).await,
            Request::ParamPush { .. } => go::<m::ParamPush>(c, p).await,
            Request::Series { .. } => go::<m::Series>(c, p).await,
            Request::Events { .. } => go::<m::Events>(c, p).await,
            Request::ReplayPause { .. } => go::<m::ReplayPause>(c, p).await,
            Request::ReplaySpeed { .. } => go::<m::ReplaySpeed>(c, p).await,
            Request::ReplaySeek { .. } => go::<m::ReplaySeek>(c, p).await,
        };
        r.map_err(CallError::from)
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
