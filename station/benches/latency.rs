//! Figures of the running station (a bench binary, not a timed test), with 100 fake blimps
//! streaming 10 Hz telemetry and 2 Hz heartbeats through the native driver:
//! - manual-switch latency, from the `manual.take` request to the Control frame reaching the
//!   (fake) dongle's serial input: in-process through a `StationHandle`, and through the API
//!   socket with the async client;
//! - reconnect time after an unplug (stream closed → `link_up` again);
//! - resident memory of the process.
//!
//! `cargo bench -p mochi-station --bench latency`

use std::time::{Duration, Instant};

use mochi_api::Client;
use mochi_proto::auth::Key;
use mochi_station::config::{Member, Roster};
use mochi_station::fake::{FakeOptions, fake_dongle_factory, fake_mac};
use mochi_station::native::{NativeLink, NativeOptions};
use mochi_station::swarm::{Command, parse_mode};
use mochi_station::{Station, StationOptions, server};
use tokio::sync::mpsc;

const BLIMPS: u8 = 100;
const SAMPLES: usize = 300;

fn pct(v: &mut [Duration], p: f64) -> Duration {
    v.sort();
    v[((v.len() as f64 - 1.0) * p).round() as usize]
}

fn report(name: &str, v: &mut [Duration]) {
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
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(run());
}

async fn run() {
    let rss0 = rss_mb();
    let key = Key::new([9; 32]);
    let mut roster = Roster::empty(1);
    for k in 1..=BLIMPS {
        roster
            .add(Member {
                name: format!("b{k}"),
                id: k,
                mac: fake_mac(k),
                channel: 1,
            })
            .expect("roster");
    }
    let (make, swarm) = fake_dongle_factory(BLIMPS, key.clone(), FakeOptions::default());
    let opts = NativeOptions {
        backoff_min: Duration::from_millis(5),
        ..Default::default()
    };
    let link = NativeLink::from_streams("native:fake".into(), make, key, 1, 1, opts);
    let station = Station::spawn(StationOptions::new(roster, 1), Box::new(link));
    let h = station.handle.clone();
    let dir = tempfile::tempdir().expect("tempdir");
    let sock = dir.path().join("s.sock");
    let listener = server::bind(&sock).await.expect("bind");
    let _srv = server::serve(h.clone(), listener, sock.clone());
    let (tx, mut rx) = mpsc::unbounded_channel();
    if let Ok(mut g) = swarm.controls_seen.lock() {
        *g = Some(tx);
    }
    // Let every blimp be heard.
    let (notes, _keep) = mpsc::channel(16);
    let me = h.register(notes).await;
    loop {
        let s = h.request(me, Command::Snapshot).await.expect("snapshot");
        let online = s["blimps"]
            .as_array()
            .map(|b| b.iter().filter(|x| x["online"] == true).count())
            .unwrap_or(0);
        if online == BLIMPS as usize {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let auto = parse_mode("auto").expect("mode");

    // In-process.
    let mut lat = Vec::new();
    for k in 0..SAMPLES {
        let n = (k % BLIMPS as usize) as u8 + 1;
        let mac = fake_mac(n);
        while rx.try_recv().is_ok() {}
        let hh = h.clone();
        let t0 = Instant::now();
        let take = tokio::spawn(async move {
            hh.request(
                me,
                Command::ManualTake {
                    blimp: format!("b{n}"),
                },
            )
            .await
        });
        loop {
            match rx.recv().await {
                Some((m, t)) if m == mac => {
                    lat.push(t - t0);
                    break;
                }
                Some(_) => continue,
                None => return,
            }
        }
        let _ = take.await;
        let _ = h
            .request(
                me,
                Command::ManualRelease {
                    blimp: format!("b{n}"),
                    mode: auto,
                },
            )
            .await;
    }
    report("manual switch, in-process (request→dongle)", &mut lat);

    // Through the API socket.
    let (c, _n) = Client::connect(&sock).await.expect("connect");
    let mut lat = Vec::new();
    for k in 0..SAMPLES {
        let n = (k % BLIMPS as usize) as u8 + 1;
        let mac = fake_mac(n);
        while rx.try_recv().is_ok() {}
        let cc = c.clone();
        let t0 = Instant::now();
        let take = tokio::spawn(async move { cc.take_manual(&format!("b{n}")).await });
        loop {
            match rx.recv().await {
                Some((m, t)) if m == mac => {
                    lat.push(t - t0);
                    break;
                }
                Some(_) => continue,
                None => return,
            }
        }
        let _ = take.await;
        let _ = c.release_manual(&format!("b{n}"), Some("auto")).await;
    }
    report("manual switch, API socket (request→dongle)", &mut lat);

    // Reconnect after unplug.
    let mut ev = h.events();
    let mut rec = Vec::new();
    for _ in 0..20 {
        let t0 = Instant::now();
        swarm.unplug().await;
        loop {
            match ev.recv().await {
                Ok(e) if e.kind == "link_up" => break,
                Ok(_) => continue,
                Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => continue,
                Err(_) => return,
            }
        }
        rec.push(t0.elapsed());
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    report("reconnect after unplug (→ Hello, link up)", &mut rec);

    tokio::time::sleep(Duration::from_secs(2)).await;
    let s = h.request(me, Command::Snapshot).await.expect("snapshot");
    let online = s["blimps"]
        .as_array()
        .map(|b| b.iter().filter(|x| x["online"] == true).count())
        .unwrap_or(0);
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
