//! Ingest: serial bytes of full authenticated Telemetry and Heartbeat frames from 100 blimps →
//! COBS/CRC/postcard decode → tag check and replay window → body decode → swarm state. One
//! core. Besides the whole path, each stage is timed alone on the same frames:
//!
//! | case | what |
//! |---|---|
//! | `bytes_to_state_100_blimps` | the whole path (the goal: ≥ 1 M frames/s) |
//! | `bytes_to_authentic_frames_only` | the whole path without the swarm state |
//! | `stage_frame_decode` | serial bytes → `DongleToHost::Received` (COBS, CRC-32C, postcard) |
//! | `stage_auth_prekeyed` | HMAC tag check with the pre-keyed [`AuthKey`] |
//! | `stage_auth_rekeyed` | the same with [`Key`] (keys the HMAC per frame: the old path) |
//! | `stage_body_decode` | radio body postcard decode |
//! | `stage_open_frame` | the driver's whole open: header, tag, replay window, body |
//! | `state_only` | the swarm state on frames already opened |
//!
//! Times are **on-CPU time of the benchmark thread** (`/proc/thread-self/schedstat`), not wall
//! time: the machine is shared, and a wall clock would count the time other processes held
//! the core. The kernel updates that counter at each scheduler tick (about 4 ms), so single
//! samples are coarse; criterion's regression over 100 samples averages it out. Where the
//! file is missing, wall time is used.
//!
//! `cargo bench -p mochi-station --bench ingest -- --warm-up-time 1 --measurement-time 3`

mod common;

use std::collections::HashMap;
use std::hint::black_box;

use criterion::{BatchSize, Criterion, Throughput};
use mochi_proto::auth::{AuthKey, Key, authenticate, authenticate_with};
use mochi_proto::radio::{Body, HEADER_LEN, TAG_LEN};
use mochi_proto::serial::Payload;
use mochi_station::config::Timing;
use mochi_station::link::Inbound;
use mochi_station::native::open_frame;
use mochi_station::swarm::{Input, SwarmState};

const BLIMPS: u8 = 100;
const FRAMES: usize = 20_000;

use common::OnCpu;

fn bench(c: &mut Criterion<OnCpu>) {
    let key = Key::new([3; 32]);
    let akey: AuthKey = key.keyed();
    let bytes = common::stream(&key, BLIMPS, FRAMES, |_, _| {});
    let roster = common::roster(BLIMPS);
    let mut g = c.benchmark_group("ingest");
    g.throughput(Throughput::Elements(FRAMES as u64));
    g.bench_function("bytes_to_state_100_blimps", |bch| {
        let mut state = SwarmState::new(roster.clone(), Timing::default(), 1);
        let mut out = Vec::with_capacity(64);
        let mut now = 0u64;
        bch.iter_batched(
            HashMap::new,
            |mut windows| {
                let mut accepted = 0usize;
                common::each_received(&bytes, |src, rssi, payload| {
                    if let Ok(rx) = open_frame(&akey, 1, &mut windows, src, rssi, &payload) {
                        accepted += 1;
                        now += 1;
                        state.handle(Input::Link(Inbound::Radio(rx)), now / 100, &mut out);
                        out.clear();
                    }
                });
                assert_eq!(accepted, FRAMES);
            },
            BatchSize::LargeInput,
        )
    });
    g.bench_function("bytes_to_authentic_frames_only", |bch| {
        bch.iter_batched(
            HashMap::new,
            |mut windows| {
                let mut accepted = 0usize;
                common::each_received(&bytes, |src, rssi, payload| {
                    if open_frame(&akey, 1, &mut windows, src, rssi, &payload).is_ok() {
                        accepted += 1;
                    }
                });
                assert_eq!(accepted, FRAMES);
            },
            BatchSize::LargeInput,
        )
    });

    // ---- stages ----
    g.bench_function("stage_frame_decode", |bch| {
        bch.iter(|| {
            let mut n = 0usize;
            common::each_received(black_box(&bytes), |_, _, payload| n += payload.len());
            n
        })
    });
    // The received payloads (sealed radio frames) and their senders.
    let mut received: Vec<(mochi_proto::ids::Mac, i8, Payload)> = Vec::with_capacity(FRAMES);
    common::each_received(&bytes, |src, rssi, payload| {
        received.push((src, rssi, payload))
    });
    assert_eq!(received.len(), FRAMES);
    g.bench_function("stage_auth_prekeyed", |bch| {
        bch.iter(|| {
            received
                .iter()
                .filter(|(_, _, p)| authenticate_with(&akey, black_box(p)).is_ok())
                .count()
        })
    });
    g.bench_function("stage_auth_rekeyed", |bch| {
        bch.iter(|| {
            received
                .iter()
                .filter(|(_, _, p)| authenticate(&key, black_box(p)).is_ok())
                .count()
        })
    });
    let bodies: Vec<(u8, Vec<u8>)> = received
        .iter()
        .map(|(_, _, p)| (p[1], p[HEADER_LEN..p.len() - TAG_LEN].to_vec()))
        .collect();
    g.bench_function("stage_body_decode", |bch| {
        bch.iter(|| {
            bodies
                .iter()
                .filter(|(kind, b)| Body::decode(*kind, black_box(b)).is_ok())
                .count()
        })
    });
    g.bench_function("stage_open_frame", |bch| {
        bch.iter_batched(
            HashMap::new,
            |mut windows| {
                let n = received
                    .iter()
                    .filter(|(src, rssi, p)| {
                        open_frame(&akey, 1, &mut windows, *src, *rssi, p).is_ok()
                    })
                    .count();
                assert_eq!(n, FRAMES);
            },
            BatchSize::LargeInput,
        )
    });

    // The swarm state alone, on frames already opened.
    let mut windows = HashMap::new();
    let frames: Vec<_> = received
        .iter()
        .filter_map(|(src, rssi, p)| open_frame(&akey, 1, &mut windows, *src, *rssi, p).ok())
        .collect();
    assert_eq!(frames.len(), FRAMES);
    // Eight passes per iteration: one pass (about 5 ms) is close to the on-CPU clock's tick.
    const PASSES: usize = 8;
    g.throughput(Throughput::Elements((FRAMES * PASSES) as u64));
    g.bench_function("state_only", |bch| {
        let mut state = SwarmState::new(roster.clone(), Timing::default(), 1);
        let mut out = Vec::with_capacity(64);
        let mut now = 0u64;
        // Each frame is cloned from the 20,000 opened ones as the driver's channel hands it
        // over: the working set stays in the cache, as a live station's frames are, so the
        // case times the state and not the memory a pre-built input of every pass would take.
        bch.iter(|| {
            for _ in 0..PASSES {
                for rx in frames.iter() {
                    now += 1;
                    state.handle(Input::Link(Inbound::Radio(rx.clone())), now / 100, &mut out);
                    out.clear();
                }
            }
        })
    });
    g.finish();
}

fn main() {
    common::main_on_cpu(bench);
}
