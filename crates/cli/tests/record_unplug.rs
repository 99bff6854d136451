//! The recording stays one continuous file across dongle unplugs: `mochi station --port`
//! on the twin's pty (`mochi sim --pty`), ten SIGUSR1 unplugs, then SIGINT; the file holds
//! every link down and up event, and accepted radio frames before and after each unplug.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mochi_api::{Client, SwarmSnapshot};
use mochi_record::mcap;
use mochi_record::{FrameDir, FrameRecord, FrameVerdict, topics};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// A child process, killed by its own pid when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

const UNPLUGS: u32 = 10;

fn roster(n: usize) -> String {
    let mut s = String::from("swarm = 1\n");
    for i in 0..n {
        s.push_str(&format!(
            "[[blimp]]\nname = \"mochi-{:02}\"\nid = {}\nmac = \"02:4d:42:00:00:{:02x}\"\nchannel = 1\n",
            i + 1,
            i + 1,
            i
        ));
    }
    s
}

async fn wait_for(
    c: &Client,
    secs: u64,
    what: &str,
    mut f: impl FnMut(&SwarmSnapshot) -> bool,
) -> SwarmSnapshot {
    let t = Instant::now();
    loop {
        let s = c.snapshot().await.expect("snapshot");
        if f(&s) {
            return s;
        }
        assert!(
            t.elapsed() < Duration::from_secs(secs),
            "{what}: not within {secs} s: {:#?}",
            s.links
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

fn rx_frames(s: &SwarmSnapshot) -> u64 {
    s.blimps.iter().map(|b| b.link.rx_frames).sum()
}

fn only_file(dir: &Path) -> PathBuf {
    let files: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("record dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    assert_eq!(files.len(), 1, "one file for the whole run: {files:?}");
    files[0].clone()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_recording_is_continuous_across_unplugs() {
    let dir = tempfile::tempdir().expect("tempdir");
    let key = dir.path().join("swarm.key");
    let link = dir.path().join("dongle");
    let socket = dir.path().join("station.sock");
    let rec = dir.path().join("recs");
    let roster_path = dir.path().join("swarm.toml");
    std::fs::write(&roster_path, roster(3)).expect("roster");
    let bin = env!("CARGO_BIN_EXE_mochi");
    let sim = Proc(
        Command::new(bin)
            .args(["sim", "--pty", "--blimps", "3", "--seed", "5"])
            .arg("--key")
            .arg(&key)
            .arg("--link")
            .arg(&link)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn mochi sim"),
    );
    let t = Instant::now();
    while std::fs::read_link(&link).is_err() || !key.exists() {
        assert!(t.elapsed() < Duration::from_secs(20), "no pty");
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut station = Proc(
        Command::new(bin)
            .arg("station")
            .arg("--port")
            .arg(&link)
            .arg("--key")
            .arg(&key)
            .arg("--socket")
            .arg(&socket)
            .arg("--roster")
            .arg(&roster_path)
            .arg("--state-dir")
            .arg(dir.path().join("state"))
            .arg("--record-dir")
            .arg(&rec)
            .current_dir(dir.path())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn mochi station"),
    );
    let t = Instant::now();
    while std::os::unix::net::UnixStream::connect(&socket).is_err() {
        assert!(t.elapsed() < Duration::from_secs(20), "no socket");
        std::thread::sleep(Duration::from_millis(20));
    }
    let (c, _n) = Client::connect(&socket).await.expect("connect");
    c.hello("unplug-test").await.expect("hello");
    let mut s = wait_for(&c, 30, "3 blimps heard", |s| {
        s.blimps.len() == 3 && s.blimps.iter().all(|b| b.online)
    })
    .await;
    let pid = Pid::from_raw(sim.0.id() as i32);
    for k in 0..UNPLUGS {
        let before = rx_frames(&s);
        kill(pid, Signal::SIGUSR1).expect("SIGUSR1");
        wait_for(&c, 15, "reconnected", |s| {
            s.links[0].connects >= k + 2 && s.links[0].state == "up"
        })
        .await;
        // Frames flow again after the reconnect.
        s = wait_for(&c, 15, "frames after the reconnect", |s| {
            rx_frames(s) > before + 10
        })
        .await;
    }
    let live = s.recording.clone().expect("recording status");
    assert_eq!(live.state, "recording");
    kill(Pid::from_raw(station.0.id() as i32), Signal::SIGINT).expect("SIGINT");
    let t = Instant::now();
    while station.0.try_wait().expect("wait").is_none() {
        assert!(
            t.elapsed() < Duration::from_secs(15),
            "station did not stop"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let path = only_file(&rec);
    assert_eq!(path.display().to_string(), live.path.replace("./", ""));
    let bytes = std::fs::read(&path).expect("read");
    // Link events and accepted frames, in log-time order.
    let mut downs = Vec::new();
    let mut ups = Vec::new();
    let mut frames = Vec::new();
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("a finished file reads to its end");
        if m.channel.topic == topics::LINK {
            let v: serde_json::Value = serde_json::from_slice(&m.data).expect("json");
            match v["event"].as_str() {
                Some("down") => downs.push(m.log_time),
                Some("up") => ups.push(m.log_time),
                _ => {}
            }
        } else if m.channel.topic == topics::FRAMES {
            let f = FrameRecord::decode(&m.data).expect("frame");
            if f.dir == FrameDir::Rx && f.verdict == FrameVerdict::Accepted {
                frames.push(m.log_time);
            }
        }
    }
    assert!(downs.len() >= UNPLUGS as usize, "{} downs", downs.len());
    assert!(ups.len() > UNPLUGS as usize, "{} ups", ups.len());
    frames.sort_unstable();
    ups.sort_unstable();
    // For every unplug: frames between the previous up and the down, and after the next up.
    for &d in &downs {
        let prev_up = ups
            .iter()
            .copied()
            .filter(|&u| u < d)
            .max()
            .expect("an up before");
        let next_up = ups.iter().copied().find(|&u| u > d).expect("an up after");
        assert!(
            frames.iter().any(|&f| f > prev_up && f < d),
            "frames before the unplug at {d}"
        );
        assert!(
            frames.iter().any(|&f| f > next_up),
            "frames after the reconnect at {next_up}"
        );
    }
}
