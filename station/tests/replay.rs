#![allow(clippy::unwrap_used)]
//! Replay end to end: a real station records a flight of fake blimps (native driver ↔ fake
//! dongle, sealed frames over a duplex) into an MCAP file; a second station serves that file
//! through `ReplayLink`, and the replayed swarm states, seeks, speed, pause, refusals and the
//! CSV export are checked against what the file holds.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use common::{follow_replay, recorded_sample, recorded_snapshots, topic_counts, view};
use mochi_api::{Client, SwarmSnapshot, codes};
use mochi_proto::auth::Key;
use mochi_proto::radio::{Body, Mode};
use mochi_record::read::Recording;
use mochi_record::{FrameRecord, topics};
use mochi_station::config::Roster;
use mochi_station::fake::{FakeOptions, fake_mac};
use mochi_station::native::NativeOptions;
use mochi_station::recorder::RecordConfig;
use mochi_station::replay::{ReplayLink, ReplayOptions, open_unverified};
use mochi_station::swarm::Command;
use mochi_station::{Station, StationOptions, server};

const BLIMPS: u8 = 4;

struct Fixture {
    /// The finished recording.
    file: PathBuf,
    /// The same recording cut in the middle of a chunk (as after a SIGKILL).
    cut: PathBuf,
    /// Log time where the readable part of `cut` ends, ms from the start.
    cut_end_ms: u64,
}

fn roster() -> Roster {
    common::roster(BLIMPS, common::short_name)
}

/// Records about 7 s of four fake blimps with mode changes at known times (once per test
/// binary).
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        std::thread::spawn(|| {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .unwrap();
            rt.block_on(record_flight())
        })
        .join()
        .unwrap()
    })
}

async fn record_flight() -> Fixture {
    let dir = tempfile::tempdir().unwrap().keep();
    let key = Key::new([7; 32]);
    let nopts = NativeOptions {
        tap_frames: true,
        ..Default::default()
    };
    let (link, _swarm) = common::fake_link(BLIMPS, &key, 5, FakeOptions::default(), nopts);
    let mut opts = StationOptions::new(roster(), 5);
    opts.record = Some(RecordConfig::in_dir(dir.join("rec")));
    let station = Station::spawn(opts, Box::new(link));
    let h = station.handle.clone();
    let (notes, _n) = tokio::sync::mpsc::channel(8);
    let me = h.register(notes).await;
    let plan = [
        (1500, "b1", Mode::Auto),
        (2500, "b2", Mode::Land),
        (3500, "b3", Mode::AutoBalloon),
        (4500, "b1", Mode::Stop),
        (5500, "b4", Mode::Auto),
    ];
    let t0 = tokio::time::Instant::now();
    for (at, blimp, mode) in plan {
        tokio::time::sleep_until(t0 + Duration::from_millis(at)).await;
        let r = h
            .request(
                me,
                Command::SetMode {
                    blimp: blimp.into(),
                    mode,
                },
            )
            .await;
        assert!(r.is_ok(), "{blimp} {mode:?}: {r:?}");
    }
    tokio::time::sleep_until(t0 + Duration::from_millis(7000)).await;
    let status = station.finish().await.unwrap();
    assert_eq!(status.state, "stopped", "{status:?}");
    let file = PathBuf::from(status.path);
    // Cut the file in the middle of its 3rd chunk from the end.
    let rec = Recording::open(&file).unwrap();
    assert!(rec.indexed());
    let chunks = rec.chunks().to_vec();
    assert!(chunks.len() >= 6, "{} chunks", chunks.len());
    let c = chunks[chunks.len() - 3];
    let bytes = std::fs::read(&file).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..(c.offset + c.length / 2) as usize]).unwrap();
    let cut_rec = Recording::open(&cut).unwrap();
    assert!(!cut_rec.indexed() && cut_rec.torn().is_some());
    let cut_end_ms = (cut_rec.end_ns() - rec.start_ns()) / 1_000_000;
    Fixture {
        file,
        cut,
        cut_end_ms,
    }
}

/// The blimp clock (`Telemetry.t_ms`) and log time (ms from the start) of every telemetry
/// frame of blimp `k`.
fn telemetry_frames(path: &Path, k: u8) -> Vec<(u32, u64)> {
    let mut rec = Recording::open(path).unwrap();
    let start = rec.start_ns();
    let id = rec
        .all_channels()
        .into_iter()
        .find(|c| c.topic == topics::FRAMES)
        .unwrap()
        .id;
    rec.messages_from(0)
        .only([id])
        .filter_map(|m| {
            let m = m.unwrap();
            let f = FrameRecord::decode(&m.data).unwrap();
            if f.mac != fake_mac(k).0 {
                return None;
            }
            match open_unverified(&f.payload) {
                Some((_, Body::Telemetry(t))) => Some((t.t_ms, (m.log_time - start) / 1_000_000)),
                _ => None,
            }
        })
        .collect()
}

fn replay_station(path: &Path, opts: ReplayOptions) -> Station {
    let link = ReplayLink::open(path, opts).unwrap();
    let roster = link.roster().unwrap();
    Station::spawn_replay(StationOptions::new(roster, 1), link)
}

async fn wait_until(
    h: &mochi_station::StationHandle,
    what: &str,
    mut f: impl FnMut(&SwarmSnapshot) -> bool,
) -> SwarmSnapshot {
    let mut w = h.watch();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    loop {
        let s = w.seen();
        if f(&s) {
            return (*s).clone();
        }
        assert!(tokio::time::Instant::now() < deadline, "timed out: {what}");
        let _ = tokio::time::timeout(Duration::from_millis(50), w.rx.changed()).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_reproduces_the_recorded_swarm_states() {
    let fx = fixture();
    let recorded = recorded_snapshots(&fx.file);
    assert!(recorded.len() >= 10);
    let st = replay_station(
        &fx.file,
        ReplayOptions {
            speed: 4.0,
            ..Default::default()
        },
    );
    let mut compared = 0;
    let mut modes_seen: BTreeSet<(String, String)> = BTreeSet::new();
    // Each replayed state against the recorded snapshots around its time.
    follow_replay(
        &st.handle,
        &recorded,
        Duration::from_secs(15),
        |p, s, near| {
            for b in &s.blimps {
                let name = b.name.clone().unwrap();
                if let Some(m) = &b.mode {
                    modes_seen.insert((name.clone(), m.to_string()));
                }
                let ok = near.iter().any(|n| {
                    let rb = view(n, &name);
                    rb.mode == b.mode && rb.state == b.state && rb.battery_v == b.battery_v
                });
                assert!(
                    ok,
                    "{name} at {p} ms: replayed {:?}/{:?}, recorded {:?}",
                    b.mode,
                    b.state,
                    near.iter().map(|n| view(n, &name).mode).collect::<Vec<_>>()
                );
                // The same telemetry sample (blimp clock) carries the same values.
                if let Some(t) = &b.telemetry
                    && let Some(rt) = recorded_sample(&recorded, &name, t.t_ms)
                {
                    assert_eq!(rt.height, t.height);
                    assert_eq!(rt.yaw, t.yaw);
                    assert_eq!(rt.actuators, t.actuators);
                    // Received at the recorded time (the recording's clock), within a tick.
                    assert!(
                        rt.rx_ms.abs_diff(t.rx_ms) < 1000,
                        "{} vs {}",
                        rt.rx_ms,
                        t.rx_ms
                    );
                }
                compared += 1;
            }
        },
    )
    .await;
    assert!(compared >= 40, "only {compared} comparisons");
    // Every mode change of the flight was replayed.
    let recorded_modes: BTreeSet<(String, String)> = recorded
        .iter()
        .filter(|(t, _)| *t >= 1000)
        .flat_map(|(_, s)| {
            s.blimps
                .iter()
                .filter_map(|b| Some((b.name.clone()?, b.mode?.to_string())))
                .collect::<Vec<_>>()
        })
        .collect();
    for m in &recorded_modes {
        assert!(
            modes_seen.contains(m),
            "{m:?} never replayed (saw {modes_seen:?})"
        );
    }
    st.shutdown();
}

/// Seek on `file` to `target_ms` while paused, then check where the replay stands and what
/// the first telemetry after the seek is.
async fn check_seek(file: &Path, target_ms: u64, indexed: bool) {
    let st = replay_station(
        file,
        ReplayOptions {
            paused: true,
            ..Default::default()
        },
    );
    let h = st.handle.clone();
    let ctl = h.replay.clone().unwrap();
    // Let it play a little first so the seek has something to reset.
    ctl.pause(false).await.unwrap();
    wait_until(&h, "telemetry before the seek", |s| {
        s.blimps.iter().all(|b| b.telemetry.is_some())
    })
    .await;
    ctl.pause(true).await.unwrap();
    let r = ctl.seek(target_ms).await.unwrap();
    assert_eq!(r.position_ms, target_ms);
    assert_eq!(r.indexed, indexed);
    assert!(r.paused && !r.ended);
    // Paused after the seek: the swarm stands at the target, modes from the pre-roll, no
    // telemetry yet (everything before the target was forgotten).
    let recorded = recorded_snapshots(&fx_file());
    let s = wait_until(&h, "the seek reached the state", |s| {
        s.replay
            .as_ref()
            .is_some_and(|r| r.position_ms == target_ms)
            && s.blimps.iter().all(|b| b.mode.is_some())
    })
    .await;
    assert_eq!(s.t_ms, target_ms);
    assert!(s.blimps.iter().all(|b| b.telemetry.is_none()));
    let before = recorded
        .iter()
        .rev()
        .find(|(t, _)| *t <= target_ms)
        .map(|(_, s)| s)
        .unwrap();
    for b in &s.blimps {
        let name = b.name.clone().unwrap();
        let after = recorded
            .iter()
            .find(|(t, _)| *t > target_ms)
            .map(|(_, s)| view(s, &name).mode);
        let at = view(before, &name).mode;
        assert!(
            b.mode == at || Some(b.mode) == after,
            "{name}: {:?} vs {at:?}",
            b.mode
        );
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(h.latest().t_ms, target_ms, "paused: the clock stands still");
    // Play: the first telemetry of each blimp is the first one recorded at or after the target.
    ctl.pause(false).await.unwrap();
    let s = wait_until(&h, "telemetry after the seek", |s| {
        s.blimps.iter().all(|b| b.telemetry.is_some())
    })
    .await;
    let (notes, _n) = tokio::sync::mpsc::channel(8);
    let me = h.register(notes).await;
    for k in 1..=BLIMPS {
        let name = format!("b{k}");
        let v = h
            .request(
                me,
                Command::Series {
                    blimp: name.clone(),
                    since_ms: 0,
                    fields: vec![],
                },
            )
            .await
            .unwrap();
        let pts: Vec<mochi_api::SeriesPoint> = serde_json::from_value(v).unwrap();
        let first = pts.first().unwrap();
        assert!(
            first.t_ms >= target_ms && first.t_ms < target_ms + 300,
            "{name}: first point at {} ms for a seek to {target_ms}",
            first.t_ms
        );
        let frames = telemetry_frames(file, k);
        let (clock, at) = *frames.iter().find(|(_, t)| *t >= target_ms).unwrap();
        let tv = view(&s, &name).telemetry.clone().unwrap();
        // The first sample after the seek, or one just after it.
        assert!(
            tv.t_ms >= clock,
            "{name}: sample {} before {clock}",
            tv.t_ms
        );
        assert!(at >= target_ms && at < target_ms + 200, "{name}: {at}");
    }
    st.shutdown();
}

fn fx_file() -> PathBuf {
    fixture().file.clone()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn seek_lands_on_the_target_through_the_index() {
    let fx = fixture();
    check_seek(&fx.file, 4200, true).await;
    // And backwards.
    check_seek(&fx.file, 1300, true).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn seek_lands_on_the_target_in_a_killed_recording() {
    let fx = fixture();
    assert!(fx.cut_end_ms > 2500, "{}", fx.cut_end_ms);
    check_seek(&fx.cut, fx.cut_end_ms - 1200, false).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_recording_replays_to_its_last_complete_chunk_and_ends() {
    let fx = fixture();
    let st = replay_station(
        &fx.cut,
        ReplayOptions {
            speed: 64.0,
            ..Default::default()
        },
    );
    let ctl = st.handle.replay.clone().unwrap();
    assert!(!ctl.status().indexed);
    assert_eq!(ctl.status().duration_ms, fx.cut_end_ms);
    let s = wait_until(&st.handle, "the end", |s| {
        s.replay.as_ref().is_some_and(|r| r.ended)
    })
    .await;
    assert_eq!(s.replay.unwrap().position_ms, fx.cut_end_ms);
    assert!(
        s.blimps
            .iter()
            .all(|b| b.telemetry.is_some() && b.mode.is_some())
    );
    st.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn speed_8x_plays_8_times_faster_and_pause_stops_the_clock() {
    let fx = fixture();
    let st = replay_station(
        &fx.file,
        ReplayOptions {
            speed: 8.0,
            ..Default::default()
        },
    );
    let h = st.handle.clone();
    let ctl = h.replay.clone().unwrap();
    wait_until(&h, "playing", |s| s.replay.is_some()).await;
    let p0 = ctl.status().position_ms;
    let t0 = std::time::Instant::now();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let r = ctl.pause(true).await.unwrap();
    let wall = t0.elapsed().as_secs_f64() * 1000.0;
    let played = (r.position_ms - p0) as f64;
    let factor = played / wall;
    assert!(
        (5.0..=11.0).contains(&factor),
        "8x played {played} ms in {wall} ms"
    );
    // Paused: neither the replay nor the swarm's clock moves.
    let s1 = wait_until(&h, "paused", |s| {
        s.replay.as_ref().is_some_and(|r| r.paused)
    })
    .await;
    tokio::time::sleep(Duration::from_millis(400)).await;
    assert_eq!(ctl.status().position_ms, r.position_ms);
    assert_eq!(h.latest().t_ms, s1.t_ms);
    // Frames stop too: no blimp is heard while paused.
    let heard: Vec<_> = h.latest().blimps.iter().map(|b| b.link.rx_frames).collect();
    tokio::time::sleep(Duration::from_millis(200)).await;
    let heard2: Vec<_> = h.latest().blimps.iter().map(|b| b.link.rx_frames).collect();
    assert_eq!(heard, heard2);
    // 1x after 8x.
    let r = ctl.speed(1.0).await.unwrap();
    let r = ctl.pause(false).await.map(|_| r).unwrap();
    let t0 = std::time::Instant::now();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let played = (ctl.status().position_ms - r.position_ms) as f64;
    let factor = played / (t0.elapsed().as_secs_f64() * 1000.0);
    assert!((0.4..=1.5).contains(&factor), "1x: factor {factor}");
    // Out-of-range speeds are refused.
    assert!(ctl.speed(100.0).await.is_err());
    assert!(ctl.speed(0.01).await.is_err());
    st.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn transmitting_commands_are_refused_on_a_replay_and_replay_methods_work_on_the_socket() {
    let fx = fixture();
    let st = replay_station(&fx.file, ReplayOptions::default());
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("s.sock");
    let listener = mochi_station::socket::bind(&sock).await.unwrap();
    let srv = server::serve(st.handle.clone(), listener, sock.clone());
    let (c, _n) = Client::connect(&sock).await.unwrap();
    c.hello("test").await.unwrap();
    wait_until(&st.handle, "blimps heard", |s| {
        s.blimps.iter().all(|b| b.mode.is_some())
    })
    .await;
    let e = c.stop("b1").await.unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("cannot transmit") && msg.contains("replay"),
        "{msg}"
    );
    match &e {
        mochi_api::ClientError::Rpc(r) => assert_eq!(r.code, codes::UNSUPPORTED),
        other => panic!("{other:?}"),
    }
    assert!(c.set_mode("b2", "auto").await.is_err());
    assert!(c.take_manual("b2").await.is_err());
    assert!(c.estop_all().await.is_err());
    // The replay controls over the socket.
    let v = c
        .call_raw("replay.seek", serde_json::json!({ "t_ms": 2000 }))
        .await
        .unwrap();
    assert_eq!(v["position_ms"], 2000);
    let v = c
        .call_raw("replay.pause", serde_json::json!({ "paused": true }))
        .await
        .unwrap();
    assert_eq!(v["paused"], true);
    let v = c
        .call_raw("replay.speed", serde_json::json!({ "speed": 16 }))
        .await
        .unwrap();
    assert_eq!(v["speed"], 16.0);
    let e = c
        .call_raw("replay.speed", serde_json::json!({ "speed": 65 }))
        .await
        .unwrap_err();
    assert!(e.to_string().contains("outside"), "{e}");
    let s: mochi_api::ReplayStatus = serde_json::from_value(
        c.call_raw("replay.status", serde_json::json!({}))
            .await
            .unwrap(),
    )
    .unwrap();
    assert!(s.paused && s.indexed && s.file.ends_with(".mcap"));
    let snap = c.snapshot().await.unwrap();
    assert_eq!(snap.replay.as_ref().unwrap().position_ms, s.position_ms);
    assert!(
        snap.links
            .iter()
            .all(|l| !l.capabilities.transmit && l.capabilities.seek)
    );
    srv.abort();
    st.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_methods_are_refused_on_a_live_station() {
    let key = Key::new([7; 32]);
    let (link, _swarm) =
        common::fake_link(1, &key, 5, FakeOptions::default(), NativeOptions::default());
    let st = Station::spawn(StationOptions::new(roster(), 5), Box::new(link));
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("s.sock");
    let listener = mochi_station::socket::bind(&sock).await.unwrap();
    let srv = server::serve(st.handle.clone(), listener, sock.clone());
    let (c, _n) = Client::connect(&sock).await.unwrap();
    let e = c
        .call_raw("replay.seek", serde_json::json!({ "t_ms": 1 }))
        .await
        .unwrap_err();
    assert!(e.to_string().contains("not a replay"), "{e}");
    assert!(c.snapshot().await.unwrap().replay.is_none());
    srv.abort();
    st.shutdown();
}

#[test]
fn export_writes_one_csv_per_blimp_and_channel_with_every_message() {
    let fx = fixture();
    let out = tempfile::tempdir().unwrap();
    let r = mochi_record::export::export_csv(&fx.file, out.path(), &mut |_| {}).unwrap();
    let counts = topic_counts(&fx.file);
    for k in 1..=BLIMPS {
        for kind in ["telemetry", "heartbeat"] {
            let name = format!("b{k}_{kind}.csv");
            let f = r
                .files
                .iter()
                .find(|f| f.path.file_name().unwrap() == name.as_str())
                .unwrap_or_else(|| panic!("no {name} in {:?}", r.files));
            let topic = format!("/blimp/b{k}/{kind}");
            assert_eq!(f.rows, counts[&topic], "{name}");
            assert!(f.rows > 5);
            let text = std::fs::read_to_string(&f.path).unwrap();
            assert_eq!(text.lines().count() as u64, f.rows + 1);
            assert!(text.starts_with("t_s,"));
        }
    }
    let tel = r
        .files
        .iter()
        .find(|f| f.path.file_name().unwrap() == "b1_telemetry.csv")
        .unwrap();
    assert!(
        tel.columns.iter().any(|c| c == "h_above_launch_m"),
        "{:?}",
        tel.columns
    );
}

#[test]
fn the_swarm_state_runs_on_the_replay_clock_and_a_reset_keeps_only_the_roster() {
    use mochi_station::config::Timing;
    use mochi_station::fake::FakeBlimp;
    use mochi_station::link::{Inbound, ReplayClock};
    use mochi_station::swarm::{Input, SwarmState};
    let mut s = SwarmState::new(roster(), Timing::default(), 1);
    s.set_replay_source(mochi_api::ReplayStatus {
        file: "f.mcap".into(),
        ..Default::default()
    });
    let mut out = Vec::new();
    let status = ReplayClock {
        duration_ms: 60_000,
        position_ms: 10_000,
        speed: 2.0,
        ..Default::default()
    };
    // The caller's clock says 100 ms; the replay says 10 s at 2×.
    s.handle(Input::Link(Inbound::Replay(status)), 100, &mut out);
    assert_eq!(s.snapshot(100).t_ms, 10_000);
    assert_eq!(s.snapshot(600).t_ms, 11_000);
    let mut b = FakeBlimp::new(1);
    s.handle(Input::Link(Inbound::Radio(b.heartbeat())), 600, &mut out);
    s.handle(Input::Link(Inbound::Radio(b.telemetry())), 600, &mut out);
    let snap = s.snapshot(600);
    let v = snap
        .blimps
        .iter()
        .find(|x| x.name.as_deref() == Some("b1"))
        .unwrap();
    assert_eq!(
        v.telemetry.as_ref().unwrap().rx_ms,
        11_000,
        "stamped on the replay clock"
    );
    assert_eq!(snap.replay.as_ref().unwrap().position_ms, 11_000);
    assert_eq!(
        snap.replay.as_ref().unwrap().file,
        "f.mcap",
        "the source is shown"
    );
    // Paused: the clock stands, whatever the caller's says; nobody goes offline.
    let paused = ReplayClock {
        position_ms: 11_000,
        paused: true,
        ..status
    };
    s.handle(Input::Link(Inbound::Replay(paused)), 700, &mut out);
    s.handle(Input::Tick, 60_000, &mut out);
    let snap = s.snapshot(90_000);
    assert_eq!(snap.t_ms, 11_000);
    let v = snap
        .blimps
        .iter()
        .find(|x| x.name.as_deref() == Some("b1"))
        .unwrap();
    assert!(v.online && v.telemetry.is_some());
    // A seek: frames' knowledge goes, the roster stays, time restarts at the target.
    s.handle(Input::Link(Inbound::Reset), 800, &mut out);
    let back = ReplayClock {
        position_ms: 2_000,
        ..status
    };
    s.handle(Input::Link(Inbound::Replay(back)), 800, &mut out);
    let snap = s.snapshot(800);
    assert_eq!(snap.t_ms, 2_000);
    assert_eq!(snap.blimps.len(), usize::from(BLIMPS));
    assert!(
        snap.blimps
            .iter()
            .all(|x| x.telemetry.is_none() && x.mode.is_none() && x.link.rx_frames == 0)
    );
}
