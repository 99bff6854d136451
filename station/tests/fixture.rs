#![allow(clippy::unwrap_used)]
//! A recording of the `mochi.recording.v1` layout (raw frames as binary `mochi.frame.v1`,
//! the fixture `crates/record/tests/fixtures/f40ad7e-sim4.mcap` written by commit f40ad7e)
//! still replays bit-exactly and exports: every raw frame decodes, every body decoded from
//! the raw bytes (telemetry, heartbeat, camera grid) is byte for byte the JSON the station
//! wrote live for it, the replay link feeds a station that shows its blimps, and the CSV
//! export writes the per-blimp files.
//!
//! Skipped with a message when the fixture file is not in the checkout (`*.mcap` files are
//! added to the repository by hand).

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Duration;

use mochi_api::SwarmSnapshot;
use mochi_proto::ids::Mac;
use mochi_proto::radio::Body;
use mochi_record::read::Recording;
use mochi_record::{FrameRecord, FrameVerdict, topics};
use mochi_station::replay::{ReplayLink, ReplayOptions, open_unverified};
use mochi_station::swarm::Command;
use mochi_station::{Station, StationOptions};
use serde_json::Value;

fn fixture() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../crates/record/tests/fixtures/f40ad7e-sim4.mcap"
    ));
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipped: no fixture {} in this checkout", p.display());
        None
    }
}

/// The MCAP topic of a decoded body of the blimp named `name`, if the recorder writes it.
fn body_topic(name: &str, body: &Body) -> Option<String> {
    let kind = match body {
        Body::Telemetry(_) => "telemetry",
        Body::Heartbeat(_) => "heartbeat",
        Body::CameraGrid(_) => "camera",
        _ => return None,
    };
    Some(format!("/blimp/{name}/{kind}"))
}

/// The JSON the recorder writes for a decoded body (serialised straight from the body).
fn body_json(body: &Body) -> Option<Vec<u8>> {
    match body {
        Body::Telemetry(t) => serde_json::to_vec(t).ok(),
        Body::Heartbeat(h) => serde_json::to_vec(h).ok(),
        Body::CameraGrid(g) => serde_json::to_vec(g).ok(),
        _ => None,
    }
}

#[test]
fn old_layout_frames_decode_and_match_the_live_decoded_bodies() {
    let Some(path) = fixture() else { return };
    let mut rec = Recording::open(&path).unwrap();
    let layout = rec
        .metadata_named(topics::META_STATION)
        .and_then(|m| m.values.get("layout").cloned());
    assert_eq!(layout.as_deref(), Some("mochi.recording.v1"));
    // Sender MAC → roster name, from the recording's own roster.
    let names: HashMap<[u8; 6], String> = rec
        .metadata_named(topics::META_ROSTER)
        .unwrap()
        .values
        .iter()
        .filter_map(|(name, v)| {
            let v: Value = serde_json::from_str(v).ok()?;
            let mac: Mac = v["mac"].as_str()?.parse().ok()?;
            Some((mac.0, name.clone()))
        })
        .collect();
    assert_eq!(names.len(), 8, "{names:?}");
    let chans = rec.all_channels();
    let frames = chans.iter().find(|c| c.topic == topics::FRAMES).unwrap();
    assert_eq!(frames.message_encoding, topics::ENCODING_FRAME);
    let decoded: HashMap<u16, String> = chans
        .iter()
        .filter(|c| {
            ["/telemetry", "/heartbeat", "/camera"]
                .iter()
                .any(|k| c.topic.ends_with(k))
        })
        .map(|c| (c.id, c.topic.clone()))
        .collect();
    // (topic, seq) → the JSON the station wrote live for that body, byte for byte.
    let mut live: HashMap<(String, u32), Vec<u8>> = HashMap::new();
    // (topic, seq) → the JSON of the body decoded from the recorded raw frame.
    let mut from_raw: HashMap<(String, u32), Vec<u8>> = HashMap::new();
    let mut n = 0;
    for m in rec.messages_from(0) {
        let m = m.unwrap();
        if m.channel == frames.id {
            let f = FrameRecord::decode(&m.data).unwrap();
            n += 1;
            // Re-encoded in today's form, it decodes to the same record: bit-exact.
            let json = serde_json::to_vec(&f.to_json(None)).unwrap();
            assert_eq!(FrameRecord::decode(&json).unwrap(), f);
            if f.verdict == FrameVerdict::Accepted
                && let Some((h, body)) = open_unverified(&f.payload)
                && let Some(name) = names.get(&f.mac)
                && let Some(topic) = body_topic(name, &body)
            {
                assert_eq!(u32::from(h.seq), m.sequence, "{topic}");
                let prev = from_raw.insert((topic, m.sequence), body_json(&body).unwrap());
                assert!(prev.is_none(), "one accepted frame per sequence number");
            }
        } else if let Some(topic) = decoded.get(&m.channel) {
            live.insert((topic.clone(), m.sequence), m.data.to_vec());
        }
    }
    assert!(n > 1000, "{n} frames");
    let telemetry = live
        .keys()
        .filter(|(t, _)| t.ends_with("/telemetry"))
        .count();
    assert!(telemetry > 800, "{telemetry} telemetry messages");
    // Every body decoded from the raw bytes is the one the station recorded live, and the
    // station recorded no body that is not among the raw frames.
    let mut missing: Vec<&(String, u32)> =
        live.keys().filter(|k| !from_raw.contains_key(*k)).collect();
    missing.sort();
    assert!(
        missing.is_empty(),
        "live bodies with no raw frame: {missing:?}"
    );
    for (k, raw) in &from_raw {
        let Some(lv) = live.get(k) else {
            panic!("{k:?}: a raw frame the station did not record decoded");
        };
        assert_eq!(
            String::from_utf8_lossy(raw),
            String::from_utf8_lossy(lv),
            "{k:?}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_old_layout_replays_through_a_station_and_exports() {
    let Some(path) = fixture() else { return };
    let link = ReplayLink::open(
        &path,
        ReplayOptions {
            speed: 16.0,
            ..Default::default()
        },
    )
    .unwrap();
    let roster = link.roster().unwrap();
    let s = Station::spawn(StationOptions::new(roster, 1), Box::new(link));
    let deadline = tokio::time::Instant::now() + Duration::from_secs(20);
    loop {
        let v = s.handle.request(0, Command::Snapshot).await.unwrap();
        let snap: SwarmSnapshot = serde_json::from_value(v).unwrap();
        if snap.blimps.iter().filter(|b| b.telemetry.is_some()).count() >= 4 {
            break;
        }
        assert!(tokio::time::Instant::now() < deadline, "{snap:#?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    s.shutdown();
    let dir = tempfile::tempdir().unwrap();
    let report = mochi_record::export::export_csv(&path, dir.path(), &mut |_| {}).unwrap();
    assert!(
        report
            .files
            .iter()
            .any(|f| f.path.to_string_lossy().ends_with("_telemetry.csv")),
        "{report:?}"
    );
}
