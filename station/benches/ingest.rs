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

use std::collections::HashMap;
use std::hint::black_box;

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use mochi_proto::auth::{AuthKey, Key, authenticate, authenticate_with, seal};
use mochi_proto::frame::{FrameDecoder, MAX_FRAME, encode};
use mochi_proto::radio::{Body, HEADER_LEN, MAX_RADIO_FRAME, TAG_LEN};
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

fn roster() -> Roster {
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
    roster
}

/// On-CPU nanoseconds of the calling thread (see the module docs).
struct OnCpu {
    start: std::time::Instant,
}

impl OnCpu {
    fn now(&self) -> u64 {
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .ok()
            .and_then(|t| t.split_whitespace().next()?.parse().ok())
            .unwrap_or_else(|| self.start.elapsed().as_nanos() as u64)
    }
}

impl Measurement for OnCpu {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        self.now()
    }
    fn end(&self, i: u64) -> u64 {
        self.now().saturating_sub(i)
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuFormatter
    }
}

/// Formats CPU nanoseconds like criterion's wall-time formatter.
struct CpuFormatter;

impl ValueFormatter for CpuFormatter {
    fn scale_values(&self, ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if ns < 1e3 {
            (1.0, "ns cpu")
        } else if ns < 1e6 {
            (1e-3, "µs cpu")
        } else if ns < 1e9 {
            (1e-6, "ms cpu")
        } else {
            (1e-9, "s cpu")
        };
        values.iter_mut().for_each(|v| *v *= factor);
        unit
    }
    fn scale_throughputs(&self, typical: f64, t: &Throughput, values: &mut [f64]) -> &'static str {
        let per = match *t {
            Throughput::Elements(n) | Throughput::Bytes(n) | Throughput::BytesDecimal(n) => n,
            Throughput::Bits(n) => n,
        } as f64;
        let rate = per * 1e9 / typical.max(1.0);
        let (div, unit) = if rate < 1e3 {
            (1.0, "elem/cpu-s")
        } else if rate < 1e6 {
            (1e3, "Kelem/cpu-s")
        } else {
            (1e6, "Melem/cpu-s")
        };
        values
            .iter_mut()
            .for_each(|v| *v = per * 1e9 / v.max(1.0) / div);
        unit
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

fn bench(c: &mut Criterion<OnCpu>) {
    let key = Key::new([3; 32]);
    let akey: AuthKey = key.keyed();
    let bytes = stream(&key);
    let roster = roster();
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
                        && let Ok(rx) = open_frame(&akey, 1, &mut windows, src, rssi, &payload)
                    {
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
                let mut dec: FrameDecoder<DongleToHost> = FrameDecoder::new();
                let mut accepted = 0usize;
                dec.feed_slice(&bytes, |m| {
                    if let Ok(DongleToHost::Received { src, rssi, payload }) = m
                        && open_frame(&akey, 1, &mut windows, src, rssi, &payload).is_ok()
                    {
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
            let mut dec: FrameDecoder<DongleToHost> = FrameDecoder::new();
            let mut n = 0usize;
            dec.feed_slice(black_box(&bytes), |m| {
                if let Ok(DongleToHost::Received { payload, .. }) = m {
                    n += payload.len();
                }
            });
            n
        })
    });
    // The received payloads (sealed radio frames) and their senders.
    let mut received: Vec<(mochi_proto::ids::Mac, i8, Payload)> = Vec::with_capacity(FRAMES);
    let mut dec: FrameDecoder<DongleToHost> = FrameDecoder::new();
    dec.feed_slice(&bytes, |m| {
        if let Ok(DongleToHost::Received { src, rssi, payload }) = m {
            received.push((src, rssi, payload));
        }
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
        bch.iter_batched(
            || {
                let mut v = Vec::with_capacity(FRAMES * PASSES);
                for _ in 0..PASSES {
                    v.extend(frames.iter().cloned());
                }
                v
            },
            |fs| {
                for rx in fs {
                    now += 1;
                    state.handle(Input::Link(Inbound::Radio(rx)), now / 100, &mut out);
                    out.clear();
                }
            },
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

#[allow(missing_docs)]
mod group {
    use super::*;
    criterion_group! {
        name = benches;
        config = Criterion::default().with_measurement(OnCpu { start: std::time::Instant::now() });
        targets = bench
    }
}
criterion_main!(group::benches);
