//! Identities: a blimp (or a dongle) is its MAC address; on the radio it is a one-byte id
//! assigned by the roster (`config/swarm.toml`).

use core::fmt;
use core::str::FromStr;

use serde::{Deserialize, Serialize};

/// A 48-bit IEEE MAC address, the hardware identity of a blimp or a dongle.
///
/// Displayed and parsed as `aa:bb:cc:dd:ee:ff` (lower-case hex on output; `:` or `-`
/// separators and either case accepted on input). On the wire it is 6 raw bytes.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
pub struct Mac(pub [u8; 6]);

impl Mac {
    /// The broadcast MAC `ff:ff:ff:ff:ff:ff`.
    pub const BROADCAST: Mac = Mac([0xff; 6]);

    /// The six bytes of the address.
    pub const fn octets(&self) -> [u8; 6] {
        self.0
    }
}

impl fmt::Display for Mac {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let b = self.0;
        write!(
            f,
            "{:02x}:{:02x}:{:02x}:{:02x}:{:02x}:{:02x}",
            b[0], b[1], b[2], b[3], b[4], b[5]
        )
    }
}

impl fmt::Debug for Mac {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Mac({self})")
    }
}

/// Why a MAC address string did not parse.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MacParseError {
    /// Not six groups separated by `:` or `-`.
    WrongLength,
    /// A group is not one or two hex digits.
    BadHex,
}

impl fmt::Display for MacParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MacParseError::WrongLength => {
                f.write_str("a MAC address is six hex bytes like aa:bb:cc:dd:ee:ff")
            }
            MacParseError::BadHex => f.write_str("a MAC address byte is not hex"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for MacParseError {}

impl FromStr for Mac {
    type Err = MacParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut out = [0u8; 6];
        let mut n = 0;
        for part in s.trim().split([':', '-']) {
            if n >= 6 {
                return Err(MacParseError::WrongLength);
            }
            if part.is_empty() || part.len() > 2 {
                return Err(MacParseError::BadHex);
            }
            out[n] = u8::from_str_radix(part, 16).map_err(|_| MacParseError::BadHex)?;
            n += 1;
        }
        if n != 6 {
            return Err(MacParseError::WrongLength);
        }
        Ok(Mac(out))
    }
}

/// A blimp's id on the radio: 1–254 are blimps, [`STATION_ID`] (0) is the ground station,
/// [`BROADCAST_ID`] (255) addresses every blimp of the swarm.
pub type RadioId = u8;

/// Radio destination id meaning "every blimp of the swarm".
pub const BROADCAST_ID: RadioId = 255;

/// Radio id of the ground station (the source of every station frame).
pub const STATION_ID: RadioId = 0;

/// Identifies a swarm (one key, one roster). Frames of another swarm are not ours.
pub type SwarmId = u16;

/// True for an id a blimp may be given by the roster (1–254).
pub const fn is_blimp_id(id: RadioId) -> bool {
    id != STATION_ID && id != BROADCAST_ID
}
