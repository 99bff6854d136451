//! The twin on real pseudo-terminals, opened by mochi-link's serial code.

use mochi_link::{DongleLink, Incoming};
use mochi_proto::auth::{Key, open};
use mochi_proto::radio::Body;
use mochi_proto::serial::DongleToHost;
use mochi_sim::pty::{PtyControl, PtyServer};
use mochi_sim::{Twin, TwinConfig};
use std::collections::BTreeSet;
use std::time::Duration;

const KEY: [u8; 32] = [9; 32];

async fn heartbeats(link: &mut DongleLink, want: usize, within: Duration) -> BTreeSet<u8> {
    let key = Key::new(KEY);
    let mut seen = BTreeSet::new();
    let _ = tokio::time::timeout(within, async {
        while seen.len() < want {
            match link.recv().await {
                Ok(Incoming::Frame(DongleToHost::Received { payload, .. })) => {
                    if let Ok((h, Body::Heartbeat(_))) = open(&key, &payload) {
                        seen.insert(h.src);
                    }
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
    })
    .await;
    seen
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pty_twin_serves_heartbeats_and_survives_an_unplug() {
    let dir = tempfile::tempdir().unwrap();
    let link_path = dir.path().join("dongle0");
    let twin = Twin::new(TwinConfig {
        blimps: 6,
        key: Some(KEY),
        seed: 3,
        ..TwinConfig::default()
    });
    let mut server = PtyServer::new(twin, std::slice::from_ref(&link_path)).unwrap();
    server.speed = 4.0;
    let dev = server.devices();
    assert_eq!(dev.len(), 1);
    assert_eq!(std::fs::read_link(&link_path).unwrap(), dev[0].path);
    let (ctl, rx) = tokio::sync::mpsc::channel(4);
    let (notes_tx, mut notes) = tokio::sync::mpsc::unbounded_channel();
    let task = tokio::spawn(server.serve(rx, move |d| {
        let _ = notes_tx.send(d.to_vec());
    }));

    let mut link = DongleLink::open_serial(&link_path, 115_200).unwrap();
    let hello = link.hello(Duration::from_secs(3)).await.unwrap();
    assert_eq!(hello.peer_slots, 19);
    let seen = heartbeats(&mut link, 6, Duration::from_secs(10)).await;
    assert_eq!(seen.len(), 6, "{seen:?}");

    // Unplug: the open port dies, a new pty appears behind the same link.
    ctl.send(PtyControl::Unplug(None)).await.unwrap();
    let after = notes.recv().await.unwrap();
    assert_ne!(after[0].path, dev[0].path);
    let gone = tokio::time::timeout(Duration::from_secs(3), async {
        loop {
            if link.recv().await.is_err() {
                break;
            }
        }
    })
    .await;
    assert!(gone.is_ok(), "old port still alive after unplug");
    assert_eq!(std::fs::read_link(&link_path).unwrap(), after[0].path);
    let mut link = DongleLink::open_serial(&link_path, 115_200).unwrap();
    link.hello(Duration::from_secs(3)).await.unwrap();
    let seen = heartbeats(&mut link, 6, Duration::from_secs(10)).await;
    assert_eq!(seen.len(), 6);

    ctl.send(PtyControl::Stop).await.unwrap();
    let twin = task.await.unwrap().unwrap();
    assert!(twin.now_us() > 0);
    assert!(!link_path.exists(), "link removed at a clean end");
}
