//! A deterministic fake swarm for tests, examples and benchmarks (not the twin: no physics).
//!
//! [`FakeBlimp`] has the protocol behaviour of a blimp (seq/ack through mochi-proto's
//! `PeerLink`, modes, the e-stop latch, three parameter banks, flash commits refused while
//! flying). [`spawn_fake_dongle`] puts any number of them behind a fake dongle that speaks the
//! real serial protocol (COBS frames, Hello, Stats, SendStatus) and seals and opens the real
//! authenticated radio frames, over an in-memory duplex: the station's native driver cannot
//! tell it from a dongle. The console's snapshot tests and the station's own tests use it.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use mochi_link::{FramedLink, Incoming};
use mochi_params::Params;
use mochi_proto::auth::{Key, open, seal};
use mochi_proto::ids::{Mac, RadioId, STATION_ID, SwarmId};
use mochi_proto::peer::{PeerLink, RxVerdict};
use mochi_proto::radio::{
    Bank, Body, Control, EStopAction, FlightState, Header, Heartbeat, MAX_PARAM_VALUES,
    MAX_RADIO_FRAME, Mode, ParamBatchResult, ParamResult, ParamValues, Telemetry, Value,
};
use mochi_proto::serial::{
    Dest, DongleStats, DongleToHost, Hello, HostToDongle, Payload, SendStatusCode,
};
use tokio::io::DuplexStream;
use tokio::sync::mpsc;

use crate::link::RadioRx;

/// The MAC the fake swarm gives blimp `n` (1-based radio id): `02:4d:42:00:00:{n-1}`, the
/// twin's scheme (`mochi_sim::twin::blimp_mac(n - 1)`), so `config/swarm.toml` fits both.
pub fn fake_mac(n: u8) -> Mac {
    Mac([0x02, 0x4d, 0x42, 0, 0, n.wrapping_sub(1)])
}

/// A fake blimp (see the module docs).
#[derive(Debug, Clone)]
pub struct FakeBlimp {
    /// MAC.
    pub mac: Mac,
    /// Radio id.
    pub id: RadioId,
    /// Swarm id it uses.
    pub swarm: SwarmId,
    peer: PeerLink,
    bcast: PeerLink,
    epoch: u32,
    counter: u32,
    /// Requested mode.
    pub mode: Mode,
    /// Flight state.
    pub state: FlightState,
    /// Active bank.
    pub active: Params,
    /// Stored bank.
    pub stored: Params,
    /// Flying: commits are refused (`NotSafe`).
    pub flying: bool,
    /// Silent: ignores everything and sends nothing.
    pub dead: bool,
    /// Control frames received.
    pub controls: u32,
    /// Last Control frame.
    pub last_control: Option<Control>,
    /// Height it reports, m.
    pub height: f32,
    /// Yaw it reports, rad.
    pub yaw: f32,
    /// The protocol minor it speaks: below 2 it skips the batched parameter messages.
    pub minor: u8,
    /// Frames of each parameter kind it received (retransmissions included), by kind byte.
    pub param_rx: std::collections::BTreeMap<u8, u32>,
    batch_results: Vec<ParamBatchResult>,
}

impl FakeBlimp {
    /// Blimp `n` (1-based), in Auto, flying a random walk.
    pub fn new(n: u8) -> Self {
        FakeBlimp {
            mac: fake_mac(n),
            id: n,
            swarm: 1,
            peer: PeerLink::new(),
            bcast: PeerLink::new(),
            epoch: 1,
            counter: 0,
            mode: Mode::Auto,
            state: FlightState::RandomWalk,
            active: Params::defaults(),
            stored: Params::defaults(),
            flying: false,
            dead: false,
            controls: 0,
            last_control: None,
            height: 2.0,
            yaw: 0.5,
            minor: mochi_proto::version::PROTO_MINOR,
            param_rx: Default::default(),
            batch_results: Vec::new(),
        }
    }

    /// Simulate a reboot: a new epoch, fresh link state.
    pub fn reboot(&mut self) {
        self.epoch += 1;
        self.counter = 0;
        self.peer = PeerLink::new();
        self.bcast = PeerLink::new();
        self.active = self.stored.clone();
        self.batch_results.clear();
    }

    /// A frame from this blimp (header filled, ready to seal).
    pub fn frame(&mut self, body: Body) -> RadioRx {
        self.counter += 1;
        let (ack, ack_bits) = self.peer.ack_fields();
        let header = Header {
            proto: (mochi_proto::version::PROTO_MAJOR << 4) | (self.minor & 0x0f),
            kind: body.kind() as u8,
            swarm: self.swarm,
            src: self.id,
            dst: STATION_ID,
            epoch: self.epoch,
            counter: self.counter,
            seq: self.peer.next_seq(),
            ack,
            ack_bits,
        };
        RadioRx {
            mac: self.mac,
            rssi: -40 - (self.id % 30) as i8,
            header,
            body,
        }
    }

    /// A heartbeat.
    pub fn heartbeat(&mut self) -> RadioRx {
        let hb = Heartbeat {
            mode: self.mode,
            state: self.state,
            battery_mv: 3900,
            schema_hash: mochi_params::schema_hash(),
            active_hash: self.active.hash(),
            stored_hash: self.stored.hash(),
            rx: 0,
            tx: self.counter,
            drops: 0,
            uptime_ms: self.counter.wrapping_mul(100),
            faults: 0,
        };
        self.frame(Body::Heartbeat(hb))
    }

    /// A telemetry frame.
    pub fn telemetry(&mut self) -> RadioRx {
        let (h, y, fx) = match (self.mode, self.last_control) {
            (Mode::Manual, Some(c)) => (c.manual.height_sp, c.manual.yaw_sp, c.manual.fx),
            _ => (self.height, self.yaw, 0.0),
        };
        let t = Telemetry {
            t_ms: self.counter.wrapping_mul(100),
            height: h,
            vz: 0.0,
            roll: 0.0,
            pitch: 0.0,
            yaw: y,
            yaw_rate: 0.0,
            height_sp: h,
            yaw_sp: y,
            fx_sp: fx,
            motors: [0.1, 0.1],
            servos: [0.0, 0.0],
            balloon: Default::default(),
            goal: Default::default(),
            overruns: 0,
        };
        self.frame(Body::Telemetry(t))
    }

    /// What the blimp answers to a frame it received (`dest` as the dongle sent it).
    pub fn receive(&mut self, dest: Dest, header: &Header, body: &Body) -> Vec<RadioRx> {
        if self.dead {
            return vec![];
        }
        let for_me = match dest {
            Dest::Unicast(m) => m == self.mac,
            Dest::Broadcast => true,
        };
        if !for_me || !header.is_for(self.id) {
            return vec![];
        }
        let verdict = if dest == Dest::Broadcast {
            self.bcast.receive(header).verdict
        } else {
            self.peer.receive(header).verdict
        };
        let fresh = verdict == RxVerdict::New;
        let mut out = Vec::new();
        if body.priority() == mochi_proto::serial::Priority::Param {
            *self.param_rx.entry(body.kind() as u8).or_default() += 1;
        }
        if body.kind().since() > self.minor {
            return out;
        }
        match body {
            Body::SetMode(m) if fresh && self.state != FlightState::EStopped => self.mode = *m,
            Body::Control(c) => {
                self.controls += 1;
                self.last_control = Some(*c);
                if let Some(m) = c.mode
                    && self.state != FlightState::EStopped
                {
                    self.mode = m;
                }
            }
            Body::Stop => self.mode = Mode::Stop,
            Body::Land(_) => self.mode = Mode::Land,
            Body::EStop(EStopAction::Latch) => self.state = FlightState::EStopped,
            Body::EStop(EStopAction::Release) if self.state == FlightState::EStopped => {
                self.state = FlightState::Disarmed;
            }
            Body::ParamSet { id, value } => {
                let result = match self.active.set(*id, *value) {
                    Ok(()) => ParamResult::Ok,
                    Err(e) => e,
                };
                let value = self.active.get(*id).unwrap_or(*value);
                out.push(self.frame(Body::ParamValue {
                    id: *id,
                    bank: Bank::Active,
                    value,
                    result,
                }));
                return out;
            }
            Body::ParamGet { id, bank } => {
                let src = match bank {
                    Bank::Stored => &self.stored,
                    _ => &self.active,
                };
                let (value, result) = match src.get(*id) {
                    Some(v) => (v, ParamResult::Ok),
                    None => (Value::Bool(false), ParamResult::UnknownId),
                };
                out.push(self.frame(Body::ParamValue {
                    id: *id,
                    bank: *bank,
                    value,
                    result,
                }));
                return out;
            }
            Body::ParamCommit => {
                let result = if self.flying {
                    ParamResult::NotSafe
                } else {
                    ParamResult::Ok
                };
                if result == ParamResult::Ok {
                    self.stored = self.active.clone();
                }
                let stored_hash = self.stored.hash();
                out.push(self.frame(Body::ParamCommitResult {
                    result,
                    stored_hash,
                }));
                out.push(self.heartbeat());
                return out;
            }
            Body::ParamSetBatch(b) => {
                let cached = self
                    .batch_results
                    .iter()
                    .find(|r| r.txn == b.txn && r.first == b.first)
                    .cloned();
                let r = match cached {
                    Some(r) if !fresh => r,
                    _ => {
                        // All or nothing, as the brain does (mochi-blimp).
                        let mut next = self.active.clone();
                        let mut previous = Vec::new();
                        let mut refusal = None;
                        for e in &b.entries {
                            let safe_only = mochi_params::def(e.id).is_some_and(|d| {
                                d.flags & mochi_params::param_flags::SAFE_ONLY != 0
                            });
                            let before = next.get(e.id).unwrap_or(Value::I32(0));
                            let res = if safe_only && self.flying {
                                Err(ParamResult::NotSafe)
                            } else {
                                next.set(e.id, e.value)
                            };
                            if let Err(x) = res {
                                refusal = Some((x, e.id));
                                break;
                            }
                            previous.push(before);
                        }
                        let (result, failed) = match refusal {
                            Some((x, id)) => {
                                previous.clear();
                                (x, Some(id))
                            }
                            None => {
                                self.active = next;
                                (ParamResult::Ok, None)
                            }
                        };
                        let active_hash = self.active.hash();
                        // The commit it asks for, of the expected bank only.
                        let commit = (result == ParamResult::Ok && b.commit == Some(active_hash))
                            .then(|| {
                                if self.flying {
                                    ParamResult::NotSafe
                                } else {
                                    self.stored = self.active.clone();
                                    ParamResult::Ok
                                }
                            });
                        let r = ParamBatchResult {
                            txn: b.txn,
                            first: b.first,
                            count: u8::try_from(b.entries.len()).unwrap_or(u8::MAX),
                            result,
                            failed,
                            active_hash,
                            previous: previous.into_iter().collect(),
                            commit,
                        };
                        self.batch_results.push(r.clone());
                        if self.batch_results.len() > 8 {
                            self.batch_results.remove(0);
                        }
                        r
                    }
                };
                out.push(self.frame(Body::ParamBatchResult(r)));
                return out;
            }
            Body::ParamRead(r) => {
                let src = match r.bank {
                    Bank::Stored => self.stored.clone(),
                    Bank::Default => Params::defaults(),
                    Bank::Active => self.active.clone(),
                };
                let first = usize::from(r.first);
                let n = usize::from(r.count).min(MAX_PARAM_VALUES);
                let values = (first..first + n)
                    .filter_map(|k| src.value_at(k).map(|(_, v)| v))
                    .collect();
                out.push(self.frame(Body::ParamValues(ParamValues {
                    bank: r.bank,
                    first: r.first,
                    table_len: u16::try_from(mochi_params::COUNT).unwrap_or(u16::MAX),
                    hash: src.hash(),
                    values,
                })));
                return out;
            }
            Body::ParamRevert => {
                self.active = self.stored.clone();
                let stored_hash = self.stored.hash();
                out.push(self.frame(Body::ParamCommitResult {
                    result: ParamResult::Ok,
                    stored_hash,
                }));
                out.push(self.heartbeat());
                return out;
            }
            _ => {}
        }
        if dest != Dest::Broadcast {
            out.push(self.frame(Body::Ack));
        }
        out
    }
}

/// Where the fake dongle reports the Control frames it receives (MAC, arrival time).
pub type ControlTap = Arc<Mutex<Option<mpsc::UnboundedSender<(Mac, std::time::Instant)>>>>;

/// Controls of a running fake dongle.
#[derive(Clone)]
pub struct FakeSwarm {
    /// The blimps (inspect or change them while the station runs).
    pub blimps: Arc<Mutex<Vec<FakeBlimp>>>,
    /// Unicast frames dropped on the air, fraction (each way).
    pub loss: Arc<Mutex<f64>>,
    /// When set, the dongle reports here each Control frame it receives (MAC, time) and each
    /// broadcast EStop (as [`Mac::BROADCAST`]) — for latency measurements.
    pub controls_seen: ControlTap,
    unplug: mpsc::Sender<()>,
}

impl FakeSwarm {
    /// Close the station's stream, like pulling the USB plug. The next stream from the
    /// factory of [`fake_dongle_factory`] is a fresh (rebooted) dongle.
    pub async fn unplug(&self) {
        let _ = self.unplug.send(()).await;
    }

    /// Run `f` on blimp `n` (1-based).
    pub fn with<R>(&self, n: usize, f: impl FnOnce(&mut FakeBlimp) -> R) -> Option<R> {
        let mut b = self.blimps.lock().ok()?;
        b.get_mut(n.checked_sub(1)?).map(f)
    }
}

/// Options of the fake dongle.
#[derive(Debug, Clone)]
pub struct FakeOptions {
    /// Telemetry period per blimp.
    pub telemetry_every: Duration,
    /// Heartbeat period per blimp.
    pub heartbeat_every: Duration,
    /// Dongle firmware major protocol version it claims (to test mismatches).
    pub proto_major: u8,
}

impl Default for FakeOptions {
    fn default() -> Self {
        Self {
            telemetry_every: Duration::from_millis(100),
            heartbeat_every: Duration::from_millis(500),
            proto_major: mochi_proto::version::PROTO_MAJOR,
        }
    }
}

/// `n` fake blimps behind a fake dongle; returns a stream factory for
/// [`crate::native::NativeLink::from_streams`] (each call gives a fresh dongle session; the
/// blimps persist) and the controls.
pub fn fake_dongle_factory(
    n: u8,
    key: Key,
    opts: FakeOptions,
) -> (
    impl FnMut() -> Option<DuplexStream> + Send + 'static,
    FakeSwarm,
) {
    let blimps = Arc::new(Mutex::new((1..=n).map(FakeBlimp::new).collect::<Vec<_>>()));
    let loss = Arc::new(Mutex::new(0.0));
    let (unplug_tx, unplug_rx) = mpsc::channel(4);
    let unplug_rx = Arc::new(tokio::sync::Mutex::new(unplug_rx));
    let seen = Arc::new(Mutex::new(None));
    let swarm = FakeSwarm {
        blimps: blimps.clone(),
        loss: loss.clone(),
        controls_seen: seen.clone(),
        unplug: unplug_tx,
    };
    let make = move || {
        let (station_side, dongle_side) = tokio::io::duplex(1 << 16);
        let ctx = Ctx {
            blimps: blimps.clone(),
            loss: loss.clone(),
            seen: seen.clone(),
            key: key.clone(),
            opts: opts.clone(),
        };
        tokio::spawn(run_dongle(dongle_side, ctx, unplug_rx.clone()));
        Some(station_side)
    };
    (make, swarm)
}

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn sealed(key: &Key, rx: &RadioRx) -> Option<DongleToHost> {
    let mut buf = [0u8; MAX_RADIO_FRAME];
    let n = seal(key, &rx.header, &rx.body, &mut buf).ok()?;
    Some(DongleToHost::Received {
        src: rx.mac,
        rssi: rx.rssi,
        payload: Payload::from_slice(&buf[..n]).ok()?,
    })
}

struct Ctx {
    blimps: Arc<Mutex<Vec<FakeBlimp>>>,
    loss: Arc<Mutex<f64>>,
    seen: ControlTap,
    key: Key,
    opts: FakeOptions,
}

async fn run_dongle(
    stream: DuplexStream,
    ctx: Ctx,
    unplug: Arc<tokio::sync::Mutex<mpsc::Receiver<()>>>,
) {
    let Ctx {
        blimps,
        loss,
        seen,
        key,
        opts,
    } = ctx;
    let mut link: FramedLink<DongleToHost, HostToDongle> = FramedLink::from_stream(stream);
    let start = tokio::time::Instant::now();
    let hello = Hello {
        proto_major: opts.proto_major,
        proto_minor: 0,
        fw_version: (0, 1, 0),
        mac: Mac([0x02, 0xd0, 0, 0, 0, 1]),
        channel: 1,
        peer_slots: 19,
    };
    let mut rng = Rng(0x2545_F491_4F6C_DD1D);
    let mut telem = tokio::time::interval(opts.telemetry_every);
    let mut hb = tokio::time::interval(opts.heartbeat_every);
    let mut unplug = unplug.lock().await;
    let mut stats = DongleStats::default();
    loop {
        let mut outgoing: Vec<DongleToHost> = Vec::new();
        tokio::select! {
            _ = unplug.recv() => return,
            m = link.recv() => {
                let Ok(m) = m else { return };
                let Incoming::Frame(m) = m else { continue };
                match m {
                    HostToDongle::HelloRequest => outgoing.push(DongleToHost::Hello(hello)),
                    HostToDongle::StatsRequest => {
                        stats.uptime_ms = start.elapsed().as_millis() as u32;
                        outgoing.push(DongleToHost::Stats(stats));
                    }
                    HostToDongle::Ping { nonce } => outgoing.push(DongleToHost::Pong { nonce }),
                    HostToDongle::Send(req) => {
                        stats.tx = stats.tx.wrapping_add(1);
                        let l = loss.lock().map(|l| *l).unwrap_or(0.0);
                        let delivered = rng.next() >= l;
                        let status = match req.dst {
                            Dest::Broadcast => SendStatusCode::Acked,
                            Dest::Unicast(_) if delivered => SendStatusCode::Acked,
                            Dest::Unicast(_) => SendStatusCode::NoAck,
                        };
                        outgoing.push(DongleToHost::SendStatus { seq: req.seq, status });
                        if delivered
                            && let Ok((h, body)) = open(&key, &req.payload) {
                                let tapped = match (&body, req.dst) {
                                    (Body::Control(_), Dest::Unicast(m)) => Some(m),
                                    (Body::EStop(_), Dest::Broadcast) => Some(Mac::BROADCAST),
                                    _ => None,
                                };
                                if let Some(m) = tapped
                                    && let Ok(g) = seen.lock()
                                    && let Some(tx) = g.as_ref()
                                {
                                    let _ = tx.send((m, std::time::Instant::now()));
                                }
                                let answers: Vec<RadioRx> = match blimps.lock() {
                                    Ok(mut bs) => bs.iter_mut().flat_map(|b| b.receive(req.dst, &h, &body)).collect(),
                                    Err(_) => vec![],
                                };
                                for a in answers {
                                    if rng.next() >= l {
                                        outgoing.extend(sealed(&key, &a));
                                    }
                                }
                            }
                    }
                    _ => {}
                }
            }
            _ = telem.tick() => {
                let frames: Vec<RadioRx> = match blimps.lock() {
                    Ok(mut bs) => bs.iter_mut().filter(|b| !b.dead).map(|b| b.telemetry()).collect(),
                    Err(_) => vec![],
                };
                outgoing.extend(frames.iter().filter_map(|f| sealed(&key, f)));
            }
            _ = hb.tick() => {
                let frames: Vec<RadioRx> = match blimps.lock() {
                    Ok(mut bs) => bs.iter_mut().filter(|b| !b.dead).map(|b| b.heartbeat()).collect(),
                    Err(_) => vec![],
                };
                outgoing.extend(frames.iter().filter_map(|f| sealed(&key, f)));
            }
        }
        for o in outgoing {
            if link.send(&o).await.is_err() {
                return;
            }
        }
    }
}
