//! An async client of the station's socket: requests with typed answers, and notifications.

use std::collections::HashMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::UnixStream;
use tokio::sync::{mpsc, oneshot};

use crate::methods::{self, name};
use crate::rpc::{JSONRPC, Notification, Request, RpcError, ServerMessage};
use crate::types::*;

/// Errors of the client.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// Could not connect to the socket.
    #[error("cannot connect to the station at {path}: {source} (is `mochi station` running?)")]
    Connect {
        /// Socket path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The connection closed.
    #[error("the station closed the connection")]
    Closed,
    /// The station answered with an error.
    #[error("{0}")]
    Rpc(#[from] RpcError),
    /// The answer did not have the expected shape.
    #[error("unexpected answer from the station: {0}")]
    Decode(#[from] serde_json::Error),
}

type Pending = Arc<Mutex<HashMap<u64, oneshot::Sender<Result<Value, RpcError>>>>>;

/// A connection to the station. Cheap to clone; all clones share one socket.
#[derive(Clone)]
pub struct Client {
    out: mpsc::Sender<String>,
    pending: Pending,
    next_id: Arc<AtomicU64>,
    dropped: Arc<AtomicU64>,
    closed: Arc<AtomicBool>,
}

/// Notifications delivered to this client (subscriptions, progress).
pub struct Notifications {
    rx: mpsc::Receiver<Notification>,
}

impl Notifications {
    /// The next notification; `None` when the connection closed.
    pub async fn recv(&mut self) -> Option<Notification> {
        self.rx.recv().await
    }
    /// A notification if one is waiting.
    pub fn try_recv(&mut self) -> Option<Notification> {
        self.rx.try_recv().ok()
    }
}

impl Client {
    /// Connect to the socket at `path`.
    pub async fn connect(path: &Path) -> Result<(Client, Notifications), ClientError> {
        let stream = UnixStream::connect(path)
            .await
            .map_err(|source| ClientError::Connect {
                path: path.display().to_string(),
                source,
            })?;
        Ok(Self::from_stream(stream))
    }

    /// Use an already connected stream.
    pub fn from_stream(stream: UnixStream) -> (Client, Notifications) {
        let (rd, mut wr) = stream.into_split();
        let (out_tx, mut out_rx) = mpsc::channel::<String>(256);
        let (note_tx, note_rx) = mpsc::channel::<Notification>(1024);
        let pending: Pending = Arc::new(Mutex::new(HashMap::new()));
        let dropped = Arc::new(AtomicU64::new(0));
        let closed = Arc::new(AtomicBool::new(false));
        tokio::spawn(async move {
            while let Some(line) = out_rx.recv().await {
                if wr.write_all(line.as_bytes()).await.is_err() {
                    break;
                }
            }
        });
        let pend = pending.clone();
        let drops = dropped.clone();
        let closed_flag = closed.clone();
        tokio::spawn(async move {
            let mut lines = BufReader::new(rd).lines();
            while let Ok(Some(line)) = lines.next_line().await {
                match serde_json::from_str::<ServerMessage>(&line) {
                    Ok(ServerMessage::Response(r)) => {
                        let Some(id) = r.id.as_u64() else { continue };
                        let tx = pend.lock().ok().and_then(|mut p| p.remove(&id));
                        if let Some(tx) = tx {
                            let res = match r.error {
                                Some(e) => Err(e),
                                None => Ok(r.result.unwrap_or(Value::Null)),
                            };
                            let _ = tx.send(res);
                        }
                    }
                    Ok(ServerMessage::Notification(n)) => {
                        if note_tx.try_send(n).is_err() {
                            drops.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    Err(_) => {}
                }
            }
            // Connection closed: fail every pending request.
            closed_flag.store(true, Ordering::SeqCst);
            if let Ok(mut p) = pend.lock() {
                p.clear();
            }
        });
        let client = Client {
            out: out_tx,
            pending,
            next_id: Arc::new(AtomicU64::new(1)),
            dropped,
            closed,
        };
        (client, Notifications { rx: note_rx })
    }

    /// Notifications dropped because the receiver did not keep up.
    pub fn dropped_notifications(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Call `method` with raw JSON params.
    pub async fn call_raw(&self, method: &str, params: Value) -> Result<Value, ClientError> {
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let req = Request {
            jsonrpc: JSONRPC.into(),
            id: Some(Value::from(id)),
            method: method.into(),
            params: Some(params),
        };
        let mut line = serde_json::to_string(&req)?;
        line.push('\n');
        let (tx, rx) = oneshot::channel();
        if let Ok(mut p) = self.pending.lock() {
            p.insert(id, tx);
        }
        if self.closed.load(Ordering::SeqCst) {
            return Err(ClientError::Closed);
        }
        if self.out.send(line).await.is_err() {
            return Err(ClientError::Closed);
        }
        match rx.await {
            Ok(Ok(v)) => Ok(v),
            Ok(Err(e)) => Err(ClientError::Rpc(e)),
            Err(_) => Err(ClientError::Closed),
        }
    }

    /// Call `method` with typed params and a typed answer.
    pub async fn call<P: Serialize, R: DeserializeOwned>(
        &self,
        method: &str,
        params: &P,
    ) -> Result<R, ClientError> {
        let v = self.call_raw(method, serde_json::to_value(params)?).await?;
        Ok(serde_json::from_value(v)?)
    }

    /// `client.hello`: name this client.
    pub async fn hello(&self, name: &str) -> Result<Value, ClientError> {
        self.call(
            name::CLIENT_HELLO,
            &methods::HelloParams { name: name.into() },
        )
        .await
    }
    /// `station.info`.
    pub async fn info(&self) -> Result<StationInfo, ClientError> {
        self.call(name::STATION_INFO, &serde_json::json!({})).await
    }
    /// `swarm.snapshot`.
    pub async fn snapshot(&self) -> Result<SwarmSnapshot, ClientError> {
        self.call(name::SNAPSHOT, &serde_json::json!({})).await
    }
    /// `swarm.subscribe`.
    pub async fn subscribe(&self, rate_hz: f32, events: bool) -> Result<u64, ClientError> {
        let s: methods::Subscription = self
            .call(
                name::SUBSCRIBE,
                &methods::SubscribeParams { rate_hz, events },
            )
            .await?;
        Ok(s.subscription)
    }
    /// `swarm.series`.
    pub async fn series(
        &self,
        blimp: &str,
        since_ms: u64,
    ) -> Result<Vec<SeriesPoint>, ClientError> {
        self.call(
            name::SERIES,
            &methods::SeriesParams {
                blimp: blimp.into(),
                since_ms,
            },
        )
        .await
    }
    /// `blimp.set_mode`.
    pub async fn set_mode(&self, blimp: &str, mode: &str) -> Result<CommandResult, ClientError> {
        self.call(
            name::SET_MODE,
            &methods::SetModeParams {
                blimp: blimp.into(),
                mode: mode.into(),
            },
        )
        .await
    }
    /// `blimp.stop`.
    pub async fn stop(&self, blimp: &str) -> Result<CommandResult, ClientError> {
        self.call(
            name::STOP,
            &methods::BlimpParam {
                blimp: blimp.into(),
            },
        )
        .await
    }
    /// `blimp.land` (`"all"` lands every blimp).
    pub async fn land(&self, blimp: &str) -> Result<Vec<CommandResult>, ClientError> {
        self.call(
            name::LAND,
            &methods::BlimpParam {
                blimp: blimp.into(),
            },
        )
        .await
    }
    /// `manual.take`.
    pub async fn take_manual(&self, blimp: &str) -> Result<CommandResult, ClientError> {
        self.call(
            name::MANUAL_TAKE,
            &methods::BlimpParam {
                blimp: blimp.into(),
            },
        )
        .await
    }
    /// `manual.input` (absolute setpoints).
    pub async fn manual_input(
        &self,
        input: &methods::ManualInputParams,
    ) -> Result<(), ClientError> {
        let _: Value = self.call(name::MANUAL_INPUT, input).await?;
        Ok(())
    }
    /// `manual.release`.
    pub async fn release_manual(
        &self,
        blimp: &str,
        mode: Option<&str>,
    ) -> Result<CommandResult, ClientError> {
        self.call(
            name::MANUAL_RELEASE,
            &methods::ReleaseParams {
                blimp: blimp.into(),
                mode: mode.map(Into::into),
            },
        )
        .await
    }
    /// `estop.all`.
    pub async fn estop_all(&self) -> Result<EstopReport, ClientError> {
        self.call(name::ESTOP_ALL, &serde_json::json!({})).await
    }
    /// `estop.release`.
    pub async fn estop_release(&self) -> Result<Vec<CommandResult>, ClientError> {
        self.call(
            name::ESTOP_RELEASE,
            &methods::ConfirmParams { confirm: true },
        )
        .await
    }
    /// `param.push`.
    pub async fn param_push(
        &self,
        p: &methods::ParamPushParams,
    ) -> Result<PushReport, ClientError> {
        self.call(name::PARAM_PUSH, p).await
    }
    /// `param.set`.
    pub async fn param_set(&self, p: &methods::ParamSetParams) -> Result<PushReport, ClientError> {
        self.call(name::PARAM_SET, p).await
    }
    /// `param.get`.
    pub async fn param_get(
        &self,
        p: &methods::ParamGetParams,
    ) -> Result<Vec<BlimpParams>, ClientError> {
        self.call(name::PARAM_GET, p).await
    }
    /// `param.diff`.
    pub async fn param_diff(
        &self,
        p: &methods::ParamDiffParams,
    ) -> Result<Vec<ParamDiff>, ClientError> {
        self.call(name::PARAM_DIFF, p).await
    }
    /// `param.revert`.
    pub async fn param_revert(
        &self,
        p: &methods::ParamRevertParams,
    ) -> Result<PushReport, ClientError> {
        self.call(name::PARAM_REVERT, p).await
    }
    /// `param.list`.
    pub async fn param_list(&self) -> Result<Vec<ParamInfo>, ClientError> {
        self.call(name::PARAM_LIST, &serde_json::json!({})).await
    }
    /// `roster.list`.
    pub async fn roster(&self) -> Result<Vec<RosterEntry>, ClientError> {
        self.call(name::ROSTER_LIST, &serde_json::json!({})).await
    }
    /// `roster.add`.
    pub async fn roster_add(
        &self,
        mac: &str,
        name: Option<&str>,
    ) -> Result<RosterEntry, ClientError> {
        self.call(
            name::ROSTER_ADD,
            &methods::RosterAddParams {
                mac: mac.into(),
                name: name.map(Into::into),
            },
        )
        .await
    }
}
