//! The recording stays one continuous file across dongle unplugs: `mochi station --port`
//! on the twin's pty (`mochi sim --pty`), ten SIGUSR1 unplugs, then SIGINT; the file holds
//! every link down and up event, and accepted radio frames before and after each unplug.

mod station_common;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use mochi_api::SwarmSnapshot;
use mochi_record::mcap;
use mochi_record::{FrameDir, FrameRecord, FrameVerdict, topics};
use nix::sys::signal::Signal;
use station_common::{connect, sim_pty, wait_for};

const UNPLUGS: u32 = 10;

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
    let pty = sim_pty(3, 5, &[]);
    let rec = pty.dir.path().join("recs");
    let mut station = pty.station([OsStr::new("--record-dir"), rec.as_os_str()]);
    let c = connect(&pty.socket, "unplug-test").await;
    let mut s = wait_for(&c, 30, "3 blimps heard", |s| {
        s.blimps.len() == 3 && s.blimps.iter().all(|b| b.online)
    })
    .await;
    for k in 0..UNPLUGS {
        let before = rx_frames(&s);
        pty.sim.signal(Signal::SIGUSR1);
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
    station.signal(Signal::SIGINT);
    station.wait_exit(Duration::from_secs(15), "the station stopping");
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
