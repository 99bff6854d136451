//! The local API: newline-delimited JSON-RPC 2.0 on a Unix socket (mode 0600), one task per
//! client. Requests are routed by the method table (`mochi_api::methods`, documented in
//! `docs/api.md`): each method's params are decoded and checked before its handler
//! ([`Serve`]) runs, and each request that acts is recorded in the command audit as sent.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use mochi_api::client::decode_field;
use mochi_api::methods::{self as m, Check, Method};
use mochi_api::rpc::{JSONRPC, MAX_LINE, Notification, Request, Response};
use mochi_api::{self as api, RpcError, codes};
use mochi_proto::ids::Mac;
use mochi_proto::radio::{ManualInputs, ServiceRequest, Value as PValue};
use serde::{Deserialize, Serialize};
use serde_json::value::RawValue;
use serde_json::{Value, json};
use tokio::io::{AsyncBufRead, AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::{UnixListener, UnixStream};
use tokio::sync::{Mutex, Semaphore, mpsc};
use tokio::task::{JoinHandle, JoinSet};

use crate::recorder::{self, Msg as RecMsg};
use crate::station::{Reply, SnapshotJson, StationHandle};
use crate::swarm::{ClientId, Command, ParamPlan, proto_mode, value_json};

/// Requests of one connection served at once. Further lines stay unread in the socket until
/// one of them is answered, so a client that pipelines requests is slowed by the socket's own
/// backpressure and never grows the station's memory.
pub const MAX_IN_FLIGHT: usize = 16;
/// Answers and notifications queued towards one connection. Answers wait for room (which holds
/// the connection's requests in flight); notifications that find it full are dropped and
/// counted in `drops.api`.
pub const OUT_QUEUE: usize = 64;
/// A connection that takes no bytes for this long while an answer waits for it (a client
/// that does not read) is closed.
pub const STALL_LIMIT: Duration = Duration::from_secs(10);
/// Longest method name quoted in an error message; longer names are cut with `…`.
pub const MAX_QUOTED: usize = 64;

/// The bounds one connection is served with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Requests served at once ([`MAX_IN_FLIGHT`]).
    pub in_flight: usize,
    /// Lines queued towards the client ([`OUT_QUEUE`]).
    pub out_queue: usize,
    /// How long a write may wait for the client to read ([`STALL_LIMIT`]).
    pub stall: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            in_flight: MAX_IN_FLIGHT,
            out_queue: OUT_QUEUE,
            stall: STALL_LIMIT,
        }
    }
}

/// Serve clients on `listener` until the returned task is aborted.
pub fn serve(handle: StationHandle, listener: UnixListener, socket: PathBuf) -> JoinHandle<()> {
    serve_with(handle, listener, socket, Limits::default())
}

/// [`serve`] with chosen per-connection bounds.
pub fn serve_with(
    handle: StationHandle,
    listener: UnixListener,
    socket: PathBuf,
    limits: Limits,
) -> JoinHandle<()> {
    let socket = Arc::new(socket.display().to_string());
    tokio::spawn(async move {
        loop {
            match listener.accept().await {
                Ok((stream, _)) => {
                    let h = handle.clone();
                    let s = socket.clone();
                    tokio::spawn(async move { client_with(h, stream, s, limits).await });
                }
                Err(e) => {
                    tracing::warn!("API accept failed: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            }
        }
    })
}

/// Serve one connection: any stream speaking the line protocol (used by tests too).
pub async fn client(handle: StationHandle, stream: UnixStream, socket: Arc<String>) {
    client_with(handle, stream, socket, Limits::default()).await
}

/// [`client`] with chosen bounds. The connection ends when the client closes it, or when a
/// write waits longer than `limits.stall`; then its requests still in flight are dropped, its
/// leases end and its queued radio work is cancelled ([`StationHandle::gone`]).
pub async fn client_with(
    handle: StationHandle,
    stream: UnixStream,
    socket: Arc<String>,
    limits: Limits,
) {
    let (rd, mut wr) = stream.into_split();
    let (out_tx, mut out_rx) = mpsc::channel::<String>(limits.out_queue.max(1));
    let stall = limits.stall;
    let mut writer = tokio::spawn(async move {
        while let Some(line) = out_rx.recv().await {
            match tokio::time::timeout(stall, wr.write_all(line.as_bytes())).await {
                Ok(Ok(())) => {}
                Ok(Err(_)) => break,
                Err(_) => {
                    tracing::warn!(
                        "API client read nothing for {} s: disconnected",
                        stall.as_secs_f32()
                    );
                    break;
                }
            }
        }
    });
    let (note_tx, mut note_rx) = mpsc::channel::<Notification>(256);
    let id = handle.register(note_tx).await;
    let fwd_out = out_tx.clone();
    let fwd_counters = handle.counters.clone();
    let forwarder = tokio::spawn(async move {
        while let Some(n) = note_rx.recv().await {
            if let Ok(mut s) = serde_json::to_string(&n) {
                s.push('\n');
                if fwd_out.try_send(s).is_err() {
                    fwd_counters.api_drops.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    });
    let ctx = Arc::new(Ctx {
        handle: handle.clone(),
        client: id,
        out: out_tx.clone(),
        subs: Mutex::new(Vec::new()),
        socket,
        name: Mutex::new(format!("client-{id}")),
    });
    let permits = Arc::new(Semaphore::new(limits.in_flight.max(1)));
    let mut tasks = JoinSet::new();
    let mut reader = BufReader::with_capacity(64 * 1024, rd);
    let mut buf = Vec::new();
    loop {
        while tasks.try_join_next().is_some() {}
        let line = tokio::select! {
            l = read_line_limited(&mut reader, &mut buf, MAX_LINE) => l,
            _ = &mut writer => break,
        };
        match line {
            Ok(Line::Eof) | Err(_) => break,
            Ok(Line::TooLong) => {
                let r = Response::err(
                    Value::Null,
                    RpcError::new(
                        codes::INVALID_REQUEST,
                        format!("request line longer than {MAX_LINE} bytes refused"),
                    ),
                );
                send_line(&ctx.out, Answer::from(r)).await;
            }
            Ok(Line::Complete) => {
                let text = String::from_utf8_lossy(&buf).into_owned();
                if text.trim().is_empty() {
                    continue;
                }
                // Wait for a free slot: until then the socket holds the client's next lines.
                let permit = tokio::select! {
                    p = permits.clone().acquire_owned() => p,
                    _ = &mut writer => break,
                };
                let Ok(permit) = permit else { break };
                let c = ctx.clone();
                tasks.spawn(async move {
                    if let Some(r) = handle_line(&c, &text).await {
                        send_line(&c.out, r).await;
                    }
                    drop(permit);
                });
            }
        }
    }
    tasks.abort_all();
    for s in ctx.subs.lock().await.drain(..) {
        s.1.abort();
    }
    handle.gone(id).await;
    forwarder.abort();
    drop(ctx);
    drop(out_tx);
    if !writer.is_finished() {
        let _ = tokio::time::timeout(Duration::from_millis(200), &mut writer).await;
    }
    writer.abort();
}

enum Line {
    Complete,
    TooLong,
    Eof,
}

/// Read one `\n`-terminated line into `buf` (without the newline), refusing lines over
/// `max` bytes: those are skipped to their end and reported as `TooLong`.
async fn read_line_limited<R: AsyncBufRead + Unpin>(
    r: &mut R,
    buf: &mut Vec<u8>,
    max: usize,
) -> std::io::Result<Line> {
    buf.clear();
    let mut too_long = false;
    loop {
        let chunk = r.fill_buf().await?;
        if chunk.is_empty() {
            return Ok(if buf.is_empty() && !too_long {
                Line::Eof
            } else if too_long {
                Line::TooLong
            } else {
                Line::Complete
            });
        }
        let (used, done) = match chunk.iter().position(|&b| b == b'\n') {
            Some(p) => (p + 1, true),
            None => (chunk.len(), false),
        };
        let data = if done {
            &chunk[..used - 1]
        } else {
            &chunk[..used]
        };
        if !too_long {
            if buf.len() + data.len() > max {
                too_long = true;
                buf.clear();
            } else {
                buf.extend_from_slice(data);
            }
        }
        r.consume(used);
        if done {
            return Ok(if too_long {
                Line::TooLong
            } else {
                Line::Complete
            });
        }
    }
}

async fn send_line(out: &mpsc::Sender<String>, r: Answer) {
    if let Some(s) = r.line() {
        let _ = out.send(s).await;
    }
}

/// A response as sent: the request's `id` exactly as the client wrote it (a string, any
/// integer however large, or `null`), then `result` or `error`.
struct Answer {
    id: Box<RawValue>,
    result: Result<Reply, RpcError>,
}

/// The line of an [`Answer`] whose result is a JSON value or an error.
#[derive(Serialize)]
struct Wire<'a> {
    jsonrpc: &'static str,
    id: &'a RawValue,
    #[serde(skip_serializing_if = "Option::is_none")]
    result: Option<&'a Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<&'a RpcError>,
}

impl Answer {
    fn new(id: Option<Box<RawValue>>, result: Result<Reply, RpcError>) -> Answer {
        Answer {
            id: id.unwrap_or_else(null_id),
            result,
        }
    }

    fn err(id: Option<Box<RawValue>>, e: RpcError) -> Answer {
        Answer::new(id, Err(e))
    }

    /// The answer's line, `\n`-terminated. A snapshot's shared text is copied in as it is,
    /// never parsed or serialised again.
    fn line(&self) -> Option<String> {
        let wire = |result, error| Wire {
            jsonrpc: JSONRPC,
            id: &self.id,
            result,
            error,
        };
        let mut s = match &self.result {
            Ok(Reply::Snapshot(j)) => snapshot_line(&self.id, j),
            Ok(Reply::Value(v)) => serde_json::to_string(&wire(Some(v), None)).ok()?,
            Err(e) => serde_json::to_string(&wire(None, Some(e))).ok()?,
        };
        s.push('\n');
        Some(s)
    }
}

/// `{"jsonrpc":"2.0","id":<id>,"result":<snapshot>}`, as [`Wire`] writes an answer.
fn snapshot_line(id: &RawValue, j: &SnapshotJson) -> String {
    let mut s = String::with_capacity(j.as_str().len() + id.get().len() + 40);
    s.push_str("{\"jsonrpc\":\"");
    s.push_str(JSONRPC);
    s.push_str("\",\"id\":");
    s.push_str(id.get());
    s.push_str(",\"result\":");
    s.push_str(j.as_str());
    s.push('}');
    s
}

impl From<Response> for Answer {
    fn from(r: Response) -> Answer {
        let id = serde_json::value::to_raw_value(&r.id).ok();
        match (r.result, r.error) {
            (_, Some(e)) => Answer::err(id, e),
            (v, None) => Answer::new(id, Ok(Reply::Value(v.unwrap_or(Value::Null)))),
        }
    }
}

fn null_id() -> Box<RawValue> {
    // `Box<RawValue>`'s default is the JSON `null`.
    Box::<RawValue>::default()
}

/// The `id` member of a request, kept as written; `Some` also for `"id": null`.
#[derive(Deserialize)]
struct Envelope {
    #[serde(default, deserialize_with = "present")]
    id: Option<Box<RawValue>>,
}

fn present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Box<RawValue>>, D::Error> {
    Box::<RawValue>::deserialize(d).map(Some)
}

/// `s` for an error message: at most [`MAX_QUOTED`] bytes, cut at a character boundary
/// with `…` and the full length.
pub fn quoted(s: &str) -> String {
    if s.len() <= MAX_QUOTED {
        return s.to_string();
    }
    let mut end = MAX_QUOTED;
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}… ({} bytes)", &s[..end], s.len())
}

struct Ctx {
    handle: StationHandle,
    client: ClientId,
    out: mpsc::Sender<String>,
    subs: Mutex<Vec<(u64, JoinHandle<()>)>>,
    socket: Arc<String>,
    name: Mutex<String>,
}

async fn handle_line(ctx: &Ctx, text: &str) -> Option<Answer> {
    let v: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => {
            return Some(Answer::err(
                None,
                RpcError::new(codes::PARSE_ERROR, format!("parse error: {e}")),
            ));
        }
    };
    // A request has an `id` member (`null` included); a notification has none.
    let raw_id = serde_json::from_str::<Envelope>(text)
        .ok()
        .and_then(|e| e.id);
    if matches!(v.get("id"), Some(Value::Object(_) | Value::Array(_))) {
        return Some(Answer::err(
            None,
            RpcError::new(
                codes::INVALID_REQUEST,
                "invalid request: id must be a string, a number or null",
            ),
        ));
    }
    let req: Request = match serde_json::from_value(v) {
        Ok(r) => r,
        Err(e) => {
            return Some(Answer::err(
                raw_id,
                RpcError::new(codes::INVALID_REQUEST, format!("invalid request: {e}")),
            ));
        }
    };
    if req.jsonrpc != JSONRPC {
        return Some(Answer::err(
            raw_id,
            RpcError::new(codes::INVALID_REQUEST, "jsonrpc must be \"2.0\""),
        ));
    }
    let result = if req.method.len() > MAX_QUOTED {
        // No method has so long a name: refused before the audit, the name cut.
        Err(not_found(&req.method))
    } else {
        let params = req.params.unwrap_or_else(|| json!({}));
        audited(ctx, &req.method, params).await
    };
    // A notification (no `id` member) gets no answer.
    let id = raw_id?;
    Some(Answer::new(Some(id), result))
}

fn not_found(method: &str) -> RpcError {
    RpcError::new(
        codes::METHOD_NOT_FOUND,
        format!("method not found: {}", quoted(method)),
    )
}

/// Requests that only read: not recorded in the command audit (`docs/recording.md`).
const READ_ONLY: &[&str] = &[
    m::name::STATION_INFO,
    m::name::SNAPSHOT,
    m::name::SUBSCRIBE,
    m::name::UNSUBSCRIBE,
    m::name::SERIES,
    m::name::EVENTS,
    m::name::PARAM_LIST,
    m::name::ROSTER_LIST,
    m::name::REPLAY_STATUS,
];

/// Audit ids, unique across the station's clients.
static AUDIT_ID: AtomicU64 = AtomicU64::new(1);

/// Run one request, recording it and its result in the command audit (`/mochi/commands`)
/// as the client sent it: the method, the params JSON, the client.
async fn audited(ctx: &Ctx, method: &str, params: Value) -> Result<Reply, RpcError> {
    let rec = ctx
        .handle
        .recorder
        .as_ref()
        .filter(|_| !READ_ONLY.contains(&method));
    let Some(rec) = rec else {
        return route(ctx, method, params).await;
    };
    let id = AUDIT_ID.fetch_add(1, Ordering::Relaxed);
    rec.send(RecMsg::Command {
        t_ns: recorder::now_ns(),
        id,
        client: ctx.client,
        client_name: ctx.name.lock().await.clone(),
        method: method.to_string(),
        params: params.clone(),
    });
    let result = route(ctx, method, params).await;
    rec.send(RecMsg::CommandResult {
        t_ns: recorder::now_ns(),
        id,
        result: result.clone().and_then(Reply::into_value),
    });
    result
}

/// A method the server answers.
trait Serve: Method {
    /// Answer `p` (already decoded and checked) for the client of `ctx`.
    fn serve(
        ctx: &Ctx,
        p: Self::Params,
    ) -> impl Future<Output = Result<Self::Result, RpcError>> + Send;
}

/// Decode `params` as `M`'s params (a wrong type or a missing field is -32602 naming the
/// field), check them (ranges, selectors: -32602 naming the field), serve them.
async fn typed<M: Serve>(ctx: &Ctx, params: Value) -> Result<Reply, RpcError> {
    let p = checked::<M>(params)?;
    let r = M::serve(ctx, p).await?;
    serde_json::to_value(r)
        .map(Reply::Value)
        .map_err(|e| internal(M::NAME, e))
}

/// `params` decoded as `M`'s params and checked (see [`typed`]).
fn checked<M: Method>(params: Value) -> Result<M::Params, RpcError> {
    let params = if params.is_null() { json!({}) } else { params };
    let p: M::Params = decode_field(params).map_err(|(field, message)| {
        RpcError::with_data(
            codes::INVALID_PARAMS,
            format!("invalid params: {message}"),
            json!({ "field": field }),
        )
    })?;
    p.check().map_err(|e| {
        RpcError::with_data(
            codes::INVALID_PARAMS,
            format!("invalid params: {e}"),
            json!({ "field": e.field }),
        )
    })?;
    Ok(p)
}

fn internal(method: &str, e: impl std::fmt::Display) -> RpcError {
    RpcError::new(codes::INTERNAL_ERROR, format!("{method}: {e}"))
}

/// The swarm state's answer as `M`'s result.
fn answer<M: Method>(v: Value) -> Result<M::Result, RpcError> {
    decode_field(v).map_err(|(_, message)| internal(M::NAME, message))
}

/// Ask the swarm state and decode its answer as `M`'s result.
async fn ask<M: Method>(ctx: &Ctx, cmd: Command) -> Result<M::Result, RpcError> {
    answer::<M>(ctx.handle.request(ctx.client, cmd).await?)
}

macro_rules! route {
    ($ctx:expr, $method:expr, $params:expr; $($m:ty),* $(,)?) => {{
        $(
            if $method == <$m as Method>::NAME {
                return typed::<$m>($ctx, $params).await;
            }
        )*
        Err(not_found($method))
    }};
}

/// Route `method` by the method table.
async fn route(ctx: &Ctx, method: &str, params: Value) -> Result<Reply, RpcError> {
    if method == m::Snapshot::NAME {
        // The state task's shared text of the snapshot, spliced into the answer as it is.
        let m::NoParams {} = checked::<m::Snapshot>(params)?;
        return ctx.handle.ask(ctx.client, Command::Snapshot).await;
    }
    route!(ctx, method, params;
        m::StationInfo, m::Hello, m::Subscribe, m::Unsubscribe, m::Series,
        m::Events, m::SetMode, m::Stop, m::Land, m::ServiceCall, m::ManualTake,
        m::ManualInput, m::ManualRelease, m::EstopAll, m::EstopRelease, m::ParamList,
        m::ParamGet, m::ParamSet, m::ParamPush, m::ParamDiff, m::ParamRevert, m::RosterList,
        m::RosterAdd, m::ReplayStatus, m::ReplayPause, m::ReplaySpeed, m::ReplaySeek,
    )
}

/// The radio protocol's mode for a checked API mode.
fn mode_arg(field: &str, mode: api::Mode) -> Result<mochi_proto::radio::Mode, RpcError> {
    proto_mode(mode).ok_or_else(|| {
        RpcError::with_data(
            codes::INVALID_PARAMS,
            format!("invalid params: {field}: {mode} cannot be asked for"),
            json!({ "field": field }),
        )
    })
}

impl Serve for m::StationInfo {
    async fn serve(ctx: &Ctx, _: m::NoParams) -> Result<api::StationInfo, RpcError> {
        let mut i = (*ctx.handle.info).clone();
        i.api_version = api::API_VERSION;
        i.socket = (*ctx.socket).clone();
        i.client = ctx.name.lock().await.clone();
        Ok(i)
    }
}

impl Serve for m::Hello {
    async fn serve(ctx: &Ctx, a: m::HelloParams) -> Result<m::HelloResult, RpcError> {
        let r = ask::<Self>(ctx, Command::Hello { name: a.name }).await?;
        *ctx.name.lock().await = r.client.clone();
        Ok(r)
    }
}

impl Serve for m::Subscribe {
    async fn serve(ctx: &Ctx, a: m::SubscribeParams) -> Result<m::Subscription, RpcError> {
        let subscription = subscribe(ctx, a.rate_hz.min(50.0), a.events).await;
        Ok(m::Subscription { subscription })
    }
}

impl Serve for m::Unsubscribe {
    async fn serve(ctx: &Ctx, a: m::UnsubscribeParams) -> Result<bool, RpcError> {
        let mut subs = ctx.subs.lock().await;
        let before = subs.len();
        subs.retain(|(id, t)| {
            if *id == a.subscription {
                t.abort();
                false
            } else {
                true
            }
        });
        Ok(subs.len() < before)
    }
}

impl Serve for m::Series {
    async fn serve(ctx: &Ctx, a: m::SeriesParams) -> Result<Vec<api::SeriesPoint>, RpcError> {
        let cmd = Command::Series {
            blimp: a.blimp,
            since_ms: a.since_ms,
            fields: a.fields,
        };
        ask::<Self>(ctx, cmd).await
    }
}

impl Serve for m::Events {
    async fn serve(ctx: &Ctx, a: m::EventsParams) -> Result<Vec<api::Event>, RpcError> {
        let cmd = Command::Events {
            since_ms: a.since_ms,
        };
        ask::<Self>(ctx, cmd).await
    }
}

impl Serve for m::SetMode {
    async fn serve(ctx: &Ctx, a: m::SetModeParams) -> Result<Vec<api::CommandResult>, RpcError> {
        let mode = mode_arg("mode", a.mode)?;
        ask::<Self>(
            ctx,
            Command::SetMode {
                blimp: a.blimp,
                mode,
            },
        )
        .await
    }
}

impl Serve for m::Stop {
    async fn serve(ctx: &Ctx, a: m::BlimpParam) -> Result<Vec<api::CommandResult>, RpcError> {
        ask::<Self>(ctx, Command::Stop { blimp: a.blimp }).await
    }
}

impl Serve for m::Land {
    async fn serve(ctx: &Ctx, a: m::BlimpParam) -> Result<Vec<api::CommandResult>, RpcError> {
        ask::<Self>(ctx, Command::Land { blimp: a.blimp }).await
    }
}

impl Serve for m::ServiceCall {
    async fn serve(ctx: &Ctx, a: m::ServiceParams) -> Result<Vec<api::CommandResult>, RpcError> {
        if !a.confirm {
            return Err(RpcError::new(
                codes::NEEDS_CONFIRM,
                "service commands move actuators: pass \"confirm\": true",
            ));
        }
        let req = match (a.service, a.index, a.level, a.ms) {
            (m::Service::EscCalibrate, ..) => ServiceRequest::CalibrateEsc,
            (m::Service::ActuatorTest, Some(index), Some(level), Some(ms)) => {
                ServiceRequest::TestActuator { index, level, ms }
            }
            // `check` refused these already.
            (m::Service::ActuatorTest, ..) => {
                return Err(RpcError::invalid_params(
                    "invalid params: actuator_test needs index, level and ms",
                ));
            }
        };
        ask::<Self>(
            ctx,
            Command::Service {
                blimp: a.blimp,
                req,
            },
        )
        .await
    }
}

impl Serve for m::ManualTake {
    async fn serve(ctx: &Ctx, a: m::OneBlimpParam) -> Result<api::CommandResult, RpcError> {
        ask::<Self>(ctx, Command::ManualTake { blimp: a.blimp }).await
    }
}

impl Serve for m::ManualInput {
    async fn serve(ctx: &Ctx, a: m::ManualInputParams) -> Result<bool, RpcError> {
        let inputs = ManualInputs {
            height_sp: a.height,
            yaw_sp: a.yaw,
            fx: a.forward,
            aux: a.aux,
        };
        ask::<Self>(
            ctx,
            Command::ManualInput {
                blimp: a.blimp,
                inputs,
            },
        )
        .await
    }
}

impl Serve for m::ManualRelease {
    async fn serve(ctx: &Ctx, a: m::ReleaseParams) -> Result<api::CommandResult, RpcError> {
        let mode = mode_arg("mode", a.mode.unwrap_or(api::Mode::Auto))?;
        ask::<Self>(
            ctx,
            Command::ManualRelease {
                blimp: a.blimp,
                mode,
            },
        )
        .await
    }
}

impl Serve for m::EstopAll {
    async fn serve(ctx: &Ctx, _: m::NoParams) -> Result<api::EstopReport, RpcError> {
        ask::<Self>(ctx, Command::EstopAll).await
    }
}

impl Serve for m::EstopRelease {
    async fn serve(ctx: &Ctx, a: m::ConfirmParams) -> Result<Vec<api::CommandResult>, RpcError> {
        if !a.confirm {
            return Err(RpcError::new(
                codes::NEEDS_CONFIRM,
                "releasing the e-stop needs \"confirm\": true",
            ));
        }
        ask::<Self>(ctx, Command::EstopRelease).await
    }
}

impl Serve for m::ParamList {
    async fn serve(_: &Ctx, _: m::NoParams) -> Result<Vec<api::ParamInfo>, RpcError> {
        Ok(mochi_params::TABLE.iter().map(param_info).collect())
    }
}

impl Serve for m::ParamGet {
    async fn serve(ctx: &Ctx, a: m::ParamGetParams) -> Result<Vec<api::BlimpParams>, RpcError> {
        let ids = ids_of(&a.names)?;
        let cmd = Command::Params {
            blimps: a.blimps,
            plan: ParamPlan::Get { ids },
        };
        ask::<Self>(ctx, cmd).await
    }
}

impl Serve for m::ParamSet {
    async fn serve(ctx: &Ctx, a: m::ParamSetParams) -> Result<api::PushReport, RpcError> {
        let mut values = Vec::new();
        let mut errors = Vec::new();
        for (k, v) in &a.values {
            match mochi_params::def_by_name(k) {
                None => errors.push(format!("unknown parameter {k:?}")),
                Some(d) => match param_value(d, v) {
                    Ok(x) => values.push((d.id, x)),
                    Err(e) => errors.push(e),
                },
            }
        }
        if !errors.is_empty() {
            return Err(RpcError::with_data(
                codes::BAD_PROFILE,
                format!("invalid values (nothing was sent): {}", errors.join("; ")),
                json!({ "errors": errors }),
            ));
        }
        values.sort_by_key(|(id, _)| *id);
        ask::<Self>(ctx, set_params(a.blimps, values, a.commit)).await
    }
}

impl Serve for m::ParamPush {
    async fn serve(ctx: &Ctx, a: m::ParamPushParams) -> Result<api::PushReport, RpcError> {
        let values = profile_values(a.path.as_deref(), &a.profile)?;
        if values.is_empty() {
            return Err(RpcError::with_data(
                codes::BAD_PROFILE,
                "the profile sets no parameter",
                json!({ "errors": [] }),
            ));
        }
        ask::<Self>(ctx, set_params(a.blimps, values, a.commit)).await
    }
}

impl Serve for m::ParamDiff {
    async fn serve(ctx: &Ctx, a: m::ParamDiffParams) -> Result<Vec<api::ParamDiff>, RpcError> {
        let reference: Vec<(u16, PValue)> = match &a.profile {
            Some(t) => profile_values(a.path.as_deref(), t)?,
            None => table_defaults(),
        };
        let ids = reference.iter().map(|(id, _)| *id).collect();
        let got = ask::<m::ParamGet>(
            ctx,
            Command::Params {
                blimps: a.blimps,
                plan: ParamPlan::Get { ids },
            },
        )
        .await?;
        let mut diffs = Vec::new();
        for b in got {
            if let Some(e) = &b.error {
                return Err(RpcError::with_data(
                    codes::TIMEOUT,
                    format!("{}: {e}", b.blimp),
                    json!({ "blimp": b.blimp }),
                ));
            }
            for e in b.entries {
                let Some(d) = mochi_params::def_by_name(&e.name) else {
                    continue;
                };
                let Some((_, want)) = reference.iter().find(|(id, _)| *id == d.id) else {
                    continue;
                };
                let want = value_json(*want);
                if e.active.as_ref() != Some(&want) || e.stored.as_ref() != Some(&want) {
                    diffs.push(api::ParamDiff {
                        blimp: b.blimp.clone(),
                        name: e.name,
                        expected: want,
                        active: e.active,
                        stored: e.stored,
                    });
                }
            }
        }
        Ok(diffs)
    }
}

impl Serve for m::ParamRevert {
    async fn serve(ctx: &Ctx, a: m::ParamRevertParams) -> Result<api::PushReport, RpcError> {
        let plan = match a.to {
            m::RevertTo::Stored => ParamPlan::RevertStored,
            m::RevertTo::Default => ParamPlan::Set {
                values: table_defaults(),
                commit: a.commit,
            },
        };
        let cmd = Command::Params {
            blimps: a.blimps,
            plan,
        };
        ask::<Self>(ctx, cmd).await
    }
}

impl Serve for m::RosterList {
    async fn serve(ctx: &Ctx, _: m::NoParams) -> Result<Vec<api::RosterEntry>, RpcError> {
        ask::<Self>(ctx, Command::RosterList).await
    }
}

impl Serve for m::RosterAdd {
    async fn serve(ctx: &Ctx, a: m::RosterAddParams) -> Result<api::RosterEntry, RpcError> {
        let mac: Mac = a.mac.parse().map_err(|e| {
            RpcError::with_data(
                codes::INVALID_PARAMS,
                format!("invalid params: mac: {:?}: {e}", a.mac),
                json!({ "field": "mac" }),
            )
        })?;
        if let Some(n) = &a.name {
            crate::config::check_name(n).map_err(|e| {
                RpcError::with_data(
                    codes::INVALID_PARAMS,
                    format!("invalid params: {e}"),
                    json!({ "field": "name" }),
                )
            })?;
        }
        ask::<Self>(ctx, Command::RosterAdd { mac, name: a.name }).await
    }
}

/// The replay's controls, or -32006 on a live link.
fn replay_ctl(h: &StationHandle) -> Result<&crate::replay::ReplayControl, RpcError> {
    h.replay.as_ref().ok_or_else(|| {
        RpcError::new(
            codes::UNSUPPORTED,
            "this station serves a live link, not a replay",
        )
    })
}

fn replay_status(
    s: Result<api::ReplayStatus, crate::replay::ReplayError>,
) -> Result<api::ReplayStatus, RpcError> {
    s.map_err(|e| match e {
        crate::replay::ReplayError::BadSpeed(_) => RpcError::invalid_params(e.to_string()),
        crate::replay::ReplayError::Stopped => RpcError::new(codes::INTERNAL_ERROR, e.to_string()),
    })
}

impl Serve for m::ReplayStatus {
    async fn serve(ctx: &Ctx, _: m::NoParams) -> Result<api::ReplayStatus, RpcError> {
        Ok(replay_ctl(&ctx.handle)?.status())
    }
}

impl Serve for m::ReplayPause {
    async fn serve(ctx: &Ctx, a: m::ReplayPauseParams) -> Result<api::ReplayStatus, RpcError> {
        replay_status(replay_ctl(&ctx.handle)?.pause(a.paused).await)
    }
}

impl Serve for m::ReplaySpeed {
    async fn serve(ctx: &Ctx, a: m::ReplaySpeedParams) -> Result<api::ReplayStatus, RpcError> {
        replay_status(replay_ctl(&ctx.handle)?.speed(a.speed).await)
    }
}

impl Serve for m::ReplaySeek {
    async fn serve(ctx: &Ctx, a: m::ReplaySeekParams) -> Result<api::ReplayStatus, RpcError> {
        replay_status(replay_ctl(&ctx.handle)?.seek(a.t_ms).await)
    }
}

/// A JSON value as a parameter value of `def`'s type, checked against its range.
pub fn param_value(def: &mochi_params::ParamDef, v: &Value) -> Result<PValue, String> {
    let raw = match def.kind {
        mochi_params::Kind::Bool => v.as_bool().map(PValue::Bool),
        mochi_params::Kind::I32 => v
            .as_i64()
            .and_then(|i| i32::try_from(i).ok())
            .map(PValue::I32),
        mochi_params::Kind::F32 => v.as_f64().map(|f| PValue::F32(f as f32)),
    }
    .ok_or_else(|| format!("{} is {}, not {v}", def.name, kind_of(def)))?;
    def.check(raw).map_err(|_| {
        format!(
            "{} = {v} is out of range [{}, {}]",
            def.name,
            value_json(def.min),
            value_json(def.max)
        )
    })
}

fn kind_of(d: &mochi_params::ParamDef) -> api::ParamKind {
    match d.default {
        PValue::Bool(_) => api::ParamKind::Bool,
        PValue::I32(_) => api::ParamKind::I32,
        PValue::F32(_) => api::ParamKind::F32,
    }
}

fn param_info(d: &mochi_params::ParamDef) -> api::ParamInfo {
    api::ParamInfo {
        id: d.id,
        name: d.name.into(),
        ty: kind_of(d),
        default: value_json(d.default),
        min: Some(value_json(d.min)),
        max: Some(value_json(d.max)),
        unit: d.unit.into(),
        doc: d.doc.into(),
    }
}

fn ids_of(names: &Option<Vec<String>>) -> Result<Vec<u16>, RpcError> {
    match names {
        None => Ok(mochi_params::TABLE.iter().map(|d| d.id).collect()),
        Some(n) => n
            .iter()
            .map(|s| {
                mochi_params::def_by_name(s).map(|d| d.id).ok_or_else(|| {
                    let hint = mochi_params::profile::suggest(s)
                        .map(|x| format!(" (did you mean {x}?)"))
                        .unwrap_or_default();
                    RpcError::invalid_params(format!("unknown parameter {s:?}{hint}"))
                })
            })
            .collect(),
    }
}

fn profile_values(path: Option<&str>, text: &str) -> Result<Vec<(u16, PValue)>, RpcError> {
    let file = path.unwrap_or("<profile>");
    match mochi_params::profile::parse_profile(file, text) {
        Ok(p) => Ok(p.settings.iter().map(|s| (s.def.id, s.value)).collect()),
        Err(errs) => {
            let list: Vec<String> = errs.0.iter().map(|e| e.to_string()).collect();
            Err(RpcError::with_data(
                codes::BAD_PROFILE,
                format!("invalid profile (nothing was sent):\n{}", list.join("\n")),
                json!({ "errors": list }),
            ))
        }
    }
}

/// Every parameter at its table default.
fn table_defaults() -> Vec<(u16, PValue)> {
    mochi_params::TABLE
        .iter()
        .map(|d| (d.id, d.default))
        .collect()
}

/// The request that sets `values` on `blimps` (and stores them when `commit`).
fn set_params(blimps: Vec<String>, values: Vec<(u16, PValue)>, commit: bool) -> Command {
    Command::Params {
        blimps,
        plan: ParamPlan::Set { values, commit },
    }
}

async fn subscribe(ctx: &Ctx, rate_hz: f32, events: bool) -> u64 {
    let mut subs = ctx.subs.lock().await;
    let id = subs.iter().map(|(i, _)| *i).max().unwrap_or(0) + 1;
    let out = ctx.out.clone();
    let h = ctx.handle.clone();
    let task = tokio::spawn(async move {
        let mut ev = if events { Some(h.events()) } else { None };
        let watch = if rate_hz > 0.0 { Some(h.watch()) } else { None };
        let period = Duration::from_secs_f32(1.0 / rate_hz.max(0.1));
        let mut iv = tokio::time::interval(period);
        iv.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        // Let the first publication happen before the first snapshot goes out.
        tokio::time::sleep(Duration::from_millis(30)).await;
        loop {
            tokio::select! {
                _ = iv.tick(), if watch.is_some() => {
                    let Some(w) = &watch else { continue };
                    let Some(p) = w.rx.borrow().clone() else { continue };
                    if !push_line(&out, snapshot_note(id, &p.json), &h) { return }
                }
                e = async { match ev.as_mut() { Some(r) => r.recv().await, None => std::future::pending().await } } => {
                    match e {
                        Ok(e) => {
                            let n = Notification::new(m::notify::EVENT, json!({ "subscription": id, "event": e }));
                            if !push(&out, &n, &h) { return }
                        }
                        Err(tokio::sync::broadcast::error::RecvError::Lagged(k)) => {
                            h.counters.api_drops.fetch_add(k, Ordering::Relaxed);
                        }
                        Err(_) => return,
                    }
                }
            }
        }
    });
    subs.push((id, task));
    id
}

/// The line of a `swarm.snapshot` notification of subscription `id`, the snapshot's shared
/// text copied in as it is: `{"jsonrpc":"2.0","method":"swarm.snapshot","params":
/// {"subscription":<id>,"snapshot":<snapshot>}}`, as `Notification` writes one.
fn snapshot_note(id: u64, j: &SnapshotJson) -> String {
    let mut s = String::with_capacity(j.as_str().len() + 96);
    s.push_str("{\"jsonrpc\":\"");
    s.push_str(JSONRPC);
    s.push_str("\",\"method\":\"");
    s.push_str(m::notify::SNAPSHOT);
    s.push_str("\",\"params\":{\"subscription\":");
    s.push_str(&id.to_string());
    s.push_str(",\"snapshot\":");
    s.push_str(j.as_str());
    s.push_str("}}\n");
    s
}

/// Queue a notification without waiting; false when the client is gone.
fn push(out: &mpsc::Sender<String>, n: &Notification, h: &StationHandle) -> bool {
    let Ok(mut s) = serde_json::to_string(n) else {
        return true;
    };
    s.push('\n');
    push_line(out, s, h)
}

/// Queue a notification's line without waiting; false when the client is gone.
fn push_line(out: &mpsc::Sender<String>, s: String, h: &StationHandle) -> bool {
    match out.try_send(s) {
        Ok(()) => true,
        Err(mpsc::error::TrySendError::Full(_)) => {
            h.counters.api_drops.fetch_add(1, Ordering::Relaxed);
            true
        }
        Err(mpsc::error::TrySendError::Closed(_)) => false,
    }
}
