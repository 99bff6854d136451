//! What the station refuses from an attacker without the swarm key, played through the
//! station's own dongle line: the test is the dongle, and every frame the attacker's
//! transmitter puts on the air reaches the station as the dongle's `Received` from the
//! attacker's MAC. The attacker relays and replays authentic frames (it holds no key); the
//! blimps' frames come from their roster MACs. Each test also delivers authentic frames on
//! the same path and sees them accepted (a positive control).

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use std::path::Path;
use std::time::Duration;

use mochi_api::SwarmSnapshot;
use mochi_link::{FramedLink, Incoming};
use mochi_proto::auth::{Key, open, seal};
use mochi_proto::ids::Mac;
use mochi_proto::radio::MAX_RADIO_FRAME;
use mochi_proto::serial::{DongleToHost, Hello, HostToDongle, Payload};
use mochi_station::fake::FakeBlimp;
use mochi_station::link::RadioRx;
use mochi_station::native::{NativeLink, NativeOptions};
use mochi_station::swarm::Command;
use mochi_station::{Station, StationOptions};
use tokio::io::DuplexStream;
use tokio::sync::mpsc;

type Dongle = FramedLink<DongleToHost, HostToDongle>;

const ATTACKER: Mac = Mac([0x02, 0xa7, 0x7a, 0xc0, 0, 1]);
const DONGLE: Mac = Mac([2, 0xd0, 0, 0, 0, 1]);
const EPOCH: u32 = 7;

fn key() -> Key {
    Key::new([0x42; 32])
}

/// A station on roster blimps 1 and 2, its driver on a duplex whose other end is returned;
/// `state`: the station's state directory (epoch and replay floors).
fn station(state: Option<&Path>, epoch: u32) -> (Station, Dongle) {
    let (ours, theirs) = tokio::io::duplex(1 << 16);
    let mut once: Option<DuplexStream> = Some(ours);
    let opts = NativeOptions {
        stats_every: Duration::from_millis(100),
        ..Default::default()
    };
    let mut link =
        NativeLink::from_streams("test".into(), move || once.take(), key(), 1, epoch, opts);
    if let Some(dir) = state {
        link = link.with_epoch_dir(dir.to_path_buf());
    }
    let st = Station::spawn(
        StationOptions::new(common::roster(2, common::short_name), epoch),
        Box::new(link),
    );
    (st, FramedLink::from_stream(theirs))
}

fn sealed(rx: &RadioRx) -> Vec<u8> {
    let mut buf = [0u8; MAX_RADIO_FRAME];
    let n = seal(&key(), &rx.header, &rx.body, &mut buf).unwrap();
    buf[..n].to_vec()
}

/// The dongle hears `frame` from `src`.
async fn hear(d: &mut Dongle, src: Mac, frame: &[u8]) {
    d.send(&DongleToHost::Received {
        src,
        rssi: -50,
        payload: Payload::from_slice(frame).unwrap(),
    })
    .await
    .unwrap();
}

/// Answer the driver like a dongle for `ms`; returns the radio frames it sent.
async fn serve(d: &mut Dongle, ms: u64) -> Vec<Vec<u8>> {
    let mut sent = vec![];
    let until = tokio::time::Instant::now() + Duration::from_millis(ms);
    loop {
        let m = tokio::select! {
            m = d.recv() => m,
            _ = tokio::time::sleep_until(until) => return sent,
        };
        match m {
            Ok(Incoming::Frame(HostToDongle::HelloRequest)) => {
                d.send(&DongleToHost::Hello(Hello {
                    proto_major: mochi_proto::version::PROTO_MAJOR,
                    proto_minor: mochi_proto::version::PROTO_MINOR,
                    fw_version: (0, 1, 0),
                    mac: DONGLE,
                    channel: 1,
                    peer_slots: 19,
                }))
                .await
                .unwrap();
            }
            Ok(Incoming::Frame(HostToDongle::Send(req))) => sent.push(req.payload.to_vec()),
            Ok(_) => {}
            Err(_) => return sent,
        }
    }
}

async fn snapshot(st: &Station) -> SwarmSnapshot {
    let (notes, _keep) = mpsc::channel(16);
    let me = st.handle.register(notes).await;
    let v = st.handle.request(me, Command::Snapshot).await.unwrap();
    serde_json::from_value(v).unwrap()
}

async fn events(st: &Station) -> String {
    let (notes, _keep) = mpsc::channel(16);
    let me = st.handle.register(notes).await;
    st.handle
        .request(me, Command::Events { since_ms: 0 })
        .await
        .unwrap()
        .to_string()
}

#[tokio::test(flavor = "current_thread")]
async fn relayed_frames_of_a_roster_blimp_never_make_a_phantom() {
    let (st, mut d) = station(None, EPOCH);
    serve(&mut d, 100).await;
    let mut b1 = FakeBlimp::new(1);
    // The real blimp is heard; the attacker records its frames.
    let mut recorded = vec![];
    for _ in 0..5 {
        let f = sealed(&b1.heartbeat());
        hear(&mut d, b1.mac, &f).await;
        recorded.push(f);
    }
    // A fresh heartbeat the station's dongle missed, and the old ones, relayed by the
    // attacker from its own MAC.
    let fresh = sealed(&b1.heartbeat());
    hear(&mut d, ATTACKER, &fresh).await;
    for f in &recorded {
        hear(&mut d, ATTACKER, f).await;
    }
    serve(&mut d, 200).await;
    let s = snapshot(&st).await;
    let macs: Vec<&str> = s.blimps.iter().map(|b| b.mac.as_str()).collect();
    assert_eq!(
        s.blimps.len(),
        2,
        "no unknown blimp for a roster id: {macs:?}"
    );
    assert!(s.blimps.iter().all(|b| b.known));
    let b = &s.blimps[0];
    assert_eq!(b.link.rejects.wrong_mac, 6, "{:?}", b.link.rejects);
    assert!(b.online);
    let ev = events(&st).await;
    assert_eq!(
        ev.matches("wrong_sender_mac").count(),
        1,
        "one security event per 10 s: {ev}"
    );
    assert!(
        ev.contains("6 authentic frame(s)") || ev.contains("1 authentic frame(s)"),
        "{ev}"
    );
    assert!(!ev.contains("unknown_blimp"), "{ev}");

    // Positive controls: the blimp's next frame from its own MAC is accepted, and an
    // authentic heartbeat of an id outside the roster still makes an unknown blimp appear,
    // whoever carries it.
    let rx_before = b.link.rx_frames;
    hear(&mut d, b1.mac, &sealed(&b1.heartbeat())).await;
    let mut b9 = FakeBlimp::new(9);
    hear(&mut d, ATTACKER, &sealed(&b9.heartbeat())).await;
    serve(&mut d, 200).await;
    let s = snapshot(&st).await;
    assert_eq!(s.blimps[0].link.rx_frames, rx_before + 1);
    assert_eq!(s.blimps.len(), 3);
    assert!(!s.blimps[2].known);
    assert_eq!(s.blimps[2].mac, ATTACKER.to_string());
    st.shutdown();
}

#[tokio::test(flavor = "current_thread")]
async fn the_stations_own_frames_sent_back_are_refused_as_reflected() {
    let (st, mut d) = station(None, EPOCH);
    serve(&mut d, 100).await;
    let mut b1 = FakeBlimp::new(1);
    hear(&mut d, b1.mac, &sealed(&b1.heartbeat())).await;
    // Whatever the station sends (its StationHello, the Ack to a new blimp epoch...).
    let sent = serve(&mut d, 1200).await;
    assert!(!sent.is_empty(), "the station sent frames");
    let (h, _) = open(&key(), &sent[0]).unwrap();
    assert_eq!(h.epoch, EPOCH);
    // The attacker sends them back, from its MAC and from the station's own dongle's.
    for f in &sent {
        hear(&mut d, ATTACKER, f).await;
        hear(&mut d, DONGLE, f).await;
    }
    // One of the station's frames with its epoch raised would be a "reboot": an attacker
    // cannot seal it, but the reflected one must not count as a blimp either.
    let after = serve(&mut d, 300).await;
    for f in &after {
        let (h, _) = open(&key(), f).unwrap();
        assert_eq!(h.epoch, EPOCH, "reflections do not bump the station epoch");
        assert_ne!(h.dst, 0, "nothing is addressed to radio id 0");
    }
    let s = snapshot(&st).await;
    assert_eq!(s.blimps.len(), 2, "no blimp with id 0");
    assert_eq!(
        s.links[0].rejects.reflected,
        2 * sent.len() as u64,
        "{:?}",
        s.links[0].rejects
    );
    assert_eq!(
        s.links[0].rejects_by_id.get(&0).map(|c| c.reflected),
        Some(2 * sent.len() as u64)
    );
    assert_eq!(
        s.blimps[0].link.rejects.total(),
        0,
        "not charged to any blimp"
    );
    // Positive control: the blimp's own frames on the same path are accepted.
    let rx = s.blimps[0].link.rx_frames;
    hear(&mut d, b1.mac, &sealed(&b1.telemetry())).await;
    serve(&mut d, 200).await;
    assert_eq!(snapshot(&st).await.blimps[0].link.rx_frames, rx + 1);
    st.shutdown();
}

#[tokio::test(flavor = "current_thread")]
async fn forged_frames_count_on_the_link_and_the_claimed_id_not_on_the_blimp() {
    let (st, mut d) = station(None, EPOCH);
    serve(&mut d, 100).await;
    let mut b1 = FakeBlimp::new(1);
    hear(&mut d, b1.mac, &sealed(&b1.heartbeat())).await;
    // Forged in blimp 1's name, from its own MAC (spoofed) and from the attacker's.
    let mut forged = sealed(&b1.telemetry());
    let last = forged.len() - 1;
    forged[last] ^= 1;
    hear(&mut d, b1.mac, &forged).await;
    hear(&mut d, ATTACKER, &forged).await;
    // Truncated.
    hear(&mut d, ATTACKER, &forged[..20]).await;
    // Replayed from the blimp's own MAC (a spoofed MAC): counted on the blimp, after
    // authentication.
    let hb = sealed(&b1.heartbeat());
    hear(&mut d, b1.mac, &hb).await;
    hear(&mut d, b1.mac, &hb).await;
    serve(&mut d, 200).await;
    let s = snapshot(&st).await;
    let l = &s.links[0];
    assert_eq!(
        (l.rejects.bad_tag, l.rejects.malformed),
        (2, 1),
        "{:?}",
        l.rejects
    );
    assert_eq!(l.rejects_by_id.get(&1).map(|c| c.bad_tag), Some(2));
    let b = &s.blimps[0].link;
    assert_eq!(
        b.rejects.bad_tag, 0,
        "pre-auth causes are never the blimp's"
    );
    assert_eq!(b.rejects.replayed, 1, "{:?}", b.rejects);
    assert_eq!(b.rx_frames, 2, "the heartbeats it sent, once each");
    st.shutdown();
}

#[tokio::test(flavor = "current_thread")]
async fn a_station_restart_does_not_reopen_the_replay_window() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let mut b1 = FakeBlimp::new(1);
    let mut recorded = vec![];
    {
        let (st, mut d) = station(Some(&state), EPOCH);
        serve(&mut d, 100).await;
        for _ in 0..5 {
            let f = sealed(&b1.heartbeat());
            hear(&mut d, b1.mac, &f).await;
            recorded.push(f);
        }
        // The driver persists the floors (at least once a stats period).
        serve(&mut d, 400).await;
        assert_eq!(snapshot(&st).await.blimps[0].link.rx_frames, 5);
        st.shutdown();
    }
    assert!(state.join(mochi_station::native::FLOORS_FILE).exists());
    let (st, mut d) = station(Some(&state), EPOCH + 1);
    serve(&mut d, 100).await;
    // Replayed from the blimp's own (spoofed) MAC before its next fresh frame.
    for f in &recorded {
        hear(&mut d, b1.mac, f).await;
    }
    serve(&mut d, 200).await;
    let s = snapshot(&st).await;
    assert_eq!(
        s.blimps[0].link.rx_frames, 0,
        "nothing recorded is accepted"
    );
    assert_eq!(
        s.blimps[0].link.rejects.replayed, 5,
        "{:?}",
        s.blimps[0].link.rejects
    );
    assert!(!s.blimps[0].online);
    // Positive control: the blimp's next fresh frame is.
    hear(&mut d, b1.mac, &sealed(&b1.heartbeat())).await;
    serve(&mut d, 200).await;
    let s = snapshot(&st).await;
    assert_eq!(s.blimps[0].link.rx_frames, 1);
    assert!(s.blimps[0].online);
    st.shutdown();
}
