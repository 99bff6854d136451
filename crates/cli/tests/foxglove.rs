//! `mochi station --foxglove`: a WebSocket client speaking Foxglove's protocol gets
//! serverInfo (read-only: no capability) and the advertised channels, subscribes, and
//! receives telemetry, events, the 3D scenes, the transforms and the camera image, each
//! validating against the schema its channel advertises, from a station on the twin and from
//! `mochi station --replay FILE --foxglove`.

mod station_common;

use std::collections::{HashMap, HashSet};
use std::net::{SocketAddr, TcpListener};
use std::path::Path;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use mochi_record::topics;
use nix::sys::signal::Signal;
use serde_json::{Value, json};
use station_common::{Proc, recording, wait_socket};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// A loopback address with a port free right now.
fn free_addr() -> SocketAddr {
    let l = TcpListener::bind("127.0.0.1:0").expect("bind");
    l.local_addr().expect("addr")
}

/// Connects with the `foxglove.websocket.v1` subprotocol, retrying until the server listens.
async fn connect(addr: SocketAddr) -> Ws {
    let t = Instant::now();
    loop {
        let mut req = format!("ws://{addr}")
            .into_client_request()
            .expect("request");
        req.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            HeaderValue::from_static("foxglove.websocket.v1"),
        );
        match tokio_tungstenite::connect_async(req).await {
            Ok((ws, resp)) => {
                assert_eq!(
                    resp.headers()
                        .get("Sec-WebSocket-Protocol")
                        .and_then(|v| v.to_str().ok()),
                    Some("foxglove.websocket.v1")
                );
                return ws;
            }
            Err(e) => {
                assert!(
                    t.elapsed() < Duration::from_secs(30),
                    "no foxglove server on {addr}: {e}"
                );
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
    }
}

struct Channel {
    topic: String,
    schema_name: String,
    validator: jsonschema::Validator,
}

/// What a client saw.
#[derive(Default)]
struct Seen {
    server_info: Option<Value>,
    channels: HashMap<u64, Channel>,
    /// Messages that validated, by topic.
    valid: HashMap<String, usize>,
}

impl Seen {
    fn any(&self, f: impl Fn(&str) -> bool) -> bool {
        self.valid.keys().any(|t| f(t))
    }
}

/// Subscribes to every advertised channel and reads until `done` holds (or fails after
/// `within`); every message must validate against its channel's schema.
async fn watch(ws: &mut Ws, within: Duration, mut done: impl FnMut(&Seen) -> bool) -> Seen {
    let mut seen = Seen::default();
    let mut subs: HashMap<u32, u64> = HashMap::new();
    let t = Instant::now();
    while !done(&seen) {
        assert!(
            t.elapsed() < within,
            "not within {within:?}; valid messages so far: {:?}",
            seen.valid
        );
        let m = match tokio::time::timeout(Duration::from_secs(1), ws.next()).await {
            Ok(Some(m)) => m.expect("a websocket message"),
            Ok(None) => panic!("the server closed the connection"),
            Err(_) => continue,
        };
        match m {
            Message::Text(t) => {
                let v: Value = serde_json::from_str(t.as_str()).expect("json");
                match v["op"].as_str() {
                    Some("serverInfo") => seen.server_info = Some(v),
                    Some("advertise") => {
                        let mut new = Vec::new();
                        for c in v["channels"].as_array().expect("channels") {
                            let id = c["id"].as_u64().expect("id");
                            assert_eq!(c["encoding"], "json", "{c}");
                            assert_eq!(c["schemaEncoding"], "jsonschema", "{c}");
                            let schema: Value =
                                serde_json::from_str(c["schema"].as_str().expect("schema"))
                                    .expect("schema json");
                            let validator = jsonschema::validator_for(&schema).expect("schema");
                            seen.channels.insert(
                                id,
                                Channel {
                                    topic: c["topic"].as_str().expect("topic").into(),
                                    schema_name: c["schemaName"].as_str().expect("name").into(),
                                    validator,
                                },
                            );
                            let sub = u32::try_from(subs.len()).expect("few") + 1;
                            subs.insert(sub, id);
                            new.push(json!({ "id": sub, "channelId": id }));
                        }
                        let m = json!({ "op": "subscribe", "subscriptions": new });
                        ws.send(Message::text(m.to_string()))
                            .await
                            .expect("subscribe");
                    }
                    _ => {}
                }
            }
            Message::Binary(b) => {
                assert_eq!(b[0], 1, "messageData opcode");
                let sub = u32::from_le_bytes(b[1..5].try_into().expect("4 bytes"));
                let t_ns = u64::from_le_bytes(b[5..13].try_into().expect("8 bytes"));
                assert!(
                    t_ns > 1_600_000_000_000_000_000,
                    "a Unix time in ns: {t_ns}"
                );
                let ch = &seen.channels[&subs[&sub]];
                let v: Value = serde_json::from_slice(&b[13..]).expect("a json message");
                let errors: Vec<String> = ch
                    .validator
                    .iter_errors(&v)
                    .map(|e| e.to_string())
                    .collect();
                assert!(
                    errors.is_empty(),
                    "{} ({}): {errors:?} in {v}",
                    ch.topic,
                    ch.schema_name
                );
                *seen.valid.entry(ch.topic.clone()).or_default() += 1;
            }
            _ => {}
        }
    }
    seen
}

fn read_only_server_info(seen: &Seen) {
    let info = seen.server_info.as_ref().expect("serverInfo first");
    assert_eq!(info["capabilities"], json!([]), "read-only: {info}");
}

fn telemetry(t: &str) -> bool {
    topics::parse_blimp_topic(t).is_some_and(|(_, k)| k == topics::BLIMP_TELEMETRY)
}

fn camera_image(t: &str) -> bool {
    topics::parse_blimp_topic(t).is_some_and(|(_, k)| k == topics::BLIMP_CAMERA_IMAGE)
}

/// Makes the station log events through the API: on a live station every blimp is taken
/// into Manual (`manual_take`); on a replay a seek to the start makes every blimp join again
/// (`joined`).
async fn make_events(socket: &Path, replay: bool) {
    let c = station_common::connect(socket, "foxglove-test").await;
    if replay {
        let _ = c.call_raw("replay.seek", json!({ "t_ms": 0 })).await;
        return;
    }
    let s = c.snapshot().await.expect("snapshot");
    for b in &s.blimps {
        let _ = c.set_mode(b.label(), "auto").await;
        let _ = c.take_manual(b.label()).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_station_on_the_twin_serves_its_channels_to_foxglove() {
    let dir = tempfile::tempdir().expect("tempdir");
    let addr = free_addr();
    let socket = dir.path().join("station.sock");
    let _st = Proc::spawn(
        station_common::station(dir.path(), ["--sim", "2", "--no-record"])
            .arg("--foxglove")
            .arg(addr.to_string()),
        "mochi station --foxglove",
    );
    wait_socket(&socket, Duration::from_secs(30));
    let mut ws = connect(addr).await;
    let mut triggered = false;
    let seen = watch(&mut ws, Duration::from_secs(60), |s| {
        if !triggered && s.any(telemetry) {
            triggered = true;
            let socket = socket.clone();
            tokio::spawn(async move { make_events(&socket, false).await });
        }
        s.any(telemetry)
            && s.any(camera_image)
            && [
                topics::EVENTS,
                topics::SCENE,
                topics::TRANSFORMS,
                topics::SIM_SCENE,
                topics::FRAMES,
            ]
            .iter()
            .all(|t| s.valid.contains_key(*t))
    })
    .await;
    read_only_server_info(&seen);
    let names: HashSet<&str> = seen
        .channels
        .values()
        .map(|c| c.schema_name.as_str())
        .collect();
    for n in [
        topics::SCHEMA_LOG,
        topics::SCHEMA_SCENE_UPDATE,
        topics::SCHEMA_FRAME,
        topics::SCHEMA_RAW_IMAGE,
    ] {
        assert!(names.contains(n), "{n} advertised: {names:?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replaying_station_serves_the_recording_to_foxglove() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = dir.path().join("recs");
    let live = dir.path().join("live");
    std::fs::create_dir_all(&live).expect("dir");
    // A short twin flight, recorded and finished.
    let mut st = Proc::spawn(
        station_common::station(&live, ["--sim", "2", "--speed", "2"])
            .arg("--record-dir")
            .arg(&rec),
        "mochi station",
    );
    wait_socket(&live.join("station.sock"), Duration::from_secs(30));
    let c = station_common::connect(&live.join("station.sock"), "foxglove-test").await;
    for b in &c.snapshot().await.expect("snapshot").blimps {
        let _ = c.set_mode(b.label(), "auto").await;
    }
    let file = recording(&rec, Duration::from_secs(30));
    station_common::wait_flushes(&file, 4, Duration::from_secs(30));
    st.signal(Signal::SIGINT);
    st.wait_exit(Duration::from_secs(20), "the recording station");

    let addr = free_addr();
    let _replay = Proc::spawn(
        station_common::station(
            dir.path(),
            [
                std::ffi::OsString::from("--replay"),
                file.clone().into_os_string(),
            ],
        )
        .arg("--foxglove")
        .arg(addr.to_string()),
        "mochi station --replay --foxglove",
    );
    let socket = dir.path().join("station.sock");
    wait_socket(&socket, Duration::from_secs(30));
    let mut ws = connect(addr).await;
    let mut triggered = false;
    let seen = watch(&mut ws, Duration::from_secs(60), |s| {
        if !triggered && s.any(telemetry) {
            triggered = true;
            let socket = socket.clone();
            tokio::spawn(async move { make_events(&socket, true).await });
        }
        s.any(telemetry)
            && [
                topics::EVENTS,
                topics::SCENE,
                topics::TRANSFORMS,
                topics::SNAPSHOT,
            ]
            .iter()
            .all(|t| s.valid.contains_key(*t))
    })
    .await;
    read_only_server_info(&seen);
}
