//! A soak of the whole system (a bench binary, not a timed test): the twin's 100 blimps
//! behind `mochi sim --pty`, a real `mochi station` on that pty with its recording on, and
//! three scripted API clients, for a duration given on the command line (default 10 min).
//! Every 10 s it prints one row: the station's resident memory and CPU, the twin's CPU,
//! blimps online, radio loss (the mean of the blimps' `rx_loss`), drops, API latency (the
//! poller's snapshots, p50 / p99 / max of the window) and the scripted work done.
//!
//! The clients: `console` subscribes to snapshots at 10 Hz with events (as the console
//! does); `poller` asks `swarm.snapshot` every 200 ms (the latency column); `script` reads a
//! parameter of five blimps, sets one on one blimp (not committed) and takes, drives and
//! releases one blimp in Manual, every 2 s.
//!
//! `cargo bench -p mochi --bench soak -- --duration 3600` (seconds; `MOCHI_SOAK_SECS` also).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use mochi_api::Client;
use mochi_api::methods::{ParamGetParams, ParamSetParams};
use tokio::sync::Mutex;

const BLIMPS: usize = 100;
const EVERY: Duration = Duration::from_secs(10);

fn duration() -> Duration {
    let args: Vec<String> = std::env::args().collect();
    let from_args = args.iter().enumerate().find_map(|(k, a)| {
        a.strip_prefix("--duration=")
            .map(str::to_string)
            .or_else(|| {
                (a == "--duration")
                    .then(|| args.get(k + 1).cloned())
                    .flatten()
            })
    });
    let secs = from_args
        .or_else(|| std::env::var("MOCHI_SOAK_SECS").ok())
        .and_then(|s| s.parse::<u64>().ok())
        .unwrap_or(600);
    Duration::from_secs(secs)
}

/// (resident MB, user+system CPU seconds) of process `pid`.
fn proc_usage(pid: u32) -> (f64, f64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let rss = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0);
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command name (which is in parentheses): utime and stime are the
    // 12th and 13th of them, in clock ticks (100 per second on Linux).
    let cpu = stat
        .rsplit_once(')')
        .map(|(_, rest)| {
            let f: Vec<&str> = rest.split_whitespace().collect();
            let t = |k: usize| f.get(k).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
            (t(11) + t(12)) / 100.0
        })
        .unwrap_or(0.0);
    (rss, cpu)
}

fn roster(path: &Path) {
    let mut s = String::from("swarm = 1\n");
    for i in 0..BLIMPS {
        s.push_str(&format!(
            "\n[[blimp]]\nname = \"b{:03}\"\nid = {}\nmac = \"02:4d:42:00:{:02x}:{:02x}\"\nchannel = 1\n",
            i + 1,
            i + 1,
            i >> 8,
            i & 0xff
        ));
    }
    std::fs::write(path, s).expect("write the roster");
}

struct Kill(Child);

impl Drop for Kill {
    fn drop(&mut self) {
        // SIGTERM lets the station close its recording.
        let _ = Command::new("kill").arg(self.0.id().to_string()).status();
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(10) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn(args: &[&str], log: &Path) -> Kill {
    let out = std::fs::File::create(log).expect("log file");
    let err = out.try_clone().expect("log file");
    Kill(
        Command::new(env!("CARGO_BIN_EXE_mochi"))
            .args(args)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .expect("start mochi"),
    )
}

fn wait_for(p: &Path, what: &str) {
    let t = Instant::now();
    while !p.exists() {
        assert!(t.elapsed() < Duration::from_secs(60), "no {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[derive(Default)]
struct Window {
    lat: Mutex<Vec<Duration>>,
    errors: AtomicU64,
    script_ok: AtomicU64,
    script_failed: AtomicU64,
    notes: AtomicU64,
}

fn main() {
    let dur = duration();
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let p = |s: &str| d.join(s).display().to_string();
    roster(&d.join("swarm.toml"));
    std::fs::create_dir_all(d.join("rec")).expect("rec dir");
    let sim = spawn(
        &[
            "sim",
            "--pty",
            "--blimps",
            "100",
            "--link",
            &p("dongle"),
            "--key",
            &p("swarm.key"),
        ],
        &d.join("sim.log"),
    );
    wait_for(&d.join("dongle"), "pty from mochi sim");
    let station = spawn(
        &[
            "station",
            "--port",
            &p("dongle"),
            "--socket",
            &p("s.sock"),
            "--roster",
            &p("swarm.toml"),
            "--key",
            &p("swarm.key"),
            "--state-dir",
            &p("state"),
            "--record-dir",
            &p("rec"),
        ],
        &d.join("station.log"),
    );
    wait_for(&d.join("s.sock"), "station socket");
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(soak(
        dur,
        PathBuf::from(p("s.sock")),
        station.0.id(),
        sim.0.id(),
        d.join("rec"),
    ));
    drop(station);
    drop(sim);
    let rec: u64 = std::fs::read_dir(d.join("rec"))
        .map(|r| {
            r.flatten()
                .filter_map(|e| e.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0);
    println!("recording closed: {:.1} MB", rec as f64 / 1e6);
}

async fn soak(dur: Duration, sock: PathBuf, station: u32, sim: u32, rec: PathBuf) {
    let w = Arc::new(Window::default());
    let (console, mut notes) = Client::connect(&sock).await.expect("connect");
    console.hello("console").await.expect("hello");
    console.subscribe(10.0, true).await.expect("subscribe");
    let wn = w.clone();
    tokio::spawn(async move {
        while notes.recv().await.is_some() {
            wn.notes.fetch_add(1, Ordering::Relaxed);
        }
    });
    // Wait for the swarm.
    let t = Instant::now();
    loop {
        let s = console.snapshot().await.expect("snapshot");
        let on = s.blimps.iter().filter(|b| b.online).count();
        if on >= BLIMPS || t.elapsed() > Duration::from_secs(60) {
            eprintln!(
                "{on} blimps online after {:.1} s",
                t.elapsed().as_secs_f64()
            );
            break;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let (poller, _n) = Client::connect(&sock).await.expect("connect");
    poller.hello("poller").await.expect("hello");
    let wp = w.clone();
    tokio::spawn(async move {
        let mut iv = tokio::time::interval(Duration::from_millis(200));
        loop {
            iv.tick().await;
            let t0 = Instant::now();
            match poller.snapshot().await {
                Ok(_) => wp.lat.lock().await.push(t0.elapsed()),
                Err(_) => {
                    wp.errors.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    });
    let (script, _n2) = Client::connect(&sock).await.expect("connect");
    script.hello("script").await.expect("hello");
    let ws = w.clone();
    tokio::spawn(async move {
        let mut iv = tokio::time::interval(Duration::from_secs(2));
        let mut k = 0usize;
        loop {
            iv.tick().await;
            k += 1;
            let five: Vec<String> = (0..5)
                .map(|j| format!("b{:03}", (k * 5 + j) % BLIMPS + 1))
                .collect();
            let one = format!("b{:03}", k % BLIMPS + 1);
            let get = script
                .call::<mochi_api::methods::ParamGet>(&ParamGetParams {
                    blimps: five,
                    names: Some(vec!["kpz".into()]),
                })
                .await;
            let mut values = serde_json::Map::new();
            values.insert("kpz".into(), serde_json::json!(0.5 + (k % 4) as f64 * 0.1));
            let set = script
                .param_set(&ParamSetParams {
                    blimps: vec![one.clone()],
                    values,
                    commit: false,
                })
                .await;
            let manual = async {
                script.take_manual(&one).await?;
                script
                    .manual_input(&mochi_api::methods::ManualInputParams {
                        blimp: one.clone(),
                        height: 1.5,
                        ..Default::default()
                    })
                    .await?;
                script
                    .release_manual(&one, Some(mochi_api::Mode::Auto))
                    .await
            }
            .await;
            for ok in [get.is_ok(), set.is_ok_and(|r| r.all_ok()), manual.is_ok()] {
                if ok {
                    ws.script_ok.fetch_add(1, Ordering::Relaxed);
                } else {
                    ws.script_failed.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    });

    println!(
        "| t s | station RSS MB | station CPU % | twin CPU % | online | rx loss % | drops api/link | snapshot p50 ms | p99 ms | max ms | errors | script ok/failed | notes/s | recording MB |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let start = Instant::now();
    let (_, mut st_cpu) = proc_usage(station);
    let (_, mut sim_cpu) = proc_usage(sim);
    let mut last = Instant::now();
    while start.elapsed() < dur {
        tokio::time::sleep(EVERY).await;
        let dt = last.elapsed().as_secs_f64();
        last = Instant::now();
        let (rss, cpu) = proc_usage(station);
        let (_, scpu) = proc_usage(sim);
        let s = console.snapshot().await;
        let (online, loss, drops) = match &s {
            Ok(s) => {
                let on = s.blimps.iter().filter(|b| b.online).count();
                let loss = s
                    .blimps
                    .iter()
                    .map(|b| f64::from(b.link.rx_loss))
                    .sum::<f64>()
                    / s.blimps.len().max(1) as f64;
                (
                    on,
                    loss * 100.0,
                    format!("{}/{}", s.drops.api, s.drops.link_rx + s.drops.link_tx),
                )
            }
            Err(_) => (0, f64::NAN, "-".into()),
        };
        let mut lat = std::mem::take(&mut *w.lat.lock().await);
        lat.sort();
        let q = |p: f64| {
            lat.get(((lat.len().max(1) - 1) as f64 * p).round() as usize)
                .map_or(f64::NAN, |d| d.as_secs_f64() * 1e3)
        };
        let rec: u64 = std::fs::read_dir(&rec)
            .map(|r| {
                r.flatten()
                    .filter_map(|e| e.metadata().ok())
                    .map(|m| m.len())
                    .sum()
            })
            .unwrap_or(0);
        println!(
            "| {:.0} | {rss:.1} | {:.1} | {:.1} | {online} | {loss:.2} | {drops} | {:.2} | {:.2} | {:.2} | {} | {}/{} | {:.0} | {:.1} |",
            start.elapsed().as_secs_f64(),
            (cpu - st_cpu) / dt * 100.0,
            (scpu - sim_cpu) / dt * 100.0,
            q(0.5),
            q(0.99),
            q(1.0),
            w.errors.swap(0, Ordering::Relaxed),
            w.script_ok.swap(0, Ordering::Relaxed),
            w.script_failed.swap(0, Ordering::Relaxed),
            w.notes.swap(0, Ordering::Relaxed) as f64 / dt,
            rec as f64 / 1e6,
        );
        st_cpu = cpu;
        sim_cpu = scpu;
    }
}
