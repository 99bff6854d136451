//! Real-time factor on one thread: 12 blimps in the full configuration (wind, sensor noise,
//! sealed radio, 200 Hz brains flying `AutoBalloon`, telemetry at 10 Hz, one dongle), with
//! the geometric camera and with the rendered camera (240 × 160 rasterised views through
//! the real mochi-perception detectors at the camera's 10 Hz).
//!
//! `cargo bench -p mochi-sim --bench realtime -- --warm-up-time 1 --measurement-time 3`
//! Real-time factor = 1 s / (time per iteration of `one_simulated_second_12_blimps/*`).
//!
//! Before the measurements it prints where the time goes: the twin's own per-phase profile
//! (`Twin::set_profiling`) over a few simulated seconds of each configuration — world
//! physics, air/radio, dongles, sensors, camera/render, brains.
#![allow(missing_docs)] // criterion's macros generate undocumented items

use criterion::{BatchSize, Criterion, criterion_group};
use mochi_proto::radio::Mode;
use mochi_sim::CameraKind;
use mochi_sim::scenario::{experiment_twin_with, start};

fn flying_twin(camera: CameraKind) -> mochi_sim::Twin {
    let mut t = experiment_twin_with(1, 12, 8, camera);
    start(&mut t, Mode::AutoBalloon);
    t.step_until(t.now_us() + 5_000_000);
    t
}

fn breakdown() {
    for (camera, secs) in [(CameraKind::Geometric, 20u64), (CameraKind::Rendered, 4)] {
        let mut t = flying_twin(camera);
        t.set_profiling(true);
        t.step_until(t.now_us() + secs * 1_000_000);
        if let Some(p) = t.phase_times() {
            println!(
                "breakdown, 12 blimps, {} camera, {secs} simulated s:\n{}",
                camera.name(),
                p.table()
            );
        }
    }
}

fn realtime(c: &mut Criterion) {
    let mut g = c.benchmark_group("one_simulated_second_12_blimps");
    // Each sample builds and boots a fresh twin (≈ 12 simulated seconds): keep it at 10.
    g.sample_size(10);
    for camera in [CameraKind::Geometric, CameraKind::Rendered] {
        g.bench_function(format!("twin_full_{}", camera.name()), |b| {
            b.iter_batched(
                || flying_twin(camera),
                |mut t| {
                    let end = t.now_us() + 1_000_000;
                    t.step_until(end);
                    t
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, realtime);

fn main() {
    breakdown();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
