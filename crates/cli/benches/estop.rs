//! The e-stop of a real station over real pseudo-terminals: the twin's 100 blimps over 5
//! dongles, each dongle on its own pty (a bench binary, not a timed test; it lives in the cli
//! crate because the station must not depend on the twin).
//!
//! - The twin (`mochi_sim::Twin`, 100 blimps, 5 dongles, blimp i on the channel of dongle
//!   i mod 5) is served on its ptys by [`twin_pty`], which timestamps every `Send` of an
//!   EStop frame the moment its bytes are read from a pty master (the dongle's serial input).
//! - The station is the real `Station` with one `NativeLink::serial` per pty, on a clean
//!   twin link (no loss beyond the twin's default air model).
//! - Each run: `EstopAll` through `StationHandle::request`; (a) request → first EStop frame
//!   read at any dongle's serial input (goal ≤ 10 ms); (b) request → the e-stop report
//!   with every blimp confirmed (goal ≤ 500 ms); (c) dongle queue drops during the burst,
//!   from the dongle statistics the station keeps (`drops.dongle_queue` of the snapshot,
//!   read after the next stats poll; goal 0). Then `EstopRelease` and a pause.
//!
//! `cargo bench -p mochi --bench estop` (`MOCHI_ESTOP_RUNS` sets the number of runs, 10).

// The measurements are the station's own latency bench's.
#[path = "../../../station/benches/common/latency.rs"]
mod latency;

mod twin_pty;

use std::time::{Duration, Instant};

use latency::{pct, wait_online};
use mochi_proto::ids::Mac;
use mochi_proto::radio::Kind;
use mochi_proto::serial::{Dest, SendRequest};
use mochi_sim::twin::{Twin, TwinConfig};
use mochi_station::native::NativeOptions;
use mochi_station::swarm::Command;
use mochi_station::{Station, StationOptions};
use tokio::sync::mpsc;
use twin_pty::TwinPty;

const BLIMPS: usize = 100;
const DONGLES: usize = 5;
const RUNS: usize = 10;
const KEY: [u8; 32] = [0x6d; 32];

/// EStop frames on their way to the air, under their destination (broadcast included).
fn estop_frame(req: &SendRequest) -> Option<Mac> {
    (req.payload.get(1) == Some(&(Kind::EStop as u8))).then_some(match req.dst {
        Dest::Unicast(mac) => mac,
        Dest::Broadcast => Mac::BROADCAST,
    })
}

fn row(name: &str, goal: &str, v: &mut [Duration]) {
    if v.is_empty() {
        println!("| {name} | 0 | - | - | - | {goal} |");
        return;
    }
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    println!(
        "| {name} | {} | {:.3} | {:.3} | {:.3} | {goal} |",
        v.len(),
        ms(pct(v, 0.5)),
        ms(pct(v, 0.99)),
        ms(pct(v, 1.0))
    );
}

fn main() {
    latency::block_on(run());
}

async fn run() {
    let runs: usize = std::env::var("MOCHI_ESTOP_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(RUNS);
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg = TwinConfig {
        blimps: BLIMPS,
        dongles: DONGLES,
        key: Some(KEY),
        seed: 5,
        ..Default::default()
    };
    let roster = TwinPty::roster(&cfg);
    let swarm = cfg.swarm;
    let (seen_tx, mut seen) = mpsc::unbounded_channel();
    let pty = TwinPty::serve(Twin::new(cfg), dir.path(), estop_frame, seen_tx);
    let opts = NativeOptions {
        backoff_min: Duration::from_millis(5),
        ..Default::default()
    };
    let links = pty.native_links(KEY, swarm, &opts);
    let station = Station::spawn_links(StationOptions::new(roster, 1), links);
    let h = station.handle.clone();
    let (notes, _keep) = mpsc::channel(16);
    let me = h.register(notes).await;
    let online = wait_online(
        &h,
        me,
        BLIMPS,
        Duration::from_millis(100),
        Duration::from_secs(60),
    )
    .await;
    // Let the stream settle (and the blimps learn their station's dongle).
    tokio::time::sleep(Duration::from_secs(3)).await;
    eprintln!(
        "{online} of {BLIMPS} blimps online over {DONGLES} ptys, twin at {:.2} × real time; {runs} e-stops…",
        pty.pace()
    );
    let queue_drops = |s: &serde_json::Value| s["drops"]["dongle_queue"].as_u64().unwrap_or(0);

    let (mut first, mut all, mut drops) = (Vec::new(), Vec::new(), Vec::new());
    let mut incomplete = 0usize;
    for _ in 0..runs {
        while seen.try_recv().is_ok() {}
        let q0 = queue_drops(&h.request(me, Command::Snapshot).await.expect("snapshot"));
        let t0 = Instant::now();
        let hh = h.clone();
        let stop = tokio::spawn(async move { hh.request(me, Command::EstopAll).await });
        if let Ok(Some((_, t))) = tokio::time::timeout(Duration::from_secs(1), seen.recv()).await {
            first.push(t - t0);
        }
        match stop.await {
            Ok(Ok(rep)) => {
                let n = |k: &str| rep[k].as_array().map_or(0, Vec::len);
                if n("confirmed") == BLIMPS {
                    all.push(t0.elapsed());
                } else {
                    incomplete += 1;
                    eprintln!(
                        "e-stop: {} confirmed, {} unreachable, {} unconfirmed",
                        n("confirmed"),
                        n("unreachable"),
                        n("unconfirmed")
                    );
                }
            }
            other => {
                incomplete += 1;
                eprintln!("e-stop failed: {other:?}");
            }
        }
        // The dongles report their statistics every second.
        tokio::time::sleep(Duration::from_millis(2500)).await;
        let q1 = queue_drops(&h.request(me, Command::Snapshot).await.expect("snapshot"));
        drops.push(q1.saturating_sub(q0));
        let _ = h.request(me, Command::EstopRelease).await;
        tokio::time::sleep(Duration::from_secs(2)).await;
    }

    println!();
    println!(
        "station over {DONGLES} real ptys, twin with {BLIMPS} blimps ({online} heard, twin at {:.2} × real time)",
        pty.pace()
    );
    println!("| measurement | n | p50 ms | p99 ms | max ms | goal |");
    println!("|---|---|---|---|---|---|");
    row(
        "e-stop request → first EStop frame at a dongle's serial input",
        "≤ 10 ms",
        &mut first,
    );
    row(
        &format!("e-stop request → all {BLIMPS} blimps confirmed"),
        "≤ 500 ms",
        &mut all,
    );
    println!(
        "dongle queue drops per e-stop (station's dongle stats): {drops:?} (goal 0); runs without every blimp confirmed: {incomplete}"
    );
    station.shutdown();
    drop(pty);
}
