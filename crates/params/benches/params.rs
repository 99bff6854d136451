//! Cost of the parameter operations the brain does at run time.
//! `cargo bench -p mochi-params -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;

use criterion::{Criterion, criterion_main};
use mochi_params::{Params, Value, ids, values_hash};

fn bench(c: &mut Criterion) {
    let mut p = Params::defaults();
    c.bench_function("values_hash (whole set)", |b| {
        b.iter(|| values_hash(black_box(&p)))
    });
    c.bench_function("f32 accessor", |b| {
        b.iter(|| black_box(&p).f32(black_box(ids::KPZ)))
    });
    c.bench_function("set by id (checked)", |b| {
        b.iter(|| p.set(black_box(ids::LEASE_MS.id()), black_box(Value::I32(700))))
    });
}

#[allow(missing_docs)]
mod group {
    criterion::criterion_group!(benches, super::bench);
}
use group::benches;
criterion_main!(benches);
