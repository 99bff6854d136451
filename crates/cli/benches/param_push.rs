//! Parameter pushes of a real station over real pseudo-terminals (a bench binary, not a
//! timed test): the whole table (`config/params/default.toml`) to the twin's blimps, landed
//! and disarmed so that the commit is allowed.
//!
//! - The twin (`mochi_sim::Twin`) is served on one pty per dongle by [`twin_pty`], which
//!   counts every radio frame the station hands a dongle (at the dongle's serial input) and
//!   every radio frame a dongle hands the station, by blimp and message kind.
//! - The station is the real `Station` with one `NativeLink::serial` per pty; its frames to
//!   the air leave through the dongle pacer of the native driver.
//! - Cases: 12 blimps on one dongle at 0, 10 and 30 % radio loss (the twin's air model,
//!   each attempt), and 100 blimps over 5 dongles at 0 %.
//! - Each case: every blimp is stopped (disarmed, a safe state); then one `param.push`
//!   of the whole table with commit to every blimp; the figures are the time from the
//!   request to the report (every blimp committed and verified, or failed), the blimps
//!   committed, and the radio frames of the parameter exchange per blimp, both ways
//!   (batches, results, reads, commits, single-value frames and acknowledgements).
//!
//! `cargo bench -p mochi --bench param_push` (`MOCHI_PARAM_CASES=0,2` runs some cases only).

// The measurements are the station's own latency bench's.
#[path = "../../../station/benches/common/latency.rs"]
mod latency;

mod twin_pty;

use std::time::{Duration, Instant};

use latency::wait_online;
use mochi_proto::ids::Mac;
use mochi_proto::radio::{Kind, Mode};
use mochi_proto::serial::{Dest, SendRequest};
use mochi_sim::twin::{Twin, TwinConfig, blimp_mac};
use mochi_station::native::NativeOptions;
use mochi_station::swarm::{Command, ParamPlan};
use mochi_station::{Station, StationOptions};
use tokio::sync::mpsc;
use twin_pty::TwinPty;

const KEY: [u8; 32] = [0x70; 32];

/// Kinds of the parameter exchange (acknowledgements included).
fn exchange_kind(k: u8) -> bool {
    Kind::from_u8(k).is_some_and(|k| {
        matches!(
            k,
            Kind::ParamGet
                | Kind::ParamSet
                | Kind::ParamValue
                | Kind::ParamCommit
                | Kind::ParamRevert
                | Kind::ParamCommitResult
                | Kind::ParamSetBatch
                | Kind::ParamBatchResult
                | Kind::ParamRead
                | Kind::ParamValues
                | Kind::Ack
        )
    })
}

/// Frames of the exchange on their way to a blimp.
fn exchange_frame(req: &SendRequest) -> Option<Mac> {
    match (req.dst, req.payload.get(1)) {
        (Dest::Unicast(mac), Some(&k)) if exchange_kind(k) => Some(mac),
        _ => None,
    }
}

struct Case {
    blimps: usize,
    dongles: usize,
    loss: f64,
}

const CASES: [Case; 4] = [
    Case {
        blimps: 12,
        dongles: 1,
        loss: 0.0,
    },
    Case {
        blimps: 12,
        dongles: 1,
        loss: 0.1,
    },
    Case {
        blimps: 12,
        dongles: 1,
        loss: 0.3,
    },
    Case {
        blimps: 100,
        dongles: 5,
        loss: 0.0,
    },
];

fn main() {
    let only: Option<Vec<usize>> = std::env::var("MOCHI_PARAM_CASES")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect());
    let profile_path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/params/default.toml"
    );
    let text = std::fs::read_to_string(profile_path).expect("config/params/default.toml");
    let profile = mochi_params::profile::parse_profile("default.toml", &text).expect("profile");
    let values: Vec<_> = profile
        .settings
        .iter()
        .map(|s| (s.def.id, s.value))
        .collect();
    println!(
        "| blimps | dongles | loss | committed | time to all committed and verified, ms | frames per blimp station → blimp (mean, max) | frames per blimp blimp → station (mean, max) |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (k, c) in CASES.iter().enumerate() {
        if only.as_ref().is_some_and(|o| !o.contains(&k)) {
            continue;
        }
        latency::block_on(run(c, values.clone()));
    }
}

async fn run(c: &Case, values: Vec<(u16, mochi_proto::radio::Value)>) {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut cfg = TwinConfig {
        blimps: c.blimps,
        dongles: c.dongles,
        key: Some(KEY),
        seed: 9,
        ..Default::default()
    };
    cfg.air.loss = c.loss;
    let roster = TwinPty::roster(&cfg);
    let swarm = cfg.swarm;
    let (seen_tx, mut seen) = mpsc::unbounded_channel();
    let pty = TwinPty::serve(Twin::new(cfg), dir.path(), exchange_frame, seen_tx);
    let links = pty.native_links(KEY, swarm, &NativeOptions::default());
    let station = Station::spawn_links(StationOptions::new(roster, 1), links);
    let h = station.handle.clone();
    // Keeps the station's published snapshot current (`latest`).
    let _watch = h.watch();
    let (notes, _keep) = mpsc::channel(1024);
    let me = h.register(notes).await;
    let online = wait_online(
        &h,
        me,
        c.blimps,
        Duration::from_millis(100),
        Duration::from_secs(60),
    )
    .await;
    // Landed and disarmed: every blimp stopped (again while its heartbeat says another mode
    // or a flying state; a blimp still arming after its boot ignores the stop), at most 60 s.
    let safe = |s: Option<mochi_api::FlightState>| {
        matches!(
            s,
            Some(mochi_api::FlightState::Disarmed | mochi_api::FlightState::Landed)
        )
    };
    let t = Instant::now();
    loop {
        let snap = h.latest();
        let unsafe_: Vec<String> = snap
            .blimps
            .iter()
            .filter(|b| !safe(b.state) || b.mode != Some(mochi_api::Mode::Stop))
            .filter_map(|b| b.name.clone())
            .collect();
        if unsafe_.is_empty() || t.elapsed() > Duration::from_secs(60) {
            if !unsafe_.is_empty() {
                eprintln!("not disarmed after 60 s: {unsafe_:?}");
            }
            break;
        }
        for name in unsafe_ {
            let _ = h
                .request(
                    me,
                    Command::SetMode {
                        blimp: name,
                        mode: Mode::Stop,
                    },
                )
                .await;
        }
        tokio::time::sleep(Duration::from_millis(1500)).await;
    }
    tokio::time::sleep(Duration::from_secs(1)).await;
    let mut states = std::collections::BTreeMap::new();
    for b in &h.latest().blimps {
        *states
            .entry(format!("{:?}/{:?}", b.mode, b.state))
            .or_insert(0) += 1;
    }
    eprintln!("before the push (mode/state): {states:?}");
    while seen.try_recv().is_ok() {}
    let rx0 = pty.rx_kinds.lock().map(|m| m.clone()).unwrap_or_default();

    let t0 = Instant::now();
    let rep = h
        .request(
            me,
            Command::Params {
                blimps: vec!["all".into()],
                plan: ParamPlan::Set {
                    values,
                    commit: true,
                },
            },
        )
        .await;
    let took = t0.elapsed();
    let rep: mochi_api::PushReport = match rep {
        Ok(v) => serde_json::from_value(v).expect("push report"),
        Err(e) => panic!("push failed: {e:?}"),
    };
    let committed = rep
        .results
        .iter()
        .filter(|r| r.outcome == mochi_api::Outcome::Committed)
        .count();
    for r in rep
        .results
        .iter()
        .filter(|r| r.outcome != mochi_api::Outcome::Committed)
    {
        eprintln!(
            "{}: {:?} at {}: {:?}",
            r.blimp, r.outcome, r.stage, r.reason
        );
    }

    let mut to_blimp = vec![0u64; c.blimps];
    while let Ok((mac, _)) = seen.try_recv() {
        if let Some(i) = (0..c.blimps).find(|&i| blimp_mac(i) == mac) {
            to_blimp[i] += 1;
        }
    }
    let rx1 = pty.rx_kinds.lock().map(|m| m.clone()).unwrap_or_default();
    let from_blimp: Vec<u64> = (0..c.blimps)
        .map(|i| {
            rx1.iter()
                .filter(|((mac, k), _)| *mac == blimp_mac(i) && exchange_kind(*k))
                .map(|(key, n)| n - rx0.get(key).copied().unwrap_or(0))
                .sum()
        })
        .collect();
    let stat = |v: &[u64]| {
        let mean = v.iter().sum::<u64>() as f64 / v.len().max(1) as f64;
        format!("{mean:.1}, {}", v.iter().max().copied().unwrap_or(0))
    };
    println!(
        "| {} | {} | {:.0} % | {committed} of {} ({online} online) | {:.0} | {} | {} |",
        c.blimps,
        c.dongles,
        c.loss * 100.0,
        c.blimps,
        took.as_secs_f64() * 1e3,
        stat(&to_blimp),
        stat(&from_blimp),
    );
    station.shutdown();
    drop(pty);
}
