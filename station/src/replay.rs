//! The replay driver: a recording served through the [`Link`] trait, so the swarm state and
//! every API client see it like a live swarm.
//!
//! [`ReplayLink`] reads a recording (`mochi_record::read`) and feeds the swarm state what the
//! live driver fed it: every accepted received frame of `/mochi/frames` as
//! [`Inbound::Radio`] (header and body decoded without the key: the tag was verified when the
//! frame was received live), every rejected one as [`Inbound::Rejected`], and the link events
//! of `/mochi/link` as [`Inbound::Up`], [`Inbound::Down`] and [`Inbound::Stats`]. Frames come
//! at the recorded pace times the speed (0.1–64×); the driver can pause and seek, through the
//! file's index or, for a file that was never finished, the index of one linear scan.
//!
//! Its clock reaches the swarm state as [`Inbound::Replay`]: from then on the state runs on
//! the recording's time (ms since its start), so ages, online timeouts and series keep their
//! recorded meaning at any speed and stand still while paused. A seek sends [`Inbound::Reset`]
//! (the state forgets what the frames told), then the new clock, then a short pre-roll: the
//! last heartbeat of every blimp in the few seconds before the target, so modes and states are
//! right at once; telemetry resumes with the first frame at or after the target.
//!
//! It never transmits: capabilities say `transmit: false` (the swarm state refuses every
//! command that would send), and any outbound message that still reaches it is dropped and
//! counted ([`ReplayControl::dropped`], and the station's tx drop counter).

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use mochi_api::ReplayStatus;
use mochi_proto::auth::peek_header;
use mochi_proto::ids::Mac;
use mochi_proto::radio::{Body, HEADER_LEN, Header, Kind, TAG_LEN};
use mochi_proto::serial::Hello;
use mochi_record::link::{HelloRecord, LinkEventJson, LinkEventKind, RosterMemberRecord};
use mochi_record::read::{Cursor, Message, ReadError, Recording};
use mochi_record::{FrameDir, FrameRecord, FrameVerdict, topics};
use serde_json::Value;
use tokio::sync::{mpsc, oneshot, watch};
use tokio::time::{Instant, MissedTickBehavior};

use crate::config::{Member, Roster};
use crate::link::{BoxFuture, Capabilities, Inbound, Link, LinkIo, RadioRx, Reject, ReplayClock};

/// Slowest replay speed.
pub const MIN_SPEED: f32 = 0.1;
/// Fastest replay speed.
pub const MAX_SPEED: f32 = 64.0;

/// Settings of a replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Initial speed (clamped to 0.1–64).
    pub speed: f32,
    /// Start paused.
    pub paused: bool,
    /// How often the clock is sent to the swarm state while playing.
    pub status_every: Duration,
    /// How far before a seek target the pre-roll looks for heartbeats.
    pub preroll: Duration,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            speed: 1.0,
            paused: false,
            status_every: Duration::from_millis(100),
            preroll: Duration::from_secs(5),
        }
    }
}

/// Why a replay control request failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    /// The speed is outside 0.1–64 (or not a number).
    #[error("replay speed {0} is outside {MIN_SPEED}..={MAX_SPEED}")]
    BadSpeed(f32),
    /// The replay driver is not running any more.
    #[error("the replay has stopped")]
    Stopped,
}

enum Ctl {
    Pause(bool, oneshot::Sender<ReplayStatus>),
    Speed(f32, oneshot::Sender<ReplayStatus>),
    Seek(u64, oneshot::Sender<ReplayStatus>),
}

/// The replay clock, for the driver (in ns of the recording) and the swarm state (in ms of
/// its position) alike: where a replay stands that stood at `anchor` and has run for
/// `elapsed` (the same unit) at `speed`, never past `end`; while not `running` (paused or
/// ended) it stands at `anchor`.
pub fn clock(anchor: u64, elapsed: u64, speed: f32, running: bool, end: u64) -> u64 {
    if !running {
        return anchor;
    }
    let run = elapsed as f64 * f64::from(speed);
    anchor.saturating_add(run as u64).min(end)
}

/// The controls of a running replay (pause, speed, seek, status); cheap to clone.
#[derive(Clone, Debug)]
pub struct ReplayControl {
    tx: mpsc::Sender<Ctl>,
    status: watch::Receiver<ReplayStatus>,
    dropped: Arc<AtomicU64>,
}

impl std::fmt::Debug for Ctl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Ctl::Pause(p, _) => write!(f, "Pause({p})"),
            Ctl::Speed(s, _) => write!(f, "Speed({s})"),
            Ctl::Seek(t, _) => write!(f, "Seek({t})"),
        }
    }
}

impl ReplayControl {
    /// The replay's status (its position as of the last clock update, at most
    /// [`ReplayOptions::status_every`] old while playing).
    pub fn status(&self) -> ReplayStatus {
        self.status.borrow().clone()
    }

    /// A receiver of status updates.
    pub fn watch(&self) -> watch::Receiver<ReplayStatus> {
        self.status.clone()
    }

    /// Outbound messages the driver dropped (nothing is ever transmitted).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    async fn ask(
        &self,
        f: impl FnOnce(oneshot::Sender<ReplayStatus>) -> Ctl,
    ) -> Result<ReplayStatus, ReplayError> {
        let (tx, rx) = oneshot::channel();
        self.tx
            .send(f(tx))
            .await
            .map_err(|_| ReplayError::Stopped)?;
        rx.await.map_err(|_| ReplayError::Stopped)
    }

    /// Pause or play.
    pub async fn pause(&self, paused: bool) -> Result<ReplayStatus, ReplayError> {
        self.ask(|r| Ctl::Pause(paused, r)).await
    }

    /// Set the speed (0.1–64).
    pub async fn speed(&self, speed: f32) -> Result<ReplayStatus, ReplayError> {
        if !(MIN_SPEED..=MAX_SPEED).contains(&speed) {
            return Err(ReplayError::BadSpeed(speed));
        }
        self.ask(|r| Ctl::Speed(speed, r)).await
    }

    /// Jump to `t_ms` from the start of the recording (past the end: the end); answers once
    /// the replay stands there.
    pub async fn seek(&self, t_ms: u64) -> Result<ReplayStatus, ReplayError> {
        self.ask(|r| Ctl::Seek(t_ms, r)).await
    }
}

/// Decodes a sealed radio frame's header and body without checking its tag (the station
/// checked it when the frame was received live; nothing else may rely on this).
pub fn open_unverified(frame: &[u8]) -> Option<(Header, Body)> {
    let h = peek_header(frame).ok()?;
    let body = frame.get(HEADER_LEN..frame.len().checked_sub(TAG_LEN)?)?;
    let b = Body::decode(h.kind, body).ok()?;
    Some((h, b))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Topic {
    Frames,
    Link,
    Other,
}

/// The replay driver (see the module docs).
pub struct ReplayLink {
    name: String,
    rec: Recording,
    opts: ReplayOptions,
    ctl_rx: mpsc::Receiver<Ctl>,
    control: ReplayControl,
    status_tx: watch::Sender<ReplayStatus>,
    kinds: HashMap<u16, Topic>,
}

impl ReplayLink {
    /// Opens `path` for replay.
    pub fn open(path: impl AsRef<Path>, opts: ReplayOptions) -> Result<ReplayLink, ReadError> {
        let rec = Recording::open(path.as_ref())?;
        if let Some(why) = rec.torn() {
            tracing::warn!(file = %path.as_ref().display(), "recording was never finished: {why}; replaying up to its last complete chunk");
        }
        let speed = if opts.speed.is_finite() {
            opts.speed.clamp(MIN_SPEED, MAX_SPEED)
        } else {
            1.0
        };
        let status = ReplayStatus {
            file: path.as_ref().display().to_string(),
            duration_ms: rec.duration_ns() / 1_000_000,
            position_ms: 0,
            start_unix_ms: rec.start_ns() / 1_000_000,
            speed,
            paused: opts.paused,
            indexed: rec.indexed(),
            ended: false,
        };
        let (status_tx, status_rx) = watch::channel(status);
        let (tx, ctl_rx) = mpsc::channel(16);
        let control = ReplayControl {
            tx,
            status: status_rx,
            dropped: Arc::new(AtomicU64::new(0)),
        };
        let name = format!(
            "replay:{}",
            path.as_ref()
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default()
        );
        Ok(ReplayLink {
            name,
            rec,
            opts: ReplayOptions { speed, ..opts },
            ctl_rx,
            control,
            status_tx,
            kinds: HashMap::new(),
        })
    }

    /// Its controls (also reachable through the station: `StationHandle::replay`).
    pub fn control(&self) -> ReplayControl {
        self.control.clone()
    }

    /// The status before it runs.
    pub fn status(&self) -> ReplayStatus {
        self.control.status()
    }

    /// The recording.
    pub fn recording(&self) -> &Recording {
        &self.rec
    }

    /// The roster the recording was made with (its `roster` metadata), if it has one.
    pub fn roster(&self) -> Option<Roster> {
        roster_from_metadata(&self.rec)
    }

    fn topic(&mut self, channel: u16) -> Topic {
        if let Some(t) = self.kinds.get(&channel) {
            return *t;
        }
        let t = match self.rec.channel(channel) {
            Some(c) if c.topic == topics::FRAMES => Topic::Frames,
            Some(c) if c.topic == topics::LINK => Topic::Link,
            Some(_) => Topic::Other,
            // Not known yet (an unfinished file): decide when it is.
            None => return Topic::Other,
        };
        self.kinds.insert(channel, t);
        t
    }

    /// What the live driver delivered for this recorded message.
    fn inbound(&mut self, link: usize, m: &Message) -> Option<Inbound> {
        match self.topic(m.channel) {
            Topic::Frames => frame_inbound(&m.data),
            Topic::Link => link_inbound(link, &m.data),
            Topic::Other => None,
        }
    }

    fn next_message(&mut self, cursor: &mut Cursor) -> Option<Message> {
        loop {
            match cursor.next(&mut self.rec)? {
                Ok(m) => return Some(m),
                Err(e) => tracing::warn!("replay: skipping a damaged part of the recording: {e}"),
            }
        }
    }

    async fn run_loop(mut self, mut io: LinkIo) {
        let start = self.rec.start_ns();
        let end = self.rec.end_ns();
        let mut st = self.control.status();
        let mut cursor = self.rec.cursor(start);
        let mut pending: Option<Message> = None;
        // The recording's time (ns since the Unix epoch) at the wall instant `anchor_at`.
        let mut anchor_ns = start;
        let mut anchor_at = Instant::now();
        let mut tick = tokio::time::interval(self.opts.status_every);
        tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let pos_at = |st: &ReplayStatus, anchor_ns: u64, anchor_at: Instant, now: Instant| -> u64 {
            let run = u64::try_from(now.saturating_duration_since(anchor_at).as_nanos())
                .unwrap_or(u64::MAX);
            clock(anchor_ns, run, st.speed, !(st.paused || st.ended), end)
        };
        let publish =
            |st: &mut ReplayStatus, pos: u64, io: &LinkIo, tx: &watch::Sender<ReplayStatus>| {
                st.position_ms = pos.saturating_sub(start) / 1_000_000;
                tx.send_replace(st.clone());
                // The clock matters more than a frame: never dropped silently, but never blocking.
                if io.inbound.try_send(Inbound::Replay(clock_of(st))).is_err() {
                    io.drops.rx.fetch_add(1, Ordering::Relaxed);
                }
            };
        let _ = io.inbound.send(Inbound::Replay(clock_of(&st))).await;
        loop {
            if pending.is_none() && !st.ended {
                pending = self.next_message(&mut cursor);
                if pending.is_none() {
                    st.ended = true;
                    anchor_ns = end;
                    publish(&mut st, end, &io, &self.status_tx);
                }
            }
            let due = match (&pending, st.paused || st.ended) {
                (Some(m), false) => {
                    let ahead =
                        m.log_time.saturating_sub(anchor_ns) as f64 / 1e9 / f64::from(st.speed);
                    Some(anchor_at + Duration::from_secs_f64(ahead.min(1e6)))
                }
                _ => None,
            };
            tokio::select! {
                biased;
                c = self.ctl_rx.recv() => {
                    let Some(c) = c else { continue };
                    let now = Instant::now();
                    let pos = pos_at(&st, anchor_ns, anchor_at, now);
                    match c {
                        Ctl::Pause(p, reply) => {
                            anchor_ns = pos;
                            anchor_at = now;
                            st.paused = p;
                            publish(&mut st, pos, &io, &self.status_tx);
                            let _ = reply.send(st.clone());
                        }
                        Ctl::Speed(s, reply) => {
                            anchor_ns = pos;
                            anchor_at = now;
                            st.speed = s;
                            publish(&mut st, pos, &io, &self.status_tx);
                            let _ = reply.send(st.clone());
                        }
                        Ctl::Seek(t_ms, reply) => {
                            let target = start.saturating_add(t_ms.saturating_mul(1_000_000)).min(end);
                            let _ = io.inbound.send(Inbound::Reset).await;
                            st.ended = false;
                            anchor_ns = target;
                            publish(&mut st, target, &io, &self.status_tx);
                            let from = target.saturating_sub(self.opts.preroll.as_nanos() as u64).max(start);
                            cursor = self.rec.cursor(from);
                            pending = None;
                            let mut last_hb: HashMap<[u8; 6], (u64, Inbound)> = HashMap::new();
                            while let Some(m) = self.next_message(&mut cursor) {
                                if m.log_time >= target {
                                    pending = Some(m);
                                    break;
                                }
                                if self.topic(m.channel) == Topic::Frames
                                    && let Some((mac, Inbound::Radio(rx))) = frame_inbound(&m.data).map(|i| (frame_mac(&m.data), i))
                                    && rx.header.kind == Kind::Heartbeat as u8
                                {
                                    last_hb.insert(mac, (m.log_time, Inbound::Radio(rx)));
                                }
                            }
                            let mut pre: Vec<_> = last_hb.into_values().collect();
                            pre.sort_by_key(|(t, _)| *t);
                            for (_, ev) in pre {
                                let _ = io.inbound.send(ev).await;
                            }
                            // The pre-roll took time: the clock starts now.
                            anchor_at = Instant::now();
                            let _ = reply.send(st.clone());
                        }
                    }
                }
                o = io.outbound.recv() => {
                    if o.is_none() {
                        return;
                    }
                    self.control.dropped.fetch_add(1, Ordering::Relaxed);
                    io.drops.tx.fetch_add(1, Ordering::Relaxed);
                }
                _ = async { if let Some(d) = due { tokio::time::sleep_until(d).await } }, if due.is_some() => {
                    // Everything due by now, in order (bounded per wake-up).
                    let now = Instant::now();
                    for _ in 0..1024 {
                        let Some(m) = pending.take() else { break };
                        let ahead = m.log_time.saturating_sub(anchor_ns) as f64 / 1e9 / f64::from(st.speed);
                        if anchor_at + Duration::from_secs_f64(ahead.min(1e6)) > now {
                            pending = Some(m);
                            break;
                        }
                        if let Some(ev) = self.inbound(io.link, &m)
                            && io.inbound.send(ev).await.is_err()
                        {
                            return;
                        }
                        pending = self.next_message(&mut cursor);
                        if pending.is_none() {
                            st.ended = true;
                            anchor_ns = end;
                            publish(&mut st, end, &io, &self.status_tx);
                            break;
                        }
                    }
                }
                _ = tick.tick() => {
                    if !st.paused && !st.ended {
                        let pos = pos_at(&st, anchor_ns, anchor_at, Instant::now());
                        publish(&mut st, pos, &io, &self.status_tx);
                    }
                }
            }
        }
    }
}

/// The clock the swarm state runs on, out of a status.
fn clock_of(st: &ReplayStatus) -> ReplayClock {
    ReplayClock {
        duration_ms: st.duration_ms,
        position_ms: st.position_ms,
        speed: st.speed,
        paused: st.paused,
        ended: st.ended,
    }
}

fn frame_mac(data: &[u8]) -> [u8; 6] {
    FrameRecord::decode(data).map(|f| f.mac).unwrap_or([0; 6])
}

/// A recorded frame as the live driver delivered it (`None` for transmitted frames).
fn frame_inbound(data: &[u8]) -> Option<Inbound> {
    let f = FrameRecord::decode(data).ok()?;
    if f.dir != FrameDir::Rx {
        return None;
    }
    let mac = Mac(f.mac);
    let why = match f.verdict {
        FrameVerdict::Accepted => {
            let (header, body) = open_unverified(&f.payload)?;
            return Some(Inbound::Radio(RadioRx {
                mac,
                rssi: f.rssi,
                header,
                body,
            }));
        }
        FrameVerdict::BadTag => Reject::BadTag,
        FrameVerdict::Replay => Reject::Replay,
        FrameVerdict::Version => Reject::Version,
        FrameVerdict::OtherSwarm => Reject::OtherSwarm,
        FrameVerdict::Malformed => Reject::Malformed,
        FrameVerdict::Sent => return None,
    };
    Some(Inbound::Rejected {
        link: 0,
        mac,
        id: mochi_proto::auth::peek_header(&f.payload)
            .ok()
            .map(|h| h.src),
        why,
    })
}

/// A recorded link event as the live driver delivered it.
fn link_inbound(link: usize, data: &[u8]) -> Option<Inbound> {
    let ev = LinkEventJson::decode(data).ok()?;
    match ev.event {
        LinkEventKind::Up => {
            let hello = hello_of(&ev.hello?)?;
            let name = ev.name.unwrap_or_else(|| "replay".into());
            Some(Inbound::Up { link, hello, name })
        }
        LinkEventKind::Down => Some(Inbound::Down {
            link,
            reason: ev.reason.unwrap_or_default(),
        }),
        LinkEventKind::Incompatible => Some(Inbound::Incompatible {
            link,
            error: ev.error.unwrap_or_default(),
        }),
        LinkEventKind::Stats => {
            let stats = serde_json::from_value(ev.stats?).ok()?;
            Some(Inbound::Stats { link, stats })
        }
        LinkEventKind::Log | LinkEventKind::SendStatus | LinkEventKind::BadFrames => None,
    }
}

/// A dongle's Hello out of its record.
fn hello_of(h: &HelloRecord) -> Option<Hello> {
    let [a, b, c] = h.fw_version;
    Some(Hello {
        proto_major: h.proto_major,
        proto_minor: h.proto_minor,
        fw_version: (a, b, c),
        mac: h.mac.parse().ok()?,
        channel: h.channel,
        peer_slots: h.peer_slots,
    })
}

/// The roster of a recording's `roster` metadata record (`None` without one).
pub fn roster_from_metadata(rec: &Recording) -> Option<Roster> {
    let m = rec.metadata_named(topics::META_ROSTER)?;
    // One JSON value per member, or the whole roster as TOML/JSON under one key.
    if let Some(text) = m.values.get("toml")
        && let Ok(r) = Roster::parse("<recording roster>", text)
    {
        return Some(r);
    }
    let swarm = m
        .values
        .get("swarm")
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let mut roster = Roster::empty(swarm);
    for (k, v) in &m.values {
        let Ok(j) = serde_json::from_str::<Value>(v) else {
            continue;
        };
        let members: Vec<Value> = match j {
            Value::Array(a) => a,
            Value::Object(_) => vec![j],
            _ => continue,
        };
        for mv in members {
            let Ok(rec) = serde_json::from_value::<RosterMemberRecord>(mv) else {
                continue;
            };
            let name = rec.name.unwrap_or_else(|| k.clone());
            let Ok(mac) = rec.mac.parse() else {
                continue;
            };
            let (id, channel) = (rec.id, rec.channel);
            let _ = roster.add(Member {
                name,
                id,
                mac,
                channel,
            });
        }
    }
    Some(roster)
}

impl Link for ReplayLink {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            transmit: false,
            leases: false,
            confirmations: false,
            read_back: false,
            commit: false,
            seek: true,
            authenticated: true,
            ..Default::default()
        }
    }

    fn run(self: Box<Self>, io: LinkIo) -> BoxFuture<'static, ()> {
        Box::pin(self.run_loop(io))
    }
}

#[cfg(test)]
mod clock_tests {
    use super::clock;

    #[test]
    fn the_replay_clock_runs_at_its_speed_stands_when_paused_and_stops_at_the_end() {
        assert_eq!(clock(1_000, 500, 1.0, true, 10_000), 1_500);
        assert_eq!(clock(1_000, 500, 4.0, true, 10_000), 3_000);
        assert_eq!(clock(1_000, 500, 0.1, true, 10_000), 1_050);
        assert_eq!(clock(1_000, 500, 4.0, false, 10_000), 1_000, "paused");
        assert_eq!(clock(1_000, 60_000, 64.0, true, 10_000), 10_000, "the end");
        assert_eq!(
            clock(u64::MAX - 5, u64::MAX, 64.0, true, u64::MAX),
            u64::MAX
        );
    }
}
