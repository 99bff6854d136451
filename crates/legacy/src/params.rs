//! mochi parameters → the original's flash keys and types, and the link settings, from
//! `config/legacy.toml`.
//!
//! The default mapping is the `legacy` column of mochi-params' table
//! (`mochi_params::TABLE[i].legacy`, the original NVS key, `""` when the original has no such
//! key); the original's types follow mochi's (bool → `putBool`, i32 → `putInt`,
//! f32 → `putFloat`). `config/legacy.toml` documents the mapping and may override a key or
//! its type, or disable it (`key = ""`). Keys longer than 15 characters are refused when the
//! file is loaded, because the original's NVS would accept the message and silently fail.

use std::collections::BTreeMap;
use std::path::Path;

use mochi_params::{Kind, TABLE, Value};
use mochi_proto::ids::Mac;
use serde::Deserialize;
use thiserror::Error;

use crate::codec::{Frame, PrefError, PrefValue, check_key};
use crate::control::{ControlVector, LegacyMode, ManualSettings};

/// The type the original firmware reads a key with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LegacyType {
    /// `getInt` / `putInt`.
    Int,
    /// `getFloat` / `putFloat`.
    Float,
    /// `getBool` / `putBool`.
    Bool,
}

impl LegacyType {
    fn of(k: Kind) -> Self {
        match k {
            Kind::Bool => LegacyType::Bool,
            Kind::I32 => LegacyType::Int,
            Kind::F32 => LegacyType::Float,
        }
    }
}

/// One mapped parameter.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LegacyKey {
    /// The original's NVS key (≤ 15 characters).
    pub key: String,
    /// The type the original reads it with.
    pub ty: LegacyType,
}

/// Why the mapping or a value cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamMapError {
    /// The TOML does not parse.
    #[error("config/legacy.toml: {0}")]
    Toml(String),
    /// Unreadable file.
    #[error("cannot read {path}: {error}")]
    Io {
        /// The path.
        path: String,
        /// The error.
        error: String,
    },
    /// A mochi name the table does not have.
    #[error("config/legacy.toml: no mochi parameter named {0:?}")]
    UnknownParam(String),
    /// A key the original could not store.
    #[error("config/legacy.toml, parameter {param}: {error}")]
    BadKey {
        /// mochi name.
        param: String,
        /// Why.
        error: PrefError,
    },
    /// Two mochi parameters mapped to the same original key.
    #[error("config/legacy.toml: original key {0:?} is mapped twice")]
    DuplicateKey(String),
    /// A parameter with no original key.
    #[error("parameter {0} does not exist in the original firmware (no legacy key)")]
    NotMapped(String),
    /// A wire id the table does not have.
    #[error("no mochi parameter with id {0}")]
    UnknownId(u16),
    /// The value cannot be written with the original's type.
    #[error("parameter {param}: a {value:?} cannot be written as the original's {ty:?}")]
    WrongType {
        /// mochi name.
        param: String,
        /// The value.
        value: Value,
        /// The original's type.
        ty: LegacyType,
    },
    /// A setting out of range.
    #[error("config/legacy.toml, [link] {0}")]
    BadSetting(String),
}

/// Settings of the legacy link (`[link]` in `config/legacy.toml`).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkSettings {
    /// Serial baud rate (115200 in the original).
    pub baud: u32,
    /// Telemetry poll rate, Hz (the blimp sends at most 3 Hz; capped at 3).
    pub telemetry_hz: f32,
    /// Timeout of an `I` reply, ms.
    pub reply_timeout_ms: u64,
    /// Quiet time after every `D` frame, ms (the transceiver forwards whatever follows the
    /// MAC in the same USB transfer).
    pub pref_gap_ms: u64,
    /// Quiet time between other frames, ms.
    pub frame_gap_ms: u64,
    /// Delay from the last `D` to a blimp to its reload packet (`[11]=1`), ms.
    pub reload_after_ms: u64,
    /// Manual translation.
    pub manual: ManualSettings,
}

impl Default for LinkSettings {
    fn default() -> Self {
        Self {
            baud: 115_200,
            telemetry_hz: 3.0,
            reply_timeout_ms: 250,
            pref_gap_ms: 30,
            frame_gap_ms: 2,
            reload_after_ms: 100,
            manual: ManualSettings::default(),
        }
    }
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileLink {
    baud: Option<u32>,
    telemetry_hz: Option<f32>,
    reply_timeout_ms: Option<u64>,
    pref_gap_ms: Option<u64>,
    frame_gap_ms: Option<u64>,
    reload_after_ms: Option<u64>,
    increment_gain: Option<f32>,
    max_increment: Option<f32>,
    height_deadband_m: Option<f32>,
    yaw_deadband: Option<f32>,
    yaw_unit: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileParam {
    key: Option<String>,
    #[serde(rename = "type")]
    ty: Option<LegacyType>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    link: FileLink,
    #[serde(default)]
    params: BTreeMap<String, FileParam>,
}

/// The mochi → original parameter mapping.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamMap {
    by_id: BTreeMap<u16, LegacyKey>,
}

/// The whole `config/legacy.toml`.
#[derive(Debug, Clone, PartialEq)]
pub struct LegacyConfig {
    /// `[link]`.
    pub link: LinkSettings,
    /// `[params]`.
    pub params: ParamMap,
}

impl Default for LegacyConfig {
    fn default() -> Self {
        Self {
            link: LinkSettings::default(),
            params: ParamMap::from_table(),
        }
    }
}

impl LegacyConfig {
    /// Parse the text of `config/legacy.toml`.
    pub fn from_toml(text: &str) -> Result<Self, ParamMapError> {
        let f: File = toml::from_str(text).map_err(|e| ParamMapError::Toml(e.to_string()))?;
        let mut link = LinkSettings::default();
        let l = f.link;
        link.baud = l.baud.unwrap_or(link.baud);
        if let Some(hz) = l.telemetry_hz {
            if !(hz > 0.0 && hz <= 3.0) {
                return Err(ParamMapError::BadSetting(format!(
                    "telemetry_hz = {hz}: must be in (0, 3]; the original blimp sends at most 3 Hz"
                )));
            }
            link.telemetry_hz = hz;
        }
        link.reply_timeout_ms = l.reply_timeout_ms.unwrap_or(link.reply_timeout_ms);
        link.pref_gap_ms = l.pref_gap_ms.unwrap_or(link.pref_gap_ms);
        link.frame_gap_ms = l.frame_gap_ms.unwrap_or(link.frame_gap_ms);
        link.reload_after_ms = l.reload_after_ms.unwrap_or(link.reload_after_ms);
        let m = &mut link.manual;
        m.gain = l.increment_gain.unwrap_or(m.gain);
        if !(m.gain.is_finite() && m.gain > 0.0) {
            return Err(ParamMapError::BadSetting(
                "increment_gain must be > 0".into(),
            ));
        }
        m.max_increment = l.max_increment.unwrap_or(m.max_increment);
        m.height_deadband = l.height_deadband_m.unwrap_or(m.height_deadband);
        m.yaw_deadband = l.yaw_deadband.unwrap_or(m.yaw_deadband);
        m.yaw_in_degrees = match l.yaw_unit.as_deref() {
            None | Some("rad") => false,
            Some("deg") => true,
            Some(u) => {
                return Err(ParamMapError::BadSetting(format!(
                    "yaw_unit = {u:?}: use \"rad\" or \"deg\""
                )));
            }
        };
        let params = ParamMap::with_overrides(&f.params)?;
        Ok(Self { link, params })
    }

    /// Read and parse a file.
    pub fn load(path: &Path) -> Result<Self, ParamMapError> {
        let text = std::fs::read_to_string(path).map_err(|e| ParamMapError::Io {
            path: path.display().to_string(),
            error: e.to_string(),
        })?;
        Self::from_toml(&text)
    }
}

impl ParamMap {
    /// The mapping of mochi-params' `legacy` column, without overrides.
    pub fn from_table() -> Self {
        let by_id = TABLE
            .iter()
            .filter(|d| !d.legacy.is_empty())
            .map(|d| {
                (
                    d.id,
                    LegacyKey {
                        key: d.legacy.to_string(),
                        ty: LegacyType::of(d.kind),
                    },
                )
            })
            .collect();
        Self { by_id }
    }

    fn with_overrides(over: &BTreeMap<String, FileParam>) -> Result<Self, ParamMapError> {
        let mut m = Self::from_table();
        for (name, p) in over {
            let d = TABLE
                .iter()
                .find(|d| d.name == name.as_str())
                .ok_or_else(|| ParamMapError::UnknownParam(name.clone()))?;
            let key = p.key.clone().unwrap_or_else(|| d.legacy.to_string());
            if key.is_empty() {
                m.by_id.remove(&d.id);
                continue;
            }
            check_key(&key).map_err(|error| ParamMapError::BadKey {
                param: name.clone(),
                error,
            })?;
            let ty = p.ty.unwrap_or(LegacyType::of(d.kind));
            m.by_id.insert(d.id, LegacyKey { key, ty });
        }
        let mut seen = std::collections::BTreeSet::new();
        for k in m.by_id.values() {
            if !seen.insert(k.key.clone()) {
                return Err(ParamMapError::DuplicateKey(k.key.clone()));
            }
        }
        Ok(m)
    }

    /// The original key of wire id `id`.
    pub fn get(&self, id: u16) -> Option<&LegacyKey> {
        self.by_id.get(&id)
    }

    /// Every mapped parameter: (wire id, key).
    pub fn iter(&self) -> impl Iterator<Item = (u16, &LegacyKey)> {
        self.by_id.iter().map(|(i, k)| (*i, k))
    }

    /// The original key and typed value for a mochi value.
    pub fn pref(&self, id: u16, value: Value) -> Result<(String, PrefValue), ParamMapError> {
        let d = mochi_params::def(id).ok_or(ParamMapError::UnknownId(id))?;
        let k = self
            .get(id)
            .ok_or_else(|| ParamMapError::NotMapped(d.name.to_string()))?;
        let wrong = || ParamMapError::WrongType {
            param: d.name.to_string(),
            value,
            ty: k.ty,
        };
        let v = match (k.ty, value) {
            (LegacyType::Float, Value::F32(f)) => PrefValue::Float(f),
            (LegacyType::Float, Value::I32(i)) => PrefValue::Float(i as f32),
            (LegacyType::Int, Value::I32(i)) => PrefValue::Int(i),
            (LegacyType::Int, Value::F32(f)) if f.fract() == 0.0 && f.abs() < 2.0e9 => {
                PrefValue::Int(f as i32)
            }
            (LegacyType::Int, Value::Bool(b)) => PrefValue::Int(i32::from(b)),
            (LegacyType::Bool, Value::Bool(b)) => PrefValue::Bool(b),
            (LegacyType::Bool, Value::I32(i)) => PrefValue::Bool(i != 0),
            _ => return Err(wrong()),
        };
        Ok((k.key.clone(), v))
    }

    /// The `D` frame for one mochi value.
    pub fn frame(&self, mac: Mac, id: u16, value: Value) -> Result<Frame, ParamMapError> {
        let (key, v) = self.pref(id, value)?;
        Frame::pref(mac, &key, &v).map_err(|error| ParamMapError::BadKey { param: key, error })
    }

    /// A pushed profile: one `D` frame per value, then `C(mode, …, [11]=1)` so the blimp
    /// reloads its flash parameters (`mode` is the one it keeps running with). Fails on the
    /// first value the original cannot take, before anything is sent.
    pub fn profile(
        &self,
        mac: Mac,
        values: &[(u16, Value)],
        mode: LegacyMode,
    ) -> Result<Vec<Frame>, ParamMapError> {
        let mut out = Vec::with_capacity(values.len() + 1);
        for &(id, v) in values {
            out.push(self.frame(mac, id, v)?);
        }
        out.push(ControlVector::mode(mode).reload().to(mac));
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mochi_params::ids;

    const M: Mac = Mac([0xa, 0xb, 0xc, 0xd, 0xe, 0xf]);

    #[test]
    fn the_shipped_config_loads_and_agrees_with_the_table() {
        let text = include_str!("../../../config/legacy.toml");
        let c = LegacyConfig::from_toml(text).unwrap();
        assert_eq!(c.link.baud, 115_200);
        assert!(c.link.telemetry_hz <= 3.0);
        // Every legacy key of the table is mapped with the table's key (the file documents it).
        for d in TABLE.iter().filter(|d| !d.legacy.is_empty()) {
            let k = c.params.get(d.id).unwrap();
            assert_eq!(k.key, d.legacy, "{}", d.name);
        }
        assert_eq!(
            c.params.get(ids::YAWRATE_INT.id()).unwrap().key,
            "yawRateIntRange"
        );
        assert!(c.params.get(ids::RANGE_FWD.id()).is_none());
    }

    #[test]
    fn over_long_keys_are_refused_when_the_file_is_loaded() {
        let e = LegacyConfig::from_toml("[params.range_fwd]\nkey = \"range_for_forward\"\n")
            .unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, ParamMapError::BadKey { .. }), "{e:?}");
        assert!(
            msg.contains("range_for_forward") && msg.contains("15"),
            "{msg}"
        );
    }

    #[test]
    fn overrides_change_key_and_type_and_bad_entries_are_errors() {
        let c = LegacyConfig::from_toml(
            "[params]\nkpz = { key = \"kpz2\" }\nnum_charges = { type = \"float\" }\nkdz = { key = \"\" }\n",
        )
        .unwrap();
        assert_eq!(c.params.get(ids::KPZ.id()).unwrap().key, "kpz2");
        assert_eq!(
            c.params.pref(ids::NUM_CHARGES.id(), Value::I32(4)).unwrap(),
            ("num_charges".into(), PrefValue::Float(4.0))
        );
        assert!(matches!(
            c.params.pref(ids::KDZ.id(), Value::F32(1.0)),
            Err(ParamMapError::NotMapped(_))
        ));
        assert!(matches!(
            LegacyConfig::from_toml("[params.nope]\nkey = \"x\"\n"),
            Err(ParamMapError::UnknownParam(_))
        ));
        assert!(matches!(
            LegacyConfig::from_toml("[params.kpz]\nkey = \"kdz\"\n"),
            Err(ParamMapError::DuplicateKey(_))
        ));
        assert!(LegacyConfig::from_toml("[link]\ntelemetry_hz = 10.0\n").is_err());
    }

    #[test]
    fn a_profile_is_d_frames_then_a_reload_packet() {
        let m = ParamMap::from_table();
        let f = m
            .profile(
                M,
                &[
                    (ids::KPZ.id(), Value::F32(1.5)),
                    (ids::Z_EN.id(), Value::Bool(true)),
                ],
                LegacyMode::Auto,
            )
            .unwrap();
        assert_eq!(f.len(), 3);
        let mut kpz = vec![b'D', 0xa, 0xb, 0xc, 0xd, 0xe, 0xf, 0x68, 0x02, 3];
        kpz.extend_from_slice(b"kpz");
        kpz.extend_from_slice(&1.5f32.to_le_bytes());
        assert_eq!(f[0].encode(), kpz);
        let mut zen = vec![b'D', 0xa, 0xb, 0xc, 0xd, 0xe, 0xf, 0x68, 0x04, 3];
        zen.extend_from_slice(b"zEn");
        zen.push(1);
        assert_eq!(f[1].encode(), zen);
        match &f[2] {
            Frame::Control(mac, v) => {
                assert_eq!(*mac, M);
                assert_eq!(v[0], 2.0);
                assert_eq!(v[11], 1.0);
            }
            x => panic!("{x:?}"),
        }
        // A parameter the original lacks fails the whole profile before anything is sent.
        assert!(
            m.profile(
                M,
                &[
                    (ids::KPZ.id(), Value::F32(1.0)),
                    (ids::LEASE_MS.id(), Value::I32(500))
                ],
                LegacyMode::Stop
            )
            .is_err()
        );
    }
}
