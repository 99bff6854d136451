//! Protocol version: a major and a minor number.
//!
//! Same major, different minor: the peers interoperate; a receiver skips (and counts)
//! message kinds it does not know. Another major: nothing is decoded, the receiver reports
//! [`VersionError::VersionNotSupported`].

use core::fmt;

/// Major protocol version: changes when a byte layout changes incompatibly.
pub const PROTO_MAJOR: u8 = 1;
/// Minor protocol version: changes when messages are added (1.1: `StationHello`, the
/// authentic announcement of the dongle a blimp sends its reports to; 1.2: the batched
/// parameter exchange). The version plan is in docs/protocol.md §3.
pub const PROTO_MINOR: u8 = 2;

/// The minor version that added `StationHello`: a blimp below it sends its reports to the
/// MAC of the last authentic station frame it accepted (docs/protocol.md §3).
pub const STATION_HELLO_SINCE: u8 = 1;

/// The minor version that added the batched parameter exchange (`ParamSetBatch`,
/// `ParamBatchResult`, `ParamRead`, `ParamValues`): a station sends them only to a blimp
/// whose frames announce this minor or a later one (docs/protocol.md §3).
pub const PARAM_BATCH_SINCE: u8 = 2;

/// The one-byte version carried by every radio header: major in the high nibble, minor in
/// the low nibble (`0x10` = 1.0).
pub const PROTO_BYTE: u8 = (PROTO_MAJOR << 4) | (PROTO_MINOR & 0x0f);

/// Split a radio header version byte into (major, minor).
pub const fn split_proto_byte(b: u8) -> (u8, u8) {
    (b >> 4, b & 0x0f)
}

/// The peer speaks a protocol this build cannot read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VersionError {
    /// Another major version.
    VersionNotSupported {
        /// The major version the peer announced.
        found: u8,
        /// The major version this build speaks.
        supported: u8,
    },
}

impl fmt::Display for VersionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VersionError::VersionNotSupported { found, supported } => write!(
                f,
                "protocol version {found}.x not supported (this build speaks {supported}.x)"
            ),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for VersionError {}

/// Check a peer's major version against ours.
pub const fn check_major(found: u8) -> Result<(), VersionError> {
    if found == PROTO_MAJOR {
        Ok(())
    } else {
        Err(VersionError::VersionNotSupported {
            found,
            supported: PROTO_MAJOR,
        })
    }
}
