//! Real-time factor on one thread: 12 blimps in the full configuration (wind, sensor noise,
//! sealed radio, 200 Hz brains flying `AutoBalloon`, telemetry at 10 Hz, one dongle) with the
//! geometric camera, and a breakdown: the world alone (physics, wind, collisions, balloons)
//! and the world with the 12 geometric cameras, over the same simulated second; the brains, sensors
//! and air are the rest.
//!
//! `cargo bench -p mochi-sim --bench realtime -- --warm-up-time 1 --measurement-time 3`
//! Real-time factor = 1 s / (time per iteration).
#![allow(missing_docs)] // criterion's macros generate undocumented items

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use mochi_proto::radio::Mode;
use mochi_sim::experiment::{experiment_twin, start};
use mochi_sim::twin::STEP_US;

fn flying_twin() -> mochi_sim::Twin {
    let mut t = experiment_twin(1, 12, 8);
    start(&mut t, Mode::AutoBalloon);
    t.step_until(t.now_us() + 5_000_000);
    t
}

fn realtime(c: &mut Criterion) {
    let base = flying_twin();
    let mut g = c.benchmark_group("one_simulated_second_12_blimps");
    g.bench_function("twin_full_geometric", |b| {
        b.iter_batched(
            flying_twin,
            |mut t| {
                let end = t.now_us() + 1_000_000;
                t.step_until(end);
                t
            },
            BatchSize::LargeInput,
        )
    });
    g.bench_function("world_only", |b| {
        b.iter_batched(
            || base.world().clone(),
            |mut w| {
                for _ in 0..(1_000_000 / STEP_US) {
                    w.step(STEP_US as f64 * 1e-6);
                }
                w
            },
            BatchSize::LargeInput,
        )
    });
    // The cameras' clock is the world's: step a world along and subtract `world_only`.
    g.bench_function("world_plus_geometric_cameras", |b| {
        b.iter_batched(
            || {
                let cams: Vec<_> = base.blimps().iter().map(|x| x.camera.clone()).collect();
                (base.world().clone(), cams)
            },
            |(mut w, mut cams)| {
                let mut bytes = 0usize;
                for _ in 0..(1_000_000 / STEP_US) {
                    for (i, cam) in cams.iter_mut().enumerate() {
                        bytes += cam.step(&w, i).len();
                    }
                    w.step(STEP_US as f64 * 1e-6);
                }
                (w, cams, bytes)
            },
            BatchSize::LargeInput,
        )
    });
    // Rendered camera: 12 blimps × 10 frames (the camera's 10 Hz) of drawing the 240 × 160
    // view and running the real balloon detector on it.
    g.bench_function("rendered_cameras_10hz", |b| {
        b.iter_batched(
            || {
                (0..12)
                    .map(|i| mochi_sim::render::RenderedCamera::new(i as u64 + 1))
                    .collect::<Option<Vec<_>>>()
            },
            |cams| {
                let mut n = 0usize;
                if let Some(mut cams) = cams {
                    for _ in 0..10 {
                        for (i, rc) in cams.iter_mut().enumerate() {
                            let cam = &base.blimps()[i].camera;
                            n += usize::from(rc.detect(base.world(), i, cam).is_some());
                        }
                    }
                }
                n
            },
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group!(benches, realtime);
criterion_main!(benches);
