//! Replay: open a one-hour recording of 12 blimps and seek to its middle. Goal: < 100 ms.
//!
//! The recording is written once by the recorder's own code ([`InlineRecorder`]): 12
//! blimps, telemetry at 10 Hz with values that change every frame, heartbeats at 2 Hz, each
//! as the raw sealed frame and as JSON, the station snapshot and per-blimp link views at
//! 2 Hz, flushed every second — about what `mochi station` writes in an hour. It is cached in
//! the target dir (`replay-bench-1h-12.mcap`), with a copy cut in the middle of a chunk near
//! its end (`…-killed.mcap`: what a SIGKILL leaves, without a summary).
//!
//! | case | what |
//! |---|---|
//! | `open_seek_mid/finished` | open through the summary, first message at the middle |
//! | `open_seek_mid/killed_linear_scan` | open by one linear scan, first message at the middle |
//! | `open_seek_preroll/finished` | as the replay driver seeks: read the 5 s before the middle |
//!
//! `cargo bench -p mochi-station --bench replay -- --warm-up-time 1 --measurement-time 3`

mod common;

use std::f32::consts::{PI, TAU};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use common::Lcg;
use criterion::{Criterion, criterion_group, criterion_main};
use mochi_proto::auth::{Key, seal};
use mochi_proto::radio::{Body, MAX_RADIO_FRAME};
use mochi_record::WriterOptions;
use mochi_record::read::Recording;
use mochi_station::config::{Roster, Timing};
use mochi_station::fake::FakeBlimp;
use mochi_station::link::{FrameDir, FrameVerdict, Inbound, RawFrame};
use mochi_station::recorder::{InlineRecorder, StartInfo};
use mochi_station::swarm::{Input, SwarmState};

const BLIMPS: u8 = 12;
const SECONDS: u64 = 3600;
const T0: u64 = 1_790_000_000_000_000_000;

fn roster() -> Roster {
    common::roster(BLIMPS)
}

/// Writes the hour (see the module docs).
fn generate(path: &Path) {
    let key = Key::new([3; 32]);
    let file = std::fs::File::create(path).expect("create the bench recording");
    let info = StartInfo {
        version: "bench".into(),
        epoch: 1,
        links: vec!["native:bench".into()],
        roster: roster(),
    };
    let mut rec = InlineRecorder::new(
        Box::new(std::io::BufWriter::new(file)),
        WriterOptions::default(),
        info,
        T0,
    )
    .expect("recorder");
    let mut state = SwarmState::new(roster(), Timing::default(), 1);
    let mut out = Vec::new();
    let mut blimps: Vec<FakeBlimp> = (1..=BLIMPS).map(FakeBlimp::new).collect();
    let mut noise = Lcg(7);
    let mut sealed = [0u8; MAX_RADIO_FRAME];
    for step in 0..SECONDS * 10 {
        let t_step = T0 + step * 100_000_000;
        let ts = step as f32 / 10.0;
        for (i, b) in blimps.iter_mut().enumerate() {
            let t = t_step + i as u64 * 7_000_000;
            let mut frames = vec![b.telemetry()];
            if step % 5 == i as u64 % 5 {
                frames.push(b.heartbeat());
            }
            for mut rx in frames {
                if let Body::Telemetry(tm) = &mut rx.body {
                    let p = ts + i as f32;
                    tm.height = 1.5 + 0.4 * (0.3 * p).sin() + 0.01 * noise.f();
                    tm.vz = 0.12 * (0.3 * p).cos() + 0.01 * noise.f();
                    tm.yaw = (0.2 * p) % TAU - PI;
                    tm.yaw_rate = 0.2 + 0.05 * noise.f();
                    tm.yaw_sp = tm.yaw + 0.05 * noise.f();
                    tm.fx_sp = 0.3 + 0.1 * noise.f();
                    tm.motors = [0.4 + 0.1 * noise.f(), 0.4 + 0.1 * noise.f()];
                    tm.servos = [0.2 * noise.f(), 0.2 * noise.f()];
                }
                let n = seal(&key, &rx.header, &rx.body, &mut sealed).expect("seal");
                rec.frame(
                    t,
                    RawFrame {
                        link: 0,
                        dir: FrameDir::Rx,
                        mac: rx.mac,
                        rssi: rx.rssi,
                        verdict: FrameVerdict::Accepted,
                        bytes: sealed[..n].to_vec(),
                    },
                );
                rec.radio(t, rx.clone());
                state.handle(
                    Input::Link(Inbound::Radio(rx)),
                    (t - T0) / 1_000_000,
                    &mut out,
                );
                out.clear();
            }
        }
        if step % 5 == 0 {
            let now_ms = (t_step - T0) / 1_000_000;
            let mut s = state.snapshot(now_ms);
            s.wall_ms = t_step / 1_000_000;
            rec.snapshot(t_step, Arc::new(s));
        }
        rec.tick(t_step);
    }
    let st = rec.finish();
    assert_eq!(st.state, "stopped", "{st:?}");
}

/// The cached recordings: (finished, killed).
fn recordings() -> (PathBuf, PathBuf) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let full = dir.join("replay-bench-1h-12.mcap");
    let killed = dir.join("replay-bench-1h-12-killed.mcap");
    let ok = Recording::open(&full)
        .is_ok_and(|r| r.indexed() && r.duration_ns() > (SECONDS - 2) * 1_000_000_000);
    if !ok {
        eprintln!("writing the one-hour recording {} (once) …", full.display());
        let t = std::time::Instant::now();
        generate(&full);
        eprintln!("written in {:.1} s", t.elapsed().as_secs_f64());
    }
    if !killed.exists() || !ok {
        let rec = Recording::open(&full).expect("open");
        let chunks = rec.chunks();
        let c = chunks[chunks.len() * 9 / 10];
        let bytes = std::fs::read(&full).expect("read");
        std::fs::write(&killed, &bytes[..(c.offset + c.length / 2) as usize]).expect("write");
    }
    (full, killed)
}

fn open_seek(path: &Path, frac: f64) -> u64 {
    let mut rec = Recording::open(path).expect("open");
    let mid = rec.start_ns() + (rec.duration_ns() as f64 * frac) as u64;
    let m = rec
        .messages_from(mid)
        .next()
        .expect("a message")
        .expect("readable");
    assert!(m.log_time >= mid);
    m.log_time
}

fn bench(c: &mut Criterion) {
    let (full, killed) = recordings();
    {
        let f = Recording::open(&full).expect("open");
        let k = Recording::open(&killed).expect("open");
        println!(
            "recording: {:.1} MB, {} messages, {} chunks, {:.0} s; killed copy: {:.1} MB, {} chunks by linear scan ({})",
            f.file_len() as f64 / 1e6,
            f.message_count().unwrap_or(0),
            f.chunks().len(),
            f.duration_ns() as f64 / 1e9,
            k.file_len() as f64 / 1e6,
            k.chunks().len(),
            k.torn().unwrap_or("-"),
        );
    }
    let mut g = c.benchmark_group("open_seek_mid");
    g.bench_function("finished", |b| b.iter(|| open_seek(&full, 0.5)));
    g.bench_function("killed_linear_scan", |b| b.iter(|| open_seek(&killed, 0.5)));
    g.finish();
    let mut g = c.benchmark_group("open_seek_preroll");
    g.bench_function("finished", |b| {
        b.iter(|| {
            let mut rec = Recording::open(&full).expect("open");
            let mid = rec.start_ns() + rec.duration_ns() / 2;
            let mut n = 0u32;
            for m in rec.messages_from(mid - 5_000_000_000) {
                if m.expect("readable").log_time >= mid {
                    break;
                }
                n += 1;
            }
            n
        })
    });
    g.finish();
}

#[allow(missing_docs)]
mod group {
    use super::*;
    criterion_group! {
        name = benches;
        config = Criterion::default().sample_size(20);
        targets = bench
    }
}
criterion_main!(group::benches);
