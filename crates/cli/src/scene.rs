//! The twin's ground truth as a Foxglove 3D scene: `foxglove.SceneUpdate` messages (JSON) on
//! [`mochi_record::topics::SIM_SCENE`] of the station's recording, about 5 Hz, so a recording
//! of a twin flight opens in Foxglove's 3D panel: the arena floor and walls, every balloon as
//! a sphere, every hoop as a line loop, every blimp as an ellipsoid with an arrow along its
//! heading. The frame is `arena` (x east, y north, z up, metres, origin at a floor corner).

use std::time::Duration;

use mochi_record::{schemas, topics};
use mochi_sim::Twin;
use mochi_sim::stream::TwinHandle;
use mochi_station::recorder::{ExtraChannel, RecorderHandle, now_ns};
use serde_json::{Value, json};

/// Publication period.
pub const PERIOD: Duration = Duration::from_millis(200);
/// Frame id of every entity.
pub const FRAME: &str = "arena";

/// Adds the scene channel to a recorder.
pub fn channel(rec: &RecorderHandle) -> ExtraChannel {
    rec.add_channel(
        topics::SIM_SCENE,
        topics::SCHEMA_SCENE_UPDATE,
        &schemas::scene_update(),
    )
}

fn time(t_ns: u64) -> Value {
    json!({ "sec": t_ns / 1_000_000_000, "nsec": t_ns % 1_000_000_000 })
}

fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Value {
    json!({
        "position": { "x": x, "y": y, "z": z },
        "orientation": { "x": 0.0, "y": 0.0, "z": (yaw / 2.0).sin(), "w": (yaw / 2.0).cos() },
    })
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

fn entity(t_ns: u64, id: &str, parts: Value) -> Value {
    let mut e = json!({
        "timestamp": time(t_ns),
        "frame_id": FRAME,
        "id": id,
        "lifetime": { "sec": 0, "nsec": 0 },
        "frame_locked": false,
        "metadata": [],
    });
    if let (Some(e), Some(p)) = (e.as_object_mut(), parts.as_object()) {
        for (k, v) in p {
            e.insert(k.clone(), v.clone());
        }
    }
    e
}

/// The scene of `twin` at `t_ns` (ns since the Unix epoch) as one `foxglove.SceneUpdate`.
pub fn scene(twin: &Twin, t_ns: u64) -> Value {
    let w = twin.world();
    let (sx, sy, ceil) = (w.cfg.size_x, w.cfg.size_y, w.cfg.ceiling);
    let mut entities = Vec::new();
    entities.push(entity(
        t_ns,
        "arena",
        json!({
            "cubes": [{
                "pose": pose(sx / 2.0, sy / 2.0, -0.01, 0.0),
                "size": { "x": sx, "y": sy, "z": 0.02 },
                "color": rgba(0.35, 0.38, 0.4, 1.0),
            }],
            "lines": [{
                "type": 1,
                "pose": pose(0.0, 0.0, 0.0, 0.0),
                "thickness": 0.03, "scale_invariant": false,
                "points": [
                    { "x": 0.0, "y": 0.0, "z": ceil }, { "x": sx, "y": 0.0, "z": ceil },
                    { "x": sx, "y": sy, "z": ceil }, { "x": 0.0, "y": sy, "z": ceil },
                ],
                "color": rgba(0.8, 0.8, 0.8, 0.5), "colors": [], "indices": [],
            }],
        }),
    ));
    for (i, h) in twin.hoops().iter().enumerate() {
        let (c, n) = (h.centre, h.normal());
        // The outline lies in the plane spanned by u (horizontal, ⟂ normal) and z.
        let u = (-n.y, n.x);
        let points: Vec<Value> = h
            .shape
            .outline()
            .iter()
            .map(|&(a, b)| json!({ "x": c.x + a * u.0, "y": c.y + a * u.1, "z": c.z + b }))
            .collect();
        entities.push(entity(
            t_ns,
            &format!("hoop-{i}"),
            json!({ "lines": [{
                "type": 1, "pose": pose(0.0, 0.0, 0.0, 0.0), "thickness": 0.05,
                "scale_invariant": false, "points": points,
                "color": rgba(1.0, 0.75, 0.1, 1.0), "colors": [], "indices": [],
            }] }),
        ));
    }
    let balloons: Vec<Value> = twin
        .balloons()
        .iter()
        .filter(|b| b.respawn_in.is_none())
        .map(|b| {
            let d = 2.0 * b.radius;
            json!({
                "pose": pose(b.pos.x, b.pos.y, b.pos.z, 0.0),
                "size": { "x": d, "y": d, "z": d },
                "color": if b.captured_by.is_some() { rgba(0.2, 0.9, 0.3, 1.0) } else { rgba(0.9, 0.15, 0.2, 1.0) },
            })
        })
        .collect();
    entities.push(entity(t_ns, "balloons", json!({ "spheres": balloons })));
    for b in twin.blimp_truth() {
        let (x, y, z) = (b.pos.x, b.pos.y, b.pos.z);
        let yaw = b.rpy.2;
        entities.push(entity(
            t_ns,
            &format!("blimp-{}", b.mac),
            json!({
                "spheres": [{
                    "pose": pose(x, y, z, yaw),
                    "size": { "x": 0.9, "y": 0.5, "z": 0.5 },
                    "color": rgba(0.75, 0.8, 0.95, 0.8),
                }],
                "arrows": [{
                    "pose": pose(x, y, z, yaw),
                    "shaft_length": 0.6, "shaft_diameter": 0.05,
                    "head_length": 0.2, "head_diameter": 0.12,
                    "color": rgba(0.1, 0.4, 1.0, 1.0),
                }],
                "texts": [{
                    "pose": pose(x, y, z + 0.45, 0.0),
                    "billboard": true, "font_size": 14.0, "scale_invariant": true,
                    "color": rgba(1.0, 1.0, 1.0, 1.0),
                    "text": format!("{} {:.0}%", b.radio_id, b.soc * 100.0),
                }],
            }),
        ));
    }
    json!({ "deletions": [], "entities": entities })
}

/// Publish the scene of `twin` on `channel` every [`PERIOD`] until the recording stops.
pub async fn run(twin: &TwinHandle, channel: ExtraChannel) {
    let mut tick = tokio::time::interval(PERIOD);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    while channel.is_recording() {
        tick.tick().await;
        let t = now_ns();
        let v = {
            let g = twin.twin();
            scene(&g, t)
        };
        channel.log(t, &v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_has_floor_balloons_and_blimps_and_matches_its_schema() {
        let twin = Twin::new(mochi_sim::TwinConfig {
            blimps: 3,
            ..Default::default()
        });
        let v = scene(&twin, 1_700_000_000_123_000_000);
        let ents = v["entities"].as_array().unwrap();
        let ids: Vec<&str> = ents.iter().map(|e| e["id"].as_str().unwrap()).collect();
        assert!(ids.contains(&"arena"));
        assert_eq!(ids.iter().filter(|i| i.starts_with("blimp-")).count(), 3);
        let balloons = ents.iter().find(|e| e["id"] == "balloons").unwrap();
        assert_eq!(
            balloons["spheres"].as_array().unwrap().len(),
            twin.balloons()
                .iter()
                .filter(|b| b.respawn_in.is_none())
                .count()
        );
        assert_eq!(ents[0]["timestamp"]["nsec"], 123_000_000);
        let schema: Value = serde_json::from_str(&schemas::scene_update()).unwrap();
        let missing = schemas::uncovered_fields(&v, &schema);
        assert!(missing.is_empty(), "{missing:?}");
    }
}
