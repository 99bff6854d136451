//! ns per `Blimp::step` on the host: a flying blimp (autonomy, camera frames), without radio
//! input, and with one frame to open and one reply to seal in the step.
//!
//! `cargo bench -p mochi-blimp --features std --bench step -- --warm-up-time 1 --measurement-time 3`
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use mochi_blimp::store::RamFlash;
use mochi_blimp::{Blimp, BlimpConfig, RadioRx, Sensors, StepOutput};
use mochi_proto::auth::{Key, TxCounter};
use mochi_proto::ibus::{FLAG_BALLOON_MODE, NiclaReport};
use mochi_proto::ids::{Mac, STATION_ID};
use mochi_proto::peer::PeerLink;
use mochi_proto::radio::{Bank, Body, MAX_RADIO_FRAME, Mode};
use std::hint::black_box;

const KEY: [u8; 32] = [3; 32];

fn sensors() -> Sensors {
    Sensors {
        baro_alt_m: Some(100.0),
        accel: Some([0.0, 0.0, 9.81]),
        gyro: Some([0.0, 0.0, 0.01]),
        quat: Some([1.0, 0.0, 0.0, 0.0]),
        range_cm: Some(500.0),
        battery_v: Some(4.0),
    }
}

struct Station {
    key: Key,
    tx: TxCounter,
    peer: PeerLink,
}

impl Station {
    fn frame(&mut self, body: &Body) -> RadioRx {
        let mut buf = [0u8; MAX_RADIO_FRAME];
        let (n, _) = self
            .peer
            .seal_new(
                &self.key.keyed(),
                &mut self.tx,
                1,
                STATION_ID,
                5,
                body,
                &mut buf,
            )
            .unwrap();
        RadioRx {
            src_mac: Mac([9; 6]),
            data: heapless::Vec::from_slice(&buf[..n]).unwrap(),
            rssi: -50,
        }
    }
}

fn flying() -> (Blimp<RamFlash>, Station, u64) {
    let mut cfg = BlimpConfig::new(Mac([1; 6]), 5, 1);
    cfg.key = Some(Key::new(KEY));
    let mut b = Blimp::new(cfg, RamFlash::new());
    let mut st = Station {
        key: Key::new(KEY),
        tx: TxCounter::new(1),
        peer: PeerLink::new(),
    };
    let s = sensors();
    let mut t = 0;
    for _ in 0..1400 {
        t += 5;
        b.step(t, &s, &[], &[]);
    }
    let f = st.frame(&Body::SetMode(Mode::Auto));
    b.step(t + 5, &s, &[], &[f]);
    (b, st, t + 5)
}

fn bench(c: &mut Criterion) {
    let cam = NiclaReport {
        flag: FLAG_BALLOON_MODE,
        dis: 9999,
        ..Default::default()
    }
    .encode();
    let s = sensors();
    let (mut b, _st, mut t) = flying();
    let mut out = StepOutput::default();
    c.bench_function("step_no_radio", |bn| {
        bn.iter(|| {
            t += 5;
            b.step_into(t, &s, &cam, &[], &mut out);
            black_box(&out);
        })
    });
    let (mut b, mut st, mut t) = flying();
    let get = Body::ParamGet {
        id: mochi_params::ids::KPZ.id(),
        bank: Bank::Active,
    };
    c.bench_function("step_open_and_seal", |bn| {
        bn.iter_batched(
            || st.frame(&get),
            |f| {
                t += 5;
                let out = b.step(t, &s, &cam, core::slice::from_ref(&f));
                assert!(!out.radio_out.is_empty());
                black_box(out)
            },
            BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
