//! The live Foxglove view (`--foxglove`): a WebSocket server speaking Foxglove's published
//! protocol (`foxglove.websocket.v1`, also offered as `foxglove.sdk.v1`), fed by the
//! recorder's channel registry as a [`LiveSink`], so it serves exactly the channels,
//! schemas and messages the MCAP file gets. And the Foxglove messages the station derives
//! from what blimps report: the swarm in 3D ([`swarm_scene`]) and the camera grid as an
//! image ([`camera_image`]).
//!
//! **Read-only.** The server advertises no capability: no client publishing, services,
//! parameters or assets. Client messages other than `subscribe` and `unsubscribe` are
//! answered with a warning status and otherwise ignored, so it never becomes a command path
//! beside the API socket.
//!
//! **Slow clients never slow the station.** The recorder thread hands every message to each
//! subscribed client's bounded queue with `try_send`; what does not fit is dropped and
//! counted (per client and in [`api::FoxgloveStatus::dropped`]). Each client has its own
//! task writing its queue to its socket; a client that stalls only fills its own queue.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, RwLock};

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;
use futures_util::{SinkExt, StreamExt};
use mochi_api as api;
use mochi_proto::radio::CameraGrid;
use mochi_record::ChannelId;
use mochi_record::ChannelSpec;
use mochi_record::foxglove::{
    ArrowPrimitive, Color, FrameTransform, KeyValuePair, LinePrimitive, Pose, Quaternion, RawImage,
    SceneEntity, SceneUpdate, SizedPrimitive, TextPrimitive, Time, Vector3, rgba,
};
use serde_json::{Value, json};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::{HeaderValue, StatusCode};

use crate::recorder::{Live, LiveSink};

/// Default address: loopback, Foxglove's default port.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// The subprotocols served, in order of preference.
pub const SUBPROTOCOLS: [&str; 2] = ["foxglove.sdk.v1", "foxglove.websocket.v1"];
/// Default capacity of each client's queue, messages.
pub const CLIENT_QUEUE: usize = 4096;
/// Opcode of a server `messageData` binary message.
pub const OP_MESSAGE_DATA: u8 = 0x01;

/// One connected client, as the recorder thread sees it.
struct ClientState {
    tx: mpsc::Sender<Message>,
    /// channel id → subscription id.
    subs: Mutex<HashMap<u32, u32>>,
    dropped: AtomicU64,
}

/// What the server and the recorder thread share.
struct Hub {
    addr: String,
    name: String,
    queue: usize,
    /// The advertised form of every channel, by registry id.
    channels: RwLock<Vec<Value>>,
    clients: RwLock<Vec<Arc<ClientState>>>,
    sent: Arc<AtomicU64>,
    dropped: AtomicU64,
}

impl Hub {
    /// Queue `m` for `c`, counting a drop when its queue is full.
    fn offer(&self, c: &ClientState, m: Message) {
        if c.tx.try_send(m).is_err() {
            c.dropped.fetch_add(1, Ordering::Relaxed);
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

fn advertise(channels: &[Value]) -> Message {
    Message::text(json!({ "op": "advertise", "channels": channels }).to_string())
}

impl LiveSink for Hub {
    fn add_channel(&self, id: ChannelId, spec: &ChannelSpec) {
        let ch = json!({
            "id": u32::from(id),
            "topic": spec.topic,
            "encoding": spec.message_encoding,
            "schemaName": spec.schema_name,
            "schema": spec.schema,
            "schemaEncoding": spec.schema_encoding,
        });
        let m = advertise(std::slice::from_ref(&ch));
        // Under the channel lock, so a client registering now sees it exactly once.
        let mut chans = match self.channels.write() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        chans.push(ch);
        let clients = match self.clients.read() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        for c in clients.iter() {
            self.offer(c, m.clone());
        }
    }

    fn log(&self, id: ChannelId, t_ns: u64, data: &[u8]) {
        let clients = match self.clients.read() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        for c in clients.iter() {
            let sub = match c.subs.lock() {
                Ok(g) => g.get(&u32::from(id)).copied(),
                Err(p) => p.into_inner().get(&u32::from(id)).copied(),
            };
            if let Some(sub) = sub {
                let mut b = Vec::with_capacity(13 + data.len());
                b.push(OP_MESSAGE_DATA);
                b.extend_from_slice(&sub.to_le_bytes());
                b.extend_from_slice(&t_ns.to_le_bytes());
                b.extend_from_slice(data);
                self.offer(c, Message::binary(b));
            }
        }
    }

    fn status(&self) -> api::FoxgloveStatus {
        let (clients, subscriptions) = match self.clients.read() {
            Ok(c) => (
                c.len() as u64,
                c.iter()
                    .map(|c| c.subs.lock().map(|s| s.len()).unwrap_or(0) as u64)
                    .sum(),
            ),
            Err(_) => (0, 0),
        };
        api::FoxgloveStatus {
            addr: self.addr.clone(),
            clients,
            subscriptions,
            sent: self.sent.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
        }
    }
}

/// Settings of a [`FoxgloveServer`].
#[derive(Debug, Clone)]
pub struct ServerOptions {
    /// The name in `serverInfo`.
    pub name: String,
    /// Capacity of each client's queue, messages.
    pub client_queue: usize,
}

impl Default for ServerOptions {
    fn default() -> Self {
        ServerOptions {
            name: format!("mochi station {}", env!("CARGO_PKG_VERSION")),
            client_queue: CLIENT_QUEUE,
        }
    }
}

/// A running Foxglove WebSocket server. Dropping it stops accepting clients.
pub struct FoxgloveServer {
    hub: Arc<Hub>,
    addr: SocketAddr,
    accept: JoinHandle<()>,
}

impl Drop for FoxgloveServer {
    fn drop(&mut self) {
        self.accept.abort();
    }
}

impl FoxgloveServer {
    /// Listen on `addr` (port 0: a free port). Must be called inside a tokio runtime.
    pub async fn start(addr: SocketAddr, opts: ServerOptions) -> std::io::Result<FoxgloveServer> {
        let listener = TcpListener::bind(addr).await?;
        let addr = listener.local_addr()?;
        let hub = Arc::new(Hub {
            addr: addr.to_string(),
            name: opts.name,
            queue: opts.client_queue.max(16),
            channels: RwLock::new(Vec::new()),
            clients: RwLock::new(Vec::new()),
            sent: Arc::new(AtomicU64::new(0)),
            dropped: AtomicU64::new(0),
        });
        let h = hub.clone();
        let accept = tokio::spawn(async move {
            loop {
                match listener.accept().await {
                    Ok((stream, peer)) => {
                        let h = h.clone();
                        tokio::spawn(async move {
                            if let Err(e) = serve_client(h, stream).await {
                                tracing::debug!(%peer, "foxglove client: {e}");
                            }
                        });
                    }
                    Err(e) => {
                        tracing::warn!("foxglove server: accept failed: {e}");
                        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                    }
                }
            }
        });
        Ok(FoxgloveServer { hub, addr, accept })
    }

    /// Where it listens.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The sink to hand the recorder ([`crate::recorder::RecordConfig::live`]).
    pub fn live(&self) -> Live {
        Live(self.hub.clone())
    }
}

/// The subprotocol to answer for an offered `Sec-WebSocket-Protocol` list.
pub fn pick_subprotocol(offered: &str) -> Option<&'static str> {
    let offered: Vec<&str> = offered.split(',').map(str::trim).collect();
    SUBPROTOCOLS.into_iter().find(|p| offered.contains(p))
}

async fn serve_client(hub: Arc<Hub>, stream: TcpStream) -> Result<(), String> {
    let _ = stream.set_nodelay(true);
    let callback = |req: &Request, mut resp: Response| -> Result<Response, ErrorResponse> {
        let offered = req
            .headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok())
            .unwrap_or_default();
        match pick_subprotocol(offered) {
            Some(p) => {
                resp.headers_mut()
                    .insert("Sec-WebSocket-Protocol", HeaderValue::from_static(p));
                Ok(resp)
            }
            None => {
                let mut e = ErrorResponse::new(Some(format!(
                    "offer one of the subprotocols {}",
                    SUBPROTOCOLS.join(", ")
                )));
                *e.status_mut() = StatusCode::BAD_REQUEST;
                Err(e)
            }
        }
    };
    let ws = tokio_tungstenite::accept_hdr_async(stream, callback)
        .await
        .map_err(|e| e.to_string())?;
    let (mut sink, mut source) = ws.split();
    let (tx, mut rx) = mpsc::channel::<Message>(hub.queue);
    let me = Arc::new(ClientState {
        tx,
        subs: Mutex::new(HashMap::new()),
        dropped: AtomicU64::new(0),
    });
    {
        let chans = match hub.channels.read() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        let info = json!({
            "op": "serverInfo",
            "name": hub.name,
            "capabilities": [],
            "supportedEncodings": [],
            "metadata": {},
            "sessionId": crate::recorder::now_ns().to_string(),
        });
        hub.offer(&me, Message::text(info.to_string()));
        hub.offer(&me, advertise(&chans));
        match hub.clients.write() {
            Ok(mut g) => g.push(me.clone()),
            Err(p) => p.into_inner().push(me.clone()),
        }
    }
    let sent = hub.sent.clone();
    let writer = tokio::spawn(async move {
        while let Some(m) = rx.recv().await {
            if sink.send(m).await.is_err() {
                break;
            }
            sent.fetch_add(1, Ordering::Relaxed);
        }
        let _ = sink.close().await;
    });
    while let Some(m) = source.next().await {
        match m {
            Ok(Message::Text(t)) => on_text(&hub, &me, t.as_str()),
            Ok(Message::Binary(_)) => read_only(&hub, &me, "client messages"),
            Ok(Message::Close(_)) | Err(_) => break,
            Ok(_) => {}
        }
    }
    match hub.clients.write() {
        Ok(mut g) => g.retain(|c| !Arc::ptr_eq(c, &me)),
        Err(p) => p.into_inner().retain(|c| !Arc::ptr_eq(c, &me)),
    }
    writer.abort();
    Ok(())
}

fn read_only(hub: &Hub, me: &ClientState, what: &str) {
    let m = json!({
        "op": "status", "level": 1,
        "message": format!("mochi's live view is read-only: {what} are ignored"),
    });
    hub.offer(me, Message::text(m.to_string()));
}

fn on_text(hub: &Hub, me: &ClientState, text: &str) {
    let Ok(v) = serde_json::from_str::<Value>(text) else {
        return read_only(hub, me, "messages that are not JSON");
    };
    let mut subs = match me.subs.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    };
    match v.get("op").and_then(Value::as_str) {
        Some("subscribe") => {
            for s in v["subscriptions"].as_array().into_iter().flatten() {
                let id = s.get("id").and_then(Value::as_u64);
                let ch = s.get("channelId").and_then(Value::as_u64);
                if let (Some(id), Some(ch)) = (id, ch)
                    && let (Ok(id), Ok(ch)) = (u32::try_from(id), u32::try_from(ch))
                {
                    subs.insert(ch, id);
                }
            }
        }
        Some("unsubscribe") => {
            for id in v["subscriptionIds"].as_array().into_iter().flatten() {
                if let Some(id) = id.as_u64() {
                    subs.retain(|_, s| u64::from(*s) != id);
                }
            }
        }
        Some(op) => {
            drop(subs);
            read_only(hub, me, &format!("`{op}` requests"));
        }
        None => {
            drop(subs);
            read_only(hub, me, "messages without an op");
        }
    }
}

// ---- Foxglove messages derived from what the blimps report ------------------------------

/// Frame the swarm is drawn in (`/mochi/scene`, parent of every blimp frame).
pub const SWARM_FRAME: &str = "swarm";
/// Spacing of the blimps' grid slots, m.
pub const SLOT_SPACING: f64 = 2.0;

/// The frame of a blimp: `blimp/<label>`.
pub fn blimp_frame(label: &str) -> String {
    format!("blimp/{label}")
}

/// The grid slot of the `i`-th blimp of `n` (roster order): rows of `⌈√n⌉`, x east, y south.
pub fn slot(i: usize, n: usize) -> (f64, f64) {
    let cols = (n.max(1) as f64).sqrt().ceil() as usize;
    let (r, c) = (i / cols, i % cols);
    (c as f64 * SLOT_SPACING, -(r as f64) * SLOT_SPACING)
}

/// The colour of a blimp: red when e-stopped, else by its reported mode (grey stop, blue
/// manual, green autonomy, orange land); faded when offline.
pub fn blimp_color(b: &api::BlimpView) -> Color {
    let estopped = matches!(
        b.estop,
        api::EstopState::Pending
            | api::EstopState::Confirmed
            | api::EstopState::Unreachable
            | api::EstopState::Sent
    ) || b.state.map(|s| s.as_str()) == Some("estopped");
    let c = match b.mode.map(|m| m.as_str()).unwrap_or("") {
        _ if estopped => rgba(1.0, 0.1, 0.1, 1.0),
        "manual" => rgba(0.2, 0.5, 1.0, 1.0),
        "auto" | "auto_balloon" | "auto_goal" => rgba(0.2, 0.85, 0.35, 1.0),
        "land" => rgba(1.0, 0.6, 0.1, 1.0),
        "stop" => rgba(0.6, 0.6, 0.6, 1.0),
        _ => rgba(0.4, 0.4, 0.45, 1.0),
    };
    if b.online { c } else { Color { a: 0.3, ..c } }
}

/// The swarm as the station knows it, without positions (no localisation): each blimp at
/// its grid slot in roster order ([`slot`]), at its measured height, turned by its measured
/// yaw, coloured by mode and labelled. One `foxglove.SceneUpdate` (entities in each blimp's
/// frame) and one `foxglove.FrameTransform` per blimp (`swarm` → `blimp/<label>`).
pub fn swarm_scene(t_ns: u64, snap: &api::SwarmSnapshot) -> (SceneUpdate, Vec<FrameTransform>) {
    let n = snap.blimps.len();
    let mut scene = SceneUpdate::default();
    let mut tfs = Vec::with_capacity(n);
    for (i, b) in snap.blimps.iter().enumerate() {
        let label = b.label();
        let frame = blimp_frame(label);
        let (x, y) = slot(i, n);
        let (h, yaw) = b
            .telemetry
            .as_ref()
            .map(|t| (f64::from(t.height), f64::from(t.yaw)))
            .unwrap_or((0.0, 0.0));
        tfs.push(FrameTransform {
            timestamp: Time::from_ns(t_ns),
            parent_frame_id: SWARM_FRAME.into(),
            child_frame_id: frame.clone(),
            translation: Vector3 { x, y, z: h },
            rotation: Quaternion::yaw(yaw),
        });
        let color = blimp_color(b);
        let mode = b.mode.map(|m| m.as_str()).unwrap_or("?");
        let mut e = SceneEntity::new(t_ns, &frame, &frame);
        e.frame_locked = true;
        e.metadata = vec![
            KeyValuePair {
                key: "mac".into(),
                value: b.mac.clone(),
            },
            KeyValuePair {
                key: "mode".into(),
                value: mode.into(),
            },
            KeyValuePair {
                key: "state".into(),
                value: b.state.map(|s| s.to_string()).unwrap_or_default(),
            },
        ];
        e.spheres.push(SizedPrimitive {
            pose: Pose::at(0.0, 0.0, 0.0, 0.0),
            size: Vector3 {
                x: 0.9,
                y: 0.5,
                z: 0.5,
            },
            color,
        });
        e.arrows.push(ArrowPrimitive {
            pose: Pose::at(0.0, 0.0, 0.0, 0.0),
            shaft_length: 0.6,
            shaft_diameter: 0.05,
            head_length: 0.2,
            head_diameter: 0.12,
            color: rgba(1.0, 1.0, 1.0, color.a),
        });
        // A plumb line to the floor shows the height at a glance.
        e.lines.push(LinePrimitive {
            kind: 0,
            pose: Pose::at(0.0, 0.0, 0.0, 0.0),
            thickness: 0.02,
            scale_invariant: false,
            points: vec![
                Vector3::default(),
                Vector3 {
                    z: -h,
                    ..Default::default()
                },
            ],
            color: rgba(0.8, 0.8, 0.8, 0.6),
            colors: Vec::new(),
            indices: Vec::new(),
        });
        e.texts.push(TextPrimitive {
            pose: Pose::at(0.0, 0.0, 0.45, 0.0),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: rgba(1.0, 1.0, 1.0, 1.0),
            text: format!("{label} {mode} {h:.2} m"),
        });
        scene.entities.push(e);
    }
    (scene, tfs)
}

/// A camera grid as a `foxglove.RawImage`, `mono8`, one pixel a cell: 255 activated, 128
/// the tracked centre, 0 otherwise; frame `blimp/<label>/camera`.
pub fn camera_image(t_ns: u64, label: &str, g: &CameraGrid) -> RawImage {
    let (rows, cols) = (g.rows, g.cols);
    let mut px = Vec::with_capacity(usize::from(rows) * usize::from(cols));
    for r in 0..rows {
        for c in 0..cols {
            px.push(if g.centre == Some((r, c)) {
                128
            } else if g.get(r, c) {
                255
            } else {
                0
            });
        }
    }
    RawImage {
        timestamp: Time::from_ns(t_ns),
        frame_id: format!("{}/camera", blimp_frame(label)),
        width: u32::from(cols),
        height: u32::from(rows),
        encoding: "mono8".into(),
        step: u32::from(cols),
        data: BASE64.encode(&px),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subprotocols_are_picked_from_the_offer() {
        assert_eq!(
            pick_subprotocol("foxglove.websocket.v1"),
            Some("foxglove.websocket.v1")
        );
        assert_eq!(
            pick_subprotocol("foxglove.websocket.v1, foxglove.sdk.v1"),
            Some("foxglove.sdk.v1")
        );
        assert_eq!(pick_subprotocol("chat"), None);
        assert_eq!(pick_subprotocol(""), None);
    }

    #[test]
    fn slots_fill_a_square_grid_in_roster_order() {
        assert_eq!(slot(0, 1), (0.0, 0.0));
        assert_eq!(slot(1, 4), (SLOT_SPACING, 0.0));
        assert_eq!(slot(2, 4), (0.0, -SLOT_SPACING));
        assert_eq!(slot(4, 5), (SLOT_SPACING, -SLOT_SPACING));
    }

    #[test]
    fn the_swarm_scene_puts_each_blimp_at_its_slot_height_and_yaw() {
        let mut snap = api::SwarmSnapshot::default();
        for (i, mode) in ["auto", "manual"].iter().enumerate() {
            snap.blimps.push(api::BlimpView {
                mac: format!("02:00:00:00:00:0{i}"),
                name: Some(format!("b{i}")),
                online: true,
                mode: Some((*mode).into()),
                telemetry: Some(api::TelemetryView {
                    height: 1.5 + i as f32,
                    yaw: 0.5,
                    ..Default::default()
                }),
                ..Default::default()
            });
        }
        let (scene, tfs) = swarm_scene(1_000_000_001, &snap);
        assert_eq!(scene.entities.len(), 2);
        assert_eq!(tfs[1].child_frame_id, "blimp/b1");
        assert_eq!(tfs[1].translation.x, SLOT_SPACING);
        assert!((tfs[1].translation.z - 2.5).abs() < 1e-6);
        assert!((tfs[0].rotation.z - (0.25f64).sin()).abs() < 1e-6);
        assert_eq!(scene.entities[0].frame_id, "blimp/b0");
        assert_ne!(
            scene.entities[0].spheres[0].color,
            scene.entities[1].spheres[0].color
        );
        assert!(scene.entities[1].texts[0].text.starts_with("b1 manual"));
    }

    #[test]
    fn the_camera_image_has_a_pixel_per_cell() {
        let mut g = CameraGrid::empty(5);
        g.set(0, 1, true);
        g.centre = Some((2, 3));
        let img = camera_image(7, "b0", &g);
        assert_eq!((img.width, img.height, img.step), (21, 14, 21));
        let px = BASE64.decode(&img.data).unwrap();
        assert_eq!(px.len(), 14 * 21);
        assert_eq!((px[0], px[1], px[2 * 21 + 3]), (0, 255, 128));
    }
}
