//! Frames per second of the balloon and goal detectors on 240 × 160, and the same balloon
//! algorithm in numpy (`numpy_balloon.py`, run on the same frame) for comparison.
//!
//! `cargo bench -p mochi-perception --features std --bench perception -- --warm-up-time 1 --measurement-time 3`
#![allow(clippy::unwrap_used, missing_docs)]
use std::hint::black_box;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mochi_perception::synth::{self, Rng};
use mochi_perception::train::fit_gaussian;
use mochi_perception::{
    BalloonDetector, BalloonParams, ColorFamily, Frame, GoalColour, GoalDetector, GoalParams,
    GridSpec, HoopShape,
};

const W: usize = 240;
const H: usize = 160;

fn red_family() -> ColorFamily {
    let mut rng = Rng::new(1000);
    let mut det = BalloonDetector::new(BalloonParams::default(), &[]).unwrap();
    let g = GridSpec::NICLA;
    let (mut s, mut lmin, mut lmax) = (Vec::new(), 100.0f32, 0.0f32);
    for _ in 0..8 {
        let (img, (cx, cy, r)) = synth::balloon_scene(&mut rng, W, H);
        det.measure(&img.frame()).unwrap();
        for row in 0..g.rows {
            for col in 0..g.cols {
                let (x, y) = g.cell_centre(f32::from(row), f32::from(col));
                let m = det.cell_mean(row, col).unwrap();
                if (x - cx).powi(2) + (y - cy).powi(2) < (0.8 * r).powi(2)
                    && (m.a.abs() > 5.0 || m.b.abs() > 5.0)
                {
                    s.push([m.a, m.b]);
                    lmin = lmin.min(m.l);
                    lmax = lmax.max(m.l);
                }
            }
        }
    }
    let (mean, cov) = fit_gaussian(&s, 0.5).unwrap();
    ColorFamily::from_covariance(mean, cov, 3.0, [lmin - 5.0, lmax + 5.0]).unwrap()
}

fn fps(mut f: impl FnMut(), seconds: f64) -> f64 {
    for _ in 0..200 {
        f();
    }
    let t = Instant::now();
    let mut n = 0u64;
    while t.elapsed().as_secs_f64() < seconds {
        for _ in 0..100 {
            f();
        }
        n += 100;
    }
    n as f64 / t.elapsed().as_secs_f64()
}

/// Runs the numpy version on the same frame; returns its parsed JSON line.
fn numpy(frame: &[u8], fam: &ColorFamily, dir: &Path) -> Option<serde_json::Value> {
    let raw = dir.join("frame.rgb");
    std::fs::write(&raw, frame).ok()?;
    let p = BalloonParams::default();
    let params = serde_json::json!({
        "width": W, "height": H,
        "grid": p.grid, "filter": p.filter,
        "families": [fam],
        "frames": 300,
    });
    let pj = dir.join("params.json");
    std::fs::write(&pj, params.to_string()).ok()?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/numpy_balloon.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(&raw)
        .arg(&pj)
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!(
            "numpy comparison skipped: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        return None;
    }
    serde_json::from_slice(&out.stdout).ok()
}

fn benches(c: &mut Criterion) {
    let fam = red_family();
    let mut rng = Rng::new(1);
    let (img, _) = synth::balloon_scene(&mut rng, W, H);
    let px565 = img.to_rgb565();
    let f565 = Frame::rgb565(&px565, W, H).unwrap();
    let f888 = img.frame();

    let mut g = c.benchmark_group("balloon");
    g.throughput(Throughput::Elements(1));
    let mut det = BalloonDetector::new(BalloonParams::default(), &[fam]).unwrap();
    g.bench_function("rgb565_240x160", |b| {
        b.iter(|| det.detect(black_box(&f565)))
    });
    let mut det = BalloonDetector::new(BalloonParams::default(), &[fam]).unwrap();
    g.bench_function("rgb888_240x160", |b| {
        b.iter(|| det.detect(black_box(&f888)))
    });
    g.finish();

    let mut scene = synth::clutter(&mut Rng::new(2), W, H, 25, &|_| false);
    synth::draw_hoop(
        &mut scene,
        HoopShape::Circle,
        120.0,
        80.0,
        70.0,
        4.0,
        0.0,
        synth::rgb_of(68.0, -28.0, 44.0),
    );
    let hoop565 = scene.to_rgb565();
    let h565 = Frame::rgb565(&hoop565, W, H).unwrap();
    let (on, off) = synth::ir_pair(
        &mut Rng::new(3),
        W,
        H,
        HoopShape::Triangle,
        120.0,
        80.0,
        70.0,
        2,
        1,
    );
    let (on565, off565) = (on.to_rgb565(), off.to_rgb565());
    let (fon, foff) = (
        Frame::rgb565(&on565, W, H).unwrap(),
        Frame::rgb565(&off565, W, H).unwrap(),
    );
    let mut goal = Box::new(GoalDetector::new(GoalParams::default()));
    assert!(
        goal.detect_colour(&h565, GoalColour::Yellow)
            .unwrap()
            .hoop
            .is_some()
    );
    assert!(
        goal.detect_ir(&fon, &foff, GoalColour::Yellow)
            .unwrap()
            .hoop
            .is_some()
    );
    let mut g = c.benchmark_group("goal");
    g.throughput(Throughput::Elements(1));
    g.bench_function("colour_rgb565_240x160", |b| {
        b.iter(|| goal.detect_colour(black_box(&h565), GoalColour::Yellow))
    });
    g.bench_function("ir_rgb565_240x160", |b| {
        b.iter(|| goal.detect_ir(black_box(&fon), black_box(&foff), GoalColour::Yellow))
    });
    g.finish();

    // Same frame, same algorithm, numpy.
    let mut d565 = BalloonDetector::new(BalloonParams::default(), &[fam]).unwrap();
    let mut d888 = BalloonDetector::new(BalloonParams::default(), &[fam]).unwrap();
    let rust565 = fps(
        || {
            black_box(d565.detect(&f565)).ok();
        },
        2.0,
    );
    let rust888 = fps(
        || {
            black_box(d888.detect(&f888)).ok();
        },
        2.0,
    );
    let result = d888.detect(&f888).unwrap();
    let dir = std::env::temp_dir().join(format!("mochi-perception-bench-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    match numpy(&img.data, &fam, &dir) {
        Some(v) => {
            let np = v["fps"].as_f64().unwrap_or(f64::NAN);
            println!(
                "\nballoon 240x160, one core: rust rgb565 {rust565:.0} frames/s, rust rgb888 \
                 {rust888:.0} frames/s, numpy {np:.0} frames/s\nratio rust/numpy: rgb565 \
                 {:.1}x, rgb888 {:.1}x\nsame answer: rust centre ({:.1}, {:.1}) {} cells, \
                 numpy centre ({:.1}, {:.1}) {} cells",
                rust565 / np,
                rust888 / np,
                result.detection.cx,
                result.detection.cy,
                result.cells,
                v["cx"].as_f64().unwrap_or(f64::NAN),
                v["cy"].as_f64().unwrap_or(f64::NAN),
                v["cells"],
            );
        }
        None => println!("\nnumpy comparison skipped (python3 with numpy not available)"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(perception, benches);
criterion_main!(perception);
