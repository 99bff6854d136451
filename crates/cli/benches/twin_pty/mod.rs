//! The twin served on real pseudo-terminals, one per dongle, for the benches that measure the
//! station over a real serial line (`pty_latency`, `estop`).
//!
//! Each dongle of the twin gets a pty in raw mode behind a stable symlink; an unplug closes
//! the pty, reboots that dongle and opens a new pty behind the same symlink, as
//! `mochi_sim::pty::PtyServer` does. A reader thread per pty looks at its master every
//! 100 µs (`PtyServer` pumps every 5 ms, which would be most of what the benches measure)
//! and timestamps every `Send` the `watch` function picks the moment its bytes are read from
//! the master, i.e. when they have crossed the pty (resolution: the 100 µs look plus the
//! sleep's overshoot, about 0.15 ms, whatever the twin's steps cost). The twin's thread
//! feeds those bytes to the dongles and steps the twin to real time.
#![allow(dead_code)]

use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc as std_mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mochi_proto::frame::FrameDecoder;
use mochi_proto::ids::Mac;
use mochi_proto::serial::{DongleToHost, HostToDongle, SendRequest};
use mochi_sim::twin::Twin;
use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use tokio::sync::mpsc;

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
    Unplug(usize),
    Stop,
}

/// Radio frames received by the dongles, counted by (sender MAC, kind byte).
pub type RxKinds = Arc<std::sync::Mutex<std::collections::HashMap<(Mac, u8), u64>>>;

/// Which `Send` requests on their way to a dongle are timestamped, and under which MAC.
pub type Watch = fn(&SendRequest) -> Option<Mac>;

/// The twin on its ptys (see the module docs), served by a thread of its own.
pub struct TwinPty {
    ctl: std_mpsc::Sender<Ctl>,
    thread: Option<JoinHandle<()>>,
    /// The symlink of each dongle's pty.
    pub links: Vec<PathBuf>,
    /// Serial frames the dongles sent to the station.
    pub rx_frames: Arc<AtomicU64>,
    /// Radio frames the dongles handed to the station, by sender MAC and message kind.
    pub rx_kinds: RxKinds,
    /// Twin time (µs) and wall time at the start, and the twin time now.
    clock: Arc<(Instant, AtomicU64)>,
}

impl TwinPty {
    /// Serves `twin` on one pty per dongle, symlinked as `dir/dongle0`, `dir/dongle1`…, and
    /// waits until every symlink exists. `Send`s picked by `watch` go to `seen` as
    /// (the MAC it returned, when they were read).
    pub fn serve(
        twin: Twin,
        dir: &Path,
        watch: Watch,
        seen: mpsc::UnboundedSender<(Mac, Instant)>,
    ) -> TwinPty {
        let links: Vec<PathBuf> = (0..twin.dongle_count())
            .map(|d| dir.join(format!("dongle{d}")))
            .collect();
        let (ctl, ctl_rx) = std_mpsc::channel();
        let rx_frames = Arc::new(AtomicU64::new(0));
        let rx_kinds = RxKinds::default();
        let clock = Arc::new((Instant::now(), AtomicU64::new(0)));
        let (l2, f2, c2, k2) = (
            links.clone(),
            rx_frames.clone(),
            clock.clone(),
            rx_kinds.clone(),
        );
        let thread = std::thread::spawn(move || run(twin, l2, ctl_rx, watch, seen, f2, k2, c2));
        let t = Instant::now();
        while links.iter().any(|l| std::fs::read_link(l).is_err()) {
            assert!(t.elapsed() < Duration::from_secs(10), "no pty");
            std::thread::sleep(Duration::from_millis(5));
        }
        TwinPty {
            ctl,
            thread: Some(thread),
            links,
            rx_frames,
            rx_kinds,
            clock,
        }
    }

    /// The station's roster for the twin of `cfg`: blimp `i` is `b{i+1}`, radio id `i + 1`, on
    /// the channel of dongle `i mod dongles`.
    pub fn roster(cfg: &mochi_sim::twin::TwinConfig) -> mochi_station::config::Roster {
        let mut roster = mochi_station::config::Roster::empty(cfg.swarm);
        for i in 0..cfg.blimps {
            roster
                .add(mochi_station::config::Member {
                    name: format!("b{}", i + 1),
                    id: (i + 1) as u8,
                    mac: mochi_sim::twin::blimp_mac(i),
                    channel: cfg.channels[(i % cfg.dongles.max(1)) % cfg.channels.len()],
                })
                .expect("roster");
        }
        roster
    }

    /// One station driver (`NativeLink::serial` at the default baud, station epoch 1) per
    /// dongle pty, in dongle order.
    pub fn native_links(
        &self,
        key: [u8; 32],
        swarm: mochi_proto::ids::SwarmId,
        opts: &mochi_station::native::NativeOptions,
    ) -> Vec<Box<dyn mochi_station::Link>> {
        self.links
            .iter()
            .map(|l| {
                Box::new(mochi_station::native::NativeLink::serial(
                    l.clone(),
                    mochi_link::DEFAULT_BAUD,
                    mochi_proto::auth::Key::new(key),
                    swarm,
                    1,
                    opts.clone(),
                )) as Box<dyn mochi_station::Link>
            })
            .collect()
    }

    /// Unplug dongle `d` (its pty closes, the dongle reboots, a new pty appears).
    pub fn unplug(&self, d: usize) {
        self.ctl.send(Ctl::Unplug(d)).expect("twin thread");
    }

    /// Simulated seconds per wall second since the start.
    pub fn pace(&self) -> f64 {
        let (t0, sim) = &*self.clock;
        sim.load(Ordering::Relaxed) as f64 * 1e-6 / t0.elapsed().as_secs_f64().max(1e-9)
    }
}

impl Drop for TwinPty {
    fn drop(&mut self) {
        let _ = self.ctl.send(Ctl::Stop);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        for l in &self.links {
            let _ = std::fs::remove_file(l);
        }
    }
}

/// The station's bytes to one dongle: read from the pty master by a thread of its own every
/// 100 µs (so the timestamps do not wait for the twin's steps), timestamped and decoded
/// there, handed to the twin's thread.
fn reader(
    master: Arc<std::sync::Mutex<Option<OwnedFd>>>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    watch: Watch,
    seen: mpsc::UnboundedSender<(Mac, Instant)>,
    to_twin: std_mpsc::Sender<Vec<u8>>,
) {
    let mut dec: FrameDecoder<HostToDongle> = FrameDecoder::new();
    let mut buf = [0u8; 4096];
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_micros(100));
        let Ok(guard) = master.lock() else { return };
        let Some(fd) = guard.as_ref() else { continue };
        loop {
            match nix::unistd::read(fd, &mut buf) {
                Ok(0) | Err(_) => break,
                Ok(k) => {
                    let at = Instant::now();
                    dec.feed_slice(&buf[..k], |m| {
                        if let Ok(HostToDongle::Send(req)) = m
                            && let Some(mac) = watch(&req)
                        {
                            let _ = seen.send((mac, at));
                        }
                    });
                    if to_twin.send(buf[..k].to_vec()).is_err() {
                        return;
                    }
                }
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn run(
    mut twin: Twin,
    links: Vec<PathBuf>,
    ctl: std_mpsc::Receiver<Ctl>,
    watch: Watch,
    seen: mpsc::UnboundedSender<(Mac, Instant)>,
    rx_frames: Arc<AtomicU64>,
    rx_kinds: RxKinds,
    clock: Arc<(Instant, AtomicU64)>,
) {
    let n = links.len();
    let mut rx_dec: Vec<FrameDecoder<DongleToHost>> = (0..n).map(|_| FrameDecoder::new()).collect();
    let mut ptys: Vec<Pty> = links.iter().map(|l| open_pty(l)).collect();
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut masters = Vec::new();
    let mut from_station = Vec::new();
    let mut readers = Vec::new();
    for p in &ptys {
        let m = Arc::new(std::sync::Mutex::new(p.master.try_clone().ok()));
        let (tx, rx) = std_mpsc::channel();
        let (m2, s2, seen2) = (m.clone(), stop.clone(), seen.clone());
        readers.push(std::thread::spawn(move || reader(m2, s2, watch, seen2, tx)));
        masters.push(m);
        from_station.push(rx);
    }
    let mut outs: Vec<Vec<u8>> = vec![Vec::new(); n];
    let start = Instant::now();
    let sim0 = twin.now_us();
    loop {
        match ctl.try_recv() {
            Ok(Ctl::Unplug(d)) if d < n => {
                // The old pty closes once the new one is in place.
                ptys[d] = open_pty(&links[d]);
                if let Ok(mut m) = masters[d].lock() {
                    *m = ptys[d].master.try_clone().ok();
                }
                while from_station[d].try_recv().is_ok() {}
                twin.unplug(d);
                outs[d].clear();
            }
            Ok(Ctl::Unplug(_)) => {}
            Ok(Ctl::Stop) | Err(std_mpsc::TryRecvError::Disconnected) => break,
            Err(std_mpsc::TryRecvError::Empty) => {}
        }
        std::thread::sleep(Duration::from_micros(100));
        // Station → dongles.
        for (d, rx) in from_station.iter().enumerate() {
            while let Ok(bytes) = rx.try_recv() {
                twin.write_serial(d, &bytes);
            }
        }
        // Real time.
        let target = sim0 + start.elapsed().as_micros() as u64;
        twin.step_until(target);
        clock.1.store(twin.now_us() - sim0, Ordering::Relaxed);
        // Dongles → station.
        for d in 0..n {
            let fresh = twin.take_serial(d);
            rx_frames.fetch_add(
                fresh.iter().filter(|&&b| b == 0).count() as u64,
                Ordering::Relaxed,
            );
            if let Ok(mut kinds) = rx_kinds.lock() {
                rx_dec[d].feed_slice(&fresh, |m| {
                    if let Ok(DongleToHost::Received { src, payload, .. }) = m
                        && let Some(&k) = payload.get(1)
                    {
                        *kinds.entry((src, k)).or_default() += 1;
                    }
                });
            }
            let out = &mut outs[d];
            out.extend_from_slice(&fresh);
            if out.len() > 1 << 20 {
                let excess = out.len() - (1 << 20);
                out.drain(..excess);
            }
            while !out.is_empty() {
                match nix::unistd::write(&ptys[d].master, out) {
                    Ok(0) | Err(_) => break,
                    Ok(k) => {
                        out.drain(..k);
                    }
                }
            }
        }
    }
    stop.store(true, Ordering::Relaxed);
    for r in readers {
        let _ = r.join();
    }
}
