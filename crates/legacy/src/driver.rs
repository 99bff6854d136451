//! [`LegacyLink`]: mochi-station's [`Link`] over the original transceiver protocol.
//!
//! The logic is the sans-IO [`LegacyCore`] (`connect`, `outbound`, `bytes`, `tick`, each with
//! the time; `next_write` hands out the frames due, paced); [`LegacyLink`] is the thin async
//! shell over any byte stream (a serial port at 115200 baud, or an in-memory duplex to
//! [`crate::fake`]).
//!
//! What it does:
//! - at every (re)connection, and when the transceiver prints its boot banner (it rebooted
//!   and lost its peers), it sets every roster blimp up as the original ground station did:
//!   `A` + `G` + `C(0, …, [11]=1)`;
//! - mochi messages become the original's frames: `Control` (Manual) → mode 1 with height
//!   and yaw increments from the last telemetry; `SetMode`/`Stop` → the canned sequences;
//!   `ParamSet` → a `D` frame (key and type from `config/legacy.toml`), then a reload packet
//!   `[11]=1` shortly after the last one; `ParamCommit` → a reload (the original writes flash
//!   on receipt); e-stop → a broadcast stop (not latched, not confirmed);
//! - it polls `I` at ≤ 3 Hz and maps new samples (identical 24 bytes = the stale slot, not a
//!   new sample) into `Telemetry` of the one blimp whose feedback `[6]` is on (the focus:
//!   the blimp last driven in Manual, else the first roster blimp) — the transceiver keeps
//!   one slot and ignores the sender;
//! - what the original cannot do is refused with a reason, as a warning [`Inbound::Log`]:
//!   `Land`, service other than ESC calibration, parameter read-back (`ParamGet`),
//!   `ParamRevert`, `ParamTable`, parameters without an original key. The station already
//!   refuses read-back and revert itself from [`legacy_capabilities`] (no `read_back`), and
//!   answers commands at once as unconfirmed (no `confirmations`), so these rarely come;
//! - each telemetry sample also reports the blimp's battery voltage ([`Inbound::Battery`]:
//!   the original sends it in its telemetry, mochi in its heartbeats).

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Duration;

use mochi_link::driver::{BoxFuture, Capabilities, Inbound, Link, LinkIo, Outbound, RadioRx};
use mochi_proto::detection::{Detection, DetectionKind};
use mochi_proto::ids::{Mac, RadioId, STATION_ID, SwarmId};
use mochi_proto::radio::{
    Body, EStopAction, Header, ManualInputs, Mode, ServiceRequest, Telemetry,
};
use mochi_proto::serial::{Dest, Hello, LogLevel};
use std::sync::atomic::Ordering;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::time::Instant;

use crate::codec::{Frame, LegacyTelemetry};
use crate::control::{ControlVector, LegacyMode, ManualMapper, mode_sequence, setup, steady_code};
use crate::params::LegacyConfig;
use crate::parser::{ParserInput, Reply, ReplyParser, TextLine};

/// Unicast peers the transceiver can hold (ESP-IDF's 20, one taken by broadcast).
pub const MAX_BLIMPS: usize = 19;
/// Consecutive `I` timeouts after which the link is reported down.
pub const DOWN_AFTER_TIMEOUTS: u32 = 4;

/// Highest telemetry rate of the legacy link: the station polls `I` at most 3 times a second.
pub const MAX_TELEMETRY_HZ: f32 = 3.0;

/// What the legacy link can do: transmit, nothing else (no lease, no confirmations, no
/// read-back, no commit step, no authentication), and telemetry of one blimp at a time (the
/// transceiver keeps one slot) at ≤ 3 Hz.
pub fn legacy_capabilities() -> Capabilities {
    Capabilities {
        transmit: true,
        leases: false,
        confirmations: false,
        read_back: false,
        commit: false,
        seek: false,
        authenticated: false,
        max_telemetry_hz: Some(MAX_TELEMETRY_HZ),
        telemetry_slots: Some(1),
    }
}

/// A roster blimp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LegacyBlimp {
    /// Its ESP-NOW MAC.
    pub mac: Mac,
    /// Its mochi radio id (used in the headers handed to the swarm state).
    pub id: RadioId,
}

/// The roster's blimps, in roster order.
pub fn blimps_from_roster(roster: &mochi_link::roster::Roster) -> Vec<LegacyBlimp> {
    roster
        .members
        .iter()
        .map(|m| LegacyBlimp {
            mac: m.mac,
            id: m.id,
        })
        .collect()
}

#[derive(Debug, Clone)]
struct BlimpState {
    mac: Mac,
    id: RadioId,
    mode: Mode,
    manual: Option<ManualInputs>,
    last: Option<LegacyTelemetry>,
    seq: u16,
    reload_at: Option<u64>,
}

#[derive(Debug, Clone)]
struct Queued {
    at: u64,
    order: u64,
    frame: Frame,
    manual_of: Option<Mac>,
}

/// The sans-IO driver core (see the module docs). Time is milliseconds, any origin.
#[derive(Debug)]
pub struct LegacyCore {
    link: usize,
    swarm: SwarmId,
    cfg: LegacyConfig,
    mapper: ManualMapper,
    blimps: Vec<BlimpState>,
    focus: Option<usize>,
    queue: Vec<Queued>,
    order: u64,
    gap_until: u64,
    last_write: u64,
    parser: ReplyParser,
    next_poll: u64,
    last_raw: Option<[u8; 24]>,
    up: bool,
    timeouts: u32,
    transceiver: Option<Mac>,
    inbound: Vec<Inbound>,
    refused: HashMap<(u8, Mac), u64>,
    name: String,
    counter: u32,
}

impl LegacyCore {
    /// A core for `blimps` (at most [`MAX_BLIMPS`]; extra ones are reported and skipped).
    pub fn new(
        name: String,
        link: usize,
        swarm: SwarmId,
        blimps: &[LegacyBlimp],
        cfg: LegacyConfig,
    ) -> Self {
        let mapper = ManualMapper::new(cfg.link.manual);
        let parser = ReplyParser::new(cfg.link.reply_timeout_ms);
        let mut core = Self {
            link,
            swarm,
            mapper,
            blimps: Vec::new(),
            focus: None,
            queue: Vec::new(),
            order: 0,
            gap_until: 0,
            last_write: 0,
            parser,
            next_poll: 0,
            last_raw: None,
            up: false,
            timeouts: 0,
            transceiver: None,
            inbound: Vec::new(),
            refused: HashMap::new(),
            name,
            counter: 0,
            cfg,
        };
        for b in blimps {
            if core.blimps.iter().any(|x| x.mac == b.mac) {
                continue;
            }
            if core.blimps.len() >= MAX_BLIMPS {
                core.log(
                    LogLevel::Error,
                    format!(
                        "legacy: {} not added: the original transceiver holds at most {MAX_BLIMPS} peers",
                        b.mac
                    ),
                );
                continue;
            }
            core.blimps.push(BlimpState {
                mac: b.mac,
                id: b.id,
                mode: Mode::Stop,
                manual: None,
                last: None,
                seq: 0,
                reload_at: None,
            });
        }
        core.focus = (!core.blimps.is_empty()).then_some(0);
        core
    }

    /// The MAC whose telemetry the transceiver's slot holds (feedback on).
    pub fn focus(&self) -> Option<Mac> {
        self.focus.map(|i| self.blimps[i].mac)
    }

    /// The transceiver's own MAC, once its boot banner was seen.
    pub fn transceiver_mac(&self) -> Option<Mac> {
        self.transceiver
    }

    fn log(&mut self, level: LogLevel, text: String) {
        self.inbound.push(Inbound::Log {
            link: self.link,
            level,
            text,
        });
    }

    fn refuse(&mut self, kind: u8, mac: Mac, now: u64, why: String) {
        // The station retries unanswered requests: say it once per 5 s per blimp and kind.
        let last = self.refused.get(&(kind, mac)).copied();
        if last.is_some_and(|t| now < t + 5000) {
            return;
        }
        self.refused.insert((kind, mac), now);
        self.log(LogLevel::Warn, format!("legacy: refused for {mac}: {why}"));
    }

    fn push(&mut self, at: u64, frame: Frame, manual_of: Option<Mac>) {
        if let Some(m) = manual_of {
            self.queue.retain(|q| q.manual_of != Some(m));
        }
        self.order += 1;
        self.queue.push(Queued {
            at,
            order: self.order,
            frame,
            manual_of,
        });
    }

    fn push_seq(&mut self, now: u64, seq: Vec<(u64, Frame)>) {
        for (d, f) in seq {
            self.push(now + d, f, None);
        }
    }

    /// The byte stream was (re)opened: set every blimp up again.
    pub fn connect(&mut self, now: u64) {
        self.parser = ReplyParser::new(self.cfg.link.reply_timeout_ms);
        self.queue.clear();
        self.gap_until = now;
        self.next_poll = now;
        self.up = false;
        self.timeouts = 0;
        self.setup_all(now);
    }

    fn setup_all(&mut self, now: u64) {
        for i in 0..self.blimps.len() {
            let mac = self.blimps[i].mac;
            let mut s = setup(mac);
            if self.focus == Some(i)
                && let Some((_, Frame::Control(_, v))) = s.last_mut()
            {
                v[crate::control::idx::FEEDBACK] = 1.0;
            }
            self.blimps[i].mode = Mode::Stop;
            self.blimps[i].manual = None;
            self.push_seq(now, s);
        }
    }

    fn index(&self, mac: Mac) -> Option<usize> {
        self.blimps.iter().position(|b| b.mac == mac)
    }

    fn steady(&self, i: usize) -> ControlVector {
        let b = &self.blimps[i];
        ControlVector::mode(steady_code(b.mode)).feedback(self.focus == Some(i))
    }

    fn set_focus(&mut self, i: usize, now: u64) {
        if self.focus == Some(i) {
            return;
        }
        let old = self.focus.replace(i);
        if let Some(o) = old {
            let v = self.steady(o).to(self.blimps[o].mac);
            self.push(now, v, None);
        }
        // The slot still holds the previous blimp's sample: `last_raw` makes it stale.
    }

    /// One message from the swarm state.
    pub fn outbound(&mut self, msg: Outbound, now: u64) {
        let tx = match msg {
            Outbound::Radio(tx) => tx,
            // Every roster blimp is a peer already; the original has no peer cache to pin.
            Outbound::Pin(_) | Outbound::Unpin(_) => return,
        };
        let mac = match tx.dest {
            Dest::Unicast(m) => m,
            Dest::Broadcast => Mac::BROADCAST,
        };
        let kind = tx.body.kind() as u8;
        let idx = self.index(mac);
        if idx.is_none() && mac != Mac::BROADCAST {
            self.refuse(
                kind,
                mac,
                now,
                "not in the legacy roster (no peer was added)".into(),
            );
            return;
        }
        let fb = idx.is_some_and(|i| self.focus == Some(i));
        match tx.body {
            Body::Control(c) => {
                let Some(i) = idx else {
                    self.refuse(kind, mac, now, "Manual control cannot be broadcast".into());
                    return;
                };
                match c.mode {
                    None | Some(Mode::Manual) => {
                        self.set_focus(i, now);
                        let b = &mut self.blimps[i];
                        b.mode = Mode::Manual;
                        b.manual = Some(c.manual);
                        let last = b.last.map(|t| (t.height, t.yaw));
                        let v = self.mapper.vector(&c.manual, last, true).to(mac);
                        self.push(now, v, Some(mac));
                    }
                    Some(m) => self.set_mode(idx, mac, m, fb, now),
                }
            }
            Body::SetMode(m) => self.set_mode(idx, mac, m, fb, now),
            Body::Stop => self.set_mode(idx, mac, Mode::Stop, fb, now),
            Body::EStop(EStopAction::Latch) => {
                // Best effort: stop every blimp now, ahead of everything queued.
                self.queue.retain(|q| q.manual_of.is_none());
                for b in &mut self.blimps {
                    b.mode = Mode::Stop;
                    b.manual = None;
                }
                let v = ControlVector::mode(LegacyMode::Stop).to(Mac::BROADCAST);
                self.order += 1;
                self.queue.push(Queued {
                    at: 0,
                    order: 0,
                    frame: v,
                    manual_of: None,
                });
                self.log(
                    LogLevel::Warn,
                    "legacy: e-stop sent as a broadcast stop (mode 0); the original cannot latch \
                     it or confirm it, and a blimp that misses the packet keeps flying"
                        .into(),
                );
            }
            Body::EStop(EStopAction::Release) => {}
            Body::Land(_) => self.refuse(
                kind,
                mac,
                now,
                "the original firmware has no Land mode (use stop)".into(),
            ),
            Body::Service(ServiceRequest::CalibrateEsc) => {
                let Some(i) = idx else { return };
                // sendCalibrate: (5, …) + bool pref calibrate = true.
                let v = ControlVector::mode(LegacyMode::Select).feedback(fb).to(mac);
                self.push(now, v, None);
                match self.cfg.params.frame(
                    mac,
                    mochi_params::ids::ESC_CALIBRATE.id(),
                    mochi_params::Value::Bool(true),
                ) {
                    Ok(f) => self.push(now, f, None),
                    Err(e) => self.refuse(kind, mac, now, e.to_string()),
                }
                self.blimps[i].mode = Mode::Manual;
            }
            Body::Service(_) => self.refuse(
                kind,
                mac,
                now,
                "the original firmware has no actuator test service".into(),
            ),
            Body::ParamSet { id, value } => match self.cfg.params.frame(mac, id, value) {
                Ok(f) => {
                    self.push(now, f, None);
                    match idx {
                        Some(i) => {
                            self.blimps[i].reload_at = Some(now + self.cfg.link.reload_after_ms)
                        }
                        None => {
                            for b in &mut self.blimps {
                                b.reload_at = Some(now + self.cfg.link.reload_after_ms);
                            }
                        }
                    }
                }
                Err(e) => self.refuse(kind, mac, now, e.to_string()),
            },
            Body::ParamCommit => {
                // The original writes flash as each preference arrives; reload to apply.
                for (i, b) in self.blimps.iter_mut().enumerate() {
                    if idx.is_none() || idx == Some(i) {
                        b.reload_at = Some(now);
                    }
                }
            }
            Body::ParamGet { .. } => self.refuse(
                kind,
                mac,
                now,
                "the original firmware cannot read parameters back; values were sent unverified"
                    .into(),
            ),
            Body::ParamRevert => self.refuse(
                kind,
                mac,
                now,
                "the original firmware cannot revert parameters".into(),
            ),
            Body::ParamTable { .. } => self.refuse(
                kind,
                mac,
                now,
                "the original firmware cannot list its parameters".into(),
            ),
            Body::TelemetryRate { hz } => {
                if let Some(i) = idx
                    && hz > 0
                {
                    self.set_focus(i, now);
                    let v = self.steady(i).to(mac);
                    self.push(now, v, None);
                }
            }
            // Blimp → station kinds and bare acks: nothing to send.
            _ => {}
        }
    }

    fn set_mode(&mut self, idx: Option<usize>, mac: Mac, m: Mode, fb: bool, now: u64) {
        let Some(seq) = mode_sequence(mac, m, fb) else {
            self.refuse(
                mochi_proto::radio::Kind::SetMode as u8,
                mac,
                now,
                format!("the original firmware has no {m:?} mode"),
            );
            return;
        };
        self.queue.retain(|q| q.manual_of != Some(mac));
        match idx {
            Some(i) => {
                self.blimps[i].mode = m;
                self.blimps[i].manual = None;
            }
            None => {
                for b in &mut self.blimps {
                    b.mode = m;
                    b.manual = None;
                }
            }
        }
        self.push_seq(now, seq);
    }

    /// Bytes from the transceiver.
    pub fn bytes(&mut self, b: &[u8], now: u64) {
        let replies = self.parser.handle(ParserInput::Bytes(b), now);
        self.on_replies(replies, now);
    }

    fn came_up(&mut self) {
        self.timeouts = 0;
        if self.up {
            return;
        }
        self.up = true;
        let hello = Hello {
            proto_major: mochi_proto::PROTO_MAJOR,
            proto_minor: mochi_proto::PROTO_MINOR,
            fw_version: (0, 0, 0),
            mac: self.transceiver.unwrap_or_default(),
            channel: 0,
            peer_slots: MAX_BLIMPS as u8,
        };
        self.inbound.push(Inbound::Up {
            link: self.link,
            hello,
            name: self.name.clone(),
        });
    }

    fn on_replies(&mut self, replies: Vec<Reply>, now: u64) {
        for r in replies {
            match r {
                Reply::Line(TextLine::Mac(m)) => self.transceiver = Some(m),
                Reply::Line(TextLine::DoNotUse(m)) => {
                    if m.is_some() {
                        self.transceiver = m;
                    }
                    // Boot banner: the transceiver (re)started and lost its peers.
                    self.log(
                        LogLevel::Info,
                        "legacy: transceiver booted; adding the roster's peers".into(),
                    );
                    self.queue.clear();
                    self.setup_all(now);
                    self.came_up();
                }
                Reply::Line(TextLine::FailedToAddPeer) => {
                    // Also printed when the peer already exists (after a station restart).
                    self.came_up();
                }
                Reply::Line(TextLine::SentControls) | Reply::Line(TextLine::AddedPeer) => {
                    self.came_up()
                }
                Reply::Line(TextLine::Other(s)) => {
                    self.log(LogLevel::Debug, format!("legacy transceiver: {s}"));
                }
                Reply::NoData => self.came_up(),
                Reply::Telemetry(t, raw) => {
                    self.came_up();
                    if self.last_raw == Some(raw) {
                        continue; // the slot was not rewritten: not a new sample
                    }
                    self.last_raw = Some(raw);
                    self.on_sample(t, now);
                }
                Reply::Timeout => {
                    self.timeouts += 1;
                    if self.up && self.timeouts >= DOWN_AFTER_TIMEOUTS {
                        self.up = false;
                        self.inbound.push(Inbound::Down {
                            link: self.link,
                            reason: format!(
                                "the legacy transceiver did not answer {DOWN_AFTER_TIMEOUTS} telemetry requests"
                            ),
                        });
                    }
                }
                Reply::Garbage(n) => self.inbound.push(Inbound::BadFrames { count: n as u32 }),
            }
        }
    }

    fn on_sample(&mut self, t: LegacyTelemetry, now: u64) {
        let Some(i) = self.focus else { return };
        let deg = self.cfg.link.manual.yaw_in_degrees;
        self.counter = self.counter.wrapping_add(1);
        let b = &mut self.blimps[i];
        b.last = Some(t);
        b.seq = b.seq.wrapping_add(1);
        let yaw = if deg { t.yaw.to_radians() } else { t.yaw };
        let (h_sp, y_sp, fx) = match b.manual {
            Some(m) => (m.height_sp, m.yaw_sp, m.fx),
            None => (t.height, yaw, 0.0),
        };
        let det = if t.nicla_w > 0.0 {
            Detection {
                kind: DetectionKind::Balloon,
                cx: t.nicla_x,
                cy: t.nicla_y,
                w: t.nicla_w,
                h: t.nicla_w,
                confidence: 1.0,
            }
        } else {
            Detection::default()
        };
        let tel = Telemetry {
            t_ms: now as u32,
            height: t.height,
            vz: 0.0,
            roll: 0.0,
            pitch: 0.0,
            yaw,
            yaw_rate: 0.0,
            height_sp: h_sp,
            yaw_sp: y_sp,
            fx_sp: fx,
            motors: [0.0; 2],
            servos: [0.0; 2],
            balloon: det,
            goal: Detection::default(),
            overruns: 0,
        };
        let mut header = Header::new(self.swarm, b.id, STATION_ID, 0, self.counter);
        header.kind = mochi_proto::radio::Kind::Telemetry as u8;
        header.seq = b.seq;
        let mac = b.mac;
        self.inbound.push(Inbound::Radio(RadioRx {
            mac,
            rssi: 0,
            header,
            body: Body::Telemetry(tel),
        }));
        // The original's telemetry carries the battery voltage (mochi's is in heartbeats).
        if t.battery.is_finite() && t.battery > 0.0 {
            self.inbound.push(Inbound::Battery {
                mac,
                volts: t.battery,
            });
        }
    }

    /// Time passed: telemetry polls, reloads, reply timeouts.
    pub fn tick(&mut self, now: u64) {
        let replies = self.parser.handle(ParserInput::Tick, now);
        self.on_replies(replies, now);
        for i in 0..self.blimps.len() {
            if self.blimps[i].reload_at.is_some_and(|t| now >= t) {
                self.blimps[i].reload_at = None;
                let v = self.steady(i).reload().to(self.blimps[i].mac);
                self.push(now, v, None);
            }
        }
        if now >= self.next_poll && self.parser.pending() == 0 {
            let period = (1000.0 / self.cfg.link.telemetry_hz.clamp(0.01, MAX_TELEMETRY_HZ)) as u64;
            self.next_poll = now + period;
            if !self
                .queue
                .iter()
                .any(|q| q.frame == Frame::TelemetryRequest)
            {
                self.push(now, Frame::TelemetryRequest, None);
            }
        }
    }

    /// The next frame due at `now`, if the line is free (pacing: a quiet gap after each
    /// frame, longer after `D`). The parser is told about every frame written.
    pub fn next_write(&mut self, now: u64) -> Option<Vec<u8>> {
        if now < self.gap_until {
            return None;
        }
        let k = self
            .queue
            .iter()
            .enumerate()
            .filter(|(_, q)| q.at <= now)
            .min_by_key(|(_, q)| (q.at.min(now), q.order))
            .map(|(k, _)| k)?;
        if self.queue[k].frame.needs_gap() && now < self.last_write + self.cfg.link.pref_gap_ms {
            // A `D` goes alone in its USB transfer: quiet before it as well as after.
            return None;
        }
        let q = self.queue.remove(k);
        self.last_write = now;
        let gap = if q.frame.needs_gap() {
            self.cfg.link.pref_gap_ms
        } else {
            self.cfg.link.frame_gap_ms
        };
        self.gap_until = now + gap;
        let replies = self.parser.handle(ParserInput::Sent(&q.frame), now);
        self.on_replies(replies, now);
        Some(q.frame.encode())
    }

    /// When something next needs doing (a write, a poll, a reload, a timeout).
    pub fn next_deadline(&self) -> u64 {
        let mut t = self.next_poll;
        let pref_ready = self.last_write + self.cfg.link.pref_gap_ms;
        let ready = |q: &Queued| {
            let t = q.at.max(self.gap_until);
            if q.frame.needs_gap() {
                t.max(pref_ready)
            } else {
                t
            }
        };
        if let Some(q) = self.queue.iter().map(ready).min() {
            t = t.min(q);
        }
        for b in &self.blimps {
            if let Some(r) = b.reload_at {
                t = t.min(r);
            }
        }
        match self.parser.next_deadline() {
            Some(d) => t.min(d),
            None => t,
        }
    }

    /// Messages for the swarm state, oldest first.
    pub fn drain_inbound(&mut self) -> Vec<Inbound> {
        std::mem::take(&mut self.inbound)
    }
}

/// A byte stream to a transceiver.
pub trait ByteStream: AsyncRead + AsyncWrite + Unpin + Send {}
impl<T: AsyncRead + AsyncWrite + Unpin + Send> ByteStream for T {}

/// Opens (or re-opens) the byte stream.
pub type ConnectFn =
    Box<dyn FnMut() -> BoxFuture<'static, std::io::Result<Box<dyn ByteStream>>> + Send>;

/// Settings of [`LegacyLink`].
#[derive(Debug, Clone)]
pub struct LegacyOptions {
    /// `config/legacy.toml`.
    pub config: LegacyConfig,
    /// Swarm id used in the headers handed to the swarm state.
    pub swarm: SwarmId,
    /// Delay before reopening a lost stream.
    pub reconnect: Duration,
}

impl LegacyOptions {
    /// Options from `config/legacy.toml` (or the built-in defaults when `path` is `None`)
    /// for swarm `swarm`.
    pub fn load(
        path: Option<&std::path::Path>,
        swarm: SwarmId,
    ) -> Result<Self, crate::params::ParamMapError> {
        let config = match path {
            Some(p) => LegacyConfig::load(p)?,
            None => LegacyConfig::default(),
        };
        Ok(Self {
            config,
            swarm,
            ..Self::default()
        })
    }
}

impl Default for LegacyOptions {
    fn default() -> Self {
        Self {
            config: LegacyConfig::default(),
            swarm: 0,
            reconnect: Duration::from_millis(1000),
        }
    }
}

/// The legacy link driver (see the module docs).
pub struct LegacyLink {
    name: String,
    connect: ConnectFn,
    blimps: Vec<LegacyBlimp>,
    opts: LegacyOptions,
}

impl LegacyLink {
    /// A driver over streams produced by `connect` (called again after every loss).
    pub fn new(
        name: String,
        connect: ConnectFn,
        blimps: Vec<LegacyBlimp>,
        opts: LegacyOptions,
    ) -> Self {
        Self {
            name,
            connect,
            blimps,
            opts,
        }
    }

    /// A driver on a serial port (8N1, no flow control, baud from the config: 115200).
    pub fn serial(path: PathBuf, blimps: Vec<LegacyBlimp>, opts: LegacyOptions) -> Self {
        let name = format!("legacy:{} (one telemetry slot, ≤ 3 Hz)", path.display());
        let baud = opts.config.link.baud;
        let connect: ConnectFn = Box::new(move || {
            let p = path.to_string_lossy().into_owned();
            Box::pin(async move {
                let b = tokio_serial::new(p, baud)
                    .data_bits(tokio_serial::DataBits::Eight)
                    .parity(tokio_serial::Parity::None)
                    .stop_bits(tokio_serial::StopBits::One)
                    .flow_control(tokio_serial::FlowControl::None);
                let s = tokio_serial::SerialStream::open(&b).map_err(std::io::Error::other)?;
                Ok(Box::new(s) as Box<dyn ByteStream>)
            })
        });
        Self::new(name, connect, blimps, opts)
    }

    /// A driver on one already-open stream (e.g. an in-memory duplex to [`crate::fake`]);
    /// once it closes, reconnecting fails.
    pub fn from_stream<S: ByteStream + 'static>(
        name: String,
        stream: S,
        blimps: Vec<LegacyBlimp>,
        opts: LegacyOptions,
    ) -> Self {
        let mut slot: Option<Box<dyn ByteStream>> = Some(Box::new(stream));
        let connect: ConnectFn = Box::new(move || {
            let s = slot.take();
            Box::pin(async move {
                s.ok_or_else(|| {
                    std::io::Error::new(std::io::ErrorKind::NotConnected, "stream closed")
                })
            })
        });
        Self::new(name, connect, blimps, opts)
    }

    async fn run_loop(mut self: Box<Self>, mut io: LinkIo) {
        let start = Instant::now();
        let ms = move || start.elapsed().as_millis() as u64;
        let mut core = LegacyCore::new(
            self.name.clone(),
            io.link,
            self.opts.swarm,
            &self.blimps,
            self.opts.config.clone(),
        );
        loop {
            let stream = match (self.connect)().await {
                Ok(s) => s,
                Err(e) => {
                    let ev = Inbound::Down {
                        link: io.link,
                        reason: format!("cannot open the legacy transceiver: {e}"),
                    };
                    if io.inbound.send(ev).await.is_err() {
                        return;
                    }
                    if wait_or_closed(&mut io, self.opts.reconnect).await {
                        return;
                    }
                    continue;
                }
            };
            core.connect(ms());
            let closed = session(&mut core, stream, &mut io, &ms).await;
            if closed {
                return;
            }
            let _ = io
                .inbound
                .send(Inbound::Down {
                    link: io.link,
                    reason: "the legacy transceiver's stream closed".into(),
                })
                .await;
            if wait_or_closed(&mut io, self.opts.reconnect).await {
                return;
            }
        }
    }
}

/// Drop outbound messages for `d`; true if the station shut down meanwhile.
async fn wait_or_closed(io: &mut LinkIo, d: Duration) -> bool {
    let until = Instant::now() + d;
    loop {
        tokio::select! {
            m = io.outbound.recv() => match m {
                None => return true,
                Some(_) => { io.drops.tx.fetch_add(1, Ordering::Relaxed); }
            },
            _ = tokio::time::sleep_until(until) => return false,
        }
    }
}

/// One connection; true when the station shut down.
async fn session(
    core: &mut LegacyCore,
    stream: Box<dyn ByteStream>,
    io: &mut LinkIo,
    ms: &(impl Fn() -> u64 + Send + Sync),
) -> bool {
    let (mut rd, mut wr) = tokio::io::split(stream);
    let mut buf = vec![0u8; 512];
    let origin = Instant::now() - Duration::from_millis(ms());
    loop {
        let now = ms();
        core.tick(now);
        while let Some(bytes) = core.next_write(now) {
            if wr.write_all(&bytes).await.is_err() || wr.flush().await.is_err() {
                return false;
            }
        }
        for ev in core.drain_inbound() {
            if io.inbound.try_send(ev).is_err() {
                io.drops.rx.fetch_add(1, Ordering::Relaxed);
            }
        }
        let deadline = origin + Duration::from_millis(core.next_deadline().max(now + 1));
        tokio::select! {
            m = io.outbound.recv() => match m {
                None => return true,
                Some(m) => core.outbound(m, ms()),
            },
            r = rd.read(&mut buf) => match r {
                Ok(0) | Err(_) => return false,
                Ok(n) => core.bytes(&buf[..n], ms()),
            },
            _ = tokio::time::sleep_until(deadline) => {}
        }
    }
}

impl Link for LegacyLink {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn capabilities(&self) -> Capabilities {
        legacy_capabilities()
    }

    fn run(self: Box<Self>, io: LinkIo) -> BoxFuture<'static, ()> {
        Box::pin(self.run_loop(io))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::fake::{FakeBlimp, FakeRig, FakeTransceiver};

    #[test]
    fn the_legacy_link_declares_one_telemetry_slot_at_three_hz() {
        let c = legacy_capabilities();
        assert_eq!(c.max_telemetry_hz, Some(3.0));
        assert_eq!(c.telemetry_slots, Some(1));
        assert!(c.transmit && !c.leases && !c.confirmations && !c.read_back && !c.commit);
    }

    #[test]
    fn each_telemetry_sample_also_reports_the_battery() {
        let t = Mac([0x34, 0x85, 0x18, 0, 0, 0x99]);
        let b1 = Mac([0xdc, 0xda, 0x0c, 0, 0, 1]);
        let mut core = LegacyCore::new(
            "legacy:test".into(),
            0,
            7,
            &[LegacyBlimp { mac: b1, id: 1 }],
            LegacyConfig::default(),
        );
        core.connect(0);
        let mut rig = FakeRig {
            transceiver: FakeTransceiver::new(t),
            blimps: vec![FakeBlimp::new(b1)],
        };
        let mut inbound = Vec::new();
        let mut now = 0;
        while now < 2000 {
            core.tick(now);
            while let Some(b) = core.next_write(now) {
                let out = rig.transceiver.feed(&b);
                rig.deliver();
                core.bytes(&out, now);
            }
            if now % 300 == 0 {
                // A new sample each time (an unchanged slot is not a new sample).
                rig.blimps[0].sample = LegacyTelemetry {
                    height: now as f32 / 1000.0,
                    battery: 3.9,
                    ..Default::default()
                };
                rig.report();
            }
            inbound.extend(core.drain_inbound());
            now += 5;
        }
        let samples = inbound
            .iter()
            .filter(|e| matches!(e, Inbound::Radio(r) if matches!(r.body, Body::Telemetry(_))))
            .count();
        let volts: Vec<f32> = inbound
            .iter()
            .filter_map(|e| match e {
                Inbound::Battery { mac, volts } if *mac == b1 => Some(*volts),
                _ => None,
            })
            .collect();
        assert!(samples >= 2, "{inbound:?}");
        assert_eq!(volts.len(), samples);
        assert!(volts.iter().all(|v| (v - 3.9).abs() < 1e-6), "{volts:?}");
    }
}
