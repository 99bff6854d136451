#![allow(clippy::unwrap_used)]
//! The station end to end in-process: native driver ↔ fake dongle (real serial framing and
//! sealed radio frames over a duplex) ↔ fake blimps, and clients on the real Unix socket.

mod common;

use std::os::unix::fs::PermissionsExt;
use std::path::PathBuf;
use std::time::Duration;

use mochi_api::methods::{ManualInputParams, ParamPushParams};
use mochi_api::{Client, codes};
use mochi_proto::auth::Key;
use mochi_station::fake::{FakeOptions, FakeSwarm};
use mochi_station::native::NativeOptions;
use mochi_station::{Station, StationOptions, server};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::UnixStream;

fn key() -> Key {
    Key::new([7; 32])
}

struct Rig {
    _dir: tempfile::TempDir,
    socket: PathBuf,
    swarm: FakeSwarm,
    station: Option<Station>,
    server: tokio::task::JoinHandle<()>,
}

impl Drop for Rig {
    fn drop(&mut self) {
        self.server.abort();
        if let Some(s) = self.station.take() {
            s.shutdown();
        }
    }
}

async fn rig(n: u8, fopts: FakeOptions) -> Rig {
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("run").join("station.sock");
    let opts = NativeOptions {
        backoff_min: Duration::from_millis(20),
        backoff_max: Duration::from_millis(200),
        ..Default::default()
    };
    let (link, swarm) = common::fake_link(n, &key(), 5, fopts, opts);
    let station = Station::spawn(
        StationOptions::new(common::roster(n, common::short_name), 5),
        Box::new(link),
    );
    let listener = mochi_station::socket::bind(&socket).await.unwrap();
    let server = server::serve(station.handle.clone(), listener, socket.clone());
    Rig {
        _dir: dir,
        socket,
        swarm,
        station: Some(station),
        server,
    }
}

async fn client(r: &Rig, name: &str) -> Client {
    let (c, _n) = Client::connect(&r.socket).await.unwrap();
    c.hello(name).await.unwrap();
    c
}

async fn wait_for<F: FnMut(&mochi_api::SwarmSnapshot) -> bool>(
    c: &Client,
    mut f: F,
) -> mochi_api::SwarmSnapshot {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    loop {
        let s = c.snapshot().await.unwrap();
        if f(&s) {
            return s;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "condition not met: {s:#?}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test]
async fn blimps_come_up_and_the_socket_is_private() {
    let r = rig(4, FakeOptions::default()).await;
    let mode = std::fs::metadata(&r.socket).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
    let dirmode = std::fs::metadata(r.socket.parent().unwrap())
        .unwrap()
        .permissions()
        .mode()
        & 0o777;
    assert_eq!(dirmode, 0o700);
    let c = client(&r, "t").await;
    let s = wait_for(&c, |s| {
        s.blimps.len() == 4
            && s.blimps
                .iter()
                .all(|b| b.online && b.telemetry.is_some() && b.mode.is_some())
    })
    .await;
    assert_eq!(s.links[0].state, "up");
    assert!(s.links[0].capabilities.authenticated);
    assert_eq!(s.blimps[0].name.as_deref(), Some("b1"));
    assert_eq!(s.drops.auth_failed, 0);
    let info = c.info().await.unwrap();
    assert_eq!(info.epoch, 5);
    assert_eq!(info.client, "t");
}

async fn raw_line(stream: &mut BufReader<UnixStream>, line: &str) -> serde_json::Value {
    stream.get_mut().write_all(line.as_bytes()).await.unwrap();
    stream.get_mut().write_all(b"\n").await.unwrap();
    let mut buf = String::new();
    stream.read_line(&mut buf).await.unwrap();
    serde_json::from_str(&buf).unwrap()
}

#[tokio::test]
async fn protocol_errors_get_spec_codes_and_the_connection_stays_up() {
    let r = rig(2, FakeOptions::default()).await;
    let mut s = BufReader::new(UnixStream::connect(&r.socket).await.unwrap());
    let v = raw_line(&mut s, "{not json").await;
    assert_eq!(v["error"]["code"], codes::PARSE_ERROR);
    assert_eq!(v["id"], serde_json::Value::Null);
    let v = raw_line(&mut s, r#"{"jsonrpc":"2.0","id":1,"method":"no.such"}"#).await;
    assert_eq!(v["error"]["code"], codes::METHOD_NOT_FOUND);
    assert_eq!(v["id"], 1);
    let v = raw_line(
        &mut s,
        r#"{"jsonrpc":"2.0","id":2,"method":"blimp.stop","params":{"blimp":7}}"#,
    )
    .await;
    assert_eq!(v["error"]["code"], codes::INVALID_PARAMS);
    let v = raw_line(&mut s, r#"{"jsonrpc":"2.0","id":3,"params":{}}"#).await;
    assert_eq!(v["error"]["code"], codes::INVALID_REQUEST);
    let v = raw_line(&mut s, r#"{"jsonrpc":"2.0","id":4,"method":"param.set","params":{"blimps":["all"],"values":{"kpz":99.0}}}"#).await;
    assert_eq!(v["error"]["code"], codes::BAD_PROFILE);
    // Still alive.
    let v = raw_line(&mut s, r#"{"jsonrpc":"2.0","id":5,"method":"roster.list"}"#).await;
    assert_eq!(v["result"].as_array().unwrap().len(), 2);
}

#[tokio::test]
async fn an_oversized_line_is_refused_without_harming_other_clients() {
    let r = rig(2, FakeOptions::default()).await;
    let other = client(&r, "other").await;
    let sub = other.subscribe(20.0, false).await.unwrap();
    assert!(sub > 0);
    let mut s = BufReader::new(UnixStream::connect(&r.socket).await.unwrap());
    let big = format!(
        r#"{{"jsonrpc":"2.0","id":1,"method":"x","params":"{}"}}"#,
        "a".repeat(3 << 20)
    );
    let v = raw_line(&mut s, &big).await;
    assert_eq!(v["error"]["code"], codes::INVALID_REQUEST);
    assert!(v["error"]["message"].as_str().unwrap().contains("longer"));
    let v = raw_line(
        &mut s,
        r#"{"jsonrpc":"2.0","id":2,"method":"station.info"}"#,
    )
    .await;
    assert_eq!(v["id"], 2);
    assert!(v["result"]["version"].is_string());
    other.snapshot().await.unwrap();
}

#[tokio::test]
async fn subscriptions_deliver_snapshots_at_the_rate_and_events() {
    let r = rig(3, FakeOptions::default()).await;
    let (c, mut notes) = Client::connect(&r.socket).await.unwrap();
    // Every blimp joined first (its first heartbeat, which gives it a mode, is its join), so
    // that a reboot is one... (`swarm.events` since 0 would not show joins stamped at 0 ms.)
    wait_for(&c, |s| s.blimps.iter().all(|b| b.mode.is_some())).await;
    c.subscribe(10.0, true).await.unwrap();
    // ... and an event that surely comes after the subscription: blimp 1 reboots.
    r.swarm.with(1, |b| b.reboot());
    let start = tokio::time::Instant::now();
    let mut snaps = 0;
    let mut joined = 0;
    let mut rebooted = 0;
    while start.elapsed() < Duration::from_millis(1500) {
        match tokio::time::timeout(Duration::from_millis(200), notes.recv()).await {
            Ok(Some(n)) if n.method == "swarm.snapshot" => snaps += 1,
            Ok(Some(n)) if n.method == "swarm.event" => match n.params["event"]["kind"].as_str() {
                Some("joined") => joined += 1,
                Some("rebooted") => rebooted += 1,
                _ => {}
            },
            _ => {}
        }
    }
    assert!(
        (10..=20).contains(&snaps),
        "{snaps} snapshots in 1.5 s at 10 Hz"
    );
    assert_eq!(
        rebooted, 1,
        "the reboot after the subscription is delivered"
    );
    assert_eq!(
        joined, 0,
        "events from before the subscription are not sent again"
    );
}

#[tokio::test]
async fn manual_over_the_socket_one_holder_and_the_lease_stops_with_the_client() {
    let r = rig(3, FakeOptions::default()).await;
    let a = client(&r, "console-A").await;
    wait_for(&a, |s| s.blimps.iter().all(|b| b.online)).await;
    let res = a.take_manual("b2").await.unwrap();
    assert!(res.confirmed);
    let b = client(&r, "script-B").await;
    match b.take_manual("b2").await {
        Err(mochi_api::ClientError::Rpc(e)) => {
            assert_eq!(e.code, codes::LEASE_HELD);
            assert_eq!(e.data.unwrap()["holder"], "console-A");
        }
        other => panic!("{other:?}"),
    }
    a.manual_input(&ManualInputParams {
        blimp: "b2".into(),
        height: 4.0,
        yaw: 1.0,
        forward: 0.3,
        aux: 0.0,
    })
    .await
    .unwrap();
    let before = r.swarm.with(2, |f| f.controls).unwrap();
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let after = r.swarm.with(2, |f| f.controls).unwrap();
    assert!(after - before >= 20, "{} renewals in 1 s", after - before);
    assert_eq!(
        r.swarm
            .with(2, |f| f.last_control.unwrap().manual.height_sp)
            .unwrap(),
        4.0
    );
    let s = wait_for(&b, |s| {
        s.blimps[1]
            .telemetry
            .as_ref()
            .is_some_and(|t| t.height == 4.0)
    })
    .await;
    assert_eq!(s.blimps[1].lease.as_ref().unwrap().holder, "console-A");
    assert!(s.blimps[1].lease.as_ref().unwrap().confirmed);
    drop(a);
    wait_for(&b, |s| s.blimps[1].lease.is_none()).await;
    let at = r.swarm.with(2, |f| f.controls).unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(
        r.swarm.with(2, |f| f.controls).unwrap() - at <= 1,
        "renewals continue after the holder left"
    );
}

#[tokio::test]
async fn a_push_commits_everywhere_and_a_bad_profile_sends_nothing() {
    let r = rig(4, FakeOptions::default()).await;
    let c = client(&r, "t").await;
    wait_for(&c, |s| s.blimps.iter().all(|b| b.online)).await;
    let bad = ParamPushParams {
        blimps: vec!["all".into()],
        profile: "kpz = 1.5\nkdz = \"x\"\n".into(),
        path: Some("p.toml".into()),
        commit: true,
    };
    match c.param_push(&bad).await {
        Err(mochi_api::ClientError::Rpc(e)) => {
            assert_eq!(e.code, codes::BAD_PROFILE);
            assert!(e.message.contains("p.toml:2"), "{}", e.message);
        }
        other => panic!("{other:?}"),
    }
    let kpz = mochi_params::ids::KPZ;
    assert!(
        r.swarm
            .blimps
            .lock()
            .unwrap()
            .iter()
            .all(|b| b.active.f32(kpz) != 1.5),
        "nothing was sent"
    );
    r.swarm.with(4, |f| f.flying = true);
    let good = ParamPushParams {
        blimps: vec!["all".into()],
        profile: "kpz = 1.5\n".into(),
        path: Some("p.toml".into()),
        commit: true,
    };
    let rep = c.param_push(&good).await.unwrap();
    assert_eq!(rep.results.len(), 4);
    for (k, res) in rep.results.iter().enumerate() {
        let want = if k == 3 {
            mochi_api::Outcome::NotCommitted
        } else {
            mochi_api::Outcome::Committed
        };
        assert_eq!(res.outcome, want, "{res:?}");
    }
    assert!(
        r.swarm.blimps.lock().unwrap()[..3]
            .iter()
            .all(|b| b.stored.f32(kpz) == 1.5)
    );
    let got = c
        .call::<mochi_api::methods::ParamGet>(&mochi_api::methods::ParamGetParams {
            blimps: vec!["b4".into()],
            names: Some(vec!["kpz".into()]),
        })
        .await
        .unwrap();
    assert_eq!(got[0].entries[0].active, Some(serde_json::json!(1.5)));
    assert_eq!(got[0].entries[0].stored, Some(serde_json::json!(0.9)));
}

#[tokio::test]
async fn estop_over_the_socket_reports_each_blimp() {
    let r = rig(3, FakeOptions::default()).await;
    let c = client(&r, "t").await;
    wait_for(&c, |s| s.blimps.iter().all(|b| b.online)).await;
    r.swarm.with(3, |f| f.dead = true);
    let rep = c.estop_all().await.unwrap();
    assert_eq!(rep.confirmed, vec!["b1", "b2"]);
    assert_eq!(rep.unreachable, vec!["b3"]);
    let s = c.snapshot().await.unwrap();
    assert!(s.estop_latched);
    c.estop_release().await.unwrap();
}

#[tokio::test]
async fn unplugs_reconnect_and_keep_state() {
    let r = rig(3, FakeOptions::default()).await;
    let c = client(&r, "t").await;
    wait_for(&c, |s| s.blimps.iter().all(|b| b.online)).await;
    let take = c.take_manual("b1").await.unwrap();
    assert!(take.confirmed);
    for k in 0..3u32 {
        r.swarm.unplug().await;
        wait_for(&c, |s| {
            s.links[0].connects >= k + 2 && s.links[0].state == "up"
        })
        .await;
    }
    let s = wait_for(&c, |s| s.blimps.iter().all(|b| b.online)).await;
    assert_eq!(s.blimps.len(), 3);
    assert_eq!(
        s.blimps[0].lease.as_ref().unwrap().holder,
        "t",
        "the lease survives the unplug"
    );
    let before = r.swarm.with(1, |f| f.controls).unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(
        r.swarm.with(1, |f| f.controls).unwrap() > before + 3,
        "lease renewals resume"
    );
    let ev: Vec<mochi_api::Event> = c
        .call::<mochi_api::methods::Events>(&mochi_api::methods::EventsParams { since_ms: 0 })
        .await
        .unwrap();
    assert!(ev.iter().filter(|e| e.kind == "link_down").count() >= 3);
}

#[tokio::test]
async fn a_dongle_of_another_major_version_is_a_typed_error() {
    let r = rig(
        2,
        FakeOptions {
            proto_major: 9,
            ..Default::default()
        },
    )
    .await;
    let c = client(&r, "t").await;
    let s = wait_for(&c, |s| s.links[0].state == "incompatible").await;
    let e = s.links[0].error.as_deref().unwrap();
    assert!(e.contains("protocol version 9"), "{e}");
    assert!(s.blimps.iter().all(|b| !b.online));
    match c.set_mode("b1", "auto").await {
        Err(mochi_api::ClientError::Rpc(e)) => assert_eq!(e.code, codes::LINK_DOWN),
        other => panic!("{other:?}"),
    }
}
