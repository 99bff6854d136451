//! An async client of the station's socket: requests with typed answers, and notifications.

use std::collections::HashMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use serde::de::DeserializeOwned;
use serde_json::Value;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::UnixStream;
use tokio::sync::{mpsc, oneshot};

use crate::methods::{self, Method};
use crate::rpc::{JSONRPC, Notification, Request, RpcError, ServerMessage};
use crate::types::*;
use crate::vocab::Mode;

/// Errors of the client. Each prints its cause once (no `source` chain repeats it).
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// Could not connect to the socket.
    #[error("cannot connect to the station at {path}: {error} (is `mochi station` running?)")]
    Connect {
        /// Socket path.
        path: String,
        /// Cause.
        error: std::io::Error,
    },
    /// The connection closed.
    #[error("the station closed the connection")]
    Closed,
    /// The station answered with an error.
    #[error(transparent)]
    Rpc(#[from] RpcError),
    /// The params could not be encoded.
    #[error("cannot encode the params of {method}: {error}")]
    Encode {
        /// The method.
        method: String,
        /// Cause.
        error: serde_json::Error,
    },
    /// The answer did not have the shape the method's result has.
    #[error("the station's answer to {method} does not decode: {error}")]
    Decode {
        /// The method.
        method: String,
        /// What did not fit, with the field's path.
        error: String,
    },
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
            .map_err(|error| ClientError::Connect {
                path: path.display().to_string(),
                error,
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
        let mut line = serde_json::to_string(&req).map_err(|error| ClientError::Encode {
            method: method.to_string(),
            error,
        })?;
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

    /// Call method `M` with its params; its answer decoded as its result (an answer that does
    /// not decode is [`ClientError::Decode`] naming the method).
    pub async fn call<M: Method>(&self, params: &M::Params) -> Result<M::Result, ClientError> {
        let p = serde_json::to_value(params).map_err(|error| ClientError::Encode {
            method: M::NAME.into(),
            error,
        })?;
        let v = self.call_raw(M::NAME, p).await?;
        decode::<M::Result>(M::NAME, v)
    }

    /// `client.hello`: name this client.
    pub async fn hello(&self, name: &str) -> Result<methods::HelloResult, ClientError> {
        self.call::<methods::Hello>(&methods::HelloParams { name: name.into() })
            .await
    }
    /// `station.info`.
    pub async fn info(&self) -> Result<StationInfo, ClientError> {
        self.call::<methods::StationInfo>(&methods::NoParams {})
            .await
    }
    /// `swarm.snapshot`.
    pub async fn snapshot(&self) -> Result<SwarmSnapshot, ClientError> {
        self.call::<methods::Snapshot>(&methods::NoParams {}).await
    }
    /// `estop.all`.
    pub async fn estop_all(&self) -> Result<EstopReport, ClientError> {
        self.call::<methods::EstopAll>(&methods::NoParams {}).await
    }
    /// `swarm.subscribe` (shorthand for `call::<methods::Subscribe>`).
    pub async fn subscribe(&self, rate_hz: f32, events: bool) -> Result<u64, ClientError> {
        let p = methods::SubscribeParams { rate_hz, events };
        Ok(self.call::<methods::Subscribe>(&p).await?.subscription)
    }
    /// `swarm.series`: `fields` are carried in each point's `values` (empty: none).
    pub async fn series(
        &self,
        blimp: &str,
        since_ms: u64,
        fields: &[crate::SeriesField],
    ) -> Result<Vec<SeriesPoint>, ClientError> {
        let p = methods::SeriesParams {
            blimp: blimp.into(),
            since_ms,
            fields: fields.to_vec(),
        };
        self.call::<methods::Series>(&p).await
    }
    /// `blimp.set_mode` (`"all"` for every blimp): one confirmation per blimp.
    pub async fn set_mode(
        &self,
        blimp: &str,
        mode: impl Into<Mode>,
    ) -> Result<Vec<CommandResult>, ClientError> {
        let p = methods::SetModeParams {
            blimp: blimp.into(),
            mode: mode.into(),
        };
        self.call::<methods::SetMode>(&p).await
    }
    /// `blimp.stop` (`"all"` for every blimp): one confirmation per blimp.
    pub async fn stop(&self, blimp: &str) -> Result<Vec<CommandResult>, ClientError> {
        let p = methods::BlimpParam {
            blimp: blimp.into(),
        };
        self.call::<methods::Stop>(&p).await
    }
    /// `blimp.land` (`"all"` for every blimp): one confirmation per blimp.
    pub async fn land(&self, blimp: &str) -> Result<Vec<CommandResult>, ClientError> {
        let p = methods::BlimpParam {
            blimp: blimp.into(),
        };
        self.call::<methods::Land>(&p).await
    }
    /// `manual.take`.
    pub async fn take_manual(&self, blimp: &str) -> Result<CommandResult, ClientError> {
        let p = methods::OneBlimpParam {
            blimp: blimp.into(),
        };
        self.call::<methods::ManualTake>(&p).await
    }
    /// `manual.input` (absolute setpoints).
    pub async fn manual_input(
        &self,
        input: &methods::ManualInputParams,
    ) -> Result<bool, ClientError> {
        self.call::<methods::ManualInput>(input).await
    }
    /// `manual.release` to `mode` (default `auto`).
    pub async fn release_manual(
        &self,
        blimp: &str,
        mode: Option<Mode>,
    ) -> Result<CommandResult, ClientError> {
        let p = methods::ReleaseParams {
            blimp: blimp.into(),
            mode,
        };
        self.call::<methods::ManualRelease>(&p).await
    }
    /// `estop.release {confirm: true}`.
    pub async fn estop_release(&self) -> Result<Vec<CommandResult>, ClientError> {
        self.call::<methods::EstopRelease>(&methods::ConfirmParams { confirm: true })
            .await
    }
    /// `param.push`.
    pub async fn param_push(
        &self,
        p: &methods::ParamPushParams,
    ) -> Result<PushReport, ClientError> {
        self.call::<methods::ParamPush>(p).await
    }
    /// `param.set`.
    pub async fn param_set(&self, p: &methods::ParamSetParams) -> Result<PushReport, ClientError> {
        self.call::<methods::ParamSet>(p).await
    }
}

/// `v` as a `T`, or [`ClientError::Decode`] naming `method` and the field that did not fit.
pub fn decode<T: DeserializeOwned>(method: &str, v: Value) -> Result<T, ClientError> {
    serde_path_to_error::deserialize(v).map_err(|e| ClientError::Decode {
        method: method.to_string(),
        error: field_message(&e),
    })
}

/// `v` as a `T`; on failure the path of the field that does not fit (`.` for the whole
/// value) and the message `path: why`.
pub fn decode_field<T: DeserializeOwned>(v: Value) -> Result<T, (String, String)> {
    serde_path_to_error::deserialize(v).map_err(|e| (e.path().to_string(), field_message(&e)))
}

/// `path: message` of a decode error (`message` alone at the top level).
pub fn field_message<E: std::fmt::Display>(e: &serde_path_to_error::Error<E>) -> String {
    let path = e.path().to_string();
    if path == "." {
        e.inner().to_string()
    } else {
        format!("{path}: {}", e.inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Printed with its whole chain (anyhow's `{:#}`), an error says its cause once.
    fn chain(e: &dyn std::error::Error) -> String {
        let mut s = e.to_string();
        let mut c = e.source();
        while let Some(x) = c {
            s.push_str(": ");
            s.push_str(&x.to_string());
            c = x.source();
        }
        s
    }

    #[test]
    fn every_error_says_its_cause_once() {
        let rpc = ClientError::Rpc(RpcError::new(-32001, "no blimp \"x\""));
        assert_eq!(chain(&rpc), "no blimp \"x\" (code -32001)");
        let conn = ClientError::Connect {
            path: "/tmp/s.sock".into(),
            error: std::io::Error::from(std::io::ErrorKind::NotFound),
        };
        assert_eq!(
            chain(&conn).matches("not found").count(),
            1,
            "{}",
            chain(&conn)
        );
        let bad: Result<StationInfo, _> = decode("station.info", serde_json::json!({"epoch": "x"}));
        let msg = chain(&bad.unwrap_err());
        assert!(
            msg.contains("station.info") && msg.contains("epoch"),
            "{msg}"
        );
    }
}
