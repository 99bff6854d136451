//! Reply parser throughput: telemetry replies (with LF/CR inside) interleaved with
//! "Sent Controls!" lines, fed in 64-byte USB-sized chunks.
//!
//! `cargo bench -p mochi-legacy --bench parser -- --warm-up-time 1 --measurement-time 3`
#![allow(missing_docs)] // criterion's macros generate undocumented items

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mochi_legacy::codec::{Frame, LegacyTelemetry};
use mochi_legacy::parser::{ParserInput, Reply, ReplyParser};

fn bench(c: &mut Criterion) {
    let t = LegacyTelemetry {
        height: f32::from_bits(0x3f0a_0d0a),
        yaw: 0.5,
        nicla_x: 120.0,
        nicla_y: f32::from_bits(0x4248_0d0a),
        nicla_w: 30.0,
        battery: 3.9,
    };
    let mut one = b"Sent Controls!\r\n".to_vec();
    one.extend_from_slice(&t.to_bytes());
    one.extend_from_slice(b"\r\n");
    let n = 1000;
    let stream: Vec<u8> = one.iter().copied().cycle().take(one.len() * n).collect();
    let mut g = c.benchmark_group("parser");
    g.throughput(Throughput::Bytes(stream.len() as u64));
    g.bench_function("1000 replies, 64-byte chunks", |b| {
        b.iter(|| {
            let mut p = ReplyParser::new(250);
            let mut samples = 0;
            let mut k = 0;
            for chunk in stream.chunks(64) {
                // One 'I' per reply, sent before its bytes arrive.
                while k * one.len()
                    < (chunk.as_ptr() as usize - stream.as_ptr() as usize) + chunk.len()
                {
                    p.handle(ParserInput::Sent(&Frame::TelemetryRequest), 0);
                    k += 1;
                }
                for r in p.handle(ParserInput::Bytes(chunk), 1) {
                    if matches!(r, Reply::Telemetry(..)) {
                        samples += 1;
                    }
                }
            }
            assert_eq!(samples, n);
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
