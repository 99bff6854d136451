//! Figures of the running station (a bench binary, not a timed test), with 100 fake blimps
//! streaming 10 Hz telemetry and 2 Hz heartbeats through the native driver:
//! - manual-switch latency, from the `manual.take` request to the Control frame reaching the
//!   (fake) dongle's serial input: in-process through a `StationHandle`, and through the API
//!   socket with the async client;
//! - reconnect time after an unplug (stream closed → `link_up` again);
//! - resident memory of the process.
//!
//! `cargo bench -p mochi-station --bench latency`

mod common;

use std::time::Duration;

use common::fixtures::{fake_link, roster, short_name};
use common::latency::{self, pct, reconnects, switch_in_process, switch_over_socket, wait_online};
use mochi_api::Client;
use mochi_proto::auth::Key;
use mochi_station::fake::{FakeOptions, fake_mac};
use mochi_station::native::NativeOptions;
use mochi_station::{Station, StationOptions, server};
use tokio::sync::mpsc;

const BLIMPS: u8 = 100;
const SAMPLES: usize = 300;
/// A switch whose Control frame is not seen within this is left out of the figures.
const SWITCH_WITHIN: Duration = Duration::from_secs(1);

fn report(name: &str, v: &mut [Duration]) {
    if v.is_empty() {
        println!("{name:<40} n=0");
        return;
    }
    println!(
        "{name:<40} n={:<4} p50 {:>8.3} ms  p99 {:>8.3} ms  max {:>8.3} ms",
        v.len(),
        pct(v, 0.5).as_secs_f64() * 1e3,
        pct(v, 0.99).as_secs_f64() * 1e3,
        pct(v, 1.0).as_secs_f64() * 1e3
    );
}

fn rss_mb() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}

fn main() {
    latency::block_on(run());
}

async fn run() {
    let rss0 = rss_mb();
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
    let (tx, mut rx) = mpsc::unbounded_channel();
    if let Ok(mut g) = swarm.controls_seen.lock() {
        *g = Some(tx);
    }
    // Let every blimp be heard.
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

    // In-process.
    let mut lat = switch_in_process(&h, me, &blimps, SAMPLES, &mut rx, SWITCH_WITHIN).await;
    report("manual switch, in-process (request→dongle)", &mut lat);

    // Through the API socket.
    let (c, _n) = Client::connect(&sock).await.expect("connect");
    let mut lat = switch_over_socket(&c, &blimps, SAMPLES, &mut rx, SWITCH_WITHIN).await;
    report("manual switch, API socket (request→dongle)", &mut lat);

    // Reconnect after unplug.
    let mut rec = reconnects(
        &h,
        20,
        Duration::from_secs(10),
        Duration::from_millis(50),
        || swarm.unplug(),
    )
    .await;
    report("reconnect after unplug (→ Hello, link up)", &mut rec);

    tokio::time::sleep(Duration::from_secs(2)).await;
    let online = latency::online(&h, me).await.len();
    println!(
        "RSS with {BLIMPS} blimps ({online} online, 10 Hz telemetry, station + fake swarm in one process): {:.1} MB (at start {:.1} MB)",
        rss_mb(),
        rss0
    );
    println!(
        "state-task inputs processed: {}",
        h.counters.inputs.load(std::sync::atomic::Ordering::Relaxed)
    );
    station.shutdown();
}
