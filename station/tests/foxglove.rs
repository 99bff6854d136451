#![allow(clippy::unwrap_used)]
//! The live Foxglove view never slows the recording: a client that subscribes to everything
//! and then stops reading fills its own queue, its messages are dropped and counted, and the
//! recording holds exactly the frames of the same run with no client. And the server is
//! read-only: a client's publish or service request gets a warning, nothing else.

use std::io::Write;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use mochi_proto::ids::Mac;
use mochi_record::{mcap, topics};
use mochi_station::config::{Member, Roster};
use mochi_station::foxglove::{FoxgloveServer, ServerOptions};
use mochi_station::link::{FrameDir, FrameVerdict, RawFrame};
use mochi_station::recorder::{InlineRecorder, Live, StartInfo};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;

const T0: u64 = 1_790_000_000_000_000_000;
const FRAMES: u64 = 40_000;

#[derive(Clone, Default)]
struct Shared(Arc<Mutex<Vec<u8>>>);
impl Write for Shared {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn info() -> StartInfo {
    let mut roster = Roster::empty(1);
    roster.members.push(Member {
        name: "b1".into(),
        mac: Mac([2, 0, 0, 0, 0, 1]),
        id: 1,
        channel: 1,
    });
    StartInfo {
        version: "test".into(),
        epoch: 1,
        links: vec!["test".into()],
        roster,
    }
}

/// Records `FRAMES` raw frames (1 ms apart) through the recorder's own code, feeding `live`
/// too; the number of `/mochi/frames` messages in the file.
fn record(live: Option<Live>) -> usize {
    let sink = Shared::default();
    let mut rec =
        InlineRecorder::with_live(Box::new(sink.clone()), Default::default(), info(), T0, live)
            .unwrap();
    for k in 0..FRAMES {
        let t = T0 + k * 1_000_000;
        rec.frame(
            t,
            RawFrame {
                link: 0,
                dir: FrameDir::Rx,
                mac: Mac([2, 0, 0, 0, 0, 1]),
                rssi: -50,
                verdict: FrameVerdict::Accepted,
                bytes: vec![(k % 251) as u8; 120],
            },
        );
        rec.tick(t);
    }
    let st = rec.finish();
    assert_eq!(st.state, "stopped", "{st:?}");
    let bytes = sink.0.lock().unwrap().clone();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == topics::FRAMES)
        .count()
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn connect(srv: &FoxgloveServer) -> Ws {
    let mut req = format!("ws://{}", srv.local_addr())
        .into_client_request()
        .unwrap();
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        HeaderValue::from_static("foxglove.sdk.v1"),
    );
    tokio_tungstenite::connect_async(req).await.unwrap().0
}

async fn next_json(ws: &mut Ws) -> Value {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        if let Message::Text(t) = m {
            return serde_json::from_str(t.as_str()).unwrap();
        }
    }
}

fn wait(what: &str, mut ok: impl FnMut() -> bool) {
    let t = Instant::now();
    while !ok() {
        assert!(t.elapsed() < Duration::from_secs(10), "{what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_client_drops_its_messages_and_the_recording_is_unaffected() {
    let alone = tokio::task::spawn_blocking(|| record(None)).await.unwrap();
    assert_eq!(alone as u64, FRAMES);

    let opts = ServerOptions {
        client_queue: 64,
        ..Default::default()
    };
    let srv = FoxgloveServer::start("127.0.0.1:0".parse().unwrap(), opts)
        .await
        .unwrap();
    let live = srv.live();
    // The recorder registers its channels first; the client then subscribes to all of them
    // and never reads again.
    let (tx, rx) = std::sync::mpsc::channel();
    let feed = {
        let live = live.clone();
        tokio::task::spawn_blocking(move || {
            let _ = rx.recv();
            record(Some(live))
        })
    };
    // No channel yet (the recorder starts once the client is subscribed).
    let mut ws = connect(&srv).await;
    let info = next_json(&mut ws).await;
    assert_eq!(info["op"], "serverInfo");
    assert_eq!(info["capabilities"], json!([]));
    let adv = next_json(&mut ws).await;
    assert_eq!(adv["op"], "advertise");
    // Subscribe to every channel id the recorder will use (registry ids are dense from 0).
    let subs: Vec<Value> = (0..32)
        .map(|i| json!({ "id": i + 1, "channelId": i }))
        .collect();
    ws.send(Message::text(
        json!({ "op": "subscribe", "subscriptions": subs }).to_string(),
    ))
    .await
    .unwrap();
    let l2 = live.clone();
    tokio::task::spawn_blocking(move || {
        wait("the subscription", || l2.0.status().subscriptions > 0)
    })
    .await
    .unwrap();
    tx.send(()).unwrap();
    let with_client = feed.await.unwrap();
    let st = live.0.status();
    assert_eq!(st.clients, 1, "{st:?}");
    assert!(
        st.dropped > 0,
        "the stalled client's drops are counted: {st:?}"
    );
    let diff = (with_client as f64 - alone as f64).abs() / alone as f64;
    assert!(
        diff <= 0.01,
        "{with_client} frames with a stalled client, {alone} without"
    );
    assert_eq!(with_client, alone);
    drop(ws);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn client_publishing_and_services_are_refused_with_a_warning() {
    let srv = FoxgloveServer::start("127.0.0.1:0".parse().unwrap(), Default::default())
        .await
        .unwrap();
    let mut ws = connect(&srv).await;
    assert_eq!(next_json(&mut ws).await["op"], "serverInfo");
    assert_eq!(next_json(&mut ws).await["op"], "advertise");
    for op in [
        json!({"op": "advertise", "channels": [{"id": 1, "topic": "/cmd", "encoding": "json", "schemaName": "x"}]}),
        json!({"op": "callService", "serviceId": 1}),
        json!({"op": "setParameters", "parameters": []}),
    ] {
        ws.send(Message::text(op.to_string())).await.unwrap();
        let st = next_json(&mut ws).await;
        assert_eq!(st["op"], "status", "{st}");
        assert_eq!(st["level"], 1, "a warning: {st}");
        assert!(
            st["message"].as_str().unwrap().contains("read-only"),
            "{st}"
        );
    }
    ws.send(Message::binary(vec![1u8, 0, 0, 0, 0, 1, 2]))
        .await
        .unwrap();
    let st = next_json(&mut ws).await;
    assert!(
        st["message"].as_str().unwrap().contains("read-only"),
        "{st}"
    );
    // Positive control: subscribe is understood (no warning), a known op.
    ws.send(Message::text(
        json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 0}]}).to_string(),
    ))
    .await
    .unwrap();
    let l = srv.live();
    tokio::task::spawn_blocking(move || wait("subscribed", || l.0.status().subscriptions == 1))
        .await
        .unwrap();
}

/// Every `(topic, field path)` a layout's Plot panels plot, and the topics of its other panels.
fn layout_refs(layout: &Value) -> (Vec<(String, String)>, Vec<String>) {
    let mut plots = Vec::new();
    let mut others = Vec::new();
    for (id, cfg) in layout["configById"].as_object().unwrap() {
        if id.starts_with("Plot!") {
            for p in cfg["paths"].as_array().unwrap() {
                let (topic, field) = p["value"].as_str().unwrap().split_once('.').unwrap();
                plots.push((topic.to_string(), field.to_string()));
            }
        } else if id.starts_with("3D!") {
            others.extend(cfg["topics"].as_object().unwrap().keys().cloned());
        } else if id.starts_with("RosOut!") {
            others.push(cfg["topicToRender"].as_str().unwrap().into());
        } else if id.starts_with("Image!") {
            others.push(cfg["imageMode"]["imageTopic"].as_str().unwrap().into());
        }
    }
    (plots, others)
}

#[test]
fn the_shipped_layout_plots_fields_the_recording_has() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/foxglove/mochi-layout.json"
    ))
    .unwrap();
    let layout: Value = serde_json::from_str(&text).unwrap();
    let (plots, others) = layout_refs(&layout);
    assert!(plots.len() >= 4, "{plots:?}");
    for (topic, field) in &plots {
        let (_, kind) = topics::parse_blimp_topic(topic).unwrap();
        let schema: Value = serde_json::from_str(
            &mochi_station::recorder::schema_text(topics::blimp_schema(kind).unwrap()).unwrap(),
        )
        .unwrap();
        let name = field.split('[').next().unwrap();
        assert!(
            schema["properties"].get(name).is_some(),
            "{topic}.{field}: no {name} in {schema}"
        );
    }
    for want in [topics::SCENE, topics::TRANSFORMS, topics::EVENTS] {
        assert!(others.iter().any(|t| t == want), "{want} in {others:?}");
    }
    for t in &others {
        let known = [
            topics::SCENE,
            topics::TRANSFORMS,
            topics::EVENTS,
            topics::SIM_SCENE,
        ]
        .contains(&t.as_str())
            || topics::parse_blimp_topic(t).is_some_and(|(_, k)| k == topics::BLIMP_CAMERA_IMAGE);
        assert!(known, "{t} is not a topic of the recording");
    }
    // The layout's own negative control: a made-up field is caught.
    let (_, kind) = ("", topics::BLIMP_TELEMETRY);
    let schema: Value = serde_json::from_str(
        &mochi_station::recorder::schema_text(topics::blimp_schema(kind).unwrap()).unwrap(),
    )
    .unwrap();
    assert!(schema["properties"].get("altitude").is_none());
}
