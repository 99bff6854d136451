//! The detectors return results or typed errors on arbitrary input, never panic.
use mochi_perception::{
    BalloonDetector, BalloonParams, ColorFamily, Frame, GoalColour, GoalDetector, GoalParams,
    GridSpec,
};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn arbitrary_frames_and_grids_never_panic(
        w in 1usize..80,
        h in 1usize..60,
        cols in 0u16..70,
        rows in 0u16..70,
        seed in any::<u64>(),
        mean in prop::array::uniform2(-200.0f32..200.0),
        var in 0.0f32..500.0,
    ) {
        let mut s = seed;
        let px: Vec<u16> = (0..w * h)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (s >> 48) as u16
            })
            .collect();
        let rgb: Vec<u8> = px.iter().flat_map(|p| p.to_le_bytes()).chain([0u8; 3]).take(w * h * 3).collect();
        let f565 = Frame::rgb565(&px, w, h).unwrap();
        let f888 = Frame::rgb888(&rgb, w, h);
        let fam = ColorFamily::from_covariance(mean, [[var, 0.0], [0.0, var]], 3.0, [0.0, 100.0]);
        let fams: Vec<ColorFamily> = fam.into_iter().collect();
        let grid = GridSpec { cols, rows, cell_w: (w as u16 / cols.max(1)).max(1), cell_h: (h as u16 / rows.max(1)).max(1), x0: 0, y0: 0 };
        if let Ok(mut det) = BalloonDetector::new(BalloonParams { grid, ..Default::default() }, &fams) {
            let _ = det.detect(&f565);
            if let Ok(f) = &f888 {
                let _ = det.detect(f);
            }
        }
        let mut goal = Box::new(GoalDetector::new(GoalParams { motion_tolerance: (seed % 6) as u8, ..Default::default() }));
        let _ = goal.detect_colour(&f565, GoalColour::Yellow);
        let _ = goal.detect_ir(&f565, &f565, GoalColour::Orange);
        if let Ok(f) = &f888 {
            let _ = goal.detect_colour(f, GoalColour::Orange);
            let _ = goal.detect_ir(f, &f565, GoalColour::Yellow);
        }
    }
}
