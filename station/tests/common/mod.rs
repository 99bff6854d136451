//! What the station's integration tests share, and with them the station's benches and the
//! cli's replay test (through a `#[path]` module): rosters of fake blimps, the native driver
//! on the fake dongle, and what a recording says about the swarm. Depends only on
//! `mochi-station`, `mochi-api`, `mochi-record`, `mochi-proto`, `serde_json` and `tokio`,
//! which every includer has.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use mochi_api::{BlimpView, SwarmSnapshot, TelemetryView};
use mochi_proto::auth::Key;
use mochi_record::read::Recording;
use mochi_record::topics;
use mochi_station::StationHandle;
use mochi_station::config::{Member, Roster};
use mochi_station::fake::{FakeOptions, FakeSwarm, fake_dongle_factory, fake_mac};
use mochi_station::native::{NativeLink, NativeOptions};

/// A roster (swarm 1) of blimps `1..=n` named by `name(k)`, with the fake swarm's MACs, all on
/// channel 1.
pub fn roster(n: u8, name: impl Fn(u8) -> String) -> Roster {
    let mut roster = Roster::empty(1);
    for k in 1..=n {
        roster
            .add(Member {
                name: name(k),
                id: k,
                mac: fake_mac(k),
                channel: 1,
            })
            .expect("a roster of distinct fake blimps");
    }
    roster
}

/// `b{k}`: the tests' short blimp names.
pub fn short_name(k: u8) -> String {
    format!("b{k}")
}

/// `mochi-{k:02}`: the names `mochi roster` gives.
pub fn mochi_name(k: u8) -> String {
    format!("mochi-{k:02}")
}

/// The native driver (swarm 1, station epoch `epoch`) on a fake dongle with `n` fake blimps
/// sealing with `key`; and the fake swarm, to unplug it or look at what it received.
pub fn fake_link(
    n: u8,
    key: &Key,
    epoch: u32,
    fake: FakeOptions,
    native: NativeOptions,
) -> (NativeLink, FakeSwarm) {
    let (make, swarm) = fake_dongle_factory(n, key.clone(), fake);
    let link = NativeLink::from_streams("native:fake".into(), make, key.clone(), 1, epoch, native);
    (link, swarm)
}

/// Every recorded `/mochi/snapshot` of the file at `path`, by log time (ms from the start of
/// the recording).
pub fn recorded_snapshots(path: &Path) -> Vec<(u64, SwarmSnapshot)> {
    let mut rec = Recording::open(path).expect("open the recording");
    let start = rec.start_ns();
    let id = rec
        .known_channels()
        .find(|c| c.topic == topics::SNAPSHOT)
        .expect("a snapshot channel")
        .id;
    rec.messages_from(0)
        .only([id])
        .map(|m| {
            let m = m.expect("a readable snapshot");
            let s: SwarmSnapshot = serde_json::from_slice(&m.data).expect("a snapshot's JSON");
            ((m.log_time - start) / 1_000_000, s)
        })
        .collect()
}

/// How many messages the file at `path` holds on each topic.
pub fn topic_counts(path: &Path) -> BTreeMap<String, u64> {
    let mut rec = Recording::open(path).expect("open the recording");
    let ids: BTreeMap<u16, String> = rec
        .known_channels()
        .map(|c| (c.id, c.topic.clone()))
        .collect();
    let mut counts = BTreeMap::new();
    for m in rec.messages_from(0) {
        let channel = m.expect("a readable message").channel;
        *counts.entry(ids[&channel].clone()).or_default() += 1;
    }
    counts
}

/// Blimp `name` in the swarm state `s`.
pub fn view<'a>(s: &'a SwarmSnapshot, name: &str) -> &'a BlimpView {
    s.blimps
        .iter()
        .find(|b| b.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("no blimp {name} in the snapshot"))
}

/// The recorded telemetry of blimp `name` with the blimp clock `t_ms`, if a recorded snapshot
/// shows that sample.
pub fn recorded_sample(
    recorded: &[(u64, SwarmSnapshot)],
    name: &str,
    t_ms: u32,
) -> Option<TelemetryView> {
    recorded
        .iter()
        .find_map(|(_, n)| view(n, name).telemetry.clone().filter(|x| x.t_ms == t_ms))
}

/// Follows the replay served by `h` until it ends (failing after `within`): for every swarm
/// state at least 1 s in with recorded snapshots within 700 ms of its position (the recorder
/// takes them at 2 Hz), calls `check(position_ms, replayed, near)`.
pub async fn follow_replay(
    h: &StationHandle,
    recorded: &[(u64, SwarmSnapshot)],
    within: Duration,
    mut check: impl FnMut(u64, &SwarmSnapshot, &[&SwarmSnapshot]),
) {
    let mut w = h.watch();
    let deadline = tokio::time::Instant::now() + within;
    loop {
        let _ = tokio::time::timeout(Duration::from_millis(100), w.rx.changed()).await;
        let s = w.seen();
        assert!(
            tokio::time::Instant::now() < deadline,
            "the replay did not end"
        );
        let Some(r) = s.replay.clone() else { continue };
        if r.ended {
            return;
        }
        let p = r.position_ms;
        let near: Vec<&SwarmSnapshot> = recorded
            .iter()
            .filter(|(t, _)| t.abs_diff(p) <= 700)
            .map(|(_, s)| s)
            .collect();
        if near.is_empty() || p < 1000 {
            continue;
        }
        check(p, &s, near.as_slice());
    }
}
