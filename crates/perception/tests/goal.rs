//! Goal detector on synthesised scenes: colour path, shape filter, IR path.
#![allow(clippy::unwrap_used)]
use mochi_perception::goal::LabBox;
use mochi_perception::synth::{self, Image, Rng};
use mochi_perception::{Frame, GoalColour, GoalDetector, GoalParams, HoopShape};
use mochi_proto::DetectionKind;

fn yellow() -> [u8; 3] {
    let c = synth::rgb_of(68.0, -28.0, 44.0);
    let lab = mochi_perception::lab::srgb_to_lab(c[0], c[1], c[2]);
    assert!(
        LabBox::YELLOW.contains(lab),
        "test colour inside the original's yellow box"
    );
    c
}

fn near_yellow(c: [u8; 3]) -> bool {
    let l = mochi_perception::lab::srgb_to_lab(c[0], c[1], c[2]);
    let b = LabBox::YELLOW;
    l.a > b.a[0] - 10.0 && l.a < b.a[1] + 10.0 && l.b > b.b[0] - 10.0 && l.b < b.b[1] + 10.0
}

fn scene(seed: u64) -> Image {
    synth::clutter(&mut Rng::new(seed), 240, 160, 25, &near_yellow)
}

fn detector() -> Box<GoalDetector> {
    Box::new(GoalDetector::new(GoalParams::default()))
}

const SHAPES: [HoopShape; 3] = [HoopShape::Circle, HoopShape::Rectangle, HoopShape::Triangle];

#[test]
fn the_three_hoop_shapes_are_accepted() {
    let mut det = detector();
    let mut rng = Rng::new(1);
    for (i, shape) in SHAPES.into_iter().enumerate() {
        for k in 0..6 {
            let seed = (i * 100 + k) as u64;
            let mut img = scene(seed);
            let size = rng.range(45.0, 95.0);
            let (cx, cy) = (rng.range(60.0, 180.0), rng.range(55.0, 105.0));
            let angle = rng.range(-0.25, 0.25);
            let thick = rng.range(3.0, 6.0);
            synth::draw_hoop(&mut img, shape, cx, cy, size, thick, angle, yellow());
            img.add_noise(&mut rng, 3.0);
            let px = img.to_rgb565();
            let frames = [img.frame(), Frame::rgb565(&px, 240, 160).unwrap()];
            for frame in frames {
                let out = det.detect_colour(&frame, GoalColour::Yellow).unwrap();
                let (_, got, m) = out
                    .hoop
                    .unwrap_or_else(|| panic!("{shape:?} seed {seed} size {size} missed: {out:?}"));
                assert_eq!(got, shape, "seed {seed} size {size}: {m:?}");
                let d = out.detection;
                assert_eq!(d.kind, DetectionKind::GoalYellow);
                // Triangles' box centre sits below the centroid; allow for it.
                assert!(
                    (d.cx - cx).abs() < 0.1 * size + 4.0,
                    "{shape:?} cx {} vs {cx}",
                    d.cx
                );
                assert!(
                    (d.cy - cy).abs() < 0.15 * size + 4.0,
                    "{shape:?} cy {} vs {cy}",
                    d.cy
                );
            }
        }
    }
}

#[test]
fn solid_disc_and_random_blobs_are_rejected() {
    let mut det = detector();
    let mut rng = Rng::new(2);
    for k in 0..8 {
        let mut img = scene(100 + k);
        synth::draw_disc(&mut img, 120.0, 80.0, rng.range(15.0, 40.0), yellow());
        let out = det.detect_colour(&img.frame(), GoalColour::Yellow).unwrap();
        assert_eq!(out.detection.kind, DetectionKind::None, "disc {k}: {out:?}");
        assert!(out.rejected >= 1, "the disc reached the shape filter");

        let mut img = scene(200 + k);
        synth::draw_random_blob(&mut img, &mut rng, 120.0, 80.0, 35.0, None, yellow());
        let out = det.detect_colour(&img.frame(), GoalColour::Yellow).unwrap();
        assert_eq!(
            out.detection.kind,
            DetectionKind::None,
            "solid blob {k}: {out:?}"
        );

        let mut img = scene(300 + k);
        synth::draw_random_blob(&mut img, &mut rng, 120.0, 80.0, 35.0, Some(4.0), yellow());
        let out = det.detect_colour(&img.frame(), GoalColour::Yellow).unwrap();
        assert_eq!(
            out.detection.kind,
            DetectionKind::None,
            "hollow blob {k}: {out:?}"
        );
        assert!(out.rejected >= 1);
    }
}

#[test]
fn hoop_is_found_beside_a_larger_solid_blob() {
    // "Largest blob passing the filters": a bigger solid patch must not hide the hoop.
    let mut det = detector();
    let mut img = scene(400);
    synth::draw_disc(&mut img, 50.0, 60.0, 35.0, yellow());
    synth::draw_hoop(
        &mut img,
        HoopShape::Circle,
        170.0,
        90.0,
        60.0,
        4.0,
        0.0,
        yellow(),
    );
    let out = det.detect_colour(&img.frame(), GoalColour::Yellow).unwrap();
    assert_eq!(out.hoop.map(|h| h.1), Some(HoopShape::Circle));
    assert!((out.detection.cx - 170.0).abs() < 4.0);
    assert_eq!(out.rejected, 1);
}

#[test]
fn other_colour_is_ignored() {
    let mut det = detector();
    let mut img = scene(500);
    synth::draw_hoop(
        &mut img,
        HoopShape::Circle,
        120.0,
        80.0,
        60.0,
        4.0,
        0.0,
        yellow(),
    );
    let out = det.detect_colour(&img.frame(), GoalColour::Orange).unwrap();
    assert_eq!(out.detection.kind, DetectionKind::None);
}

#[test]
fn ir_path_finds_hoops_despite_camera_motion() {
    let mut det = detector();
    let mut rng = Rng::new(3);
    for (i, shape) in SHAPES.into_iter().enumerate() {
        for k in 0..3 {
            let (dx, dy) = ([2, -1, 1][k], [1, 2, -2][k]);
            let (cx, cy) = (rng.range(70.0, 170.0), rng.range(60.0, 100.0));
            let size = rng.range(50.0, 80.0);
            let (on, off) = synth::ir_pair(&mut rng, 240, 160, shape, cx, cy, size, dx, dy);
            let out = det
                .detect_ir(&on.frame(), &off.frame(), GoalColour::Orange)
                .unwrap();
            let (_, got, m) = out
                .hoop
                .unwrap_or_else(|| panic!("{shape:?} case {i}/{k} missed: {out:?}"));
            assert_eq!(got, shape, "{m:?}");
            assert_eq!(out.detection.kind, DetectionKind::GoalOrange);
            let (ex, ey) = (cx + dx as f32, cy + dy as f32); // where the LED-on frame shows it
            assert!((out.detection.cx - ex).abs() < 5.0);
            assert!((out.detection.cy - ey).abs() < 0.15 * size + 4.0);
        }
    }
}

#[test]
fn motion_tolerance_removes_the_edges_a_plain_difference_leaves() {
    let mut rng = Rng::new(4);
    let (on, off) = synth::ir_pair(
        &mut rng,
        240,
        160,
        HoopShape::Circle,
        120.0,
        80.0,
        60.0,
        2,
        2,
    );
    let mut tolerant = detector();
    let mut plain = Box::new(GoalDetector::new(GoalParams {
        motion_tolerance: 0,
        ..GoalParams::default()
    }));
    let a = tolerant
        .detect_ir(&on.frame(), &off.frame(), GoalColour::Yellow)
        .unwrap();
    let b = plain
        .detect_ir(&on.frame(), &off.frame(), GoalColour::Yellow)
        .unwrap();
    assert!(a.hoop.is_some());
    assert!(
        b.blobs > 3 * a.blobs.max(1),
        "plain difference: {} blobs, tolerant: {}",
        b.blobs,
        a.blobs
    );
}

#[test]
fn mismatched_or_too_wide_frames_are_errors() {
    let mut det = detector();
    let a = Image::new(20, 10, [0, 0, 0]);
    let b = Image::new(10, 20, [0, 0, 0]);
    assert!(
        det.detect_ir(&a.frame(), &b.frame(), GoalColour::Yellow)
            .is_err()
    );
    let wide = Image::new(700, 2, [0, 0, 0]);
    assert!(
        det.detect_colour(&wide.frame(), GoalColour::Yellow)
            .is_err()
    );
    // A frame of pure noise: either too fragmented to label or no hoop, never a panic.
    let mut noise = Image::new(240, 160, [0, 0, 0]);
    let mut rng = Rng::new(5);
    for v in &mut noise.data {
        *v = (rng.next_u64() & 0xFF) as u8;
    }
    let (on, off) = (noise.clone(), noise.shifted(1, 0));
    if let Ok(out) = det.detect_ir(&on.frame(), &off.frame(), GoalColour::Yellow) {
        assert!(out.hoop.is_none() || out.blobs > 0);
    }
}
