//! Encoders for every PC → transceiver frame of the original protocol, and the payloads the
//! transceiver forwards over ESP-NOW.
//!
//! Framing (original §1.2): one ASCII opcode byte, then a fixed binary body, little-endian,
//! no length, no checksum, no sync word.
//!
//! | Op  | Body                                   | Total |
//! |-----|----------------------------------------|-------|
//! | `A` | MAC (6)                                | 7     |
//! | `R` | MAC (6)                                | 7     |
//! | `C` | MAC (6) + 13 × f32 LE (52)             | 59    |
//! | `D` | MAC (6) + preference message (≤ 250)   | 7 + n |
//! | `G` | MAC (6)                                | 7     |
//! | `I` | —                                      | 1     |

use mochi_proto::ids::Mac;
use thiserror::Error;

/// Number of floats in the original control vector.
pub const CONTROL_LEN: usize = 13;
/// Bytes of a `C` frame (opcode + MAC + 13 floats).
pub const C_FRAME_LEN: usize = 1 + 6 + 4 * CONTROL_LEN;
/// First byte of a preference message.
pub const PREF_MAGIC: u8 = 0x68;
/// First byte of the "register ground station" ESP-NOW message the transceiver sends on `G`.
pub const GROUND_MAGIC: u8 = 0x70;
/// Longest key the ESP32 NVS stores (longer keys fail silently in the original).
pub const MAX_KEY_LEN: usize = 15;
/// Largest ESP-NOW payload the transceiver forwards for a `D` frame.
pub const MAX_PREF_MESSAGE: usize = 250;
/// Bytes of the blimp's telemetry packet (`int32 flag; float values[6]`).
pub const RECEIVED_DATA_LEN: usize = 28;
/// Bytes of the raw telemetry reply to `I`, before its CRLF.
pub const TELEMETRY_REPLY_LEN: usize = 24;

/// Opcodes.
pub mod op {
    /// Add an ESP-NOW peer.
    pub const ADD: u8 = b'A';
    /// Remove an ESP-NOW peer.
    pub const REMOVE: u8 = b'R';
    /// Control vector.
    pub const CONTROL: u8 = b'C';
    /// Preference message.
    pub const PREF: u8 = b'D';
    /// Register the ground station on a blimp.
    pub const GROUND: u8 = b'G';
    /// Telemetry request.
    pub const TELEMETRY: u8 = b'I';
}

/// A typed preference value, as the original's `ParamManager` stores it.
#[derive(Debug, Clone, PartialEq)]
pub enum PrefValue {
    /// Type 0x01, int32 LE (`putInt`).
    Int(i32),
    /// Type 0x02, float32 LE (`putFloat`).
    Float(f32),
    /// Type 0x03, string: the rest of the packet (`putString`).
    Str(String),
    /// Type 0x04, bool, one byte (`putBool`).
    Bool(bool),
}

impl PrefValue {
    /// The type byte on the wire.
    pub fn type_byte(&self) -> u8 {
        match self {
            PrefValue::Int(_) => 0x01,
            PrefValue::Float(_) => 0x02,
            PrefValue::Str(_) => 0x03,
            PrefValue::Bool(_) => 0x04,
        }
    }

    fn put(&self, out: &mut Vec<u8>) {
        match self {
            PrefValue::Int(i) => out.extend_from_slice(&i.to_le_bytes()),
            PrefValue::Float(f) => out.extend_from_slice(&f.to_le_bytes()),
            PrefValue::Str(s) => out.extend_from_slice(s.as_bytes()),
            PrefValue::Bool(b) => out.push(u8::from(*b)),
        }
    }
}

/// Why a preference cannot be sent.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum PrefError {
    /// The key is longer than the NVS limit: the original blimp would accept the message and
    /// silently fail to store it, so the ground refuses it.
    #[error(
        "preference key {key:?} is {len} characters; the original firmware's flash (ESP32 NVS) \
         stores at most 15, and would silently drop it"
    )]
    KeyTooLong {
        /// The key.
        key: String,
        /// Its length in bytes.
        len: usize,
    },
    /// Empty key.
    #[error("preference key is empty")]
    EmptyKey,
    /// Not printable ASCII (NVS keys are C strings).
    #[error("preference key {0:?} must be printable ASCII without spaces")]
    BadKey(String),
    /// The whole message does not fit one ESP-NOW payload.
    #[error("preference message of {0} bytes exceeds the 250-byte ESP-NOW payload")]
    TooLong(usize),
}

/// Check a key against the NVS rules.
pub fn check_key(key: &str) -> Result<(), PrefError> {
    if key.is_empty() {
        return Err(PrefError::EmptyKey);
    }
    if !key.bytes().all(|b| b.is_ascii_graphic()) {
        return Err(PrefError::BadKey(key.to_string()));
    }
    if key.len() > MAX_KEY_LEN {
        return Err(PrefError::KeyTooLong {
            key: key.to_string(),
            len: key.len(),
        });
    }
    Ok(())
}

/// The preference message `[0x68][type][keylen][key][value]` (also the ESP-NOW payload).
pub fn pref_message(key: &str, value: &PrefValue) -> Result<Vec<u8>, PrefError> {
    check_key(key)?;
    let mut out = Vec::with_capacity(3 + key.len() + 4);
    out.push(PREF_MAGIC);
    out.push(value.type_byte());
    out.push(key.len() as u8); // ≤ 15 after check_key
    out.extend_from_slice(key.as_bytes());
    value.put(&mut out);
    if out.len() > MAX_PREF_MESSAGE {
        return Err(PrefError::TooLong(out.len()));
    }
    Ok(out)
}

/// Decode a preference message (what the fake blimp side sees); `None` if malformed.
pub fn parse_pref_message(b: &[u8]) -> Option<(String, PrefValue)> {
    let (&magic, rest) = b.split_first()?;
    if magic != PREF_MAGIC {
        return None;
    }
    let (&ty, rest) = rest.split_first()?;
    let (&klen, rest) = rest.split_first()?;
    let klen = klen as usize;
    let key = std::str::from_utf8(rest.get(..klen)?).ok()?.to_string();
    let v = rest.get(klen..)?;
    let arr4 = |v: &[u8]| -> Option<[u8; 4]> { v.get(..4)?.try_into().ok() };
    let value = match ty {
        0x01 => PrefValue::Int(i32::from_le_bytes(arr4(v)?)),
        0x02 => PrefValue::Float(f32::from_le_bytes(arr4(v)?)),
        0x03 => PrefValue::Str(String::from_utf8_lossy(v).into_owned()),
        0x04 => PrefValue::Bool(*v.first()? != 0),
        _ => return None,
    };
    Some((key, value))
}

/// One PC → transceiver frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Frame {
    /// `A`: add an ESP-NOW peer.
    AddPeer(Mac),
    /// `R`: remove an ESP-NOW peer.
    RemovePeer(Mac),
    /// `C`: a 13-float control vector to a blimp (or broadcast).
    Control(Mac, [f32; CONTROL_LEN]),
    /// `D`: a preference message, already encoded by [`pref_message`].
    Pref(Mac, Vec<u8>),
    /// `G`: make that blimp send its telemetry to this transceiver.
    RegisterGround(Mac),
    /// `I`: ask for the stored telemetry.
    TelemetryRequest,
}

impl Frame {
    /// A `D` frame for one typed preference; refuses keys the original cannot store.
    pub fn pref(mac: Mac, key: &str, value: &PrefValue) -> Result<Frame, PrefError> {
        Ok(Frame::Pref(mac, pref_message(key, value)?))
    }

    /// The opcode byte.
    pub fn opcode(&self) -> u8 {
        match self {
            Frame::AddPeer(_) => op::ADD,
            Frame::RemovePeer(_) => op::REMOVE,
            Frame::Control(..) => op::CONTROL,
            Frame::Pref(..) => op::PREF,
            Frame::RegisterGround(_) => op::GROUND,
            Frame::TelemetryRequest => op::TELEMETRY,
        }
    }

    /// The bytes on the serial line.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = vec![self.opcode()];
        match self {
            Frame::AddPeer(m) | Frame::RemovePeer(m) | Frame::RegisterGround(m) => {
                out.extend_from_slice(&m.0)
            }
            Frame::Control(m, v) => {
                out.extend_from_slice(&m.0);
                for f in v {
                    out.extend_from_slice(&f.to_le_bytes());
                }
            }
            Frame::Pref(m, msg) => {
                out.extend_from_slice(&m.0);
                out.extend_from_slice(msg);
            }
            Frame::TelemetryRequest => {}
        }
        out
    }

    /// True for a `D` frame: the transceiver takes whatever follows the MAC in the same USB
    /// transfer as the message, so nothing may be written right after it.
    pub fn needs_gap(&self) -> bool {
        matches!(self, Frame::Pref(..))
    }
}

/// The original telemetry sample (`ReceivedData.values`, the `I` reply).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegacyTelemetry {
    /// Height (barometer, relative to boot), m.
    pub height: f32,
    /// Yaw (unit as the firmware reports it; see `yaw_unit` in `config/legacy.toml`).
    pub yaw: f32,
    /// Camera detection x, pixels.
    pub nicla_x: f32,
    /// Camera detection y, pixels.
    pub nicla_y: f32,
    /// Camera detection size, pixels (0 = nothing).
    pub nicla_w: f32,
    /// Battery, V.
    pub battery: f32,
}

impl LegacyTelemetry {
    /// The six floats in wire order.
    pub fn values(&self) -> [f32; 6] {
        [
            self.height,
            self.yaw,
            self.nicla_x,
            self.nicla_y,
            self.nicla_w,
            self.battery,
        ]
    }

    /// From the six floats in wire order.
    pub fn from_values(v: [f32; 6]) -> Self {
        Self {
            height: v[0],
            yaw: v[1],
            nicla_x: v[2],
            nicla_y: v[3],
            nicla_w: v[4],
            battery: v[5],
        }
    }

    /// The 24 raw bytes of the `I` reply.
    pub fn to_bytes(&self) -> [u8; TELEMETRY_REPLY_LEN] {
        let mut b = [0u8; TELEMETRY_REPLY_LEN];
        for (i, f) in self.values().iter().enumerate() {
            b[i * 4..i * 4 + 4].copy_from_slice(&f.to_le_bytes());
        }
        b
    }

    /// From the 24 raw bytes of the `I` reply.
    pub fn from_bytes(b: &[u8; TELEMETRY_REPLY_LEN]) -> Self {
        let mut v = [0f32; 6];
        for (i, x) in v.iter_mut().enumerate() {
            *x = f32::from_le_bytes([b[i * 4], b[i * 4 + 1], b[i * 4 + 2], b[i * 4 + 3]]);
        }
        Self::from_values(v)
    }
}

/// The blimp's 28-byte ESP-NOW telemetry packet `{int32 flag; float values[6]}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReceivedData {
    /// Slot index (the blimp firmware sends 1; the transceiver answers `I` from slot 1).
    pub flag: i32,
    /// The sample.
    pub values: LegacyTelemetry,
}

impl ReceivedData {
    /// The 28 bytes.
    pub fn to_bytes(&self) -> [u8; RECEIVED_DATA_LEN] {
        let mut b = [0u8; RECEIVED_DATA_LEN];
        b[..4].copy_from_slice(&self.flag.to_le_bytes());
        b[4..].copy_from_slice(&self.values.to_bytes());
        b
    }

    /// From exactly 28 bytes (the transceiver ignores any other length).
    pub fn from_bytes(b: &[u8]) -> Option<Self> {
        if b.len() != RECEIVED_DATA_LEN {
            return None;
        }
        let flag = i32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        let raw: &[u8; TELEMETRY_REPLY_LEN] = b[4..].try_into().ok()?;
        Some(Self {
            flag,
            values: LegacyTelemetry::from_bytes(raw),
        })
    }
}
