//! Done-when test of the twin: `mochi sim --pty --blimps 12` is opened through mochi-link
//! like a real dongle; 12 blimps' heartbeats and telemetry arrive sealed with the swarm key;
//! the twin survives a SIGUSR1 unplug (new pty behind the same symlink, `Hello` again).

mod station_common;

use mochi_link::{DongleLink, Incoming};
use mochi_proto::auth::open;
use mochi_proto::radio::Body;
use mochi_proto::serial::DongleToHost;
use nix::sys::signal::Signal;
use std::collections::BTreeSet;
use std::io::{BufRead, BufReader};
use std::process::Stdio;
use std::time::{Duration, Instant};

use station_common::{Proc, mochi_cmd, poll};

/// Collects (heartbeat sources, telemetry sources) until both hold `want` blimps.
async fn listen(
    link: &mut DongleLink,
    key: &mochi_proto::auth::Key,
    want: usize,
) -> (BTreeSet<u8>, BTreeSet<u8>) {
    let mut hb = BTreeSet::new();
    let mut tm = BTreeSet::new();
    let _ = tokio::time::timeout(Duration::from_secs(20), async {
        while hb.len() < want || tm.len() < want {
            match link.recv().await {
                Ok(Incoming::Frame(DongleToHost::Received { payload, .. })) => {
                    match open(key, &payload) {
                        Ok((h, Body::Heartbeat(_))) => {
                            hb.insert(h.src);
                        }
                        Ok((h, Body::Telemetry(_))) => {
                            tm.insert(h.src);
                        }
                        _ => {}
                    }
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
    })
    .await;
    (hb, tm)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sim_pty_twelve_blimps_then_unplug() {
    let dir = tempfile::tempdir().unwrap();
    let key_path = dir.path().join("swarm.key");
    let link_path = dir.path().join("dongle");
    let mut child = mochi_cmd()
        .args([
            "sim", "--pty", "--blimps", "12", "--speed", "3", "--seed", "4",
        ])
        .arg("--key")
        .arg(&key_path)
        .arg("--link")
        .arg(&link_path)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let sim = Proc(child);
    let lines = std::thread::spawn(move || {
        BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
            .collect::<Vec<String>>()
    });
    poll("the twin's pty", Duration::from_secs(20), || {
        std::fs::read_link(&link_path).is_ok()
    });

    // The key file was created 0600 and the blimps use it.
    let key = mochi_link::keyfile::load(&key_path).unwrap();
    let mut link = DongleLink::open_serial(&link_path, 115_200).unwrap();
    let hello = link.hello(Duration::from_secs(5)).await.unwrap();
    assert_eq!(hello.peer_slots, 19);
    let (hb, tm) = listen(&mut link, &key, 12).await;
    let all: BTreeSet<u8> = (1..=12).collect();
    assert_eq!(hb, all, "heartbeats");
    assert_eq!(tm, all, "telemetry");

    // SIGUSR1: the port goes away and a new one appears behind the same link.
    let before = std::fs::read_link(&link_path).unwrap();
    sim.signal(Signal::SIGUSR1);
    let dead = tokio::time::timeout(Duration::from_secs(5), async {
        while link.recv().await.is_ok() {}
    })
    .await;
    assert!(dead.is_ok(), "old port still alive after SIGUSR1");
    drop(link);
    // The new pty may reuse the old device number, so the symlink's target need not change:
    // what counts is that the same path opens again and a (rebooted) dongle answers on it.
    let t = Instant::now();
    let mut link = loop {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "no dongle behind {} after the unplug (was {})",
            link_path.display(),
            before.display()
        );
        if let Ok(mut l) = DongleLink::open_serial(&link_path, 115_200)
            && l.hello(Duration::from_secs(1)).await.is_ok()
        {
            break l;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    let (hb, _) = listen(&mut link, &key, 12).await;
    assert_eq!(hb, all, "heartbeats after the unplug");

    // Ctrl-C (SIGINT) ends it cleanly and removes the link.
    drop(link);
    sim.signal(Signal::SIGINT);
    let mut sim = sim;
    let status = sim.0.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let out = lines.join().unwrap();
    assert!(
        out.iter().any(|l| l.contains("created a new swarm key")),
        "{out:?}"
    );
    assert!(
        out.iter().any(|l| l.starts_with("dongle 0: /dev/pts/")),
        "{out:?}"
    );
    assert!(!link_path.exists());
}
