//! Manual-switch latency and reconnect time of a real station over a real pseudo-terminal,
//! with the twin's 100 blimps streaming telemetry (a bench binary, not a timed test; it
//! lives in the cli crate because the station must not depend on the twin).
//!
//! - The twin (`mochi_sim::Twin`, 100 blimps, one dongle) is served on a pty by
//!   [`twin_pty`] (a 100 µs loop, not `PtyServer`'s 5 ms pump), which timestamps every
//!   `Send` of a Control frame the moment its bytes are read from the pty master, i.e.
//!   when they have crossed the pty: that is the "bytes written" end of the latency
//!   (resolution about 0.15 ms).
//! - The station is the real `Station` with `NativeLink::serial` on the pty's symlink.
//! - Latency = from the `manual.take` request (through `StationHandle::request`, and
//!   through the Unix socket with the async client) to the first Control frame for that
//!   blimp read at the twin's end of the pty. Goal: p99 < 3 ms.
//! - Reconnect = from the unplug to the station's `link_up` event.
//!
//! `cargo bench -p mochi --bench pty_latency`

// The measurements are the station's own latency bench's.
#[path = "../../../station/benches/common/latency.rs"]
mod latency;

mod twin_pty;

use std::time::{Duration, Instant};

use latency::{pct, reconnects, switch_in_process, switch_over_socket, wait_online};
use mochi_api::Client;
use mochi_proto::auth::Key;
use mochi_proto::ids::Mac;
use mochi_proto::radio::Kind;
use mochi_proto::serial::{Dest, SendRequest};
use mochi_sim::twin::{Twin, TwinConfig, blimp_mac};
use mochi_station::config::{Member, Roster};
use mochi_station::native::{NativeLink, NativeOptions};
use mochi_station::{Station, StationOptions, server};
use tokio::sync::mpsc;
use twin_pty::TwinPty;

const BLIMPS: usize = 100;
/// Samples per latency measurement (`MOCHI_PTY_SAMPLES` overrides). Each takes a few
/// seconds: the take and the release wait for the blimp's confirmation over the twin's
/// saturated channel.
const SAMPLES: usize = 30;
const UNPLUGS: usize = 10;
const KEY: [u8; 32] = [0x6d; 32];

fn row(name: &str, v: &mut [Duration]) {
    if v.is_empty() {
        println!("| {name} | 0 | - | - | - |");
        return;
    }
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    println!(
        "| {name} | {} | {:.3} | {:.3} | {:.3} |",
        v.len(),
        ms(pct(v, 0.5)),
        ms(pct(v, 0.99)),
        ms(pct(v, 1.0))
    );
}

/// Control frames on their way to a blimp, under the blimp's MAC.
fn control_to(req: &SendRequest) -> Option<Mac> {
    match req.dst {
        Dest::Unicast(mac) if req.payload.get(1) == Some(&(Kind::Control as u8)) => Some(mac),
        _ => None,
    }
}

fn main() {
    latency::block_on(run());
}

async fn run() {
    let samples: usize = std::env::var("MOCHI_PTY_SAMPLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(SAMPLES);
    let dir = tempfile::tempdir().expect("tempdir");
    let twin = Twin::new(TwinConfig {
        blimps: BLIMPS,
        key: Some(KEY),
        seed: 5,
        ..Default::default()
    });
    let (seen_tx, mut seen) = mpsc::unbounded_channel();
    let pty = TwinPty::serve(twin, dir.path(), control_to, seen_tx);
    let link = pty.links[0].clone();
    let rx_frames = pty.rx_frames.clone();

    let mut roster = Roster::empty(1);
    for i in 0..BLIMPS {
        roster
            .add(Member {
                name: format!("b{}", i + 1),
                id: (i + 1) as u8,
                mac: blimp_mac(i),
                channel: 1,
            })
            .expect("roster");
    }
    let opts = NativeOptions {
        backoff_min: Duration::from_millis(5),
        ..Default::default()
    };
    let native = NativeLink::serial(
        link.clone(),
        mochi_link::DEFAULT_BAUD,
        Key::new(KEY),
        1,
        1,
        opts,
    );
    let station = Station::spawn(StationOptions::new(roster, 1), Box::new(native));
    let h = station.handle.clone();
    let sock = dir.path().join("s.sock");
    let listener = mochi_station::socket::bind(&sock).await.expect("bind");
    let _srv = server::serve(h.clone(), listener, sock.clone());
    let (notes, _keep) = mpsc::channel(16);
    let me = h.register(notes).await;

    // Wait for the swarm to be heard (blimps boot over a second or so).
    let online = wait_online(
        &h,
        me,
        BLIMPS,
        Duration::from_millis(100),
        Duration::from_secs(30),
    )
    .await;
    // Let the blimps arm (Manual is refused while booting) and the stream settle.
    tokio::time::sleep(Duration::from_secs(3)).await;
    let f0 = rx_frames.load(std::sync::atomic::Ordering::Relaxed);
    let t0 = Instant::now();
    tokio::time::sleep(Duration::from_secs(2)).await;
    let rate = (rx_frames.load(std::sync::atomic::Ordering::Relaxed) - f0) as f64
        / t0.elapsed().as_secs_f64();
    let blimps: Vec<(String, Mac)> = latency::online(&h, me)
        .await
        .into_iter()
        .filter_map(|name| {
            let n: usize = name.strip_prefix('b')?.parse().ok()?;
            Some((name, blimp_mac(n - 1)))
        })
        .collect();
    assert!(!blimps.is_empty(), "no blimp came online over the pty");
    eprintln!(
        "{} blimps online, {rate:.0} frames/s from the dongle; measuring…",
        blimps.len()
    );

    // In-process: StationHandle::request.
    let within = Duration::from_secs(1);
    let mut inproc = switch_in_process(&h, me, &blimps, samples, &mut seen, within).await;
    // Through the API socket.
    let (c, _n) = Client::connect(&sock).await.expect("connect");
    let mut api = switch_over_socket(&c, &blimps, samples, &mut seen, within).await;
    // Reconnect after an unplug (new pty behind the same symlink, dongle rebooted).
    let mut rec = reconnects(
        &h,
        UNPLUGS,
        Duration::from_secs(10),
        Duration::from_millis(200),
        || {
            pty.unplug(0);
            std::future::ready(())
        },
    )
    .await;

    println!();
    println!(
        "station over a real pty, twin with {BLIMPS} blimps ({online} heard, {rate:.0} frames/s arriving from the dongle)"
    );
    println!("| measurement | n | p50 ms | p99 ms | max ms |");
    println!("|---|---|---|---|---|");
    row(
        "manual switch, StationHandle::request → Control bytes out of the pty",
        &mut inproc,
    );
    row(
        "manual switch, Unix socket client → Control bytes out of the pty",
        &mut api,
    );
    row("reconnect: unplug → new pty → Hello → link_up", &mut rec);
    println!("goal: manual switch p99 < 3 ms over the pty");
    station.shutdown();
    drop(pty);
}
