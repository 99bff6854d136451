//! Balloon detector on synthesised scenes.
#![allow(clippy::unwrap_used)]
use mochi_perception::synth::{self, Image, Rng};
use mochi_perception::train::fit_gaussian;
use mochi_perception::{BalloonDetector, BalloonParams, ColorFamily, DetectError, Frame, GridSpec};
use mochi_proto::DetectionKind;

/// Fits the red family from the cells well inside balloons of a few training scenes (once).
fn red_family() -> ColorFamily {
    static FAMILY: std::sync::OnceLock<ColorFamily> = std::sync::OnceLock::new();
    *FAMILY.get_or_init(fit_red_family)
}

fn fit_red_family() -> ColorFamily {
    let mut rng = Rng::new(1000);
    let mut det = BalloonDetector::new(BalloonParams::default(), &[]).unwrap();
    let g = GridSpec::NICLA;
    let mut samples = Vec::new();
    let (mut lmin, mut lmax) = (100.0f32, 0.0f32);
    for _ in 0..8 {
        let (img, (cx, cy, r)) = synth::balloon_scene(&mut rng, 240, 160);
        det.measure(&img.frame()).unwrap();
        for row in 0..g.rows {
            for col in 0..g.cols {
                let (x, y) = g.cell_centre(f32::from(row), f32::from(col));
                if (x - cx).powi(2) + (y - cy).powi(2) < (0.8 * r).powi(2) {
                    let m = det.cell_mean(row, col).unwrap();
                    if m.a.abs() > 5.0 || m.b.abs() > 5.0 {
                        samples.push([m.a, m.b]);
                        lmin = lmin.min(m.l);
                        lmax = lmax.max(m.l);
                    }
                }
            }
        }
    }
    let (mean, cov) = fit_gaussian(&samples, 0.5).unwrap();
    ColorFamily::from_covariance(mean, cov, 3.0, [lmin - 5.0, lmax + 5.0]).unwrap()
}

fn cells_inside(cx: f32, cy: f32, r: f32) -> usize {
    let g = GridSpec::NICLA;
    let mut n = 0;
    for row in 0..g.rows {
        for col in 0..g.cols {
            let (x, y) = g.cell_centre(f32::from(row), f32::from(col));
            n += usize::from((x - cx).powi(2) + (y - cy).powi(2) < r * r);
        }
    }
    n
}

/// 4-connected components of on-cells whose centres lie within `reach` of (cx, cy).
fn components_near(det: &BalloonDetector, cx: f32, cy: f32, reach: f32) -> usize {
    let g = GridSpec::NICLA;
    let near = |row: u16, col: u16| {
        let (x, y) = g.cell_centre(f32::from(row), f32::from(col));
        det.cell_on(row, col) && (x - cx).powi(2) + (y - cy).powi(2) < reach * reach
    };
    let mut seen = vec![false; g.cells()];
    let mut comps = 0;
    for start in 0..g.cells() {
        let (r0, c0) = ((start / 21) as u16, (start % 21) as u16);
        if seen[start] || !near(r0, c0) {
            continue;
        }
        comps += 1;
        let mut stack = vec![(r0, c0)];
        seen[start] = true;
        while let Some((r, c)) = stack.pop() {
            let nb = [
                (r.wrapping_sub(1), c),
                (r + 1, c),
                (r, c.wrapping_sub(1)),
                (r, c + 1),
            ];
            for (nr, nc) in nb {
                if nr < g.rows && nc < g.cols {
                    let k = usize::from(nr) * 21 + usize::from(nc);
                    if !seen[k] && near(nr, nc) {
                        seen[k] = true;
                        stack.push((nr, nc));
                    }
                }
            }
        }
    }
    comps
}

#[test]
fn foil_sphere_with_highlights_on_clutter_is_one_cluster() {
    let fam = red_family();
    let mut rng = Rng::new(7);
    for scene in 0..6 {
        let (img, (cx, cy, r)) = synth::balloon_scene(&mut rng, 240, 160);
        let mut det = BalloonDetector::new(BalloonParams::default(), &[fam]).unwrap();
        let mut out = None;
        for _ in 0..3 {
            let mut f = img.clone();
            f.add_noise(&mut rng, 3.0);
            out = Some(det.detect(&f.frame()).unwrap());
        }
        let out = out.unwrap();
        let d = out.detection;
        assert_eq!(d.kind, DetectionKind::Balloon, "scene {scene}");
        assert_eq!(
            components_near(&det, cx, cy, r + 11.0),
            1,
            "scene {scene}: the balloon's cells fragmented"
        );
        let err = ((d.cx - cx).powi(2) + (d.cy - cy).powi(2)).sqrt();
        assert!(
            err < 0.35 * r + 4.0,
            "scene {scene}: centre off by {err} px (r {r})"
        );
        let inside = cells_inside(cx, cy, r);
        assert!(
            usize::from(out.cells) * 10 >= inside * 6,
            "scene {scene}: cluster {} of {inside} cells",
            out.cells
        );
        assert!(d.w <= 2.0 * r + 22.0 && d.h <= 2.0 * r + 22.0);
    }
}

#[test]
fn sphere_with_many_highlight_pixels_is_still_one_cluster() {
    // Hundreds of the balloon's pixels are highlights outside the colour family (holes a
    // per-pixel blob detector would see); the cell means still form one cluster.
    let fam = red_family();
    let mut rng = Rng::new(99);
    let mut img = Image::new(240, 160, [40, 60, 80]);
    synth::draw_sphere(&mut img, &mut rng, 120.0, 80.0, 38.0, synth::BALLOON_RED, 8);
    let mut det = BalloonDetector::new(BalloonParams::default(), &[fam]).unwrap();
    let out = det.detect(&img.frame()).unwrap();
    assert_eq!(out.clusters, 1);
    let mut highlight_px = 0;
    for y in 0..160 {
        for x in 0..240 {
            let [r, g, b] = img.get(x, y);
            let lab = mochi_perception::lab::srgb_to_lab(r, g, b);
            if (x as f32 - 120.0).powi(2) + (y as f32 - 80.0).powi(2) < 38.0f32.powi(2)
                && !fam.matches(lab)
            {
                highlight_px += 1;
            }
        }
    }
    assert!(
        highlight_px > 100,
        "the synthetic sphere has real highlights ({highlight_px} px)"
    );
}

#[test]
fn rgb565_and_rgb888_frames_agree() {
    let fam = red_family();
    let mut rng = Rng::new(3);
    let (img, _) = synth::balloon_scene(&mut rng, 240, 160);
    let px565 = img.to_rgb565();
    let mut a = BalloonDetector::new(BalloonParams::default(), &[fam]).unwrap();
    let mut b = BalloonDetector::new(BalloonParams::default(), &[fam]).unwrap();
    let oa = a.detect(&img.frame()).unwrap();
    let ob = b.detect(&Frame::rgb565(&px565, 240, 160).unwrap()).unwrap();
    assert_eq!(oa.detection.kind, DetectionKind::Balloon);
    assert!((oa.detection.cx - ob.detection.cx).abs() < 6.0);
    assert!((oa.detection.cy - ob.detection.cy).abs() < 6.0);
    assert!((i32::from(oa.cells) - i32::from(ob.cells)).abs() <= 2);
}

fn background(seed: u64) -> Image {
    synth::clutter(&mut Rng::new(seed), 240, 160, 25, &synth::near_balloon_red)
}

#[test]
fn log_odds_filter_suppresses_single_frame_noise() {
    let fam = red_family();
    let bg = background(5);
    let mut det = BalloonDetector::new(BalloonParams::default(), &[fam]).unwrap();
    let mut rng = Rng::new(11);
    for _ in 0..5 {
        let out = det.detect(&bg.frame()).unwrap();
        assert_eq!(out.detection.kind, DetectionKind::None);
    }
    // 30 frames, each with 3 one-frame "balloon-coloured" cells at random places.
    for frame in 0..30 {
        let mut f = bg.clone();
        for _ in 0..3 {
            let (c, r) = ((rng.unit() * 21.0) as usize, (rng.unit() * 14.0) as usize);
            f.paint(synth::BALLOON_RED, |x, y| {
                (x as usize) / 11 == c && (y as usize) / 11 == r
            });
        }
        let out = det.detect(&f.frame()).unwrap();
        assert!(
            out.raw_hits >= 1,
            "frame {frame}: the noise is seen by the raw detector"
        );
        assert_eq!(
            out.detection.kind,
            DetectionKind::None,
            "frame {frame}: single-frame noise passed the filter"
        );
    }
    // A real balloon that stays is acquired within two frames.
    let mut f = bg.clone();
    synth::draw_sphere(&mut f, &mut rng, 100.0, 70.0, 30.0, synth::BALLOON_RED, 3);
    det.detect(&f.frame()).unwrap();
    let out = det.detect(&f.frame()).unwrap();
    assert_eq!(out.detection.kind, DetectionKind::Balloon);
}

#[test]
fn log_odds_filter_follows_a_moving_target() {
    let fam = red_family();
    let bg = background(8);
    let mut det = BalloonDetector::new(BalloonParams::default(), &[fam]).unwrap();
    let mut rng = Rng::new(12);
    let mut last_x = 0.0;
    for k in 0..40 {
        let (cx, cy) = (40.0 + 4.0 * k as f32, 60.0 + 1.0 * k as f32);
        let mut f = bg.clone();
        synth::draw_sphere(&mut f, &mut rng, cx, cy, 25.0, synth::BALLOON_RED, 3);
        f.add_noise(&mut rng, 3.0);
        let out = det.detect(&f.frame()).unwrap();
        if k < 2 {
            continue;
        }
        let d = out.detection;
        assert_eq!(d.kind, DetectionKind::Balloon, "frame {k}");
        // The filter lags by at most a couple of frames of motion plus a cell.
        let err = ((d.cx - cx).powi(2) + (d.cy - cy).powi(2)).sqrt();
        assert!(err < 16.0, "frame {k}: {err} px behind");
        if k > 4 {
            assert!(d.cx > last_x - 2.0, "frame {k}: track went backwards");
        }
        last_x = d.cx;
    }
    assert!(last_x > 170.0);
}

#[test]
fn any_frame_size_and_grid_errors() {
    let fam = red_family();
    let mut rng = Rng::new(21);
    let (img, (cx, cy, _)) = synth::balloon_scene(&mut rng, 320, 240);
    let grid = GridSpec::fit(320, 240, 21, 14).unwrap();
    let p = BalloonParams {
        grid,
        ..Default::default()
    };
    let mut det = BalloonDetector::new(p, &[fam]).unwrap();
    let out = det.detect(&img.frame()).unwrap();
    assert_eq!(out.detection.kind, DetectionKind::Balloon);
    assert!((out.detection.cx - cx).abs() < 20.0 && (out.detection.cy - cy).abs() < 20.0);

    let small = Image::new(100, 100, [0, 0, 0]);
    let mut nicla = BalloonDetector::new(BalloonParams::default(), &[fam]).unwrap();
    assert_eq!(
        nicla.detect(&small.frame()).err(),
        Some(DetectError::GridOutsideFrame)
    );
    let huge = BalloonParams {
        grid: GridSpec {
            cols: 100,
            ..GridSpec::NICLA
        },
        ..Default::default()
    };
    assert_eq!(
        BalloonDetector::new(huge, &[fam]).err(),
        Some(DetectError::BadGrid)
    );
    assert_eq!(
        BalloonDetector::new(BalloonParams::default(), &[fam; 9]).err(),
        Some(DetectError::TooManyFamilies)
    );
}
