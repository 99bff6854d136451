//! A swarm of mixed firmware on the twin, in-process: one blimp speaks protocol 1.0 (it does
//! not know `StationHello` and replies to the MAC of the last station frame it accepted)
//! among blimps of the current minor, behind the real station and its native driver. The
//! station controls both kinds, the e-stop reaches and is confirmed by both, and the station
//! names the 1.0 blimp in a warning (docs/protocol.md §3, version plan).

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use mochi_api as api;
use mochi_proto::radio::{FlightState, Mode};
use mochi_sim::stream::{Pace, TwinHandle};
use mochi_sim::{Twin, TwinConfig};
use mochi_station::config::{Member, Roster};
use mochi_station::native::NativeLink;
use mochi_station::swarm::Command;
use mochi_station::{Link, Station, StationHandle, StationOptions};
use tokio::sync::mpsc;

const KEY: [u8; 32] = [0x3c; 32];
const BLIMPS: usize = 4;
/// The blimp (index) that speaks protocol 1.0.
const OLD: usize = 1;

fn name(i: usize) -> String {
    format!("mochi-{:02}", i + 1)
}

async fn until(h: &StationHandle, what: &str, ok: impl Fn(&api::SwarmSnapshot) -> bool) {
    let t0 = std::time::Instant::now();
    while !ok(&h.latest()) {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "{what}: not within 30 s"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_station_controls_and_estops_a_blimp_of_protocol_1_0_among_current_ones() {
    let cfg = TwinConfig {
        blimps: BLIMPS,
        key: Some(KEY),
        seed: 3,
        older_minor: vec![(OLD, 0)],
        ..TwinConfig::default()
    };
    let mut roster = Roster::empty(cfg.swarm);
    for i in 0..BLIMPS {
        roster
            .add(Member {
                name: name(i),
                id: (i + 1) as u8,
                mac: mochi_sim::twin::blimp_mac(i),
                channel: cfg.channels[0],
            })
            .unwrap();
    }
    let swarm = cfg.swarm;
    let mut twin = TwinHandle::spawn(Twin::new(cfg), Pace::RealTime(1.0));
    let mut s = twin.dongle_streams().pop();
    let link = NativeLink::from_streams(
        "sim/0".into(),
        move || s.take(),
        mochi_proto::auth::Key::new(KEY),
        swarm,
        1,
        Default::default(),
    );
    let station = Station::spawn_links(
        StationOptions::new(roster, 1),
        vec![Box::new(link) as Box<dyn Link>],
    );
    let h = station.handle.clone();
    let mut events = h.events();
    let _watch = h.watch();
    until(&h, "every blimp online with telemetry", |s| {
        s.blimps.len() == BLIMPS && s.blimps.iter().all(|b| b.online && b.telemetry.is_some())
    })
    .await;

    // Both kinds obey and confirm a command.
    let me = h.register(mpsc::channel(64).0).await;
    for i in [0, OLD] {
        let r = h
            .request(
                me,
                Command::SetMode {
                    blimp: name(i),
                    mode: Mode::Stop,
                },
            )
            .await
            .unwrap();
        let r: Vec<api::CommandResult> = serde_json::from_value(r).unwrap();
        assert!(r[0].confirmed, "{}: {:?}", name(i), r[0]);
    }

    // The e-stop reaches every blimp, and every blimp confirms it.
    let rep = h.request(me, Command::EstopAll).await.unwrap();
    let rep: api::EstopReport = serde_json::from_value(rep).unwrap();
    assert_eq!(rep.confirmed.len(), BLIMPS, "{rep:?}");
    assert!(
        rep.unreachable.is_empty() && rep.unconfirmed.is_empty(),
        "{rep:?}"
    );
    {
        let t = twin.twin();
        for (i, b) in t.blimps().iter().enumerate() {
            assert_eq!(b.brain.flight_state(), FlightState::EStopped, "{}", name(i));
        }
        // The 1.0 blimp skipped the station's announcements; the others understood them.
        for (i, b) in t.blimps().iter().enumerate() {
            let skipped = b.brain.drops().unknown_kind;
            assert_eq!(
                skipped > 0,
                i == OLD,
                "{}: {skipped} unknown kinds",
                name(i)
            );
        }
    }

    // The station named the 1.0 blimp, and only it, in a warning.
    let mut warned = Vec::new();
    while let Ok(e) = events.try_recv() {
        if e.message.contains("speaks protocol 1.0") {
            warned.push(e.message);
        }
    }
    assert_eq!(warned.len(), 1, "{warned:?}");
    assert!(
        warned[0].starts_with(&format!("blimp {} ", OLD + 1)),
        "{warned:?}"
    );
    station.shutdown();
}
