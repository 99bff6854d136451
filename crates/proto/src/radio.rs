//! Radio protocol between the station and a blimp, end to end through the dongle.
//!
//! A sealed frame is `header (22 bytes, fixed layout) ‖ body (postcard) ‖ tag (8 bytes)`,
//! at most [`MAX_RADIO_FRAME`] = 250 bytes. The header's `kind` byte selects the [`Body`]
//! variant; the body bytes are the postcard encoding of that variant's fields (no variant
//! tag). Sealing and opening live in [`crate::auth`].

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::detection::Detection;
use crate::ids::{Mac, RadioId, SwarmId};
use crate::version::PROTO_BYTE;

/// Largest sealed radio frame (the ESP-NOW v1 payload limit).
pub const MAX_RADIO_FRAME: usize = 250;
/// Length of the fixed header.
pub const HEADER_LEN: usize = 22;
/// Length of the truncated authentication tag.
pub const TAG_LEN: usize = 8;
/// Largest body.
pub const MAX_RADIO_BODY: usize = MAX_RADIO_FRAME - HEADER_LEN - TAG_LEN;

/// Radio frame header. Byte layout (all little-endian):
///
/// | off | len | field    |
/// |-----|-----|----------|
/// | 0   | 1   | proto (major << 4 \| minor) |
/// | 1   | 1   | kind     |
/// | 2   | 2   | swarm    |
/// | 4   | 1   | src      |
/// | 5   | 1   | dst      |
/// | 6   | 4   | epoch    |
/// | 10  | 4   | counter  |
/// | 14  | 2   | seq      |
/// | 16  | 2   | ack      |
/// | 18  | 4   | ack_bits |
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct Header {
    /// Protocol version byte ([`PROTO_BYTE`]).
    pub proto: u8,
    /// Message kind (see [`Kind`]); [`crate::auth::seal`] fills it from the body.
    pub kind: u8,
    /// Swarm id.
    pub swarm: SwarmId,
    /// Sender's radio id (0 = station).
    pub src: RadioId,
    /// Receiver's radio id (255 = every blimp).
    pub dst: RadioId,
    /// Sender's boot epoch (persisted, bumped at every boot/start).
    pub epoch: u32,
    /// Sender's frame counter within the epoch (strictly increasing per stream).
    pub counter: u32,
    /// Message sequence number of the sender's stream to this receiver (retransmissions
    /// keep it).
    pub seq: u16,
    /// Highest sequence number received from the peer.
    pub ack: u16,
    /// Bit i set ⇔ the peer's seq `ack − i` was received (bit 0 = `ack` itself; 0 = no acks).
    pub ack_bits: u32,
}

impl Header {
    /// A header of the current protocol version with zero seq/ack fields and kind 0.
    pub const fn new(swarm: SwarmId, src: RadioId, dst: RadioId, epoch: u32, counter: u32) -> Self {
        Self {
            proto: PROTO_BYTE,
            kind: 0,
            swarm,
            src,
            dst,
            epoch,
            counter,
            seq: 0,
            ack: 0,
            ack_bits: 0,
        }
    }

    /// Write the fixed 22-byte layout.
    pub fn to_bytes(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        b[0] = self.proto;
        b[1] = self.kind;
        b[2..4].copy_from_slice(&self.swarm.to_le_bytes());
        b[4] = self.src;
        b[5] = self.dst;
        b[6..10].copy_from_slice(&self.epoch.to_le_bytes());
        b[10..14].copy_from_slice(&self.counter.to_le_bytes());
        b[14..16].copy_from_slice(&self.seq.to_le_bytes());
        b[16..18].copy_from_slice(&self.ack.to_le_bytes());
        b[18..22].copy_from_slice(&self.ack_bits.to_le_bytes());
        b
    }

    /// Read the fixed layout.
    pub fn from_bytes(b: &[u8; HEADER_LEN]) -> Self {
        let u16at = |i: usize| u16::from_le_bytes([b[i], b[i + 1]]);
        let u32at = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        Self {
            proto: b[0],
            kind: b[1],
            swarm: u16at(2),
            src: b[4],
            dst: b[5],
            epoch: u32at(6),
            counter: u32at(10),
            seq: u16at(14),
            ack: u16at(16),
            ack_bits: u32at(18),
        }
    }

    /// True if a blimp with radio id `me` should act on this frame.
    pub const fn is_for(&self, me: RadioId) -> bool {
        self.dst == me || self.dst == crate::ids::BROADCAST_ID
    }
}

/// The kind byte of each [`Body`] variant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
#[allow(missing_docs)]
pub enum Kind {
    Heartbeat = 0x01,
    Telemetry = 0x02,
    CameraGrid = 0x03,
    Control = 0x10,
    SetMode = 0x11,
    Stop = 0x12,
    EStop = 0x13,
    Land = 0x14,
    Service = 0x15,
    ServiceResult = 0x16,
    ParamGet = 0x20,
    ParamSet = 0x21,
    ParamValue = 0x22,
    ParamCommit = 0x23,
    ParamRevert = 0x24,
    ParamCommitResult = 0x25,
    ParamTable = 0x26,
    ParamEntry = 0x27,
    ParamSetBatch = 0x28,
    ParamBatchResult = 0x29,
    ParamRead = 0x2a,
    ParamValues = 0x2b,
    TelemetryRate = 0x30,
    Ack = 0x31,
    StationHello = 0x32,
}

impl Kind {
    /// Every kind this build knows.
    pub const ALL: [Kind; 25] = [
        Kind::Heartbeat,
        Kind::Telemetry,
        Kind::CameraGrid,
        Kind::Control,
        Kind::SetMode,
        Kind::Stop,
        Kind::EStop,
        Kind::Land,
        Kind::Service,
        Kind::ServiceResult,
        Kind::ParamGet,
        Kind::ParamSet,
        Kind::ParamValue,
        Kind::ParamCommit,
        Kind::ParamRevert,
        Kind::ParamCommitResult,
        Kind::ParamTable,
        Kind::ParamEntry,
        Kind::ParamSetBatch,
        Kind::ParamBatchResult,
        Kind::ParamRead,
        Kind::ParamValues,
        Kind::TelemetryRate,
        Kind::Ack,
        Kind::StationHello,
    ];

    /// The kind for a byte, if this build knows it.
    pub fn from_u8(b: u8) -> Option<Kind> {
        Kind::ALL.iter().copied().find(|k| *k as u8 == b)
    }

    /// The protocol minor version that added this kind: a peer announcing an older minor
    /// does not know it (docs/protocol.md §3, version plan).
    pub const fn since(self) -> u8 {
        use crate::version::{PARAM_BATCH_SINCE, STATION_HELLO_SINCE};
        match self {
            Kind::StationHello => STATION_HELLO_SINCE,
            Kind::ParamSetBatch | Kind::ParamBatchResult | Kind::ParamRead | Kind::ParamValues => {
                PARAM_BATCH_SINCE
            }
            _ => 0,
        }
    }
}

/// Requested flight mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
pub enum Mode {
    /// Motors off, hold nothing.
    Stop,
    /// Operator control (a lease, see [`Control`]).
    Manual,
    /// Autonomy: alternate balloon search and goal delivery.
    Auto,
    /// Autonomy, balloons only.
    AutoBalloon,
    /// Autonomy, goal only.
    AutoGoal,
    /// Descend and stop.
    Land,
}

/// What the blimp is actually doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[allow(missing_docs)]
pub enum FlightState {
    Booting,
    Arming,
    CalibratingEsc,
    Disarmed,
    Manual,
    /// Manual lease lapsed: holding height, thrust stopped.
    LeaseHold,
    RandomWalk,
    MoveToGoal,
    PassThroughGoal,
    Landing,
    Landed,
    EStopped,
    LowBattery,
    Service,
}

/// Bits of [`Heartbeat::faults`].
pub mod faults {
    /// IMU not responding or implausible.
    pub const IMU: u8 = 1 << 0;
    /// Barometer not responding.
    pub const BARO: u8 = 1 << 1;
    /// No frames from the camera.
    pub const CAMERA: u8 = 1 << 2;
    /// Battery below the warning level.
    pub const LOW_BATTERY: u8 = 1 << 3;
    /// A manual lease lapsed since the last heartbeat.
    pub const LEASE_LAPSED: u8 = 1 << 4;
    /// Flash store error.
    pub const FLASH: u8 = 1 << 5;
    /// Control loop overran its period.
    pub const OVERRUN: u8 = 1 << 6;
    /// Not provisioned / key problem.
    pub const AUTH: u8 = 1 << 7;
}

/// Periodic status of a blimp (about 2 Hz).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
pub struct Heartbeat {
    /// Requested mode.
    pub mode: Mode,
    /// Actual state.
    pub state: FlightState,
    /// Battery voltage, mV.
    pub battery_mv: u16,
    /// Hash of the parameter schema (ids, names, types).
    pub schema_hash: u32,
    /// Hash of the active values.
    pub active_hash: u32,
    /// Hash of the stored values.
    pub stored_hash: u32,
    /// Radio frames received (accepted).
    pub rx: u32,
    /// Radio frames sent.
    pub tx: u32,
    /// Radio frames dropped (auth, replay, decode, unknown kind).
    pub drops: u32,
    /// Milliseconds since boot.
    pub uptime_ms: u32,
    /// Fault bits ([`faults`]).
    pub faults: u8,
}

/// Flight telemetry (10 Hz or as set by `TelemetryRate`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
pub struct Telemetry {
    /// Blimp time, ms since boot.
    pub t_ms: u32,
    /// Height above the boot ground, m.
    pub height: f32,
    /// Vertical speed, m/s.
    pub vz: f32,
    /// Roll, rad.
    pub roll: f32,
    /// Pitch, rad.
    pub pitch: f32,
    /// Yaw, rad.
    pub yaw: f32,
    /// Yaw rate, rad/s.
    pub yaw_rate: f32,
    /// Height setpoint, m.
    pub height_sp: f32,
    /// Yaw setpoint, rad.
    pub yaw_sp: f32,
    /// Forward force setpoint, normalised.
    pub fx_sp: f32,
    /// Motor outputs, 0..1.
    pub motors: [f32; 2],
    /// Servo outputs, rad.
    pub servos: [f32; 2],
    /// Current balloon detection.
    pub balloon: Detection,
    /// Current goal detection.
    pub goal: Detection,
    /// Control-loop overruns since boot.
    pub overruns: u16,
}

/// Grid rows of the balloon detector.
pub const GRID_ROWS: u8 = 14;
/// Grid columns of the balloon detector.
pub const GRID_COLS: u8 = 21;
/// Bytes of the cell bitmap (14 × 21 = 294 bits).
pub const GRID_BYTES: usize = 37;

/// Activated cells of the balloon detector, for the console (about 1 Hz).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
pub struct CameraGrid {
    /// Blimp time, ms.
    pub t_ms: u32,
    /// Rows (14).
    pub rows: u8,
    /// Columns (21).
    pub cols: u8,
    /// Cell (r, c) is bit `i = r·cols + c`: byte `i / 8`, bit `i % 8` (LSB first).
    #[serde(with = "fixed_bytes")]
    #[cfg_attr(feature = "schemars", schemars(with = "std::vec::Vec<u8>"))]
    pub bits: [u8; GRID_BYTES],
    /// Cell (row, col) of the tracked centre, if any.
    pub centre: Option<(u8, u8)>,
}

impl CameraGrid {
    /// An empty 14 × 21 grid.
    pub const fn empty(t_ms: u32) -> Self {
        Self {
            t_ms,
            rows: GRID_ROWS,
            cols: GRID_COLS,
            bits: [0; GRID_BYTES],
            centre: None,
        }
    }

    /// Is cell (r, c) activated? Out-of-range cells are not.
    pub fn get(&self, r: u8, c: u8) -> bool {
        if r >= self.rows || c >= self.cols {
            return false;
        }
        let i = r as usize * self.cols as usize + c as usize;
        self.bits
            .get(i / 8)
            .is_some_and(|b| b & (1 << (i % 8)) != 0)
    }

    /// Set cell (r, c); ignored when out of range.
    pub fn set(&mut self, r: u8, c: u8, on: bool) {
        if r >= self.rows || c >= self.cols {
            return;
        }
        let i = r as usize * self.cols as usize + c as usize;
        if let Some(b) = self.bits.get_mut(i / 8) {
            if on {
                *b |= 1 << (i % 8);
            } else {
                *b &= !(1 << (i % 8));
            }
        }
    }
}

/// Manual inputs: ABSOLUTE setpoints. Sending the same `Control` twice has the same effect
/// as once, so a lost or duplicated frame does no harm. (The original sent increments,
/// `z_sp = z + 5·p[2]`, which accumulate errors under loss; this is a deliberate change.)
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct ManualInputs {
    /// Height setpoint, m above the boot ground.
    pub height_sp: f32,
    /// Yaw setpoint, rad (world frame).
    pub yaw_sp: f32,
    /// Forward force, normalised −1..1.
    pub fx: f32,
    /// Auxiliary output (e.g. a gripper), normalised.
    pub aux: f32,
}

/// Operator control: optional mode request, manual inputs and the lease length.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Control {
    /// Mode to switch to, or `None` to keep the current one.
    pub mode: Option<Mode>,
    /// Setpoints, used in Manual.
    pub manual: ManualInputs,
    /// The manual lease this frame grants, ms (0 = the blimp's default).
    pub lease_ms: u16,
}

/// E-stop action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum EStopAction {
    /// Stop all actuators and latch until released.
    Latch,
    /// Release the latch (the blimp stays disarmed until given a mode).
    Release,
}

/// Land scope.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum LandScope {
    /// The addressed blimp.
    One,
    /// Every blimp receiving it (used with broadcast).
    All,
}

/// Service (maintenance) requests; only honoured while disarmed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ServiceRequest {
    /// Run the ESC calibration sequence.
    CalibrateEsc,
    /// Drive one actuator at a level for a time.
    TestActuator {
        /// Actuator index (0, 1 motors; 2, 3 servos).
        index: u8,
        /// Level, normalised 0..1.
        level: f32,
        /// Duration, ms.
        ms: u16,
    },
}

/// Outcome of a service request.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ServiceStatus {
    /// Started; a second result follows when done.
    Started,
    /// Finished.
    Done,
    /// Refused: not in a safe state.
    NotSafe,
    /// Refused: bad index or level.
    Invalid,
    /// Failed while running.
    Failed,
}

/// Reply to a [`ServiceRequest`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ServiceResult {
    /// The request this answers.
    pub request: ServiceRequest,
    /// What happened.
    pub status: ServiceStatus,
}

/// A parameter value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Value {
    /// Boolean.
    Bool(bool),
    /// 32-bit integer.
    I32(i32),
    /// 32-bit float.
    F32(f32),
}

impl Value {
    /// The value's type.
    pub const fn ty(&self) -> ValueType {
        match self {
            Value::Bool(_) => ValueType::Bool,
            Value::I32(_) => ValueType::I32,
            Value::F32(_) => ValueType::F32,
        }
    }
}

/// A parameter type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ValueType {
    /// Boolean.
    Bool,
    /// 32-bit integer.
    I32,
    /// 32-bit float.
    F32,
}

/// Parameter bank.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Bank {
    /// Compiled-in defaults.
    Default,
    /// Values in use (RAM).
    Active,
    /// Values in flash.
    Stored,
}

/// Result of a parameter operation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ParamResult {
    /// Done.
    Ok,
    /// No parameter with that id.
    UnknownId,
    /// Value of another type.
    WrongType,
    /// Outside [min, max].
    OutOfRange,
    /// Not allowed in the current state (e.g. flash write while flying).
    NotSafe,
    /// The parameter cannot be set.
    ReadOnly,
    /// Flash write or read-back failed.
    FlashError,
    /// Another operation is in progress.
    Busy,
}

/// Longest parameter name.
pub const MAX_PARAM_NAME: usize = 15;
/// Longest parameter unit.
pub const MAX_PARAM_UNIT: usize = 7;
/// Entries per `ParamTable` page.
pub const PARAM_PAGE: u16 = 8;

/// Bits of [`ParamEntry::flags`].
pub mod param_flags {
    /// Cannot be set over the radio.
    pub const READ_ONLY: u8 = 1 << 0;
    /// Takes effect after a reboot only.
    pub const REBOOT: u8 = 1 << 1;
    /// May only be changed in a safe state (disarmed / landed).
    pub const SAFE_ONLY: u8 = 1 << 2;
}

/// One row of a blimp's parameter table: enough for a station that does not know the
/// table to list and validate it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamEntry {
    /// Position in the table (0-based).
    pub index: u16,
    /// Number of parameters in the table.
    pub count: u16,
    /// Parameter id.
    pub id: u16,
    /// Name, ≤ 15 bytes.
    pub name: heapless::String<MAX_PARAM_NAME>,
    /// Type.
    pub ty: ValueType,
    /// Default value.
    pub default: Value,
    /// Minimum (same type; `Bool(false)` for booleans).
    pub min: Value,
    /// Maximum.
    pub max: Value,
    /// Unit, ≤ 7 bytes (e.g. "m", "rad/s").
    pub unit: heapless::String<MAX_PARAM_UNIT>,
    /// [`param_flags`] bits.
    pub flags: u8,
}

/// Entries of one [`ParamSetBatch`]: as many as fit the radio body when every entry has its
/// largest encoding (id 3 bytes, value 6 bytes).
pub const MAX_PARAM_BATCH: usize = 23;
/// Values of one [`ParamValues`] answer (each at most 6 bytes).
pub const MAX_PARAM_VALUES: usize = 34;

/// One parameter of a batch: id and value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamPair {
    /// Parameter id.
    pub id: u16,
    /// Value.
    pub value: Value,
}

/// Station → blimp: set several parameters of the active bank at once. All or nothing: the
/// blimp checks every entry (known id, not read-only, type, range, safe state for
/// `SAFE_ONLY` parameters) before it applies any; one refused entry leaves the active bank
/// as it was.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamSetBatch {
    /// Transaction the batch belongs to (chosen by the station; echoed in the result).
    pub txn: u16,
    /// Position of the batch's first entry in the transaction (echoed in the result).
    pub first: u16,
    /// The values, applied in order.
    pub entries: heapless::Vec<ParamPair, MAX_PARAM_BATCH>,
    /// Commit after this batch: when the batch is applied and the active bank's hash is then
    /// this one (the hash the station expects at the end of the whole transaction), the blimp
    /// writes the active bank to the stored bank (in a safe state only) and says so in the
    /// result's `commit`. Any other hash: nothing is stored.
    pub commit: Option<u32>,
}

/// Blimp → station: the outcome of one [`ParamSetBatch`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamBatchResult {
    /// The batch's transaction.
    pub txn: u16,
    /// The batch's `first`.
    pub first: u16,
    /// Entries the batch carried.
    pub count: u8,
    /// `Ok` (every entry applied) or the refusal of the first refused entry (none applied).
    pub result: ParamResult,
    /// The id of the refused entry (`None` when `result` is `Ok`).
    pub failed: Option<u16>,
    /// Hash of the active bank afterwards (as in the heartbeat).
    pub active_hash: u32,
    /// On `Ok`: each entry's active value before the batch, in the batch's order (what a
    /// station sends back, in reverse order, to undo it). Empty on a refusal.
    pub previous: heapless::Vec<Value, MAX_PARAM_BATCH>,
    /// The outcome of the commit the batch asked for: `None` when it asked for none or the
    /// active hash after the batch was not the one it named (nothing stored); `Ok` when the
    /// stored bank is now the active bank (stored hash = `active_hash`); `NotSafe` or
    /// `FlashError` as for [`Body::ParamCommit`].
    pub commit: Option<ParamResult>,
}

/// Station → blimp: read `count` values of a bank by table position, from `first`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ParamRead {
    /// Bank to read.
    pub bank: Bank,
    /// Table position of the first value.
    pub first: u16,
    /// Values wanted (at most [`MAX_PARAM_VALUES`] are answered).
    pub count: u8,
}

/// Blimp → station: values of a bank by table position (answer to [`ParamRead`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamValues {
    /// Bank read.
    pub bank: Bank,
    /// Table position of the first value.
    pub first: u16,
    /// Parameters in the blimp's table.
    pub table_len: u16,
    /// Hash of the whole bank (as in the heartbeat).
    pub hash: u32,
    /// Values at positions `first ..`; fewer than asked at the end of the table.
    pub values: heapless::Vec<Value, MAX_PARAM_VALUES>,
}

/// Radio message bodies; the header's `kind` byte selects the variant.
#[derive(Clone, Debug, PartialEq)]
pub enum Body {
    /// Blimp → station status.
    Heartbeat(Heartbeat),
    /// Blimp → station flight data.
    Telemetry(Telemetry),
    /// Blimp → station detector grid.
    CameraGrid(CameraGrid),
    /// Station → blimp operator control.
    Control(Control),
    /// Station → blimp mode request.
    SetMode(Mode),
    /// Station → blimp: stop actuators now (not latched).
    Stop,
    /// Station → blimp emergency stop.
    EStop(EStopAction),
    /// Station → blimp land.
    Land(LandScope),
    /// Station → blimp maintenance.
    Service(ServiceRequest),
    /// Blimp → station maintenance outcome.
    ServiceResult(ServiceResult),
    /// Station → blimp: read a parameter from a bank.
    ParamGet {
        /// Parameter id.
        id: u16,
        /// Bank to read.
        bank: Bank,
    },
    /// Station → blimp: set a parameter's active value.
    ParamSet {
        /// Parameter id.
        id: u16,
        /// New active value.
        value: Value,
    },
    /// Blimp → station: a parameter value (answer to Get and Set).
    ParamValue {
        /// Parameter id.
        id: u16,
        /// Bank it was read from.
        bank: Bank,
        /// Value in that bank (after the operation).
        value: Value,
        /// Outcome.
        result: ParamResult,
    },
    /// Station → blimp: write active → stored (flash), in a safe state.
    ParamCommit,
    /// Station → blimp: copy stored → active.
    ParamRevert,
    /// Blimp → station: outcome of Commit or Revert.
    ParamCommitResult {
        /// Outcome.
        result: ParamResult,
        /// Hash of the stored values afterwards.
        stored_hash: u32,
    },
    /// Station → blimp: list entries `page·8 .. page·8+8` (one `ParamEntry` frame each).
    ParamTable {
        /// Page number.
        page: u8,
    },
    /// Blimp → station: one table row.
    ParamEntry(ParamEntry),
    /// Station → blimp: set several active values, all or nothing (protocol 1.2).
    ParamSetBatch(ParamSetBatch),
    /// Blimp → station: outcome of a batch (protocol 1.2).
    ParamBatchResult(ParamBatchResult),
    /// Station → blimp: read values of a bank by table position (protocol 1.2).
    ParamRead(ParamRead),
    /// Blimp → station: values of a bank (protocol 1.2).
    ParamValues(ParamValues),
    /// Station → blimp: telemetry rate, Hz (0 = off).
    TelemetryRate {
        /// Rate, Hz.
        hz: u8,
    },
    /// Either way: nothing but the header's seq/ack fields.
    Ack,
    /// Station → every blimp (broadcast): the MAC of the dongle the station speaks through
    /// on this channel. A blimp sends its reports to the dongle named by the latest
    /// authentic announcement (never to the MAC a frame happened to arrive from), and to
    /// broadcast until it has heard one.
    StationHello {
        /// The station's dongle on the receiver's channel.
        dongle: Mac,
    },
}

/// Why a body could not be encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyEncodeError {
    /// Longer than the buffer.
    TooLong,
}

/// Why a body could not be decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyDecodeError {
    /// A kind this build does not know (skip and count it).
    UnknownKind(u8),
    /// Known kind, bad bytes.
    Decode,
}

impl fmt::Display for BodyDecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BodyDecodeError::UnknownKind(k) => write!(f, "unknown message kind 0x{k:02x}"),
            BodyDecodeError::Decode => f.write_str("message body does not decode"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for BodyDecodeError {}

impl fmt::Display for BodyEncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("message body does not fit the buffer")
    }
}

#[cfg(feature = "std")]
impl std::error::Error for BodyEncodeError {}

fn put<T: Serialize>(v: &T, out: &mut [u8]) -> Result<usize, BodyEncodeError> {
    postcard::to_slice(v, out)
        .map(|s| s.len())
        .map_err(|_| BodyEncodeError::TooLong)
}

fn take<T: serde::de::DeserializeOwned>(b: &[u8]) -> Result<T, BodyDecodeError> {
    postcard::take_from_bytes::<T>(b)
        .map(|(v, _)| v)
        .map_err(|_| BodyDecodeError::Decode)
}

impl Body {
    /// The kind of this body.
    pub const fn kind(&self) -> Kind {
        match self {
            Body::Heartbeat(_) => Kind::Heartbeat,
            Body::Telemetry(_) => Kind::Telemetry,
            Body::CameraGrid(_) => Kind::CameraGrid,
            Body::Control(_) => Kind::Control,
            Body::SetMode(_) => Kind::SetMode,
            Body::Stop => Kind::Stop,
            Body::EStop(_) => Kind::EStop,
            Body::Land(_) => Kind::Land,
            Body::Service(_) => Kind::Service,
            Body::ServiceResult(_) => Kind::ServiceResult,
            Body::ParamGet { .. } => Kind::ParamGet,
            Body::ParamSet { .. } => Kind::ParamSet,
            Body::ParamValue { .. } => Kind::ParamValue,
            Body::ParamCommit => Kind::ParamCommit,
            Body::ParamRevert => Kind::ParamRevert,
            Body::ParamCommitResult { .. } => Kind::ParamCommitResult,
            Body::ParamTable { .. } => Kind::ParamTable,
            Body::ParamEntry(_) => Kind::ParamEntry,
            Body::ParamSetBatch(_) => Kind::ParamSetBatch,
            Body::ParamBatchResult(_) => Kind::ParamBatchResult,
            Body::ParamRead(_) => Kind::ParamRead,
            Body::ParamValues(_) => Kind::ParamValues,
            Body::TelemetryRate { .. } => Kind::TelemetryRate,
            Body::Ack => Kind::Ack,
            Body::StationHello { .. } => Kind::StationHello,
        }
    }

    /// Postcard-encode the variant's fields (without a variant tag) into `out`.
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, BodyEncodeError> {
        match self {
            Body::Heartbeat(v) => put(v, out),
            Body::Telemetry(v) => put(v, out),
            Body::CameraGrid(v) => put(v, out),
            Body::Control(v) => put(v, out),
            Body::SetMode(v) => put(v, out),
            Body::EStop(v) => put(v, out),
            Body::Land(v) => put(v, out),
            Body::Service(v) => put(v, out),
            Body::ServiceResult(v) => put(v, out),
            Body::ParamGet { id, bank } => put(&(id, bank), out),
            Body::ParamSet { id, value } => put(&(id, value), out),
            Body::ParamValue {
                id,
                bank,
                value,
                result,
            } => put(&(id, bank, value, result), out),
            Body::ParamCommitResult {
                result,
                stored_hash,
            } => put(&(result, stored_hash), out),
            Body::ParamTable { page } => put(page, out),
            Body::ParamEntry(v) => put(v, out),
            Body::ParamSetBatch(v) => put(v, out),
            Body::ParamBatchResult(v) => put(v, out),
            Body::ParamRead(v) => put(v, out),
            Body::ParamValues(v) => put(v, out),
            Body::TelemetryRate { hz } => put(hz, out),
            Body::StationHello { dongle } => put(dongle, out),
            Body::Stop | Body::ParamCommit | Body::ParamRevert | Body::Ack => Ok(0),
        }
    }

    /// Decode the body bytes of a frame of kind `kind`. Trailing bytes are ignored (a later
    /// minor version may append fields).
    pub fn decode(kind: u8, b: &[u8]) -> Result<Body, BodyDecodeError> {
        let k = Kind::from_u8(kind).ok_or(BodyDecodeError::UnknownKind(kind))?;
        Ok(match k {
            Kind::Heartbeat => Body::Heartbeat(take(b)?),
            Kind::Telemetry => Body::Telemetry(take(b)?),
            Kind::CameraGrid => Body::CameraGrid(take(b)?),
            Kind::Control => Body::Control(take(b)?),
            Kind::SetMode => Body::SetMode(take(b)?),
            Kind::Stop => Body::Stop,
            Kind::EStop => Body::EStop(take(b)?),
            Kind::Land => Body::Land(take(b)?),
            Kind::Service => Body::Service(take(b)?),
            Kind::ServiceResult => Body::ServiceResult(take(b)?),
            Kind::ParamGet => {
                let (id, bank) = take(b)?;
                Body::ParamGet { id, bank }
            }
            Kind::ParamSet => {
                let (id, value) = take(b)?;
                Body::ParamSet { id, value }
            }
            Kind::ParamValue => {
                let (id, bank, value, result) = take(b)?;
                Body::ParamValue {
                    id,
                    bank,
                    value,
                    result,
                }
            }
            Kind::ParamCommit => Body::ParamCommit,
            Kind::ParamRevert => Body::ParamRevert,
            Kind::ParamCommitResult => {
                let (result, stored_hash) = take(b)?;
                Body::ParamCommitResult {
                    result,
                    stored_hash,
                }
            }
            Kind::ParamTable => Body::ParamTable { page: take(b)? },
            Kind::ParamEntry => Body::ParamEntry(take(b)?),
            Kind::ParamSetBatch => Body::ParamSetBatch(take(b)?),
            Kind::ParamBatchResult => Body::ParamBatchResult(take(b)?),
            Kind::ParamRead => Body::ParamRead(take(b)?),
            Kind::ParamValues => Body::ParamValues(take(b)?),
            Kind::TelemetryRate => Body::TelemetryRate { hz: take(b)? },
            Kind::Ack => Body::Ack,
            Kind::StationHello => Body::StationHello { dongle: take(b)? },
        })
    }

    /// Should the sender track this message for retransmission until acknowledged?
    /// Parameter, mode, land, service and E-stop-release traffic: yes. `Control` (the next
    /// one supersedes it), `Stop`/`EStop` latch (sent as bursts), telemetry-type messages
    /// and `Ack`: no.
    pub const fn reliable(&self) -> bool {
        matches!(
            self,
            Body::SetMode(_)
                | Body::Land(_)
                | Body::Service(_)
                | Body::ServiceResult(_)
                | Body::EStop(EStopAction::Release)
                | Body::ParamGet { .. }
                | Body::ParamSet { .. }
                | Body::ParamValue { .. }
                | Body::ParamCommit
                | Body::ParamRevert
                | Body::ParamCommitResult { .. }
                | Body::ParamTable { .. }
                | Body::ParamEntry(_)
                | Body::ParamSetBatch(_)
                | Body::ParamBatchResult(_)
                | Body::ParamRead(_)
                | Body::ParamValues(_)
                | Body::TelemetryRate { .. }
        )
    }

    /// Priority class the station should give this body on the dongle.
    pub const fn priority(&self) -> crate::serial::Priority {
        use crate::serial::Priority;
        match self {
            Body::EStop(_) | Body::Stop => Priority::EStop,
            Body::Control(_) => Priority::Manual,
            Body::SetMode(_)
            | Body::Land(_)
            | Body::Service(_)
            | Body::Ack
            | Body::StationHello { .. } => Priority::Command,
            Body::ParamGet { .. }
            | Body::ParamSet { .. }
            | Body::ParamCommit
            | Body::ParamRevert
            | Body::ParamValue { .. }
            | Body::ParamCommitResult { .. }
            | Body::ParamSetBatch(_)
            | Body::ParamBatchResult(_)
            | Body::ParamRead(_)
            | Body::ParamValues(_) => Priority::Param,
            _ => Priority::Bulk,
        }
    }
}

/// Serde for byte arrays longer than 32 (serde's own impls stop there): a tuple of N bytes,
/// which postcard writes as N raw bytes, exactly like a shorter array.
mod fixed_bytes {
    use core::fmt;
    use core::marker::PhantomData;

    use serde::de::{Error, SeqAccess, Visitor};
    use serde::ser::SerializeTuple;
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer, const N: usize>(v: &[u8; N], s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(N)?;
        for b in v {
            t.serialize_element(b)?;
        }
        t.end()
    }

    struct V<const N: usize>(PhantomData<[u8; N]>);

    impl<'de, const N: usize> Visitor<'de> for V<N> {
        type Value = [u8; N];
        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            write!(f, "{N} bytes")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[u8; N], A::Error> {
            let mut out = [0u8; N];
            for (i, b) in out.iter_mut().enumerate() {
                *b = seq
                    .next_element()?
                    .ok_or_else(|| A::Error::invalid_length(i, &self))?;
            }
            Ok(out)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[u8; N], D::Error> {
        d.deserialize_tuple(N, V::<N>(PhantomData))
    }
}
