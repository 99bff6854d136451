//! The local API: newline-delimited JSON-RPC 2.0 on a Unix socket (mode 0600), one task per
//! client. Methods are listed in `mochi_api::methods` and documented in `docs/api.md`.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use mochi_api::methods::{self as m, name};
use mochi_api::rpc::{JSONRPC, MAX_LINE, Notification, Request, Response};
use mochi_api::{self as api, RpcError, codes};
use mochi_proto::ids::Mac;
use mochi_proto::radio::{ManualInputs, ServiceRequest, Value as PValue};
use serde::de::DeserializeOwned;
use serde_json::{Value, json};
use tokio::io::{AsyncBufRead, AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::{UnixListener, UnixStream};
use tokio::sync::{Mutex, mpsc};
use tokio::task::JoinHandle;

use crate::station::StationHandle;
use crate::swarm::{ClientId, Command, ParamPlan, parse_mode, value_json};

/// Serve clients on `listener` until the returned task is aborted.
pub fn serve(handle: StationHandle, listener: UnixListener, socket: PathBuf) -> JoinHandle<()> {
    let socket = Arc::new(socket.display().to_string());
    tokio::spawn(async move {
        loop {
            match listener.accept().await {
                Ok((stream, _)) => {
                    let h = handle.clone();
                    let s = socket.clone();
                    tokio::spawn(async move { client(h, stream, s).await });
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
    let (rd, mut wr) = stream.into_split();
    let (out_tx, mut out_rx) = mpsc::channel::<String>(512);
    let writer = tokio::spawn(async move {
        while let Some(line) = out_rx.recv().await {
            if wr.write_all(line.as_bytes()).await.is_err() {
                break;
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
    let mut reader = BufReader::with_capacity(64 * 1024, rd);
    let mut buf = Vec::new();
    loop {
        match read_line_limited(&mut reader, &mut buf, MAX_LINE).await {
            Ok(Line::Eof) | Err(_) => break,
            Ok(Line::TooLong) => {
                let r = Response::err(
                    Value::Null,
                    RpcError::new(
                        codes::INVALID_REQUEST,
                        format!("request line longer than {MAX_LINE} bytes refused"),
                    ),
                );
                send_line(&ctx.out, &r).await;
            }
            Ok(Line::Complete) => {
                let text = String::from_utf8_lossy(&buf).into_owned();
                if text.trim().is_empty() {
                    continue;
                }
                let c = ctx.clone();
                tokio::spawn(async move {
                    if let Some(r) = handle_line(&c, &text).await {
                        send_line(&c.out, &r).await;
                    }
                });
            }
        }
    }
    for s in ctx.subs.lock().await.drain(..) {
        s.1.abort();
    }
    handle.gone(id).await;
    forwarder.abort();
    drop(ctx);
    drop(out_tx);
    let _ = tokio::time::timeout(Duration::from_millis(200), writer).await;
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

async fn send_line(out: &mpsc::Sender<String>, r: &Response) {
    if let Ok(mut s) = serde_json::to_string(r) {
        s.push('\n');
        let _ = out.send(s).await;
    }
}

struct Ctx {
    handle: StationHandle,
    client: ClientId,
    out: mpsc::Sender<String>,
    subs: Mutex<Vec<(u64, JoinHandle<()>)>>,
    socket: Arc<String>,
    name: Mutex<String>,
}

async fn handle_line(ctx: &Ctx, text: &str) -> Option<Response> {
    let v: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => {
            return Some(Response::err(
                Value::Null,
                RpcError::new(codes::PARSE_ERROR, format!("parse error: {e}")),
            ));
        }
    };
    let id = v.get("id").cloned();
    let req: Request = match serde_json::from_value(v) {
        Ok(r) => r,
        Err(e) => {
            return Some(Response::err(
                id.unwrap_or(Value::Null),
                RpcError::new(codes::INVALID_REQUEST, format!("invalid request: {e}")),
            ));
        }
    };
    if req.jsonrpc != JSONRPC {
        return Some(Response::err(
            req.id.unwrap_or(Value::Null),
            RpcError::new(codes::INVALID_REQUEST, "jsonrpc must be \"2.0\""),
        ));
    }
    let params = req.params.unwrap_or_else(|| json!({}));
    let result = call(ctx, &req.method, params).await;
    // A notification (no id) gets no answer.
    let id = req.id?;
    Some(match result {
        Ok(v) => Response::ok(id, v),
        Err(e) => Response::err(id, e),
    })
}

fn p<T: DeserializeOwned>(v: Value) -> Result<T, RpcError> {
    let v = if v.is_null() { json!({}) } else { v };
    serde_json::from_value(v).map_err(|e| RpcError::invalid_params(format!("invalid params: {e}")))
}

fn mode_arg(s: &str) -> Result<mochi_proto::radio::Mode, RpcError> {
    parse_mode(s).ok_or_else(|| {
        RpcError::invalid_params(format!(
            "unknown mode {s:?} (stop, auto, auto_balloon, auto_goal, land)"
        ))
    })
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
    .ok_or_else(|| format!("{} is {}, not {v}", def.name, kind_name(def)))?;
    def.check(raw).map_err(|_| {
        format!(
            "{} = {v} is out of range [{}, {}]",
            def.name,
            value_json(def.min),
            value_json(def.max)
        )
    })
}

fn kind_name(d: &mochi_params::ParamDef) -> &'static str {
    match d.default {
        PValue::Bool(_) => "bool",
        PValue::I32(_) => "i32",
        PValue::F32(_) => "f32",
    }
}

fn param_info(d: &mochi_params::ParamDef) -> api::ParamInfo {
    api::ParamInfo {
        id: d.id,
        name: d.name.into(),
        ty: kind_name(d).into(),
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

async fn call(ctx: &Ctx, method: &str, params: Value) -> Result<Value, RpcError> {
    let h = &ctx.handle;
    let c = ctx.client;
    match method {
        name::STATION_INFO => {
            let mut i = (*h.info).clone();
            i.socket = (*ctx.socket).clone();
            i.client = ctx.name.lock().await.clone();
            serde_json::to_value(i).map_err(|e| RpcError::new(codes::INTERNAL_ERROR, e.to_string()))
        }
        name::CLIENT_HELLO => {
            let a: m::HelloParams = p(params)?;
            let v = h.request(c, Command::Hello { name: a.name }).await?;
            if let Some(n) = v.get("client").and_then(|x| x.as_str()) {
                *ctx.name.lock().await = n.to_string();
            }
            Ok(v)
        }
        name::SNAPSHOT => h.request(c, Command::Snapshot).await,
        name::SUBSCRIBE => {
            let a: m::SubscribeParams = p(params)?;
            if !(a.rate_hz.is_finite() && a.rate_hz >= 0.0) {
                return Err(RpcError::invalid_params("rate_hz must be >= 0"));
            }
            Ok(json!({ "subscription": subscribe(ctx, a.rate_hz.min(50.0), a.events).await }))
        }
        name::UNSUBSCRIBE => {
            let a: m::UnsubscribeParams = p(params)?;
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
            Ok(json!(subs.len() < before))
        }
        name::SERIES => {
            let a: m::SeriesParams = p(params)?;
            h.request(
                c,
                Command::Series {
                    blimp: a.blimp,
                    since_ms: a.since_ms,
                },
            )
            .await
        }
        name::EVENTS => {
            let a: m::EventsParams = p(params)?;
            h.request(
                c,
                Command::Events {
                    since_ms: a.since_ms,
                },
            )
            .await
        }
        name::SET_MODE => {
            let a: m::SetModeParams = p(params)?;
            let mode = mode_arg(&a.mode)?;
            h.request(
                c,
                Command::SetMode {
                    blimp: a.blimp,
                    mode,
                },
            )
            .await
        }
        name::STOP => {
            let a: m::BlimpParam = p(params)?;
            h.request(c, Command::Stop { blimp: a.blimp }).await
        }
        name::LAND => {
            let a: m::BlimpParam = p(params)?;
            h.request(c, Command::Land { blimp: a.blimp }).await
        }
        name::SERVICE => {
            let a: m::ServiceParams = p(params.clone())?;
            if !a.confirm {
                return Err(RpcError::new(
                    codes::NEEDS_CONFIRM,
                    "service commands move actuators: pass \"confirm\": true",
                ));
            }
            let req = match a.service.as_str() {
                "esc_calibrate" => ServiceRequest::CalibrateEsc,
                "actuator_test" => {
                    let index = params.get("index").and_then(Value::as_u64).unwrap_or(0);
                    let level = params.get("level").and_then(Value::as_f64).unwrap_or(0.2);
                    let ms = params.get("ms").and_then(Value::as_u64).unwrap_or(1000);
                    if index > 3 || !(0.0..=1.0).contains(&level) || ms > 10_000 {
                        return Err(RpcError::invalid_params(
                            "actuator_test: index 0-3, level 0-1, ms <= 10000",
                        ));
                    }
                    ServiceRequest::TestActuator {
                        index: index as u8,
                        level: level as f32,
                        ms: ms as u16,
                    }
                }
                s => {
                    return Err(RpcError::invalid_params(format!(
                        "unknown service {s:?} (esc_calibrate, actuator_test)"
                    )));
                }
            };
            h.request(
                c,
                Command::Service {
                    blimp: a.blimp,
                    req,
                },
            )
            .await
        }
        name::MANUAL_TAKE => {
            let a: m::BlimpParam = p(params)?;
            h.request(c, Command::ManualTake { blimp: a.blimp }).await
        }
        name::MANUAL_INPUT => {
            let a: m::ManualInputParams = p(params)?;
            let inputs = ManualInputs {
                height_sp: a.height,
                yaw_sp: a.yaw,
                fx: a.forward,
                aux: a.aux,
            };
            h.request(
                c,
                Command::ManualInput {
                    blimp: a.blimp,
                    inputs,
                },
            )
            .await
        }
        name::MANUAL_RELEASE => {
            let a: m::ReleaseParams = p(params)?;
            let mode = mode_arg(a.mode.as_deref().unwrap_or("auto"))?;
            h.request(
                c,
                Command::ManualRelease {
                    blimp: a.blimp,
                    mode,
                },
            )
            .await
        }
        name::ESTOP_ALL => h.request(c, Command::EstopAll).await,
        name::ESTOP_RELEASE => {
            let a: m::ConfirmParams = p(params)?;
            if !a.confirm {
                return Err(RpcError::new(
                    codes::NEEDS_CONFIRM,
                    "releasing the e-stop needs \"confirm\": true",
                ));
            }
            h.request(c, Command::EstopRelease).await
        }
        name::PARAM_LIST => {
            let v: Vec<api::ParamInfo> = mochi_params::TABLE.iter().map(param_info).collect();
            serde_json::to_value(v).map_err(|e| RpcError::new(codes::INTERNAL_ERROR, e.to_string()))
        }
        name::PARAM_GET => {
            let a: m::ParamGetParams = p(params)?;
            let ids = ids_of(&a.names)?;
            h.request(
                c,
                Command::Params {
                    blimps: a.blimps,
                    plan: ParamPlan::Get { ids },
                },
            )
            .await
        }
        name::PARAM_SET => {
            let a: m::ParamSetParams = p(params)?;
            if a.values.is_empty() {
                return Err(RpcError::invalid_params("no values given"));
            }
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
            h.request(c, set_params(a.blimps, values, a.commit)).await
        }
        name::PARAM_PUSH => {
            let a: m::ParamPushParams = p(params)?;
            let values = profile_values(a.path.as_deref(), &a.profile)?;
            if values.is_empty() {
                return Err(RpcError::with_data(
                    codes::BAD_PROFILE,
                    "the profile sets no parameter",
                    json!({ "errors": [] }),
                ));
            }
            h.request(c, set_params(a.blimps, values, a.commit)).await
        }
        name::PARAM_DIFF => {
            let a: m::ParamDiffParams = p(params)?;
            let reference: Vec<(u16, PValue)> = match &a.profile {
                Some(t) => profile_values(a.path.as_deref(), t)?,
                None => table_defaults(),
            };
            let ids = reference.iter().map(|(id, _)| *id).collect();
            let got = h
                .request(
                    c,
                    Command::Params {
                        blimps: a.blimps,
                        plan: ParamPlan::Get { ids },
                    },
                )
                .await?;
            let got: Vec<api::BlimpParams> = serde_json::from_value(got)
                .map_err(|e| RpcError::new(codes::INTERNAL_ERROR, e.to_string()))?;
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
            serde_json::to_value(diffs)
                .map_err(|e| RpcError::new(codes::INTERNAL_ERROR, e.to_string()))
        }
        name::PARAM_REVERT => {
            let a: m::ParamRevertParams = p(params)?;
            let plan = match a.to.as_str() {
                "stored" => ParamPlan::RevertStored,
                "default" => ParamPlan::Set {
                    values: table_defaults(),
                    commit: a.commit,
                },
                s => {
                    return Err(RpcError::invalid_params(format!(
                        "revert to {s:?}? (stored or default)"
                    )));
                }
            };
            h.request(
                c,
                Command::Params {
                    blimps: a.blimps,
                    plan,
                },
            )
            .await
        }
        name::ROSTER_LIST => h.request(c, Command::RosterList).await,
        name::ROSTER_ADD => {
            let a: m::RosterAddParams = p(params)?;
            if let Some(n) = &a.name {
                crate::config::check_name(n).map_err(RpcError::invalid_params)?;
            }
            let mac: Mac = a
                .mac
                .parse()
                .map_err(|e| RpcError::invalid_params(format!("{:?}: {e}", a.mac)))?;
            h.request(c, Command::RosterAdd { mac, name: a.name }).await
        }
        name::REPLAY_STATUS | name::REPLAY_PAUSE | name::REPLAY_SPEED | name::REPLAY_SEEK => {
            replay_call(h, method, params).await
        }
        other => Err(RpcError::new(
            codes::METHOD_NOT_FOUND,
            format!("method not found: {other}"),
        )),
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
                    let snap = w.rx.borrow().clone();
                    let n = Notification::new(m::notify::SNAPSHOT, json!({ "subscription": id, "snapshot": &*snap }));
                    if !push(&out, &n, &h) { return }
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

/// Queue a notification without waiting; false when the client is gone.
fn push(out: &mpsc::Sender<String>, n: &Notification, h: &StationHandle) -> bool {
    let Ok(mut s) = serde_json::to_string(n) else {
        return true;
    };
    s.push('\n');
    match out.try_send(s) {
        Ok(()) => true,
        Err(mpsc::error::TrySendError::Full(_)) => {
            h.counters.api_drops.fetch_add(1, Ordering::Relaxed);
            true
        }
        Err(mpsc::error::TrySendError::Closed(_)) => false,
    }
}

/// The `replay.*` methods: refused on a live link, else passed to the replay's controls.
async fn replay_call(h: &StationHandle, method: &str, params: Value) -> Result<Value, RpcError> {
    let Some(ctl) = h.replay.as_ref() else {
        return Err(RpcError::new(
            codes::UNSUPPORTED,
            "this station serves a live link, not a replay",
        ));
    };
    let status = match method {
        name::REPLAY_PAUSE => {
            let a: m::ReplayPauseParams = p(params)?;
            ctl.pause(a.paused).await
        }
        name::REPLAY_SPEED => {
            let a: m::ReplaySpeedParams = p(params)?;
            ctl.speed(a.speed).await
        }
        name::REPLAY_SEEK => {
            let a: m::ReplaySeekParams = p(params)?;
            ctl.seek(a.t_ms).await
        }
        _ => Ok(ctl.status()),
    };
    let status = status.map_err(|e| match e {
        crate::replay::ReplayError::BadSpeed(_) => RpcError::invalid_params(e.to_string()),
        crate::replay::ReplayError::Stopped => RpcError::new(codes::INTERNAL_ERROR, e.to_string()),
    })?;
    serde_json::to_value(status).map_err(|e| RpcError::new(codes::INTERNAL_ERROR, e.to_string()))
}
