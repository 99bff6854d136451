#![allow(clippy::unwrap_used)]
//! The recorder end to end in-process: a station on the fake swarm (native driver ↔ fake
//! dongle, sealed frames over a duplex) records a run; the file is read back with the mcap
//! crate: documented channels and schemas, frames bit-exact, every JSON message valid
//! against the schema its channel embeds (Foxglove's official files verbatim for foxglove.*),
//! no key; and a full disk stops the recording with an event while commands go on.

mod common;

use std::collections::{BTreeSet, HashMap};
use std::io::Write;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mochi_proto::auth::Key;
use mochi_proto::radio::Mode;
use mochi_record::{FrameDir, FrameRecord, FrameVerdict, schemas, topics};
use mochi_station::fake::FakeOptions;
use mochi_station::native::NativeOptions;
use mochi_station::recorder::RecordConfig;
use mochi_station::swarm::Command;
use mochi_station::{Station, StationOptions};
use serde_json::Value;

/// A key whose bytes are easy to grep for and unlikely by chance.
const KEY: [u8; 32] = [
    0x4b, 0x9e, 0x21, 0xd3, 0x77, 0x08, 0xc5, 0x6a, 0xf1, 0x3c, 0x90, 0x2e, 0xb7, 0x54, 0x1d, 0xe8,
    0x63, 0xaa, 0x0f, 0x85, 0x39, 0xdc, 0x12, 0x7b, 0xc0, 0x4e, 0x96, 0x2b, 0xf7, 0x58, 0x01, 0xbd,
];

fn station(n: u8, record: RecordConfig) -> (Station, mochi_station::fake::FakeSwarm) {
    let opts = NativeOptions {
        backoff_min: Duration::from_millis(20),
        tap_frames: true,
        ..Default::default()
    };
    let (link, swarm) = common::fake_link(n, &Key::new(KEY), 5, FakeOptions::default(), opts);
    let mut so = StationOptions::new(common::roster(n, common::short_name), 5);
    so.record = Some(record);
    (Station::spawn(so, Box::new(link)), swarm)
}

async fn snapshot(s: &Station) -> mochi_api::SwarmSnapshot {
    let v = s.handle.request(0, Command::Snapshot).await.unwrap();
    serde_json::from_value(v).unwrap()
}

async fn wait_online(s: &Station, n: usize) {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    loop {
        let snap = snapshot(s).await;
        if snap.blimps.len() == n
            && snap
                .blimps
                .iter()
                .all(|b| b.online && b.telemetry.is_some())
        {
            return;
        }
        assert!(tokio::time::Instant::now() < deadline, "{snap:#?}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

fn contains(hay: &[u8], needle: &[u8]) -> bool {
    hay.windows(needle.len()).any(|w| w == needle)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_records_every_documented_channel_and_never_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = RecordConfig::in_dir(dir.path().join("recs"));
    cfg.snapshot_every = Duration::from_millis(100);
    let (s, _swarm) = station(3, cfg);
    let rec = s.handle.recorder.clone().unwrap();
    assert_eq!(rec.status().state, "recording");
    wait_online(&s, 3).await;
    let client = s.handle.register(tokio::sync::mpsc::channel(4).0).await;
    s.handle
        .request(
            client,
            Command::Hello {
                name: "tester".into(),
            },
        )
        .await
        .unwrap();
    s.handle
        .request(
            client,
            Command::SetMode {
                blimp: "b2".into(),
                mode: Mode::Auto,
            },
        )
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(1200)).await;
    let live = rec.status();
    assert!(live.messages > 0 && live.bytes > 0, "{live:?}");
    let shown = snapshot(&s)
        .await
        .recording
        .expect("the snapshot shows the recording");
    assert_eq!(shown.state, "recording");
    assert_eq!(shown.path, live.path);
    let st = s.finish().await.unwrap();
    assert_eq!(st.state, "stopped", "{st:?}");
    assert_eq!(st.dropped, 0);
    let path = std::path::PathBuf::from(&st.path);
    let name = path.file_name().unwrap().to_str().unwrap().to_string();
    assert!(
        name.starts_with("mochi-") && name.ends_with(".mcap") && name.len() == 26,
        "{name}"
    );
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len() as u64, st.bytes);
    assert!(!contains(&bytes, &KEY[..16]), "the key is in the recording");

    // The summary: channels with their documented encodings and schemas.
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    assert_eq!(summary.stats.as_ref().unwrap().message_count, st.messages);
    let chans: HashMap<String, Arc<mcap::Channel>> = summary
        .channels
        .values()
        .map(|c| (c.topic.clone(), c.clone()))
        .collect();
    for t in topics::STATION_TOPICS {
        assert!(chans.contains_key(t), "missing {t}: {:?}", chans.keys());
    }
    let expect_schema = [
        (topics::FRAMES.to_string(), topics::SCHEMA_FRAME),
        (topics::SCENE.to_string(), topics::SCHEMA_SCENE_UPDATE),
        (
            topics::TRANSFORMS.to_string(),
            topics::SCHEMA_FRAME_TRANSFORM,
        ),
        (topics::LINK.to_string(), topics::SCHEMA_LINK_EVENT),
        (topics::COMMANDS.to_string(), topics::SCHEMA_COMMAND),
        (topics::EVENTS.to_string(), topics::SCHEMA_LOG),
        (topics::SNAPSHOT.to_string(), topics::SCHEMA_SNAPSHOT),
        (
            topics::blimp_topic("b1", "telemetry"),
            topics::SCHEMA_TELEMETRY,
        ),
        (
            topics::blimp_topic("b1", "heartbeat"),
            topics::SCHEMA_HEARTBEAT,
        ),
        (topics::blimp_topic("b3", "link"), topics::SCHEMA_BLIMP_LINK),
    ];
    for (t, schema) in &expect_schema {
        let c = chans.get(t).unwrap_or_else(|| panic!("missing {t}"));
        assert_eq!(c.message_encoding, "json");
        let sc = c.schema.as_ref().unwrap();
        assert_eq!(&sc.name, schema);
        assert_eq!(sc.encoding, "jsonschema");
    }
    let meta: BTreeSet<String> = summary
        .metadata_indexes
        .iter()
        .map(|m| m.name.clone())
        .collect();
    assert!(
        meta.contains("station") && meta.contains("roster"),
        "{meta:?}"
    );

    // Every message: frames decode and are bit-exact sealed frames; JSON matches its schema.
    let mut rx_ok = 0;
    let mut tx_sent = 0;
    let mut tele = 0;
    let mut cmds = Vec::new();
    let mut last_t = HashMap::new();
    let mut validators: HashMap<String, jsonschema::Validator> = HashMap::new();
    let mut valid: HashMap<String, usize> = HashMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert!(
            m.log_time > 1_600_000_000_000_000_000,
            "log_time is Unix ns"
        );
        let prev = last_t.insert(m.channel.topic.clone(), m.log_time);
        assert!(prev.is_none_or(|p| p <= m.log_time), "time goes back");
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        let sc = m.channel.schema.as_ref().unwrap();
        if sc.name.starts_with("foxglove.") {
            assert_eq!(
                Some(std::str::from_utf8(&sc.data).unwrap()),
                schemas::foxglove(&sc.name),
                "{} embeds the official schema verbatim",
                sc.name
            );
        }
        let validator = validators.entry(sc.name.clone()).or_insert_with(|| {
            let schema: Value = serde_json::from_slice(&sc.data).unwrap();
            jsonschema::validator_for(&schema).unwrap()
        });
        let errors: Vec<String> = validator.iter_errors(&v).map(|e| e.to_string()).collect();
        assert!(
            errors.is_empty(),
            "{} ({}): {errors:?} in {v}",
            m.channel.topic,
            sc.name
        );
        *valid.entry(sc.name.clone()).or_insert(0usize) += 1;
        if m.channel.topic == topics::FRAMES {
            let f = FrameRecord::decode(&m.data).unwrap();
            let h = mochi_proto::auth::peek_header(&f.payload).unwrap();
            assert_eq!(m.sequence, u32::from(h.seq));
            match (f.dir, f.verdict) {
                (FrameDir::Rx, FrameVerdict::Accepted) => {
                    rx_ok += 1;
                    let mut w = mochi_proto::auth::ReplayWindow::default();
                    mochi_proto::auth::open_checked(&Key::new(KEY), &f.payload, &mut w)
                        .expect("an accepted frame opens with the key: bit-exact");
                }
                (FrameDir::Tx, FrameVerdict::Sent) => tx_sent += 1,
                other => panic!("unexpected frame {other:?}"),
            }
            continue;
        }
        if m.channel.topic.ends_with("/telemetry") {
            tele += 1;
            assert!(v["height"].is_number());
        }
        if m.channel.topic == topics::COMMANDS {
            cmds.push(v);
        }
    }
    for name in [
        topics::SCHEMA_FRAME,
        topics::SCHEMA_LINK_EVENT,
        topics::SCHEMA_LOG,
        topics::SCHEMA_SNAPSHOT,
        topics::SCHEMA_TELEMETRY,
        topics::SCHEMA_HEARTBEAT,
        topics::SCHEMA_BLIMP_LINK,
        topics::SCHEMA_SCENE_UPDATE,
        topics::SCHEMA_FRAME_TRANSFORM,
    ] {
        assert!(
            valid.get(name).is_some_and(|n| *n > 0),
            "no valid {name}: {valid:?}"
        );
    }
    assert!(rx_ok > 20, "{rx_ok}");
    assert!(tx_sent > 0, "{tx_sent}");
    assert!(tele > 10, "{tele}");
    // The command audit is taken at the API edge (station/src/server.rs): commands handed to
    // the station's handle directly, as here, are not audited.
    assert!(cmds.is_empty(), "{cmds:?}");
}

/// A disk that fills up after `limit` bytes.
struct FullDisk {
    written: Arc<Mutex<usize>>,
    limit: usize,
}

impl Write for FullDisk {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut w = self.written.lock().unwrap();
        if *w + buf.len() > self.limit {
            return Err(std::io::Error::new(
                std::io::ErrorKind::StorageFull,
                "No space left on device",
            ));
        }
        *w += buf.len();
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_stops_recording_with_an_error_event_and_flying_goes_on() {
    let written = Arc::new(Mutex::new(0));
    let disk = FullDisk {
        written: written.clone(),
        limit: 30_000,
    };
    let mut cfg = RecordConfig::to_sink("full.mcap", Box::new(disk));
    cfg.writer.flush_every_ns = 100_000_000;
    cfg.snapshot_every = Duration::from_millis(100);
    let (s, _swarm) = station(4, cfg);
    let rec = s.handle.recorder.clone().unwrap();
    wait_online(&s, 4).await;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(20);
    while rec.status().state != "error" {
        assert!(tokio::time::Instant::now() < deadline, "{:?}", rec.status());
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let st = rec.status();
    assert!(
        st.error.as_deref().unwrap().contains("No space left"),
        "{st:?}"
    );
    assert!(*written.lock().unwrap() <= 30_000);
    // The station logs it as an error event (within a snapshot period).
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    loop {
        let ev = s
            .handle
            .request(0, Command::Events { since_ms: 0 })
            .await
            .unwrap();
        let ev: Vec<mochi_api::Event> = serde_json::from_value(ev).unwrap();
        if let Some(e) = ev.iter().find(|e| e.kind == "recording_error") {
            assert_eq!(e.level, "error");
            assert!(e.message.contains("flying goes on"), "{}", e.message);
            break;
        }
        assert!(tokio::time::Instant::now() < deadline, "{ev:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // Commands still work and the swarm is still live.
    s.handle
        .request(
            1,
            Command::SetMode {
                blimp: "b1".into(),
                mode: Mode::Auto,
            },
        )
        .await
        .unwrap();
    let before = snapshot(&s).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let after = snapshot(&s).await;
    let rx = |s: &mochi_api::SwarmSnapshot| s.blimps.iter().map(|b| b.link.rx_frames).sum::<u64>();
    assert!(rx(&after) > rx(&before), "telemetry still flows");
    // The published snapshot shows the error.
    let mut watch = s.handle.watch();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    loop {
        let snap = watch.seen();
        if let Some(r) = &snap.recording
            && r.state == "error"
        {
            assert_eq!(r.path, "full.mcap");
            break;
        }
        assert!(tokio::time::Instant::now() < deadline);
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    // Nothing more reaches the disk, and finishing does not hang.
    let w = *written.lock().unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(*written.lock().unwrap(), w);
    let fin = s.finish().await.unwrap();
    assert_eq!(fin.state, "error");
}
