//! The recorder actor: one MCAP file per station run (`docs/recording.md`).
//!
//! The station actor hands it what crosses the station — raw radio frames
//! ([`Inbound::Frame`]), decoded telemetry, heartbeats and camera grids, link events, API
//! commands and their results, events, and a snapshot twice a second — over a bounded
//! channel with `try_send` (never blocking the swarm state: what does not fit is counted in
//! [`RecordingStatus::dropped`]). The recorder runs on its own thread (it does blocking file
//! I/O and compression) and writes with [`mochi_record::Writer`]: zstd chunks, flushed about
//! every second, so a killed station leaves a file readable up to its last flush.
//!
//! A write error (a full disk) stops the recording for good: the status turns to `error`
//! (the station logs an error event), messages are then discarded, and flying goes on.
//! Embedders add their own channels with [`RecorderHandle::add_channel`] (the cli adds the
//! twin's ground truth as a `foxglove.SceneUpdate`). [`Recorder::finish`] writes the summary.
//!
//! The recorder's channel registry is the one source of channels, schemas and messages for
//! every sink: the MCAP file and, with [`RecordConfig::live`], a live view
//! ([`LiveSink`], the Foxglove WebSocket server of [`crate::foxglove`]). Each message is
//! serialised once and handed to both; a live sink must never block. A live view works
//! without a file too ([`RecordTarget::Off`], e.g. on a replay).

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU16, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use mochi_api::{self as api, RecordingStatus, RpcError};
use mochi_proto::ids::Mac;
use mochi_proto::radio::Body;
use mochi_record::link::{HelloRecord, LinkEventJson, LinkEventKind, RosterMemberRecord};
use mochi_record::{ChannelId, ChannelSpec, Writer, WriterOptions, schemas, topics};
use schemars::JsonSchema;
use serde::Serialize;
use serde_json::Value;
use tokio::sync::oneshot;

use crate::config::Roster;
use crate::link::{FrameDir, FrameVerdict, Inbound, RadioRx, RawFrame, Reject};

/// Default recording folder (relative to the working directory).
pub const DEFAULT_DIR: &str = "recordings";
/// Default capacity of the station → recorder channel (messages).
pub const QUEUE_CAP: usize = 65_536;

/// Time now, ns since the Unix epoch.
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// `mochi-YYYYmmdd-HHMMSS.mcap` for a time in seconds since the Unix epoch (UTC).
pub fn file_name_for(unix_secs: u64) -> String {
    let days = (unix_secs / 86_400) as i64;
    let rem = unix_secs % 86_400;
    let (y, m, d) = civil_from_days(days);
    format!(
        "mochi-{y:04}{m:02}{d:02}-{:02}{:02}{:02}.mcap",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Gregorian date of a day count since 1970-01-01.
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// A byte sink a test hands the recorder instead of a file (e.g. one that fails after N
/// bytes, to play a full disk).
pub type Sink = Box<dyn Write + Send>;

/// Where a recording goes.
#[derive(Clone)]
pub enum RecordTarget {
    /// A new file in this folder, named [`file_name_for`] the start time (`-2`, `-3`, … when
    /// that name is taken).
    Dir(PathBuf),
    /// Exactly this file (created or truncated).
    File(PathBuf),
    /// A sink, shown as `label` in the status (taken by the first recorder that starts).
    Sink {
        /// Shown as the path.
        label: String,
        /// The sink.
        sink: Arc<Mutex<Option<Sink>>>,
    },
    /// No file: only the live view ([`RecordConfig::live`]) is fed.
    Off,
}

impl fmt::Debug for RecordTarget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RecordTarget::Dir(p) => f.debug_tuple("Dir").field(p).finish(),
            RecordTarget::File(p) => f.debug_tuple("File").field(p).finish(),
            RecordTarget::Sink { label, .. } => f.debug_tuple("Sink").field(label).finish(),
            RecordTarget::Off => f.write_str("Off"),
        }
    }
}

/// How the station records (`StationOptions::record`).
#[derive(Debug, Clone)]
pub struct RecordConfig {
    /// Where.
    pub target: RecordTarget,
    /// Writer settings (flush period, compression).
    pub writer: WriterOptions,
    /// Snapshot period (`/mochi/snapshot` and the per-blimp `/link` channels).
    pub snapshot_every: Duration,
    /// Channel capacity, messages.
    pub queue: usize,
    /// A live view fed the same channels and messages as the file (`None`: file only).
    pub live: Option<Live>,
}

/// A live view of the recorder's channels: the second sink of its registry.
pub trait LiveSink: Send + Sync {
    /// Channel `id` (unique for the run) was added.
    fn add_channel(&self, id: ChannelId, spec: &ChannelSpec);
    /// A message on channel `id` at `t_ns` (ns since the Unix epoch). Must never block:
    /// what a client cannot take is dropped and counted.
    fn log(&self, id: ChannelId, t_ns: u64, data: &[u8]);
    /// Clients, messages sent and dropped, for the station's status.
    fn status(&self) -> api::FoxgloveStatus;
}

/// A shared [`LiveSink`].
#[derive(Clone)]
pub struct Live(pub Arc<dyn LiveSink>);

impl fmt::Debug for Live {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_tuple("Live").field(&self.0.status().addr).finish()
    }
}

impl RecordConfig {
    /// Record into a new file in `dir`, with the default settings.
    pub fn in_dir(dir: impl Into<PathBuf>) -> Self {
        RecordConfig {
            target: RecordTarget::Dir(dir.into()),
            writer: WriterOptions::default(),
            snapshot_every: Duration::from_millis(500),
            queue: QUEUE_CAP,
            live: None,
        }
    }

    /// No file, only `live` (a live view of a replay).
    pub fn live_only(live: Live) -> Self {
        RecordConfig {
            target: RecordTarget::Off,
            live: Some(live),
            ..Self::in_dir(DEFAULT_DIR)
        }
    }

    /// Record into `sink` (tests).
    pub fn to_sink(label: &str, sink: Sink) -> Self {
        RecordConfig {
            target: RecordTarget::Sink {
                label: label.into(),
                sink: Arc::new(Mutex::new(Some(sink))),
            },
            ..Self::in_dir(DEFAULT_DIR)
        }
    }
}

/// Facts about the run, written as the `station` and `roster` metadata.
#[derive(Debug, Clone, Default)]
pub struct StartInfo {
    /// Station version.
    pub version: String,
    /// Station epoch.
    pub epoch: u32,
    /// Link (driver) names, by link index.
    pub links: Vec<String>,
    /// The roster (never a key: the roster holds none).
    pub roster: Roster,
}

/// Why a recording could not start.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The folder or file could not be created.
    #[error("cannot create the recording {path}: {source}")]
    Create {
        /// The path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The MCAP header could not be written.
    #[error(transparent)]
    Record(#[from] mochi_record::RecordError),
    /// The sink was already taken.
    #[error("the recording sink was already used")]
    SinkTaken,
    /// The recorder thread could not start.
    #[error("cannot start the recorder thread: {0}")]
    Thread(std::io::Error),
}

/// What the station hands the recorder.
pub(crate) enum Msg {
    Frame {
        t_ns: u64,
        frame: RawFrame,
    },
    Radio {
        t_ns: u64,
        rx: RadioRx,
    },
    Link {
        t_ns: u64,
        ev: Inbound,
    },
    /// One API request, as the client sent it (`docs/recording.md`).
    Command {
        t_ns: u64,
        id: u64,
        client: u64,
        client_name: String,
        method: String,
        params: Value,
    },
    CommandResult {
        t_ns: u64,
        id: u64,
        result: Result<Value, RpcError>,
    },
    Event {
        t_ns: u64,
        event: api::Event,
    },
    Snapshot {
        t_ns: u64,
        snap: Arc<api::SwarmSnapshot>,
    },
    Roster(Roster),
    AddExtra {
        key: u16,
        topic: String,
        schema_name: String,
        schema_json: String,
    },
    Extra {
        key: u16,
        t_ns: u64,
        data: Vec<u8>,
    },
    Finish(oneshot::Sender<RecordingStatus>),
}

struct Shared {
    status: Mutex<RecordingStatus>,
    dropped: AtomicU64,
    /// The file is being written.
    recording: AtomicBool,
    /// The worker runs for a live view (until finished).
    live: AtomicBool,
    live_sink: Option<Live>,
    /// A file was asked for (not [`RecordTarget::Off`]).
    has_file: bool,
}

impl Shared {
    fn new(label: String, has_file: bool, live: Option<Live>) -> Arc<Shared> {
        Arc::new(Shared {
            status: Mutex::new(RecordingStatus {
                path: label,
                state: if has_file { "recording" } else { "off" }.into(),
                ..Default::default()
            }),
            dropped: AtomicU64::new(0),
            recording: AtomicBool::new(has_file),
            live: AtomicBool::new(live.is_some()),
            live_sink: live,
            has_file,
        })
    }

    fn accepting(&self) -> bool {
        self.recording.load(Ordering::Relaxed) || self.live.load(Ordering::Relaxed)
    }
}

/// A cheap, cloneable handle to feed a running recorder.
#[derive(Clone)]
pub struct RecorderHandle {
    tx: SyncSender<Msg>,
    shared: Arc<Shared>,
    next_extra: Arc<AtomicU16>,
}

impl RecorderHandle {
    /// Queue a message; counts a drop when the recorder is behind. False when dropped.
    pub(crate) fn send(&self, m: Msg) -> bool {
        if !self.shared.accepting() {
            return false;
        }
        match self.tx.try_send(m) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    }

    /// The current status (path, size, messages, state).
    pub fn status(&self) -> RecordingStatus {
        let mut s = match self.shared.status.lock() {
            Ok(g) => g.clone(),
            Err(p) => p.into_inner().clone(),
        };
        s.dropped = self.shared.dropped.load(Ordering::Relaxed);
        s
    }

    /// Whether the recorder is still writing its file.
    pub fn is_recording(&self) -> bool {
        self.shared.recording.load(Ordering::Relaxed)
    }

    /// Whether it still takes messages (for its file or its live view).
    pub fn is_open(&self) -> bool {
        self.shared.accepting()
    }

    /// Whether this run has a file (the status is then the station's `recording`).
    pub fn has_file(&self) -> bool {
        self.shared.has_file
    }

    /// The live view's counters, when there is one.
    pub fn live_status(&self) -> Option<api::FoxgloveStatus> {
        self.shared.live_sink.as_ref().map(|l| l.0.status())
    }

    /// A channel of the embedder's own, JSON with a JSON Schema (e.g. [`topics::SIM_SCENE`]
    /// as [`topics::SCHEMA_SCENE_UPDATE`] with [`schemas::SCENE_UPDATE`]).
    pub fn add_channel(&self, topic: &str, schema_name: &str, schema_json: &str) -> ExtraChannel {
        let key = self.next_extra.fetch_add(1, Ordering::Relaxed);
        let m = Msg::AddExtra {
            key,
            topic: topic.into(),
            schema_name: schema_name.into(),
            schema_json: schema_json.into(),
        };
        // Registration must not be lost: wait for room (the queue drains continuously).
        if self.shared.accepting() {
            let _ = self.tx.send(m);
        }
        ExtraChannel {
            key,
            handle: self.clone(),
        }
    }
}

/// A channel an embedder added ([`RecorderHandle::add_channel`]).
#[derive(Clone)]
pub struct ExtraChannel {
    key: u16,
    handle: RecorderHandle,
}

impl ExtraChannel {
    /// Record `value` at `t_ns` (ns since the Unix epoch). False when it was dropped (the
    /// recorder is behind or stopped).
    pub fn log<T: Serialize + ?Sized>(&self, t_ns: u64, value: &T) -> bool {
        let Ok(data) = serde_json::to_vec(value) else {
            return false;
        };
        self.handle.send(Msg::Extra {
            key: self.key,
            t_ns,
            data,
        })
    }

    /// Whether the recorder still takes messages (an embedder's publisher may stop when it
    /// does not).
    pub fn is_open(&self) -> bool {
        self.handle.is_open()
    }
}

/// A running recorder: its handle and its thread.
pub struct Recorder {
    handle: RecorderHandle,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Recorder {
    /// Open the target and start the recorder thread.
    pub fn start(cfg: &RecordConfig, info: StartInfo) -> Result<Recorder, RecorderError> {
        let start = now_ns();
        let (label, sink): (String, Option<Sink>) = match &cfg.target {
            RecordTarget::Dir(dir) => {
                let path = fresh_path(dir, start / 1_000_000_000)?;
                let f = create(&path)?;
                (path.display().to_string(), Some(f))
            }
            RecordTarget::File(path) => {
                if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(d).map_err(|e| RecorderError::Create {
                        path: d.display().to_string(),
                        source: e,
                    })?;
                }
                (path.display().to_string(), Some(create(path)?))
            }
            RecordTarget::Sink { label, sink } => {
                let s = match sink.lock() {
                    Ok(mut g) => g.take(),
                    Err(p) => p.into_inner().take(),
                };
                (label.clone(), Some(s.ok_or(RecorderError::SinkTaken)?))
            }
            RecordTarget::Off => (String::new(), None),
        };
        let writer = match sink {
            Some(s) => Some(Writer::new(s, cfg.writer.clone())?),
            None => None,
        };
        let (tx, rx) = sync_channel(cfg.queue.max(16));
        let shared = Shared::new(label, writer.is_some(), cfg.live.clone());
        let mut worker = Worker::new(writer, shared.clone(), info.roster.clone());
        worker.begin(start, &info);
        let thread = std::thread::Builder::new()
            .name("mochi-recorder".into())
            .spawn(move || worker.run(rx))
            .map_err(RecorderError::Thread)?;
        Ok(Recorder {
            handle: RecorderHandle {
                tx,
                shared,
                next_extra: Arc::new(AtomicU16::new(0)),
            },
            thread: Some(thread),
        })
    }

    /// A handle to feed it.
    pub fn handle(&self) -> RecorderHandle {
        self.handle.clone()
    }

    /// Write everything queued, the summary and the footer; the final status.
    pub async fn finish(mut self) -> RecordingStatus {
        let (tx, rx) = oneshot::channel();
        let sender = self.handle.tx.clone();
        let sent = tokio::task::spawn_blocking(move || sender.send(Msg::Finish(tx)).is_ok())
            .await
            .unwrap_or(false);
        if sent {
            let _ = rx.await;
        }
        if let Some(t) = self.thread.take() {
            let _ = tokio::task::spawn_blocking(move || t.join()).await;
        }
        self.handle.status()
    }
}

fn create(path: &Path) -> Result<Sink, RecorderError> {
    let f = std::fs::File::create(path).map_err(|e| RecorderError::Create {
        path: path.display().to_string(),
        source: e,
    })?;
    Ok(Box::new(std::io::BufWriter::with_capacity(256 * 1024, f)))
}

fn fresh_path(dir: &Path, unix_secs: u64) -> Result<PathBuf, RecorderError> {
    std::fs::create_dir_all(dir).map_err(|e| RecorderError::Create {
        path: dir.display().to_string(),
        source: e,
    })?;
    let name = file_name_for(unix_secs);
    let mut p = dir.join(&name);
    let stem = name.trim_end_matches(".mcap").to_string();
    let mut k = 2;
    while p.exists() {
        p = dir.join(format!("{stem}-{k}.mcap"));
        k += 1;
    }
    Ok(p)
}

/// The channels every run opens up front: (topic, schema name).
const FIXED: [(&str, &str); 7] = [
    (topics::FRAMES, topics::SCHEMA_FRAME),
    (topics::LINK, topics::SCHEMA_LINK_EVENT),
    (topics::COMMANDS, topics::SCHEMA_COMMAND),
    (topics::EVENTS, topics::SCHEMA_LOG),
    (topics::SNAPSHOT, topics::SCHEMA_SNAPSHOT),
    (topics::SCENE, topics::SCHEMA_SCENE_UPDATE),
    (topics::TRANSFORMS, topics::SCHEMA_FRAME_TRANSFORM),
];

/// The recorded form of a radio header (read without the key).
fn radio_header(h: &mochi_proto::radio::Header) -> mochi_record::RadioHeader {
    mochi_record::RadioHeader {
        proto: h.proto,
        kind: match mochi_proto::radio::Kind::from_u8(h.kind) {
            Some(k) => format!("{k:?}"),
            None => h.kind.to_string(),
        },
        swarm: h.swarm,
        src: h.src,
        dst: h.dst,
        epoch: h.epoch,
        counter: h.counter,
        seq: h.seq,
        ack: h.ack,
        ack_bits: h.ack_bits,
    }
}

/// Appends the `/mochi/frames` record of one raw frame to `out`: `mochi.Frame` JSON with the
/// radio header as read without the key (absent when it does not read) and the sealed
/// frame `bytes` base64. Returns the header's sequence number, the message's MCAP
/// `sequence`, when the header reads.
pub fn frame_json(
    out: &mut Vec<u8>,
    dir: mochi_record::FrameDir,
    link: u8,
    mac: [u8; 6],
    rssi: i8,
    verdict: mochi_record::FrameVerdict,
    bytes: &[u8],
) -> Result<Option<u32>, serde_json::Error> {
    let header = mochi_proto::auth::peek_header(bytes).ok();
    mochi_record::frame::encode_json_parts(
        out,
        dir,
        link,
        mac,
        rssi,
        verdict,
        header.as_ref().map(radio_header),
        bytes,
    )?;
    Ok(header.map(|h| u32::from(h.seq)))
}

fn verdict(v: FrameVerdict) -> mochi_record::FrameVerdict {
    use mochi_record::FrameVerdict as V;
    match v {
        FrameVerdict::Accepted => V::Accepted,
        FrameVerdict::Sent => V::Sent,
        FrameVerdict::Rejected(Reject::BadTag) => V::BadTag,
        FrameVerdict::Rejected(Reject::Replay) => V::Replay,
        FrameVerdict::Rejected(Reject::Version) => V::Version,
        FrameVerdict::Rejected(Reject::OtherSwarm) => V::OtherSwarm,
        FrameVerdict::Rejected(Reject::Malformed) => V::Malformed,
        // The recording's verdicts are coarser: these are replays of authentic frames.
        FrameVerdict::Rejected(
            Reject::StaleEpoch | Reject::Reflected | Reject::WrongMac | Reject::UnknownSender,
        ) => V::Replay,
    }
}

/// The `foxglove.Log` level of a station event level.
pub fn log_level(level: &str) -> u8 {
    match level {
        "debug" => 1,
        "info" => 2,
        "warn" | "warning" => 3,
        "error" => 4,
        "fatal" => 5,
        _ => 0,
    }
}

/// The `/mochi/link` JSON of a link event (`None` for what is not one).
pub fn link_event_json(ev: &Inbound) -> Option<LinkEventJson> {
    use LinkEventKind as K;
    Some(match ev {
        Inbound::Up { link, hello, name } => LinkEventJson {
            name: Some(name.clone()),
            hello: Some(HelloRecord {
                mac: hello.mac.to_string(),
                channel: hello.channel,
                proto_major: hello.proto_major,
                proto_minor: hello.proto_minor,
                fw_version: [hello.fw_version.0, hello.fw_version.1, hello.fw_version.2],
                peer_slots: hello.peer_slots,
            }),
            ..LinkEventJson::new(Some(*link), K::Up)
        },
        Inbound::Down { link, reason } => LinkEventJson {
            reason: Some(reason.clone()),
            ..LinkEventJson::new(Some(*link), K::Down)
        },
        Inbound::Incompatible { link, error } => LinkEventJson {
            error: Some(error.clone()),
            ..LinkEventJson::new(Some(*link), K::Incompatible)
        },
        Inbound::Stats { link, stats } => LinkEventJson {
            stats: Some(serde_json::to_value(stats).unwrap_or(Value::Null)),
            ..LinkEventJson::new(Some(*link), K::Stats)
        },
        Inbound::Log { link, level, text } => LinkEventJson {
            level: Some(format!("{level:?}").to_lowercase()),
            text: Some(text.clone()),
            ..LinkEventJson::new(Some(*link), K::Log)
        },
        Inbound::SendStatus { tag, status } => LinkEventJson {
            tag: Some(*tag),
            status: Some(format!("{status:?}")),
            ..LinkEventJson::new(None, K::SendStatus)
        },
        Inbound::BadFrames { count } => LinkEventJson {
            count: Some(*count),
            ..LinkEventJson::new(None, K::BadFrames)
        },
        _ => return None,
    })
}

/// The JSON of a decoded blimp body on its per-blimp topic kind, `None` for other bodies.
pub fn body_json(body: &Body) -> Option<(&'static str, Value)> {
    let r = match body {
        Body::Telemetry(t) => (topics::BLIMP_TELEMETRY, serde_json::to_value(t)),
        Body::Heartbeat(h) => (topics::BLIMP_HEARTBEAT, serde_json::to_value(h)),
        Body::CameraGrid(c) => (topics::BLIMP_CAMERA, serde_json::to_value(c)),
        _ => return None,
    };
    r.1.ok().map(|v| (r.0, v))
}

/// `mochi.BlimpLink` (`/blimp/<b>/link`): a blimp's link health, at the snapshot rate.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct BlimpLinkJson {
    /// Heard within the offline timeout.
    pub online: bool,
    /// Index of the link that reaches it.
    pub link: Option<usize>,
    /// Received-frame loss, 0..1.
    pub rx_loss: f32,
    /// Sent-frame loss, 0..1.
    pub tx_loss: f32,
    /// Last RSSI, dBm.
    pub rssi: Option<i8>,
    /// Frames that failed authentication.
    pub mac_fail: u32,
    /// Frames received.
    pub rx_frames: u64,
    /// Frames sent.
    pub tx_frames: u64,
    /// Age of the last frame, ms.
    pub age_ms: Option<u64>,
    /// Duplicates received.
    pub duplicates: u64,
}

/// The `/blimp/<b>/link` JSON of a blimp view.
pub fn blimp_link_json(b: &api::BlimpView) -> BlimpLinkJson {
    BlimpLinkJson {
        online: b.online,
        link: b.link_index,
        rx_loss: b.link.rx_loss,
        tx_loss: b.link.tx_loss,
        rssi: b.link.rssi,
        mac_fail: b.link.mac_fail,
        rx_frames: b.link.rx_frames,
        tx_frames: b.link.tx_frames,
        age_ms: b.link.age_ms,
        duplicates: b.link.duplicates,
    }
}

/// The schema text of a channel's schema name: Foxglove's official schema, or the one derived
/// from the Rust type of a mochi channel; `None` for an unknown name.
pub fn schema_text(name: &str) -> Option<String> {
    use mochi_proto::radio::{CameraGrid, Heartbeat, Telemetry};
    if let Some(s) = schemas::foxglove(name) {
        return Some(s.to_string());
    }
    Some(match name {
        topics::SCHEMA_FRAME => schemas::frame(),
        topics::SCHEMA_LINK_EVENT => schemas::derived::<LinkEventJson>(name),
        topics::SCHEMA_BLIMP_LINK => schemas::derived::<BlimpLinkJson>(name),
        topics::SCHEMA_TELEMETRY => schemas::derived::<Telemetry>(name),
        topics::SCHEMA_HEARTBEAT => schemas::derived::<Heartbeat>(name),
        topics::SCHEMA_CAMERA => schemas::derived::<CameraGrid>(name),
        topics::SCHEMA_COMMAND => schemas::derived::<api::CommandAudit>(name),
        topics::SCHEMA_SNAPSHOT => schemas::derived::<api::SwarmSnapshot>(name),
        _ => return None,
    })
}

/// The channel registry: every channel of the run, by id, as every sink sees it.
#[derive(Default)]
struct Registry {
    specs: Vec<ChannelSpec>,
    by_topic: HashMap<String, ChannelId>,
    /// The MCAP writer's channel of each registry channel (`None`: not in the file).
    mcap: Vec<Option<ChannelId>>,
}

struct Worker {
    writer: Option<Writer<Sink>>,
    live: Option<Live>,
    registry: Registry,
    shared: Arc<Shared>,
    names: HashMap<Mac, String>,
    blimp_channels: HashMap<(Mac, &'static str), ChannelId>,
    label_channels: HashMap<(String, &'static str), ChannelId>,
    extras: HashMap<u16, ChannelId>,
    clients: HashMap<u64, String>,
    methods: HashMap<u64, (u64, String)>,
    frame_buf: Vec<u8>,
    since_status: u32,
}

impl Worker {
    fn new(writer: Option<Writer<Sink>>, shared: Arc<Shared>, roster: Roster) -> Self {
        let mut w = Worker {
            writer,
            live: shared.live_sink.clone(),
            registry: Registry::default(),
            shared,
            names: HashMap::new(),
            blimp_channels: HashMap::new(),
            label_channels: HashMap::new(),
            extras: HashMap::new(),
            clients: HashMap::new(),
            methods: HashMap::new(),
            frame_buf: Vec::with_capacity(512),
            since_status: 0,
        };
        w.set_roster(&roster);
        w
    }

    fn set_roster(&mut self, roster: &Roster) {
        self.names = roster
            .members
            .iter()
            .map(|m| (m.mac, m.name.clone()))
            .collect();
        self.blimp_channels.clear();
    }

    fn begin(&mut self, start_ns: u64, info: &StartInfo) {
        let mut station = BTreeMap::new();
        station.insert("version".to_string(), info.version.clone());
        station.insert("epoch".to_string(), info.epoch.to_string());
        station.insert(
            "proto_major".to_string(),
            mochi_proto::version::PROTO_MAJOR.to_string(),
        );
        station.insert("start_unix_ns".to_string(), start_ns.to_string());
        station.insert(
            "start_utc".to_string(),
            file_name_for(start_ns / 1_000_000_000)
                .trim_start_matches("mochi-")
                .trim_end_matches(".mcap")
                .to_string(),
        );
        station.insert("links".to_string(), info.links.join(", "));
        station.insert("layout".to_string(), topics::LAYOUT.to_string());
        self.with(|w| w.metadata(topics::META_STATION, station));
        // Open the fixed channels up front so every file (and every live client) lists them.
        for (topic, schema) in FIXED {
            self.fixed_channel(topic, schema);
        }
        self.write_roster(&info.roster);
        self.with(|w| w.tick(start_ns));
        self.publish_status();
    }

    fn write_roster(&mut self, roster: &Roster) {
        let mut m = BTreeMap::new();
        m.insert("swarm".to_string(), roster.swarm.to_string());
        for b in &roster.members {
            let record = RosterMemberRecord {
                name: None,
                mac: b.mac.to_string(),
                id: b.id,
                channel: b.channel,
            };
            m.insert(
                b.name.clone(),
                serde_json::to_string(&record).unwrap_or_default(),
            );
        }
        self.with(|w| w.metadata(topics::META_ROSTER, m));
    }

    /// Run `f` on the writer; on an error stop recording for good.
    fn with<T>(
        &mut self,
        f: impl FnOnce(&mut Writer<Sink>) -> Result<T, mochi_record::RecordError>,
    ) -> Option<T> {
        let w = self.writer.as_mut()?;
        match f(w) {
            Ok(v) => Some(v),
            Err(e) => {
                self.fail(e.to_string());
                None
            }
        }
    }

    fn fail(&mut self, error: String) {
        tracing::error!("recording stopped: {error}");
        let (bytes, messages) = self
            .writer
            .as_ref()
            .map(|w| (w.bytes(), w.messages()))
            .unwrap_or_default();
        if let Some(w) = self.writer.take() {
            w.abandon();
        }
        self.shared.recording.store(false, Ordering::Relaxed);
        if let Ok(mut s) = self.shared.status.lock() {
            s.state = api::RecordingState::Error;
            s.error = Some(error);
            s.bytes = bytes;
            s.messages = messages;
        }
    }

    fn publish_status(&mut self) {
        self.since_status = 0;
        let Some(w) = &self.writer else { return };
        let (bytes, messages) = (w.bytes(), w.messages());
        if let Ok(mut s) = self.shared.status.lock() {
            s.bytes = bytes;
            s.messages = messages;
        }
    }

    /// The registry channel of `spec.topic`, added to every sink on first use (`None` when
    /// the registry is full).
    fn channel(&mut self, spec: ChannelSpec) -> Option<ChannelId> {
        if let Some(&c) = self.registry.by_topic.get(&spec.topic) {
            return Some(c);
        }
        let id = ChannelId::try_from(self.registry.specs.len()).ok()?;
        let m = self.with(|w| w.add(&spec));
        if let Some(l) = &self.live {
            l.0.add_channel(id, &spec);
        }
        self.registry.by_topic.insert(spec.topic.clone(), id);
        self.registry.mcap.push(m);
        self.registry.specs.push(spec);
        Some(id)
    }

    fn fixed_channel(&mut self, topic: &'static str, schema: &'static str) -> Option<ChannelId> {
        if let Some(&c) = self.registry.by_topic.get(topic) {
            return Some(c);
        }
        let text = schema_text(schema).unwrap_or_default();
        self.channel(ChannelSpec::json(topic, schema, text))
    }

    /// One message on registry channel `c`, to every sink.
    fn emit(&mut self, c: ChannelId, t_ns: u64, seq: Option<u32>, data: &[u8]) {
        if let Some(Some(m)) = self.registry.mcap.get(usize::from(c)).copied() {
            self.with(|w| w.write(m, t_ns, seq, data));
        }
        if let Some(l) = &self.live {
            l.0.log(c, t_ns, data);
        }
    }

    /// `v` as JSON on registry channel `c`, serialised once for every sink.
    fn emit_json<T: Serialize + ?Sized>(
        &mut self,
        c: ChannelId,
        t_ns: u64,
        seq: Option<u32>,
        v: &T,
    ) {
        let mut buf = std::mem::take(&mut self.frame_buf);
        buf.clear();
        if serde_json::to_writer(&mut buf, v).is_ok() {
            self.emit(c, t_ns, seq, &buf);
        }
        self.frame_buf = buf;
    }

    fn sinks_open(&self) -> bool {
        self.writer.is_some() || self.live.is_some()
    }

    fn blimp_channel(&mut self, mac: Mac, kind: &'static str) -> Option<ChannelId> {
        if let Some(&c) = self.blimp_channels.get(&(mac, kind)) {
            return Some(c);
        }
        let label = self.label_of(mac);
        let c = self.label_channel(&label, kind)?;
        self.blimp_channels.insert((mac, kind), c);
        Some(c)
    }

    fn label_channel(&mut self, label: &str, kind: &'static str) -> Option<ChannelId> {
        if let Some(&c) = self.label_channels.get(&(label.to_string(), kind)) {
            return Some(c);
        }
        let schema = topics::blimp_schema(kind)?;
        let text = schema_text(schema).unwrap_or_default();
        let topic = topics::blimp_topic(label, kind);
        let c = self.channel(ChannelSpec::json(&topic, schema, text))?;
        self.label_channels.insert((label.to_string(), kind), c);
        Some(c)
    }

    fn run(mut self, rx: Receiver<Msg>) {
        loop {
            match rx.recv_timeout(Duration::from_millis(200)) {
                Ok(Msg::Finish(reply)) => {
                    self.finish(&rx, reply);
                    return;
                }
                Ok(m) => {
                    self.handle(m);
                    // Drain what is queued (bounded) before looking at the clock again.
                    for _ in 0..4096 {
                        match rx.try_recv() {
                            Ok(Msg::Finish(reply)) => {
                                self.finish(&rx, reply);
                                return;
                            }
                            Ok(m) => self.handle(m),
                            Err(_) => break,
                        }
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {
                    let (tx, _rx) = oneshot::channel();
                    self.finish(&rx, tx);
                    return;
                }
            }
            let now = now_ns();
            self.with(|w| w.tick(now));
            self.publish_status();
        }
    }

    fn finish(&mut self, rx: &Receiver<Msg>, reply: oneshot::Sender<RecordingStatus>) {
        while let Ok(m) = rx.try_recv() {
            if !matches!(m, Msg::Finish(_)) {
                self.handle(m);
            }
        }
        let _ = reply.send(self.close());
    }

    /// Writes the summary; the final status.
    fn close(&mut self) -> RecordingStatus {
        self.shared.recording.store(false, Ordering::Relaxed);
        self.shared.live.store(false, Ordering::Relaxed);
        self.live = None;
        if let Some(w) = self.writer.take() {
            match w.finish() {
                Ok((_, fin)) => {
                    if let Ok(mut s) = self.shared.status.lock() {
                        s.state = api::RecordingState::Stopped;
                        s.bytes = fin.bytes;
                        s.messages = fin.messages;
                    }
                    tracing::info!(
                        messages = fin.messages,
                        bytes = fin.bytes,
                        "recording finished"
                    );
                }
                Err(e) => self.fail(e.to_string()),
            }
        }
        match self.shared.status.lock() {
            Ok(g) => g.clone(),
            Err(p) => p.into_inner().clone(),
        }
    }

    fn handle(&mut self, m: Msg) {
        if !self.sinks_open() {
            return; // stopped after an error: discard
        }
        self.since_status += 1;
        match m {
            Msg::Frame { t_ns, frame } => self.frame(t_ns, &frame),
            Msg::Radio { t_ns, rx } => {
                // Serialised straight from the body (no intermediate JSON value): this is
                // the recorder's hottest path.
                let kind = match rx.body {
                    Body::Telemetry(_) => topics::BLIMP_TELEMETRY,
                    Body::Heartbeat(_) => topics::BLIMP_HEARTBEAT,
                    Body::CameraGrid(_) => topics::BLIMP_CAMERA,
                    _ => return,
                };
                if let Some(c) = self.blimp_channel(rx.mac, kind) {
                    let seq = Some(u32::from(rx.header.seq));
                    match &rx.body {
                        Body::Telemetry(t) => self.emit_json(c, t_ns, seq, t),
                        Body::Heartbeat(h) => self.emit_json(c, t_ns, seq, h),
                        Body::CameraGrid(g) => {
                            self.emit_json(c, t_ns, seq, g);
                            if let Some(c) = self.blimp_channel(rx.mac, topics::BLIMP_CAMERA_IMAGE)
                            {
                                let label = self.label_of(rx.mac);
                                let img = crate::foxglove::camera_image(t_ns, &label, g);
                                self.emit_json(c, t_ns, seq, &img);
                            }
                        }
                        _ => {}
                    }
                }
            }
            Msg::Link { t_ns, ev } => {
                if let Some(v) = link_event_json(&ev)
                    && let Some(c) = self.fixed_channel(topics::LINK, topics::SCHEMA_LINK_EVENT)
                {
                    self.emit_json(c, t_ns, None, &v);
                }
            }
            Msg::Command {
                t_ns,
                id,
                client,
                client_name,
                method,
                params,
            } => self.command(t_ns, id, client, client_name, method, params),
            Msg::CommandResult { t_ns, id, result } => self.command_result(t_ns, id, result),
            Msg::Event { t_ns, event } => {
                let v = mochi_record::foxglove::Log {
                    timestamp: mochi_record::foxglove::Time::from_ns(t_ns),
                    level: log_level(event.level.as_str()),
                    message: event.message,
                    name: match &event.blimp {
                        Some(b) => format!("{}/{b}", event.kind),
                        None => event.kind.clone(),
                    },
                    file: String::new(),
                    line: 0,
                };
                if let Some(c) = self.fixed_channel(topics::EVENTS, topics::SCHEMA_LOG) {
                    self.emit_json(c, t_ns, None, &v);
                }
            }
            Msg::Snapshot { t_ns, snap } => {
                if let Some(c) = self.fixed_channel(topics::SNAPSHOT, topics::SCHEMA_SNAPSHOT) {
                    self.emit_json(c, t_ns, None, &*snap);
                }
                for b in &snap.blimps {
                    if let Some(c) = self.label_channel(b.label(), topics::BLIMP_LINK) {
                        let v = blimp_link_json(b);
                        self.emit_json(c, t_ns, None, &v);
                    }
                }
                let (scene, transforms) = crate::foxglove::swarm_scene(t_ns, &snap);
                if let Some(c) = self.fixed_channel(topics::SCENE, topics::SCHEMA_SCENE_UPDATE) {
                    self.emit_json(c, t_ns, None, &scene);
                }
                if let Some(c) =
                    self.fixed_channel(topics::TRANSFORMS, topics::SCHEMA_FRAME_TRANSFORM)
                {
                    for t in &transforms {
                        self.emit_json(c, t_ns, None, t);
                    }
                }
            }
            Msg::Roster(r) => {
                self.set_roster(&r);
                self.write_roster(&r);
            }
            Msg::AddExtra {
                key,
                topic,
                schema_name,
                schema_json,
            } => {
                if let Some(c) = self.channel(ChannelSpec::json(&topic, &schema_name, schema_json))
                {
                    self.extras.insert(key, c);
                }
            }
            Msg::Extra { key, t_ns, data } => {
                if let Some(&c) = self.extras.get(&key) {
                    self.emit(c, t_ns, None, &data);
                }
            }
            Msg::Finish(_) => {}
        }
        if self.since_status >= 1024 {
            self.publish_status();
        }
    }

    fn frame(&mut self, t_ns: u64, f: &RawFrame) {
        let Some(&c) = self.registry.by_topic.get(topics::FRAMES) else {
            return;
        };
        let mut buf = std::mem::take(&mut self.frame_buf);
        buf.clear();
        let seq = frame_json(
            &mut buf,
            match f.dir {
                FrameDir::Rx => mochi_record::FrameDir::Rx,
                FrameDir::Tx => mochi_record::FrameDir::Tx,
            },
            u8::try_from(f.link).unwrap_or(u8::MAX),
            f.mac.0,
            f.rssi,
            verdict(f.verdict),
            &f.bytes,
        );
        if let Ok(seq) = seq {
            self.emit(c, t_ns, seq, &buf);
        }
        self.frame_buf = buf;
    }

    /// The roster name of `mac`, else its MAC.
    fn label_of(&self, mac: Mac) -> String {
        self.names
            .get(&mac)
            .cloned()
            .unwrap_or_else(|| mac.to_string())
    }

    fn command(
        &mut self,
        t_ns: u64,
        id: u64,
        client: u64,
        client_name: String,
        method: String,
        params: Value,
    ) {
        self.clients.insert(client, client_name.clone());
        self.methods.insert(id, (client, method.clone()));
        let v = api::CommandAudit::Request {
            id,
            client,
            client_name,
            method,
            params,
        };
        if let Some(c) = self.fixed_channel(topics::COMMANDS, topics::SCHEMA_COMMAND) {
            self.emit_json(c, t_ns, u32::try_from(id).ok(), &v);
        }
    }

    fn command_result(&mut self, t_ns: u64, id: u64, result: Result<Value, RpcError>) {
        let Some((client, method)) = self.methods.remove(&id) else {
            return;
        };
        if method.starts_with("param.")
            && let Ok(r) = &result
        {
            self.params_metadata(r);
        }
        let (ok, result, error) = match result {
            Ok(v) => (true, v, None),
            Err(e) => (false, Value::Null, Some(e.message)),
        };
        let v = api::CommandAudit::Result {
            id,
            client,
            client_name: self.clients.get(&client).cloned().unwrap_or_default(),
            method,
            ok,
            result,
            error,
        };
        if let Some(c) = self.fixed_channel(topics::COMMANDS, topics::SCHEMA_COMMAND) {
            self.emit_json(c, t_ns, u32::try_from(id).ok(), &v);
        }
    }

    /// `params/<blimp>` metadata from a parameter transaction's answer that lists values.
    fn params_metadata(&mut self, result: &Value) {
        let mut found = Vec::new();
        collect_blimp_params(result, &mut found, 0);
        for (blimp, entries) in found {
            let mut m = BTreeMap::new();
            for e in entries {
                if let Some(name) = e.get("name").and_then(Value::as_str) {
                    let mut rest = e.clone();
                    if let Some(o) = rest.as_object_mut() {
                        o.remove("name");
                    }
                    m.insert(name.to_string(), rest.to_string());
                }
            }
            if !m.is_empty() {
                let name = format!("{}{blimp}", topics::META_PARAMS_PREFIX);
                self.with(|w| w.metadata(&name, m));
            }
        }
    }
}

/// The recorder's work without its thread or channel, for benchmarks and tools: feed it
/// in the caller's thread, then finish. It writes exactly what [`Recorder`] writes.
pub struct InlineRecorder {
    worker: Worker,
}

impl InlineRecorder {
    /// Starts a recording on `sink` at `start_ns` (writes the header, metadata and channels).
    pub fn new(
        sink: Sink,
        writer: WriterOptions,
        info: StartInfo,
        start_ns: u64,
    ) -> Result<Self, RecorderError> {
        Self::with_live(sink, writer, info, start_ns, None)
    }

    /// As [`InlineRecorder::new`], also feeding `live` (benchmarks of the live view).
    pub fn with_live(
        sink: Sink,
        writer: WriterOptions,
        info: StartInfo,
        start_ns: u64,
        live: Option<Live>,
    ) -> Result<Self, RecorderError> {
        let w = Writer::new(sink, writer)?;
        let shared = Shared::new(String::new(), true, live);
        let mut worker = Worker::new(Some(w), shared, info.roster.clone());
        worker.begin(start_ns, &info);
        Ok(InlineRecorder { worker })
    }

    /// A raw radio frame at `t_ns`.
    pub fn frame(&mut self, t_ns: u64, frame: RawFrame) {
        self.worker.handle(Msg::Frame { t_ns, frame });
    }

    /// A decoded radio frame at `t_ns` (telemetry, heartbeat and camera grids are recorded).
    pub fn radio(&mut self, t_ns: u64, rx: RadioRx) {
        self.worker.handle(Msg::Radio { t_ns, rx });
    }

    /// A station snapshot at `t_ns`.
    pub fn snapshot(&mut self, t_ns: u64, snap: Arc<api::SwarmSnapshot>) {
        self.worker.handle(Msg::Snapshot { t_ns, snap });
    }

    /// Time passed: flushes when due.
    pub fn tick(&mut self, now_ns: u64) {
        self.worker.with(|w| w.tick(now_ns));
        self.worker.publish_status();
    }

    /// The status so far.
    pub fn status(&mut self) -> RecordingStatus {
        self.worker.publish_status();
        match self.worker.shared.status.lock() {
            Ok(g) => g.clone(),
            Err(p) => p.into_inner().clone(),
        }
    }

    /// Writes the summary; the final status.
    pub fn finish(mut self) -> RecordingStatus {
        self.worker.close()
    }
}

/// Every `{blimp, entries: [...]}` object inside `v`.
fn collect_blimp_params(v: &Value, out: &mut Vec<(String, Vec<Value>)>, depth: u32) {
    if depth > 4 {
        return;
    }
    match v {
        Value::Object(o) => {
            if let (Some(b), Some(Value::Array(e))) =
                (o.get("blimp").and_then(Value::as_str), o.get("entries"))
            {
                out.push((b.to_string(), e.clone()));
                return;
            }
            for x in o.values() {
                collect_blimp_params(x, out, depth + 1);
            }
        }
        Value::Array(a) => {
            for x in a {
                collect_blimp_params(x, out, depth + 1);
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn file_names_are_utc_dates() {
        assert_eq!(file_name_for(0), "mochi-19700101-000000.mcap");
        // 2026-12-13 22:35:53 UTC
        assert_eq!(file_name_for(1_797_201_353), "mochi-20261213-223553.mcap");
        // A leap day.
        assert_eq!(file_name_for(951_782_400), "mochi-20000229-000000.mcap");
    }

    #[test]
    fn event_levels_map_to_foxglove_levels() {
        assert_eq!(log_level("info"), 2);
        assert_eq!(log_level("warn"), 3);
        assert_eq!(log_level("error"), 4);
        assert_eq!(log_level("what"), 0);
    }

    #[test]
    fn the_recorded_snapshot_and_audit_schemas_are_the_api_tables_types() {
        let table = mochi_api::methods::schema();
        let keys = |v: &Value| -> Vec<String> {
            let mut k: Vec<String> = v
                .as_object()
                .map(|o| o.keys().cloned().collect())
                .unwrap_or_default();
            k.sort();
            k
        };
        // The snapshot channel carries what `swarm.snapshot` answers: the same fields, the
        // same required ones.
        let snap: Value =
            serde_json::from_str(&schema_text(topics::SCHEMA_SNAPSHOT).unwrap()).unwrap();
        let answer = &table["methods"]["swarm.snapshot"]["result"];
        assert_eq!(snap["title"], topics::SCHEMA_SNAPSHOT);
        assert!(!keys(&snap["properties"]).is_empty());
        assert_eq!(keys(&snap["properties"]), keys(&answer["properties"]));
        assert_eq!(snap["required"], answer["required"]);
        // The audit: a request and a result validate, a message of another phase does not.
        let audit: Value =
            serde_json::from_str(&schema_text(topics::SCHEMA_COMMAND).unwrap()).unwrap();
        let validator = jsonschema::validator_for(&audit).unwrap();
        let req = serde_json::to_value(api::CommandAudit::Request {
            id: 1,
            client: 2,
            client_name: "ops".into(),
            method: "blimp.stop".into(),
            params: json!({ "blimp": "all" }),
        })
        .unwrap();
        let res = serde_json::to_value(api::CommandAudit::Result {
            id: 1,
            client: 2,
            client_name: "ops".into(),
            method: "blimp.stop".into(),
            ok: false,
            result: Value::Null,
            error: Some("no blimp".into()),
        })
        .unwrap();
        assert_eq!(req["phase"], "request");
        assert!(validator.is_valid(&req), "{req}");
        assert!(validator.is_valid(&res), "{res}");
        let mut odd = req.clone();
        odd["phase"] = json!("replayed");
        assert!(!validator.is_valid(&odd));
        let mut no_method = res.clone();
        if let Some(o) = no_method.as_object_mut() {
            o.remove("method");
        }
        assert!(!validator.is_valid(&no_method));
    }

    #[test]
    fn blimp_bodies_and_views_validate_against_their_derived_schemas() {
        use mochi_proto::radio::{CameraGrid, Heartbeat, Telemetry};
        let mut grid = CameraGrid::empty(77);
        grid.centre = Some((3, 4));
        let tele = Telemetry {
            t_ms: 1,
            height: 1.5,
            vz: 0.1,
            roll: 0.0,
            pitch: 0.0,
            yaw: 1.0,
            yaw_rate: 0.0,
            height_sp: 1.5,
            yaw_sp: 1.0,
            fx_sp: 0.2,
            motors: [0.1, 0.2],
            servos: [0.3, 0.4],
            balloon: Default::default(),
            goal: Default::default(),
            overruns: 0,
        };
        let hb = Heartbeat {
            mode: mochi_proto::radio::Mode::Auto,
            state: mochi_proto::radio::FlightState::RandomWalk,
            battery_mv: 3900,
            schema_hash: 1,
            active_hash: 2,
            stored_hash: 3,
            rx: 4,
            tx: 5,
            drops: 6,
            uptime_ms: 7,
            faults: 0,
        };
        let valid = |schema_name: &str, v: &Value| {
            let schema: Value = serde_json::from_str(&schema_text(schema_name).unwrap()).unwrap();
            let validator = jsonschema::validator_for(&schema).unwrap();
            let errors: Vec<String> = validator.iter_errors(v).map(|e| e.to_string()).collect();
            assert!(errors.is_empty(), "{schema_name}: {errors:?} in {v}");
        };
        let image = serde_json::to_value(crate::foxglove::camera_image(5, "b", &grid)).unwrap();
        valid(topics::SCHEMA_RAW_IMAGE, &image);
        for body in [
            Body::CameraGrid(grid),
            Body::Telemetry(tele),
            Body::Heartbeat(hb),
        ] {
            let (kind, v) = body_json(&body).unwrap();
            valid(topics::blimp_schema(kind).unwrap(), &v);
            // A field the type does not have is not in its schema either.
            let schema: Value =
                serde_json::from_str(&schema_text(topics::blimp_schema(kind).unwrap()).unwrap())
                    .unwrap();
            assert!(schema["properties"].get("t_ms").is_some() || kind == "heartbeat");
            assert!(schema["properties"].get("nope").is_none());
        }
        // A wrong type fails: the schema is not a catch-all.
        let bad = json!({"mode": 3});
        let schema: Value =
            serde_json::from_str(&schema_text(topics::SCHEMA_HEARTBEAT).unwrap()).unwrap();
        assert!(!jsonschema::validator_for(&schema).unwrap().is_valid(&bad));
        assert!(body_json(&Body::Stop).is_none());
        let view = api::BlimpView::default();
        valid(
            topics::SCHEMA_BLIMP_LINK,
            &serde_json::to_value(blimp_link_json(&view)).unwrap(),
        );
        let ev = link_event_json(&Inbound::BadFrames { count: 3 }).unwrap();
        valid(
            topics::SCHEMA_LINK_EVENT,
            &serde_json::to_value(ev).unwrap(),
        );
    }

    #[test]
    fn params_answers_become_metadata_entries() {
        let v = json!([{ "blimp": "mochi-01", "entries": [{ "name": "kp", "active": 1.5, "default": 1.0 }] }]);
        let mut out = Vec::new();
        collect_blimp_params(&v, &mut out, 0);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].0, "mochi-01");
    }
}
