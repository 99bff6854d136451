//! The residual replay window after a blimp reboot is closed (docs/protocol.md, "Residual
//! risks"): a blimp reboots with its replay window restored from the persisted floor; the
//! first heartbeat of its new epoch makes the station's native driver start a new station
//! epoch (persisted first, `max(stored + 1, Unix seconds)`), and the swarm state sends the
//! blimp a frame in it at once; from then on the blimp refuses every station frame
//! recorded before its reboot.
//!
//! The dongle here is played by the test over an in-memory duplex, so every sealed byte
//! the station writes is seen, and the blimp's receive side is mochi-proto's own
//! `ReplayWindow`, as in the firmware.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use std::path::Path;
use std::time::Duration;

use mochi_link::{FramedLink, Incoming};
use mochi_proto::auth::{Key, OpenError, ReplayError, ReplayWindow, open, open_checked, seal};
use mochi_proto::radio::MAX_RADIO_FRAME;
use mochi_proto::serial::{DongleToHost, Hello, HostToDongle, Payload};
use mochi_station::config::Roster;
use mochi_station::fake::FakeBlimp;
use mochi_station::native::{NativeLink, NativeOptions};
use mochi_station::swarm::{Command, parse_mode};
use mochi_station::{Station, StationOptions};
use tokio::io::DuplexStream;
use tokio::sync::mpsc;

type Dongle = FramedLink<DongleToHost, HostToDongle>;

fn key() -> Key {
    Key::new([0x42; 32])
}

const START_EPOCH: u32 = 7;

fn roster() -> Roster {
    common::roster(1, common::short_name)
}

/// The station's native driver on one end of a duplex; the test holds the other end.
fn station(state: &Path) -> (Station, Dongle) {
    let (ours, theirs) = tokio::io::duplex(1 << 16);
    let mut once: Option<DuplexStream> = Some(ours);
    let link = NativeLink::from_streams(
        "test".into(),
        move || once.take(),
        key(),
        1,
        START_EPOCH,
        NativeOptions::default(),
    )
    .with_epoch_dir(state.to_path_buf());
    let st = Station::spawn(StationOptions::new(roster(), START_EPOCH), Box::new(link));
    (st, FramedLink::from_stream(theirs))
}

/// Answer the driver like a dongle until it sends a radio frame; returns the sealed frame.
async fn next_sent(d: &mut Dongle) -> Vec<u8> {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(10), d.recv())
            .await
            .expect("the station sent nothing")
            .expect("link");
        match m {
            Incoming::Frame(HostToDongle::HelloRequest) => {
                d.send(&DongleToHost::Hello(Hello {
                    proto_major: mochi_proto::version::PROTO_MAJOR,
                    proto_minor: 0,
                    fw_version: (0, 1, 0),
                    mac: mochi_proto::ids::Mac([2, 0xd0, 0, 0, 0, 1]),
                    channel: 1,
                    peer_slots: 19,
                }))
                .await
                .unwrap();
            }
            Incoming::Frame(HostToDongle::Send(req)) => return req.payload.to_vec(),
            _ => {}
        }
    }
}

async fn hear(d: &mut Dongle, b: &mut FakeBlimp) {
    let rx = b.heartbeat();
    let mut buf = [0u8; MAX_RADIO_FRAME];
    let n = seal(&key(), &rx.header, &rx.body, &mut buf).unwrap();
    d.send(&DongleToHost::Received {
        src: rx.mac,
        rssi: -40,
        payload: Payload::from_slice(&buf[..n]).unwrap(),
    })
    .await
    .unwrap();
}

/// The next frame the station seals in an epoch above `old` (frames still sealed in `old`,
/// e.g. retransmissions already queued, are skipped).
async fn next_sent_above(d: &mut Dongle, old: u32) -> Vec<u8> {
    loop {
        let f = next_sent(d).await;
        let (h, _) = open(&key(), &f).expect("authentic");
        if h.epoch > old {
            return f;
        }
    }
}

fn stored_epoch(state: &Path) -> u32 {
    std::fs::read_to_string(state.join("station.epoch"))
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

#[tokio::test(flavor = "current_thread")]
async fn a_frame_recorded_before_a_blimp_reboot_is_refused_after_it() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let (st, mut dongle) = station(&state);
    let mut blimp = FakeBlimp::new(1);
    // The blimp's receive window for the station's unicast stream.
    let mut window = ReplayWindow::new();

    let (notes, _keep) = mpsc::channel(16);
    let me = st.handle.register(notes).await;

    // The link comes up (Hello) and the blimp is heard.
    tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            tokio::select! {
                _ = next_sent(&mut dongle) => {}
                _ = tokio::time::sleep(Duration::from_millis(50)) => {}
            }
            hear(&mut dongle, &mut blimp).await;
            let s = st.handle.request(me, Command::Snapshot).await.unwrap();
            if s["blimps"][0]["online"] == true {
                break;
            }
        }
    })
    .await
    .expect("the blimp never came online");
    // The station sends it a command: an attacker records the sealed frame.
    let handle = st.handle.clone();
    let cmd = tokio::spawn(async move {
        let _ = handle
            .request(
                me,
                Command::SetMode {
                    blimp: "b1".into(),
                    mode: parse_mode("auto").unwrap(),
                },
            )
            .await;
    });
    let first = tokio::time::timeout(Duration::from_secs(10), next_sent(&mut dongle))
        .await
        .expect("no command sealed");
    let (h, _) = open_checked(&key(), &first, &mut window).expect("blimp accepts it");
    assert_eq!(h.epoch, START_EPOCH);
    let recorded = first;
    cmd.abort();

    // The blimp reboots: RAM lost, the persisted floor of the station's epoch kept.
    let floor = window.floor_epoch();
    blimp.reboot();
    let mut window = ReplayWindow::with_floor(floor);
    // Without a new station epoch this is the residual risk: the restored window would
    // take the recorded frame again.
    assert!(
        open_checked(&key(), &recorded, &mut window.clone()).is_ok(),
        "precondition: the restored window accepts a replay of the current epoch"
    );

    // Its first heartbeat in the new epoch: the station bumps its epoch, persists it, and
    // sends the blimp a frame in it without being asked.
    let before = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs() as u32;
    hear(&mut dongle, &mut blimp).await;
    let fresh = tokio::time::timeout(
        Duration::from_secs(5),
        next_sent_above(&mut dongle, START_EPOCH),
    )
    .await
    .expect("the station sent nothing in a new epoch after the reboot");
    let (h, _) = open_checked(&key(), &fresh, &mut window).expect("blimp accepts the fresh frame");
    assert!(
        h.epoch > START_EPOCH && h.epoch >= before,
        "new station epoch {} (was {START_EPOCH}, clock {before})",
        h.epoch
    );
    assert_eq!(
        stored_epoch(&state),
        h.epoch,
        "the new epoch is persisted before it is used"
    );

    // The recorded frame is refused now, and so is any other frame of the old epoch.
    assert_eq!(
        open_checked(&key(), &recorded, &mut window),
        Err(OpenError::Replayed(ReplayError::OldEpoch))
    );

    // Another reboot bumps again, above the persisted value.
    let floor = window.floor_epoch();
    blimp.reboot();
    let mut window = ReplayWindow::with_floor(floor);
    hear(&mut dongle, &mut blimp).await;
    let again = tokio::time::timeout(
        Duration::from_secs(5),
        next_sent_above(&mut dongle, h.epoch),
    )
    .await
    .expect("no second bump");
    let (h2, _) = open_checked(&key(), &again, &mut window).unwrap();
    assert!(h2.epoch > h.epoch);
    assert_eq!(stored_epoch(&state), h2.epoch);
    assert_eq!(
        open_checked(&key(), &fresh, &mut window),
        Err(OpenError::Replayed(ReplayError::OldEpoch))
    );

    // The operator sees why.
    let ev = st
        .handle
        .request(me, Command::Events { since_ms: 0 })
        .await
        .unwrap()
        .to_string();
    assert!(ev.contains("rebooted"), "{ev}");
    st.shutdown();
}

#[tokio::test(flavor = "current_thread")]
async fn heartbeats_of_the_same_epoch_do_not_bump() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let (st, mut dongle) = station(&state);
    let mut blimp = FakeBlimp::new(1);
    // Bring the link up: the first HelloRequest is answered inside next_sent; nothing is
    // sent to a blimp that merely sends heartbeats, so give up after a quiet while.
    let quiet = tokio::time::timeout(Duration::from_millis(1500), async {
        loop {
            tokio::select! {
                f = next_sent(&mut dongle) => break Some(f),
                _ = tokio::time::sleep(Duration::from_millis(50)) => {}
            }
            hear(&mut dongle, &mut blimp).await;
        }
    })
    .await;
    if let Ok(Some(f)) = quiet {
        // Whatever the station chose to send, it is still in its first epoch.
        let (h, _) = mochi_proto::auth::open(&key(), &f).unwrap();
        assert_eq!(h.epoch, START_EPOCH);
    }
    assert!(
        !state.join("station.epoch").exists(),
        "no bump, so nothing persisted"
    );
    st.shutdown();
}
