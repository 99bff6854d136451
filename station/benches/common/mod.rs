//! What the station's benchmarks share: the on-CPU-time measurement and a criterion `main`
//! with it, a roster, the serial byte stream of authenticated Telemetry and Heartbeat frames
//! from many blimps and its decoding, a tiny noise source, and the latency measurements
//! ([`latency`]). The fixtures the integration tests share (`tests/common`) come along as
//! [`fixtures`].
#![allow(dead_code)]

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput};
use mochi_proto::auth::{Key, seal};
use mochi_proto::frame::{FrameDecoder, MAX_FRAME, encode};
use mochi_proto::ids::Mac;
use mochi_proto::radio::MAX_RADIO_FRAME;
use mochi_proto::serial::{DongleToHost, Payload};
use mochi_station::config::Roster;
use mochi_station::fake::FakeBlimp;
use mochi_station::link::RadioRx;

/// The integration tests' shared fixtures (fake rosters and links).
#[path = "../../tests/common/mod.rs"]
pub mod fixtures;

/// The latency benches' measurements (the cli's `pty_latency` includes the same file).
pub mod latency;

/// A roster of `n` blimps named `mochi-01`… with the fake swarm's MACs, all on channel 1.
pub fn roster(n: u8) -> Roster {
    fixtures::roster(n, fixtures::mochi_name)
}

/// Runs `bench` under criterion with the [`OnCpu`] measurement, as `criterion_group!` and
/// `criterion_main!` would (command-line options and the final summary included).
pub fn main_on_cpu(bench: fn(&mut Criterion<OnCpu>)) {
    let mut c = Criterion::default()
        .with_measurement(OnCpu {
            start: std::time::Instant::now(),
        })
        .configure_from_args();
    bench(&mut c);
    c.final_summary();
}

/// Decodes the serial `bytes` and calls `f(src, rssi, payload)` for every radio frame the
/// dongle reports received.
pub fn each_received(bytes: &[u8], mut f: impl FnMut(Mac, i8, Payload)) {
    let mut dec: FrameDecoder<DongleToHost> = FrameDecoder::new();
    dec.feed_slice(bytes, |m| {
        if let Ok(DongleToHost::Received { src, rssi, payload }) = m {
            f(src, rssi, payload);
        }
    });
}

/// A tiny deterministic noise source (a linear congruential generator).
pub struct Lcg(pub u64);

impl Lcg {
    /// The next value, uniform in [-0.5, 0.5).
    pub fn f(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) - 0.5
    }
}

/// Serial bytes of `frames` frames of `n` blimps, sealed with `key`: one heartbeat for every
/// five telemetry frames (2 Hz vs 10 Hz). `shape(frame, k)` may change each frame before it is
/// sealed (e.g. values that vary as a flying blimp's do).
pub fn stream(
    key: &Key,
    n: u8,
    frames: usize,
    mut shape: impl FnMut(&mut RadioRx, usize),
) -> Vec<u8> {
    let mut blimps: Vec<FakeBlimp> = (1..=n).map(FakeBlimp::new).collect();
    let mut bytes = Vec::new();
    let mut buf = [0u8; MAX_FRAME];
    for k in 0..frames {
        let b = &mut blimps[k % n as usize];
        let mut rx = if (k / n as usize).is_multiple_of(5) {
            b.heartbeat()
        } else {
            b.telemetry()
        };
        shape(&mut rx, k);
        let mut sealed = [0u8; MAX_RADIO_FRAME];
        let m = seal(key, &rx.header, &rx.body, &mut sealed).expect("seal");
        let msg = DongleToHost::Received {
            src: rx.mac,
            rssi: rx.rssi,
            payload: Payload::from_slice(&sealed[..m]).expect("payload"),
        };
        let l = encode(&msg, &mut buf).expect("encode");
        bytes.extend_from_slice(&buf[..l]);
    }
    bytes
}

/// On-CPU nanoseconds of the calling thread (see the module docs).
pub struct OnCpu {
    /// Fallback clock where the schedstat file is missing.
    pub start: std::time::Instant,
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
pub struct CpuFormatter;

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
