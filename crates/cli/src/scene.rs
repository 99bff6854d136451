//! The twin's ground truth as a Foxglove 3D scene: `foxglove.SceneUpdate` messages (JSON) on
//! [`mochi_record::topics::SIM_SCENE`] of the station's recording, about 5 Hz, so a recording
//! of a twin flight opens in Foxglove's 3D panel: the arena floor and walls, every balloon as
//! a sphere, every hoop as a line loop, every blimp as an ellipsoid with an arrow along its
//! heading. The frame is `arena` (x east, y north, z up, metres, origin at a floor corner).

use std::time::Duration;

use mochi_record::foxglove::{
    ArrowPrimitive, LinePrimitive, Point3, Pose, SceneEntity, SceneUpdate, SizedPrimitive,
    TextPrimitive, Vector3, rgba,
};
use mochi_record::{schemas, topics};
use mochi_sim::Twin;
use mochi_sim::stream::TwinHandle;
use mochi_station::recorder::{ExtraChannel, RecorderHandle, now_ns};

/// Publication period.
pub const PERIOD: Duration = Duration::from_millis(200);
/// Frame id of every entity.
pub const FRAME: &str = "arena";

/// Adds the scene channel to a recorder.
pub fn channel(rec: &RecorderHandle) -> ExtraChannel {
    rec.add_channel(
        topics::SIM_SCENE,
        topics::SCHEMA_SCENE_UPDATE,
        schemas::SCENE_UPDATE,
    )
}

fn line_loop(
    points: Vec<Point3>,
    thickness: f64,
    color: mochi_record::foxglove::Color,
) -> LinePrimitive {
    LinePrimitive {
        kind: 1,
        pose: Pose::at(0.0, 0.0, 0.0, 0.0),
        thickness,
        scale_invariant: false,
        points,
        color,
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

/// The scene of `twin` at `t_ns` (ns since the Unix epoch) as one `foxglove.SceneUpdate`.
pub fn scene(twin: &Twin, t_ns: u64) -> SceneUpdate {
    let w = twin.world();
    let (sx, sy, ceil) = (w.cfg.size_x, w.cfg.size_y, w.cfg.ceiling);
    let mut entities = Vec::new();
    let mut arena = SceneEntity::new(t_ns, FRAME, "arena");
    arena.cubes.push(SizedPrimitive {
        pose: Pose::at(sx / 2.0, sy / 2.0, -0.01, 0.0),
        size: Vector3 {
            x: sx,
            y: sy,
            z: 0.02,
        },
        color: rgba(0.35, 0.38, 0.4, 1.0),
    });
    let p = |x, y, z| Point3 { x, y, z };
    arena.lines.push(line_loop(
        vec![
            p(0.0, 0.0, ceil),
            p(sx, 0.0, ceil),
            p(sx, sy, ceil),
            p(0.0, sy, ceil),
        ],
        0.03,
        rgba(0.8, 0.8, 0.8, 0.5),
    ));
    entities.push(arena);
    for (i, h) in twin.hoops().iter().enumerate() {
        let (c, n) = (h.centre, h.normal());
        // The outline lies in the plane spanned by u (horizontal, ⟂ normal) and z.
        let u = (-n.y, n.x);
        let points = h
            .shape
            .outline()
            .iter()
            .map(|&(a, b)| p(c.x + a * u.0, c.y + a * u.1, c.z + b))
            .collect();
        let mut e = SceneEntity::new(t_ns, FRAME, &format!("hoop-{i}"));
        e.lines
            .push(line_loop(points, 0.05, rgba(1.0, 0.75, 0.1, 1.0)));
        entities.push(e);
    }
    let mut balloons = SceneEntity::new(t_ns, FRAME, "balloons");
    balloons.spheres = twin
        .balloons()
        .iter()
        .filter(|b| b.respawn_in.is_none())
        .map(|b| {
            let d = 2.0 * b.radius;
            SizedPrimitive {
                pose: Pose::at(b.pos.x, b.pos.y, b.pos.z, 0.0),
                size: Vector3 { x: d, y: d, z: d },
                color: if b.captured_by.is_some() {
                    rgba(0.2, 0.9, 0.3, 1.0)
                } else {
                    rgba(0.9, 0.15, 0.2, 1.0)
                },
            }
        })
        .collect();
    entities.push(balloons);
    for b in twin.blimp_truth() {
        let (x, y, z) = (b.pos.x, b.pos.y, b.pos.z);
        let yaw = b.rpy.2;
        let mut e = SceneEntity::new(t_ns, FRAME, &format!("blimp-{}", b.mac));
        e.spheres.push(SizedPrimitive {
            pose: Pose::at(x, y, z, yaw),
            size: Vector3 {
                x: 0.9,
                y: 0.5,
                z: 0.5,
            },
            color: rgba(0.75, 0.8, 0.95, 0.8),
        });
        e.arrows.push(ArrowPrimitive {
            pose: Pose::at(x, y, z, yaw),
            shaft_length: 0.6,
            shaft_diameter: 0.05,
            head_length: 0.2,
            head_diameter: 0.12,
            color: rgba(0.1, 0.4, 1.0, 1.0),
        });
        e.texts.push(TextPrimitive {
            pose: Pose::at(x, y, z + 0.45, 0.0),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: rgba(1.0, 1.0, 1.0, 1.0),
            text: format!("{} {:.0}%", b.radio_id, b.soc * 100.0),
        });
        entities.push(e);
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// Publish the scene of `twin` on `channel` every [`PERIOD`] until the recording stops.
pub async fn run(twin: &TwinHandle, channel: ExtraChannel) {
    let mut tick = tokio::time::interval(PERIOD);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    while channel.is_open() {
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
    use serde_json::Value;

    #[test]
    fn scene_has_floor_balloons_and_blimps_and_validates_against_foxglove_schema() {
        let twin = Twin::new(mochi_sim::TwinConfig {
            blimps: 3,
            ..Default::default()
        });
        let v = serde_json::to_value(scene(&twin, 1_700_000_000_123_000_000)).unwrap();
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
        let schema: Value = serde_json::from_str(schemas::SCENE_UPDATE).unwrap();
        let validator = jsonschema::validator_for(&schema).unwrap();
        let errors: Vec<String> = validator.iter_errors(&v).map(|e| e.to_string()).collect();
        assert!(errors.is_empty(), "{errors:?}");
    }
}
