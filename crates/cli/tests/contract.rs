#![allow(clippy::unwrap_used)]
//! Characterisation of the station's contract: the answer of every API method (good and bad
//! requests) and the first messages of every recorded channel, on the twin pinned down (calm
//! air, fixed seed, explicit launch positions) behind the in-process link, on tokio's paused
//! clock. Timing fields are redacted; the snapshots live in `tests/snapshots/`.
//!
//! Re-bless after an intended change with `INSTA_UPDATE=always cargo test -p mochi --test
//! contract` (or `cargo insta review`) and say in the commit why the contract changed.

use std::path::PathBuf;
use std::time::Duration;

use mochi_api::Client;
use mochi_record::read::Recording;
use mochi_sim::physics::BlimpState;
use mochi_station::config::{Member, Roster};
use mochi_station::recorder::RecordConfig;
use mochi_station::{Station, StationOptions, server};
use nalgebra::Vector3;
use serde_json::{Value, json};

const BLIMPS: u8 = 6;
const KEY: [u8; 32] = [0x5a; 32];

/// Keys whose values depend on when things happened, not on what happened.
const TIMING: &[&str] = &[
    "t_ms",
    "rx_ms",
    "wall_ms",
    "elapsed_ms",
    "age_ms",
    "input_age_ms",
    "since_ms",
    "uptime_ms",
    "log_time",
    "timestamp",
    "publish_time",
    "start_unix_ms",
    "duration_ms",
    "position_ms",
    "used_fps",
    "share",
    "bytes",
    "messages",
    "path",
    "socket",
    "file",
    "id_seq",
];

/// Measured values of the flight (positions, rates, counters of frames): the twin is
/// deterministic, but how many frames fit in a wait depends on task order.
const MEASURED: &[&str] = &[
    "height",
    "vz",
    "yaw",
    "yaw_rate",
    "height_sp",
    "yaw_sp",
    "forward",
    "actuators",
    "battery_v",
    "rssi",
    "rx_loss",
    "tx_loss",
    "mac_fail",
    "rx_frames",
    "tx_frames",
    "duplicates",
    "connects",
    "attempts",
    "counter",
    "seq",
    "tx",
    "rx",
    "drops",
    "link_rx",
    "link_tx",
    "api",
    "dongle_queue",
    "bad_frames",
    "extra",
    "camera",
    "cells",
    "centre",
    "telemetry_hz",
    "throttled",
    "burst",
];

/// Link loss counts (`{lost, expected}`): measured, like the fractions they give.
const LOSS_COUNTS: &[&str] = &["rx_window", "tx_window", "rx_total", "tx_total"];

fn redact(v: &mut Value) {
    match v {
        Value::Object(o) => {
            for (k, x) in o.iter_mut() {
                if TIMING.contains(&k.as_str()) {
                    *x = json!("[timing]");
                } else if MEASURED.contains(&k.as_str()) && !x.is_string() && !x.is_object() {
                    *x = json!("[measured]");
                } else if LOSS_COUNTS.contains(&k.as_str())
                    && let Value::Object(c) = x
                {
                    // Measured counts, under a shape that is pinned.
                    c.values_mut().for_each(|n| *n = json!("[measured]"));
                } else {
                    redact(x);
                }
            }
        }
        Value::Array(a) => a.iter_mut().for_each(redact),
        _ => {}
    }
}

fn roster() -> Roster {
    let mut r = Roster::empty(1);
    for k in 1..=BLIMPS {
        r.add(Member {
            name: format!("mochi-{k:02}"),
            id: k,
            mac: mochi_station::fake::fake_mac(k),
            channel: 1,
        })
        .unwrap();
    }
    r
}

/// The twin pinned down: calm air, seed 7, blimps on a line 2 m apart at 2 m, all booted at 0.
fn twin() -> mochi_sim::Twin {
    let mut cfg = mochi_sim::TwinConfig {
        seed: 7,
        blimps: usize::from(BLIMPS),
        key: Some(KEY),
        boot_spread: 0.0,
        ..Default::default()
    };
    cfg.arena.wind = mochi_sim::wind::WindConfig::calm();
    let mut t = mochi_sim::Twin::new(cfg);
    for (i, b) in t.world_mut().bodies.iter_mut().enumerate() {
        b.state = BlimpState::at_rest(Vector3::new(5.0 + 2.0 * i as f64, 7.5, 2.0), 0.0);
    }
    t
}

struct Rig {
    station: Station,
    twin: mochi_sim::stream::TwinHandle,
    client: Client,
    _dir: tempfile::TempDir,
}

async fn rig() -> Rig {
    let dir = tempfile::tempdir().unwrap();
    let mut twin =
        mochi_sim::stream::TwinHandle::spawn(twin(), mochi_sim::stream::Pace::RealTime(1.0));
    let mut s = twin.take_stream(0);
    let link = mochi_station::native::NativeLink::from_streams(
        "sim:6".into(),
        move || s.take(),
        mochi_proto::auth::Key::new(KEY),
        1,
        3,
        mochi_station::native::NativeOptions {
            tap_frames: true,
            ..Default::default()
        },
    );
    let mut opts = StationOptions::new(roster(), 3);
    opts.record = Some(RecordConfig::in_dir(dir.path().join("recs")));
    let station = Station::spawn(opts, Box::new(link));
    let (ours, theirs) = tokio::net::UnixStream::pair().unwrap();
    let h = station.handle.clone();
    tokio::spawn(server::client(
        h,
        theirs,
        std::sync::Arc::new("station.sock".into()),
    ));
    let (client, _notes) = Client::from_stream(ours);
    Rig {
        station,
        twin,
        client,
        _dir: dir,
    }
}

async fn call(c: &Client, method: &str, params: Value) -> Value {
    let mut v = match c.call_raw(method, params.clone()).await {
        Ok(v) => json!({ "result": v }),
        Err(mochi_api::ClientError::Rpc(e)) => {
            json!({ "error": { "code": e.code, "message": e.message } })
        }
        Err(e) => json!({ "client_error": e.to_string() }),
    };
    redact(&mut v);
    json!({ "method": method, "params": params, "answer": v })
}

/// Every method, good requests and the bad ones the contract must refuse, in one fixed order.
async fn script(c: &Client) -> Vec<Value> {
    let mut out = Vec::new();
    let steps: Vec<(&str, Value)> = vec![
        ("station.info", json!({})),
        ("client.hello", json!({ "name": "contract" })),
        ("station.info", json!({})),
        ("swarm.snapshot", json!({})),
        ("swarm.subscribe", json!({ "rate_hz": 0, "events": false })),
        ("swarm.unsubscribe", json!({ "subscription": 1 })),
        ("swarm.unsubscribe", json!({ "subscription": 99 })),
        ("swarm.events", json!({ "since_ms": 0 })),
        ("roster.list", json!({})),
        ("roster.add", json!({ "mac": "02:4d:42:00:00:40" })),
        ("roster.add", json!({ "mac": "not-a-mac" })),
        ("param.list", json!({})),
        (
            "param.get",
            json!({ "blimps": ["mochi-01"], "names": ["kpz"] }),
        ),
        ("param.get", json!({ "blimps": [""] })),
        ("param.get", json!({ "blimps": [] })),
        (
            "param.set",
            json!({ "blimps": ["mochi-01"], "values": { "kpz": 1.5 }, "commit": false }),
        ),
        (
            "param.set",
            json!({ "blimps": ["mochi-01"], "values": { "kpz": 99.0 } }),
        ),
        ("param.diff", json!({ "blimps": ["mochi-01"] })),
        (
            "param.revert",
            json!({ "blimps": ["mochi-01"], "to": "stored" }),
        ),
        (
            "param.push",
            json!({ "blimps": ["all"], "profile": "kpz = 1.0\n", "path": "p.toml", "commit": false }),
        ),
        (
            "param.push",
            json!({ "blimps": ["mochi-02"], "profile": "kpz = 1.0\nnope = 3\n", "path": "p.toml" }),
        ),
        (
            "blimp.set_mode",
            json!({ "blimp": "mochi-01", "mode": "auto" }),
        ),
        ("blimp.set_mode", json!({ "blimp": "all", "mode": "auto" })),
        (
            "blimp.set_mode",
            json!({ "blimp": "mochi-01", "mode": "fly" }),
        ),
        ("blimp.stop", json!({ "blimp": "mochi-02" })),
        ("blimp.stop", json!({ "blimp": "all" })),
        ("blimp.stop", json!({ "blimp": "nobody" })),
        (
            "blimp.service",
            json!({ "blimp": "mochi-03", "service": "actuator_test" }),
        ),
        (
            "blimp.service",
            json!({ "blimp": "mochi-03", "service": "actuator_test", "confirm": true, "index": -1 }),
        ),
        (
            "blimp.service",
            json!({ "blimp": "mochi-03", "service": "actuator_test", "confirm": true, "index": 1, "level": 0.1, "ms": 100 }),
        ),
        ("manual.take", json!({ "blimp": "mochi-04" })),
        (
            "manual.input",
            json!({ "blimp": "mochi-04", "height": 2.0, "yaw": 0.0, "forward": 0.5 }),
        ),
        (
            "manual.input",
            json!({ "blimp": "mochi-04", "height": 2.0, "yaw": 0.0, "forward": 5.0 }),
        ),
        (
            "manual.input",
            json!({ "blimp": "mochi-04", "height": -100.0, "yaw": 0.0, "forward": 0.0 }),
        ),
        (
            "manual.release",
            json!({ "blimp": "mochi-04", "mode": "manual" }),
        ),
        (
            "manual.release",
            json!({ "blimp": "mochi-04", "mode": "auto" }),
        ),
        ("blimp.land", json!({ "blimp": "mochi-05" })),
        (
            "swarm.series",
            json!({ "blimp": "mochi-01", "since_ms": 0 }),
        ),
        ("swarm.series", json!({ "blimp": "nobody" })),
        ("replay.status", json!({})),
        ("replay.pause", json!({ "paused": true })),
        ("replay.speed", json!({ "speed": 2.0 })),
        ("replay.seek", json!({ "t_ms": 0 })),
        ("estop.release", json!({})),
        ("estop.all", json!({})),
        ("estop.release", json!({ "confirm": true })),
        ("blimp.land", json!({ "blimp": "all" })),
        ("no.such_method", json!({})),
    ];
    for (method, params) in steps {
        let mut v = call(c, method, params).await;
        // A series is long: its shape is what matters.
        if method == "swarm.series"
            && let Some(a) = v
                .get_mut("answer")
                .and_then(|a| a.get_mut("result"))
                .and_then(Value::as_array_mut)
        {
            a.truncate(1);
        }
        out.push(v);
    }
    out
}

async fn wait_online(c: &Client) {
    for _ in 0..600 {
        let s = c.snapshot().await.unwrap();
        if s.blimps.len() == usize::from(BLIMPS)
            && s.blimps.iter().all(|b| {
                b.online
                    && b.telemetry.is_some()
                    && b.params.active_hash.is_some()
                    && b.state.map(|w| w.as_str()) != Some("arming")
            })
        {
            return;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("the twin's blimps did not come up");
}

/// The first messages of every channel of the recording at `path`, log times redacted.
fn first_messages(path: &PathBuf, per_channel: usize) -> Value {
    let mut rec = Recording::open(path).unwrap();
    let chans: Vec<(u16, String, String)> = rec
        .known_channels()
        .map(|c| (c.id, c.topic.clone(), c.message_encoding.clone()))
        .collect();
    let mut out = serde_json::Map::new();
    for (id, topic, enc) in chans {
        let mut msgs = Vec::new();
        for m in rec.messages_from(0).only([id]).take(per_channel) {
            let m = m.unwrap();
            let mut v = if enc == mochi_record::topics::ENCODING_JSON {
                serde_json::from_slice(&m.data).unwrap()
            } else {
                json!({ "encoding": enc, "bytes": m.data.len() })
            };
            redact(&mut v);
            msgs.push(v);
        }
        out.insert(topic, Value::Array(msgs));
    }
    Value::Object(out)
}

#[tokio::test(start_paused = true)]
async fn every_method_and_every_recorded_channel() {
    let r = rig().await;
    wait_online(&r.client).await;
    // `swarm.snapshot` carries the wall-clock time (after 2020-09-13).
    let s = r.client.snapshot().await.unwrap();
    assert!(s.wall_ms > 1_600_000_000_000, "wall_ms {}", s.wall_ms);
    let answers = script(&r.client).await;
    insta::assert_snapshot!(
        "api_answers",
        serde_json::to_string_pretty(&answers).unwrap()
    );
    drop(r.client);
    let status = r.station.finish().await.unwrap();
    r.twin.stop().await;
    let first = first_messages(&PathBuf::from(&status.path), 3);
    insta::assert_snapshot!(
        "recorded_channels",
        serde_json::to_string_pretty(&first).unwrap()
    );
}
