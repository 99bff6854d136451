//! What the station tells its clients: swarm snapshots, events, parameter reports.
//!
//! Every type here is plain data (serde), shared by the station (which fills it) and every
//! client (console, CLI, scripts). Blimps are referred to by name, radio id or MAC
//! (`"aa:bb:cc:dd:ee:ff"`); `"all"` selects every blimp where a list is taken. Every field is
//! always serialised: an optional one without a value is `null`, an empty list `[]`, never
//! an absent key (`docs/api.md`, *Fields*); absent keys still decode, to their defaults.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::vocab::{
    EstopState, EventLevel, FlightState, LinkState, Mode, ParamKind, RecordingState,
};
use serde_json::Value;
use std::collections::BTreeMap;

pub use crate::vocab::SeriesField;

/// The station's view of the whole swarm at one instant.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct SwarmSnapshot {
    /// Station time, ms since the station started.
    pub t_ms: u64,
    /// Wall-clock time, ms since the Unix epoch.
    pub wall_ms: u64,
    /// The link(s) to the dongle(s).
    pub links: Vec<LinkStatus>,
    /// One entry per blimp, roster order first, then unknown blimps by MAC.
    pub blimps: Vec<BlimpView>,
    /// Messages dropped on bounded channels inside the station, by place.
    pub drops: Drops,
    /// Whether an e-stop is latched (until `estop.release`).
    pub estop_latched: bool,
    /// The airtime budget of each radio channel in use (see `docs/airtime.md`).
    #[serde(default)]
    pub airtime: Vec<ChannelAirtime>,
    /// The replay being served (`None` on a live link): file, position, speed, pause.
    #[serde(default)]
    pub replay: Option<ReplayStatus>,
    /// The recording of this run (`None`: not recording, e.g. `--no-record`).
    #[serde(default)]
    pub recording: Option<RecordingStatus>,
    /// The live Foxglove view (`--foxglove`; `None` when not served).
    #[serde(default)]
    pub foxglove: Option<FoxgloveStatus>,
}

/// The live Foxglove WebSocket view of the station's channels (`docs/recording.md`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct FoxgloveStatus {
    /// Where it listens, `host:port`.
    pub addr: String,
    /// Clients connected now.
    pub clients: u64,
    /// Channel subscriptions of those clients.
    pub subscriptions: u64,
    /// Messages sent to clients (all clients together).
    pub sent: u64,
    /// Messages dropped because a client did not keep up (all clients together).
    pub dropped: u64,
}

/// The station's recording of this run (`docs/recording.md`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct RecordingStatus {
    /// The MCAP file.
    pub path: String,
    /// Bytes written so far.
    pub bytes: u64,
    /// Messages written so far.
    pub messages: u64,
    /// `recording`, `stopped` (finished, summary written) or `error` (a write failed: the
    /// recording stopped, flying goes on).
    pub state: RecordingState,
    /// The write error, when `state` is `error`.
    #[serde(default)]
    pub error: Option<String>,
    /// Messages the recorder dropped because it did not keep up.
    #[serde(default)]
    pub dropped: u64,
}

/// A replay's clock and controls (`replay.status`, and `SwarmSnapshot.replay`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ReplayStatus {
    /// The recording file.
    pub file: String,
    /// Its length, ms (first to last message).
    pub duration_ms: u64,
    /// Where the replay is, ms from the start of the recording.
    pub position_ms: u64,
    /// Wall-clock time of the start of the recording, ms since the Unix epoch.
    pub start_unix_ms: u64,
    /// Speed factor, 0.1…64.
    pub speed: f32,
    /// Paused.
    pub paused: bool,
    /// `true`: seeks use the file's index; `false`: the file was never finished and its index
    /// was built by a linear scan (it ends at its last complete chunk).
    pub indexed: bool,
    /// The replay reached the end of the recording (it stays there until a seek).
    pub ended: bool,
}

/// The airtime budget of one radio channel: what the station sends and hears on it, against
/// the channel's capacity, and the telemetry rate it plans per blimp (`docs/airtime.md`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ChannelAirtime {
    /// Wi-Fi channel.
    pub channel: u8,
    /// The link (dongle) on this channel, if one is up on it.
    #[serde(default)]
    pub link: Option<usize>,
    /// Blimps assigned to this channel.
    pub blimps: u32,
    /// Capacity, unicast frames per second.
    pub capacity_fps: f32,
    /// Frames per second on the channel (both directions, measured over the last seconds).
    pub used_fps: f32,
    /// `used_fps / capacity_fps`, 0…1 (can exceed 1 when the channel is saturated).
    pub share: f32,
    /// Planned telemetry rate of a blimp that is not in Manual, Hz.
    pub telemetry_hz: f32,
    /// Telemetry rates are lowered on this channel to stay within the budget.
    pub throttled: bool,
}

/// Drop counters of the station's bounded channels.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct Drops {
    /// Inbound radio frames dropped between link and swarm state.
    pub link_rx: u64,
    /// Outbound frames dropped between swarm state and link.
    pub link_tx: u64,
    /// Notifications dropped towards slow API clients (all clients together).
    pub api: u64,
    /// Frames that failed authentication.
    pub auth_failed: u64,
    /// Serial frames that failed to decode (CRC, COBS, postcard).
    pub bad_frames: u64,
    /// Frames the dongle dropped from its queues (from its stats).
    pub dongle_queue: u64,
}

/// State of one link (dongle).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct LinkStatus {
    /// Driver name and target, e.g. `native:/dev/ttyACM0`.
    pub name: String,
    /// `up`, `connecting`, `down` or `incompatible`.
    pub state: LinkState,
    /// Last problem, shown to the operator (e.g. a protocol-version mismatch).
    #[serde(default)]
    pub error: Option<String>,
    /// Dongle MAC, once it said Hello.
    #[serde(default)]
    pub dongle_mac: Option<String>,
    /// Dongle radio channel.
    #[serde(default)]
    pub channel: Option<u8>,
    /// Dongle firmware version string.
    #[serde(default)]
    pub firmware: Option<String>,
    /// How many times the link came up.
    pub connects: u32,
    /// Capabilities of the driver.
    pub capabilities: Capabilities,
    /// Received frames this link dropped, by cause, that are not any blimp's own figures:
    /// causes known before authentication (the sender id is only a claim), reflected frames
    /// and authentic frames of unknown senders.
    #[serde(default)]
    pub rejects: RejectCounts,
    /// The same, by the radio id the dropped frames claimed as their sender.
    #[serde(default)]
    pub rejects_by_id: std::collections::BTreeMap<u8, RejectCounts>,
}

/// Received radio frames dropped, by cause (docs/protocol.md §7.1).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq, JsonSchema)]
#[serde(default)]
pub struct RejectCounts {
    /// Tag mismatch: forged, damaged or sealed with another key.
    pub bad_tag: u64,
    /// A counter already accepted or too far behind (same epoch).
    pub replayed: u64,
    /// An epoch older than the newest accepted from the sender.
    pub stale_epoch: u64,
    /// Truncated, too long or undecodable.
    pub malformed: u64,
    /// Another protocol major version.
    pub version: u64,
    /// Another swarm id.
    pub other_swarm: u64,
    /// Authentic, from a sender the station does not know.
    pub unknown_sender: u64,
    /// Authentic station frames sent back to the station.
    pub reflected: u64,
    /// Authentic frames of a roster blimp carried by a MAC that is not the blimp's.
    pub wrong_mac: u64,
}

impl RejectCounts {
    /// All causes together.
    pub fn total(&self) -> u64 {
        self.bad_tag
            + self.replayed
            + self.stale_epoch
            + self.malformed
            + self.version
            + self.other_swarm
            + self.unknown_sender
            + self.reflected
            + self.wrong_mac
    }
}

/// What a link driver can do; clients grey out what it cannot.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct Capabilities {
    /// It can transmit at all (a replay cannot).
    pub transmit: bool,
    /// Blimps honour a Manual lease.
    pub leases: bool,
    /// Blimps confirm commands (mode switches, stop, e-stop).
    pub confirmations: bool,
    /// Parameter values can be read back, hashes are reported.
    pub read_back: bool,
    /// Parameters can be committed to flash.
    pub commit: bool,
    /// Time can be paused and sought (replay).
    pub seek: bool,
    /// Frames are authenticated.
    pub authenticated: bool,
    /// Highest telemetry rate per blimp the link can carry, Hz (`None`: no limit of its own).
    #[serde(default)]
    pub max_telemetry_hz: Option<f32>,
    /// How many blimps' telemetry the link can carry at once (`None`: every blimp).
    #[serde(default)]
    pub telemetry_slots: Option<u16>,
}

impl Capabilities {
    /// A link that speaks the whole protocol (a mochi dongle): every capability but seeking
    /// — leases, confirmations, read-back, commits, authenticated frames — and no telemetry
    /// limit of its own.
    pub const FULL_LINK: Capabilities = Capabilities {
        transmit: true,
        leases: true,
        confirmations: true,
        read_back: true,
        commit: true,
        seek: false,
        authenticated: true,
        max_telemetry_hz: None,
        telemetry_slots: None,
    };
}

/// One blimp as the station sees it.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct BlimpView {
    /// Its MAC, the identity.
    pub mac: String,
    /// Roster name (`None` for an unknown blimp).
    #[serde(default)]
    pub name: Option<String>,
    /// Radio id from the roster.
    #[serde(default)]
    pub id: Option<u8>,
    /// Channel from the roster.
    #[serde(default)]
    pub channel: Option<u8>,
    /// Index in `SwarmSnapshot.links` of the link this blimp is reached through (its
    /// capabilities say what can be done with it); `None` when no link serves its channel.
    #[serde(default)]
    pub link_index: Option<usize>,
    /// In the roster. An unknown blimp that sends valid heartbeats appears with `false`;
    /// `roster.add` adopts it.
    pub known: bool,
    /// Heard within the offline timeout.
    pub online: bool,
    /// Mode the blimp reports.
    #[serde(default)]
    pub mode: Option<Mode>,
    /// Flight state the blimp reports.
    #[serde(default)]
    pub state: Option<FlightState>,
    /// Protocol major version the blimp reports; a mismatch sets `proto_mismatch`.
    #[serde(default)]
    pub proto: Option<u16>,
    /// The blimp speaks another protocol major version than this station.
    pub proto_mismatch: bool,
    /// Battery voltage, V.
    #[serde(default)]
    pub battery_v: Option<f32>,
    /// Last telemetry.
    #[serde(default)]
    pub telemetry: Option<TelemetryView>,
    /// Last camera grid.
    #[serde(default)]
    pub camera: Option<CameraView>,
    /// Link health.
    pub link: LinkHealth,
    /// Parameter hashes and drift.
    pub params: ParamState,
    /// The Manual lease, when a client holds the blimp.
    #[serde(default)]
    pub lease: Option<LeaseView>,
    /// E-stop state: `none`, `pending`, `confirmed`, `unreachable`, or `sent` (on a link that
    /// cannot confirm).
    pub estop: EstopState,
}

impl BlimpView {
    /// Name if known, else the MAC.
    pub fn label(&self) -> &str {
        self.name.as_deref().unwrap_or(&self.mac)
    }
}

/// Last telemetry of a blimp.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct TelemetryView {
    /// Blimp time, ms since its boot.
    pub t_ms: u32,
    /// Station time of reception, ms.
    pub rx_ms: u64,
    /// Height, m.
    pub height: f32,
    /// Vertical speed, m/s.
    pub vz: f32,
    /// Yaw, rad.
    pub yaw: f32,
    /// Yaw rate, rad/s.
    pub yaw_rate: f32,
    /// Height setpoint, m.
    pub height_sp: f32,
    /// Yaw setpoint, rad.
    pub yaw_sp: f32,
    /// Forward command, -1…1.
    pub forward: f32,
    /// Actuator outputs (motors 0…1, servos in degrees), as the blimp reports them.
    pub actuators: Vec<f32>,
    /// Any further fields the blimp sends, by name.
    #[serde(default)]
    pub extra: serde_json::Map<String, Value>,
}

/// The last camera grid of a blimp.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct CameraView {
    /// Station time of reception, ms.
    pub rx_ms: u64,
    /// Grid rows.
    pub rows: u8,
    /// Grid columns.
    pub cols: u8,
    /// Activated cells, `[row, col]`.
    pub cells: Vec<[u8; 2]>,
    /// Detected centre in grid coordinates (`[row, col]`, fractional), if any.
    #[serde(default)]
    pub centre: Option<[f32; 2]>,
    /// What was detected (`balloon`, `goal`…), if anything.
    #[serde(default)]
    pub detection: Option<String>,
}

/// Frames lost of frames expected, in one direction over one span of time.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq, JsonSchema)]
#[serde(default)]
pub struct LossCounts {
    /// Frames expected but never received (receive side) or never acknowledged (send side).
    pub lost: u64,
    /// Frames expected: received plus lost (receive side) or sent (send side).
    pub expected: u64,
}

impl LossCounts {
    /// `lost / expected`, 0 when nothing was expected.
    pub fn fraction(&self) -> f32 {
        if self.expected == 0 {
            0.0
        } else {
            (self.lost as f64 / self.expected as f64) as f32
        }
    }
}

/// Link health of one blimp.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct LinkHealth {
    /// Fraction of the blimp's frames lost on the way down over the last `window_s`
    /// seconds (`rx_window.lost / rx_window.expected`, 0 when nothing was expected), 0…1.
    pub rx_loss: f32,
    /// Fraction of the station's reliable frames the blimp did not acknowledge over the
    /// last `window_s` seconds (`tx_window.lost / tx_window.expected`), 0…1.
    pub tx_loss: f32,
    /// Length of the sliding window behind `rx_loss`, `tx_loss`, `rx_window` and
    /// `tx_window`, seconds (station timing config `timing.link_window_ms`).
    #[serde(default)]
    pub window_s: f32,
    /// Blimp → station frames over the window: lost (sequence gaps) of expected.
    #[serde(default)]
    pub rx_window: LossCounts,
    /// Station → blimp reliable frames over the window: unacknowledged of sent.
    #[serde(default)]
    pub tx_window: LossCounts,
    /// Blimp → station frames since the station started: lost of expected. A blimp
    /// reboot (new epoch or sequence restart) starts a new sequence and is never
    /// counted as loss.
    #[serde(default)]
    pub rx_total: LossCounts,
    /// Station → blimp reliable frames since the station started: unacknowledged of sent.
    #[serde(default)]
    pub tx_total: LossCounts,
    /// Last RSSI, dBm.
    #[serde(default)]
    pub rssi: Option<i8>,
    /// Unicast sends the dongle reported as not MAC-acknowledged.
    pub mac_fail: u32,
    /// Frames received from the blimp.
    pub rx_frames: u64,
    /// Frames sent to the blimp.
    pub tx_frames: u64,
    /// Milliseconds since the last valid frame (`None` when never heard).
    #[serde(default)]
    pub age_ms: Option<u64>,
    /// Frames rejected as replays or duplicates.
    pub duplicates: u64,
    /// Authentic frames of this blimp that were dropped, by cause (replayed, stale epoch,
    /// wrong sender MAC). Causes known before authentication are counted per link, never
    /// here: anyone can claim this blimp's id.
    #[serde(default)]
    pub rejects: RejectCounts,
}

/// Parameter state of one blimp: the hashes it reports against the expected ones.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ParamState {
    /// Schema hash the blimp reports (hex).
    #[serde(default)]
    pub schema_hash: Option<String>,
    /// Active-bank value hash (hex).
    #[serde(default)]
    pub active_hash: Option<String>,
    /// Stored-bank value hash (hex).
    #[serde(default)]
    pub stored_hash: Option<String>,
    /// Expected value hash (last pushed profile), if the station knows one.
    #[serde(default)]
    pub expected_hash: Option<String>,
    /// The blimp's schema differs from this station's table.
    pub schema_drift: bool,
    /// Active values differ from what flash holds (uncommitted changes).
    pub uncommitted: bool,
    /// Active values differ from the expected profile.
    pub drift: bool,
}

/// A Manual lease.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct LeaseView {
    /// The client holding the blimp.
    pub holder: String,
    /// Milliseconds since the holder last sent an input.
    pub input_age_ms: u64,
    /// The blimp confirmed it is in Manual.
    pub confirmed: bool,
}

/// Something that happened (for the event log).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct Event {
    /// Station time, ms.
    pub t_ms: u64,
    /// `info`, `warn` or `error`.
    pub level: EventLevel,
    /// The blimp concerned (label), if any.
    #[serde(default)]
    pub blimp: Option<String>,
    /// Machine-readable kind, e.g. `joined`, `left`, `estop_confirmed`, `link_up`.
    pub kind: String,
    /// Human-readable text.
    pub message: String,
}

/// One sample of a blimp's time series.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct SeriesPoint {
    /// Station time, ms.
    pub t_ms: u64,
    /// Height, m.
    pub height: f32,
    /// Height setpoint, m.
    pub height_sp: f32,
    /// Yaw, rad.
    pub yaw: f32,
    /// Yaw setpoint, rad.
    pub yaw_sp: f32,
    /// Forward command.
    pub forward: f32,
    /// Battery, V.
    pub battery_v: f32,
    /// First four actuator outputs.
    pub actuators: [f32; 4],
    /// The fields asked for with `fields`, by name ([`SeriesField`]); absent when none were.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub values: BTreeMap<String, f32>,
}

impl SeriesField {
    /// The fields every series point carries in its named members, in the order of
    /// [`SeriesField::KNOWN`].
    pub const POINT: &'static [SeriesField] = &[
        SeriesField::Height,
        SeriesField::HeightSp,
        SeriesField::Yaw,
        SeriesField::YawSp,
        SeriesField::Forward,
        SeriesField::BatteryV,
        SeriesField::Motor0,
        SeriesField::Motor1,
        SeriesField::Servo0,
        SeriesField::Servo1,
    ];

    /// The fields a point carries only in `values` (not in its named members).
    pub fn beyond_point() -> Vec<SeriesField> {
        SeriesField::KNOWN
            .iter()
            .copied()
            .filter(|f| !SeriesField::POINT.contains(f))
            .collect()
    }

    /// Its unit as shown beside a value (`""` for a normalised command).
    pub fn unit(self) -> &'static str {
        match self {
            SeriesField::Height | SeriesField::HeightSp => "m",
            SeriesField::Vz => "m/s",
            SeriesField::Yaw | SeriesField::YawSp => "rad",
            SeriesField::YawRate => "rad/s",
            SeriesField::BatteryV => "V",
            SeriesField::Forward
            | SeriesField::Motor0
            | SeriesField::Motor1
            | SeriesField::Servo0
            | SeriesField::Servo1
            | SeriesField::Unknown => "",
        }
    }

    /// Its value in a telemetry frame; `battery_v` is the blimp's battery (it travels in the
    /// heartbeat, not the telemetry). An actuator the blimp does not report reads 0.
    pub fn value(self, t: &TelemetryView, battery_v: Option<f32>) -> f32 {
        let act = |i: usize| t.actuators.get(i).copied().unwrap_or(0.0);
        match self {
            SeriesField::Height => t.height,
            SeriesField::HeightSp => t.height_sp,
            SeriesField::Vz => t.vz,
            SeriesField::Yaw => t.yaw,
            SeriesField::YawSp => t.yaw_sp,
            SeriesField::YawRate => t.yaw_rate,
            SeriesField::Forward => t.forward,
            SeriesField::BatteryV => battery_v.unwrap_or(0.0),
            SeriesField::Motor0 => act(0),
            SeriesField::Motor1 => act(1),
            SeriesField::Servo0 => act(2),
            SeriesField::Servo1 => act(3),
            SeriesField::Unknown => 0.0,
        }
    }

    /// Its position in [`SeriesField::KNOWN`] (`None` for `Unknown`).
    pub fn index(self) -> Option<usize> {
        SeriesField::KNOWN.iter().position(|f| *f == self)
    }
}

/// One telemetry frame's value of every [`SeriesField`], in the order of
/// [`SeriesField::KNOWN`]: what the station keeps in a blimp's series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesSample {
    /// Station time, ms.
    pub t_ms: u64,
    /// The values, indexed by [`SeriesField::index`].
    pub values: [f32; SERIES_FIELDS],
}

/// How many [`SeriesField`]s there are.
pub const SERIES_FIELDS: usize = 12;

impl SeriesSample {
    /// The sample of one telemetry frame received at `t_ms`.
    pub fn of(t_ms: u64, t: &TelemetryView, battery_v: Option<f32>) -> Self {
        let mut values = [0.0; SERIES_FIELDS];
        for (v, f) in values.iter_mut().zip(SeriesField::KNOWN) {
            *v = f.value(t, battery_v);
        }
        SeriesSample { t_ms, values }
    }

    /// The value of `field` (0 for `Unknown`).
    pub fn get(&self, field: SeriesField) -> f32 {
        field.index().map_or(0.0, |i| self.values[i])
    }

    /// Its API point, with `fields` (besides the named members) in `values`.
    pub fn point(&self, fields: &[SeriesField]) -> SeriesPoint {
        let g = |f| self.get(f);
        SeriesPoint {
            t_ms: self.t_ms,
            height: g(SeriesField::Height),
            height_sp: g(SeriesField::HeightSp),
            yaw: g(SeriesField::Yaw),
            yaw_sp: g(SeriesField::YawSp),
            forward: g(SeriesField::Forward),
            battery_v: g(SeriesField::BatteryV),
            actuators: [
                g(SeriesField::Motor0),
                g(SeriesField::Motor1),
                g(SeriesField::Servo0),
                g(SeriesField::Servo1),
            ],
            values: fields
                .iter()
                .map(|f| (f.as_str().to_string(), g(*f)))
                .collect(),
        }
    }
}

impl SeriesPoint {
    /// The value of `field` in this point: from `values` if it is there, else from the
    /// named member that carries it; `None` when the point has neither.
    pub fn get(&self, field: SeriesField) -> Option<f32> {
        if let Some(v) = self.values.get(field.as_str()) {
            return Some(*v);
        }
        Some(match field {
            SeriesField::Height => self.height,
            SeriesField::HeightSp => self.height_sp,
            SeriesField::Yaw => self.yaw,
            SeriesField::YawSp => self.yaw_sp,
            SeriesField::Forward => self.forward,
            SeriesField::BatteryV => self.battery_v,
            SeriesField::Motor0 => self.actuators[0],
            SeriesField::Motor1 => self.actuators[1],
            SeriesField::Servo0 => self.actuators[2],
            SeriesField::Servo1 => self.actuators[3],
            SeriesField::Vz | SeriesField::YawRate | SeriesField::Unknown => return None,
        })
    }
}

/// Description of one parameter (from the parameter table).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ParamInfo {
    /// Numeric id.
    pub id: u16,
    /// Name (≤ 15 characters).
    pub name: String,
    /// Type: `bool`, `i32` or `f32`.
    #[serde(rename = "type")]
    pub ty: ParamKind,
    /// Default value.
    pub default: Value,
    /// Minimum, if bounded.
    #[serde(default)]
    pub min: Option<Value>,
    /// Maximum, if bounded.
    #[serde(default)]
    pub max: Option<Value>,
    /// Unit.
    pub unit: String,
    /// Documentation.
    pub doc: String,
}

/// One parameter's banks on one blimp.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ParamEntry {
    /// Name.
    pub name: String,
    /// Value in RAM, if read.
    #[serde(default)]
    pub active: Option<Value>,
    /// Value in flash, if read.
    #[serde(default)]
    pub stored: Option<Value>,
    /// Table default.
    pub default: Value,
}

/// Parameter values of one blimp (answer of `param.get`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct BlimpParams {
    /// Blimp label.
    pub blimp: String,
    /// Entries, table order.
    pub entries: Vec<ParamEntry>,
    /// Why reading failed, if it did.
    #[serde(default)]
    pub error: Option<String>,
}

/// One difference between a blimp and a reference (answer of `param.diff`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct ParamDiff {
    /// Blimp label.
    pub blimp: String,
    /// Parameter name.
    pub name: String,
    /// Reference value (profile, or default when no profile is given).
    pub expected: Value,
    /// Active value on the blimp.
    #[serde(default)]
    pub active: Option<Value>,
    /// Stored value on the blimp.
    #[serde(default)]
    pub stored: Option<Value>,
}

/// How a per-blimp parameter transaction ended.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, JsonSchema, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Values active, verified, stored and the stored hash confirmed.
    Committed,
    /// Values active and verified (no commit requested).
    Applied,
    /// Values active and verified, but the blimp refused to write flash (not in a safe state).
    NotCommitted,
    /// Something failed; see `reason`.
    #[default]
    Failed,
}

/// The result of a parameter transaction on one blimp.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct BlimpResult {
    /// Blimp label.
    pub blimp: String,
    /// MAC.
    pub mac: String,
    /// Outcome.
    pub outcome: Outcome,
    /// The stage reached: `set`, `verify`, `commit`, `confirm`, `done`.
    pub stage: String,
    /// Why it failed or was not committed.
    #[serde(default)]
    pub reason: Option<String>,
    /// Requests sent (retries included).
    pub attempts: u32,
    /// Stored hash confirmed at the end (hex).
    #[serde(default)]
    pub stored_hash: Option<String>,
    /// Time the transaction took on this blimp, ms.
    pub elapsed_ms: u64,
}

/// Report of a push (`param.push`, `param.set`, `param.revert`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct PushReport {
    /// One result per selected blimp.
    pub results: Vec<BlimpResult>,
}

impl PushReport {
    /// True when every blimp ended committed (or applied when no commit was asked).
    pub fn all_ok(&self) -> bool {
        self.results
            .iter()
            .all(|r| matches!(r.outcome, Outcome::Committed | Outcome::Applied))
    }
}

/// Progress of a parameter transaction (notification `param.progress`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct PushProgress {
    /// Operation id (the request's `op` or a station-chosen number).
    pub op: u64,
    /// Blimp label.
    pub blimp: String,
    /// Stage reached.
    pub stage: String,
    /// Blimps finished so far.
    pub done: usize,
    /// Blimps in the transaction.
    pub total: usize,
    /// Parameters of this blimp's push applied so far (`None`: the stage counts no
    /// parameters, e.g. commit, or the blimp takes them one at a time).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub values_done: Option<usize>,
    /// Parameters in this blimp's push.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub values_total: Option<usize>,
}

/// Result of `estop.all`: each blimp's confirmation.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct EstopReport {
    /// Blimps that confirmed.
    pub confirmed: Vec<String>,
    /// Blimps that never confirmed before the deadline.
    pub unreachable: Vec<String>,
    /// Blimps the e-stop was sent to on a link that cannot confirm (the legacy link): not
    /// waited for, and neither confirmed nor unreachable.
    #[serde(default)]
    pub unconfirmed: Vec<String>,
    /// Broadcast frames sent in the burst.
    pub burst: u32,
}

/// Result of a command that the blimp confirms.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct CommandResult {
    /// Blimp label.
    pub blimp: String,
    /// The blimp confirmed.
    pub confirmed: bool,
    /// Requests sent (retries included).
    pub attempts: u32,
    /// Time to confirmation, ms.
    pub elapsed_ms: u64,
    /// Detail (the blimp's refusal, for example).
    #[serde(default)]
    pub detail: Option<String>,
}

/// A roster entry (answer of `roster.list`, `roster.add`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct RosterEntry {
    /// Name.
    pub name: String,
    /// Radio id.
    pub id: u8,
    /// MAC.
    pub mac: String,
    /// Channel.
    pub channel: u8,
}

/// Answer of `station.info`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct StationInfo {
    /// Version of the API contract ([`crate::methods::API_VERSION`]; 0 from a station that
    /// predates it).
    #[serde(default)]
    pub api_version: u32,
    /// Station version.
    pub version: String,
    /// Radio protocol major version.
    pub proto_major: u16,
    /// The station's persisted epoch.
    pub epoch: u32,
    /// Socket path.
    pub socket: String,
    /// Blimps in the roster.
    pub roster: usize,
    /// This client's name as the station knows it.
    pub client: String,
}

/// One message of the command audit (`/mochi/commands`, schema `mochi.Command`, docs/recording.md):
/// the station records every state-changing API request at the server edge as the client sent
/// it, and then its answer, both under the same `id`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(tag = "phase", rename_all = "snake_case")]
pub enum CommandAudit {
    /// The request, with `params` exactly as the client sent them.
    Request {
        /// The audit's own station-wide id, shared by the request and its result.
        id: u64,
        /// The client's connection number.
        client: u64,
        /// The name the client gave in `client.hello` (empty without one).
        client_name: String,
        /// The API method.
        method: String,
        /// The params object as the client sent it.
        params: serde_json::Value,
    },
    /// The answer to the request of the same `id`.
    Result {
        /// The id of the request.
        id: u64,
        /// The client's connection number.
        client: u64,
        /// The name the client gave in `client.hello`.
        client_name: String,
        /// The API method.
        method: String,
        /// Whether the request succeeded.
        ok: bool,
        /// The result (`null` on an error).
        result: serde_json::Value,
        /// The error message, `null` on success.
        error: Option<String>,
    },
}
