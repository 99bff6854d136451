//! Topic, schema, message-encoding and metadata names of a mochi recording.
//!
//! These names are the contract between the recorder and every reader (replay, export,
//! Foxglove layouts); `docs/recording.md` documents them and a test keeps that page in step
//! with this module. They never change meaning once published: a new layout gets new names.

/// Raw radio frames, rx and tx, bit-exact ([`crate::frame::FrameRecord`]).
pub const FRAMES: &str = "/mochi/frames";
/// The swarm in 3D from what the blimps report (no twin needed): `foxglove.SceneUpdate`.
pub const SCENE: &str = "/mochi/scene";
/// Where each blimp is drawn: one `foxglove.FrameTransform` per blimp and snapshot.
pub const TRANSFORMS: &str = "/mochi/tf";
/// Link events as JSON: up, down, incompatible, dongle stats, dongle log, send status.
pub const LINK: &str = "/mochi/link";
/// The command audit trail as JSON: client, method, params, result.
pub const COMMANDS: &str = "/mochi/commands";
/// Station events as `foxglove.Log`.
pub const EVENTS: &str = "/mochi/events";
/// The station's `SwarmSnapshot` as JSON, at 2 Hz.
pub const SNAPSHOT: &str = "/mochi/snapshot";
/// The twin's ground truth as `foxglove.SceneUpdate` (added by the embedder, not the station).
pub const SIM_SCENE: &str = "/sim/scene";

/// Prefix of the per-blimp topics: `/blimp/<name-or-mac>/<kind>`.
pub const BLIMP_PREFIX: &str = "/blimp/";
/// Per-blimp topic kind: decoded telemetry.
pub const BLIMP_TELEMETRY: &str = "telemetry";
/// Per-blimp topic kind: decoded heartbeat.
pub const BLIMP_HEARTBEAT: &str = "heartbeat";
/// Per-blimp topic kind: decoded camera grid.
pub const BLIMP_CAMERA: &str = "camera";
/// Per-blimp topic kind: the camera grid as a `foxglove.RawImage` (mono8, a pixel a cell).
pub const BLIMP_CAMERA_IMAGE: &str = "camera_image";
/// Per-blimp topic kind: the blimp's link view (rssi, loss, last seen).
pub const BLIMP_LINK: &str = "link";
/// Every per-blimp topic kind, in the documented order.
pub const BLIMP_KINDS: [&str; 5] = [
    BLIMP_TELEMETRY,
    BLIMP_HEARTBEAT,
    BLIMP_CAMERA,
    BLIMP_CAMERA_IMAGE,
    BLIMP_LINK,
];

/// The fixed station topics, in the documented order.
pub const STATION_TOPICS: [&str; 7] = [FRAMES, LINK, COMMANDS, EVENTS, SNAPSHOT, SCENE, TRANSFORMS];

/// The `layout` entry of the `station` metadata: this layout (raw frames as `mochi.Frame`
/// JSON). Files of the `mochi.recording.v1` layout hold them as `mochi.frame.v1`.
pub const LAYOUT: &str = "mochi.recording.v2";

/// The per-blimp topic `/blimp/<blimp>/<kind>`. `blimp` is the roster name, or the MAC as
/// `aa:bb:cc:dd:ee:ff` for a blimp without a name; `/` in a name becomes `_`.
pub fn blimp_topic(blimp: &str, kind: &str) -> String {
    let clean: String = blimp
        .chars()
        .map(|c| if c == '/' { '_' } else { c })
        .collect();
    format!("{BLIMP_PREFIX}{clean}/{kind}")
}

/// Splits a per-blimp topic into `(blimp, kind)`; `None` for any other topic.
pub fn parse_blimp_topic(topic: &str) -> Option<(&str, &str)> {
    let rest = topic.strip_prefix(BLIMP_PREFIX)?;
    let (blimp, kind) = rest.rsplit_once('/')?;
    if blimp.is_empty() || kind.is_empty() || blimp.contains('/') {
        return None;
    }
    Some((blimp, kind))
}

/// Message encoding of [`FRAMES`] in `mochi.recording.v1` files: the binary frame record,
/// schema-less (still read: [`crate::FrameRecord::decode`]).
pub const ENCODING_FRAME: &str = "mochi.frame.v1";
/// Schema name of [`FRAMES`] (JSON, [`crate::frame::FrameJson`]).
pub const SCHEMA_FRAME: &str = "mochi.Frame";
/// Message encoding of every JSON channel.
pub const ENCODING_JSON: &str = "json";
/// Schema encoding of every JSON channel.
pub const SCHEMA_ENCODING_JSONSCHEMA: &str = "jsonschema";

/// Schema name of [`LINK`].
pub const SCHEMA_LINK_EVENT: &str = "mochi.LinkEvent";
/// Schema name of [`COMMANDS`].
pub const SCHEMA_COMMAND: &str = "mochi.Command";
/// Schema name of [`EVENTS`] (Foxglove's own).
pub const SCHEMA_LOG: &str = "foxglove.Log";
/// Schema name of [`SNAPSHOT`].
pub const SCHEMA_SNAPSHOT: &str = "mochi.SwarmSnapshot";
/// Schema name of the per-blimp telemetry topics.
pub const SCHEMA_TELEMETRY: &str = "mochi.Telemetry";
/// Schema name of the per-blimp heartbeat topics.
pub const SCHEMA_HEARTBEAT: &str = "mochi.Heartbeat";
/// Schema name of the per-blimp camera topics.
pub const SCHEMA_CAMERA: &str = "mochi.CameraGrid";
/// Schema name of the per-blimp link topics.
pub const SCHEMA_BLIMP_LINK: &str = "mochi.BlimpLink";
/// Schema name of [`SIM_SCENE`] and [`SCENE`] (Foxglove's own).
pub const SCHEMA_SCENE_UPDATE: &str = "foxglove.SceneUpdate";
/// Schema name of [`TRANSFORMS`] (Foxglove's own).
pub const SCHEMA_FRAME_TRANSFORM: &str = "foxglove.FrameTransform";
/// Schema name of the per-blimp camera image topics (Foxglove's own).
pub const SCHEMA_RAW_IMAGE: &str = "foxglove.RawImage";

/// Metadata record: station version, epoch, start time, links.
pub const META_STATION: &str = "station";
/// Metadata record: the roster (names, MACs, radio ids, channels — never a key).
pub const META_ROSTER: &str = "roster";
/// Prefix of the per-blimp parameter snapshot metadata records: `params/<blimp>`.
pub const META_PARAMS_PREFIX: &str = "params/";

/// Schema name of a per-blimp topic kind, `None` for an unknown kind.
pub fn blimp_schema(kind: &str) -> Option<&'static str> {
    match kind {
        BLIMP_TELEMETRY => Some(SCHEMA_TELEMETRY),
        BLIMP_HEARTBEAT => Some(SCHEMA_HEARTBEAT),
        BLIMP_CAMERA => Some(SCHEMA_CAMERA),
        BLIMP_CAMERA_IMAGE => Some(SCHEMA_RAW_IMAGE),
        BLIMP_LINK => Some(SCHEMA_BLIMP_LINK),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blimp_topics_round_trip() {
        let t = blimp_topic("red-1", BLIMP_TELEMETRY);
        assert_eq!(t, "/blimp/red-1/telemetry");
        assert_eq!(parse_blimp_topic(&t), Some(("red-1", "telemetry")));
        let t = blimp_topic("02:00:00:00:00:07", BLIMP_LINK);
        assert_eq!(parse_blimp_topic(&t), Some(("02:00:00:00:00:07", "link")));
        assert_eq!(
            parse_blimp_topic(&blimp_topic("a/b", "camera")),
            Some(("a_b", "camera"))
        );
        assert_eq!(parse_blimp_topic(FRAMES), None);
        assert_eq!(parse_blimp_topic("/blimp//telemetry"), None);
    }

    #[test]
    fn every_blimp_kind_has_a_schema() {
        for kind in BLIMP_KINDS {
            assert!(blimp_schema(kind).is_some(), "{kind}");
        }
        assert_eq!(blimp_schema("nope"), None);
    }
}
