//! The swarm state, sans-IO: `SwarmState::handle(input, now, &mut out)`.
//!
//! It owns everything the station knows about the swarm (keyed by MAC), every operation in
//! progress (confirmed commands, Manual leases, the e-stop, parameter transactions) and
//! decides every frame sent. It never blocks, never reads a clock and never does I/O: the
//! caller passes the time (`now`, ms since the station started) and carries out the
//! [`Output`]s. Tests drive it by hand.
//!
//! This module holds the state, its inputs and outputs, and the routing of each input to the
//! machine that owns the concern, one concern per module under `swarm/`: `link_health` (a
//! blimp's sequence, acknowledgements and loss), `commands` (confirmed commands and their
//! groups), `leases` (Manual), `estop`, `params` (parameter transactions), `steering` (the
//! airtime plan's telemetry rates), `links` (which dongle link reaches a blimp), `send`
//! (frames out), `rejects` (dropped frames by cause), `request` (the API request dispatch),
//! `roster` (adopting a heard blimp), `views` (what the API shows) and `replay_time` (the
//! clock of a replay).

use std::collections::{BTreeMap, HashMap, VecDeque};

use mochi_api::{self as api, RpcError, codes};
use mochi_proto::ids::{BROADCAST_ID, Mac, RadioId};
use mochi_proto::peer::{Backoff, PeerLink, RxRestart};
use mochi_proto::radio::{
    Bank, Body, CameraGrid, Control, EStopAction, FlightState, Header, Heartbeat, LandScope,
    ManualInputs, Mode, ParamResult, ServiceRequest, ServiceStatus, Telemetry, Value,
};
use mochi_proto::serial::{Dest, Hello, SendStatusCode};
use mochi_proto::version::PROTO_MAJOR;
use serde_json::json;

use crate::airtime::{AirtimeConfig, BlimpLoad, ChannelLoad, ChannelPlan, Planner, RateMeter};
use crate::config::{Member, Roster, Timing, retry_backoff};
use crate::link::{Capabilities, Inbound, Outbound, RadioRx, RadioTx, Reject, ReplayClock};
use link_health::LinkHealth;

mod commands;
mod estop;
mod leases;
mod link_health;
mod links;
mod params;
mod rejects;
mod replay_time;
mod request;
mod roster;
mod send;
mod steering;
#[cfg(test)]
mod tests;
mod views;

use commands::{CmdInput, Commands, Expect, Groups};
use estop::{Estop, EstopMark, MarkInput};
use leases::{Lease, LeaseInput};
use links::LinkView;
pub use params::ParamPlan;
use params::{ParamJob, ParamOp, TxnInput};
use replay_time::ReplayTime;
use send::Tags;
use steering::{RateSteer, Steering};
pub use views::{api_capabilities, api_mode, api_state, parse_mode, proto_mode, value_json};

/// Milliseconds since the station started.
pub type Millis = u64;

/// The transmission number of a retry counted in `attempts` (for [`Backoff::delay`]).
fn sent(attempts: u32) -> u8 {
    u8::try_from(attempts).unwrap_or(u8::MAX)
}

/// An API client (one connection).
pub type ClientId = u64;

/// A request awaiting its answer.
pub type ReqId = u64;

/// A request from an API client, already parsed.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Name this client.
    Hello {
        /// Name.
        name: String,
    },
    /// The whole swarm now.
    Snapshot,
    /// A blimp's time series.
    Series {
        /// Blimp.
        blimp: String,
        /// Only newer points.
        since_ms: Millis,
        /// Fields to carry in each point's `values`.
        fields: Vec<api::SeriesField>,
    },
    /// Recent events.
    Events {
        /// Only newer events.
        since_ms: Millis,
    },
    /// The roster.
    RosterList,
    /// Adopt a heard blimp into the roster.
    RosterAdd {
        /// Its MAC.
        mac: Mac,
        /// Name (default `blimp-<id>`).
        name: Option<String>,
    },
    /// Ask a blimp for a mode (not Manual: see `ManualTake`).
    SetMode {
        /// Blimp.
        blimp: String,
        /// Mode.
        mode: Mode,
    },
    /// Stop one blimp's actuators.
    Stop {
        /// Blimp.
        blimp: String,
    },
    /// Land one blimp, or every blimp with `"all"`.
    Land {
        /// Blimp or `all`.
        blimp: String,
    },
    /// A maintenance request (confirmation already checked by the API layer).
    Service {
        /// Blimp.
        blimp: String,
        /// Request.
        req: ServiceRequest,
    },
    /// Take a blimp into Manual.
    ManualTake {
        /// Blimp.
        blimp: String,
    },
    /// New manual setpoints from the holder.
    ManualInput {
        /// Blimp.
        blimp: String,
        /// Absolute setpoints.
        inputs: ManualInputs,
    },
    /// Hand a blimp back.
    ManualRelease {
        /// Blimp.
        blimp: String,
        /// Mode to hand back to.
        mode: Mode,
    },
    /// Emergency-stop every blimp.
    EstopAll,
    /// Release the e-stop latch on every blimp.
    EstopRelease,
    /// A parameter transaction.
    Params {
        /// Blimps (names, ids, MACs or `all`).
        blimps: Vec<String>,
        /// What to do.
        plan: ParamPlan,
    },
}

impl Command {
    /// E-stop, stop and Manual: the operator's requests, which go ahead of every other
    /// request into the swarm state (and, as frames, ahead of other traffic in the dongle
    /// pacer, by their radio priority).
    pub fn is_operator(&self) -> bool {
        matches!(
            self,
            Command::EstopAll
                | Command::Stop { .. }
                | Command::ManualTake { .. }
                | Command::ManualInput { .. }
                | Command::ManualRelease { .. }
        )
    }
}

/// An input of the swarm state.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// Something from the first (or only) link driver.
    Link(Inbound),
    /// Something from link driver `.0` (several dongles).
    LinkAt(usize, Inbound),
    /// A request of a client; answered by an [`Output::Reply`] with the same `req`.
    Request {
        /// Client.
        client: ClientId,
        /// Request.
        req: ReqId,
        /// What it asks.
        cmd: Command,
    },
    /// A client disconnected: its leases end and its parameter work is cancelled.
    ClientGone(ClientId),
    /// Time passed (the caller ticks every few ms): retries, lease renewals, timeouts.
    Tick,
}

/// An output of the swarm state.
// Radio frames (`Outbound`, up to a parameter batch) are nearly every output.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// To the link.
    Link(Outbound),
    /// The answer to a request.
    Reply {
        /// Request.
        req: ReqId,
        /// Result.
        result: Result<serde_json::Value, RpcError>,
    },
    /// Progress of a parameter transaction, for the client that started it.
    Progress {
        /// Client.
        client: ClientId,
        /// Progress.
        progress: api::PushProgress,
    },
    /// An event for the log and subscribers.
    Event(api::Event),
    /// The roster changed (the caller saves it).
    RosterChanged,
}

/// Everything known about one blimp.
#[derive(Debug, Clone)]
struct Blimp {
    mac: Mac,
    name: Option<String>,
    id: Option<RadioId>,
    heard_id: Option<RadioId>,
    channel: Option<u8>,
    online: bool,
    hb: Option<Heartbeat>,
    hb_mark: (u32, u32),
    proto_major: Option<u8>,
    /// The minor protocol version of its latest frame.
    proto_minor: Option<u8>,
    telemetry: Option<(Telemetry, Millis)>,
    camera: Option<(CameraGrid, Millis)>,
    series: VecDeque<api::SeriesSample>,
    /// Its link health: sequence and acknowledgement tracking, loss both ways.
    link: LinkHealth,
    active: BTreeMap<u16, Value>,
    stored: BTreeMap<u16, Value>,
    expected_hash: Option<u32>,
    lease: Option<Lease>,
    cmds: Commands,
    estop: EstopMark,
    job: Option<ParamJob>,
    job_queue: VecDeque<u64>,
    /// Values a push could not restore (the blimp was not reachable): sent again, and
    /// verified by hash, when it is heard.
    restore_due: Option<params::RestoreDue>,
    /// The link it was last heard on.
    heard_link: Option<usize>,
    /// Every frame heard from it (airtime).
    rx_meter: RateMeter,
    /// Its telemetry frames (airtime).
    telem_meter: RateMeter,
    /// Every frame sent to it, retries included (airtime).
    tx_meter: RateMeter,
    /// The telemetry rate last commanded by the airtime plan.
    rate: RateSteer,
    /// Battery voltage reported outside a heartbeat (legacy link), V.
    battery_v: Option<f32>,
    /// Its authentic frames that were dropped, by cause.
    rejects: api::RejectCounts,
    /// Rate limit of the event about its frames arriving from another MAC.
    mac_alarm: crate::security::MacAlarm,
}

impl Blimp {
    fn new(mac: Mac, member: Option<&Member>, link_window_ms: Millis) -> Self {
        Blimp {
            mac,
            name: member.map(|m| m.name.clone()),
            id: member.map(|m| m.id),
            heard_id: None,
            channel: member.map(|m| m.channel),
            online: false,
            hb: None,
            hb_mark: (0, 0),
            proto_major: None,
            proto_minor: None,
            telemetry: None,
            camera: None,
            series: VecDeque::new(),
            link: LinkHealth::new(link_window_ms),
            active: BTreeMap::new(),
            stored: BTreeMap::new(),
            expected_hash: None,
            lease: None,
            cmds: Commands::default(),
            estop: EstopMark::None,
            job: None,
            job_queue: VecDeque::new(),
            restore_due: None,
            heard_link: None,
            rx_meter: RateMeter::default(),
            telem_meter: RateMeter::default(),
            tx_meter: RateMeter::default(),
            rate: RateSteer::default(),
            battery_v: None,
            rejects: api::RejectCounts::default(),
            mac_alarm: crate::security::MacAlarm::default(),
        }
    }

    fn label(&self) -> String {
        self.name.clone().unwrap_or_else(|| self.mac.to_string())
    }

    fn radio_id(&self) -> RadioId {
        self.id.or(self.heard_id).unwrap_or(BROADCAST_ID)
    }
}

/// Counters of the station's own bounded channels, kept by the caller and shown here.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ChannelDrops {
    /// Inbound frames dropped before the swarm state.
    pub link_rx: u64,
    /// Outbound frames dropped before the link.
    pub link_tx: u64,
    /// Notifications dropped towards API clients.
    pub api: u64,
}

/// The sans-IO swarm state.
pub struct SwarmState {
    timing: Timing,
    roster: Roster,
    caps: Capabilities,
    blimps: Vec<Blimp>,
    index: HashMap<Mac, usize>,
    /// The blimp that owns each radio id (the roster's, or an adopted blimp's), by id: every
    /// frame is checked against it, so it is a table, not a search.
    owners: [Option<usize>; 256],
    clients: HashMap<ClientId, String>,
    links: Vec<LinkView>,
    events: VecDeque<api::Event>,
    groups: Groups,
    ops: HashMap<u64, ParamOp>,
    next_op: u64,
    /// Numbers the batched parameter transactions.
    txn_seq: u16,
    estop: Estop,
    tags: Tags,
    auth_failed: u64,
    bad_frames: u64,
    /// Channel drops reported by the caller.
    pub drops: ChannelDrops,
    epoch: u32,
    /// The replay clock (`None` on a live link).
    replay: Option<ReplayTime>,
    /// What the replay serves (file, start, index), for the snapshot's `replay`.
    replay_source: Option<api::ReplayStatus>,
    steering: Steering,
}

/// Where an outbound message goes (see [`SwarmState::route`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// To this link only.
    Link(usize),
    /// To every link (broadcasts; a MAC the station cannot place).
    All,
    /// Nowhere: no link serves the blimp's channel.
    Nowhere,
}

fn to_json<T: serde::Serialize>(v: &T) -> Result<serde_json::Value, RpcError> {
    serde_json::to_value(v).map_err(|e| RpcError::new(codes::INTERNAL_ERROR, e.to_string()))
}

impl SwarmState {
    /// A swarm state for `roster`, with the station's persisted `epoch`.
    pub fn new(roster: Roster, timing: Timing, epoch: u32) -> Self {
        let mut s = SwarmState {
            timing,
            roster: Roster::empty(roster.swarm),
            caps: Capabilities::default(),
            blimps: Vec::new(),
            index: HashMap::new(),
            owners: [None; 256],
            clients: HashMap::new(),
            links: Vec::new(),
            events: VecDeque::new(),
            groups: Groups::default(),
            ops: HashMap::new(),
            next_op: 1,
            txn_seq: 0,
            estop: Estop::default(),
            tags: Tags::default(),
            auth_failed: 0,
            bad_frames: 0,
            drops: ChannelDrops::default(),
            epoch,
            replay: None,
            replay_source: None,
            steering: Steering::new(AirtimeConfig::default()),
        };
        for m in roster.members.iter() {
            s.insert_blimp(m.mac, Some(m));
        }
        s.roster = roster;
        s
    }

    /// The roster (after `roster.add`).
    pub fn roster(&self) -> &Roster {
        &self.roster
    }

    /// The station epoch.
    pub fn epoch(&self) -> u32 {
        self.epoch
    }

    /// Number of blimps known (roster and heard).
    pub fn len(&self) -> usize {
        self.blimps.len()
    }

    /// True when no blimp is known.
    pub fn is_empty(&self) -> bool {
        self.blimps.is_empty()
    }

    fn insert_blimp(&mut self, mac: Mac, member: Option<&Member>) -> usize {
        let i = self.blimps.len();
        self.blimps
            .push(Blimp::new(mac, member, self.timing.link_window_ms));
        self.index.insert(mac, i);
        if let Some(id) = member.map(|m| m.id) {
            self.own_id(i, id);
        }
        i
    }

    /// Blimp `i` has radio id `id` (the first blimp to claim an id keeps it).
    fn own_id(&mut self, i: usize, id: RadioId) {
        self.blimps[i].id = Some(id);
        self.owners[usize::from(id)].get_or_insert(i);
    }

    fn event(
        &mut self,
        now: Millis,
        level: &str,
        blimp: Option<String>,
        kind: &str,
        message: String,
        out: &mut Vec<Output>,
    ) {
        let e = api::Event {
            t_ms: now,
            // The state's own levels are the literals `info`, `warn`, `error`.
            level: api::EventLevel::parse(level).unwrap_or_default(),
            blimp,
            kind: kind.into(),
            message,
        };
        if self.events.len() >= self.timing.events_len.max(1) {
            self.events.pop_front();
        }
        self.events.push_back(e.clone());
        out.push(Output::Event(e));
    }

    /// An event about blimp `i`: its label is the event's subject and goes to `message`.
    fn blimp_event(
        &mut self,
        i: usize,
        now: Millis,
        level: &str,
        kind: &str,
        message: impl FnOnce(&str) -> String,
        out: &mut Vec<Output>,
    ) {
        let label = self.blimps[i].label();
        let text = message(&label);
        self.event(now, level, Some(label), kind, text, out);
    }

    /// Log an event from outside the state (e.g. the recorder stopped on a write error): it
    /// joins the event log and goes to subscribers like the state's own.
    pub fn note(
        &mut self,
        now: Millis,
        level: &str,
        kind: &str,
        message: String,
        out: &mut Vec<Output>,
    ) {
        self.event(now, level, None, kind, message, out);
    }

    /// Handle one input at time `now`, appending outputs to `out`.
    pub fn handle(&mut self, input: Input, now: Millis, out: &mut Vec<Output>) {
        let now = self.replay_input(&input, now);
        match input {
            Input::Link(ev) => self.on_link(0, ev, now, out),
            Input::LinkAt(link, ev) => self.on_link(link, ev, now, out),
            Input::Request { client, req, cmd } => self.on_request(client, req, cmd, now, out),
            Input::ClientGone(c) => self.on_client_gone(c, now, out),
            Input::Tick => self.on_tick(now, out),
        }
    }

    fn on_link(&mut self, from: usize, ev: Inbound, now: Millis, out: &mut Vec<Output>) {
        match ev {
            Inbound::Radio(rx) => self.on_radio(from, rx, now, out),
            Inbound::SendStatus { tag, status } => {
                if let Some(l) = self.links.get_mut(from) {
                    l.send_statuses = true;
                }
                if let Some((mac, seq)) = self.tags.sent_of(tag)
                    && let Some(&i) = self.index.get(&mac)
                {
                    if matches!(status, SendStatusCode::NoAck | SendStatusCode::RadioError) {
                        self.blimps[i].link.handle(link_health::Input::MacFail, now);
                    }
                    self.batch_status(i, seq, status, now, out);
                }
            }
            Inbound::Up { link, hello, name } => {
                if let Some(l) = self.links.get_mut(link) {
                    // A Hello while up is the dongle rebooting behind the same stream.
                    if l.state != api::LinkState::Up {
                        l.connects += 1;
                    }
                    l.state = api::LinkState::Up;
                    l.error = None;
                    l.hello = Some(hello);
                    l.name = name;
                }
                self.event(
                    now,
                    "info",
                    None,
                    "link_up",
                    format!(
                        "dongle {} up (firmware {}.{}.{}, channel {})",
                        hello.mac,
                        hello.fw_version.0,
                        hello.fw_version.1,
                        hello.fw_version.2,
                        hello.channel
                    ),
                    out,
                );
                // Re-pin the peers that matter: the driver also re-pins after a reboot, but
                // a fresh driver does not know them.
                for (i, b) in self.blimps.iter().enumerate() {
                    if b.lease.is_some() && (self.links.len() <= 1 || self.link_of(i) == Some(link))
                    {
                        out.push(Output::Link(Outbound::Pin(b.mac)));
                    }
                }
            }
            Inbound::Down { link, reason } => {
                if let Some(l) = self.links.get_mut(link) {
                    l.state = api::LinkState::Down;
                    l.error = Some(reason.clone());
                }
                self.event(
                    now,
                    "warn",
                    None,
                    "link_down",
                    format!("dongle link lost: {reason}"),
                    out,
                );
            }
            Inbound::Incompatible { link, error } => {
                if let Some(l) = self.links.get_mut(link) {
                    l.state = api::LinkState::Incompatible;
                    l.error = Some(error.clone());
                }
                self.event(now, "error", None, "link_incompatible", error, out);
            }
            Inbound::Stats { link, stats } => {
                if let Some(l) = self.links.get_mut(link) {
                    l.queue_drops = stats.queue_drops.iter().map(|&d| u64::from(d)).sum();
                }
            }
            Inbound::Log { level, text, .. } => {
                let lvl = match level {
                    mochi_proto::serial::LogLevel::Error => "error",
                    mochi_proto::serial::LogLevel::Warn => "warn",
                    _ => "info",
                };
                self.event(now, lvl, None, "dongle_log", text, out);
            }
            Inbound::Rejected { link, mac, id, why } => {
                self.auth_failed += 1;
                self.on_rejected(link, mac, id, why, now, out);
            }
            Inbound::BadFrames { count } => self.bad_frames += u64::from(count),
            Inbound::Battery { mac, volts } => {
                if let Some(&i) = self.index.get(&mac)
                    && volts.is_finite()
                {
                    self.blimps[i].battery_v = Some(volts);
                }
            }
            // Raw frames are for the recorder only.
            _ => {}
        }
    }

    fn on_radio(&mut self, from: usize, rx: RadioRx, now: Millis, out: &mut Vec<Output>) {
        let RadioRx {
            mac,
            rssi,
            header,
            body,
        } = rx;
        // The roster says which MAC owns a radio id: its frames carried by any other MAC are
        // relays, never a blimp of their own.
        if let Some(o) = self.owner_of(header.src)
            && self.blimps[o].mac != mac
        {
            self.wrong_mac(o, mac, now, out);
            return;
        }
        let i = match self.index.get(&mac) {
            Some(&i) => i,
            None => {
                // Only a valid heartbeat makes an unknown blimp appear.
                if !matches!(body, Body::Heartbeat(_)) {
                    if let Some(l) = self.links.get_mut(from) {
                        crate::security::count(&mut l.rejects, Reject::UnknownSender);
                        crate::security::count(
                            l.rejects_by_id.entry(header.src).or_default(),
                            Reject::UnknownSender,
                        );
                    }
                    return;
                }
                let i = self.insert_blimp(mac, None);
                self.event(
                    now,
                    "warn",
                    Some(mac.to_string()),
                    "unknown_blimp",
                    format!("unknown blimp {mac} (radio id {}) is sending heartbeats; `mochi roster add {mac}` adopts it", header.src),
                    out,
                );
                i
            }
        };
        let restarted = {
            let b = &mut self.blimps[i];
            b.heard_link = Some(from);
            b.rx_meter.add(now, 1);
            if matches!(body, Body::Telemetry(_)) {
                b.telem_meter.add(now, 1);
            }
            b.heard_id = Some(header.src);
            b.proto_major = Some(header.proto >> 4);
            b.proto_minor = Some(header.proto & 0x0f);
            b.online = true;
            b.link.handle(
                link_health::Input::Received {
                    header: &header,
                    rssi,
                },
                now,
            )
        };
        // A new epoch is told by the heartbeat that carries it (`on_heartbeat`); a stream
        // that restarts its numbering within an epoch only here.
        if let Some(link_health::Output::Restarted(RxRestart::Sequence { from, to })) = restarted {
            self.blimp_event(
                i,
                now,
                "info",
                "rebooted",
                |l| format!("{l} restarted its frame numbering (seq {from} → {to})"),
                out,
            );
        }
        // Confirmations carried by any frame's ack fields.
        self.check_acks(i, &header, now, out);
        match body {
            Body::Heartbeat(hb) => self.on_heartbeat(i, hb, &header, now, out),
            Body::Telemetry(t) => {
                let b = &mut self.blimps[i];
                let p = api::SeriesSample::of(now, &views::telemetry_view(&t, now), b.battery());
                if b.series.len() >= self.timing.series_len.max(1) {
                    b.series.pop_front();
                }
                b.series.push_back(p);
                b.telemetry = Some((t, now));
            }
            Body::CameraGrid(g) => self.blimps[i].camera = Some((g, now)),
            Body::ServiceResult(r) => {
                self.commands_input(i, CmdInput::ServiceResult(r.status), now, out);
            }
            Body::ParamValue {
                id,
                bank,
                value,
                result,
            } => {
                if result == ParamResult::Ok {
                    match bank {
                        Bank::Active => {
                            self.blimps[i].active.insert(id, value);
                        }
                        Bank::Stored => {
                            self.blimps[i].stored.insert(id, value);
                        }
                        Bank::Default => {}
                    }
                }
                self.on_param_value(i, id, bank, value, result, now, out);
            }
            Body::ParamCommitResult {
                result,
                stored_hash,
            } => self.on_commit_result(i, result, stored_hash, &header, now, out),
            Body::ParamBatchResult(r) => {
                let input = TxnInput::Result {
                    result: &r,
                    epoch: header.epoch,
                    counter: header.counter,
                };
                self.txn_input(i, input, now, out);
            }
            Body::ParamValues(v) => self.on_param_values(i, v, now, out),
            _ => {}
        }
    }

    fn on_heartbeat(
        &mut self,
        i: usize,
        hb: Heartbeat,
        h: &Header,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let prev = self.blimps[i].hb;
        let prev_epoch = self.blimps[i].hb_mark.0;
        self.blimps[i].hb = Some(hb);
        self.blimps[i].hb_mark = (h.epoch, h.counter);
        if prev.is_some() && h.epoch > prev_epoch {
            // The blimp rebooted. The driver has already started a new station epoch; one
            // frame in it, now, moves the blimp's replay window past every frame recorded
            // before the reboot (docs/protocol.md, "Residual risks").
            self.blimp_event(
                i,
                now,
                "info",
                "rebooted",
                |l| format!("{l} rebooted (epoch {prev_epoch} → {})", h.epoch),
                out,
            );
            self.send_new(i, Body::Ack, now, out);
        }
        if prev.is_none() {
            self.blimp_event(
                i,
                now,
                "info",
                "joined",
                |l| format!("{l} is up ({:?}, {:?})", hb.mode, hb.state),
                out,
            );
        }
        if hb.faults & mochi_proto::radio::faults::LEASE_LAPSED != 0
            && self.blimps[i].lease.is_some()
        {
            self.blimp_event(
                i,
                now,
                "warn",
                "lease_lapsed",
                |l| format!("{l}: manual lease lapsed"),
                out,
            );
        }
        // Confirmation by evidence.
        self.commands_input(i, CmdInput::Heartbeat(&hb), now, out);
        self.estop_input(i, MarkInput::Heartbeat(hb.state), now, out);
        self.lease_input(i, LeaseInput::Heartbeat(hb.mode), now, out);
        self.on_param_heartbeat(i, &hb, h, now, out);
    }

    fn check_acks(&mut self, i: usize, h: &Header, now: Millis, out: &mut Vec<Output>) {
        if h.ack_bits == 0 {
            return;
        }
        let acks = TxnInput::Acks {
            ack: h.ack,
            bits: h.ack_bits,
        };
        self.txn_input(i, acks, now, out);
        let acks = CmdInput::Acks {
            ack: h.ack,
            bits: h.ack_bits,
        };
        self.commands_input(i, acks, now, out);
        let acks = MarkInput::Acks {
            ack: h.ack,
            bits: h.ack_bits,
        };
        self.estop_input(i, acks, now, out);
        let acks = LeaseInput::Acks {
            ack: h.ack,
            bits: h.ack_bits,
        };
        self.lease_input(i, acks, now, out);
    }

    fn on_client_gone(&mut self, c: ClientId, now: Millis, out: &mut Vec<Output>) {
        self.cancel_params_of(c, now, out);
        self.clients.remove(&c);
        self.end_leases_of(c, now, out);
    }

    fn on_tick(&mut self, now: Millis, out: &mut Vec<Output>) {
        let offline_ms = self.timing.offline_ms;
        for i in 0..self.blimps.len() {
            // Online / offline.
            let heard = self.blimps[i].link.last_heard();
            let online = heard.is_some_and(|h| now.saturating_sub(h) < offline_ms);
            if self.blimps[i].online && !online {
                self.blimps[i].online = false;
                self.blimp_event(
                    i,
                    now,
                    "warn",
                    "left",
                    |l| format!("{l} not heard for {offline_ms} ms"),
                    out,
                );
            }
            // Resolve the acknowledgements of old transmissions.
            self.blimps[i].link.handle(link_health::Input::Tick, now);
            self.lease_tick(i, now, out);
            self.commands_tick(i, now, out);
            self.estop_tick(i, now, out);
            self.params_tick(i, now, out);
        }
        if self.estop.waiting() {
            self.estop_progress(now, out);
        }
        if self.steering.due(now) {
            self.plan_airtime(now, out);
        }
    }
}
