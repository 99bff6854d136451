//! The native link driver: a mochi dongle through mochi-link, over any byte stream.
//!
//! It seals every outgoing radio frame with the swarm key (one station `epoch ‖ counter`
//! stream), opens every received one (a replay window per blimp radio id, whatever MAC
//! carries the frame, its floor persisted next to the station epoch), refuses the station's
//! own frames sent back to it, announces the dongle's MAC to the blimps in an authentic
//! `StationHello` broadcast (where blimps send their reports; a blimp whose protocol minor
//! predates it is named in a warning), asks `HelloRequest` and
//! checks the protocol major version on every (re)connection, reconnects with capped
//! exponential backoff when the port vanishes, re-pins peers after a reconnect or a dongle
//! reboot, and polls `Stats`.

use std::collections::{BTreeSet, HashMap};
use std::path::PathBuf;
use std::time::Duration;

use mochi_link::{DongleLink, Incoming, LinkError};
use mochi_proto::auth::{
    AuthKey, Key, OpenError, ReplayError, ReplayWindow, TxCounter, authenticate_with, peek_header,
    seal_with,
};
use mochi_proto::ids::{BROADCAST_ID, Mac, RadioId, STATION_ID, SwarmId};
use mochi_proto::radio::{Body, Header, MAX_RADIO_FRAME};
use mochi_proto::serial::{
    Dest, DongleToHost, HostToDongle, LogLevel, Payload, Priority, SendRequest,
};
use std::sync::atomic::Ordering;
use tokio::time::{Instant, MissedTickBehavior};

use crate::airtime::Pacer;
use crate::link::{
    BoxFuture, Capabilities, FrameDir, FrameVerdict, Inbound, Link, LinkIo, Outbound, RadioRx,
    RadioTx, RawFrame, Reject,
};

/// Opens (or re-opens) the byte stream to a dongle.
pub type ConnectFn = Box<dyn FnMut() -> BoxFuture<'static, Result<DongleLink, LinkError>> + Send>;

/// What the native driver offers: [`Capabilities::FULL_LINK`] (a dongle speaks the full
/// protocol: leases, confirmations, read-back, commits, authenticated frames).
pub const NATIVE_CAPABILITIES: Capabilities = Capabilities::FULL_LINK;

/// Settings of the native driver.
#[derive(Debug, Clone)]
pub struct NativeOptions {
    /// First reconnect delay.
    pub backoff_min: Duration,
    /// Reconnect delay cap.
    pub backoff_max: Duration,
    /// Wait for Hello.
    pub hello_timeout: Duration,
    /// Stats poll period.
    pub stats_every: Duration,
    /// Also emit every radio frame, received (with its verdict) or sealed and sent, as
    /// [`Inbound::Frame`] for the recorder. Off by default.
    pub tap_frames: bool,
    /// Period of the `StationHello` broadcast naming the dongle (also sent when the link
    /// comes up and after every station epoch change).
    pub announce_every: Duration,
}

impl Default for NativeOptions {
    fn default() -> Self {
        Self {
            backoff_min: Duration::from_millis(50),
            backoff_max: Duration::from_millis(2000),
            hello_timeout: Duration::from_millis(1000),
            stats_every: Duration::from_millis(1000),
            tap_frames: false,
            announce_every: Duration::from_millis(1000),
        }
    }
}

/// The native driver (see the module docs).
pub struct NativeLink {
    name: String,
    connect: ConnectFn,
    /// The swarm key, HMAC pre-keyed once (no re-keying per frame).
    key: AuthKey,
    swarm: SwarmId,
    counter: TxCounter,
    windows: Windows,
    /// The windows changed since they were last persisted.
    floors_dirty: bool,
    /// The one pacer of the dongle's transmit queues: every radio frame leaves through it.
    pacer: Pacer<RadioTx>,
    /// The driver's clock origin (the pacer's milliseconds).
    t0: Instant,
    pinned: BTreeSet<Mac>,
    /// Blimps already named in the warning about a protocol minor without `StationHello`.
    before_hello: BTreeSet<RadioId>,
    opts: NativeOptions,
    /// Where the station epoch is persisted (`station.epoch`), for the bump after a blimp
    /// reboot, and the replay floors (`replay.floors`); `None`: in memory only.
    epoch_dir: Option<PathBuf>,
}

/// The station's replay windows: one per blimp radio id (a blimp has one stream to the
/// station), whatever MAC carries its frames.
pub type Windows = HashMap<RadioId, ReplayWindow>;

/// Tag of the driver's own `StationHello` sends (echoed in the dongle's send status).
pub const ANNOUNCE_TAG: u16 = u16::MAX;

/// Frames of one class the pacer lets be unanswered on the dongle: the mochi dongle's queue
/// depth per class (`mochi_dongle::QUEUE_DEPTH`).
pub const DONGLE_QUEUE_DEPTH: usize = 8;

/// A frame on the dongle without a status for this long is given up by the pacer, ms.
pub const PACER_EXPIRE_MS: u64 = 2000;

/// File of the persisted replay floors in the station's state directory.
pub const FLOORS_FILE: &str = "replay.floors";

impl NativeLink {
    /// A driver that opens `connect` (and again after every loss of the stream).
    pub fn new(
        name: String,
        connect: ConnectFn,
        key: Key,
        swarm: SwarmId,
        epoch: u32,
        opts: NativeOptions,
    ) -> Self {
        NativeLink {
            name,
            connect,
            key: key.keyed(),
            swarm,
            counter: TxCounter::new(epoch),
            windows: HashMap::new(),
            floors_dirty: false,
            pacer: Pacer::new(DONGLE_QUEUE_DEPTH, PACER_EXPIRE_MS),
            t0: Instant::now(),
            pinned: BTreeSet::new(),
            before_hello: BTreeSet::new(),
            opts,
            epoch_dir: None,
        }
    }

    /// Persist the station epoch in `dir` (`station.epoch`, [`crate::config::next_epoch`])
    /// when a blimp reboot makes the driver start a new one. Without it the new epoch,
    /// `max(current + 1, Unix seconds)`, lives in memory only.
    ///
    /// The replay floors of every blimp are kept in the same directory (`replay.floors`) and
    /// restored here, so a station restart does not reopen the replay windows: frames a
    /// blimp sent before the restart stay refused.
    pub fn with_epoch_dir(mut self, dir: PathBuf) -> Self {
        match load_floors(&dir) {
            Ok(floors) => {
                for (id, (epoch, next)) in floors {
                    self.windows
                        .insert(id, ReplayWindow::resume_at(epoch, next));
                }
            }
            Err(e) => tracing::warn!("replay floors not restored: {e}"),
        }
        self.epoch_dir = Some(dir);
        self
    }

    /// Write the replay floors (merged with what the file holds: several drivers may share
    /// the directory), if a state directory is set and they changed.
    fn save_floors(&mut self) {
        if !self.floors_dirty {
            return;
        }
        self.floors_dirty = false;
        let Some(dir) = &self.epoch_dir else { return };
        let floors = self.windows.iter().map(|(&id, w)| (id, w.floor()));
        if let Err(e) = merge_floors(dir, floors) {
            tracing::warn!("replay floors not persisted: {e}");
        }
    }

    /// Queue the authentic `StationHello` broadcast naming `dongle` in the pacer.
    fn announce(&mut self, dongle: Mac) {
        let tx = RadioTx {
            dest: Dest::Broadcast,
            dst_id: BROADCAST_ID,
            swarm: self.swarm,
            priority: Priority::Command,
            seq: 0,
            ack: 0,
            ack_bits: 0,
            tag: ANNOUNCE_TAG,
            body: Body::StationHello { dongle },
        };
        self.pacer.push(Priority::Command.index(), ANNOUNCE_TAG, tx);
    }

    fn now_ms(&self) -> u64 {
        u64::try_from(self.t0.elapsed().as_millis()).unwrap_or(u64::MAX)
    }

    /// Seal and write every frame the dongle has room for (the pacer decides), sealing each
    /// just before it is written so counters follow the order frames reach the dongle.
    async fn drain(&mut self, link: &mut DongleLink, io: &LinkIo) -> Result<(), LinkError> {
        loop {
            let now = self.now_ms();
            let Some((seq, tx)) = self.pacer.pop(now) else {
                return Ok(());
            };
            let Some(req) = self.seal_tx(&tx, seq) else {
                self.pacer.on_status(seq);
                continue;
            };
            let msg = HostToDongle::Send(req);
            link.send(&msg).await?;
            if self.opts.tap_frames {
                tap_tx(io, &msg);
            }
        }
    }

    /// The station epoch frames are sealed in now.
    pub fn epoch(&self) -> u32 {
        self.counter.epoch()
    }

    /// A driver on a serial port or pty path (re-opened after an unplug, e.g. when a new pty
    /// appears behind the same symlink).
    pub fn serial(
        path: PathBuf,
        baud: u32,
        key: Key,
        swarm: SwarmId,
        epoch: u32,
        opts: NativeOptions,
    ) -> Self {
        let name = format!("native:{}", path.display());
        let connect: ConnectFn = Box::new(move || {
            let p = path.clone();
            Box::pin(async move { DongleLink::open_serial(&p, baud) })
        });
        Self::new(name, connect, key, swarm, epoch, opts)
    }

    /// A driver on streams produced by `make` (e.g. an in-memory duplex to the twin's dongle;
    /// `make` is called again after every loss).
    pub fn from_streams<F, S>(
        name: String,
        mut make: F,
        key: Key,
        swarm: SwarmId,
        epoch: u32,
        opts: NativeOptions,
    ) -> Self
    where
        F: FnMut() -> Option<S> + Send + 'static,
        S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
    {
        let connect: ConnectFn = Box::new(move || {
            let s = make();
            Box::pin(async move {
                match s {
                    Some(s) => Ok(DongleLink::from_stream(s)),
                    None => Err(LinkError::Closed),
                }
            })
        });
        Self::new(name, connect, key, swarm, epoch, opts)
    }

    fn seal_tx(&mut self, tx: &RadioTx, wire_seq: u16) -> Option<SendRequest> {
        let (epoch, counter) = self.counter.take().ok()?;
        let header = Header {
            proto: mochi_proto::version::PROTO_BYTE,
            kind: 0,
            swarm: tx.swarm,
            src: STATION_ID,
            dst: tx.dst_id,
            epoch,
            counter,
            seq: tx.seq,
            ack: tx.ack,
            ack_bits: tx.ack_bits,
        };
        let mut buf = [0u8; MAX_RADIO_FRAME];
        let n = seal_with(&self.key, &header, &tx.body, &mut buf).ok()?;
        let payload = Payload::from_slice(&buf[..n]).ok()?;
        Some(SendRequest {
            dst: tx.dest,
            priority: tx.priority,
            seq: wire_seq,
            payload,
        })
    }

    /// Open a received frame; `true` in the result when the station epoch changed (the
    /// caller announces the dongle again in it).
    fn open_rx(
        &mut self,
        io: &LinkIo,
        src: Mac,
        rssi: i8,
        payload: &[u8],
    ) -> (Result<RadioRx, Reject>, bool) {
        let claimed = peek_header(payload).ok().map(|h| h.src);
        let before = claimed.and_then(|id| self.windows.get(&id).and_then(ReplayWindow::newest));
        let rx = match open_frame(&self.key, self.swarm, &mut self.windows, src, rssi, payload) {
            Ok(rx) => rx,
            Err(e) => return (Err(e), false),
        };
        if before.is_none_or(|(old, _)| rx.header.epoch > old) {
            // A new blimp or a new blimp epoch: persist its floor now.
            self.floors_dirty = true;
            self.save_floors();
        } else {
            self.floors_dirty = true;
        }
        self.warn_before_hello(io, &rx);
        let mut bumped = false;
        if let Some((old, _)) = before
            && rx.header.epoch > old
        {
            bumped = self.bump_epoch(io, src, old, rx.header.epoch);
        }
        (Ok(rx), bumped)
    }

    /// A blimp whose frames carry a minor version older than `StationHello` replies to the
    /// MAC of the last station frame it accepted, which a relay can redirect: warn once per
    /// blimp (docs/protocol.md §3).
    fn warn_before_hello(&mut self, io: &LinkIo, rx: &RadioRx) {
        let (major, minor) = mochi_proto::version::split_proto_byte(rx.header.proto);
        if minor >= mochi_proto::version::STATION_HELLO_SINCE
            || !self.before_hello.insert(rx.header.src)
        {
            return;
        }
        let text = format!(
            "blimp {} ({}) speaks protocol {major}.{minor}: it sends its reports to the MAC of the \
             last station frame it accepted, which a relay can redirect; update its firmware",
            rx.header.src, rx.mac
        );
        tracing::warn!("{text}");
        if io
            .inbound
            .try_send(Inbound::Log {
                link: io.link,
                level: LogLevel::Warn,
                text,
            })
            .is_err()
        {
            io.drops.rx.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Blimp `src` rebooted (its epoch rose from `old` to `new`): start a new station epoch,
    /// persisted first when a state directory is set, before anything else is sealed. The
    /// blimp's restored replay window would otherwise accept replays of frames of the
    /// current epoch recorded before its reboot (docs/protocol.md, "Residual risks"); the
    /// first frame it gets in the new epoch moves it past all of them.
    fn bump_epoch(&mut self, io: &LinkIo, src: Mac, old: u32, new: u32) -> bool {
        let cur = self.counter.epoch();
        let next = match &self.epoch_dir {
            Some(dir) => match crate::config::next_epoch(dir) {
                Ok(e) => e,
                Err(e) => {
                    tracing::warn!(
                        "blimp {src} rebooted, but the station epoch cannot be persisted: {e}"
                    );
                    return false;
                }
            },
            None => {
                let unix = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map(|d| u32::try_from(d.as_secs()).unwrap_or(u32::MAX))
                    .unwrap_or(0);
                unix.max(cur.saturating_add(1))
            }
        };
        let bumped = self.counter.bump_epoch(next);
        let (level, text) = if bumped {
            (
                LogLevel::Info,
                format!("blimp {src} rebooted (epoch {old} → {new}): station epoch {cur} → {next}"),
            )
        } else {
            (
                LogLevel::Warn,
                format!(
                    "blimp {src} rebooted, but the persisted station epoch {next} is not above {cur}: epoch kept"
                ),
            )
        };
        // Logged once, by the station's event log (`Inbound::Log`).
        tracing::debug!("{text}");
        if io
            .inbound
            .try_send(Inbound::Log {
                link: io.link,
                level,
                text,
            })
            .is_err()
        {
            io.drops.rx.fetch_add(1, Ordering::Relaxed);
        }
        bumped
    }

    async fn run_loop(mut self: Box<Self>, mut io: LinkIo) {
        let ms = |d: Duration| u64::try_from(d.as_millis()).unwrap_or(u64::MAX);
        let backoff =
            crate::config::retry_backoff(ms(self.opts.backoff_min), ms(self.opts.backoff_max));
        // Failed attempts since the link was last up.
        let mut failed: u8 = 0;
        let mut reported_down = false;
        loop {
            // Open the port and read the dongle's Hello; a failure is reported once per outage.
            let opened = match (self.connect)().await {
                Err(e) => Err(e.to_string()),
                Ok(mut l) => match l.hello(self.opts.hello_timeout).await {
                    Ok(h) => Ok((l, h)),
                    Err(e) => Err(format!("no Hello from the dongle: {e}")),
                },
            };
            let (mut link, hello) = match opened {
                Ok(x) => x,
                Err(reason) => {
                    if !reported_down {
                        reported_down = true;
                        report_down(&io, reason).await;
                    }
                    failed = failed.saturating_add(1);
                    let wait = Duration::from_millis(backoff.delay(failed));
                    if !idle(&mut io, &mut self.pinned, wait).await {
                        return;
                    }
                    continue;
                }
            };
            if let Err(e) = hello.check_version() {
                let error = format!(
                    "dongle {} speaks an incompatible protocol: {e}; update its firmware",
                    hello.mac
                );
                // Logged once, by the station's event log (`Inbound::Incompatible`).
                tracing::debug!("{error}");
                let _ = io
                    .inbound
                    .send(Inbound::Incompatible {
                        link: io.link,
                        error,
                    })
                    .await;
                reported_down = true;
                drop(link);
                if !idle(&mut io, &mut self.pinned, self.opts.backoff_max).await {
                    return;
                }
                continue;
            }
            failed = 0;
            // Logged once, by the station's event log (`link_up`).
            tracing::debug!(dongle = %hello.mac, channel = hello.channel, "dongle link up");
            let _ = io
                .inbound
                .send(Inbound::Up {
                    link: io.link,
                    hello,
                    name: self.name.clone(),
                })
                .await;
            match self.session(&mut link, &mut io, hello.mac).await {
                SessionEnd::Shutdown => {
                    self.save_floors();
                    return;
                }
                SessionEnd::Lost(reason) => {
                    // Frames still waiting cannot be sent: dropped and counted, like the
                    // frames that arrive while the link is down.
                    let n = self.pacer.clear();
                    io.drops.tx.fetch_add(n as u64, Ordering::Relaxed);
                    // Logged once, by the station's event log (`link_down`).
                    tracing::debug!("dongle link lost: {reason}");
                    reported_down = true;
                    report_down(&io, reason).await;
                }
            }
        }
    }

    async fn session(
        &mut self,
        link: &mut DongleLink,
        io: &mut LinkIo,
        mut dongle: Mac,
    ) -> SessionEnd {
        if let Err(e) = pin_all(link, &self.pinned).await {
            return SessionEnd::Lost(e.to_string());
        }
        // A fresh connection: nothing of ours is on the dongle.
        self.pacer.reset();
        let mut stats = tokio::time::interval_at(
            Instant::now() + self.opts.stats_every,
            self.opts.stats_every,
        );
        stats.set_missed_tick_behavior(MissedTickBehavior::Delay);
        // The first tick is at once: the blimps learn where to send their reports.
        let mut announce =
            tokio::time::interval(self.opts.announce_every.max(Duration::from_millis(10)));
        announce.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let mut last_uptime: Option<u32> = None;
        // Nothing but the handshake heard from the dongle yet: a `Hello` now is its boot
        // `Hello` crossing our request, not a reboot (it is announced once).
        let mut fresh = true;
        loop {
            tokio::select! {
                biased;
                o = io.outbound.recv() => {
                    let Some(o) = o else { return SessionEnd::Shutdown };
                    let msg = match o {
                        Outbound::Radio(tx) => {
                            self.pacer.push(tx.priority.index(), tx.tag, tx);
                            if let Err(e) = self.drain(link, io).await {
                                return SessionEnd::Lost(e.to_string());
                            }
                            continue;
                        }
                        Outbound::Pin(mac) => {
                            self.pinned.insert(mac);
                            HostToDongle::PinPeer { mac }
                        }
                        Outbound::Unpin(mac) => {
                            self.pinned.remove(&mac);
                            HostToDongle::UnpinPeer { mac }
                        }
                    };
                    if let Err(e) = link.send(&msg).await {
                        return SessionEnd::Lost(e.to_string());
                    }
                    if self.opts.tap_frames {
                        tap_tx(io, &msg);
                    }
                }
                m = link.recv() => {
                    let crossing = fresh && matches!(&m, Ok(Incoming::Frame(DongleToHost::Hello(h))) if h.mac == dongle);
                    fresh = false;
                    let ev = match m {
                        Err(e) => return SessionEnd::Lost(e.to_string()),
                        Ok(Incoming::Bad(_)) => Inbound::BadFrames { count: 1 },
                        Ok(Incoming::Frame(f)) => match f {
                            DongleToHost::Received { src, rssi, payload } => {
                                let (opened, bumped) = self.open_rx(io, src, rssi, &payload);
                                if self.opts.tap_frames {
                                    tap_rx(io, src, rssi, &opened, &payload);
                                }
                                if bumped {
                                    announce.reset_immediately();
                                }
                                match opened {
                                    Ok(rx) => Inbound::Radio(rx),
                                    Err(why) => Inbound::Rejected {
                                        link: io.link,
                                        mac: src,
                                        id: peek_header(&payload).ok().map(|h| h.src),
                                        why,
                                    },
                                }
                            }
                            DongleToHost::SendStatus { seq, status } => {
                                let tag = self.pacer.on_status(seq);
                                if let Err(e) = self.drain(link, io).await {
                                    return SessionEnd::Lost(e.to_string());
                                }
                                match tag {
                                    Some(tag) if tag != ANNOUNCE_TAG => Inbound::SendStatus { tag, status },
                                    _ => continue,
                                }
                            }
                            DongleToHost::Stats(s) => {
                                // An uptime that went backwards means the dongle rebooted:
                                // its peer cache is empty again.
                                if last_uptime.is_some_and(|u| s.uptime_ms < u)
                                    && let Err(e) = pin_all(link, &self.pinned).await
                                {
                                    return SessionEnd::Lost(e.to_string());
                                }
                                last_uptime = Some(s.uptime_ms);
                                Inbound::Stats { link: io.link, stats: s }
                            }
                            DongleToHost::Hello(h) => {
                                // Unsolicited Hello: the dongle rebooted. Check and re-pin.
                                if let Err(e) = h.check_version() {
                                    let error = format!("dongle {} speaks an incompatible protocol: {e}", h.mac);
                                    let _ = io.inbound.send(Inbound::Incompatible { link: io.link, error }).await;
                                    return SessionEnd::Lost("incompatible dongle".into());
                                }
                                if let Err(e) = pin_all(link, &self.pinned).await {
                                    return SessionEnd::Lost(e.to_string());
                                }
                                dongle = h.mac;
                                if crossing {
                                    continue;
                                }
                                self.pacer.reset();
                                announce.reset_immediately();
                                Inbound::Up { link: io.link, hello: h, name: self.name.clone() }
                            }
                            DongleToHost::Log { level, text } => Inbound::Log { link: io.link, level, text: text.as_str().into() },
                            DongleToHost::Pong { .. } => continue,
                        },
                    };
                    // Never block the link on a slow state task: count and drop instead.
                    if io.inbound.try_send(ev).is_err() {
                        io.drops.rx.fetch_add(1, Ordering::Relaxed);
                    }
                }
                _ = stats.tick() => {
                    self.save_floors();
                    let now = self.now_ms();
                    self.pacer.expire(now);
                    if let Err(e) = link.send(&HostToDongle::StatsRequest).await {
                        return SessionEnd::Lost(e.to_string());
                    }
                    if let Err(e) = self.drain(link, io).await {
                        return SessionEnd::Lost(e.to_string());
                    }
                }
                _ = announce.tick() => {
                    self.announce(dongle);
                    if let Err(e) = self.drain(link, io).await {
                        return SessionEnd::Lost(e.to_string());
                    }
                }
            }
        }
    }
}

/// Authenticate and decode one received radio frame as the driver does: version and swarm
/// checks, tag, sender id (the station's own id 0 and the broadcast id 255 are refused as
/// reflected), the replay window of the sender's radio id (whatever MAC carried it), body.
pub fn open_frame(
    key: &AuthKey,
    swarm: SwarmId,
    windows: &mut Windows,
    src: Mac,
    rssi: i8,
    payload: &[u8],
) -> Result<RadioRx, Reject> {
    let h = peek_header(payload).map_err(|e| match e {
        OpenError::Version(_) => Reject::Version,
        _ => Reject::Malformed,
    })?;
    if h.swarm != swarm {
        return Err(Reject::OtherSwarm);
    }
    // The tag first: only an authentic sender gets a replay window (forged frames from
    // made-up MACs must not grow the table).
    let (header, body) = authenticate_with(key, payload).map_err(|e| match e {
        OpenError::BadTag => Reject::BadTag,
        OpenError::Version(_) => Reject::Version,
        _ => Reject::Malformed,
    })?;
    // An authentic frame claiming the station (or everyone) as its sender is one of the
    // station's own frames sent back: no blimp has id 0 or 255.
    if header.src == STATION_ID || header.src == BROADCAST_ID {
        return Err(Reject::Reflected);
    }
    windows
        .entry(header.src)
        .or_default()
        .accept(header.epoch, header.counter)
        .map_err(|e| match e {
            ReplayError::OldEpoch => Reject::StaleEpoch,
            ReplayError::TooOld | ReplayError::Duplicate => Reject::Replay,
        })?;
    let body = Body::decode(header.kind, body).map_err(|_| Reject::Malformed)?;
    Ok(RadioRx {
        mac: src,
        rssi,
        header,
        body,
    })
}

/// Emit a received frame for the recorder (dropped and counted if the state is behind).
fn tap_rx(io: &LinkIo, src: Mac, rssi: i8, opened: &Result<RadioRx, Reject>, payload: &[u8]) {
    let frame = RawFrame {
        link: io.link,
        dir: FrameDir::Rx,
        mac: src,
        rssi,
        verdict: match opened {
            Ok(_) => FrameVerdict::Accepted,
            Err(why) => FrameVerdict::Rejected(*why),
        },
        bytes: payload.to_vec(),
    };
    if io.inbound.try_send(Inbound::Frame(frame)).is_err() {
        io.drops.rx.fetch_add(1, Ordering::Relaxed);
    }
}

/// Emit a sealed, written frame for the recorder.
fn tap_tx(io: &LinkIo, msg: &HostToDongle) {
    let HostToDongle::Send(req) = msg else { return };
    let frame = RawFrame {
        link: io.link,
        dir: FrameDir::Tx,
        mac: match req.dst {
            Dest::Unicast(mac) => mac,
            Dest::Broadcast => Mac::BROADCAST,
        },
        rssi: 0,
        verdict: FrameVerdict::Sent,
        bytes: req.payload.to_vec(),
    };
    if io.inbound.try_send(Inbound::Frame(frame)).is_err() {
        io.drops.rx.fetch_add(1, Ordering::Relaxed);
    }
}

enum SessionEnd {
    Shutdown,
    Lost(String),
}

/// Read `replay.floors` of `dir`: lines `id epoch next` (`#` comments); a missing file is
/// empty.
pub fn load_floors(dir: &std::path::Path) -> Result<HashMap<RadioId, (u32, u32)>, String> {
    let path = dir.join(FLOORS_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(HashMap::new()),
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    let mut out = HashMap::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Some((id, floor)) = parse_floor(line) else {
            return Err(format!(
                "{}:{}: expected `id epoch next`, found {line:?}",
                path.display(),
                n + 1
            ));
        };
        out.insert(id, floor);
    }
    Ok(out)
}

/// One `id epoch next` line of `replay.floors`.
fn parse_floor(line: &str) -> Option<(RadioId, (u32, u32))> {
    let mut f = line.split_whitespace();
    let id = f.next()?.parse::<RadioId>().ok()?;
    let epoch = f.next()?.parse::<u32>().ok()?;
    let next = f.next()?.parse::<u32>().ok()?;
    f.next().is_none().then_some((id, (epoch, next)))
}

/// Merge `floors` into `replay.floors` of `dir` (the higher floor of each id wins), written
/// atomically.
fn merge_floors(
    dir: &std::path::Path,
    floors: impl Iterator<Item = (RadioId, (u32, u32))>,
) -> Result<(), String> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = LOCK
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let mut all: std::collections::BTreeMap<RadioId, (u32, u32)> =
        load_floors(dir).unwrap_or_default().into_iter().collect();
    for (id, f) in floors {
        let e = all.entry(id).or_insert(f);
        *e = (*e).max(f);
    }
    let mut text = String::from("# blimp radio id, epoch, next counter: replay floors\n");
    for (id, (epoch, next)) in all {
        text.push_str(&format!("{id} {epoch} {next}\n"));
    }
    let path = dir.join(FLOORS_FILE);
    std::fs::create_dir_all(dir)
        .and_then(|_| {
            let tmp = path.with_extension("tmp");
            std::fs::write(&tmp, text).and_then(|_| std::fs::rename(&tmp, &path))
        })
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// Tell the station the link is down, and why.
async fn report_down(io: &LinkIo, reason: String) {
    let _ = io
        .inbound
        .send(Inbound::Down {
            link: io.link,
            reason,
        })
        .await;
}

/// Pin every peer of `pinned` on the dongle (after a connect, or when the dongle rebooted and
/// forgot them).
async fn pin_all(link: &mut DongleLink, pinned: &BTreeSet<Mac>) -> Result<(), LinkError> {
    for &mac in pinned {
        link.send(&HostToDongle::PinPeer { mac }).await?;
    }
    Ok(())
}

/// Wait `d` while the link is down, dropping outbound traffic (it cannot be sent); false when
/// the station shut down.
async fn idle(io: &mut LinkIo, pinned: &mut BTreeSet<Mac>, d: Duration) -> bool {
    let until = Instant::now() + d;
    loop {
        tokio::select! {
            _ = tokio::time::sleep_until(until) => return true,
            o = io.outbound.recv() => match o {
                None => return false,
                Some(Outbound::Pin(mac)) => { pinned.insert(mac); }
                Some(Outbound::Unpin(mac)) => { pinned.remove(&mac); }
                Some(Outbound::Radio(_)) => { io.drops.tx.fetch_add(1, Ordering::Relaxed); }
            },
        }
    }
}

impl Link for NativeLink {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn capabilities(&self) -> Capabilities {
        NATIVE_CAPABILITIES
    }

    fn run(self: Box<Self>, io: LinkIo) -> BoxFuture<'static, ()> {
        Box::pin(self.run_loop(io))
    }
}
