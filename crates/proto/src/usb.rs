//! Host ↔ a blimp's own USB serial (framed with [`crate::frame`]): identity and
//! provisioning. The swarm key reaches a blimp only this way, never over the radio.

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::ids::{Mac, RadioId, SwarmId};
use crate::serial::{LogLevel, MAX_LOG};

/// Longest blimp name.
pub const MAX_NAME: usize = 15;

/// Host → blimp over USB.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum HostToBlimpUsb {
    /// Ask for a [`BlimpUsbToHost::Hello`].
    HelloRequest,
    /// Store the swarm key, swarm id, radio id and name in flash.
    Provision(Provision),
}

/// Provisioning data. Its `Debug` output never shows the key.
#[derive(Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Provision {
    /// The 32-byte swarm key (HMAC key of the radio protocol).
    pub swarm_key: [u8; 32],
    /// Swarm id.
    pub swarm: SwarmId,
    /// Radio id, 1–254.
    pub blimp_id: RadioId,
    /// Name from the roster.
    pub name: heapless::String<MAX_NAME>,
}

impl fmt::Debug for Provision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Provision")
            .field("swarm_key", &"<redacted>")
            .field("swarm", &self.swarm)
            .field("blimp_id", &self.blimp_id)
            .field("name", &self.name)
            .finish()
    }
}

/// Blimp → host over USB.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum BlimpUsbToHost {
    /// Identity and provisioning state.
    Hello(BlimpHello),
    /// Outcome of a `Provision`.
    ProvisionResult {
        /// True when stored and read back.
        ok: bool,
        /// Detail.
        code: ProvisionCode,
    },
    /// A log line.
    Log {
        /// Severity.
        level: LogLevel,
        /// The message.
        text: heapless::String<MAX_LOG>,
    },
}

/// A blimp's identity as seen over USB.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlimpHello {
    /// The blimp's MAC (its hardware identity).
    pub mac: Mac,
    /// Protocol major version.
    pub proto_major: u8,
    /// Protocol minor version.
    pub proto_minor: u8,
    /// Firmware version (major, minor, patch).
    pub fw_version: (u8, u8, u8),
    /// True when a key is stored.
    pub provisioned: bool,
    /// Swarm id (0 when not provisioned).
    pub swarm: SwarmId,
    /// Radio id (0 when not provisioned).
    pub blimp_id: RadioId,
    /// Name (empty when not provisioned).
    pub name: heapless::String<MAX_NAME>,
    /// Hash of the firmware's parameter schema.
    pub schema_hash: u32,
}

/// Detail of a `ProvisionResult`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ProvisionCode {
    /// Stored.
    Ok,
    /// Radio id 0 or 255.
    InvalidId,
    /// Name empty.
    InvalidName,
    /// Flash write or read-back failed.
    FlashError,
    /// Refused while flying (only in a safe state).
    NotSafe,
}
