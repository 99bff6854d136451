//! The actors: the swarm-state task and the link task, wired with bounded channels, and the
//! [`StationHandle`] every API client (and an embedding program) uses.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use mochi_api::rpc::Notification;
use mochi_api::{self as api, RpcError, codes};
use serde_json::Value;
use tokio::sync::{broadcast, mpsc, oneshot, watch};
use tokio::task::JoinHandle;
use tokio::time::{Instant, MissedTickBehavior};

use crate::config::{Roster, Timing};
use crate::link::{Inbound, Link, LinkDrops, LinkIo, Outbound};
use crate::recorder::{self, Msg as RecMsg, RecordConfig, Recorder, RecorderHandle};
use crate::swarm::{ClientId, Command, Input, Output, Route, SwarmState};

/// Capacity of the link → state channel.
pub const LINK_RX_CAP: usize = 4096;
/// Capacity of the state → link channel.
pub const LINK_TX_CAP: usize = 2048;
/// Capacity of the API → state channel.
pub const CMD_CAP: usize = 1024;
/// Capacity of the operator's API → state channel (e-stop, stop, Manual), which the state
/// task serves before any other request.
pub const OPERATOR_CAP: usize = 256;
/// Other clients' requests served after each batch of link input, so that they keep a share
/// of the state task while the links are busy.
const CMD_SHARE: usize = 16;

/// How a station is set up.
#[derive(Debug, Clone)]
pub struct StationOptions {
    /// The roster.
    pub roster: Roster,
    /// Where `roster.add` saves it (`None`: not saved).
    pub roster_path: Option<PathBuf>,
    /// Core timing.
    pub timing: Timing,
    /// The station epoch (already bumped and persisted).
    pub epoch: u32,
    /// Snapshot publication period for subscribers.
    pub publish_every: Duration,
    /// State tick period.
    pub tick_every: Duration,
    /// Record this run into an MCAP file (`None`: no recording).
    pub record: Option<RecordConfig>,
    /// The airtime plan's tuning.
    pub airtime: crate::airtime::AirtimeConfig,
}

impl StationOptions {
    /// Defaults around a roster and an epoch.
    pub fn new(roster: Roster, epoch: u32) -> Self {
        StationOptions {
            roster,
            roster_path: None,
            timing: Timing::default(),
            epoch,
            publish_every: Duration::from_millis(20),
            tick_every: Duration::from_millis(5),
            record: None,
            airtime: Default::default(),
        }
    }
}

/// A swarm snapshot serialised once (`api::SwarmSnapshot` as JSON text): every answer and
/// notification that carries it until the swarm state's next input, or the clock's next
/// millisecond, shares these bytes and splices them into its line unparsed.
///
/// Numbers are written as the JSON value of the snapshot would write them (an `f32` widened
/// to `f64`), so the text is the same JSON value as `serde_json::to_value` of the snapshot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SnapshotJson(Arc<str>);

impl SnapshotJson {
    /// `s` as JSON text.
    pub fn of(s: &api::SwarmSnapshot) -> Result<SnapshotJson, RpcError> {
        let mut buf = Vec::with_capacity(64 * 1024);
        let mut ser = serde_json::Serializer::with_formatter(&mut buf, WideFloats);
        serde::Serialize::serialize(s, &mut ser)
            .map_err(|e| RpcError::new(codes::INTERNAL_ERROR, format!("snapshot: {e}")))?;
        // The serialiser writes UTF-8 only.
        let text = String::from_utf8(buf)
            .map_err(|e| RpcError::new(codes::INTERNAL_ERROR, format!("snapshot: {e}")))?;
        Ok(SnapshotJson(text.into()))
    }

    /// The JSON text.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// True when both are the same bytes in memory (one serialisation shared).
    pub fn shares(&self, other: &SnapshotJson) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }

    /// The snapshot as a JSON value.
    pub fn to_value(&self) -> Result<Value, RpcError> {
        serde_json::from_str(&self.0)
            .map_err(|e| RpcError::new(codes::INTERNAL_ERROR, format!("snapshot: {e}")))
    }
}

/// The compact JSON format with each `f32` written as the `f64` it widens to, as a
/// `serde_json::Value` holds it.
struct WideFloats;

impl serde_json::ser::Formatter for WideFloats {
    fn write_f32<W: ?Sized + std::io::Write>(&mut self, w: &mut W, v: f32) -> std::io::Result<()> {
        self.write_f64(w, f64::from(v))
    }
}

/// What the state task answers a request with.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// A JSON value.
    Value(Value),
    /// A snapshot (`swarm.snapshot`), serialised once for every request that shares it.
    Snapshot(SnapshotJson),
}

impl Reply {
    /// The answer as a JSON value.
    pub fn into_value(self) -> Result<Value, RpcError> {
        match self {
            Reply::Value(v) => Ok(v),
            Reply::Snapshot(j) => j.to_value(),
        }
    }
}

/// A published snapshot: typed, and serialised once for every subscription.
#[derive(Debug, Clone)]
pub struct Published {
    /// The snapshot.
    pub snapshot: Arc<api::SwarmSnapshot>,
    /// Its JSON text.
    pub json: SnapshotJson,
}

impl Published {
    fn of(s: api::SwarmSnapshot) -> Result<Published, RpcError> {
        Ok(Published {
            json: SnapshotJson::of(&s)?,
            snapshot: Arc::new(s),
        })
    }
}

enum StateMsg {
    Request {
        client: ClientId,
        cmd: Command,
        reply: oneshot::Sender<Result<Reply, RpcError>>,
    },
    Register {
        client: ClientId,
        notes: mpsc::Sender<Notification>,
    },
    Gone(ClientId),
}

/// Counters shared by the actors.
#[derive(Debug, Default)]
pub struct Counters {
    /// Notifications dropped towards slow clients.
    pub api_drops: AtomicU64,
    /// Outbound frames dropped because the link task did not keep up.
    pub link_tx_drops: AtomicU64,
    /// Inputs processed by the state task.
    pub inputs: AtomicU64,
}

/// A cheap, cloneable handle to a running station.
#[derive(Clone)]
pub struct StationHandle {
    cmd: mpsc::Sender<StateMsg>,
    /// E-stop, stop and Manual requests: their own channel, served first.
    operator: mpsc::Sender<StateMsg>,
    snapshots: watch::Receiver<Option<Published>>,
    events: broadcast::Sender<api::Event>,
    next_client: Arc<AtomicU64>,
    subscribers: Arc<AtomicUsize>,
    /// Shared counters.
    pub counters: Arc<Counters>,
    /// Static facts for `station.info`.
    pub info: Arc<api::StationInfo>,
    /// The replay controls when a link is a replay (`replay.*` methods); `None` when live.
    pub replay: Option<crate::replay::ReplayControl>,
    /// The recorder of this run, when recording: its status, and
    /// [`RecorderHandle::add_channel`] for an embedder's own channels.
    pub recorder: Option<RecorderHandle>,
}

/// A running station: its handle and its tasks.
pub struct Station {
    /// The handle.
    pub handle: StationHandle,
    state_task: JoinHandle<()>,
    link_tasks: Vec<JoinHandle<()>>,
    recorder: Option<Recorder>,
}

impl Station {
    /// Start the state task and the link task. Must be called inside a tokio runtime.
    pub fn spawn(opts: StationOptions, link: Box<dyn Link>) -> Station {
        Self::spawn_links(opts, vec![link])
    }

    /// Start the state task and one task per link (several dongles: each blimp is reached
    /// through the link whose dongle is on its roster channel). Must be called inside a
    /// tokio runtime.
    pub fn spawn_links(opts: StationOptions, links: Vec<Box<dyn Link>>) -> Station {
        Self::start(opts, links, None)
    }

    /// Start the state task and a replay driver's task; the replay's own controls (pause,
    /// speed, seek) serve the API's `replay.*` methods ([`StationHandle::replay`]). Must be
    /// called inside a tokio runtime.
    pub fn spawn_replay(opts: StationOptions, link: crate::replay::ReplayLink) -> Station {
        let control = link.control();
        Self::start(opts, vec![Box::new(link)], Some(control))
    }

    fn start(
        opts: StationOptions,
        links: Vec<Box<dyn Link>>,
        replay: Option<crate::replay::ReplayControl>,
    ) -> Station {
        let (cmd_tx, cmd_rx) = mpsc::channel(CMD_CAP);
        let (op_tx, op_rx) = mpsc::channel(OPERATOR_CAP);
        let (snap_tx, snap_rx) = watch::channel(None);
        let (ev_tx, _) = broadcast::channel(1024);
        let counters = Arc::new(Counters::default());
        let link_drops = Arc::new(LinkDrops::default());
        let subscribers = Arc::new(AtomicUsize::new(0));
        let mut state = SwarmState::new(opts.roster.clone(), opts.timing.clone(), opts.epoch);
        state.set_airtime(opts.airtime);
        let mut in_rxs = Vec::with_capacity(links.len());
        let mut out_txs = Vec::with_capacity(links.len());
        let mut link_tasks = Vec::with_capacity(links.len());
        if let Some(c) = &replay {
            state.set_replay_source(c.status());
        }
        for link in links {
            let (in_tx, in_rx) = mpsc::channel(LINK_RX_CAP);
            let (out_tx, out_rx) = mpsc::channel(LINK_TX_CAP);
            let li = state.add_link(link.name(), link.capabilities());
            let io = LinkIo {
                link: li,
                outbound: out_rx,
                inbound: in_tx,
                drops: link_drops.clone(),
            };
            link_tasks.push(tokio::spawn(link.run(io)));
            in_rxs.push(in_rx);
            out_txs.push(out_tx);
        }
        let info = Arc::new(api::StationInfo {
            api_version: api::API_VERSION,
            version: env!("CARGO_PKG_VERSION").into(),
            proto_major: u16::from(mochi_proto::version::PROTO_MAJOR),
            epoch: opts.epoch,
            socket: String::new(),
            roster: opts.roster.members.len(),
            client: String::new(),
        });
        let recorder = opts
            .record
            .as_ref()
            .and_then(|cfg| start_recorder(cfg, &opts, &state));
        let rec = recorder.as_ref().map(Recorder::handle);
        let rec_every = opts
            .record
            .as_ref()
            .map(|c| c.snapshot_every)
            .unwrap_or(Duration::from_secs(3600));
        let actor = Actor {
            rec: rec.clone(),
            rec_every,
            rec_error_noted: false,
            snapshot_json: None,
            state,
            start: Instant::now(),
            cmd_rx,
            op_rx,
            in_rxs,
            next_rx: 0,
            out_txs,
            snap_tx,
            ev_tx: ev_tx.clone(),
            pending: HashMap::new(),
            notes: HashMap::new(),
            next_req: 1,
            counters: counters.clone(),
            link_drops,
            subscribers: subscribers.clone(),
            roster_path: opts.roster_path.clone(),
            publish_every: opts.publish_every,
            tick_every: opts.tick_every,
        };
        let state_task = tokio::spawn(actor.run());
        Station {
            handle: StationHandle {
                cmd: cmd_tx,
                operator: op_tx,
                snapshots: snap_rx,
                events: ev_tx,
                next_client: Arc::new(AtomicU64::new(1)),
                subscribers,
                counters,
                info,
                replay,
                recorder: rec,
            },
            state_task,
            link_tasks,
            recorder,
        }
    }

    /// Stop every task, then let the recorder write what it has and its summary; the final
    /// recording status (`None` when not recording).
    pub async fn finish(mut self) -> Option<api::RecordingStatus> {
        let recorder = self.recorder.take();
        self.shutdown();
        match recorder {
            Some(r) => Some(r.finish().await),
            None => None,
        }
    }

    /// Stop every task.
    pub fn shutdown(self) {
        self.state_task.abort();
        for t in &self.link_tasks {
            t.abort();
        }
    }
}

impl StationHandle {
    /// A new client id, with the channel its notifications (progress) arrive on.
    pub async fn register(&self, notes: mpsc::Sender<Notification>) -> ClientId {
        let id = self.next_client.fetch_add(1, Ordering::Relaxed);
        let _ = self
            .cmd
            .send(StateMsg::Register { client: id, notes })
            .await;
        id
    }

    /// A client went away: its leases end and its queued radio work (parameter reads, sets
    /// and pushes) is cancelled.
    pub async fn gone(&self, client: ClientId) {
        let _ = self.cmd.send(StateMsg::Gone(client)).await;
    }

    /// Ask the swarm state; resolves when it answers (confirmed commands take time).
    pub async fn request(&self, client: ClientId, cmd: Command) -> Result<Value, RpcError> {
        self.ask(client, cmd).await?.into_value()
    }

    /// [`Self::request`], with a snapshot answered as the JSON text every request between two
    /// inputs of the swarm state shares ([`SnapshotJson`]).
    pub async fn ask(&self, client: ClientId, cmd: Command) -> Result<Reply, RpcError> {
        let (tx, rx) = oneshot::channel();
        let chan = if cmd.is_operator() {
            &self.operator
        } else {
            &self.cmd
        };
        chan.send(StateMsg::Request {
            client,
            cmd,
            reply: tx,
        })
        .await
        .map_err(|_| RpcError::new(codes::INTERNAL_ERROR, "station is shutting down"))?;
        rx.await
            .map_err(|_| RpcError::new(codes::INTERNAL_ERROR, "station is shutting down"))?
    }

    /// The latest published snapshot (fresh while someone subscribes; see [`Self::watch`]);
    /// empty before the first publication.
    pub fn latest(&self) -> Arc<api::SwarmSnapshot> {
        self.snapshots
            .borrow()
            .as_ref()
            .map(|p| p.snapshot.clone())
            .unwrap_or_default()
    }

    /// A receiver of published snapshots; keeps publication running while it lives.
    pub fn watch(&self) -> SnapshotWatch {
        self.subscribers.fetch_add(1, Ordering::Relaxed);
        SnapshotWatch {
            rx: self.snapshots.clone(),
            count: self.subscribers.clone(),
        }
    }

    /// Events as they happen.
    pub fn events(&self) -> broadcast::Receiver<api::Event> {
        self.events.subscribe()
    }
}

/// A live subscription to snapshots (publication stops when the last one is dropped).
pub struct SnapshotWatch {
    /// The receiver (`None` before the first publication).
    pub rx: watch::Receiver<Option<Published>>,
    count: Arc<AtomicUsize>,
}

impl SnapshotWatch {
    /// The latest published snapshot, marked as seen (empty before the first publication).
    pub fn seen(&mut self) -> Arc<api::SwarmSnapshot> {
        self.rx
            .borrow_and_update()
            .as_ref()
            .map(|p| p.snapshot.clone())
            .unwrap_or_default()
    }
}

impl Drop for SnapshotWatch {
    fn drop(&mut self) {
        self.count.fetch_sub(1, Ordering::Relaxed);
    }
}

struct Actor {
    /// The recorder, when recording.
    rec: Option<RecorderHandle>,
    /// Snapshot period of the recording.
    rec_every: Duration,
    /// The recorder's write error was logged as an event.
    rec_error_noted: bool,
    /// The snapshot of the swarm state as it stands, serialised, and the millisecond it was
    /// taken at; dropped by each input of the state ([`Actor::state_mut`]).
    snapshot_json: Option<(u64, SnapshotJson)>,
    /// Only through [`Actor::state_mut`] when changing it.
    state: SwarmState,
    start: Instant,
    cmd_rx: mpsc::Receiver<StateMsg>,
    /// The operator's requests, served before `cmd_rx`.
    op_rx: mpsc::Receiver<StateMsg>,
    /// One receiver per link, by link index.
    in_rxs: Vec<mpsc::Receiver<Inbound>>,
    /// Where polling the links starts next (fairness between dongles).
    next_rx: usize,
    /// One sender per link, by link index.
    out_txs: Vec<mpsc::Sender<Outbound>>,
    snap_tx: watch::Sender<Option<Published>>,
    ev_tx: broadcast::Sender<api::Event>,
    pending: HashMap<u64, oneshot::Sender<Result<Reply, RpcError>>>,
    notes: HashMap<ClientId, mpsc::Sender<Notification>>,
    next_req: u64,
    counters: Arc<Counters>,
    link_drops: Arc<LinkDrops>,
    subscribers: Arc<AtomicUsize>,
    roster_path: Option<PathBuf>,
    publish_every: Duration,
    tick_every: Duration,
}

impl Actor {
    fn now(&self) -> u64 {
        self.start.elapsed().as_millis() as u64
    }

    /// One message of link `k`: to the recorder (raw frames only go there), then the state.
    fn link_input(&mut self, k: usize, ev: Inbound, now: u64, out: &mut Vec<Output>) {
        if let Some(r) = &self.rec {
            let t_ns = recorder::now_ns();
            match ev {
                Inbound::Frame(frame) => {
                    r.send(RecMsg::Frame { t_ns, frame });
                    return;
                }
                Inbound::Radio(ref rx) => {
                    if matches!(
                        rx.body,
                        mochi_proto::radio::Body::Telemetry(_)
                            | mochi_proto::radio::Body::Heartbeat(_)
                            | mochi_proto::radio::Body::CameraGrid(_)
                    ) {
                        r.send(RecMsg::Radio {
                            t_ns,
                            rx: rx.clone(),
                        });
                    }
                }
                Inbound::Rejected { .. } => {}
                ref other => {
                    r.send(RecMsg::Link {
                        t_ns,
                        ev: other.clone(),
                    });
                }
            }
        } else if matches!(ev, Inbound::Frame(_)) {
            return;
        }
        self.state_mut().handle(Input::LinkAt(k, ev), now, out);
    }

    /// The swarm state, to change it: the serialised snapshot of it is dropped.
    fn state_mut(&mut self) -> &mut SwarmState {
        self.snapshot_json = None;
        &mut self.state
    }

    /// The swarm as the station shows it at `now` (wall clock `wall_ms`): the state's
    /// snapshot with the channel drops, the recording and the Foxglove view.
    fn view(&mut self, now: u64, wall_ms: u64) -> api::SwarmSnapshot {
        let drops = crate::swarm::ChannelDrops {
            link_rx: self.link_drops.rx.load(Ordering::Relaxed),
            link_tx: self.link_drops.tx.load(Ordering::Relaxed)
                + self.counters.link_tx_drops.load(Ordering::Relaxed),
            api: self.counters.api_drops.load(Ordering::Relaxed),
        };
        if self.state.drops != drops {
            self.state_mut().drops = drops;
        }
        let mut s = self.state.snapshot(now);
        s.wall_ms = wall_ms;
        s.recording = self
            .rec
            .as_ref()
            .filter(|r| r.has_file())
            .map(RecorderHandle::status);
        s.foxglove = self.rec.as_ref().and_then(RecorderHandle::live_status);
        s
    }

    /// The snapshot a `swarm.snapshot` request is answered with, serialised: taken once per
    /// input of the swarm state and millisecond, and shared by every request until then.
    fn snapshot_json(&mut self) -> Result<SnapshotJson, RpcError> {
        let now = self.now();
        if let Some((at, j)) = &self.snapshot_json
            && *at == now
        {
            return Ok(j.clone());
        }
        let j = SnapshotJson::of(&self.view(now, wall_ms()))?;
        self.snapshot_json = Some((now, j.clone()));
        Ok(j)
    }

    /// The 2 Hz snapshot of the recording; logs an error event once if the recording failed.
    fn record_snapshot(&mut self, out: &mut Vec<Output>) {
        let Some(r) = self.rec.clone() else { return };
        let status = r.status();
        if status.state == api::RecordingState::Error && !self.rec_error_noted {
            self.rec_error_noted = true;
            let now = self.now();
            let msg = format!(
                "recording stopped: {} ({}); flying goes on",
                status.error.as_deref().unwrap_or("write error"),
                status.path
            );
            self.state_mut()
                .note(now, "error", "recording_error", msg, out);
        }
        if !r.is_open() {
            return;
        }
        let t_ns = recorder::now_ns();
        let s = self.view(self.now(), t_ns / 1_000_000);
        r.send(RecMsg::Snapshot {
            t_ns,
            snap: Arc::new(s),
        });
    }

    async fn run(mut self) {
        let mut tick = tokio::time::interval(self.tick_every);
        tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let mut publish = tokio::time::interval(self.publish_every);
        publish.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let mut rec_tick = tokio::time::interval(self.rec_every);
        rec_tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let mut out = Vec::with_capacity(256);
        // Biased, in this order: the operator's requests; the links (bounded by the radio,
        // and carrying the blimps' answers to the operator's commands); the timers (retries,
        // lease expiry, e-stop progress, publication); last every other client's requests,
        // which a script can send as fast as it likes and which must not hold back the rest.
        loop {
            tokio::select! {
                biased;
                m = self.op_rx.recv() => {
                    let Some(m) = m else { return };
                    self.state_msg(m, &mut out);
                    // The operator's frames go to the links now, and the link tasks get to
                    // run before this task serves anything else.
                    self.dispatch(&mut out);
                    tokio::task::yield_now().await;
                }
                got = recv_any(&mut self.in_rxs, self.next_rx) => {
                    let Some((k, ev)) = got else { return };
                    let now = self.now();
                    let n = self.in_rxs.len();
                    self.next_rx = if n > 0 { (k + 1) % n } else { 0 };
                    self.link_input(k, ev, now, &mut out);
                    // Drain what is queued without yielding (bounded work per wake-up).
                    for _ in 0..256 {
                        match self.in_rxs[k].try_recv() {
                            Ok(ev) => self.link_input(k, ev, now, &mut out),
                            Err(_) => break,
                        }
                        if !out.is_empty() {
                            self.dispatch(&mut out);
                        }
                    }
                    // Requests keep a share while the links are busy (a replay at full speed).
                    for _ in 0..CMD_SHARE {
                        match self.cmd_rx.try_recv() {
                            Ok(m) => self.state_msg(m, &mut out),
                            Err(_) => break,
                        }
                    }
                }
                _ = tick.tick() => {
                    let now = self.now();
                    self.state_mut().handle(Input::Tick, now, &mut out);
                }
                _ = publish.tick() => {
                    if self.subscribers.load(Ordering::Relaxed) > 0 {
                        self.publish();
                    }
                }
                _ = rec_tick.tick(), if self.rec.is_some() => {
                    self.record_snapshot(&mut out);
                }
                m = self.cmd_rx.recv() => {
                    let Some(m) = m else { return };
                    self.state_msg(m, &mut out);
                }
            }
            self.counters.inputs.fetch_add(1, Ordering::Relaxed);
            if !out.is_empty() {
                self.dispatch(&mut out);
            }
        }
    }

    /// One message of an API client.
    fn state_msg(&mut self, m: StateMsg, out: &mut Vec<Output>) {
        let now = self.now();
        match m {
            // Read from the state as it stands, without an input (the serialised snapshot
            // stays shared).
            StateMsg::Request {
                cmd: Command::Snapshot,
                reply,
                ..
            } => {
                let _ = reply.send(self.snapshot_json().map(Reply::Snapshot));
            }
            StateMsg::Request { client, cmd, reply } => {
                let req = self.next_req;
                self.next_req += 1;
                self.pending.insert(req, reply);
                self.state_mut()
                    .handle(Input::Request { client, req, cmd }, now, out);
            }
            StateMsg::Register { client, notes } => {
                self.notes.insert(client, notes);
            }
            StateMsg::Gone(c) => {
                self.notes.remove(&c);
                self.state_mut().handle(Input::ClientGone(c), now, out);
            }
        }
    }

    /// The snapshot for subscribers; its JSON text also answers `swarm.snapshot` requests
    /// until the state's next input.
    fn publish(&mut self) {
        let now = self.now();
        let s = self.view(now, wall_ms());
        match Published::of(s) {
            Ok(p) => {
                self.snapshot_json = Some((now, p.json.clone()));
                let _ = self.snap_tx.send(Some(p));
            }
            Err(e) => tracing::error!("snapshot not published: {}", e.message),
        }
    }

    fn dispatch(&mut self, out: &mut Vec<Output>) {
        for o in out.drain(..) {
            match o {
                Output::Link(m) => match self.state.route(&m) {
                    Route::Link(k) => match self.out_txs.get(k) {
                        Some(tx) if tx.try_send(m).is_ok() => {}
                        _ => {
                            self.counters.link_tx_drops.fetch_add(1, Ordering::Relaxed);
                        }
                    },
                    Route::All => {
                        for tx in &self.out_txs {
                            if tx.try_send(m.clone()).is_err() {
                                self.counters.link_tx_drops.fetch_add(1, Ordering::Relaxed);
                            }
                        }
                    }
                    Route::Nowhere => {
                        self.counters.link_tx_drops.fetch_add(1, Ordering::Relaxed);
                    }
                },
                Output::Reply { req, result } => {
                    if let Some(tx) = self.pending.remove(&req) {
                        let _ = tx.send(result.map(Reply::Value));
                    }
                }
                Output::Progress { client, progress } => {
                    if let Some(n) = self.notes.get(&client) {
                        let v = serde_json::to_value(&progress).unwrap_or(Value::Null);
                        let note = Notification::new(api::methods::notify::PARAM_PROGRESS, v);
                        if n.try_send(note).is_err() {
                            self.counters.api_drops.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
                Output::Event(e) => {
                    match e.level.as_str() {
                        "error" => {
                            tracing::error!(blimp = ?e.blimp, kind = %e.kind, "{}", e.message)
                        }
                        "warn" => tracing::warn!(blimp = ?e.blimp, kind = %e.kind, "{}", e.message),
                        _ => tracing::info!(blimp = ?e.blimp, kind = %e.kind, "{}", e.message),
                    }
                    if let Some(r) = &self.rec {
                        r.send(RecMsg::Event {
                            t_ns: recorder::now_ns(),
                            event: e.clone(),
                        });
                    }
                    let _ = self.ev_tx.send(e);
                }
                Output::RosterChanged => {
                    if let Some(r) = &self.rec {
                        r.send(RecMsg::Roster(self.state.roster().clone()));
                    }
                    if let Some(p) = &self.roster_path
                        && let Err(e) = self.state.roster().save(p)
                    {
                        tracing::error!("cannot save the roster: {e}");
                    }
                }
            }
        }
    }
}

/// Wall-clock time, ms since the Unix epoch.
fn wall_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(0)
}

/// Start the recorder of a station; a failure to start is logged (the station runs on).
fn start_recorder(
    cfg: &RecordConfig,
    opts: &StationOptions,
    state: &SwarmState,
) -> Option<Recorder> {
    let info = recorder::StartInfo {
        version: env!("CARGO_PKG_VERSION").into(),
        epoch: opts.epoch,
        links: state
            .snapshot(0)
            .links
            .into_iter()
            .map(|l| l.name)
            .collect(),
        roster: opts.roster.clone(),
    };
    match Recorder::start(cfg, info) {
        Ok(r) => {
            tracing::info!(path = %r.handle().status().path, "recording");
            Some(r)
        }
        Err(e) => {
            tracing::error!("not recording: {e}");
            None
        }
    }
}

/// The next message of any link, polling from `start` round-robin; `None` when every link
/// task has ended (or there is none).
async fn recv_any(rxs: &mut [mpsc::Receiver<Inbound>], start: usize) -> Option<(usize, Inbound)> {
    let n = rxs.len();
    if n == 0 {
        return std::future::pending().await;
    }
    std::future::poll_fn(|cx| {
        let mut closed = 0;
        for j in 0..n {
            let k = (start + j) % n;
            match rxs[k].poll_recv(cx) {
                std::task::Poll::Ready(Some(ev)) => return std::task::Poll::Ready(Some((k, ev))),
                std::task::Poll::Ready(None) => closed += 1,
                std::task::Poll::Pending => {}
            }
        }
        if closed == n {
            std::task::Poll::Ready(None)
        } else {
            std::task::Poll::Pending
        }
    })
    .await
}
