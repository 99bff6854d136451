//! How fast the twin runs: one simulated second of 12 blimps and one dongle.
//!
//! `cargo bench -p mochi-sim --bench twin -- --warm-up-time 1 --measurement-time 3`
#![allow(missing_docs)] // criterion's macros generate undocumented items

use criterion::{Criterion, criterion_group, criterion_main};
use mochi_sim::{Twin, TwinConfig};

fn one_second_of_twelve_blimps(c: &mut Criterion) {
    c.bench_function("twin_12_blimps_1s", |b| {
        b.iter_batched(
            || {
                let mut t = Twin::new(TwinConfig {
                    blimps: 12,
                    key: Some([1; 32]),
                    ..TwinConfig::default()
                });
                t.step_until(1_000_000);
                t
            },
            |mut t| {
                t.step_until(2_000_000);
                t
            },
            criterion::BatchSize::LargeInput,
        )
    });
}

criterion_group!(benches, one_second_of_twelve_blimps);
criterion_main!(benches);
