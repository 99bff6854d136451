#![allow(clippy::unwrap_used)]
//! The API edge under misbehaving clients, on the real Unix socket against the native driver
//! and fake blimps: a client that pipelines and never reads is held back and cut off while
//! others are served; ids, field presence and method names as `docs/api.md` says.

mod common;

use std::path::PathBuf;
use std::time::Duration;

use mochi_api::Client;
use mochi_proto::auth::Key;
use mochi_station::fake::{FakeOptions, FakeSwarm};
use mochi_station::native::NativeOptions;
use mochi_station::server::{self, Limits};
use mochi_station::{Station, StationOptions};
use serde_json::Value;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::UnixStream;

struct Rig {
    _dir: tempfile::TempDir,
    socket: PathBuf,
    _swarm: FakeSwarm,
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

/// `fakes` fake blimps, `in_roster` of them in the roster, served with `limits`.
async fn rig(fakes: u8, in_roster: u8, limits: Limits) -> Rig {
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("station.sock");
    let key = Key::new([7; 32]);
    let (link, swarm) = common::fake_link(
        fakes,
        &key,
        5,
        FakeOptions::default(),
        NativeOptions::default(),
    );
    let station = Station::spawn(
        StationOptions::new(common::roster(in_roster, common::short_name), 5),
        Box::new(link),
    );
    let listener = mochi_station::socket::bind(&socket).await.unwrap();
    let server = server::serve_with(station.handle.clone(), listener, socket.clone(), limits);
    Rig {
        _dir: dir,
        socket,
        _swarm: swarm,
        station: Some(station),
        server,
    }
}

async fn wait_online(c: &Client, n: usize) {
    for _ in 0..500 {
        let s = c.snapshot().await.unwrap();
        if s.blimps.iter().filter(|b| b.online).count() >= n {
            return;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("{n} blimps did not come online");
}

const SNAPSHOT: &[u8] = b"{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"swarm.snapshot\"}\n";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_pipelines_and_never_reads_is_cut_off_while_others_are_served() {
    let limits = Limits {
        stall: Duration::from_secs(3),
        ..Limits::default()
    };
    let r = rig(8, 8, limits).await;
    let (probe, _n) = Client::connect(&r.socket).await.unwrap();
    wait_online(&probe, 8).await;
    // 20,000 snapshot requests, written as fast as the socket takes them; nothing is read.
    let flooder = UnixStream::connect(&r.socket).await.unwrap();
    let (_rd, mut wr) = flooder.into_split();
    let flood = tokio::spawn(async move {
        for k in 0..20_000 {
            if let Err(e) = wr.write_all(SNAPSHOT).await {
                return Err((k, e));
            }
        }
        Ok(())
    });
    tokio::time::sleep(Duration::from_millis(500)).await;
    // Another client is answered while the flooder is connected and still writing.
    let s = tokio::time::timeout(Duration::from_secs(2), probe.snapshot())
        .await
        .expect("a snapshot answered beside the flooder")
        .unwrap();
    assert_eq!(s.blimps.len(), 8);
    assert!(
        !flood.is_finished(),
        "the flooder's 20,000 requests were all taken without it reading"
    );
    // The flooder, which never reads, is disconnected: its writes fail.
    let res = tokio::time::timeout(Duration::from_secs(30), flood)
        .await
        .expect("the non-reading client was not cut off")
        .unwrap();
    let (k, _) = res.expect_err("the connection of a client that never reads was closed");
    assert!(k < 20_000);
    // The station still serves.
    let s = probe.snapshot().await.unwrap();
    assert_eq!(s.blimps.len(), 8);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_pipelines_and_reads_gets_every_answer() {
    let limits = Limits {
        stall: Duration::from_secs(3),
        ..Limits::default()
    };
    let r = rig(4, 4, limits).await;
    let s = UnixStream::connect(&r.socket).await.unwrap();
    let (rd, mut wr) = s.into_split();
    const N: usize = 2_000;
    let writer = tokio::spawn(async move {
        for k in 0..N {
            let line =
                format!("{{\"jsonrpc\":\"2.0\",\"id\":{k},\"method\":\"swarm.snapshot\"}}\n");
            wr.write_all(line.as_bytes()).await.unwrap();
        }
        wr
    });
    let mut lines = BufReader::new(rd).lines();
    let mut seen = vec![false; N];
    for _ in 0..N {
        let l = tokio::time::timeout(Duration::from_secs(20), lines.next_line())
            .await
            .expect("answers keep coming")
            .unwrap()
            .expect("the connection stays open");
        let v: Value = serde_json::from_str(&l).unwrap();
        assert!(v["result"]["blimps"].is_array(), "{l}");
        seen[v["id"].as_u64().unwrap() as usize] = true;
    }
    assert!(seen.iter().all(|&s| s));
    let _wr = writer.await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_operator_is_answered_while_a_pipelining_client_has_its_window_full() {
    let r = rig(4, 4, Limits::default()).await;
    let (op, _n) = Client::connect(&r.socket).await.unwrap();
    wait_online(&op, 4).await;
    // A client pipelines N snapshot requests and reads the answers as they come.
    const N: u64 = 20_000;
    let s = UnixStream::connect(&r.socket).await.unwrap();
    let (rd, mut wr) = s.into_split();
    let writer = tokio::spawn(async move {
        for k in 0..N {
            let line =
                format!("{{\"jsonrpc\":\"2.0\",\"id\":{k},\"method\":\"swarm.snapshot\"}}\n");
            if wr.write_all(line.as_bytes()).await.is_err() {
                return;
            }
        }
    });
    let answered = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let (first_tx, first) = tokio::sync::oneshot::channel();
    let a2 = answered.clone();
    let reader = tokio::spawn(async move {
        let mut lines = BufReader::new(rd).lines();
        let mut first_tx = Some(first_tx);
        while let Ok(Some(_)) = lines.next_line().await {
            a2.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            if let Some(t) = first_tx.take() {
                let _ = t.send(());
            }
        }
    });
    first.await.unwrap();
    // While more than a full window of its requests is unanswered, the operator's Manual and
    // e-stop are carried out and answered: they do not wait behind the queue.
    let left = |what: &str| {
        let got = answered.load(std::sync::atomic::Ordering::Relaxed);
        println!("{what}: answered after {got} of the other client's {N} requests");
        assert!(
            got + (server::MAX_IN_FLIGHT as u64) < N,
            "{what} was answered after {got} of the other client's {N} requests"
        );
    };
    let taken = op.take_manual("b1").await.unwrap();
    left("manual.take");
    assert!(taken.confirmed, "{taken:?}");
    let e = op.estop_all().await.unwrap();
    left("estop.all");
    assert_eq!(e.confirmed.len(), 4, "{e:?}");
    writer.abort();
    reader.abort();
    let released = op.estop_release().await.unwrap();
    assert!(released.iter().all(|c| c.confirmed), "{released:?}");
}

async fn exchange(stream: &mut BufReader<UnixStream>, line: &str) -> String {
    stream.get_mut().write_all(line.as_bytes()).await.unwrap();
    stream.get_mut().write_all(b"\n").await.unwrap();
    let mut buf = String::new();
    tokio::time::timeout(Duration::from_secs(5), stream.read_line(&mut buf))
        .await
        .expect("an answer")
        .unwrap();
    buf
}

#[tokio::test]
async fn ids_are_answered_as_written_and_null_is_a_request() {
    let r = rig(2, 2, Limits::default()).await;
    let mut s = BufReader::new(UnixStream::connect(&r.socket).await.unwrap());
    // A null id is a request: it gets an answer with `"id": null`.
    let a = exchange(
        &mut s,
        r#"{"jsonrpc":"2.0","id":null,"method":"station.info"}"#,
    )
    .await;
    let v: Value = serde_json::from_str(&a).unwrap();
    assert!(v.get("id").is_some_and(Value::is_null), "{a}");
    assert!(v["result"]["api_version"].is_number(), "{a}");
    // Integers beyond 2^53 (and beyond 64 bits) come back digit for digit.
    for id in [
        "9007199254740993",
        "123456789012345678901234567890",
        "-9223372036854775809",
    ] {
        let a = exchange(
            &mut s,
            &format!(r#"{{"jsonrpc":"2.0","id":{id},"method":"station.info"}}"#),
        )
        .await;
        assert!(a.contains(&format!("\"id\":{id},")), "{id}: {a}");
        // A snapshot's answer too (its result is spliced in as shared text).
        let a = exchange(
            &mut s,
            &format!(r#"{{"jsonrpc":"2.0","id":{id},"method":"swarm.snapshot"}}"#),
        )
        .await;
        assert!(
            a.starts_with(&format!("{{\"jsonrpc\":\"2.0\",\"id\":{id},\"result\":{{")),
            "{id}: {a}"
        );
        let v: Value = serde_json::from_str(&a).unwrap();
        assert_eq!(
            v["result"]["blimps"].as_array().map(Vec::len),
            Some(2),
            "{a}"
        );
    }
    // Positive controls: a small integer and a string id, and a notification gets no answer
    // (the next line read answers the request after it).
    let a = exchange(
        &mut s,
        r#"{"jsonrpc":"2.0","id":"abc","method":"station.info"}"#,
    )
    .await;
    assert!(a.contains(r#""id":"abc""#), "{a}");
    s.get_mut()
        .write_all(b"{\"jsonrpc\":\"2.0\",\"method\":\"station.info\"}\n")
        .await
        .unwrap();
    let a = exchange(
        &mut s,
        r#"{"jsonrpc":"2.0","id":7,"method":"station.info"}"#,
    )
    .await;
    assert!(a.contains(r#""id":7,"#), "{a}");
    // An id that is an object is not a valid request.
    let a = exchange(
        &mut s,
        r#"{"jsonrpc":"2.0","id":{"a":1},"method":"station.info"}"#,
    )
    .await;
    let v: Value = serde_json::from_str(&a).unwrap();
    assert_eq!(v["error"]["code"], -32600, "{a}");
    assert!(v["id"].is_null(), "{a}");
}

#[tokio::test]
async fn a_long_method_name_is_cut_in_the_error() {
    let r = rig(1, 1, Limits::default()).await;
    let mut s = BufReader::new(UnixStream::connect(&r.socket).await.unwrap());
    let long = "m".repeat(500_000);
    let a = exchange(
        &mut s,
        &format!(r#"{{"jsonrpc":"2.0","id":1,"method":"{long}"}}"#),
    )
    .await;
    let v: Value = serde_json::from_str(&a).unwrap();
    assert_eq!(v["error"]["code"], -32601, "{}", &a[..200.min(a.len())]);
    let msg = v["error"]["message"].as_str().unwrap();
    assert!(
        msg.len() < 200,
        "the method name is echoed whole: {} bytes",
        msg.len()
    );
    assert!(msg.contains("500000 bytes"), "{msg}");
    // Positive control: a short unknown name is quoted whole.
    let a = exchange(&mut s, r#"{"jsonrpc":"2.0","id":2,"method":"swarm.nope"}"#).await;
    let v: Value = serde_json::from_str(&a).unwrap();
    assert_eq!(v["error"]["code"], -32601);
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .ends_with("swarm.nope"),
        "{a}"
    );
}

/// The raw JSON of a request's result.
async fn raw_result(s: &mut BufReader<UnixStream>, method: &str, params: &str) -> Value {
    let a = exchange(
        s,
        &format!(r#"{{"jsonrpc":"2.0","id":1,"method":"{method}","params":{params}}}"#),
    )
    .await;
    let v: Value = serde_json::from_str(&a).unwrap();
    assert!(v.get("error").is_none(), "{a}");
    v["result"].clone()
}

#[tokio::test]
async fn empty_fields_are_null_not_absent() {
    // Three fake blimps, two in the roster, a third roster entry never heard.
    let r = rig(3, 2, Limits::default()).await;
    let (c, _n) = Client::connect(&r.socket).await.unwrap();
    wait_online(&c, 3).await;
    let mut s = BufReader::new(UnixStream::connect(&r.socket).await.unwrap());
    let snap = raw_result(&mut s, "swarm.snapshot", "{}").await;
    let blimps = snap["blimps"].as_array().unwrap();
    let known = blimps.iter().find(|b| b["name"] == "b1").unwrap();
    let unknown = blimps.iter().find(|b| b["known"] == false).unwrap();
    for key in [
        "name",
        "id",
        "channel",
        "lease",
        "mode",
        "telemetry",
        "camera",
    ] {
        assert!(
            unknown.get(key).is_some(),
            "unknown blimp without {key}: {unknown}"
        );
        assert!(
            known.get(key).is_some(),
            "known blimp without {key}: {known}"
        );
    }
    assert!(unknown["name"].is_null() && unknown["id"].is_null() && unknown["channel"].is_null());
    // Positive control: the known blimp's values are there.
    assert_eq!(known["id"], 1);
    assert!(known["lease"].is_null());
    for key in ["recording", "replay", "foxglove", "airtime"] {
        assert!(snap.get(key).is_some(), "snapshot without {key}");
    }
    // A confirmed command: `detail` present and null.
    let res = raw_result(&mut s, "blimp.set_mode", r#"{"blimp":"b1","mode":"auto"}"#).await;
    let e = &res.as_array().unwrap()[0];
    assert_eq!(e["confirmed"], true, "{res}");
    assert!(e.get("detail").is_some_and(Value::is_null), "{res}");
}

#[tokio::test]
async fn an_unconfirmed_command_is_a_result_with_its_detail_not_an_error() {
    // b3 is in the roster but never heard.
    let r = rig(2, 3, Limits::default()).await;
    let (c, _n) = Client::connect(&r.socket).await.unwrap();
    wait_online(&c, 2).await;
    let mut s = BufReader::new(UnixStream::connect(&r.socket).await.unwrap());
    let line = r#"{"jsonrpc":"2.0","id":1,"method":"blimp.set_mode","params":{"blimp":"b3","mode":"auto"}}"#;
    s.get_mut().write_all(line.as_bytes()).await.unwrap();
    s.get_mut().write_all(b"\n").await.unwrap();
    let mut buf = String::new();
    tokio::time::timeout(Duration::from_secs(30), s.read_line(&mut buf))
        .await
        .unwrap()
        .unwrap();
    let v: Value = serde_json::from_str(&buf).unwrap();
    assert!(v.get("error").is_none(), "{buf}");
    let e = &v["result"][0];
    assert_eq!(e["confirmed"], false, "{buf}");
    assert!(e["detail"].as_str().is_some_and(|d| !d.is_empty()), "{buf}");
    // Positive control: the heard blimp confirms with a null detail.
    let res = raw_result(&mut s, "blimp.set_mode", r#"{"blimp":"b2","mode":"auto"}"#).await;
    assert_eq!(res[0]["confirmed"], true, "{res}");
    assert!(res[0]["detail"].is_null());
}
