//! Manual-switch latency and reconnect time of a real station over a real pseudo-terminal,
//! with the twin's 100 blimps streaming telemetry (a bench binary, not a timed test; it
//! lives in the cli crate because the station must not depend on the twin).
//!
//! - The twin (`mochi_sim::Twin`, 100 blimps, one dongle) is served on a pty the way
//!   `mochi_sim::pty::PtyServer` serves it (raw mode, a stable symlink, an unplug closes
//!   the pty, reboots the dongle and opens a new one behind the same symlink), but by a
//!   loop of this bench that looks at the pty master every 100 µs: `PtyServer` pumps
//!   every 5 ms, which would be most of what is measured. The loop timestamps every
//!   `Send` of a Control frame the moment its bytes are read from the pty master, i.e.
//!   when they have crossed the pty: that is the "bytes written" end of the latency
//!   (resolution: the 100 µs look plus the sleep's overshoot, about 0.15 ms).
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

use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::sync::mpsc as std_mpsc;
use std::time::{Duration, Instant};

use latency::{pct, reconnects, switch_in_process, switch_over_socket, wait_online};
use mochi_api::Client;
use mochi_proto::auth::Key;
use mochi_proto::frame::FrameDecoder;
use mochi_proto::ids::Mac;
use mochi_proto::radio::Kind;
use mochi_proto::serial::{Dest, HostToDongle};
use mochi_sim::twin::{Twin, TwinConfig, blimp_mac};
use mochi_station::config::{Member, Roster};
use mochi_station::native::{NativeLink, NativeOptions};
use mochi_station::{Station, StationOptions, server};
use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use tokio::sync::mpsc;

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

/// One pty pair in raw mode, master non-blocking, the slave behind `link`.
struct Pty {
    master: OwnedFd,
    _slave: OwnedFd,
}

fn open_pty(link: &Path) -> Pty {
    let pair = nix::pty::openpty(None, None).expect("openpty");
    let mut t = tcgetattr(&pair.slave).expect("tcgetattr");
    cfmakeraw(&mut t);
    tcsetattr(&pair.slave, SetArg::TCSANOW, &t).expect("tcsetattr");
    let flags = fcntl(&pair.master, FcntlArg::F_GETFL).expect("fcntl");
    let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
    fcntl(&pair.master, FcntlArg::F_SETFL(flags)).expect("fcntl");
    let path = nix::unistd::ttyname(&pair.slave).expect("ttyname");
    let mut tmp = link.as_os_str().to_owned();
    tmp.push(".new");
    let tmp = PathBuf::from(tmp);
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(&path, &tmp).expect("symlink");
    std::fs::rename(&tmp, link).expect("rename");
    Pty {
        master: pair.master,
        _slave: pair.slave,
    }
}

enum Ctl {
    Unplug,
    Stop,
}

/// Serves the twin on a pty until told to stop (see the module docs). Control frames
/// seen on their way to the dongle go to `seen` with the time they were read.
fn serve_twin(
    mut twin: Twin,
    link: PathBuf,
    ctl: std_mpsc::Receiver<Ctl>,
    seen: mpsc::UnboundedSender<(Mac, Instant)>,
    rx_frames: std::sync::Arc<std::sync::atomic::AtomicU64>,
) {
    let mut pty = open_pty(&link);
    let mut dec: FrameDecoder<HostToDongle> = FrameDecoder::new();
    let mut out: Vec<u8> = Vec::new();
    let start = Instant::now();
    let sim0 = twin.now_us();
    let mut buf = [0u8; 4096];
    loop {
        match ctl.try_recv() {
            Ok(Ctl::Unplug) => {
                drop(pty);
                twin.unplug(0);
                out.clear();
                dec.reset();
                pty = open_pty(&link);
            }
            Ok(Ctl::Stop) | Err(std_mpsc::TryRecvError::Disconnected) => break,
            Err(std_mpsc::TryRecvError::Empty) => {}
        }
        std::thread::sleep(Duration::from_micros(100));
        // Station → dongle.
        loop {
            match nix::unistd::read(&pty.master, &mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    let at = Instant::now();
                    dec.feed_slice(&buf[..n], |m| {
                        if let Ok(HostToDongle::Send(req)) = m
                            && req.payload.get(1) == Some(&(Kind::Control as u8))
                            && let Dest::Unicast(mac) = req.dst
                        {
                            let _ = seen.send((mac, at));
                        }
                    });
                    twin.write_serial(0, &buf[..n]);
                }
            }
        }
        // Real time.
        let target = sim0 + start.elapsed().as_micros() as u64;
        twin.step_until(target);
        // Dongle → station.
        let fresh = twin.take_serial(0);
        rx_frames.fetch_add(
            fresh.iter().filter(|&&b| b == 0).count() as u64,
            std::sync::atomic::Ordering::Relaxed,
        );
        out.extend_from_slice(&fresh);
        if out.len() > 1 << 20 {
            let excess = out.len() - (1 << 20);
            out.drain(..excess);
        }
        while !out.is_empty() {
            match nix::unistd::write(&pty.master, &out) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    out.drain(..n);
                }
            }
        }
    }
    let _ = std::fs::remove_file(&link);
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
    let link = dir.path().join("dongle");
    let twin = Twin::new(TwinConfig {
        blimps: BLIMPS,
        key: Some(KEY),
        seed: 5,
        ..Default::default()
    });
    let (ctl_tx, ctl_rx) = std_mpsc::channel();
    let (seen_tx, mut seen) = mpsc::unbounded_channel();
    let rx_frames = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let rxf = rx_frames.clone();
    let l2 = link.clone();
    let twin_thread = std::thread::spawn(move || serve_twin(twin, l2, ctl_rx, seen_tx, rxf));
    let t = Instant::now();
    while std::fs::read_link(&link).is_err() {
        assert!(t.elapsed() < Duration::from_secs(10), "no pty");
        std::thread::sleep(Duration::from_millis(5));
    }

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
            ctl_tx.send(Ctl::Unplug).expect("twin thread");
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
    let _ = ctl_tx.send(Ctl::Stop);
    let _ = twin_thread.join();
}
