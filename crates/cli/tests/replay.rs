#![allow(clippy::unwrap_used)]
//! A twin flight recorded by the real station, then replayed through a real station on the
//! replay driver: the replayed swarm states match the recorded `/mochi/snapshot` ones; and
//! the `mochi replay` / `mochi export` commands on that file (and on bad files).

// The station's own test fixtures: rosters and what a recording holds.
#[path = "../../../station/tests/common/mod.rs"]
mod station_fixtures;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::Duration;

use mochi_proto::auth::Key;
use mochi_proto::radio::Mode;
use mochi_station::native::{NativeLink, NativeOptions};
use mochi_station::recorder::RecordConfig;
use mochi_station::replay::{ReplayLink, ReplayOptions};
use mochi_station::swarm::Command as Cmd;
use mochi_station::{Station, StationOptions};
use station_fixtures::{follow_replay, recorded_sample, recorded_snapshots, topic_counts, view};

const BLIMPS: u8 = 3;

fn mochi() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mochi"))
}

/// About 10 s of three twin blimps, commanded to Auto once they are up (once per binary).
fn twin_recording() -> &'static Path {
    static F: OnceLock<PathBuf> = OnceLock::new();
    F.get_or_init(|| {
        std::thread::spawn(|| {
            tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .unwrap()
                .block_on(record_twin())
        })
        .join()
        .unwrap()
    })
}

async fn record_twin() -> PathBuf {
    let dir = tempfile::tempdir().unwrap().keep();
    let key = [0x42; 32];
    let roster = station_fixtures::roster(BLIMPS, station_fixtures::mochi_name);
    let cfg = mochi_sim::TwinConfig {
        blimps: usize::from(BLIMPS),
        key: Some(key),
        swarm: roster.swarm,
        ..Default::default()
    };
    let mut twin = mochi_sim::stream::TwinHandle::spawn(
        mochi_sim::Twin::new(cfg),
        mochi_sim::stream::Pace::RealTime(1.0),
    );
    let mut stream = twin.take_stream(0);
    let link = NativeLink::from_streams(
        "sim:3".into(),
        move || stream.take(),
        Key::new(key),
        roster.swarm,
        1,
        NativeOptions {
            tap_frames: true,
            ..Default::default()
        },
    );
    let mut opts = StationOptions::new(roster, 1);
    opts.record = Some(RecordConfig::in_dir(dir.join("rec")));
    let station = Station::spawn(opts, Box::new(link));
    let h = station.handle.clone();
    let (notes, _n) = tokio::sync::mpsc::channel(4);
    let me = h.register(notes).await;
    let t0 = tokio::time::Instant::now();
    // Auto as soon as each blimp answers (they boot and calibrate first).
    for k in 1..=BLIMPS {
        let blimp = format!("mochi-{k:02}");
        loop {
            let r = h
                .request(
                    me,
                    Cmd::SetMode {
                        blimp: blimp.clone(),
                        mode: Mode::Auto,
                    },
                )
                .await;
            if r.is_ok() {
                break;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(20),
                "{blimp} never answered: {r:?}"
            );
            tokio::time::sleep(Duration::from_millis(300)).await;
        }
    }
    tokio::time::sleep_until(t0 + Duration::from_secs(10)).await;
    let st = station.finish().await.unwrap();
    twin.stop().await;
    assert_eq!(st.state, "stopped", "{st:?}");
    PathBuf::from(st.path)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_twin_flight_replays_to_the_states_it_recorded() {
    let file = twin_recording();
    let recorded = recorded_snapshots(file);
    assert!(recorded.len() >= 15, "{} snapshots", recorded.len());
    let link = ReplayLink::open(
        file,
        ReplayOptions {
            speed: 4.0,
            ..Default::default()
        },
    )
    .unwrap();
    let roster = link.roster().unwrap();
    assert_eq!(roster.members.len(), usize::from(BLIMPS));
    let st = Station::spawn_replay(StationOptions::new(roster, 1), link);
    let mut compared = 0;
    let mut heights = 0;
    let mut states: BTreeSet<String> = BTreeSet::new();
    // Each replayed state against the recorded snapshots around its time.
    follow_replay(
        &st.handle,
        &recorded,
        Duration::from_secs(20),
        |p, s, near| {
            for b in &s.blimps {
                let name = b.name.clone().unwrap();
                if let Some(x) = &b.state {
                    states.insert(x.to_string());
                }
                // Mode and state as recorded around this time; the battery (it changes with
                // every heartbeat, between two 2 Hz snapshots) within what was recorded around it.
                let ok = near.iter().any(|n| {
                    let rb = view(n, &name);
                    rb.mode == b.mode && rb.state == b.state
                });
                let volts: Vec<f32> = near
                    .iter()
                    .filter_map(|n| view(n, &name).battery_v)
                    .collect();
                let lo = volts.iter().copied().fold(f32::MAX, f32::min) - 0.02;
                let hi = volts.iter().copied().fold(f32::MIN, f32::max) + 0.02;
                let ok = ok && b.battery_v.is_none_or(|v| v >= lo && v <= hi);
                assert!(
                    ok,
                    "{name} at {p} ms: replayed {:?}/{:?}/{:?}, recorded {:?}",
                    b.mode,
                    b.state,
                    b.battery_v,
                    near.iter()
                        .map(|n| {
                            let v = view(n, &name);
                            (v.mode, v.state, v.battery_v)
                        })
                        .collect::<Vec<_>>()
                );
                if let Some(t) = &b.telemetry
                    && let Some(rt) = recorded_sample(&recorded, &name, t.t_ms)
                {
                    assert_eq!(rt.height, t.height, "{name}: height of sample {}", t.t_ms);
                    assert_eq!(rt.yaw, t.yaw);
                    assert_eq!(rt.height_sp, t.height_sp);
                    heights += 1;
                }
                compared += 1;
            }
        },
    )
    .await;
    st.shutdown();
    assert!(compared >= 30, "only {compared} comparisons");
    assert!(heights >= 10, "only {heights} telemetry samples matched");
    // The twin flew: more than one flight state was replayed.
    assert!(states.len() >= 2, "{states:?}");
}

#[test]
fn export_of_a_twin_flight_writes_one_csv_per_blimp_and_channel() {
    let file = twin_recording();
    let out = tempfile::tempdir().unwrap();
    let o = mochi()
        .args(["export", file.to_str().unwrap(), "--csv"])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let counts = topic_counts(file);
    for k in 1..=BLIMPS {
        for kind in ["telemetry", "heartbeat", "link"] {
            let p = out.path().join(format!("mochi-{k:02}_{kind}.csv"));
            let text =
                std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            let rows = text.lines().count() as u64 - 1;
            assert_eq!(
                rows,
                counts[&format!("/blimp/mochi-{k:02}/{kind}")],
                "{}",
                p.display()
            );
            assert!(rows > 3);
            let header = text.lines().next().unwrap();
            assert!(header.starts_with("t_s,"), "{header}");
        }
    }
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("mochi-01_telemetry.csv"), "{stdout}");
}

#[test]
fn mochi_replay_print_plays_a_recording_to_its_end() {
    let file = twin_recording();
    let o = mochi()
        .args(["replay", file.to_str().unwrap(), "--print", "--speed", "8"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("end of the recording"), "{stdout}");
    assert!(stdout.contains("mochi-01=auto"), "{stdout}");
}

#[test]
fn help_and_bad_files_give_clear_errors() {
    for cmd in ["replay", "export"] {
        let o = mochi().args([cmd, "--help"]).output().unwrap();
        assert!(o.status.success());
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("FILE.mcap"), "{text}");
    }
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.mcap");
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"not a recording").unwrap();
    for (args, want) in [
        (
            vec!["replay".to_string(), missing.display().to_string()],
            "No such file",
        ),
        (
            vec![
                "replay".to_string(),
                junk.display().to_string(),
                "--print".into(),
            ],
            "not an MCAP file",
        ),
        (
            vec![
                "export".to_string(),
                missing.display().to_string(),
                "--csv".into(),
                dir.path().join("out").display().to_string(),
            ],
            "No such file",
        ),
        (
            vec![
                "station".to_string(),
                "--replay".into(),
                junk.display().to_string(),
                "--socket".into(),
                dir.path().join("s.sock").display().to_string(),
                "--state-dir".into(),
                dir.path().join("state").display().to_string(),
            ],
            "not an MCAP file",
        ),
        (
            vec![
                "replay".to_string(),
                "x.mcap".into(),
                "--speed".into(),
                "100".into(),
            ],
            "outside",
        ),
    ] {
        let o = mochi().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}
