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
//!   committed, and the radio frames of the parameter exchange per blimp, each way and
//!   both together (batches, results, reads, commits, single-value frames and
//!   acknowledgements). Goal: fewer than 15 frames per blimp both ways at 0 % loss.
//! - Pushes under load (case 4): 12 blimps stopped and pushed, and a 13th on the same dongle
//!   switched to manual and back again and again ([`latency::switch_in_process`]: from the
//!   `manual.take` request to its first Control frame read at the dongle's serial input),
//!   first with no push running, then while pushes of the whole table to the 12 follow each
//!   other. The figures are the switch latency (p50, p99; goal: p99 during the pushes at
//!   most twice the idle p99) and the telemetry rate the station receives from the pushed
//!   blimps before and during the pushes (goal: at least half).
//!
//! `cargo bench -p mochi --bench param_push -- --help` lists the options (`--cases 0,2`
//! runs some cases only, as `MOCHI_PARAM_CASES=0,2` does; `--samples N` sets the manual
//! switches per condition).

// The measurements are the station's own latency bench's.
#[path = "../../../station/benches/common/latency.rs"]
mod latency;

mod twin_pty;

use std::time::{Duration, Instant};

use latency::{Seen, pct, switch_in_process, wait_online};
use mochi_api::rpc::Notification;
use mochi_proto::ids::Mac;
use mochi_proto::radio::{Kind, Mode};
use mochi_proto::serial::{Dest, SendRequest};
use mochi_sim::twin::{Twin, TwinConfig, blimp_mac};
use mochi_station::StationHandle;
use mochi_station::native::NativeOptions;
use mochi_station::swarm::{ClientId, Command, ParamPlan};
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

/// Frames of the exchange and Control frames on their way to a blimp (under load, the
/// manual blimp gets the Control frames, the pushed blimps the exchange).
fn exchange_or_control(req: &SendRequest) -> Option<Mac> {
    match (req.dst, req.payload.get(1)) {
        (Dest::Unicast(mac), Some(&k)) if exchange_kind(k) || k == Kind::Control as u8 => Some(mac),
        _ => None,
    }
}

/// Manual switches per condition of the load case (`--samples`).
const SAMPLES: usize = 40;
/// Blimps pushed in the load case; one more is flown manually.
const LOAD_PUSHED: usize = 12;
/// The load case's index in `--cases`.
const LOAD_CASE: usize = 4;

const HELP: &str = "\
param_push: parameter pushes of a real station to the twin over real ptys

options:
  --cases LIST   run these cases only (comma-separated; 0-3: the push table of 12 blimps
                 at 0, 10, 30 % loss and 100 blimps over 5 dongles; 4: manual-switch
                 latency and telemetry rate during pushes); MOCHI_PARAM_CASES does the same
  --samples N    manual switches per condition in case 4 (default 40)
  --help         this text
";

struct Args {
    only: Option<Vec<usize>>,
    samples: usize,
}

fn parse_list(v: &str) -> Vec<usize> {
    v.split(',').filter_map(|x| x.trim().parse().ok()).collect()
}

fn args() -> Args {
    let mut a = Args {
        only: std::env::var("MOCHI_PARAM_CASES")
            .ok()
            .map(|v| parse_list(&v)),
        samples: SAMPLES,
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--help" | "-h" => {
                print!("{HELP}");
                std::process::exit(0);
            }
            "--cases" => a.only = it.next().map(|v| parse_list(&v)),
            "--samples" => {
                a.samples = it
                    .next()
                    .and_then(|v| v.parse().ok())
                    .filter(|&n| n > 0)
                    .unwrap_or_else(|| {
                        eprintln!("--samples takes a positive number\n\n{HELP}");
                        std::process::exit(2)
                    })
            }
            // `cargo bench` passes `--bench` to a bench without the test harness.
            "--bench" => {}
            other => {
                eprintln!("unknown argument {other}\n\n{HELP}");
                std::process::exit(2);
            }
        }
    }
    a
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
    let args = args();
    let only = args.only;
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
    let wanted = |k: usize| only.as_ref().is_none_or(|o| o.contains(&k));
    if (0..CASES.len()).any(wanted) {
        println!(
            "| blimps | dongles | loss | committed | time to all committed and verified, ms | frames per blimp station → blimp (mean, max) | frames per blimp blimp → station (mean, max) | frames per blimp both ways (mean, max) |"
        );
        println!("|---|---|---|---|---|---|---|---|");
    }
    for (k, c) in CASES.iter().enumerate() {
        if wanted(k) {
            latency::block_on(run(c, values.clone()));
        }
    }
    if wanted(LOAD_CASE) {
        latency::block_on(under_load(values, args.samples));
    }
}

/// Every blimp of `names` stopped (landed or disarmed, mode Stop): asked again while its
/// heartbeat says another mode or a flying state (a blimp still arming after its boot
/// ignores the stop), at most 60 s.
async fn stop_all(h: &StationHandle, me: ClientId, names: &[String]) {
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
            .filter(|b| b.name.as_ref().is_some_and(|n| names.contains(n)))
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
}

/// One push of `values` with commit to `blimps`: its report, or why it failed.
async fn push(
    h: &StationHandle,
    me: ClientId,
    blimps: Vec<String>,
    values: Vec<(u16, mochi_proto::radio::Value)>,
) -> mochi_api::PushReport {
    let rep = h
        .request(
            me,
            Command::Params {
                blimps,
                plan: ParamPlan::Set {
                    values,
                    commit: true,
                },
            },
        )
        .await;
    match rep {
        Ok(v) => serde_json::from_value(v).expect("push report"),
        Err(e) => panic!("push failed: {e:?}"),
    }
}

/// Telemetry frames the dongles handed the station from the blimps `macs`.
fn telemetry_of(pty: &TwinPty, macs: &[Mac]) -> u64 {
    let kinds = pty.rx_kinds.lock().map(|m| m.clone()).unwrap_or_default();
    macs.iter()
        .map(|m| {
            kinds
                .get(&(*m, Kind::Telemetry as u8))
                .copied()
                .unwrap_or(0)
        })
        .sum()
}

/// The twin of `cfg` on its ptys (frames `watch` picks reported on `seen`), the station on
/// them, this bench's client, and how many blimps were online within 60 s. Bind every field
/// (no `..`): the folder, the snapshot watch and the notes live as long as the rig.
struct Rig {
    _dir: tempfile::TempDir,
    pty: TwinPty,
    station: Station,
    h: StationHandle,
    /// Keeps the station's published snapshot current (`latest`).
    _watch: mochi_station::station::SnapshotWatch,
    _notes: mpsc::Receiver<Notification>,
    me: ClientId,
    online: usize,
    seen: Seen,
}

async fn rig(cfg: TwinConfig, watch: twin_pty::Watch) -> Rig {
    let dir = tempfile::tempdir().expect("tempdir");
    let roster = TwinPty::roster(&cfg);
    let (swarm, n) = (cfg.swarm, cfg.blimps);
    let (seen_tx, seen) = mpsc::unbounded_channel();
    let pty = TwinPty::serve(Twin::new(cfg), dir.path(), watch, seen_tx);
    let links = pty.native_links(KEY, swarm, &NativeOptions::default());
    let station = Station::spawn_links(StationOptions::new(roster, 1), links);
    let h = station.handle.clone();
    let watch = h.watch();
    let (notes, keep) = mpsc::channel(1024);
    let me = h.register(notes).await;
    let every = Duration::from_millis(100);
    let online = wait_online(&h, me, n, every, Duration::from_secs(60)).await;
    Rig {
        _dir: dir,
        pty,
        station,
        h,
        _watch: watch,
        _notes: keep,
        me,
        online,
        seen,
    }
}

/// Case 4 (see the module docs).
async fn under_load(values: Vec<(u16, mochi_proto::radio::Value)>, samples: usize) {
    let cfg = TwinConfig {
        blimps: LOAD_PUSHED + 1,
        dongles: 1,
        key: Some(KEY),
        seed: 9,
        ..Default::default()
    };
    let Rig {
        pty,
        station,
        h,
        me,
        online,
        mut seen,
        _dir,
        _watch,
        _notes,
    } = rig(cfg, exchange_or_control).await;
    let pushed: Vec<String> = (1..=LOAD_PUSHED).map(|k| format!("b{k}")).collect();
    let pushed_macs: Vec<Mac> = (0..LOAD_PUSHED).map(blimp_mac).collect();
    let manual = vec![(format!("b{}", LOAD_PUSHED + 1), blimp_mac(LOAD_PUSHED))];
    // The manual blimp's frames (Control) to the switches, the rest dropped.
    let (manual_tx, mut manual_seen): (_, Seen) = mpsc::unbounded_channel();
    let manual_mac = manual[0].1;
    tokio::spawn(async move {
        while let Some((mac, t)) = seen.recv().await {
            if mac == manual_mac && manual_tx.send((mac, t)).is_err() {
                break;
            }
        }
    });
    stop_all(&h, me, &pushed).await;
    // The manual blimp armed (Manual is refused while booting).
    tokio::time::sleep(Duration::from_secs(3)).await;
    let within = Duration::from_secs(1);

    // Idle: telemetry of the pushed blimps, then the switches.
    let tel0 = telemetry_of(&pty, &pushed_macs);
    let t0 = Instant::now();
    tokio::time::sleep(Duration::from_secs(5)).await;
    let rate_before = (telemetry_of(&pty, &pushed_macs) - tel0) as f64
        / t0.elapsed().as_secs_f64()
        / LOAD_PUSHED as f64;
    let mut idle = switch_in_process(&h, me, &manual, samples, &mut manual_seen, within).await;

    // During: pushes one after the other until the switches are done.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (h2, stop2, names) = (h.clone(), stop.clone(), pushed.clone());
    let tel1 = telemetry_of(&pty, &pushed_macs);
    let t1 = Instant::now();
    let pusher = tokio::spawn(async move {
        let (mut n, mut committed, mut took) = (0usize, 0usize, Vec::new());
        while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
            let t = Instant::now();
            let rep = push(&h2, me, names.clone(), values.clone()).await;
            took.push(t.elapsed());
            n += 1;
            committed += rep
                .results
                .iter()
                .filter(|r| r.outcome == mochi_api::Outcome::Committed)
                .count();
        }
        (n, committed, took)
    });
    // The first push under way.
    tokio::time::sleep(Duration::from_millis(50)).await;
    let mut during = switch_in_process(&h, me, &manual, samples, &mut manual_seen, within).await;
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let (pushes, committed, mut took) = pusher.await.expect("pusher");
    let rate_during = (telemetry_of(&pty, &pushed_macs) - tel1) as f64
        / t1.elapsed().as_secs_f64()
        / LOAD_PUSHED as f64;

    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let quant = |v: &mut Vec<Duration>, p: f64| {
        if v.is_empty() {
            f64::NAN
        } else {
            ms(pct(v, p))
        }
    };
    println!();
    println!(
        "pushes under load: {LOAD_PUSHED} blimps stopped and pushed, 1 more switched to manual, one dongle, 0 % loss ({online} online); {pushes} pushes of the whole table during the switches, {committed} of {} blimp pushes committed, time to committed p50 {:.0} ms",
        pushes * LOAD_PUSHED,
        quant(&mut took, 0.5),
    );
    println!("| measurement | idle | during pushes | goal |");
    println!("|---|---|---|---|");
    println!(
        "| manual switch → first Control frame at the dongle, p50 ms (n = {}, {}) | {:.3} | {:.3} | |",
        idle.len(),
        during.len(),
        quant(&mut idle, 0.5),
        quant(&mut during, 0.5),
    );
    let (p99_idle, p99_during) = (quant(&mut idle, 0.99), quant(&mut during, 0.99));
    println!(
        "| manual switch → first Control frame at the dongle, p99 ms | {p99_idle:.3} | {p99_during:.3} | during ≤ 2 × idle: {} |",
        if p99_during <= 2.0 * p99_idle {
            "met"
        } else {
            "not met"
        },
    );
    println!(
        "| telemetry received per pushed blimp, Hz | {rate_before:.1} | {rate_during:.1} | during ≥ half: {} |",
        if rate_during >= 0.5 * rate_before {
            "met"
        } else {
            "not met"
        },
    );
    station.shutdown();
    drop(pty);
}

async fn run(c: &Case, values: Vec<(u16, mochi_proto::radio::Value)>) {
    let mut cfg = TwinConfig {
        blimps: c.blimps,
        dongles: c.dongles,
        key: Some(KEY),
        seed: 9,
        ..Default::default()
    };
    cfg.air.loss = c.loss;
    let Rig {
        pty,
        station,
        h,
        me,
        online,
        mut seen,
        _dir,
        _watch,
        _notes,
    } = rig(cfg, exchange_frame).await;
    // Landed and disarmed: every blimp stopped.
    let names: Vec<String> = (1..=c.blimps).map(|k| format!("b{k}")).collect();
    stop_all(&h, me, &names).await;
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
    let rep = push(&h, me, vec!["all".into()], values).await;
    let took = t0.elapsed();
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
    let both: Vec<u64> = to_blimp
        .iter()
        .zip(&from_blimp)
        .map(|(a, b)| a + b)
        .collect();
    // The blimps' frames of the exchange by kind (what the frames are spent on).
    let mut by_kind = std::collections::BTreeMap::new();
    for ((mac, k), n) in &rx1 {
        if exchange_kind(*k) && (0..c.blimps).any(|i| blimp_mac(i) == *mac) {
            let d = n - rx0.get(&(*mac, *k)).copied().unwrap_or(0);
            let name = Kind::from_u8(*k).map_or_else(|| format!("{k:#x}"), |k| format!("{k:?}"));
            *by_kind.entry(name).or_insert(0u64) += d;
        }
    }
    eprintln!("blimp → station by kind, all blimps: {by_kind:?}");
    let stat = |v: &[u64]| {
        let mean = v.iter().sum::<u64>() as f64 / v.len().max(1) as f64;
        format!("{mean:.1}, {}", v.iter().max().copied().unwrap_or(0))
    };
    println!(
        "| {} | {} | {:.0} % | {committed} of {} ({online} online) | {:.0} | {} | {} | {} |",
        c.blimps,
        c.dongles,
        c.loss * 100.0,
        c.blimps,
        took.as_secs_f64() * 1e3,
        stat(&to_blimp),
        stat(&from_blimp),
        stat(&both),
    );
    station.shutdown();
    drop(pty);
}
