//! The JSON records of the station's link channel and roster metadata, shared by the
//! recorder that writes them and the replay that reads them back, so the two cannot drift:
//!
//! - [`LinkEventJson`] (`mochi.LinkEvent`, topic `/mochi/link`): one link event, with the
//!   dongle's Hello as a [`HelloRecord`];
//! - [`RosterMemberRecord`]: one value of the `roster` metadata record (key: the blimp's name).
//!
//! The raw radio frames have theirs in [`crate::frame`]; the command audit trail is the API's
//! `CommandAudit`.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// A dongle's Hello as recorded (`up` events).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct HelloRecord {
    /// The dongle's MAC, `aa:bb:cc:dd:ee:ff`.
    pub mac: String,
    /// Its radio channel.
    #[serde(default = "channel_one")]
    pub channel: u8,
    /// Protocol major version.
    pub proto_major: u8,
    /// Protocol minor version.
    #[serde(default)]
    pub proto_minor: u8,
    /// Firmware version, major, minor, patch.
    #[serde(default)]
    pub fw_version: [u8; 3],
    /// Unicast peer slots.
    #[serde(default)]
    pub peer_slots: u8,
}

fn channel_one() -> u8 {
    1
}

/// One blimp of the `roster` metadata record, under its name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct RosterMemberRecord {
    /// The name, when the key of the record is not it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// MAC, `aa:bb:cc:dd:ee:ff`.
    pub mac: String,
    /// Radio id.
    pub id: u8,
    /// Channel.
    #[serde(default = "channel_one")]
    pub channel: u8,
}

/// What happened on a link (`/mochi/link`, `event`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LinkEventKind {
    /// The dongle answered its Hello.
    Up,
    /// The link went down.
    Down,
    /// The dongle speaks another protocol.
    Incompatible,
    /// Dongle counters.
    Stats,
    /// A dongle log line.
    Log,
    /// The dongle's answer to a send.
    SendStatus,
    /// Serial frames that did not decode.
    BadFrames,
}

/// `mochi.LinkEvent` (`/mochi/link`): one link event; the fields beside `link` and `event`
/// are those of its kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LinkEventJson {
    /// Link index (`None` for events of no one link).
    pub link: Option<usize>,
    /// What happened.
    pub event: LinkEventKind,
    /// `up`: the link's driver name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// `up`: the dongle's Hello (mac, channel, protocol, firmware, peer slots).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hello: Option<HelloRecord>,
    /// `down`: why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// `incompatible`: the version error.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// `stats`: the dongle's counters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stats: Option<Value>,
    /// `log`: level.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level: Option<String>,
    /// `log`: text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub text: Option<String>,
    /// `send_status`: the send's tag.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tag: Option<u16>,
    /// `send_status`: its status.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub status: Option<String>,
    /// `bad_frames`: how many.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count: Option<u32>,
}

impl LinkEventJson {
    /// Reads one `/mochi/link` message.
    pub fn decode(data: &[u8]) -> Result<Self, serde_json::Error> {
        serde_json::from_slice(data)
    }

    /// An event of `event` on `link` with none of the other fields.
    pub fn new(link: Option<usize>, event: LinkEventKind) -> Self {
        LinkEventJson {
            link,
            event,
            name: None,
            hello: None,
            reason: None,
            error: None,
            stats: None,
            level: None,
            text: None,
            tag: None,
            status: None,
            count: None,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_link_event_reads_back_as_written_and_older_hellos_get_defaults() {
        let up = LinkEventJson {
            name: Some("native:/dev/ttyACM0".into()),
            hello: Some(HelloRecord {
                mac: "02:4d:44:00:00:00".into(),
                channel: 6,
                proto_major: 1,
                proto_minor: 2,
                fw_version: [0, 1, 3],
                peer_slots: 19,
            }),
            ..LinkEventJson::new(Some(0), LinkEventKind::Up)
        };
        let text = serde_json::to_vec(&up).unwrap();
        assert_eq!(LinkEventJson::decode(&text).unwrap(), up);
        let old = br#"{"link":1,"event":"up","hello":{"mac":"02:4d:44:00:00:01","proto_major":1}}"#;
        let h = LinkEventJson::decode(old).unwrap().hello.unwrap();
        assert_eq!((h.channel, h.proto_minor, h.fw_version), (1, 0, [0, 0, 0]));
        // A record of another shape is an error, not a made-up event.
        assert!(LinkEventJson::decode(br#"{"link":0,"event":"exploded"}"#).is_err());
    }
}
