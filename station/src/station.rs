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
use crate::swarm::{ClientId, Command, Input, Output, SwarmState};

/// Capacity of the link → state channel.
pub const LINK_RX_CAP: usize = 4096;
/// Capacity of the state → link channel.
pub const LINK_TX_CAP: usize = 2048;
/// Capacity of the API → state channel.
pub const CMD_CAP: usize = 1024;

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
        }
    }
}

enum StateMsg {
    Request {
        client: ClientId,
        cmd: Command,
        reply: oneshot::Sender<Result<Value, RpcError>>,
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
    snapshots: watch::Receiver<Arc<api::SwarmSnapshot>>,
    events: broadcast::Sender<api::Event>,
    next_client: Arc<AtomicU64>,
    subscribers: Arc<AtomicUsize>,
    /// Shared counters.
    pub counters: Arc<Counters>,
    /// Static facts for `station.info`.
    pub info: Arc<api::StationInfo>,
}

/// A running station: its handle and its tasks.
pub struct Station {
    /// The handle.
    pub handle: StationHandle,
    state_task: JoinHandle<()>,
    link_task: JoinHandle<()>,
}

impl Station {
    /// Start the state task and the link task. Must be called inside a tokio runtime.
    pub fn spawn(opts: StationOptions, link: Box<dyn Link>) -> Station {
        let (cmd_tx, cmd_rx) = mpsc::channel(CMD_CAP);
        let (in_tx, in_rx) = mpsc::channel(LINK_RX_CAP);
        let (out_tx, out_rx) = mpsc::channel(LINK_TX_CAP);
        let (snap_tx, snap_rx) = watch::channel(Arc::new(api::SwarmSnapshot::default()));
        let (ev_tx, _) = broadcast::channel(1024);
        let counters = Arc::new(Counters::default());
        let link_drops = Arc::new(LinkDrops::default());
        let subscribers = Arc::new(AtomicUsize::new(0));
        let mut state = SwarmState::new(opts.roster.clone(), opts.timing.clone(), opts.epoch);
        let li = state.add_link(link.name(), link.capabilities());
        let info = Arc::new(api::StationInfo {
            version: env!("CARGO_PKG_VERSION").into(),
            proto_major: u16::from(mochi_proto::version::PROTO_MAJOR),
            epoch: opts.epoch,
            socket: String::new(),
            roster: opts.roster.members.len(),
            client: String::new(),
        });
        let io = LinkIo {
            link: li,
            outbound: out_rx,
            inbound: in_tx,
            drops: link_drops.clone(),
        };
        let link_task = tokio::spawn(link.run(io));
        let actor = Actor {
            state,
            start: Instant::now(),
            cmd_rx,
            in_rx,
            out_tx,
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
                snapshots: snap_rx,
                events: ev_tx,
                next_client: Arc::new(AtomicU64::new(1)),
                subscribers,
                counters,
                info,
            },
            state_task,
            link_task,
        }
    }

    /// Stop both tasks.
    pub fn shutdown(self) {
        self.state_task.abort();
        self.link_task.abort();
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

    /// A client went away: its leases end.
    pub async fn gone(&self, client: ClientId) {
        let _ = self.cmd.send(StateMsg::Gone(client)).await;
    }

    /// Ask the swarm state; resolves when it answers (confirmed commands take time).
    pub async fn request(&self, client: ClientId, cmd: Command) -> Result<Value, RpcError> {
        let (tx, rx) = oneshot::channel();
        self.cmd
            .send(StateMsg::Request {
                client,
                cmd,
                reply: tx,
            })
            .await
            .map_err(|_| RpcError::new(codes::INTERNAL_ERROR, "station is shutting down"))?;
        rx.await
            .map_err(|_| RpcError::new(codes::INTERNAL_ERROR, "station is shutting down"))?
    }

    /// The latest published snapshot (fresh while someone subscribes; see [`Self::watch`]).
    pub fn latest(&self) -> Arc<api::SwarmSnapshot> {
        self.snapshots.borrow().clone()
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
    /// The receiver.
    pub rx: watch::Receiver<Arc<api::SwarmSnapshot>>,
    count: Arc<AtomicUsize>,
}

impl Drop for SnapshotWatch {
    fn drop(&mut self) {
        self.count.fetch_sub(1, Ordering::Relaxed);
    }
}

struct Actor {
    state: SwarmState,
    start: Instant,
    cmd_rx: mpsc::Receiver<StateMsg>,
    in_rx: mpsc::Receiver<Inbound>,
    out_tx: mpsc::Sender<Outbound>,
    snap_tx: watch::Sender<Arc<api::SwarmSnapshot>>,
    ev_tx: broadcast::Sender<api::Event>,
    pending: HashMap<u64, oneshot::Sender<Result<Value, RpcError>>>,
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

    async fn run(mut self) {
        let mut tick = tokio::time::interval(self.tick_every);
        tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let mut publish = tokio::time::interval(self.publish_every);
        publish.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let mut out = Vec::with_capacity(256);
        loop {
            tokio::select! {
                biased;
                m = self.cmd_rx.recv() => {
                    let Some(m) = m else { return };
                    let now = self.now();
                    match m {
                        StateMsg::Request { client, cmd, reply } => {
                            let req = self.next_req;
                            self.next_req += 1;
                            self.pending.insert(req, reply);
                            self.state.handle(Input::Request { client, req, cmd }, now, &mut out);
                        }
                        StateMsg::Register { client, notes } => {
                            self.notes.insert(client, notes);
                        }
                        StateMsg::Gone(c) => {
                            self.notes.remove(&c);
                            self.state.handle(Input::ClientGone(c), now, &mut out);
                        }
                    }
                }
                ev = self.in_rx.recv() => {
                    let Some(ev) = ev else { return };
                    let now = self.now();
                    self.state.handle(Input::Link(ev), now, &mut out);
                    // Drain what is queued without yielding (bounded work per wake-up).
                    for _ in 0..256 {
                        match self.in_rx.try_recv() {
                            Ok(ev) => self.state.handle(Input::Link(ev), now, &mut out),
                            Err(_) => break,
                        }
                        if !out.is_empty() {
                            self.dispatch(&mut out);
                        }
                    }
                }
                _ = tick.tick() => {
                    let now = self.now();
                    self.state.handle(Input::Tick, now, &mut out);
                }
                _ = publish.tick() => {
                    if self.subscribers.load(Ordering::Relaxed) > 0 {
                        self.publish();
                    }
                }
            }
            self.counters.inputs.fetch_add(1, Ordering::Relaxed);
            if !out.is_empty() {
                self.dispatch(&mut out);
            }
        }
    }

    fn publish(&mut self) {
        self.state.drops.link_rx = self.link_drops.rx.load(Ordering::Relaxed);
        self.state.drops.link_tx = self.link_drops.tx.load(Ordering::Relaxed)
            + self.counters.link_tx_drops.load(Ordering::Relaxed);
        self.state.drops.api = self.counters.api_drops.load(Ordering::Relaxed);
        let mut s = self.state.snapshot(self.now());
        s.wall_ms = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_millis() as u64)
            .unwrap_or(0);
        let _ = self.snap_tx.send(Arc::new(s));
    }

    fn dispatch(&mut self, out: &mut Vec<Output>) {
        for o in out.drain(..) {
            match o {
                Output::Link(m) => {
                    if self.out_tx.try_send(m).is_err() {
                        self.counters.link_tx_drops.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Output::Reply { req, result } => {
                    if let Some(tx) = self.pending.remove(&req) {
                        let _ = tx.send(result);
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
                    let _ = self.ev_tx.send(e);
                }
                Output::RosterChanged => {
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
