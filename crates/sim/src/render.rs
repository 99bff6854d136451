//! Rendered camera (first part): rasterises what a blimp's camera sees at the camera's
//! resolution (240 × 160) with mochi-perception's synthetic drawing (coloured background
//! clutter, shaded balloons with specular highlights, hoop outlines, a lighting factor that
//! varies per frame), and runs the real mochi-perception balloon detector on it.
//!
//! The geometry comes from [`Camera::visible`] (the same projections and occlusion the
//! geometric mode uses), so on one scene both modes can be compared object for object. Not
//! yet wired as a per-run `TwinConfig` mode: see `docs/experiments.md`.

use crate::camera::{Camera, ObjectRef};
use crate::world::{HoopShape as WorldHoop, World};
use mochi_perception::balloon::GridSpec;
use mochi_perception::shape::HoopShape;
use mochi_perception::synth::{self, BALLOON_RED, Image, Rng};
use mochi_perception::{BalloonDetector, BalloonParams, ColorFamily};
use mochi_proto::{Detection, DetectionKind};

/// Yellow of the retro-reflective hoops under visible light.
const HOOP_YELLOW: [u8; 3] = [215, 190, 40];

/// Draws blimp `i`'s view of `world`: clutter from `rng`, then every visible hoop and balloon
/// (far to near), then the lighting factor `light` (1.0 = nominal) and sensor noise.
pub fn render_view(world: &World, i: usize, cam: &Camera, rng: &mut Rng, light: f32) -> Image {
    let (w, h) = (cam_width(cam), cam_height(cam));
    let img = synth::clutter(rng, w, h, 25, &synth::near_balloon_red);
    render_over(img, world, i, cam, rng, light)
}

/// As [`render_view`], over a given background image.
pub fn render_over(
    mut img: Image,
    world: &World,
    i: usize,
    cam: &Camera,
    rng: &mut Rng,
    light: f32,
) -> Image {
    let mut seen = cam.visible(world, i);
    seen.reverse(); // far first: near objects are drawn over them
    for p in &seen {
        match p.object {
            ObjectRef::Balloon(_) => {
                let r = (p.w / 2.0) as f32;
                synth::draw_sphere(&mut img, rng, p.cx as f32, p.cy as f32, r, BALLOON_RED, 4);
            }
            ObjectRef::Hoop(k) => {
                let shape = match world.cfg.hoops.get(k).map(|x| x.shape) {
                    Some(WorldHoop::Rectangle { .. }) => HoopShape::Rectangle,
                    Some(WorldHoop::Triangle { .. }) => HoopShape::Triangle,
                    _ => HoopShape::Circle,
                };
                let size = (p.w.max(p.h) / 2.0) as f32;
                synth::draw_hoop(
                    &mut img,
                    shape,
                    p.cx as f32,
                    p.cy as f32,
                    size,
                    (size * 0.08).max(1.5),
                    0.0,
                    HOOP_YELLOW,
                );
            }
        }
    }
    relight(&mut img, light);
    img.add_noise(rng, 3.0);
    img
}

fn cam_width(cam: &Camera) -> usize {
    cam.cfg.width as usize
}

fn cam_height(cam: &Camera) -> usize {
    cam.cfg.height as usize
}

/// `img` scrolled right by `dx` pixels, wrapping around.
fn wrap_shift(img: &Image, dx: i64) -> Image {
    let mut out = img.clone();
    let w = img.width as i64;
    for y in 0..img.height {
        for x in 0..img.width {
            let sx = (x as i64 - dx).rem_euclid(w.max(1)) as usize;
            out.set(x as i64, y as i64, img.get(sx, y));
        }
    }
    out
}

/// Scales every pixel by `light` (saturating).
fn relight(img: &mut Image, light: f32) {
    for y in 0..img.height {
        for x in 0..img.width {
            let c = img.get(x, y);
            let s = |v: u8| (f32::from(v) * light).round().clamp(0.0, 255.0) as u8;
            img.set(x as i64, y as i64, [s(c[0]), s(c[1]), s(c[2])]);
        }
    }
}

/// The balloon colour family, trained the way an operator would: cell means inside the
/// balloon of a few synthetic scenes, a Gaussian fitted to their a\*b\*.
pub fn balloon_family(seed: u64) -> Option<ColorFamily> {
    let mut rng = Rng::new(seed);
    let mut det = BalloonDetector::new(BalloonParams::default(), &[]).ok()?;
    let g = GridSpec::NICLA;
    let mut samples = Vec::new();
    let (mut lmin, mut lmax) = (100.0f32, 0.0f32);
    for _ in 0..8 {
        let (img, (cx, cy, r)) = synth::balloon_scene(&mut rng, 240, 160);
        det.measure(&img.frame()).ok()?;
        for row in 0..g.rows {
            for col in 0..g.cols {
                let (x, y) = g.cell_centre(f32::from(row), f32::from(col));
                if (x - cx).powi(2) + (y - cy).powi(2) < (0.8 * r).powi(2)
                    && let Some(m) = det.cell_mean(row, col)
                    && (m.a.abs() > 5.0 || m.b.abs() > 5.0)
                {
                    samples.push([m.a, m.b]);
                    lmin = lmin.min(m.l);
                    lmax = lmax.max(m.l);
                }
            }
        }
    }
    let (mean, cov) = mochi_perception::train::fit_gaussian(&samples, 0.5)?;
    ColorFamily::from_covariance(mean, cov, 3.0, [lmin - 5.0, lmax + 5.0])
}

/// A rendered camera for one blimp: draws its view and runs the real balloon detector.
#[derive(Clone, Debug)]
pub struct RenderedCamera {
    det: BalloonDetector,
    rng: Rng,
    frame: u64,
    /// The blimp's background (clutter drawn once, scrolled with the heading: drawing new
    /// clutter every frame costs ~10× the rest of the frame).
    background: Option<Image>,
}

impl RenderedCamera {
    /// A rendered camera with the trained balloon family; None if training failed.
    pub fn new(seed: u64) -> Option<Self> {
        let fam = balloon_family(7)?;
        Some(Self {
            det: BalloonDetector::new(BalloonParams::default(), &[fam]).ok()?,
            rng: Rng::new(seed),
            frame: 0,
            background: None,
        })
    }

    /// Renders one frame of blimp `i`'s view and detects; lighting varies slowly from frame
    /// to frame (±20 %).
    pub fn detect(&mut self, world: &World, i: usize, cam: &Camera) -> Option<Detection> {
        self.frame += 1;
        let light = 1.0 + 0.2 * (self.frame as f32 * 0.05).sin();
        let (w, h) = (cam_width(cam), cam_height(cam));
        let rng = &mut self.rng;
        let bg = self
            .background
            .get_or_insert_with(|| synth::clutter(rng, w, h, 25, &synth::near_balloon_red));
        // Scroll with the heading: f px per radian, wrapped to the image width.
        let yaw = world.bodies.get(i).map_or(0.0, |b| b.state.euler().2);
        let dx = ((cam.cfg.focal_px() * yaw).round() as i64).rem_euclid(w.max(1) as i64);
        let shifted = wrap_shift(bg, dx);
        let img = render_over(shifted, world, i, cam, &mut self.rng, light);
        let out = self.det.detect(&img.frame()).ok()?;
        (out.detection.kind != DetectionKind::None).then_some(out.detection)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::BlimpState;
    use crate::{Twin, TwinConfig};
    use nalgebra::Vector3;

    /// One blimp looking at one balloon 1.5 m ahead (then away from it): the rendered camera
    /// and the geometric camera find the same target.
    #[test]
    fn rendered_and_geometric_modes_find_the_same_targets() {
        let mut t = Twin::new(TwinConfig {
            blimps: 1,
            arena: crate::world::ArenaConfig {
                balloons: 1,
                ..Default::default()
            },
            ..TwinConfig::default()
        });
        let bpos = t.balloons()[0].pos;
        let cam_off = t.world().cfg.net.0; // roughly the gondola front, below the COM
        let place = |t: &mut Twin, yaw: f64| {
            let back = Vector3::new(-1.5 * yaw.cos(), -1.5 * yaw.sin(), 0.0);
            let p = bpos + back - Vector3::new(0.0, 0.0, cam_off.z);
            t.world_mut().bodies[0].state = BlimpState::at_rest(p, yaw);
        };
        place(&mut t, 0.3);
        let cam = t.blimps()[0].camera.clone();
        let geo = cam.visible(t.world(), 0);
        let ball = geo
            .iter()
            .find(|p| p.object == ObjectRef::Balloon(0))
            .copied()
            .unwrap();
        let mut rc = RenderedCamera::new(1).unwrap();
        let mut last = None;
        for _ in 0..6 {
            last = rc.detect(t.world(), 0, &cam);
        }
        let d = last.unwrap();
        let err =
            ((f64::from(d.cx) - ball.cx).powi(2) + (f64::from(d.cy) - ball.cy).powi(2)).sqrt();
        assert!(
            err < 0.5 * ball.w + 10.0,
            "rendered {d:?} vs geometric {ball:?}"
        );
        // Turned away: neither mode sees the balloon.
        let yaw = 0.3 + std::f64::consts::PI;
        let back = Vector3::new(1.5 * 0.3f64.cos(), 1.5 * 0.3f64.sin(), 0.0);
        t.world_mut().bodies[0].state =
            BlimpState::at_rest(bpos - back - Vector3::new(0.0, 0.0, cam_off.z), yaw);
        let geo = cam.visible(t.world(), 0);
        assert!(
            !geo.iter()
                .any(|p| matches!(p.object, ObjectRef::Balloon(_)))
        );
        let mut seen = None;
        for _ in 0..10 {
            seen = rc.detect(t.world(), 0, &cam);
        }
        assert!(seen.is_none(), "{seen:?}");
    }
}
