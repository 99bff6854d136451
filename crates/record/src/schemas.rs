//! JSON Schemas (encoding `jsonschema`) of the JSON channels, so Foxglove knows every field.
//!
//! The Foxglove schemas (`foxglove.Log`, `foxglove.SceneUpdate`) describe the subset of
//! Foxglove's published message layout this project writes; Foxglove recognises them by name.
//! The mochi schemas describe the station's own JSON. A test on each side (here for the
//! fixed layouts, in the station for the per-blimp bodies) checks with [`uncovered_fields`]
//! that every field a message carries appears in its schema.

use serde_json::{Value, json};

fn num() -> Value {
    json!({ "type": "number" })
}
fn int() -> Value {
    json!({ "type": "integer" })
}
fn string() -> Value {
    json!({ "type": "string" })
}
fn boolean() -> Value {
    json!({ "type": "boolean" })
}
fn obj(title: &str, props: Value) -> Value {
    json!({ "title": title, "type": "object", "properties": props })
}
fn array(items: Value) -> Value {
    json!({ "type": "array", "items": items })
}
fn nullable(t: Value) -> Value {
    json!({ "anyOf": [t, { "type": "null" }] })
}
fn time() -> Value {
    obj("time", json!({ "sec": int(), "nsec": int() }))
}
fn vec3() -> Value {
    obj(
        "foxglove.Vector3",
        json!({ "x": num(), "y": num(), "z": num() }),
    )
}
fn pose() -> Value {
    obj(
        "foxglove.Pose",
        json!({
            "position": vec3(),
            "orientation": obj("foxglove.Quaternion", json!({ "x": num(), "y": num(), "z": num(), "w": num() })),
        }),
    )
}
fn color() -> Value {
    obj(
        "foxglove.Color",
        json!({ "r": num(), "g": num(), "b": num(), "a": num() }),
    )
}

/// `foxglove.Log`: timestamp, level (1 debug, 2 info, 3 warning, 4 error, 5 fatal), message,
/// name, file, line.
pub fn log() -> String {
    let mut s = obj(
        "foxglove.Log",
        json!({
            "timestamp": time(),
            "level": { "type": "integer", "minimum": 0, "maximum": 5,
                       "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal" },
            "message": string(),
            "name": string(),
            "file": string(),
            "line": int(),
        }),
    );
    s["description"] = json!("A log message");
    s.to_string()
}

/// `foxglove.SceneUpdate` with entities made of arrows, cubes, spheres, lines and texts.
pub fn scene_update() -> String {
    let primitive = |extra: Value| {
        let mut p = json!({ "pose": pose(), "color": color() });
        if let (Some(p), Some(e)) = (p.as_object_mut(), extra.as_object()) {
            for (k, v) in e {
                p.insert(k.clone(), v.clone());
            }
        }
        json!({ "type": "object", "properties": p })
    };
    let entity = obj(
        "foxglove.SceneEntity",
        json!({
            "timestamp": time(),
            "frame_id": string(),
            "id": string(),
            "lifetime": obj("duration", json!({ "sec": int(), "nsec": int() })),
            "frame_locked": boolean(),
            "metadata": array(obj("foxglove.KeyValuePair", json!({ "key": string(), "value": string() }))),
            "arrows": array(primitive(json!({
                "shaft_length": num(), "shaft_diameter": num(), "head_length": num(), "head_diameter": num()
            }))),
            "cubes": array(primitive(json!({ "size": vec3() }))),
            "spheres": array(primitive(json!({ "size": vec3() }))),
            "cylinders": array(primitive(json!({ "size": vec3(), "bottom_scale": num(), "top_scale": num() }))),
            "lines": array(primitive(json!({
                "type": { "type": "integer", "description": "0 line strip, 1 line loop, 2 line list" },
                "thickness": num(), "scale_invariant": boolean(),
                "points": array(obj("foxglove.Point3", json!({ "x": num(), "y": num(), "z": num() }))),
                "colors": array(color()), "indices": array(int())
            }))),
            "triangles": array(json!({ "type": "object" })),
            "texts": array(primitive(json!({
                "billboard": boolean(), "font_size": num(), "scale_invariant": boolean(), "text": string()
            }))),
            "models": array(json!({ "type": "object" })),
        }),
    );
    obj(
        "foxglove.SceneUpdate",
        json!({
            "deletions": array(obj("foxglove.SceneEntityDeletion", json!({
                "timestamp": time(),
                "type": { "type": "integer", "description": "0 matching id, 1 all" },
                "id": string(),
            }))),
            "entities": array(entity),
        }),
    )
    .to_string()
}

/// `mochi.LinkEvent` (`/mochi/link`): `{link, event, ...}` where `event` is `up`, `down`,
/// `incompatible`, `stats`, `log`, `send_status`, `bad_frames`.
pub fn link_event() -> String {
    obj(
        "mochi.LinkEvent",
        json!({
            "link": nullable(int()),
            "event": { "type": "string", "enum": ["up", "down", "incompatible", "stats", "log", "send_status", "bad_frames"] },
            "name": string(),
            "reason": string(),
            "error": string(),
            "hello": { "type": "object", "description": "the dongle's Hello (mac, version, channel…)" },
            "stats": { "type": "object", "description": "dongle counters" },
            "level": string(),
            "text": string(),
            "tag": int(),
            "status": string(),
            "count": int(),
        }),
    )
    .to_string()
}

/// `mochi.Command` (`/mochi/commands`): one request of an API client and, in a second
/// message with the same `id`, its result.
pub fn command() -> String {
    obj(
        "mochi.Command",
        json!({
            "id": int(),
            "client": int(),
            "client_name": string(),
            "phase": { "type": "string", "enum": ["request", "result"] },
            "method": string(),
            "params": { "description": "the params object exactly as the client sent it (JSON)" },
            "ok": boolean(),
            "result": { "description": "the answer (results only)" },
            "error": nullable(string()),
        }),
    )
    .to_string()
}

/// `mochi.SwarmSnapshot` (`/mochi/snapshot`): the station's snapshot, as the API serves it
/// (`docs/api.md` documents its fields).
pub fn snapshot() -> String {
    obj(
        "mochi.SwarmSnapshot",
        json!({
            "t_ms": int(), "wall_ms": int(),
            "links": array(json!({ "type": "object" })),
            "blimps": array(json!({ "type": "object" })),
            "drops": { "type": "object" },
            "estop_latched": boolean(),
            "airtime": array(json!({ "type": "object" })),
            "replay": { "type": ["object", "null"] },
            "recording": { "type": ["object", "null"] },
        }),
    )
    .to_string()
}

fn detection() -> Value {
    obj(
        "mochi.Detection",
        json!({
            "kind": { "type": "string", "description": "what was detected (none, balloon, goal…)" },
            "cx": num(), "cy": num(), "w": num(), "h": num(), "confidence": num(),
        }),
    )
}

/// `mochi.Telemetry` (`/blimp/<b>/telemetry`): the blimp's telemetry body.
pub fn telemetry() -> String {
    obj(
        "mochi.Telemetry",
        json!({
            "t_ms": int(), "height": num(), "vz": num(), "roll": num(), "pitch": num(),
            "yaw": num(), "yaw_rate": num(), "height_sp": num(), "yaw_sp": num(), "fx_sp": num(),
            "motors": array(num()), "servos": array(num()),
            "balloon": detection(), "goal": detection(), "overruns": int(),
        }),
    )
    .to_string()
}

/// `mochi.Heartbeat` (`/blimp/<b>/heartbeat`): the blimp's heartbeat body.
pub fn heartbeat() -> String {
    obj(
        "mochi.Heartbeat",
        json!({
            "mode": string(), "state": string(), "battery_mv": int(), "schema_hash": int(),
            "active_hash": int(), "stored_hash": int(), "rx": int(), "tx": int(), "drops": int(),
            "uptime_ms": int(), "faults": int(),
        }),
    )
    .to_string()
}

/// `mochi.CameraGrid` (`/blimp/<b>/camera`): the detector grid body.
pub fn camera() -> String {
    obj(
        "mochi.CameraGrid",
        json!({
            "t_ms": int(), "rows": int(), "cols": int(),
            "bits": { "type": "array", "items": int(), "description": "cell (r, c) is bit r·cols + c, LSB first" },
            "centre": nullable(array(int())),
        }),
    )
    .to_string()
}

/// `mochi.BlimpLink` (`/blimp/<b>/link`): the blimp's link health, at the snapshot rate.
pub fn blimp_link() -> String {
    obj(
        "mochi.BlimpLink",
        json!({
            "online": boolean(), "link": nullable(int()), "rx_loss": num(), "tx_loss": num(),
            "rssi": nullable(int()), "mac_fail": int(), "rx_frames": int(), "tx_frames": int(),
            "age_ms": nullable(int()), "duplicates": int(),
        }),
    )
    .to_string()
}

/// The schema text of a schema name of [`crate::topics`], `None` for an unknown one.
pub fn by_name(name: &str) -> Option<String> {
    use crate::topics as t;
    Some(match name {
        t::SCHEMA_LOG => log(),
        t::SCHEMA_SCENE_UPDATE => scene_update(),
        t::SCHEMA_LINK_EVENT => link_event(),
        t::SCHEMA_COMMAND => command(),
        t::SCHEMA_SNAPSHOT => snapshot(),
        t::SCHEMA_TELEMETRY => telemetry(),
        t::SCHEMA_HEARTBEAT => heartbeat(),
        t::SCHEMA_CAMERA => camera(),
        t::SCHEMA_BLIMP_LINK => blimp_link(),
        _ => return None,
    })
}

/// The JSON paths of `value` that `schema` does not describe (empty: every field is covered).
/// Objects must list each key under `properties`; arrays are checked against `items`; a
/// schema without `properties` (or `items`) accepts anything below it; `anyOf` alternatives
/// are tried in turn.
pub fn uncovered_fields(value: &Value, schema: &Value) -> Vec<String> {
    let mut out = Vec::new();
    walk(value, schema, "$", &mut out);
    out
}

fn walk(value: &Value, schema: &Value, path: &str, out: &mut Vec<String>) {
    if let Some(alts) = schema.get("anyOf").and_then(Value::as_array) {
        if value.is_null() {
            return;
        }
        let best = alts
            .iter()
            .filter(|a| a.get("type").and_then(Value::as_str) != Some("null"))
            .map(|a| {
                let mut o = Vec::new();
                walk(value, a, path, &mut o);
                o
            })
            .min_by_key(Vec::len)
            .unwrap_or_default();
        out.extend(best);
        return;
    }
    match value {
        Value::Object(map) => {
            let Some(props) = schema.get("properties").and_then(Value::as_object) else {
                return;
            };
            for (k, v) in map {
                let p = format!("{path}.{k}");
                match props.get(k) {
                    Some(s) => walk(v, s, &p, out),
                    None => out.push(p),
                }
            }
        }
        Value::Array(items) => {
            let Some(s) = schema.get("items") else { return };
            for (i, v) in items.iter().enumerate() {
                walk(v, s, &format!("{path}[{i}]"), out);
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topics;

    #[test]
    fn every_schema_is_json_with_its_name_as_title() {
        for name in [
            topics::SCHEMA_LOG,
            topics::SCHEMA_SCENE_UPDATE,
            topics::SCHEMA_LINK_EVENT,
            topics::SCHEMA_COMMAND,
            topics::SCHEMA_SNAPSHOT,
            topics::SCHEMA_TELEMETRY,
            topics::SCHEMA_HEARTBEAT,
            topics::SCHEMA_CAMERA,
            topics::SCHEMA_BLIMP_LINK,
        ] {
            let text = by_name(name).unwrap();
            let v: Value = serde_json::from_str(&text).unwrap();
            assert_eq!(v["title"], name);
            assert_eq!(v["type"], "object");
        }
        assert!(by_name("mochi.Nope").is_none());
    }

    #[test]
    fn uncovered_fields_finds_missing_keys_deep_down() {
        let schema: Value = serde_json::from_str(&log()).unwrap();
        let ok = json!({"timestamp": {"sec": 1, "nsec": 2}, "level": 2, "message": "m", "name": "n", "file": "", "line": 0});
        assert!(uncovered_fields(&ok, &schema).is_empty());
        let bad = json!({"timestamp": {"sec": 1, "nanos": 2}, "lvl": 2});
        assert_eq!(
            uncovered_fields(&bad, &schema),
            vec!["$.lvl", "$.timestamp.nanos"]
        );
        let scene: Value = serde_json::from_str(&scene_update()).unwrap();
        let bad = json!({"entities": [{"id": "a", "spheres": [{"size": {"x": 1, "w": 2}}]}]});
        assert_eq!(
            uncovered_fields(&bad, &scene),
            vec!["$.entities[0].spheres[0].size.w"]
        );
        let link: Value = serde_json::from_str(&blimp_link()).unwrap();
        assert!(uncovered_fields(&json!({"rssi": null, "age_ms": 5}), &link).is_empty());
    }
}
