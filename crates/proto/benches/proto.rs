//! Frames per second for serial encode, streaming decode (COBS + CRC + postcard) and radio
//! seal / open of a full Telemetry frame.
//!
//! `cargo bench -p mochi-proto -- --warm-up-time 1 --measurement-time 3`

#![allow(missing_docs, clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mochi_proto::auth::{Key, open, open_with, seal, seal_with};
use mochi_proto::detection::{Detection, DetectionKind};
use mochi_proto::frame::{self, FrameDecoder, MAX_FRAME};
use mochi_proto::ids::{Mac, STATION_ID};
use mochi_proto::radio::{Body, Header, MAX_RADIO_FRAME, Telemetry};
use mochi_proto::serial::{DongleToHost, Payload};

fn telemetry() -> Body {
    let d = Detection {
        kind: DetectionKind::Balloon,
        cx: 120.5,
        cy: 80.25,
        w: 33.0,
        h: 31.0,
        confidence: 0.9,
    };
    Body::Telemetry(Telemetry {
        t_ms: 123_456_789,
        height: 1.51,
        vz: -0.12,
        roll: 0.01,
        pitch: -0.02,
        yaw: 2.9,
        yaw_rate: 0.3,
        height_sp: 1.5,
        yaw_sp: 3.0,
        fx_sp: 0.4,
        motors: [0.41, 0.39],
        servos: [0.1, -0.1],
        balloon: d,
        goal: Detection {
            kind: DetectionKind::GoalYellow,
            ..d
        },
        overruns: 3,
    })
}

fn header() -> Header {
    let mut h = Header::new(1, 7, STATION_ID, 12, 100_000);
    h.seq = 40_000;
    h.ack = 1234;
    h.ack_bits = 0xffff_fff7;
    h
}

fn bench(c: &mut Criterion) {
    let key = Key::new([0x5a; 32]);
    let body = telemetry();
    let mut radio = [0u8; MAX_RADIO_FRAME];
    let rn = seal(&key, &header(), &body, &mut radio).unwrap();
    let msg = DongleToHost::Received {
        src: Mac([0x24, 0x6f, 0x28, 1, 2, 3]),
        rssi: -60,
        payload: Payload::from_slice(&radio[..rn]).unwrap(),
    };
    let mut serial = [0u8; MAX_FRAME];
    let sn = frame::encode(&msg, &mut serial).unwrap();

    let mut g = c.benchmark_group("proto");
    g.throughput(Throughput::Elements(1));

    g.bench_function("serial_encode_received_telemetry", |b| {
        let mut out = [0u8; MAX_FRAME];
        b.iter(|| frame::encode(black_box(&msg), &mut out).unwrap())
    });

    g.bench_function("serial_stream_decode_received_telemetry", |b| {
        let mut dec = FrameDecoder::<DongleToHost>::new();
        b.iter(|| {
            let mut n = 0;
            dec.feed_slice(black_box(&serial[..sn]), |r| {
                if r.is_ok() {
                    n += 1
                }
            });
            assert_eq!(n, 1);
        })
    });

    g.bench_function("radio_seal_telemetry", |b| {
        let mut out = [0u8; MAX_RADIO_FRAME];
        b.iter(|| seal(&key, black_box(&header()), black_box(&body), &mut out).unwrap())
    });

    g.bench_function("radio_open_telemetry", |b| {
        b.iter(|| open(&key, black_box(&radio[..rn])).unwrap())
    });

    // The same with the HMAC keyed once (what the station and the blimp keep).
    let akey = key.keyed();
    g.bench_function("radio_seal_telemetry_prekeyed", |b| {
        let mut out = [0u8; MAX_RADIO_FRAME];
        b.iter(|| seal_with(&akey, black_box(&header()), black_box(&body), &mut out).unwrap())
    });

    g.bench_function("radio_open_telemetry_prekeyed", |b| {
        b.iter(|| open_with(&akey, black_box(&radio[..rn])).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
