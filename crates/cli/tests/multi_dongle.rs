//! Several dongles and the airtime plan, on the twin in-process: 100 blimps over 5 dongles,
//! 40 blimps crowding one dongle, and 100 blimps overloading one dongle's channel.
//!
//! The twin runs at real-time pace and must keep up (the station hears rates per wall
//! second): each test checks that first. The twin's own figures are compared per simulated
//! second where they check the blimps (their rates, the air's load) and per wall second where
//! they check the station's accounting.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::time::Duration;

use mochi_api as api;
use mochi_proto::radio::Mode;
use mochi_sim::stream::{Pace, TwinHandle};
use mochi_sim::{Twin, TwinConfig};
use mochi_station::config::{Member, Roster, Timing};
use mochi_station::native::NativeLink;
use mochi_station::swarm::Command;
use mochi_station::{Link, Station, StationHandle, StationOptions};
use tokio::sync::mpsc;

const KEY: [u8; 32] = [0x5a; 32];

/// The twin, a roster placing blimp i on the channel of dongle i mod D (as the twin does),
/// and a station with one native link per dongle.
fn rig(blimps: usize, dongles: usize) -> (TwinHandle, Station, Vec<u8>) {
    let cfg = TwinConfig {
        blimps,
        dongles,
        key: Some(KEY),
        seed: 7,
        ..TwinConfig::default()
    };
    let chan = |d: usize| cfg.channels[d % cfg.channels.len()];
    let channels: Vec<u8> = (0..dongles).map(chan).collect();
    let mut roster = Roster::empty(cfg.swarm);
    for i in 0..blimps {
        roster
            .add(Member {
                name: format!("mochi-{:03}", i + 1),
                id: (i + 1) as u8,
                mac: mochi_sim::twin::blimp_mac(i),
                channel: chan(i % dongles),
            })
            .unwrap();
    }
    let swarm = cfg.swarm;
    let mut handle = TwinHandle::spawn(Twin::new(cfg), Pace::RealTime(1.0));
    let links: Vec<Box<dyn Link>> = handle
        .dongle_streams()
        .into_iter()
        .enumerate()
        .map(|(d, s)| {
            let mut s = Some(s);
            Box::new(NativeLink::from_streams(
                format!("sim/{d}"),
                move || s.take(),
                mochi_proto::auth::Key::new(KEY),
                swarm,
                1,
                Default::default(),
            )) as Box<dyn Link>
        })
        .collect();
    let mut opts = StationOptions::new(roster, 1);
    opts.timing = Timing::default();
    let station = Station::spawn_links(opts, links);
    (handle, station, channels)
}

/// The twin must run at about real time, or the rates the station hears are not the blimps'.
async fn assert_twin_keeps_up(twin: &TwinHandle) {
    let (t0, w0) = (twin.twin().now_us(), std::time::Instant::now());
    tokio::time::sleep(Duration::from_secs(2)).await;
    let f = (twin.twin().now_us() - t0) as f64 * 1e-6 / w0.elapsed().as_secs_f64();
    assert!(
        f > 0.8,
        "the twin runs at {f:.2} × real time here: too slow for this test. Build the twin's \
         crates optimised in test builds (root Cargo.toml: [profile.dev.package.mochi-sim], \
         mochi-blimp, mochi-dongle, mochi-perception, mochi-proto: opt-level = 2)"
    );
}

async fn until(
    h: &StationHandle,
    what: &str,
    max_s: u64,
    ok: impl Fn(&api::SwarmSnapshot) -> bool,
) -> api::SwarmSnapshot {
    let t0 = std::time::Instant::now();
    loop {
        let s = h.latest();
        if ok(&s) {
            return (*s).clone();
        }
        assert!(
            t0.elapsed() < Duration::from_secs(max_s),
            "{what}: not within {max_s} s; last snapshot: {} online, links {:?}, airtime {:?}",
            s.blimps.iter().filter(|b| b.online).count(),
            s.links
                .iter()
                .map(|l| (l.name.clone(), l.state, l.channel))
                .collect::<Vec<_>>(),
            s.airtime
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

fn all_online_with_telemetry(n: usize) -> impl Fn(&api::SwarmSnapshot) -> bool {
    move |s| {
        s.blimps.len() == n
            && s.blimps
                .iter()
                .all(|b| b.online && b.telemetry.is_some() && b.state.is_some())
    }
}

/// Frames each blimp of the twin sent, by index.
fn sent_by_blimp(h: &TwinHandle) -> Vec<u32> {
    h.twin()
        .blimps()
        .iter()
        .map(|b| b.brain.radio_counts().1)
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hundred_blimps_fly_over_five_dongles_within_their_airtime_plan() {
    let (twin, station, channels) = rig(100, 5);
    let h = station.handle.clone();
    let _watch = h.watch();
    assert_twin_keeps_up(&twin).await;
    let s = until(
        &h,
        "100 blimps online with telemetry",
        30,
        all_online_with_telemetry(100),
    )
    .await;

    // Five links, each up on its own channel; each blimp reached through its channel's dongle.
    assert_eq!(s.links.len(), 5);
    for (k, l) in s.links.iter().enumerate() {
        assert_eq!(
            (l.state.as_str(), l.channel),
            ("up", Some(channels[k])),
            "{l:?}"
        );
    }
    for (i, b) in s.blimps.iter().enumerate() {
        assert_eq!(b.link_index, Some(i % 5), "{}", b.label());
        assert_eq!(b.channel, Some(channels[i % 5]));
    }

    // A mode switch reaches a blimp on every channel (confirmed by the blimp itself).
    let client = h.register(mpsc::channel(64).0).await;
    for (d, ch) in channels.iter().enumerate() {
        let name = format!("mochi-{:03}", d + 1);
        let r = h
            .request(
                client,
                Command::SetMode {
                    blimp: name.clone(),
                    mode: Mode::Stop,
                },
            )
            .await
            .unwrap_or_else(|e| panic!("{name}: {e:?}"));
        let r: Vec<api::CommandResult> = serde_json::from_value(r).unwrap();
        let r = &r[0];
        assert!(r.confirmed, "{name} on channel {ch}: {r:?}");
    }
    until(&h, "the five blimps report Stop", 10, |s| {
        (0..5).all(|d| s.blimps[d].mode.map(|w| w.as_str()) == Some("stop"))
    })
    .await;

    // The airtime plan: 20 blimps per channel at 13 frames/s ≈ 43 % of 600: no throttling,
    // and every channel stays under 60 % by the station's own accounting — which matches
    // what the twin's air carried.
    let before: BTreeMap<u8, u64> = channels
        .iter()
        .map(|&c| (c, twin.twin().channel_stats(c).frames))
        .collect();
    let t0 = twin.twin().now_us();
    let w0 = std::time::Instant::now();
    tokio::time::sleep(Duration::from_secs(5)).await;
    let s = h.latest();
    let dt = (twin.twin().now_us() - t0) as f32 * 1e-6;
    let wall = w0.elapsed().as_secs_f32();
    eprintln!("the twin ran at {:.2} × real time", dt / wall);
    assert_eq!(s.airtime.len(), 5, "{:?}", s.airtime);
    for a in &s.airtime {
        let frames = (twin.twin().channel_stats(a.channel).frames - before[&a.channel]) as f32;
        // The air in simulated time (what the channel really carries) and per wall second
        // (what the station hears).
        let (air, truth) = (frames / dt, frames / wall);
        assert!(
            air <= 0.62 * 600.0,
            "channel {}: the air carried {air} frames/s",
            a.channel
        );
        eprintln!(
            "channel {:2}: station {:5.1} frames/s ({:4.1} %), twin's air {truth:5.1} frames/s, telemetry {} Hz",
            a.channel,
            a.used_fps,
            100.0 * a.share,
            a.telemetry_hz
        );
        assert_eq!(a.blimps, 20, "{a:?}");
        assert!(!a.throttled && a.share <= 0.62, "{a:?}");
        assert!(
            (a.used_fps - truth).abs() < 0.2 * truth,
            "the station's accounting {} frames/s, the air {truth} per wall second",
            a.used_fps
        );
    }

    // An e-stop reaches every blimp on every channel.
    let r = h.request(client, Command::EstopAll).await.unwrap();
    let rep: api::EstopReport = serde_json::from_value(r).unwrap();
    assert_eq!(rep.confirmed.len(), 100, "{rep:?}");
    assert!(rep.unreachable.is_empty(), "{rep:?}");
    let s = until(&h, "every blimp e-stopped", 10, |s| {
        s.blimps
            .iter()
            .all(|b| b.state.map(|w| w.as_str()) == Some("estopped"))
    })
    .await;
    assert!(s.estop_latched);
    station.shutdown();
    twin.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forty_blimps_on_one_dongle_are_throttled_to_the_plan_and_really_slow_down() {
    let (twin, station, _) = rig(40, 1);
    let h = station.handle.clone();
    let _watch = h.watch();
    assert_twin_keeps_up(&twin).await;
    until(&h, "40 blimps online", 30, all_online_with_telemetry(40)).await;
    // 40 × 13 frames/s = 520 = 87 % of 600: the plan lowers telemetry (to about 6 Hz).
    until(&h, "the channel throttled", 10, |s| {
        s.airtime.first().is_some_and(|a| a.throttled)
    })
    .await;
    // Give the blimps and the 4 s measuring window time to follow (the rate commands and
    // their retries are load too, at first).
    tokio::time::sleep(Duration::from_secs(6)).await;
    let c0 = sent_by_blimp(&twin);
    let t0 = twin.twin().now_us();
    let f0 = twin.twin().channel_stats(1).frames;
    let w0 = std::time::Instant::now();
    tokio::time::sleep(Duration::from_secs(4)).await;
    let dt = (twin.twin().now_us() - t0) as f32 * 1e-6;
    let f = dt / w0.elapsed().as_secs_f32();
    assert!(
        f > 0.8,
        "the twin fell to {f:.2} × real time: too slow for this test"
    );
    let c1 = sent_by_blimp(&twin);
    let air = (twin.twin().channel_stats(1).frames - f0) as f32 / dt;
    let s = h.latest();
    let a = &s.airtime[0];
    let plan = a.telemetry_hz;
    eprintln!(
        "40 blimps, one channel: plan {plan} Hz, station {:.1} frames/s ({:.1} %), twin's air {air:.1} frames/s",
        a.used_fps,
        100.0 * a.share
    );
    assert!(a.throttled && a.share <= 0.62, "{a:?}");
    assert!((4.0..=7.0).contains(&plan), "{a:?}");
    assert!(air <= 0.62 * 600.0, "the air carried {air} frames/s");
    // Every blimp really sends less: its telemetry at the plan's rate plus 2 Hz heartbeats,
    // 1 Hz camera grids and the odd acknowledgement (13 frames/s before).
    let client = h.register(mpsc::channel(64).0).await;
    let ev = h
        .request(client, Command::Events { since_ms: 0 })
        .await
        .unwrap();
    for (i, (a0, a1)) in c0.iter().zip(&c1).enumerate() {
        let rate = (a1 - a0) as f32 / dt;
        let name = format!("mochi-{:03}", i + 1);
        let mine: Vec<_> = ev
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["blimp"].as_str() == Some(name.as_str()))
            .collect();
        assert!(
            rate <= plan + 4.5,
            "blimp {i}: {rate} frames/s with a plan of {plan} Hz; {:?}; events {mine:?}",
            s.blimps[i]
        );
        assert!(rate >= plan, "blimp {i}: {rate} frames/s: silent?");
    }
    station.shutdown();
    twin.stop().await;
}

/// A hundred blimps on one dongle offer twice what the channel carries (13 frames/s each):
/// the air is full at first and the blimps' radios drop frames. The station still reaches
/// them, the plan throttles them all, the channel comes back under its capacity with no
/// frame dropped, and commands and an e-stop are confirmed by every blimp.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hundred_blimps_overloading_one_channel_are_throttled_until_it_carries_them() {
    let (twin, station, _) = rig(100, 1);
    let h = station.handle.clone();
    let _watch = h.watch();
    assert_twin_keeps_up(&twin).await;
    until(&h, "100 blimps online", 60, all_online_with_telemetry(100)).await;
    until(&h, "the channel throttled", 20, |s| {
        s.airtime.first().is_some_and(|a| a.throttled)
    })
    .await;
    // The rate commands reach every blimp: their radios drop few frames. (At the plan's
    // floor, 2 Hz telemetry, 2 Hz heartbeats and 1 Hz camera grids, a hundred blimps still
    // fill most of a channel: the rare burst overflows.)
    tokio::time::sleep(Duration::from_secs(8)).await;
    let st0 = twin.twin().channel_stats(1);
    let t0 = twin.twin().now_us();
    tokio::time::sleep(Duration::from_secs(4)).await;
    let st1 = twin.twin().channel_stats(1);
    let dt = (twin.twin().now_us() - t0) as f32 * 1e-6;
    let air = (st1.frames - st0.frames) as f32 / dt;
    let dropped = |d: u64, f: u64| d as f32 / (d + f).max(1) as f32;
    let before = dropped(st0.dropped, st0.frames);
    let after = dropped(st1.dropped - st0.dropped, st1.frames - st0.frames);
    let a = h.latest().airtime[0].clone();
    eprintln!(
        "100 blimps, one channel: plan {} Hz, station {:.1} frames/s ({:.1} %), twin's air \
         {air:.1} frames/s; frames dropped at the blimps: {:.1} % until throttled, {:.1} % after",
        a.telemetry_hz,
        a.used_fps,
        100.0 * a.share,
        100.0 * before,
        100.0 * after
    );
    assert!(before > 0.2, "the channel was never overloaded: {st0:?}");
    assert!(after < 0.1 && after < before / 3.0, "{st1:?}");
    assert!(air < 600.0, "the air carried {air} frames/s");
    assert!(a.telemetry_hz < 5.0, "{a:?}");

    // A mode switch is confirmed by the blimp itself, and an e-stop by all hundred.
    let client = h.register(mpsc::channel(64).0).await;
    for name in ["mochi-005", "mochi-100"] {
        let r = h
            .request(
                client,
                Command::SetMode {
                    blimp: name.into(),
                    mode: Mode::Stop,
                },
            )
            .await
            .unwrap_or_else(|e| panic!("{name}: {e:?}"));
        let r: Vec<api::CommandResult> = serde_json::from_value(r).unwrap();
        assert!(r[0].confirmed, "{name}: {:?}", r[0]);
    }
    let r = h.request(client, Command::EstopAll).await.unwrap();
    let rep: api::EstopReport = serde_json::from_value(r).unwrap();
    assert_eq!(rep.confirmed.len(), 100, "{rep:?}");
    assert!(rep.unreachable.is_empty(), "{rep:?}");
    station.shutdown();
    twin.stop().await;
}

/// A twin blimp whose brain is power-cycled in flight: the station sees a new stream (an
/// event), its receive count keeps moving and its loss shows no spike; the other blimps'
/// figures do not move.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_blimp_rebooted_in_flight_keeps_its_counts_moving_without_a_loss_spike() {
    let (twin, station, _) = rig(3, 1);
    let h = station.handle.clone();
    let _watch = h.watch();
    let mut events = h.events();
    assert_twin_keeps_up(&twin).await;
    until(&h, "3 blimps online", 30, all_online_with_telemetry(3)).await;
    tokio::time::sleep(Duration::from_secs(3)).await;
    let before = h.latest().blimps[0].link.clone();
    assert!(before.rx_frames > 50, "{before:?}");
    let epoch = twin.twin().blimps()[0].brain.boot_epoch();
    twin.twin().reboot_blimp(0);
    assert!(twin.twin().blimps()[0].brain.boot_epoch() > epoch);
    let s = until(&h, "the rebooted blimp heard again", 10, |s| {
        s.blimps[0].link.rx_frames > before.rx_frames + 50
    })
    .await;
    let after = &s.blimps[0].link;
    eprintln!("before {before:?}\nafter {after:?}");
    assert!(
        after.rx_total.lost <= before.rx_total.lost + 10,
        "a reboot is no loss: {after:?}"
    );
    assert!(after.rx_loss < 0.2, "{after:?}");
    assert!(
        after.duplicates <= before.duplicates + 2,
        "the new stream is not taken for duplicates: {after:?}"
    );
    let mut rebooted = Vec::new();
    while let Ok(e) = events.try_recv() {
        if e.kind == "rebooted" {
            rebooted.push(e);
        }
    }
    assert_eq!(rebooted.len(), 1, "{rebooted:?}");
    assert_eq!(rebooted[0].blimp.as_deref(), Some("mochi-001"));
    station.shutdown();
    twin.stop().await;
}
