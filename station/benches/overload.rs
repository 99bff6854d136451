//! The operator beside misbehaving clients (a bench binary, not a timed test), with 100 fake
//! blimps streaming 10 Hz telemetry and 2 Hz heartbeats through the native driver and the
//! API on its real Unix socket:
//! - `flooder` pipelines `swarm.snapshot` and `param.get` of every blimp as fast as the
//!   station answers, and reads its answers;
//! - `non-reader` pipelines 20,000 `swarm.snapshot` requests and never reads (the station
//!   closes it after its stall limit, then it connects and does it again);
//! - `operator` takes a blimp into Manual and releases it, and every tenth sample e-stops
//!   every blimp and releases the e-stop.
//!
//! Latency is from the operator's request to the first Control (Manual) or broadcast EStop
//! frame seen at the fake dongle's serial input, as `latency` measures it; first quietly,
//! then during the flood. The station's peak resident memory (`VmHWM`, station and fake
//! swarm in one process) is printed at the end.
//!
//! `cargo bench -p mochi-station --bench overload`

mod common;

use std::time::{Duration, Instant};

use common::fixtures::{fake_link, roster, short_name};
use common::latency::{self, Seen, pct, wait_online};
use mochi_api::Client;
use mochi_proto::auth::Key;
use mochi_proto::ids::Mac;
use mochi_station::fake::{FakeOptions, fake_mac};
use mochi_station::native::NativeOptions;
use mochi_station::{Station, StationOptions, server};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::UnixStream;
use tokio::sync::mpsc;

const BLIMPS: u8 = 100;
const SAMPLES: usize = 200;
const WITHIN: Duration = Duration::from_secs(2);

fn status_mb(key: &str) -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with(key))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn report(name: &str, v: &mut [Duration], asked: usize) {
    if v.is_empty() {
        println!("{name:<44} 0 of {asked} seen");
        return;
    }
    println!(
        "{name:<44} {:>3} of {asked:<3} p50 {:>7.2} ms  p99 {:>7.2} ms  max {:>7.2} ms",
        v.len(),
        pct(v, 0.5).as_secs_f64() * 1e3,
        pct(v, 0.99).as_secs_f64() * 1e3,
        pct(v, 1.0).as_secs_f64() * 1e3
    );
}

/// `samples` operator actions: Manual take → Control frame, and every tenth an e-stop →
/// EStop frame; (manual latencies, e-stop latencies).
async fn operate(
    c: &Client,
    blimps: &[(String, Mac)],
    samples: usize,
    seen: &mut Seen,
) -> (Vec<Duration>, Vec<Duration>) {
    let (mut manual, mut estop) = (Vec::new(), Vec::new());
    for k in 0..samples {
        while seen.try_recv().is_ok() {}
        if k % 10 == 9 {
            let t0 = Instant::now();
            let c2 = c.clone();
            let task = tokio::spawn(async move { c2.estop_all().await });
            if let Some(t) = latency::control_to(seen, Mac::BROADCAST, WITHIN).await {
                estop.push(t - t0);
            }
            let _ = task.await;
            let _ = c.estop_release().await;
            continue;
        }
        let (name, mac) = &blimps[k % blimps.len()];
        let t0 = Instant::now();
        let c2 = c.clone();
        let n2 = name.clone();
        let task = tokio::spawn(async move { c2.take_manual(&n2).await });
        if let Some(t) = latency::control_to(seen, *mac, WITHIN).await {
            manual.push(t - t0);
        }
        let _ = task.await;
        let _ = c.release_manual(name, Some(mochi_api::Mode::Auto)).await;
    }
    (manual, estop)
}

fn main() {
    latency::block_on(run());
}

async fn run() {
    let key = Key::new([9; 32]);
    let opts = NativeOptions {
        backoff_min: Duration::from_millis(5),
        ..Default::default()
    };
    let (link, swarm) = fake_link(BLIMPS, &key, 1, FakeOptions::default(), opts);
    let station = Station::spawn(
        StationOptions::new(roster(BLIMPS, short_name), 1),
        Box::new(link),
    );
    let h = station.handle.clone();
    let dir = tempfile::tempdir().expect("tempdir");
    let sock = dir.path().join("s.sock");
    let listener = mochi_station::socket::bind(&sock).await.expect("bind");
    let _srv = server::serve(h.clone(), listener, sock.clone());
    let (tx, mut seen) = mpsc::unbounded_channel();
    if let Ok(mut g) = swarm.controls_seen.lock() {
        *g = Some(tx);
    }
    let (notes, _keep) = mpsc::channel(16);
    let me = h.register(notes).await;
    wait_online(
        &h,
        me,
        usize::from(BLIMPS),
        Duration::from_millis(50),
        Duration::from_secs(60),
    )
    .await;
    let blimps: Vec<_> = (1..=BLIMPS).map(|n| (short_name(n), fake_mac(n))).collect();
    let (op, _n) = Client::connect(&sock).await.expect("connect");
    op.hello("operator").await.expect("hello");
    let rss_quiet = status_mb("VmRSS:");

    let (mut m, mut e) = operate(&op, &blimps, SAMPLES / 2, &mut seen).await;
    report(
        "quiet: manual.take → Control frame",
        &mut m,
        SAMPLES / 2 * 9 / 10,
    );
    report("quiet: estop.all → EStop frame", &mut e, SAMPLES / 20);

    // The flooder: pipelines and reads.
    let s = sock.clone();
    let answered = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let a2 = answered.clone();
    let flooder = tokio::spawn(async move {
        let st = UnixStream::connect(&s).await.expect("connect");
        let (rd, mut wr) = st.into_split();
        tokio::spawn(async move {
            let mut lines = BufReader::new(rd).lines();
            while let Ok(Some(_)) = lines.next_line().await {
                a2.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
        });
        let mut k = 0u64;
        loop {
            k += 1;
            let line = if k.is_multiple_of(8) {
                format!(
                    "{{\"jsonrpc\":\"2.0\",\"id\":{k},\"method\":\"param.get\",\"params\":{{\"blimps\":[\"all\"],\"names\":[\"kpz\"]}}}}\n"
                )
            } else {
                format!("{{\"jsonrpc\":\"2.0\",\"id\":{k},\"method\":\"swarm.snapshot\"}}\n")
            };
            if wr.write_all(line.as_bytes()).await.is_err() {
                return;
            }
        }
    });
    // The non-reader: 20,000 requests, never reads; again whenever it is cut off.
    let s = sock.clone();
    let cut = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let c2 = cut.clone();
    let nonreader = tokio::spawn(async move {
        let line = b"{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"swarm.snapshot\"}\n";
        loop {
            let Ok(st) = UnixStream::connect(&s).await else {
                return;
            };
            let (_rd, mut wr) = st.into_split();
            for _ in 0..20_000 {
                if wr.write_all(line).await.is_err() {
                    c2.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    break;
                }
            }
        }
    });
    tokio::time::sleep(Duration::from_secs(2)).await;
    let t = Instant::now();
    let (mut m, mut e) = operate(&op, &blimps, SAMPLES, &mut seen).await;
    let secs = t.elapsed().as_secs_f64();
    report(
        "flood: manual.take → Control frame",
        &mut m,
        SAMPLES * 9 / 10,
    );
    report("flood: estop.all → EStop frame", &mut e, SAMPLES / 10);
    println!(
        "flooder answers during the flood: {:.0}/s; non-reader connections cut: {}",
        answered.load(std::sync::atomic::Ordering::Relaxed) as f64 / (secs + 2.0),
        cut.load(std::sync::atomic::Ordering::Relaxed)
    );
    flooder.abort();
    nonreader.abort();
    println!(
        "RSS: quiet {rss_quiet:.1} MB, after the flood {:.1} MB, peak {:.1} MB (VmHWM; station and fake swarm in one process)",
        status_mb("VmRSS:"),
        status_mb("VmHWM:")
    );
    station.shutdown();
}
