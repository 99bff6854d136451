//! Ingest: serial bytes of full authenticated Telemetry and Heartbeat frames from 100 blimps →
//! COBS/CRC/postcard decode → tag check and replay window → swarm state. One core.
//!
//! `cargo bench -p mochi-station --bench ingest -- --warm-up-time 1 --measurement-time 3`

use std::collections::HashMap;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mochi_proto::auth::{Key, seal};
use mochi_proto::frame::{FrameDecoder, MAX_FRAME, encode};
use mochi_proto::radio::MAX_RADIO_FRAME;
use mochi_proto::serial::{DongleToHost, Payload};
use mochi_station::config::{Member, Roster, Timing};
use mochi_station::fake::{FakeBlimp, fake_mac};
use mochi_station::link::Inbound;
use mochi_station::native::open_frame;
use mochi_station::swarm::{Input, SwarmState};

const BLIMPS: u8 = 100;
const FRAMES: usize = 20_000;

fn stream(key: &Key) -> Vec<u8> {
    let mut blimps: Vec<FakeBlimp> = (1..=BLIMPS).map(FakeBlimp::new).collect();
    let mut bytes = Vec::new();
    let mut buf = [0u8; MAX_FRAME];
    for k in 0..FRAMES {
        let b = &mut blimps[k % BLIMPS as usize];
        // One heartbeat for every five telemetry frames (2 Hz vs 10 Hz).
        let rx = if (k / BLIMPS as usize).is_multiple_of(5) {
            b.heartbeat()
        } else {
            b.telemetry()
        };
        let mut sealed = [0u8; MAX_RADIO_FRAME];
        let n = seal(key, &rx.header, &rx.body, &mut sealed).expect("seal");
        let msg = DongleToHost::Received {
            src: rx.mac,
            rssi: rx.rssi,
            payload: Payload::from_slice(&sealed[..n]).expect("payload"),
        };
        let m = encode(&msg, &mut buf).expect("encode");
        bytes.extend_from_slice(&buf[..m]);
    }
    bytes
}

fn bench(c: &mut Criterion) {
    let key = Key::new([3; 32]);
    let bytes = stream(&key);
    let mut roster = Roster::empty(1);
    for k in 1..=BLIMPS {
        roster
            .add(Member {
                name: format!("b{k}"),
                id: k,
                mac: fake_mac(k),
                channel: 1,
            })
            .expect("roster");
    }
    let mut g = c.benchmark_group("ingest");
    g.throughput(Throughput::Elements(FRAMES as u64));
    g.bench_function("bytes_to_state_100_blimps", |bch| {
        let mut state = SwarmState::new(roster.clone(), Timing::default(), 1);
        let mut out = Vec::with_capacity(64);
        let mut now = 0u64;
        bch.iter_batched(
            HashMap::new,
            |mut windows| {
                let mut dec: FrameDecoder<DongleToHost> = FrameDecoder::new();
                let mut accepted = 0usize;
                dec.feed_slice(&bytes, |m| {
                    if let Ok(DongleToHost::Received { src, rssi, payload }) = m
                        && let Ok(rx) = open_frame(&key, 1, &mut windows, src, rssi, &payload)
                    {
                        accepted += 1;
                        now += 1;
                        state.handle(Input::Link(Inbound::Radio(rx)), now / 100, &mut out);
                        out.clear();
                    }
                });
                assert_eq!(accepted, FRAMES);
            },
            criterion::BatchSize::LargeInput,
        )
    });
    g.bench_function("bytes_to_authentic_frames_only", |bch| {
        bch.iter_batched(
            HashMap::new,
            |mut windows| {
                let mut dec: FrameDecoder<DongleToHost> = FrameDecoder::new();
                let mut accepted = 0usize;
                dec.feed_slice(&bytes, |m| {
                    if let Ok(DongleToHost::Received { src, rssi, payload }) = m
                        && open_frame(&key, 1, &mut windows, src, rssi, &payload).is_ok()
                    {
                        accepted += 1;
                    }
                });
                assert_eq!(accepted, FRAMES);
            },
            criterion::BatchSize::LargeInput,
        )
    });
    // The swarm state alone, on frames already opened.
    let mut windows = HashMap::new();
    let mut frames = Vec::with_capacity(FRAMES);
    let mut dec: FrameDecoder<DongleToHost> = FrameDecoder::new();
    dec.feed_slice(&bytes, |m| {
        if let Ok(DongleToHost::Received { src, rssi, payload }) = m
            && let Ok(rx) = open_frame(&key, 1, &mut windows, src, rssi, &payload)
        {
            frames.push(rx);
        }
    });
    g.bench_function("state_only", |bch| {
        let mut state = SwarmState::new(roster.clone(), Timing::default(), 1);
        let mut out = Vec::with_capacity(64);
        let mut now = 0u64;
        bch.iter_batched(
            || frames.clone(),
            |fs| {
                for rx in fs {
                    now += 1;
                    state.handle(Input::Link(Inbound::Radio(rx)), now / 100, &mut out);
                    out.clear();
                }
            },
            criterion::BatchSize::LargeInput,
        )
    });
    g.finish();
}

#[allow(missing_docs)]
mod group {
    use super::*;
    criterion_group!(benches, bench);
}
criterion_main!(group::benches);
