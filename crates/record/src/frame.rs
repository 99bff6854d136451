//! The raw-frame record: one radio frame exactly as it crossed the serial line, with what
//! the station made of it. Two forms, both decoded by [`FrameRecord::decode`]:
//!
//! - **`mochi.Frame`** (message encoding `json`, what the recorder writes): a [`FrameJson`]
//!   object with the fields below by name, the radio header as read without the key
//!   (`header`, absent when it does not read) and the sealed frame base64-encoded (`data`),
//!   so Foxglove shows it like any JSON channel.
//! - **`mochi.frame.v1`** (message encoding `mochi.frame.v1`, schema-less; recordings of the
//!   `mochi.recording.v1` layout), binary. Layout (little-endian where it matters, 10 bytes then the payload):
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 1 | `dir`: 0 rx, 1 tx |
//! | 1 | 1 | `link`: index of the dongle in the station |
//! | 2 | 6 | `mac`: sender (rx) or destination (tx; `ff:..:ff` broadcast) |
//! | 8 | 1 | `rssi`: dBm, i8 (0 for tx) |
//! | 9 | 1 | `verdict`: 0 accepted, 1 bad tag, 2 replay, 3 version, 4 other swarm, 5 malformed, 6 sent |
//! | 10 | .. | `payload`: the sealed radio frame, bit-exact |
//!
//! The MCAP message's `log_time` is the receive or send time (ns since the Unix epoch) and
//! its `sequence` the radio sequence number when the header could be read.

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Length of the fixed part before the payload.
pub const HEADER_LEN: usize = 10;

/// Direction of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FrameDir {
    /// Received from a blimp.
    Rx,
    /// Sent to a blimp (or broadcast).
    Tx,
}

/// What the station made of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FrameVerdict {
    /// Received and authentic.
    Accepted,
    /// Rejected: bad authentication tag.
    BadTag,
    /// Rejected: a replayed or duplicated counter.
    Replay,
    /// Rejected: another protocol major version.
    Version,
    /// Rejected: another swarm id.
    OtherSwarm,
    /// Rejected: truncated or undecodable.
    Malformed,
    /// Sealed and written to the dongle.
    Sent,
}

impl FrameVerdict {
    /// The wire code of this verdict.
    pub fn code(self) -> u8 {
        match self {
            FrameVerdict::Accepted => 0,
            FrameVerdict::BadTag => 1,
            FrameVerdict::Replay => 2,
            FrameVerdict::Version => 3,
            FrameVerdict::OtherSwarm => 4,
            FrameVerdict::Malformed => 5,
            FrameVerdict::Sent => 6,
        }
    }

    /// The verdict of a wire code.
    pub fn from_code(code: u8) -> Option<FrameVerdict> {
        Some(match code {
            0 => FrameVerdict::Accepted,
            1 => FrameVerdict::BadTag,
            2 => FrameVerdict::Replay,
            3 => FrameVerdict::Version,
            4 => FrameVerdict::OtherSwarm,
            5 => FrameVerdict::Malformed,
            6 => FrameVerdict::Sent,
            _ => return None,
        })
    }

    /// A short lower-case name (`accepted`, `bad_tag`, …), for CSV and logs.
    pub fn name(self) -> &'static str {
        match self {
            FrameVerdict::Accepted => "accepted",
            FrameVerdict::BadTag => "bad_tag",
            FrameVerdict::Replay => "replay",
            FrameVerdict::Version => "version",
            FrameVerdict::OtherSwarm => "other_swarm",
            FrameVerdict::Malformed => "malformed",
            FrameVerdict::Sent => "sent",
        }
    }
}

/// One recorded radio frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameRecord {
    /// Direction.
    pub dir: FrameDir,
    /// Link (dongle) index.
    pub link: u8,
    /// Sender (rx) or destination (tx).
    pub mac: [u8; 6],
    /// RSSI in dBm (0 for tx).
    pub rssi: i8,
    /// What the station made of it.
    pub verdict: FrameVerdict,
    /// The sealed radio frame, bit-exact.
    pub payload: Vec<u8>,
}

/// Why a frame record did not decode.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FrameRecordError {
    /// Shorter than the fixed part.
    #[error("frame record of {0} bytes is shorter than its {HEADER_LEN}-byte header")]
    Truncated(usize),
    /// Unknown direction byte.
    #[error("frame record direction {0} is neither 0 (rx) nor 1 (tx)")]
    BadDir(u8),
    /// Unknown verdict byte.
    #[error("frame record verdict {0} is unknown (0..=6)")]
    BadVerdict(u8),
    /// A `mochi.Frame` JSON record that does not decode (the serde error names the field).
    #[error("frame record (json): {0}")]
    Json(String),
    /// A `mochi.Frame` JSON record whose `mac` is not `aa:bb:cc:dd:ee:ff`.
    #[error("frame record (json): mac {0:?} is not six hex bytes aa:bb:cc:dd:ee:ff")]
    BadMac(String),
    /// A `mochi.Frame` JSON record whose `data` is not base64.
    #[error("frame record (json): data is not base64: {0}")]
    BadData(String),
}

/// The radio header of a recorded frame as read without the key (nothing in it is
/// authenticated for a rejected frame): the protocol's header fields by name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
pub struct RadioHeader {
    /// Protocol version byte.
    pub proto: u8,
    /// Message kind, by name (`Telemetry`, `Heartbeat`, …; the number when unknown).
    pub kind: String,
    /// Swarm id.
    pub swarm: u16,
    /// Sender's radio id (0: the station).
    pub src: u8,
    /// Receiver's radio id (255: every blimp).
    pub dst: u8,
    /// Sender's boot epoch.
    pub epoch: u32,
    /// Sender's frame counter within the epoch.
    pub counter: u32,
    /// Message sequence number.
    pub seq: u16,
    /// Highest sequence number received from the peer.
    pub ack: u16,
    /// Acknowledgement bits.
    pub ack_bits: u32,
}

/// `mochi.Frame`: the JSON form of a [`FrameRecord`] (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameJson {
    /// `rx` or `tx`.
    pub dir: FrameDir,
    /// Link (dongle) index in the station.
    pub link: u8,
    /// Sender (rx) or destination (tx; `ff:ff:ff:ff:ff:ff` broadcast), `aa:bb:cc:dd:ee:ff`.
    pub mac: String,
    /// RSSI, dBm (0 for tx).
    pub rssi: i8,
    /// What the station made of it.
    pub verdict: FrameVerdict,
    /// The radio header as read without the key; absent when it does not read.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub header: Option<RadioHeader>,
    /// The sealed radio frame (header, body, tag), bit-exact, base64.
    #[schemars(extend("contentEncoding" = "base64"))]
    pub data: String,
}

fn mac_text(mac: [u8; 6]) -> String {
    let [a, b, c, d, e, f] = mac;
    format!("{a:02x}:{b:02x}:{c:02x}:{d:02x}:{e:02x}:{f:02x}")
}

fn parse_mac(s: &str) -> Option<[u8; 6]> {
    let mut out = [0u8; 6];
    let mut parts = s.split(':');
    for b in &mut out {
        let p = parts.next()?;
        if p.len() != 2 {
            return None;
        }
        *b = u8::from_str_radix(p, 16).ok()?;
    }
    parts.next().is_none().then_some(out)
}

impl FrameRecord {
    /// Encodes the record (`HEADER_LEN + payload.len()` bytes).
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(HEADER_LEN + self.payload.len());
        self.encode_into(&mut out);
        out
    }

    /// Appends the encoded record to `out` (no allocation when `out` has room).
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        encode_parts(
            out,
            self.dir,
            self.link,
            self.mac,
            self.rssi,
            self.verdict,
            &self.payload,
        );
    }

    /// Decodes a record of either form (a `mochi.Frame` JSON object starts with `{`, a
    /// `mochi.frame.v1` record with its direction byte 0 or 1); never panics.
    pub fn decode(bytes: &[u8]) -> Result<FrameRecord, FrameRecordError> {
        if bytes.first() == Some(&b'{') {
            return Self::decode_json(bytes);
        }
        Self::decode_binary(bytes)
    }

    /// Decodes a `mochi.Frame` JSON record.
    pub fn decode_json(bytes: &[u8]) -> Result<FrameRecord, FrameRecordError> {
        let j: FrameJson =
            serde_json::from_slice(bytes).map_err(|e| FrameRecordError::Json(e.to_string()))?;
        let mac = parse_mac(&j.mac).ok_or_else(|| FrameRecordError::BadMac(j.mac.clone()))?;
        let payload = BASE64
            .decode(j.data.as_bytes())
            .map_err(|e| FrameRecordError::BadData(e.to_string()))?;
        Ok(FrameRecord {
            dir: j.dir,
            link: j.link,
            mac,
            rssi: j.rssi,
            verdict: j.verdict,
            payload,
        })
    }

    /// The `mochi.Frame` JSON form of this record, with its radio header when known.
    pub fn to_json(&self, header: Option<RadioHeader>) -> FrameJson {
        FrameJson {
            dir: self.dir,
            link: self.link,
            mac: mac_text(self.mac),
            rssi: self.rssi,
            verdict: self.verdict,
            header,
            data: BASE64.encode(&self.payload),
        }
    }

    /// Decodes a `mochi.frame.v1` binary record.
    pub fn decode_binary(bytes: &[u8]) -> Result<FrameRecord, FrameRecordError> {
        let Some((head, payload)) = bytes.split_first_chunk::<HEADER_LEN>() else {
            return Err(FrameRecordError::Truncated(bytes.len()));
        };
        let dir = match head[0] {
            0 => FrameDir::Rx,
            1 => FrameDir::Tx,
            other => return Err(FrameRecordError::BadDir(other)),
        };
        let verdict =
            FrameVerdict::from_code(head[9]).ok_or(FrameRecordError::BadVerdict(head[9]))?;
        let mut mac = [0u8; 6];
        mac.copy_from_slice(&head[2..8]);
        Ok(FrameRecord {
            dir,
            link: head[1],
            mac,
            rssi: head[8] as i8,
            verdict,
            payload: payload.to_vec(),
        })
    }
}

/// Appends the `mochi.Frame` JSON of a record built from its parts to `out`.
#[allow(clippy::too_many_arguments)]
pub fn encode_json_parts(
    out: &mut Vec<u8>,
    dir: FrameDir,
    link: u8,
    mac: [u8; 6],
    rssi: i8,
    verdict: FrameVerdict,
    header: Option<RadioHeader>,
    payload: &[u8],
) -> Result<(), serde_json::Error> {
    let j = FrameJson {
        dir,
        link,
        mac: mac_text(mac),
        rssi,
        verdict,
        header,
        data: BASE64.encode(payload),
    };
    serde_json::to_writer(out, &j)
}

/// Appends a `mochi.frame.v1` record built from its parts to `out`, without building a
/// [`FrameRecord`].
pub fn encode_parts(
    out: &mut Vec<u8>,
    dir: FrameDir,
    link: u8,
    mac: [u8; 6],
    rssi: i8,
    verdict: FrameVerdict,
    payload: &[u8],
) {
    out.reserve(HEADER_LEN + payload.len());
    out.push(match dir {
        FrameDir::Rx => 0,
        FrameDir::Tx => 1,
    });
    out.push(link);
    out.extend_from_slice(&mac);
    out.push(rssi as u8);
    out.push(verdict.code());
    out.extend_from_slice(payload);
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn golden_bytes() {
        let rec = FrameRecord {
            dir: FrameDir::Rx,
            link: 2,
            mac: [0x02, 0, 0, 0, 0, 0x07],
            rssi: -61,
            verdict: FrameVerdict::Replay,
            payload: vec![0xde, 0xad, 0xbe, 0xef],
        };
        let bytes = rec.encode();
        assert_eq!(
            bytes,
            [
                0, 2, 0x02, 0, 0, 0, 0, 0x07, 0xc3, 2, 0xde, 0xad, 0xbe, 0xef
            ]
        );
        assert_eq!(FrameRecord::decode(&bytes), Ok(rec));
        let tx = FrameRecord {
            dir: FrameDir::Tx,
            link: 0,
            mac: [0xff; 6],
            rssi: 0,
            verdict: FrameVerdict::Sent,
            payload: vec![],
        };
        assert_eq!(
            tx.encode(),
            [1, 0, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0, 6]
        );
    }

    #[test]
    fn bad_records_are_typed_errors() {
        assert_eq!(
            FrameRecord::decode(&[]),
            Err(FrameRecordError::Truncated(0))
        );
        assert_eq!(
            FrameRecord::decode(&[0; 9]),
            Err(FrameRecordError::Truncated(9))
        );
        let mut b = [0u8; 10];
        b[0] = 2;
        assert_eq!(FrameRecord::decode(&b), Err(FrameRecordError::BadDir(2)));
        b[0] = 1;
        b[9] = 7;
        assert_eq!(
            FrameRecord::decode(&b),
            Err(FrameRecordError::BadVerdict(7))
        );
    }

    #[test]
    fn verdict_codes_match_the_documented_table() {
        for code in 0..=255u8 {
            if let Some(v) = FrameVerdict::from_code(code) {
                assert_eq!(v.code(), code);
            } else {
                assert!(code > 6);
            }
        }
        assert_eq!(FrameVerdict::from_code(6), Some(FrameVerdict::Sent));
    }

    fn any_record() -> impl Strategy<Value = FrameRecord> {
        (
            any::<bool>(),
            any::<u8>(),
            any::<[u8; 6]>(),
            any::<i8>(),
            0u8..=6,
            proptest::collection::vec(any::<u8>(), 0..300),
        )
            .prop_map(|(tx, link, mac, rssi, v, payload)| FrameRecord {
                dir: if tx { FrameDir::Tx } else { FrameDir::Rx },
                link,
                mac,
                rssi,
                verdict: FrameVerdict::from_code(v).unwrap_or(FrameVerdict::Accepted),
                payload,
            })
    }

    proptest! {
        #[test]
        fn round_trip(rec in any_record()) {
            let bytes = rec.encode();
            prop_assert_eq!(bytes.len(), HEADER_LEN + rec.payload.len());
            prop_assert_eq!(FrameRecord::decode(&bytes), Ok(rec));
        }

        #[test]
        fn decode_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..64)) {
            if let Ok(rec) = FrameRecord::decode(&bytes) {
                prop_assert_eq!(rec.encode(), bytes);
            }
        }

        #[test]
        fn the_json_form_round_trips_bit_exact(rec in any_record()) {
            let mut out = Vec::new();
            encode_json_parts(&mut out, rec.dir, rec.link, rec.mac, rec.rssi, rec.verdict, None, &rec.payload).unwrap();
            prop_assert_eq!(out[0], b'{');
            prop_assert_eq!(FrameRecord::decode(&out), Ok(rec.clone()));
            let via = serde_json::to_vec(&rec.to_json(Some(RadioHeader::default()))).unwrap();
            prop_assert_eq!(FrameRecord::decode(&via), Ok(rec));
        }

        #[test]
        fn json_decode_never_panics(tail in proptest::collection::vec(any::<u8>(), 0..64)) {
            let mut bytes = vec![b'{'];
            bytes.extend(tail);
            let _ = FrameRecord::decode(&bytes);
        }
    }

    #[test]
    fn the_json_form_names_its_fields_and_bad_json_is_a_typed_error() {
        let rec = FrameRecord {
            dir: FrameDir::Tx,
            link: 1,
            mac: [0x02, 0, 0, 0, 0, 0x0a],
            rssi: 0,
            verdict: FrameVerdict::Sent,
            payload: vec![0xde, 0xad],
        };
        let v = serde_json::to_value(rec.to_json(None)).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"dir": "tx", "link": 1, "mac": "02:00:00:00:00:0a", "rssi": 0,
                               "verdict": "sent", "data": "3q0="})
        );
        let bad = |s: &str| FrameRecord::decode(s.as_bytes()).unwrap_err();
        assert!(matches!(bad(r#"{"dir": "up"}"#), FrameRecordError::Json(e) if e.contains("up")));
        let base = r#"{"dir":"rx","link":0,"rssi":-50,"verdict":"accepted","#;
        assert_eq!(
            bad(&format!(r#"{base}"mac":"02:00:00","data":""}}"#)),
            FrameRecordError::BadMac("02:00:00".into())
        );
        assert!(matches!(
            bad(&format!(r#"{base}"mac":"02:00:00:00:00:07","data":"%%"}}"#)),
            FrameRecordError::BadData(_)
        ));
        let ok = FrameRecord::decode(
            format!(r#"{base}"mac":"02:00:00:00:00:07","data":"AQI="}}"#).as_bytes(),
        )
        .unwrap();
        assert_eq!((ok.payload, ok.rssi, ok.mac[5]), (vec![1, 2], -50, 7));
    }
}
