//! The swarm state, sans-IO: `SwarmState::handle(input, now, &mut out)`.
//!
//! It owns everything the station knows about the swarm (keyed by MAC), every operation in
//! progress (confirmed commands, Manual leases, the e-stop, parameter transactions) and
//! decides every frame sent. It never blocks, never reads a clock and never does I/O: the
//! caller passes the time (`now`, ms since the station started) and carries out the
//! [`Output`]s. Tests drive it by hand.

use std::collections::{BTreeMap, HashMap, VecDeque};

use mochi_api::{self as api, RpcError, codes};
use mochi_proto::ids::{BROADCAST_ID, Mac, RadioId};
use mochi_proto::radio::{
    Bank, Body, CameraGrid, Control, EStopAction, FlightState, Header, Heartbeat, LandScope,
    ManualInputs, Mode, ParamResult, ServiceRequest, ServiceStatus, Telemetry, Value,
};
use mochi_proto::serial::{Dest, Hello, SendStatusCode};
use mochi_proto::version::PROTO_MAJOR;
use serde_json::json;

use crate::airtime::{AirtimeConfig, BlimpLoad, ChannelLoad, ChannelPlan, Planner, RateMeter};
use crate::config::{Member, Roster, Timing};
use crate::link::{Capabilities, Inbound, Outbound, RadioRx, RadioTx, Reject};

/// Milliseconds since the station started.
pub type Millis = u64;
/// An API client (one connection).
pub type ClientId = u64;
/// A request awaiting its answer.
pub type ReqId = u64;

/// What a parameter transaction does on each blimp.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamPlan {
    /// Set active values, verify them by read-back, optionally commit and confirm.
    Set {
        /// Values by id (already validated against the table).
        values: Vec<(u16, Value)>,
        /// Commit to flash afterwards.
        commit: bool,
    },
    /// Read the active and stored banks of these ids.
    Get {
        /// Parameter ids.
        ids: Vec<u16>,
    },
    /// Copy stored → active (drop uncommitted changes).
    RevertStored,
}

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
    /// A client disconnected: its leases end.
    ClientGone(ClientId),
    /// Time passed (the caller ticks every few ms): retries, lease renewals, timeouts.
    Tick,
}

/// An output of the swarm state.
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

// ------------------------------------------------------------------------------------------

/// Receive-side sequence tracking of one blimp's stream (loss, duplicates, our acks).
#[derive(Debug, Clone, Default)]
struct RxSeq {
    top: Option<u16>,
    bits: u32,
    received: u64,
    lost: u64,
    dups: u64,
}

impl RxSeq {
    fn on_seq(&mut self, seq: u16) {
        match self.top {
            None => {
                self.top = Some(seq);
                self.bits = 1;
                self.received += 1;
            }
            Some(top) => {
                let ahead = seq.wrapping_sub(top);
                if ahead == 0 {
                    self.dups += 1;
                } else if ahead < 0x8000 {
                    // Newer: the gap is lost (for now; a late frame gives it back).
                    self.lost += u64::from(ahead - 1);
                    self.bits = if ahead >= 32 { 0 } else { self.bits << ahead } | 1;
                    self.top = Some(seq);
                    self.received += 1;
                } else {
                    let behind = top.wrapping_sub(seq);
                    if behind < 32 && self.bits & (1 << behind) == 0 {
                        self.bits |= 1 << behind;
                        self.lost = self.lost.saturating_sub(1);
                        self.received += 1;
                    } else {
                        self.dups += 1;
                    }
                }
            }
        }
    }

    fn loss(&self) -> f32 {
        let total = self.received + self.lost;
        if total == 0 {
            0.0
        } else {
            self.lost as f32 / total as f32
        }
    }
}

/// Was our `seq` acknowledged by a header's ack fields?
pub fn acked(h: &Header, seq: u16) -> bool {
    let back = h.ack.wrapping_sub(seq);
    h.ack_bits != 0 && back < 32 && h.ack_bits & (1 << back) != 0
}

#[derive(Debug, Clone)]
struct SentSeq {
    seq: u16,
    at: Millis,
    acked: bool,
}

#[derive(Debug, Clone)]
enum Expect {
    /// The blimp acknowledged the frame, or its heartbeat shows this mode.
    Mode(Mode),
    /// Acknowledged, or the heartbeat shows it no longer e-stopped.
    Released,
    /// Acknowledged, or the heartbeat shows it stopped.
    Stopped,
    /// A ServiceResult.
    Service,
    /// Only the acknowledgement (e.g. a telemetry rate).
    Acked,
}

#[derive(Debug, Clone)]
struct PendingCmd {
    group: u64,
    body: Body,
    seq: u16,
    attempts: u32,
    delay: Millis,
    next_at: Millis,
    started: Millis,
    deadline: Millis,
    expect: Expect,
}

#[derive(Debug, Clone)]
struct Group {
    req: Option<ReqId>,
    single: bool,
    waiting: usize,
    results: Vec<api::CommandResult>,
}

#[derive(Debug, Clone)]
struct Lease {
    client: ClientId,
    holder: String,
    inputs: ManualInputs,
    last_input: Millis,
    last_sent: Option<Millis>,
    recent: VecDeque<u16>,
    confirmed: bool,
    take_req: Option<ReqId>,
    started: Millis,
}

#[derive(Debug, Clone, PartialEq)]
enum EstopMark {
    None,
    Pending {
        seq: u16,
        attempts: u32,
        delay: Millis,
        next_at: Millis,
    },
    Confirmed,
    Unreachable,
    /// Sent, on a link whose blimps cannot confirm (the legacy link): neither confirmed nor
    /// unreachable, and not waited for.
    Unconfirmable,
}

#[derive(Debug, Clone, PartialEq)]
enum Step {
    Set(u16, Value),
    Get(u16, Bank),
    Commit,
    Revert,
    /// Wait for a heartbeat newer than the frame `counter` with stored == active hash.
    Confirm {
        epoch: u32,
        counter: u32,
        until: Millis,
    },
}

impl Step {
    fn stage(&self) -> &'static str {
        match self {
            Step::Set(..) => "set",
            Step::Get(..) => "verify",
            Step::Commit => "commit",
            Step::Revert => "revert",
            Step::Confirm { .. } => "confirm",
        }
    }

    /// The frame this step sends; `None` for a confirmation, which only waits.
    fn body(&self) -> Option<Body> {
        match *self {
            Step::Set(id, value) => Some(Body::ParamSet { id, value }),
            Step::Get(id, bank) => Some(Body::ParamGet { id, bank }),
            Step::Commit => Some(Body::ParamCommit),
            Step::Revert => Some(Body::ParamRevert),
            Step::Confirm { .. } => None,
        }
    }
}

#[derive(Debug, Clone)]
struct Inflight {
    seq: u16,
    attempts: u32,
    next_at: Millis,
}

#[derive(Debug, Clone)]
struct ParamJob {
    op: u64,
    steps: VecDeque<Step>,
    inflight: Option<Inflight>,
    attempts: u32,
    started: Millis,
    /// Read-only job: the plan is a Get.
    reading: bool,
}

#[derive(Debug, Clone)]
struct ParamOp {
    req: ReqId,
    client: ClientId,
    macs: Vec<Mac>,
    plan: ParamPlan,
    results: BTreeMap<Mac, api::BlimpResult>,
}

/// Everything known about one blimp.
#[derive(Debug, Clone)]
struct Blimp {
    mac: Mac,
    name: Option<String>,
    id: Option<RadioId>,
    heard_id: Option<RadioId>,
    channel: Option<u8>,
    last_heard: Option<Millis>,
    online: bool,
    hb: Option<Heartbeat>,
    hb_mark: (u32, u32),
    proto_major: Option<u8>,
    telemetry: Option<(Telemetry, Millis)>,
    camera: Option<(CameraGrid, Millis)>,
    series: VecDeque<api::SeriesPoint>,
    rssi: Option<i8>,
    rx: RxSeq,
    tx_seq: u16,
    sent: VecDeque<SentSeq>,
    tx_frames: u64,
    tx_acked: u64,
    tx_lost: u64,
    acks_seen: bool,
    mac_fail: u32,
    active: BTreeMap<u16, Value>,
    stored: BTreeMap<u16, Value>,
    expected_hash: Option<u32>,
    lease: Option<Lease>,
    cmds: Vec<PendingCmd>,
    estop: EstopMark,
    job: Option<ParamJob>,
    job_queue: VecDeque<u64>,
    /// The link it was last heard on.
    heard_link: Option<usize>,
    /// Every frame heard from it (airtime).
    rx_meter: RateMeter,
    /// Its telemetry frames (airtime).
    telem_meter: RateMeter,
    /// Every frame sent to it, retries included (airtime).
    tx_meter: RateMeter,
    /// The telemetry rate last commanded by the airtime plan (`None`: never touched).
    telem_cmd: Option<u8>,
    /// When it was commanded.
    telem_cmd_at: Millis,
    /// Battery voltage reported outside a heartbeat (legacy link), V.
    battery_v: Option<f32>,
    /// Its authentic frames that were dropped, by cause.
    rejects: api::RejectCounts,
    /// Rate limit of the event about its frames arriving from another MAC.
    mac_alarm: crate::security::MacAlarm,
}

impl Blimp {
    fn new(mac: Mac, member: Option<&Member>) -> Self {
        Blimp {
            mac,
            name: member.map(|m| m.name.clone()),
            id: member.map(|m| m.id),
            heard_id: None,
            channel: member.map(|m| m.channel),
            last_heard: None,
            online: false,
            hb: None,
            hb_mark: (0, 0),
            proto_major: None,
            telemetry: None,
            camera: None,
            series: VecDeque::new(),
            rssi: None,
            rx: RxSeq::default(),
            tx_seq: 0,
            sent: VecDeque::new(),
            tx_frames: 0,
            tx_acked: 0,
            tx_lost: 0,
            acks_seen: false,
            mac_fail: 0,
            active: BTreeMap::new(),
            stored: BTreeMap::new(),
            expected_hash: None,
            lease: None,
            cmds: Vec::new(),
            estop: EstopMark::None,
            job: None,
            job_queue: VecDeque::new(),
            heard_link: None,
            rx_meter: RateMeter::default(),
            telem_meter: RateMeter::default(),
            tx_meter: RateMeter::default(),
            telem_cmd: None,
            telem_cmd_at: 0,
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

#[derive(Debug, Clone, Default)]
struct LinkView {
    name: String,
    state: api::LinkState,
    error: Option<String>,
    hello: Option<Hello>,
    connects: u32,
    queue_drops: u64,
    caps: Capabilities,
    /// Dropped frames that are no blimp's own figures (see [`api::LinkStatus::rejects`]).
    rejects: api::RejectCounts,
    rejects_by_id: BTreeMap<u8, api::RejectCounts>,
}

#[derive(Debug, Clone)]
struct EstopOp {
    req: Option<ReqId>,
    deadline: Millis,
    burst: u32,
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
    clients: HashMap<ClientId, String>,
    links: Vec<LinkView>,
    events: VecDeque<api::Event>,
    groups: HashMap<u64, Group>,
    next_group: u64,
    ops: HashMap<u64, ParamOp>,
    next_op: u64,
    estop: Option<EstopOp>,
    estop_latched: bool,
    bcast_seq: u16,
    next_tag: u16,
    tags: Vec<Option<Mac>>,
    auth_failed: u64,
    bad_frames: u64,
    /// Channel drops reported by the caller.
    pub drops: ChannelDrops,
    epoch: u32,
    /// The replay clock (`None` on a live link).
    replay: Option<ReplayClock>,
    planner: Planner,
    plans: Vec<AirPlanView>,
    next_plan_at: Millis,
    bcast_meter: RateMeter,
    steer_rot: usize,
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

/// The last airtime plan of one channel, with what was measured.
#[derive(Debug, Clone)]
struct AirPlanView {
    plan: ChannelPlan,
    link: Option<usize>,
    blimps: u32,
    used_fps: f32,
}

const TAG_RING: usize = 1024;

/// The API's word for a radio mode.
pub fn api_mode(m: Mode) -> api::Mode {
    match m {
        Mode::Stop => api::Mode::Stop,
        Mode::Manual => api::Mode::Manual,
        Mode::Auto => api::Mode::Auto,
        Mode::AutoBalloon => api::Mode::AutoBalloon,
        Mode::AutoGoal => api::Mode::AutoGoal,
        Mode::Land => api::Mode::Land,
    }
}

/// The radio mode of an API mode (`None` for [`api::Mode::Unknown`]).
pub fn proto_mode(m: api::Mode) -> Option<Mode> {
    Some(match m {
        api::Mode::Stop => Mode::Stop,
        api::Mode::Manual => Mode::Manual,
        api::Mode::Auto => Mode::Auto,
        api::Mode::AutoBalloon => Mode::AutoBalloon,
        api::Mode::AutoGoal => Mode::AutoGoal,
        api::Mode::Land => Mode::Land,
        api::Mode::Unknown => return None,
    })
}

/// Parse an API mode word.
pub fn parse_mode(s: &str) -> Option<Mode> {
    api::Mode::parse(s).and_then(proto_mode)
}

/// The API's word for a radio flight state.
pub fn api_state(s: FlightState) -> api::FlightState {
    use api::FlightState as A;
    match s {
        FlightState::Booting => A::Booting,
        FlightState::Arming => A::Arming,
        FlightState::CalibratingEsc => A::CalibratingEsc,
        FlightState::Disarmed => A::Disarmed,
        FlightState::Manual => A::Manual,
        FlightState::LeaseHold => A::LeaseHold,
        FlightState::RandomWalk => A::RandomWalk,
        FlightState::MoveToGoal => A::MoveToGoal,
        FlightState::PassThroughGoal => A::PassThroughGoal,
        FlightState::Landing => A::Landing,
        FlightState::Landed => A::Landed,
        FlightState::EStopped => A::Estopped,
        FlightState::LowBattery => A::LowBattery,
        FlightState::Service => A::Service,
    }
}

/// A parameter value as JSON.
pub fn value_json(v: Value) -> serde_json::Value {
    match v {
        Value::Bool(b) => json!(b),
        Value::I32(i) => json!(i),
        // The shortest decimal that reads back as the same f32 (1.1, not 1.100000023841858).
        Value::F32(f) => f
            .to_string()
            .parse::<f64>()
            .map(|x| json!(x))
            .unwrap_or(json!(f)),
    }
}

fn param_result_text(r: ParamResult) -> &'static str {
    match r {
        ParamResult::Ok => "ok",
        ParamResult::UnknownId => "the blimp does not know this parameter",
        ParamResult::WrongType => "wrong type for this parameter",
        ParamResult::OutOfRange => "value out of range",
        ParamResult::NotSafe => "not in a safe state (land or disarm it first)",
        ParamResult::ReadOnly => "parameter is read-only",
        ParamResult::FlashError => "flash write failed",
        ParamResult::Busy => "busy",
    }
}

/// The refusal of a command to `label` while `holder` holds it in Manual.
fn lease_held(label: &str, holder: &str) -> RpcError {
    RpcError::with_data(
        codes::LEASE_HELD,
        format!("{label} is held in Manual by {holder}"),
        json!({ "holder": holder }),
    )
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
            clients: HashMap::new(),
            links: Vec::new(),
            events: VecDeque::new(),
            groups: HashMap::new(),
            next_group: 1,
            ops: HashMap::new(),
            next_op: 1,
            estop: None,
            estop_latched: false,
            bcast_seq: 0,
            next_tag: 0,
            tags: vec![None; TAG_RING],
            auth_failed: 0,
            bad_frames: 0,
            drops: ChannelDrops::default(),
            epoch,
            replay: None,
            planner: Planner::new(AirtimeConfig::default()),
            plans: Vec::new(),
            next_plan_at: 0,
            bcast_meter: RateMeter::default(),
            steer_rot: 0,
        };
        for m in roster.members.iter() {
            s.insert_blimp(m.mac, Some(m));
        }
        s.roster = roster;
        s
    }

    /// Declare a link (before its driver runs); returns its index. With several links, each
    /// blimp is reached through the link whose dongle is on its roster channel.
    pub fn add_link(&mut self, name: String, caps: Capabilities) -> usize {
        if self.links.is_empty() {
            self.caps = caps;
        }
        self.links.push(LinkView {
            name,
            state: api::LinkState::Connecting,
            caps,
            ..Default::default()
        });
        self.links.len() - 1
    }

    /// Set the airtime plan's tuning (see [`crate::airtime`]).
    pub fn set_airtime(&mut self, cfg: AirtimeConfig) {
        self.planner = Planner::new(cfg);
    }

    /// The link blimp `i` is reached through: the only link; else the link whose dongle is
    /// on the blimp's roster channel (an up one first); else the link it was last heard on.
    fn link_of(&self, i: usize) -> Option<usize> {
        if self.links.len() <= 1 {
            return (!self.links.is_empty()).then_some(0);
        }
        let b = &self.blimps[i];
        if let Some(ch) = b.channel {
            let on = |l: &LinkView| l.hello.is_some_and(|h| h.channel == ch);
            if let Some(k) = self
                .links
                .iter()
                .position(|l| on(l) && l.state == api::LinkState::Up)
            {
                return Some(k);
            }
            if let Some(k) = self.links.iter().position(on) {
                return Some(k);
            }
        }
        b.heard_link
    }

    /// Capabilities of the link serving blimp `i` (the first link's when none does).
    fn caps_of(&self, i: usize) -> Capabilities {
        self.link_of(i)
            .and_then(|k| self.links.get(k))
            .map(|l| l.caps)
            .unwrap_or(self.caps)
    }

    /// The radio channel of blimp `i`: its link's dongle channel, else the roster's.
    fn channel_of(&self, i: usize) -> Option<u8> {
        self.link_of(i)
            .and_then(|k| self.links.get(k))
            .and_then(|l| l.hello.map(|h| h.channel))
            .or(self.blimps[i].channel)
    }

    /// Which link an outbound message must go to: unicasts and pins to the link of their
    /// blimp, broadcasts to every link.
    pub fn route(&self, m: &Outbound) -> Route {
        let mac = match m {
            Outbound::Radio(tx) => match tx.dest {
                Dest::Broadcast => return Route::All,
                Dest::Unicast(mac) => mac,
            },
            Outbound::Pin(mac) | Outbound::Unpin(mac) => *mac,
        };
        if self.links.len() <= 1 {
            return Route::Link(0);
        }
        match self.index.get(&mac) {
            Some(&i) => self.link_of(i).map_or(Route::Nowhere, Route::Link),
            None => Route::All,
        }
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
        self.blimps.push(Blimp::new(mac, member));
        self.index.insert(mac, i);
        i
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

    // ---- link --------------------------------------------------------------------------

    fn on_link(&mut self, from: usize, ev: Inbound, now: Millis, out: &mut Vec<Output>) {
        match ev {
            Inbound::Radio(rx) => self.on_radio(from, rx, now, out),
            Inbound::SendStatus { tag, status } => {
                if let Some(Some(mac)) = self.tags.get(tag as usize % TAG_RING)
                    && let Some(&i) = self.index.get(mac)
                    && matches!(status, SendStatusCode::NoAck | SendStatusCode::RadioError)
                {
                    self.blimps[i].mac_fail += 1;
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

    /// The roster blimp whose radio id is `id`.
    fn owner_of(&self, id: RadioId) -> Option<usize> {
        self.blimps.iter().position(|b| b.id == Some(id))
    }

    /// A frame dropped for `why` on link `link`, from `mac` claiming sender `id`: causes
    /// known before authentication (anyone can claim any id) and frames of no known blimp
    /// count on the link and its claimed id; authentic frames of a blimp on the blimp.
    fn on_rejected(
        &mut self,
        link: usize,
        mac: Mac,
        id: Option<RadioId>,
        why: Reject,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let blimp = if why.pre_auth() {
            None
        } else {
            match id.and_then(|id| self.owner_of(id)) {
                Some(o) if self.blimps[o].mac != mac => {
                    self.wrong_mac(o, mac, now, out);
                    return;
                }
                Some(o) => Some(o),
                None => self.index.get(&mac).copied(),
            }
        };
        if let Some(i) = blimp {
            let b = &mut self.blimps[i];
            crate::security::count(&mut b.rejects, why);
            if why == Reject::Replay {
                b.rx.dups += 1;
            }
            return;
        }
        if why == Reject::Version
            && let Some(&i) = self.index.get(&mac)
        {
            self.blimps[i].proto_major = Some(u8::MAX);
        }
        if let Some(l) = self.links.get_mut(link) {
            crate::security::count(&mut l.rejects, why);
            if let Some(id) = id {
                crate::security::count(l.rejects_by_id.entry(id).or_default(), why);
            }
        }
    }

    /// An authentic frame of roster blimp `i` arrived from `mac`, which is not its own: a
    /// relay. Refused and counted on the blimp; a security event at most every 10 s.
    fn wrong_mac(&mut self, i: usize, mac: Mac, now: Millis, out: &mut Vec<Output>) {
        let b = &mut self.blimps[i];
        crate::security::count(&mut b.rejects, Reject::WrongMac);
        let Some(n) = b.mac_alarm.note(now) else {
            return;
        };
        let own = b.mac;
        self.blimp_event(
            i,
            now,
            "warn",
            "wrong_sender_mac",
            |l| format!("{l}: {n} authentic frame(s) arrived from {mac}, not from its own MAC {own} (a relay): refused"),
            out,
        );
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
        {
            let b = &mut self.blimps[i];
            b.last_heard = Some(now);
            b.heard_link = Some(from);
            b.rx_meter.add(now, 1);
            if matches!(body, Body::Telemetry(_)) {
                b.telem_meter.add(now, 1);
            }
            b.rssi = Some(rssi);
            b.heard_id = Some(header.src);
            b.proto_major = Some(header.proto >> 4);
            b.rx.on_seq(header.seq);
            if header.ack_bits != 0 {
                b.acks_seen = true;
                for s in b.sent.iter_mut() {
                    if !s.acked && acked(&header, s.seq) {
                        s.acked = true;
                    }
                }
            }
            b.online = true;
        }
        // Confirmations carried by any frame's ack fields.
        self.check_acks(i, &header, now, out);
        match body {
            Body::Heartbeat(hb) => self.on_heartbeat(i, hb, &header, now, out),
            Body::Telemetry(t) => {
                let b = &mut self.blimps[i];
                let p = api::SeriesPoint {
                    t_ms: now,
                    height: t.height,
                    height_sp: t.height_sp,
                    yaw: t.yaw,
                    yaw_sp: t.yaw_sp,
                    forward: t.fx_sp,
                    battery_v: b
                        .hb
                        .map(|h| f32::from(h.battery_mv) / 1000.0)
                        .or(b.battery_v)
                        .unwrap_or(0.0),
                    actuators: [t.motors[0], t.motors[1], t.servos[0], t.servos[1]],
                };
                if b.series.len() >= self.timing.series_len.max(1) {
                    b.series.pop_front();
                }
                b.series.push_back(p);
                b.telemetry = Some((t, now));
            }
            Body::CameraGrid(g) => self.blimps[i].camera = Some((g, now)),
            Body::ServiceResult(r) => {
                let pos = self.blimps[i]
                    .cmds
                    .iter()
                    .position(|c| matches!(c.expect, Expect::Service));
                if let Some(p) = pos {
                    let ok = matches!(r.status, ServiceStatus::Started | ServiceStatus::Done);
                    let detail = format!("{:?}", r.status);
                    self.finish_cmd(i, p, ok, Some(detail), now, out);
                }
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
        let mut k = 0;
        while k < self.blimps[i].cmds.len() {
            let c = &self.blimps[i].cmds[k];
            let ok = match c.expect {
                Expect::Mode(m) => hb.mode == m,
                Expect::Released => hb.state != FlightState::EStopped,
                Expect::Stopped => hb.mode == Mode::Stop,
                Expect::Service | Expect::Acked => false,
            };
            if ok && c.attempts > 0 {
                self.finish_cmd(i, k, true, None, now, out);
            } else {
                k += 1;
            }
        }
        if hb.state == FlightState::EStopped
            && let EstopMark::Pending { .. } = self.blimps[i].estop
        {
            self.blimps[i].estop = EstopMark::Confirmed;
            self.estop_progress(now, out);
        }
        if let Some(l) = self.blimps[i].lease.as_mut()
            && !l.confirmed
            && hb.mode == Mode::Manual
        {
            l.confirmed = true;
            let req = l.take_req.take();
            let started = l.started;
            self.reply_take(i, req, true, now - started, out);
        }
        self.on_param_heartbeat(i, &hb, h, now, out);
    }

    fn check_acks(&mut self, i: usize, h: &Header, now: Millis, out: &mut Vec<Output>) {
        if h.ack_bits == 0 {
            return;
        }
        let mut k = 0;
        while k < self.blimps[i].cmds.len() {
            let c = &self.blimps[i].cmds[k];
            if !matches!(c.expect, Expect::Service) && acked(h, c.seq) {
                self.finish_cmd(i, k, true, None, now, out);
            } else {
                k += 1;
            }
        }
        if let EstopMark::Pending { seq, .. } = self.blimps[i].estop
            && acked(h, seq)
        {
            self.blimps[i].estop = EstopMark::Confirmed;
            self.estop_progress(now, out);
        }
        let lease_acked = self.blimps[i]
            .lease
            .as_ref()
            .is_some_and(|l| !l.confirmed && l.recent.iter().any(|&s| acked(h, s)));
        if lease_acked && let Some(l) = self.blimps[i].lease.as_mut() {
            l.confirmed = true;
            let req = l.take_req.take();
            let started = l.started;
            self.reply_take(i, req, true, now - started, out);
        }
    }

    fn reply_take(
        &mut self,
        i: usize,
        req: Option<ReqId>,
        confirmed: bool,
        elapsed: Millis,
        out: &mut Vec<Output>,
    ) {
        if let Some(req) = req {
            let r = api::CommandResult {
                blimp: self.blimps[i].label(),
                confirmed,
                attempts: 1,
                elapsed_ms: elapsed,
                detail: if confirmed {
                    None
                } else {
                    Some("the blimp did not confirm Manual in time".into())
                },
            };
            out.push(Output::Reply {
                req,
                result: to_json(&r),
            });
        }
    }

    // ---- sending -----------------------------------------------------------------------

    fn next_tag(&mut self, mac: Option<Mac>) -> u16 {
        let t = self.next_tag;
        self.next_tag = self.next_tag.wrapping_add(1);
        self.tags[t as usize % TAG_RING] = mac;
        t
    }

    /// A new message to blimp `i`: returns its seq.
    fn send_new(&mut self, i: usize, body: Body, now: Millis, out: &mut Vec<Output>) -> u16 {
        let seq = self.blimps[i].tx_seq.wrapping_add(1);
        self.blimps[i].tx_seq = seq;
        self.send_seq(i, body, seq, now, out);
        seq
    }

    /// (Re)transmit `body` with `seq` to blimp `i`.
    fn send_seq(&mut self, i: usize, body: Body, seq: u16, now: Millis, out: &mut Vec<Output>) {
        let mac = self.blimps[i].mac;
        let tag = self.next_tag(Some(mac));
        let b = &mut self.blimps[i];
        b.tx_frames += 1;
        b.tx_meter.add(now, 1);
        if b.sent.len() >= 64
            && let Some(old) = b.sent.pop_front()
        {
            if old.acked {
                b.tx_acked += 1
            } else {
                b.tx_lost += 1
            }
        }
        b.sent.push_back(SentSeq {
            seq,
            at: now,
            acked: false,
        });
        let tx = RadioTx {
            dest: Dest::Unicast(mac),
            dst_id: b.radio_id(),
            swarm: self.roster.swarm,
            priority: body.priority(),
            seq,
            ack: b.rx.top.unwrap_or(0),
            ack_bits: b.rx.bits,
            tag,
            body,
        };
        out.push(Output::Link(Outbound::Radio(tx)));
    }

    fn send_broadcast(&mut self, body: Body, now: Millis, out: &mut Vec<Output>) {
        self.bcast_seq = self.bcast_seq.wrapping_add(1);
        self.bcast_meter.add(now, 1);
        let tag = self.next_tag(None);
        let tx = RadioTx {
            dest: Dest::Broadcast,
            dst_id: BROADCAST_ID,
            swarm: self.roster.swarm,
            priority: body.priority(),
            seq: self.bcast_seq,
            ack: 0,
            ack_bits: 0,
            tag,
            body,
        };
        out.push(Output::Link(Outbound::Radio(tx)));
    }

    // ---- requests ----------------------------------------------------------------------

    fn resolve(&self, sel: &str) -> Result<usize, RpcError> {
        let s = sel.trim();
        if let Some(m) = self.roster.members.iter().find(|m| m.name == s)
            && let Some(&i) = self.index.get(&m.mac)
        {
            return Ok(i);
        }
        if let Ok(id) = s.parse::<u8>()
            && let Some(i) = self.blimps.iter().position(|b| b.id == Some(id))
        {
            return Ok(i);
        }
        if let Ok(mac) = s.parse::<Mac>()
            && let Some(&i) = self.index.get(&mac)
        {
            return Ok(i);
        }
        Err(RpcError::with_data(
            codes::UNKNOWN_BLIMP,
            format!("no blimp {s:?} (not a roster name, radio id or heard MAC)"),
            json!({ "blimp": s }),
        ))
    }

    fn resolve_many(&self, sels: &[String]) -> Result<Vec<usize>, RpcError> {
        if sels.is_empty() {
            return Err(RpcError::invalid_params("no blimps selected (use \"all\")"));
        }
        let mut v = Vec::new();
        for s in sels {
            for part in s.split(',').map(str::trim) {
                if part.is_empty() {
                    return Err(RpcError::invalid_params(
                        "empty blimp name in the selection (use names, ids, MACs or \"all\")",
                    ));
                }
                if part == "all" {
                    v.extend(0..self.blimps.len());
                } else {
                    v.push(self.resolve(part)?);
                }
            }
        }
        v.sort_unstable();
        v.dedup();
        Ok(v)
    }

    fn can_transmit(&self) -> Result<(), RpcError> {
        if !self.caps.transmit && !self.links.iter().any(|l| l.caps.transmit) {
            return Err(RpcError::new(
                codes::UNSUPPORTED,
                "this link cannot transmit (replay)",
            ));
        }
        if !self.links.iter().any(|l| l.state == api::LinkState::Up) {
            return Err(RpcError::new(codes::LINK_DOWN, "no dongle link is up"));
        }
        Ok(())
    }

    /// With several links: blimp `i`'s own link must be up.
    fn can_reach(&self, i: usize) -> Result<(), RpcError> {
        if self.links.len() <= 1 {
            return Ok(());
        }
        let label = self.blimps[i].label();
        match self.link_of(i) {
            None => Err(RpcError::with_data(
                codes::LINK_DOWN,
                format!(
                    "no dongle serves {label}'s channel {}",
                    self.blimps[i]
                        .channel
                        .map_or_else(|| "?".to_string(), |c| c.to_string())
                ),
                json!({ "blimp": label }),
            )),
            Some(k) if self.links[k].state != "up" => Err(RpcError::with_data(
                codes::LINK_DOWN,
                format!(
                    "the dongle link {} of {label} is {}",
                    self.links[k].name, self.links[k].state
                ),
                json!({ "blimp": label, "link": k }),
            )),
            Some(k) if !self.links[k].caps.transmit => Err(RpcError::new(
                codes::UNSUPPORTED,
                format!("the link {} of {label} cannot transmit", self.links[k].name),
            )),
            Some(_) => Ok(()),
        }
    }

    fn on_request(
        &mut self,
        client: ClientId,
        req: ReqId,
        cmd: Command,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let r = self.request(client, req, cmd, now, out);
        match r {
            Ok(Some(v)) => out.push(Output::Reply { req, result: Ok(v) }),
            Ok(None) => {} // answered later
            Err(e) => out.push(Output::Reply {
                req,
                result: Err(e),
            }),
        }
    }

    fn client_name(&self, c: ClientId) -> String {
        self.clients
            .get(&c)
            .cloned()
            .unwrap_or_else(|| format!("client-{c}"))
    }

    fn request(
        &mut self,
        client: ClientId,
        req: ReqId,
        cmd: Command,
        now: Millis,
        out: &mut Vec<Output>,
    ) -> Result<Option<serde_json::Value>, RpcError> {
        match cmd {
            Command::Hello { name } => {
                let n = if name.trim().is_empty() {
                    format!("client-{client}")
                } else {
                    name
                };
                self.clients.insert(client, n.clone());
                Ok(Some(json!({ "client": n })))
            }
            Command::Snapshot => Ok(Some(to_json(&self.snapshot_at(now))?)),
            Command::Series { blimp, since_ms } => {
                let i = self.resolve(&blimp)?;
                let pts: Vec<_> = self.blimps[i]
                    .series
                    .iter()
                    .filter(|p| p.t_ms > since_ms)
                    .copied()
                    .collect();
                Ok(Some(to_json(&pts)?))
            }
            Command::Events { since_ms } => {
                let ev: Vec<_> = self
                    .events
                    .iter()
                    .filter(|e| e.t_ms > since_ms)
                    .cloned()
                    .collect();
                Ok(Some(to_json(&ev)?))
            }
            Command::RosterList => Ok(Some(to_json(&self.roster_entries())?)),
            Command::RosterAdd { mac, name } => {
                let Some(&i) = self.index.get(&mac) else {
                    return Err(RpcError::new(
                        codes::UNKNOWN_BLIMP,
                        format!("blimp {mac} has not been heard"),
                    ));
                };
                if self.roster.by_mac(&mac).is_some() {
                    return Err(RpcError::invalid_params(format!(
                        "{mac} is already in the roster"
                    )));
                }
                let id = match self.blimps[i].heard_id.filter(|id| {
                    mochi_proto::ids::is_blimp_id(*id)
                        && self.roster.members.iter().all(|m| m.id != *id)
                }) {
                    Some(id) => id,
                    None => self
                        .roster
                        .free_id()
                        .ok_or_else(|| RpcError::new(codes::INTERNAL_ERROR, "no free radio id"))?,
                };
                let name = name.unwrap_or_else(|| format!("blimp-{id:02}"));
                // The channel of the dongle that heard it (several dongles), else the first.
                let channel = self.blimps[i]
                    .heard_link
                    .and_then(|k| self.links.get(k))
                    .and_then(|l| l.hello.map(|h| h.channel))
                    .or_else(|| self.links.iter().find_map(|l| l.hello.map(|h| h.channel)))
                    .unwrap_or(1);
                let m = Member {
                    name: name.clone(),
                    id,
                    mac,
                    channel,
                };
                self.roster
                    .add(m.clone())
                    .map_err(RpcError::invalid_params)?;
                let b = &mut self.blimps[i];
                b.name = Some(name.clone());
                b.id = Some(id);
                b.channel = Some(channel);
                out.push(Output::RosterChanged);
                self.event(
                    now,
                    "info",
                    Some(name.clone()),
                    "adopted",
                    format!("{mac} adopted as {name} (id {id})"),
                    out,
                );
                Ok(Some(to_json(&api::RosterEntry {
                    name,
                    id,
                    mac: mac.to_string(),
                    channel,
                })?))
            }
            Command::SetMode { blimp, mode } => {
                if mode == Mode::Manual {
                    return Err(RpcError::invalid_params("use manual.take to enter Manual"));
                }
                let targets = self.commandable_many(&blimp, client)?;
                if targets.is_empty() {
                    return Ok(Some(json!([])));
                }
                let g = self.new_group(Some(req), false, targets.len());
                for i in targets {
                    self.start_cmd(i, g, Body::SetMode(mode), Expect::Mode(mode), now, out);
                }
                Ok(None)
            }
            Command::Stop { blimp } => {
                self.can_transmit()?;
                let targets = self.resolve_many(std::slice::from_ref(&blimp))?;
                for &i in &targets {
                    self.can_reach(i)?;
                }
                if targets.is_empty() {
                    return Ok(Some(json!([])));
                }
                let g = self.new_group(Some(req), false, targets.len());
                for i in targets {
                    if let Some(l) = self.blimps[i].lease.take() {
                        self.lease_ended(i, &l, "stopped", now, out);
                    }
                    self.start_cmd(i, g, Body::Stop, Expect::Stopped, now, out);
                }
                Ok(None)
            }
            Command::Land { blimp } => {
                self.can_transmit()?;
                let all = blimp.trim() == "all";
                let targets = self.resolve_many(std::slice::from_ref(&blimp))?;
                if all {
                    self.send_broadcast(Body::Land(LandScope::All), now, out);
                }
                if targets.is_empty() {
                    return Ok(Some(json!([])));
                }
                let g = self.new_group(Some(req), false, targets.len());
                for i in targets {
                    if let Some(l) = self.blimps[i].lease.take() {
                        self.lease_ended(i, &l, "landing", now, out);
                    }
                    self.start_cmd(
                        i,
                        g,
                        Body::Land(LandScope::One),
                        Expect::Mode(Mode::Land),
                        now,
                        out,
                    );
                }
                Ok(None)
            }
            Command::Service { blimp, req: sreq } => {
                let targets = self.commandable_many(&blimp, client)?;
                if targets.is_empty() {
                    return Ok(Some(json!([])));
                }
                let g = self.new_group(Some(req), false, targets.len());
                for i in targets {
                    self.start_cmd(i, g, Body::Service(sreq), Expect::Service, now, out);
                }
                Ok(None)
            }
            Command::ManualTake { blimp } => {
                let i = self.commandable(&blimp, client)?;
                let caps = self.caps_of(i);
                let holder = self.client_name(client);
                if let Some(l) = &self.blimps[i].lease {
                    // Already ours: answer at once.
                    let r = api::CommandResult {
                        blimp: self.blimps[i].label(),
                        confirmed: l.confirmed,
                        attempts: 0,
                        elapsed_ms: 0,
                        detail: Some("already held by this client".into()),
                    };
                    return Ok(Some(to_json(&r)?));
                }
                // Start from where the blimp is: hold height and yaw, no thrust.
                let inputs = match self.blimps[i].telemetry {
                    Some((t, _)) => ManualInputs {
                        height_sp: t.height,
                        yaw_sp: t.yaw,
                        fx: 0.0,
                        aux: 0.0,
                    },
                    None => ManualInputs::default(),
                };
                self.blimps[i].lease = Some(Lease {
                    client,
                    holder: holder.clone(),
                    inputs,
                    last_input: now,
                    last_sent: None,
                    recent: VecDeque::new(),
                    confirmed: false,
                    // A link that cannot confirm (the legacy transceiver) answers at once.
                    take_req: caps.confirmations.then_some(req),
                    started: now,
                });
                out.push(Output::Link(Outbound::Pin(self.blimps[i].mac)));
                self.renew_lease(i, now, out);
                self.blimp_event(
                    i,
                    now,
                    "info",
                    "manual_take",
                    |l| format!("{holder} takes {l} into Manual"),
                    out,
                );
                if !caps.leases {
                    self.blimp_event(
                        i,
                        now,
                        "warn",
                        "manual_no_lease",
                        |l| {
                            format!(
                                "{l}: this link has no Manual lease: the blimp keeps its last \
                                 command if the station goes away"
                            )
                        },
                        out,
                    );
                }
                if caps.confirmations {
                    return Ok(None);
                }
                let r = api::CommandResult {
                    blimp: self.blimps[i].label(),
                    confirmed: false,
                    attempts: 1,
                    elapsed_ms: 0,
                    detail: Some("sent; this link cannot confirm".into()),
                };
                Ok(Some(to_json(&r)?))
            }
            Command::ManualInput { blimp, inputs } => {
                let i = self.resolve(&blimp)?;
                let label = self.blimps[i].label();
                match self.blimps[i].lease.as_mut() {
                    Some(l) if l.client == client => {
                        if !(inputs.height_sp.is_finite()
                            && inputs.yaw_sp.is_finite()
                            && inputs.fx.is_finite()
                            && inputs.aux.is_finite())
                        {
                            return Err(RpcError::invalid_params(
                                "setpoints must be finite numbers",
                            ));
                        }
                        l.inputs = ManualInputs {
                            fx: inputs.fx.clamp(-1.0, 1.0),
                            aux: inputs.aux.clamp(-1.0, 1.0),
                            ..inputs
                        };
                        l.last_input = now;
                        Ok(Some(json!(true)))
                    }
                    Some(l) => Err(lease_held(&label, &l.holder)),
                    None => Err(RpcError::new(
                        codes::NOT_HOLDER,
                        format!("{label} is not in Manual; manual.take first"),
                    )),
                }
            }
            Command::ManualRelease { blimp, mode } => {
                let i = self.resolve(&blimp)?;
                let label = self.blimps[i].label();
                match &self.blimps[i].lease {
                    Some(l) if l.client == client => {}
                    Some(l) => return Err(lease_held(&label, &l.holder)),
                    None => {
                        return Err(RpcError::new(
                            codes::NOT_HOLDER,
                            format!("{label} is not held by this client"),
                        ));
                    }
                }
                if let Some(l) = self.blimps[i].lease.take() {
                    self.lease_ended(i, &l, "released", now, out);
                }
                self.can_transmit()?;
                let mode = if mode == Mode::Manual {
                    Mode::Auto
                } else {
                    mode
                };
                self.start_mode(i, req, mode, now, out);
                Ok(None)
            }
            Command::EstopAll => {
                self.can_transmit()?;
                self.start_estop(Some(req), now, out);
                Ok(None)
            }
            Command::EstopRelease => {
                self.can_transmit()?;
                if let Some(op) = self.estop.take()
                    && let Some(r) = op.req
                {
                    out.push(Output::Reply {
                        req: r,
                        result: Err(RpcError::new(
                            codes::BUSY,
                            "e-stop released before every blimp confirmed",
                        )),
                    });
                }
                self.estop_latched = false;
                let n = self.blimps.len();
                for b in &mut self.blimps {
                    b.estop = EstopMark::None;
                }
                self.send_broadcast(Body::EStop(EStopAction::Release), now, out);
                self.event(
                    now,
                    "warn",
                    None,
                    "estop_release",
                    "e-stop released".into(),
                    out,
                );
                if n == 0 {
                    return Ok(Some(json!([])));
                }
                let g = self.new_group(Some(req), false, n);
                for i in 0..n {
                    self.start_cmd(
                        i,
                        g,
                        Body::EStop(EStopAction::Release),
                        Expect::Released,
                        now,
                        out,
                    );
                }
                Ok(None)
            }
            Command::Params { blimps, plan } => {
                let targets = self.resolve_many(&blimps)?;
                let needs_read_back =
                    matches!(plan, ParamPlan::Get { .. } | ParamPlan::RevertStored);
                if needs_read_back
                    && !targets.is_empty()
                    && targets.iter().all(|&i| !self.caps_of(i).read_back)
                {
                    let what = if matches!(plan, ParamPlan::Get { .. }) {
                        "read parameters back"
                    } else {
                        "revert parameters"
                    };
                    let names: Vec<String> = targets
                        .iter()
                        .filter_map(|&i| self.link_of(i))
                        .map(|k| self.links[k].name.clone())
                        .collect::<std::collections::BTreeSet<_>>()
                        .into_iter()
                        .collect();
                    return Err(RpcError::with_data(
                        codes::UNSUPPORTED,
                        format!(
                            "the link {} cannot {what} (no read-back): values pushed through it are sent unverified",
                            names.join(", ")
                        ),
                        json!({ "capability": "read_back" }),
                    ));
                }
                if !matches!(plan, ParamPlan::Get { .. }) {
                    self.can_transmit()?;
                } else if !self.caps.transmit && !self.links.iter().any(|l| l.caps.transmit) {
                    return Err(RpcError::new(
                        codes::UNSUPPORTED,
                        "this link cannot transmit (replay)",
                    ));
                }
                self.start_params(client, req, targets, plan, now, out);
                Ok(None)
            }
        }
    }

    fn refuse_if_latched(&self) -> Result<(), RpcError> {
        if self.estop_latched {
            Err(RpcError::new(
                codes::BUSY,
                "e-stop is latched; release it first",
            ))
        } else {
            Ok(())
        }
    }

    fn refuse_if_leased_by_other(&self, i: usize, client: ClientId) -> Result<(), RpcError> {
        match &self.blimps[i].lease {
            Some(l) if l.client != client => Err(lease_held(&self.blimps[i].label(), &l.holder)),
            _ => Ok(()),
        }
    }

    /// The blimp `sel` names, when `client` may command it now: a link can transmit, the
    /// e-stop is not latched, the blimp is reachable and no other client holds it in Manual.
    fn commandable(&self, sel: &str, client: ClientId) -> Result<usize, RpcError> {
        self.can_transmit()?;
        self.refuse_if_latched()?;
        let i = self.resolve(sel)?;
        self.can_reach(i)?;
        self.refuse_if_leased_by_other(i, client)?;
        Ok(i)
    }

    /// The blimps `sel` selects (one, a comma list or `"all"`), when `client` may command
    /// every one of them now (see [`Self::commandable`]); nothing is sent otherwise.
    fn commandable_many(&self, sel: &str, client: ClientId) -> Result<Vec<usize>, RpcError> {
        self.can_transmit()?;
        self.refuse_if_latched()?;
        let targets = self.resolve_many(std::slice::from_ref(&sel.to_string()))?;
        for &i in &targets {
            self.can_reach(i)?;
            self.refuse_if_leased_by_other(i, client)?;
        }
        Ok(targets)
    }

    fn roster_entries(&self) -> Vec<api::RosterEntry> {
        self.roster
            .members
            .iter()
            .map(|m| api::RosterEntry {
                name: m.name.clone(),
                id: m.id,
                mac: m.mac.to_string(),
                channel: m.channel,
            })
            .collect()
    }

    // ---- confirmed commands ------------------------------------------------------------

    fn new_group(&mut self, req: Option<ReqId>, single: bool, waiting: usize) -> u64 {
        let g = self.next_group;
        self.next_group += 1;
        self.groups.insert(
            g,
            Group {
                req,
                single,
                waiting,
                results: Vec::new(),
            },
        );
        g
    }

    /// Send one command to blimp `i` in a group of its own, answered to `req` (if any).
    fn start_one(
        &mut self,
        i: usize,
        req: Option<ReqId>,
        body: Body,
        expect: Expect,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let g = self.new_group(req, true, 1);
        self.start_cmd(i, g, body, expect, now, out);
    }

    /// Switch blimp `i` to `mode`, answered to `req` once it is confirmed.
    fn start_mode(&mut self, i: usize, req: ReqId, mode: Mode, now: Millis, out: &mut Vec<Output>) {
        self.start_one(
            i,
            Some(req),
            Body::SetMode(mode),
            Expect::Mode(mode),
            now,
            out,
        );
    }

    fn start_cmd(
        &mut self,
        i: usize,
        group: u64,
        body: Body,
        expect: Expect,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        // A newer command of the same kind replaces an older one still pending.
        let kind = body.kind();
        if let Some(p) = self.blimps[i]
            .cmds
            .iter()
            .position(|c| c.body.kind() == kind)
        {
            self.finish_cmd(
                i,
                p,
                false,
                Some("superseded by a newer command".into()),
                now,
                out,
            );
        }
        let seq = self.send_new(i, body.clone(), now, out);
        // Rate changes are not urgent: retried slowly, so that on a crowded channel their
        // retries do not add to the load they are meant to relieve.
        let delay = match expect {
            Expect::Acked => self.timing.retry_ms.max(1) * 4,
            _ => self.timing.retry_ms.max(1),
        };
        self.blimps[i].cmds.push(PendingCmd {
            group,
            body,
            seq,
            attempts: 1,
            delay,
            next_at: now + delay,
            started: now,
            deadline: now + self.timing.command_deadline_ms,
            expect,
        });
        // A link that cannot confirm (the legacy transceiver): sent once, answered at once,
        // never retried (a retry would repeat the original's canned sequences).
        if !self.caps_of(i).confirmations {
            let k = self.blimps[i].cmds.len() - 1;
            self.finish_cmd(
                i,
                k,
                false,
                Some("sent; this link cannot confirm".into()),
                now,
                out,
            );
        }
    }

    fn finish_cmd(
        &mut self,
        i: usize,
        k: usize,
        confirmed: bool,
        detail: Option<String>,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let c = self.blimps[i].cmds.remove(k);
        let r = api::CommandResult {
            blimp: self.blimps[i].label(),
            confirmed,
            attempts: c.attempts,
            elapsed_ms: now.saturating_sub(c.started),
            detail,
        };
        if !confirmed && self.caps_of(i).confirmations {
            self.blimp_event(
                i,
                now,
                "warn",
                "unconfirmed",
                |l| format!("{l}: {:?} not confirmed", c.body.kind()),
                out,
            );
        }
        if let Some(g) = self.groups.get_mut(&c.group) {
            g.results.push(r);
            g.waiting = g.waiting.saturating_sub(1);
            if g.waiting == 0
                && let Some(g) = self.groups.remove(&c.group)
                && let Some(req) = g.req
            {
                let v = if g.single {
                    g.results.first().map(to_json).unwrap_or(Ok(json!(null)))
                } else {
                    to_json(&g.results)
                };
                out.push(Output::Reply { req, result: v });
            }
        }
    }

    // ---- leases ------------------------------------------------------------------------

    fn renew_lease(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let Some(l) = &self.blimps[i].lease else {
            return;
        };
        let body = Body::Control(Control {
            mode: Some(Mode::Manual),
            manual: l.inputs,
            lease_ms: self.timing.lease_ms,
        });
        let seq = self.send_new(i, body, now, out);
        if let Some(l) = self.blimps[i].lease.as_mut() {
            l.last_sent = Some(now);
            if l.recent.len() >= 16 {
                l.recent.pop_front();
            }
            l.recent.push_back(seq);
        }
    }

    fn lease_ended(&mut self, i: usize, l: &Lease, why: &str, now: Millis, out: &mut Vec<Output>) {
        out.push(Output::Link(Outbound::Unpin(self.blimps[i].mac)));
        if let Some(req) = l.take_req {
            out.push(Output::Reply {
                req,
                result: Err(RpcError::new(
                    codes::TIMEOUT,
                    format!("lease ended ({why}) before the blimp confirmed"),
                )),
            });
        }
        self.blimp_event(
            i,
            now,
            "info",
            "manual_end",
            |label| format!("{label}: Manual lease of {} ended ({why})", l.holder),
            out,
        );
    }

    fn on_client_gone(&mut self, c: ClientId, now: Millis, out: &mut Vec<Output>) {
        self.clients.remove(&c);
        for i in 0..self.blimps.len() {
            if self.blimps[i].lease.as_ref().is_some_and(|l| l.client == c)
                && let Some(mut l) = self.blimps[i].lease.take()
            {
                l.take_req = None;
                self.lease_ended(
                    i,
                    &l,
                    "client disconnected; the blimp holds height when its lease lapses",
                    now,
                    out,
                );
            }
        }
    }

    // ---- e-stop ------------------------------------------------------------------------

    fn start_estop(&mut self, req: Option<ReqId>, now: Millis, out: &mut Vec<Output>) {
        if let Some(op) = self.estop.take()
            && let Some(r) = op.req
        {
            out.push(Output::Reply {
                req: r,
                result: Err(RpcError::new(codes::BUSY, "superseded by a new e-stop")),
            });
        }
        self.estop_latched = true;
        let burst = self.timing.estop_burst.max(1);
        for _ in 0..burst {
            self.send_broadcast(Body::EStop(EStopAction::Latch), now, out);
        }
        for i in 0..self.blimps.len() {
            if let Some(l) = self.blimps[i].lease.take() {
                self.lease_ended(i, &l, "e-stop", now, out);
            }
            // Pending commands are moot now.
            while !self.blimps[i].cmds.is_empty() {
                self.finish_cmd(i, 0, false, Some("e-stop".into()), now, out);
            }
            let seq = self.send_new(i, Body::EStop(EStopAction::Latch), now, out);
            let delay = self.timing.retry_ms.max(1);
            self.blimps[i].estop = if self.caps_of(i).confirmations {
                EstopMark::Pending {
                    seq,
                    attempts: 1,
                    delay,
                    next_at: now + delay,
                }
            } else {
                EstopMark::Unconfirmable
            };
        }
        self.estop = Some(EstopOp {
            req,
            deadline: now + self.timing.estop_deadline_ms,
            burst,
        });
        self.event(
            now,
            "error",
            None,
            "estop",
            format!(
                "E-STOP ALL: {burst} broadcast frames, confirming {} blimps",
                self.blimps.len()
            ),
            out,
        );
        self.estop_progress(now, out);
    }

    fn estop_progress(&mut self, now: Millis, out: &mut Vec<Output>) {
        let Some(op) = &self.estop else { return };
        let timed_out = now >= op.deadline;
        if timed_out {
            for b in &mut self.blimps {
                if matches!(b.estop, EstopMark::Pending { .. }) {
                    b.estop = EstopMark::Unreachable;
                }
            }
        }
        if self
            .blimps
            .iter()
            .any(|b| matches!(b.estop, EstopMark::Pending { .. }))
        {
            return;
        }
        let Some(op) = self.estop.take() else { return };
        let mut rep = api::EstopReport {
            burst: op.burst,
            ..Default::default()
        };
        for b in &self.blimps {
            match b.estop {
                EstopMark::Confirmed => rep.confirmed.push(b.label()),
                EstopMark::Unreachable => rep.unreachable.push(b.label()),
                EstopMark::Unconfirmable => rep.unconfirmed.push(b.label()),
                _ => {}
            }
        }
        let msg = format!(
            "e-stop: {} confirmed, {} unreachable{}{}",
            rep.confirmed.len(),
            rep.unreachable.len(),
            if rep.unreachable.is_empty() {
                String::new()
            } else {
                format!(" ({})", rep.unreachable.join(", "))
            },
            if rep.unconfirmed.is_empty() {
                String::new()
            } else {
                format!(
                    ", {} sent on a link that cannot confirm ({})",
                    rep.unconfirmed.len(),
                    rep.unconfirmed.join(", ")
                )
            }
        );
        let lvl = if rep.unreachable.is_empty() {
            "warn"
        } else {
            "error"
        };
        self.event(now, lvl, None, "estop_report", msg, out);
        if let Some(req) = op.req {
            out.push(Output::Reply {
                req,
                result: to_json(&rep),
            });
        }
    }

    // ---- parameters --------------------------------------------------------------------

    fn start_params(
        &mut self,
        client: ClientId,
        req: ReqId,
        targets: Vec<usize>,
        plan: ParamPlan,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let op = self.next_op;
        self.next_op += 1;
        let macs: Vec<Mac> = targets.iter().map(|&i| self.blimps[i].mac).collect();
        self.ops.insert(
            op,
            ParamOp {
                req,
                client,
                macs,
                plan,
                results: BTreeMap::new(),
            },
        );
        if targets.is_empty() {
            self.finish_op_if_done(op, out);
            return;
        }
        for i in targets {
            self.blimps[i].job_queue.push_back(op);
            if self.blimps[i].job.is_none() {
                self.start_next_job(i, now, out);
            }
        }
    }

    fn start_next_job(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        while let Some(op) = self.blimps[i].job_queue.pop_front() {
            let Some(o) = self.ops.get(&op) else { continue };
            let mut steps = VecDeque::new();
            let mut reading = false;
            match &o.plan {
                ParamPlan::Set { values, commit } => {
                    for &(id, v) in values {
                        steps.push_back(Step::Set(id, v));
                    }
                    for &(id, _) in values {
                        steps.push_back(Step::Get(id, Bank::Active));
                    }
                    if *commit {
                        steps.push_back(Step::Commit);
                    }
                }
                ParamPlan::Get { ids } => {
                    reading = true;
                    for &id in ids {
                        steps.push_back(Step::Get(id, Bank::Active));
                        steps.push_back(Step::Get(id, Bank::Stored));
                    }
                }
                ParamPlan::RevertStored => steps.push_back(Step::Revert),
            }
            self.blimps[i].job = Some(ParamJob {
                op,
                steps,
                inflight: None,
                attempts: 0,
                started: now,
                reading,
            });
            self.progress(i, op, "set", out);
            if !self.caps_of(i).read_back {
                self.unverified_job(i, now, out);
                return;
            }
            self.advance_job(i, now, out);
            return;
        }
    }

    /// A parameter job on a link that cannot read values back (the legacy transceiver):
    /// reading and reverting are refused with the reason; values are sent once, and the
    /// result says they were not verified.
    fn unverified_job(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let link = self.link_of(i).and_then(|k| self.links.get(k)).map_or_else(
            || "this link".to_string(),
            |l| format!("the link {}", l.name),
        );
        let Some(job) = self.blimps[i].job.as_mut() else {
            return;
        };
        let steps: Vec<Step> = job.steps.drain(..).collect();
        job.attempts = 1;
        if steps.iter().any(|s| matches!(s, Step::Revert)) {
            let why = format!("{link} cannot revert parameters (no read-back, no stored bank)");
            self.end_job(i, api::Outcome::Failed, "revert", Some(why), now, out);
            return;
        }
        let reading = self.blimps[i].job.as_ref().is_some_and(|j| j.reading);
        if reading {
            let why = format!("{link} cannot read parameters back (no read-back)");
            self.end_job(i, api::Outcome::Failed, "verify", Some(why), now, out);
            return;
        }
        for st in steps {
            let body = match st {
                Step::Set(id, value) => Body::ParamSet { id, value },
                Step::Commit => Body::ParamCommit,
                _ => continue,
            };
            self.send_new(i, body, now, out);
        }
        let why = format!("sent; {link} cannot read values back, so they are not verified");
        self.end_job(i, api::Outcome::Applied, "sent", Some(why), now, out);
    }

    fn progress(&mut self, i: usize, op: u64, stage: &str, out: &mut Vec<Output>) {
        if let Some(o) = self.ops.get(&op) {
            out.push(Output::Progress {
                client: o.client,
                progress: api::PushProgress {
                    op: o.req,
                    blimp: self.blimps[i].label(),
                    stage: stage.into(),
                    done: o.results.len(),
                    total: o.macs.len(),
                },
            });
        }
    }

    /// Send the job's current step (if none in flight), or finish the job.
    fn advance_job(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let Some(job) = &self.blimps[i].job else {
            return;
        };
        if job.inflight.is_some() {
            return;
        }
        let Some(step) = job.steps.front().cloned() else {
            let op = job.op;
            let outcome = match self.ops.get(&op).map(|o| &o.plan) {
                Some(ParamPlan::Set { commit: true, .. }) | Some(ParamPlan::RevertStored) => {
                    api::Outcome::Committed
                }
                _ => api::Outcome::Applied,
            };
            self.end_job(i, outcome, "done", None, now, out);
            return;
        };
        let Some(body) = step.body() else {
            if let Step::Confirm { until, .. } = step
                && now >= until
            {
                self.end_job(
                    i,
                    api::Outcome::Failed,
                    "confirm",
                    Some("no heartbeat confirmed the stored values".into()),
                    now,
                    out,
                );
            }
            return;
        };
        let seq = self.send_new(i, body, now, out);
        let t = self.timing.param_timeout_ms.max(1);
        if let Some(job) = self.blimps[i].job.as_mut() {
            job.attempts += 1;
            job.inflight = Some(Inflight {
                seq,
                attempts: 1,
                next_at: now + t,
            });
        }
    }

    fn step_done(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let mut stage_change = None;
        if let Some(job) = self.blimps[i].job.as_mut() {
            let old = job.steps.pop_front();
            job.inflight = None;
            if let (Some(o), Some(n)) = (old, job.steps.front())
                && o.stage() != n.stage()
            {
                stage_change = Some((job.op, n.stage()));
            }
        }
        if let Some((op, st)) = stage_change {
            self.progress(i, op, st, out);
        }
        self.advance_job(i, now, out);
    }

    fn end_job(
        &mut self,
        i: usize,
        outcome: api::Outcome,
        stage: &str,
        reason: Option<String>,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(job) = self.blimps[i].job.take() else {
            return;
        };
        let b = &self.blimps[i];
        let stored_hash = b.hb.map(|h| format!("{:08x}", h.stored_hash));
        if outcome == api::Outcome::Committed {
            let h = b.hb.map(|h| h.stored_hash);
            self.blimps[i].expected_hash = h;
        }
        let b = &self.blimps[i];
        let r = api::BlimpResult {
            blimp: b.label(),
            mac: b.mac.to_string(),
            outcome,
            stage: stage.into(),
            reason: reason.clone(),
            attempts: job.attempts,
            stored_hash: if job.reading { None } else { stored_hash },
            elapsed_ms: now.saturating_sub(job.started),
        };
        let mac = b.mac;
        if let Some(o) = self.ops.get_mut(&job.op) {
            o.results.insert(mac, r);
        }
        if outcome == api::Outcome::Failed || outcome == api::Outcome::NotCommitted {
            self.blimp_event(
                i,
                now,
                "warn",
                "param_failed",
                |label| {
                    format!(
                        "{label}: parameters {stage}: {}",
                        reason.unwrap_or_default()
                    )
                },
                out,
            );
        }
        self.progress(i, job.op, stage, out);
        self.finish_op_if_done(job.op, out);
        self.start_next_job(i, now, out);
    }

    fn finish_op_if_done(&mut self, op: u64, out: &mut Vec<Output>) {
        let done = self
            .ops
            .get(&op)
            .is_some_and(|o| o.results.len() >= o.macs.len());
        if !done {
            return;
        }
        let Some(o) = self.ops.remove(&op) else {
            return;
        };
        let result = match &o.plan {
            ParamPlan::Get { ids } => {
                let mut v = Vec::new();
                for mac in &o.macs {
                    let Some(&i) = self.index.get(mac) else {
                        continue;
                    };
                    let b = &self.blimps[i];
                    let r = o.results.get(mac);
                    let failed = r.is_some_and(|r| r.outcome == api::Outcome::Failed);
                    let entries = ids
                        .iter()
                        .filter_map(|id| mochi_params::def(*id))
                        .map(|d| api::ParamEntry {
                            name: d.name.into(),
                            active: b.active.get(&d.id).map(|v| value_json(*v)),
                            stored: b.stored.get(&d.id).map(|v| value_json(*v)),
                            default: value_json(d.default),
                        })
                        .collect();
                    v.push(api::BlimpParams {
                        blimp: b.label(),
                        entries,
                        error: if failed {
                            r.and_then(|r| r.reason.clone())
                        } else {
                            None
                        },
                    });
                }
                to_json(&v)
            }
            _ => {
                let mut rep = api::PushReport::default();
                for mac in &o.macs {
                    if let Some(r) = o.results.get(mac) {
                        rep.results.push(r.clone());
                    }
                }
                to_json(&rep)
            }
        };
        out.push(Output::Reply { req: o.req, result });
    }

    #[allow(clippy::too_many_arguments)]
    fn on_param_value(
        &mut self,
        i: usize,
        id: u16,
        bank: Bank,
        value: Value,
        result: ParamResult,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(job) = &self.blimps[i].job else {
            return;
        };
        if job.inflight.is_none() {
            return;
        }
        match job.steps.front() {
            Some(Step::Set(sid, want)) if *sid == id && bank == Bank::Active => {
                let want = *want;
                match result {
                    ParamResult::Ok if value == want => self.step_done(i, now, out),
                    ParamResult::Ok | ParamResult::Busy => {} // stale echo or busy: the retry timer resends
                    r => {
                        self.param_refused(i, "set", id, r, now, out);
                    }
                }
            }
            Some(Step::Get(gid, gbank)) if *gid == id && *gbank == bank => {
                let want = match self.ops.get(&job.op).map(|o| &o.plan) {
                    Some(ParamPlan::Set { values, .. }) => {
                        values.iter().find(|(x, _)| *x == id).map(|(_, v)| *v)
                    }
                    _ => None,
                };
                match (result, want) {
                    (ParamResult::Ok, Some(w)) if w == value => self.step_done(i, now, out),
                    (ParamResult::Ok, Some(w)) => {
                        // Read-back disagrees: set it again (one retry path), never accept it.
                        if let Some(job) = self.blimps[i].job.as_mut() {
                            job.steps.push_front(Step::Set(id, w));
                            job.inflight = None;
                        }
                        self.advance_job(i, now, out);
                    }
                    (ParamResult::Ok, None) => self.step_done(i, now, out),
                    (ParamResult::Busy, _) => {}
                    (r, _) => {
                        self.param_refused(i, "verify", id, r, now, out);
                    }
                }
            }
            _ => {}
        }
    }

    /// End blimp `i`'s job: at `stage`, the blimp answered parameter `id` with `r`.
    fn param_refused(
        &mut self,
        i: usize,
        stage: &str,
        id: u16,
        r: ParamResult,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let name = mochi_params::def(id).map(|d| d.name).unwrap_or("?");
        let reason = format!("{name}: {}", param_result_text(r));
        self.end_job(i, api::Outcome::Failed, stage, Some(reason), now, out);
    }

    fn on_commit_result(
        &mut self,
        i: usize,
        result: ParamResult,
        _stored_hash: u32,
        h: &Header,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(job) = &self.blimps[i].job else {
            return;
        };
        if job.inflight.is_none()
            || !matches!(job.steps.front(), Some(Step::Commit) | Some(Step::Revert))
        {
            return;
        }
        let stage = job.steps.front().map(Step::stage).unwrap_or("commit");
        match result {
            ParamResult::Ok => {
                let until = now + self.timing.param_confirm_ms;
                if let Some(job) = self.blimps[i].job.as_mut() {
                    job.steps.pop_front();
                    job.inflight = None;
                    job.steps.push_front(Step::Confirm {
                        epoch: h.epoch,
                        counter: h.counter,
                        until,
                    });
                    let op = job.op;
                    self.progress(i, op, "confirm", out);
                }
                // A heartbeat may already be newer than... no: wait for the next one.
            }
            ParamResult::Busy => {}
            ParamResult::NotSafe => {
                let st = self.blimps[i]
                    .hb
                    .map(|h| api_state(h.state))
                    .unwrap_or_default();
                self.end_job(i, api::Outcome::NotCommitted, stage, Some(format!("not in a safe state ({st}): values are active but not stored; land it and push again")), now, out);
            }
            r => self.end_job(
                i,
                api::Outcome::Failed,
                stage,
                Some(param_result_text(r).into()),
                now,
                out,
            ),
        }
    }

    fn on_param_heartbeat(
        &mut self,
        i: usize,
        hb: &Heartbeat,
        h: &Header,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(job) = &self.blimps[i].job else {
            return;
        };
        if let Some(Step::Confirm { epoch, counter, .. }) = job.steps.front() {
            let newer = (h.epoch, h.counter) > (*epoch, *counter);
            if newer {
                if hb.stored_hash == hb.active_hash {
                    self.blimps[i].expected_hash = Some(hb.stored_hash);
                    self.step_done(i, now, out);
                } else {
                    self.end_job(
                        i,
                        api::Outcome::Failed,
                        "confirm",
                        Some(format!(
                            "stored hash {:08x} differs from active hash {:08x} after the commit",
                            hb.stored_hash, hb.active_hash
                        )),
                        now,
                        out,
                    );
                }
            }
        }
    }

    // ---- time --------------------------------------------------------------------------

    fn on_tick(&mut self, now: Millis, out: &mut Vec<Output>) {
        let t = self.timing.clone();
        for i in 0..self.blimps.len() {
            // Online / offline.
            let heard = self.blimps[i].last_heard;
            let online = heard.is_some_and(|h| now.saturating_sub(h) < t.offline_ms);
            if self.blimps[i].online && !online {
                self.blimps[i].online = false;
                self.blimp_event(
                    i,
                    now,
                    "warn",
                    "left",
                    |l| format!("{l} not heard for {} ms", t.offline_ms),
                    out,
                );
            }
            // Resolve tx ack accounting of old frames.
            {
                let b = &mut self.blimps[i];
                while b
                    .sent
                    .front()
                    .is_some_and(|s| now.saturating_sub(s.at) > 1000)
                {
                    if let Some(s) = b.sent.pop_front() {
                        if s.acked {
                            b.tx_acked += 1
                        } else {
                            b.tx_lost += 1
                        }
                    }
                }
            }
            // Lease renewal.
            let renew = self.blimps[i].lease.as_ref().map(|l| {
                l.last_sent
                    .is_none_or(|s| now.saturating_sub(s) >= t.lease_renew_ms)
            });
            if renew == Some(true) {
                self.renew_lease(i, now, out);
            }
            let take_timeout = self.blimps[i].lease.as_ref().is_some_and(|l| {
                l.take_req.is_some() && now.saturating_sub(l.started) >= t.command_deadline_ms
            });
            if take_timeout && let Some(l) = self.blimps[i].lease.as_mut() {
                let req = l.take_req.take();
                let started = l.started;
                self.reply_take(i, req, false, now - started, out);
            }
            // Command retries.
            let mut k = 0;
            while k < self.blimps[i].cmds.len() {
                let c = &self.blimps[i].cmds[k];
                if now >= c.deadline {
                    let detail = format!("no confirmation after {} attempts", c.attempts);
                    self.finish_cmd(i, k, false, Some(detail), now, out);
                    continue;
                }
                if now >= c.next_at {
                    let (body, seq) = (c.body.clone(), c.seq);
                    self.send_seq(i, body, seq, now, out);
                    let c = &mut self.blimps[i].cmds[k];
                    c.attempts += 1;
                    c.delay = (c.delay * 2).min(t.retry_max_ms.max(1));
                    c.next_at = now + c.delay;
                }
                k += 1;
            }
            // E-stop confirmations with per-blimp backoff.
            if let EstopMark::Pending {
                seq,
                attempts,
                delay,
                next_at,
            } = self.blimps[i].estop.clone()
                && now >= next_at
                && self.estop.is_some()
            {
                self.send_seq(i, Body::EStop(EStopAction::Latch), seq, now, out);
                let d = (delay * 2).min(t.retry_max_ms.max(1));
                self.blimps[i].estop = EstopMark::Pending {
                    seq,
                    attempts: attempts + 1,
                    delay: d,
                    next_at: now + d,
                };
            }
            // Parameter retries.
            let retry = self.blimps[i].job.as_ref().and_then(|j| {
                if let Some(Step::Confirm { until, .. }) = j.steps.front() {
                    return if now >= *until { Some(None) } else { None };
                }
                j.inflight
                    .as_ref()
                    .filter(|f| now >= f.next_at)
                    .map(|f| Some((f.seq, f.attempts)))
            });
            match retry {
                Some(None) => {
                    self.end_job(
                        i,
                        api::Outcome::Failed,
                        "confirm",
                        Some("no heartbeat confirmed the stored hash".into()),
                        now,
                        out,
                    );
                }
                Some(Some((seq, attempts))) => {
                    if attempts >= t.param_attempts {
                        let stage = self.blimps[i]
                            .job
                            .as_ref()
                            .and_then(|j| j.steps.front())
                            .map(Step::stage)
                            .unwrap_or("set");
                        self.end_job(
                            i,
                            api::Outcome::Failed,
                            stage,
                            Some(format!("no answer after {attempts} attempts")),
                            now,
                            out,
                        );
                    } else if let Some(step) = self.blimps[i]
                        .job
                        .as_ref()
                        .and_then(|j| j.steps.front().cloned())
                    {
                        let body = step.body().unwrap_or(Body::Ack);
                        self.send_seq(i, body, seq, now, out);
                        let back = (t.param_timeout_ms.max(1) << attempts.min(3))
                            .min(t.retry_max_ms.max(t.param_timeout_ms));
                        if let Some(job) = self.blimps[i].job.as_mut() {
                            job.attempts += 1;
                            if let Some(f) = job.inflight.as_mut() {
                                f.attempts += 1;
                                f.next_at = now + back;
                            }
                        }
                    }
                }
                None => {}
            }
        }
        if self.estop.is_some() {
            self.estop_progress(now, out);
        }
        if now >= self.next_plan_at {
            self.next_plan_at = now + self.planner.cfg.period_ms.max(1);
            self.plan_airtime(now, out);
        }
    }

    // ---- airtime -----------------------------------------------------------------------

    /// The telemetry rate blimp `i` sends when not throttled: its `telem_hz` parameter when
    /// the station read or set it, else the table default; capped by its link; 0 offline.
    fn nominal_hz(&self, i: usize, caps: &Capabilities) -> f32 {
        if !self.blimps[i].online {
            return 0.0;
        }
        let def = mochi_params::ids::TELEM_HZ;
        let v = match self.blimps[i].active.get(&def.id()) {
            Some(Value::I32(v)) => *v as f32,
            _ => match mochi_params::def(def.id()).map(|d| d.default) {
                Some(Value::I32(v)) => v as f32,
                _ => 10.0,
            },
        };
        caps.max_telemetry_hz.map_or(v, |m| v.min(m)).max(0.0)
    }

    /// Measure every channel, plan it, and tell the blimps whose rate changes.
    fn plan_airtime(&mut self, now: Millis, out: &mut Vec<Output>) {
        let bcast = self.bcast_meter.rate(now);
        let mut chans: BTreeMap<u8, (ChannelLoad, Vec<usize>, f32)> = BTreeMap::new();
        for l in &self.links {
            if let Some(h) = l.hello {
                chans.entry(h.channel).or_insert_with(|| {
                    let load = ChannelLoad {
                        channel: h.channel,
                        blimps: Vec::new(),
                        shared_fps: bcast,
                    };
                    (load, Vec::new(), bcast)
                });
            }
        }
        for i in 0..self.blimps.len() {
            let Some(ch) = self.channel_of(i) else {
                continue;
            };
            let caps = self.caps_of(i);
            let nominal = self.nominal_hz(i, &caps);
            let b = &self.blimps[i];
            let rx = b.rx_meter.rate(now);
            let tx = b.tx_meter.rate(now);
            let telem = b.telem_meter.rate(now);
            let e = chans.entry(ch).or_insert_with(|| {
                let load = ChannelLoad {
                    channel: ch,
                    blimps: Vec::new(),
                    shared_fps: 0.0,
                };
                (load, Vec::new(), 0.0)
            });
            e.0.blimps.push(BlimpLoad {
                nominal_hz: nominal,
                manual: b.lease.is_some(),
                other_fps: (rx - telem).max(0.0) + tx,
            });
            e.1.push(i);
            e.2 += rx + tx;
        }
        let loads: Vec<ChannelLoad> = chans.values().map(|(l, _, _)| l.clone()).collect();
        let plans = self.planner.plan(&loads);
        let cap = self.planner.cfg.capacity_fps.max(1.0);
        let mut views = Vec::with_capacity(plans.len());
        for (plan, (load, idx, used)) in plans.into_iter().zip(chans.into_values()) {
            let link = self
                .links
                .iter()
                .position(|l| l.hello.is_some_and(|h| h.channel == plan.channel))
                .or_else(|| idx.first().and_then(|&i| self.link_of(i)));
            let was = self
                .plans
                .iter()
                .find(|v| v.plan.channel == plan.channel)
                .map(|v| v.plan);
            if plan.throttled
                && was.is_none_or(|w| !w.throttled || w.telemetry_hz != plan.telemetry_hz)
            {
                let lvl = if plan.over_budget { "warn" } else { "info" };
                self.event(
                    now,
                    lvl,
                    None,
                    "airtime_throttle",
                    format!(
                        "channel {}: airtime demand {:.0} % of {cap:.0} frames/s: telemetry lowered to {} Hz{}",
                        plan.channel,
                        100.0 * plan.demand_fps / cap,
                        plan.telemetry_hz,
                        if plan.over_budget {
                            " (the floor; still over budget)"
                        } else {
                            ""
                        }
                    ),
                    out,
                );
            } else if !plan.throttled && was.is_some_and(|w| w.throttled) {
                self.event(
                    now,
                    "info",
                    None,
                    "airtime_restore",
                    format!(
                        "channel {}: airtime demand {:.0} %: telemetry back to full rate",
                        plan.channel,
                        100.0 * plan.demand_fps / cap
                    ),
                    out,
                );
            }
            let steerable = link.and_then(|k| self.links.get(k)).is_some_and(|l| {
                l.caps.transmit && l.caps.telemetry_slots.is_none() && l.state == api::LinkState::Up
            });
            if steerable && !idx.is_empty() {
                // Tell a few blimps per period, round-robin: a burst of unicasts to more
                // blimps than the dongle has peer slots would fall back to broadcast.
                let slots = link
                    .and_then(|k| self.links.get(k))
                    .and_then(|l| l.hello.map(|h| usize::from(h.peer_slots)))
                    .unwrap_or(19);
                let mut budget = slots.saturating_sub(4).max(1);
                let n = idx.len();
                let start = self.steer_rot % n;
                for j in 0..n {
                    if budget == 0 {
                        break;
                    }
                    let k = (start + j) % n;
                    if self.steer_telemetry(idx[k], &plan, &load.blimps[k], now, out) {
                        budget -= 1;
                    }
                }
            }
            views.push(AirPlanView {
                plan,
                link,
                blimps: idx.len() as u32,
                used_fps: used + load.shared_fps,
            });
        }
        self.plans = views;
        self.steer_rot = self.steer_rot.wrapping_add(7);
    }

    /// Command blimp `i`'s telemetry rate when the plan changes it (and again when the blimp
    /// plainly did not follow: a reboot or a parameter change resets its rate).
    fn steer_telemetry(
        &mut self,
        i: usize,
        plan: &ChannelPlan,
        load: &BlimpLoad,
        now: Millis,
        out: &mut Vec<Output>,
    ) -> bool {
        let b = &self.blimps[i];
        if !b.online || b.hb.is_none() {
            return false;
        }
        let nominal = load.nominal_hz.round().clamp(0.0, 255.0) as u8;
        let want = plan.rate_for(load).round().clamp(0.0, 255.0) as u8;
        let target = (plan.throttled && want < nominal).then_some(want);
        let send = match (target, b.telem_cmd) {
            (Some(w), Some(c)) if c == w => {
                // Following? Measured well above the plan long after the command: resend.
                now.saturating_sub(b.telem_cmd_at) > 4000
                    && b.telem_meter.rate(now) > f32::from(w) + 2.0
            }
            (Some(_), _) => true,
            (None, Some(_)) => true,
            (None, None) => false,
        };
        if !send {
            return false;
        }
        let hz = target.unwrap_or(nominal);
        self.blimps[i].telem_cmd = target;
        self.blimps[i].telem_cmd_at = now;
        self.start_one(i, None, Body::TelemetryRate { hz }, Expect::Acked, now, out);
        true
    }

    /// The airtime budget per channel, as last planned.
    pub fn airtime(&self) -> Vec<api::ChannelAirtime> {
        let cap = self.planner.cfg.capacity_fps;
        self.plans
            .iter()
            .map(|v| api::ChannelAirtime {
                channel: v.plan.channel,
                link: v.link,
                blimps: v.blimps,
                capacity_fps: cap,
                used_fps: v.used_fps,
                share: if cap > 0.0 { v.used_fps / cap } else { 0.0 },
                telemetry_hz: v.plan.telemetry_hz,
                throttled: v.plan.throttled,
            })
            .collect()
    }

    // ---- views -------------------------------------------------------------------------

    /// The swarm as the API shows it (`now`: the caller's clock, as for [`Self::handle`]).
    pub fn snapshot(&self, now: Millis) -> api::SwarmSnapshot {
        self.snapshot_at(self.replay_now(now))
    }

    fn snapshot_at(&self, now: Millis) -> api::SwarmSnapshot {
        let mut blimps = Vec::with_capacity(self.blimps.len());
        for b in &self.blimps {
            blimps.push(self.blimp_view(b, now));
        }
        api::SwarmSnapshot {
            t_ms: now,
            wall_ms: 0,
            links: self
                .links
                .iter()
                .map(|l| api::LinkStatus {
                    name: l.name.clone(),
                    state: l.state,
                    error: l.error.clone(),
                    dongle_mac: l.hello.map(|h| h.mac.to_string()),
                    channel: l.hello.map(|h| h.channel),
                    firmware: l.hello.map(|h| {
                        format!("{}.{}.{}", h.fw_version.0, h.fw_version.1, h.fw_version.2)
                    }),
                    connects: l.connects,
                    capabilities: l.caps,
                    rejects: l.rejects,
                    rejects_by_id: l.rejects_by_id.clone(),
                })
                .collect(),
            blimps,
            drops: api::Drops {
                link_rx: self.drops.link_rx,
                link_tx: self.drops.link_tx,
                api: self.drops.api,
                auth_failed: self.auth_failed,
                bad_frames: self.bad_frames,
                dongle_queue: self.links.iter().map(|l| l.queue_drops).sum(),
            },
            estop_latched: self.estop_latched,
            airtime: self.airtime(),
            replay: self.replay.as_ref().map(|r| api::ReplayStatus {
                position_ms: now,
                ..r.status.clone()
            }),
            ..Default::default()
        }
    }

    fn blimp_view(&self, b: &Blimp, now: Millis) -> api::BlimpView {
        let schema = mochi_params::schema_hash();
        let tx_total = b.tx_acked + b.tx_lost;
        api::BlimpView {
            mac: b.mac.to_string(),
            name: b.name.clone(),
            id: b.id,
            channel: b.channel,
            link_index: self.index.get(&b.mac).and_then(|&i| self.link_of(i)),
            known: b.name.is_some(),
            online: b.online,
            mode: b.hb.map(|h| api_mode(h.mode)),
            state: b.hb.map(|h| api_state(h.state)),
            proto: b.proto_major.map(u16::from),
            proto_mismatch: b.proto_major.is_some_and(|p| p != PROTO_MAJOR),
            battery_v: b
                .hb
                .map(|h| f32::from(h.battery_mv) / 1000.0)
                .or(b.battery_v),
            telemetry: b.telemetry.map(|(t, at)| api::TelemetryView {
                t_ms: t.t_ms,
                rx_ms: at,
                height: t.height,
                vz: t.vz,
                yaw: t.yaw,
                yaw_rate: t.yaw_rate,
                height_sp: t.height_sp,
                yaw_sp: t.yaw_sp,
                forward: t.fx_sp,
                actuators: vec![t.motors[0], t.motors[1], t.servos[0], t.servos[1]],
                extra: Default::default(),
            }),
            camera: b.camera.as_ref().map(|(g, at)| {
                let mut cells = Vec::new();
                for r in 0..g.rows {
                    for c in 0..g.cols {
                        if g.get(r, c) {
                            cells.push([r, c]);
                        }
                    }
                }
                let det = b.telemetry.and_then(|(t, _)| {
                    use mochi_proto::DetectionKind as K;
                    match (t.balloon.kind, t.goal.kind) {
                        (K::Balloon, _) => Some("balloon".to_string()),
                        (_, K::GoalYellow) => Some("goal_yellow".to_string()),
                        (_, K::GoalOrange) => Some("goal_orange".to_string()),
                        _ => None,
                    }
                });
                api::CameraView {
                    rx_ms: *at,
                    rows: g.rows,
                    cols: g.cols,
                    cells,
                    centre: g.centre.map(|(r, c)| [f32::from(r), f32::from(c)]),
                    detection: det,
                }
            }),
            link: api::LinkHealth {
                rx_loss: b.rx.loss(),
                tx_loss: if b.acks_seen && tx_total > 0 {
                    b.tx_lost as f32 / tx_total as f32
                } else {
                    0.0
                },
                rx_total: api::LossCounts {
                    lost: b.rx.lost,
                    expected: b.rx.received + b.rx.lost,
                },
                tx_total: api::LossCounts {
                    lost: b.tx_lost,
                    expected: tx_total,
                },
                window_s: 0.0,
                rx_window: api::LossCounts::default(),
                tx_window: api::LossCounts::default(),
                rssi: b.rssi,
                mac_fail: b.mac_fail,
                rx_frames: b.rx.received,
                tx_frames: b.tx_frames,
                age_ms: b.last_heard.map(|h| now.saturating_sub(h)),
                duplicates: b.rx.dups,
                rejects: b.rejects,
            },
            params: api::ParamState {
                schema_hash: b.hb.map(|h| format!("{:08x}", h.schema_hash)),
                active_hash: b.hb.map(|h| format!("{:08x}", h.active_hash)),
                stored_hash: b.hb.map(|h| format!("{:08x}", h.stored_hash)),
                expected_hash: b.expected_hash.map(|h| format!("{h:08x}")),
                schema_drift: b.hb.is_some_and(|h| h.schema_hash != schema),
                uncommitted: b.hb.is_some_and(|h| h.stored_hash != h.active_hash),
                drift: match (b.hb, b.expected_hash) {
                    (Some(h), Some(e)) => h.active_hash != e,
                    _ => false,
                },
            },
            lease: b.lease.as_ref().map(|l| api::LeaseView {
                holder: l.holder.clone(),
                input_age_ms: now.saturating_sub(l.last_input),
                confirmed: l.confirmed,
            }),
            estop: match b.estop {
                EstopMark::None => api::EstopState::None,
                EstopMark::Pending { .. } => api::EstopState::Pending,
                EstopMark::Confirmed => api::EstopState::Confirmed,
                EstopMark::Unreachable => api::EstopState::Unreachable,
                EstopMark::Unconfirmable => api::EstopState::Sent,
            },
        }
    }

    /// The MAC of every blimp with a lease held by `client`.
    pub fn leases_of(&self, client: ClientId) -> Vec<Mac> {
        self.blimps
            .iter()
            .filter(|b| b.lease.as_ref().is_some_and(|l| l.client == client))
            .map(|b| b.mac)
            .collect()
    }
}

// ---- replay (helper "replay"): the recording's clock, and the reset of a seek ---------------

/// The clock of a replay: its last status, when it came, and the latest time handed out.
#[derive(Debug, Clone)]
struct ReplayClock {
    status: api::ReplayStatus,
    /// The caller's time when `status` came.
    at: Millis,
    /// Time never goes back between two resets.
    floor: Millis,
}

impl SwarmState {
    /// Takes a replay driver's clock and resets into account; returns the time this input
    /// runs at: the caller's `now` on a live link, the recording's time (ms since its start)
    /// on a replay.
    fn replay_input(&mut self, input: &Input, now: Millis) -> Millis {
        if let Input::Link(ev) | Input::LinkAt(_, ev) = input {
            match ev {
                Inbound::Replay(status) => {
                    let floor = self.replay.as_ref().map_or(0, |r| r.floor);
                    self.replay = Some(ReplayClock {
                        status: status.clone(),
                        at: now,
                        floor,
                    });
                }
                Inbound::Reset => self.replay_reset(),
                _ => {}
            }
        }
        let v = self.replay_now(now);
        if let Some(r) = self.replay.as_mut() {
            r.floor = v;
        }
        v
    }

    /// The replay's time at the caller's `now` (the caller's `now` on a live link).
    fn replay_now(&self, now: Millis) -> Millis {
        let Some(r) = &self.replay else { return now };
        let s = &r.status;
        if s.paused || s.ended {
            // Exactly where the driver stands (it may be a few ms behind our estimate).
            return s.position_ms;
        }
        let run = now.saturating_sub(r.at) as f64 * f64::from(s.speed);
        let v = s.position_ms.saturating_add(run as u64);
        v.min(s.duration_ms.max(s.position_ms)).max(r.floor)
    }

    /// A seek: forget what the frames told (telemetry, series, heartbeats, link health,
    /// events, counters); keep the roster and the links. Blimps outside the roster go until
    /// they are heard again.
    fn replay_reset(&mut self) {
        let roster = self.roster.clone();
        self.blimps.clear();
        self.index.clear();
        for m in roster.members.iter() {
            self.insert_blimp(m.mac, Some(m));
        }
        self.events.clear();
        self.auth_failed = 0;
        self.bad_frames = 0;
        if let Some(r) = self.replay.as_mut() {
            // Until the driver's next status: time stands at 0.
            r.status.position_ms = 0;
            r.status.paused = true;
            r.floor = 0;
        }
    }
}

#[cfg(test)]
mod tests;
