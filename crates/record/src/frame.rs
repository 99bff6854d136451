//! The `mochi.frame.v1` record: one radio frame exactly as it crossed the serial line.
//!
//! Layout (little-endian where it matters, 10 bytes then the payload):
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

use thiserror::Error;

/// Length of the fixed part before the payload.
pub const HEADER_LEN: usize = 10;

/// Direction of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameDir {
    /// Received from a blimp.
    Rx,
    /// Sent to a blimp (or broadcast).
    Tx,
}

/// What the station made of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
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

    /// Decodes a record; never panics.
    pub fn decode(bytes: &[u8]) -> Result<FrameRecord, FrameRecordError> {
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

/// Appends a record built from its parts to `out`, without building a [`FrameRecord`].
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
    }
}
