//! Rendered camera: rasterises what a blimp's camera sees at the camera's resolution
//! (240 × 160, RGB565 like the NiclaVision's sensor) and runs the real mochi-perception
//! detectors on it — the balloon grid detector in balloon mode, the goal detector's colour
//! path in the goal modes.
//!
//! The picture, drawn far to near:
//! * **background clutter**: a full 360° panorama per blimp (a vertical gradient and about a
//!   hundred rectangles, ellipses and stripes in random colours that avoid the balloon red and
//!   the hoop tapes), drawn once and scrolled with the blimp's heading and pitch;
//! * **balloons**: shaded foil spheres (Lambert shading, a Phong specular highlight and a few
//!   bright desaturated foil streaks that change every image);
//! * **hoops**: the hoop's outline projected in perspective (an oblique circle is an
//!   ellipse), drawn as tape about 6 cm wide in the tape's colour;
//! * **lighting** that varies with the place in the hall and slowly with time (about
//!   ±20 %), then sensor noise (σ = 3 code values per channel).
//!
//! The geometry (projections, occlusion by other blimps and obstacles) is the geometric
//! camera's ([`crate::camera`]), so on one scene both modes can be compared object for
//! object; what differs is that detection here is done by the real detectors on pixels, with
//! their real range (a balloon must cover whole grid cells), misses and false positives.
//!
//! Cost: drawing is done in one pass over the frame for the background (look-up tables for
//! lighting, a precomputed noise table) plus the objects' bounding boxes only.

use crate::camera::{CameraConfig, ObjectRef, Wanted, pose, project_point, visible_in};
use crate::world::{HoopColour, HoopShape as WorldHoop, World};
use mochi_perception::balloon::GridSpec;
use mochi_perception::goal::LabBox;
use mochi_perception::synth::{self, BALLOON_RED, Image, Rng};
use mochi_perception::{
    BalloonDetector, BalloonParams, ColorFamily, Frame, GoalColour, GoalDetector, GoalParams, lab,
};
use mochi_proto::ibus::CameraMode;
use mochi_proto::{Detection, DetectionKind};
use nalgebra::Vector3;
use std::sync::OnceLock;

/// Tape width of the hoops, m.
const TAPE_M: f64 = 0.06;
/// Sensor noise, code values (1 σ) per channel.
const NOISE_SIGMA: f32 = 3.0;
/// Extra panorama rows above and below the view (pitch).
const PANO_MARGIN: usize = 24;
/// Entries of the noise table: a frame takes a random window of 3 × width × height of it
/// (frames up to 320 × 240 get a window; larger ones use the table from the start).
const NOISE_LEN: usize = 1 << 18;

/// sRGB of a hoop's tape under nominal light: inside the original's L\*a\*b\* boxes
/// (`TARGET_YELLOW`, `TARGET_ORANGE`) that the goal detector thresholds with.
pub fn tape_rgb(c: HoopColour) -> [u8; 3] {
    match c {
        HoopColour::Yellow => synth::rgb_of(68.0, -28.0, 44.0),
        HoopColour::Orange => synth::rgb_of(60.0, 46.0, 11.0),
    }
}

fn near_box(b: &LabBox, c: [u8; 3], slack: f32) -> bool {
    let l = lab::srgb_to_lab(c[0], c[1], c[2]);
    l.a > b.a[0] - slack && l.a < b.a[1] + slack && l.b > b.b[0] - slack && l.b < b.b[1] + slack
}

/// The orange box the twin's goal detectors use: the original's `TARGET_ORANGE` with b\*
/// widened from 10..12 to 3..20. An RGB565 camera with sensor noise cannot hit a 2-unit b\*
/// window reliably (one step of the 5-bit red or blue channel moves b\* by several units),
/// so the original box leaves an orange hoop in fragments the shape filter rejects.
pub const TWIN_ORANGE: LabBox = LabBox {
    l: [16.0, 80.0],
    a: [36.0, 56.0],
    b: [3.0, 20.0],
};

/// The goal detector settings of the twin's rendered cameras: the defaults (the original's
/// yellow box) with [`TWIN_ORANGE`].
pub fn goal_params() -> GoalParams {
    GoalParams {
        orange: TWIN_ORANGE,
        ..GoalParams::default()
    }
}

/// Colours the background avoids: the balloon red and anything near the hoop tapes' boxes.
pub fn forbidden_background(c: [u8; 3]) -> bool {
    synth::near_balloon_red(c)
        || near_box(&LabBox::YELLOW, c, 10.0)
        || near_box(&TWIN_ORANGE, c, 10.0)
}

/// A background panorama: RGB888, `width` columns covering 360° of heading.
#[derive(Clone, Debug)]
struct Panorama {
    width: usize,
    height: usize,
    /// RGB plus a padding byte (four bytes a pixel vectorise better).
    rgb: Vec<[u8; 4]>,
}

impl Panorama {
    /// Gradient plus clutter, about as dense as `synth::clutter`'s 25 shapes per view.
    fn new(rng: &mut Rng, width: usize, height: usize, view_w: usize, view_h: usize) -> Self {
        let forbid = &forbidden_background;
        let top = synth::random_colour(rng, forbid);
        let bottom = synth::random_colour(rng, forbid);
        let mut rgb = Vec::with_capacity(width * height);
        for y in 0..height {
            let t = y as f32 / height.max(1) as f32;
            let c =
                [0, 1, 2].map(|k| (f32::from(top[k]) * (1.0 - t) + f32::from(bottom[k]) * t) as u8);
            let c = if forbid(c) { top } else { c };
            rgb.extend(std::iter::repeat_n([c[0], c[1], c[2], 0], width));
        }
        let mut p = Panorama { width, height, rgb };
        let n = 25 * width / view_w.max(1);
        for _ in 0..n {
            let c = synth::random_colour(rng, forbid);
            let cx = rng.range(0.0, width as f32);
            let cy = rng.range(0.0, height as f32);
            let rx = rng.range(4.0, view_w as f32 / 5.0);
            let ry = rng.range(4.0, view_h as f32 / 5.0);
            match rng.next_u64() % 3 {
                0 => p.paint(cx, cy, rx, ry, c, |_, _| true),
                1 => p.paint(cx, cy, rx, ry, c, |dx, dy| {
                    (dx / rx).powi(2) + (dy / ry).powi(2) < 1.0
                }),
                _ => {
                    let period = rng.range(3.0, 9.0);
                    p.paint(cx, cy, rx, ry, c, move |dx, _| {
                        ((dx + rx) / period) as i64 % 2 == 0
                    })
                }
            }
        }
        p
    }

    /// Paints the pixels of the box (cx ± rx, cy ± ry) where `inside(dx, dy)` holds,
    /// wrapping around horizontally.
    fn paint(
        &mut self,
        cx: f32,
        cy: f32,
        rx: f32,
        ry: f32,
        c: [u8; 3],
        inside: impl Fn(f32, f32) -> bool,
    ) {
        let y0 = (cy - ry).floor().max(0.0) as usize;
        let y1 = ((cy + ry).ceil().max(0.0) as usize).min(self.height);
        let x0 = (cx - rx).floor() as i64;
        let x1 = (cx + rx).ceil() as i64;
        let w = self.width as i64;
        for y in y0..y1 {
            let dy = y as f32 + 0.5 - cy;
            if dy.abs() >= ry {
                continue;
            }
            for x in x0..x1 {
                let dx = x as f32 + 0.5 - cx;
                if dx.abs() < rx && inside(dx, dy) {
                    let col = x.rem_euclid(w.max(1)) as usize;
                    self.rgb[y * self.width + col] = [c[0], c[1], c[2], 0];
                }
            }
        }
    }
}

/// Zero-mean Gaussian noise, one `i8` per channel sample.
fn noise_table() -> &'static [i8] {
    static T: OnceLock<Vec<i8>> = OnceLock::new();
    T.get_or_init(|| {
        let mut rng = Rng::new(0x6e6f_6973);
        (0..NOISE_LEN)
            .map(|_| (NOISE_SIGMA * rng.normal()).round().clamp(-127.0, 127.0) as i8)
            .collect()
    })
}

/// Linear light (0..=1 in 4096 steps) → 8-bit sRGB.
fn lin_to_srgb_table() -> &'static [u8; 4097] {
    static T: OnceLock<[u8; 4097]> = OnceLock::new();
    T.get_or_init(|| {
        let mut t = [0u8; 4097];
        for (k, o) in t.iter_mut().enumerate() {
            *o = synth::lin_to_srgb(k as f32 / 4096.0);
        }
        t
    })
}

#[inline]
fn pack565(r: u8, g: u8, b: u8) -> u16 {
    (u16::from(r >> 3) << 11) | (u16::from(g >> 2) << 5) | u16::from(b >> 3)
}

/// The frame being drawn: RGB565 pixels, this image's lighting (8.8 fixed point) and its
/// window of the noise table (four samples per pixel, the fourth unused, contiguous).
struct Canvas<'a> {
    px: &'a mut [u16],
    width: usize,
    height: usize,
    light_q8: u16,
    noise: &'static [i8],
}

/// `v` under lighting `light_q8` (256 = 1.0) plus noise `n`, saturated.
#[inline(always)]
fn shade(v: u8, light_q8: u16, n: i8) -> u8 {
    let lit = ((u32::from(v) * u32::from(light_q8) + 128) >> 8).min(255) as i16;
    (lit + i16::from(n)).clamp(0, 255) as u8
}

impl Canvas<'_> {
    /// Writes pixel (x, y) (inside the frame) of sRGB colour `c` under this image's light
    /// and sensor noise.
    #[inline]
    fn put(&mut self, x: usize, y: usize, c: [u8; 3]) {
        let k = y * self.width + x;
        let (Some(px), Some(n)) = (self.px.get_mut(k), self.noise.get(4 * k..4 * k + 3)) else {
            return;
        };
        let l = self.light_q8;
        *px = pack565(
            shade(c[0], l, n[0]),
            shade(c[1], l, n[1]),
            shade(c[2], l, n[2]),
        );
    }

    /// The scrolled panorama as background: image column x shows panorama column
    /// (x − shift_x) mod W, row y shows panorama row y + PANO_MARGIN + shift_y (clamped).
    fn background(&mut self, pano: &Panorama, shift_x: i64, shift_y: i64) {
        let pw = pano.width.max(1);
        let l = self.light_q8;
        let start = (-shift_x).rem_euclid(pw as i64) as usize;
        // Frames larger than the noise table (> 262 k pixels) get no background noise.
        let zeros;
        let all_noise: &[i8] = if self.noise.len() >= 4 * self.width * self.height {
            self.noise
        } else {
            zeros = vec![0i8; 4 * self.width * self.height];
            &zeros
        };
        for y in 0..self.height {
            let row = (y as i64 + PANO_MARGIN as i64 + shift_y).clamp(0, pano.height as i64 - 1);
            let src = &pano.rgb[row as usize * pw..(row as usize + 1) * pw];
            let out = &mut self.px[y * self.width..(y + 1) * self.width];
            let noise = &all_noise[4 * y * self.width..4 * (y + 1) * self.width];
            // The row is at most two runs of the panorama: [start, W) then [0, ..).
            let first = (pw - start).min(self.width);
            let (o1, o2) = out.split_at_mut(first);
            let (n1, n2) = noise.split_at(4 * first);
            let runs = [
                (o1, n1, &src[start..start + first]),
                (o2, n2, &src[..self.width - first]),
            ];
            for (o, n, s) in runs {
                for ((p, c), n) in o.iter_mut().zip(s).zip(n.as_chunks::<4>().0) {
                    *p = pack565(
                        shade(c[0], l, n[0]),
                        shade(c[1], l, n[1]),
                        shade(c[2], l, n[2]),
                    );
                }
            }
        }
    }

    /// A shaded foil balloon of radius `r` px at (cx, cy) (see `synth::draw_sphere`: the
    /// same model, with the highlight power and the sRGB curve in cheaper forms).
    fn sphere(&mut self, rng: &mut Rng, cx: f32, cy: f32, r: f32, base: [u8; 3]) {
        if r < 0.5 {
            return;
        }
        let light = normalize([-0.5, -0.6, 0.8]);
        let half = normalize([light[0], light[1], light[2] + 1.0]);
        let base_lin = base.map(synth::srgb_to_lin);
        let to_srgb = lin_to_srgb_table();
        let mut spots = [(0.0f32, 0.0f32, 1.0f32, 1.0f32, 1.0f32, 0.0f32); 4];
        for s in &mut spots {
            let a = rng.range(0.0, std::f32::consts::TAU);
            let d = rng.range(0.2, 0.8) * r;
            let th = rng.range(0.0, std::f32::consts::PI);
            *s = (
                cx + d * a.cos(),
                cy + d * a.sin(),
                1.0 / (rng.range(0.06, 0.14) * r).max(1e-3),
                1.0 / (rng.range(0.02, 0.06) * r).max(1e-3),
                th.cos(),
                th.sin(),
            );
        }
        let x0 = (cx - r).floor().max(0.0) as usize;
        let x1 = ((cx + r).ceil().max(0.0) as usize).min(self.width);
        let y0 = (cy - r).floor().max(0.0) as usize;
        let y1 = ((cy + r).ceil().max(0.0) as usize).min(self.height);
        let inv_r = 1.0 / r;
        for y in y0..y1 {
            let py = (y as f32 + 0.5 - cy) * inv_r;
            for x in x0..x1 {
                let px = (x as f32 + 0.5 - cx) * inv_r;
                let d2 = px * px + py * py;
                if d2 >= 1.0 {
                    continue;
                }
                let n = [px, py, (1.0 - d2).sqrt()];
                let lambert = (n[0] * light[0] + n[1] * light[1] + n[2] * light[2]).max(0.0);
                let s1 = (n[0] * half[0] + n[1] * half[1] + n[2] * half[2]).max(0.0);
                let s4 = {
                    let s2 = s1 * s1;
                    s2 * s2
                };
                let s8 = s4 * s4;
                let s16 = s8 * s8;
                let spec = s16 * s16 * s16 * s8 * s4; // s^60
                let mut c = base_lin.map(|b| b * (0.3 + 0.9 * lambert) + 0.9 * spec);
                for &(sx, sy, ia, ib, ct, st) in &spots {
                    let (dx, dy) = (x as f32 + 0.5 - sx, y as f32 + 0.5 - sy);
                    let (u, v) = ((dx * ct + dy * st) * ia, (-dx * st + dy * ct) * ib);
                    if u * u + v * v < 1.0 {
                        c = c.map(|v| 0.35 * v + 0.65 * 0.9);
                    }
                }
                let q = c.map(|v| to_srgb[(v.clamp(0.0, 1.0) * 4096.0) as usize]);
                self.put(x, y, q);
            }
        }
    }

    /// A thick segment from `a` to `b` (capsule of half width `hw`).
    fn segment(&mut self, a: (f32, f32), b: (f32, f32), hw: f32, c: [u8; 3]) {
        let x0 = (a.0.min(b.0) - hw).floor().max(0.0) as usize;
        let x1 = ((a.0.max(b.0) + hw).ceil().max(0.0) as usize).min(self.width);
        let y0 = (a.1.min(b.1) - hw).floor().max(0.0) as usize;
        let y1 = ((a.1.max(b.1) + hw).ceil().max(0.0) as usize).min(self.height);
        let (ex, ey) = (b.0 - a.0, b.1 - a.1);
        let len2 = (ex * ex + ey * ey).max(1e-9);
        let hw2 = hw * hw;
        for y in y0..y1 {
            let py = y as f32 + 0.5 - a.1;
            for x in x0..x1 {
                let px = x as f32 + 0.5 - a.0;
                let t = ((px * ex + py * ey) / len2).clamp(0.0, 1.0);
                let (dx, dy) = (px - t * ex, py - t * ey);
                if dx * dx + dy * dy <= hw2 {
                    self.put(x, y, c);
                }
            }
        }
    }
}

fn normalize(v: [f32; 3]) -> [f32; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

/// Outline of a hoop in its plane (u horizontal, v up), m: circles finer than the world's
/// 16-gon so the drawing is round.
fn hoop_outline(shape: &WorldHoop) -> Vec<(f64, f64)> {
    match *shape {
        WorldHoop::Circle { radius } => (0..48)
            .map(|k| {
                let a = core::f64::consts::TAU * k as f64 / 48.0;
                (radius * a.cos(), radius * a.sin())
            })
            .collect(),
        ref other => other.outline(),
    }
}

/// The balloon colour family, trained the way an operator would: cell means inside the
/// balloon of a few images from the rendered camera itself (RGB565, varied lighting), a
/// Gaussian fitted to their a\*b\*. Trained once per process.
pub fn balloon_family() -> Option<ColorFamily> {
    static F: OnceLock<Option<ColorFamily>> = OnceLock::new();
    *F.get_or_init(train_family)
}

fn train_family() -> Option<ColorFamily> {
    let mut rng = Rng::new(7);
    let mut det = BalloonDetector::new(BalloonParams::default(), &[]).ok()?;
    let g = GridSpec::NICLA;
    let (w, h) = (240usize, 160usize);
    let pano = Panorama::new(&mut rng, 1077, h + 2 * PANO_MARGIN, w, h);
    let mut px = vec![0u16; w * h];
    let mut samples = Vec::new();
    let (mut lmin, mut lmax) = (100.0f32, 0.0f32);
    for k in 0..12 {
        let light = 0.78 + 0.44 * (k as f32 / 11.0);
        let mut cv = Canvas {
            px: &mut px,
            width: w,
            height: h,
            light_q8: light_q8(light),
            noise: noise_window(&mut rng, w * h),
        };
        cv.background(&pano, (rng.next_u64() % 1077) as i64, 0);
        let r = rng.range(18.0, 40.0);
        let cx = rng.range(r, w as f32 - r);
        let cy = rng.range(r, h as f32 - r);
        cv.sphere(&mut rng, cx, cy, r, BALLOON_RED);
        let frame = Frame::rgb565(&px, w, h).ok()?;
        det.measure(&frame).ok()?;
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

/// Lighting factor in 8.8 fixed point.
fn light_q8(light: f32) -> u16 {
    (light * 256.0).round().clamp(0.0, 1023.0) as u16
}

/// This image's window of the noise table: 4 samples per pixel (the fourth unused) from a
/// random start (the whole table when the frame is larger than the table).
fn noise_window(rng: &mut Rng, pixels: usize) -> &'static [i8] {
    let t = noise_table();
    let need = 4 * pixels;
    if need >= t.len() {
        return t;
    }
    let at = (rng.next_u64() as usize) % (t.len() - need);
    &t[at..at + need]
}

fn goal_prototype() -> &'static GoalDetector {
    static G: OnceLock<Box<GoalDetector>> = OnceLock::new();
    G.get_or_init(|| Box::new(GoalDetector::new(goal_params())))
}

/// A rendered camera for one blimp: draws its view and runs the real detectors.
#[derive(Clone)]
pub struct RenderedCamera {
    balloon: Option<BalloonDetector>,
    goal: Box<GoalDetector>,
    rng: Rng,
    seed: u64,
    phase: f32,
    frame: u64,
    /// The blimp's background panorama, drawn at the first image.
    panorama: Option<Panorama>,
    px: Vec<u16>,
    size: (usize, usize),
    /// Lighting factor of the last image.
    light: f32,
    /// n_b of the last balloon image: cells of the largest cluster.
    cells: u16,
}

impl core::fmt::Debug for RenderedCamera {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        // Not the pixels: a frame and a panorama are hundreds of thousands of values.
        f.debug_struct("RenderedCamera")
            .field("seed", &self.seed)
            .field("frames", &self.frame)
            .field("size", &self.size)
            .field("light", &self.light)
            .field("cells", &self.cells)
            .field("trained", &self.balloon.is_some())
            .finish_non_exhaustive()
    }
}

impl RenderedCamera {
    /// A rendered camera; `seed` picks its background, foil streaks and noise.
    pub fn new(seed: u64) -> Self {
        let mut rng = Rng::new(seed ^ 0x7265_6e64);
        let phase = rng.range(0.0, std::f32::consts::TAU);
        let balloon = balloon_family()
            .and_then(|f| BalloonDetector::new(BalloonParams::default(), &[f]).ok());
        Self {
            balloon,
            goal: Box::new(goal_prototype().clone()),
            rng,
            seed,
            phase,
            frame: 0,
            panorama: None,
            px: Vec::new(),
            size: (0, 0),
            light: 1.0,
            cells: 0,
        }
    }

    /// n_b of the last balloon-mode image: the number of grid cells in the largest cluster
    /// (what the camera script's size report is made of).
    pub fn cells(&self) -> u16 {
        self.cells
    }

    /// Forgets the balloon detector's history (on a camera-mode change, like the camera
    /// script's re-initialisation).
    pub fn reset(&mut self) {
        if let Some(d) = &mut self.balloon {
            d.reset();
        }
    }

    /// Images drawn.
    pub fn frames(&self) -> u64 {
        self.frame
    }

    /// Lighting factor of the last image (1 = nominal).
    pub fn light(&self) -> f32 {
        self.light
    }

    /// The last image, RGB565, row-major (`width × height` of the camera).
    pub fn pixels(&self) -> &[u16] {
        &self.px
    }

    /// The last image as an RGB888 [`Image`] (to look at or save as PNG).
    pub fn image(&self) -> Image {
        let (w, h) = self.size;
        let mut img = Image::new(w.max(1), h.max(1), [0, 0, 0]);
        for (k, &p) in self.px.iter().enumerate() {
            img.set(
                (k % w.max(1)) as i64,
                (k / w.max(1)) as i64,
                lab::rgb565_to_rgb888(p),
            );
        }
        img
    }

    /// Draws blimp `i`'s view of `world` into the frame buffer.
    pub fn render(&mut self, world: &World, i: usize, cfg: &CameraConfig) {
        let (w, h) = (cfg.width.max(1) as usize, cfg.height.max(1) as usize);
        self.frame += 1;
        let f = cfg.focal_px();
        let pano_w = (std::f64::consts::TAU * f).round().max(w as f64) as usize;
        if self.size != (w, h) || self.px.len() != w * h {
            self.size = (w, h);
            self.px = vec![0; w * h];
            self.panorama = None;
        }
        let rng = &mut self.rng;
        let pano = self
            .panorama
            .get_or_insert_with(|| Panorama::new(rng, pano_w, h + 2 * PANO_MARGIN, w, h));
        let Some(body) = world.bodies.get(i) else {
            return;
        };
        let (_, pitch, yaw) = body.state.euler();
        // Lighting: brighter in the middle of the hall, darker near the walls, and a slow
        // drift over time (clouds, lamps): about 0.8 .. 1.2.
        let p = body.state.pos;
        let (sx, sy) = (world.cfg.size_x.max(1.0), world.cfg.size_y.max(1.0));
        let place = 1.0
            + 0.1
                * ((std::f64::consts::PI * p.x / sx).sin()
                    * (std::f64::consts::PI * p.y / sy).sin()
                    - 0.5);
        let light = place as f32 * (1.0 + 0.12 * (self.frame as f32 * 0.05 + self.phase).sin());
        self.light = light;
        let mut cv = Canvas {
            px: &mut self.px,
            width: w,
            height: h,
            light_q8: light_q8(light),
            noise: noise_window(&mut self.rng, w * h),
        };
        let shift_x = (f * yaw).round() as i64;
        let shift_y = (f * pitch).round() as i64;
        cv.background(
            pano,
            shift_x,
            shift_y.clamp(-(PANO_MARGIN as i64), PANO_MARGIN as i64),
        );
        let mut seen = visible_in(cfg, world, i, true, Wanted::All);
        seen.reverse(); // far first: near objects are drawn over them
        let (cpos, catt) = pose(cfg, world, i);
        let catt_inv = catt.inverse();
        for obj in &seen {
            match obj.object {
                ObjectRef::Balloon(_) => {
                    let r = (obj.w / 2.0) as f32;
                    cv.sphere(&mut self.rng, obj.cx as f32, obj.cy as f32, r, BALLOON_RED);
                }
                ObjectRef::Hoop(k) => {
                    let Some(hoop) = world.cfg.hoops.get(k) else {
                        continue;
                    };
                    let (u, v) = (hoop.u_axis(), Vector3::z());
                    let pts: Vec<Option<(f32, f32)>> = hoop_outline(&hoop.shape)
                        .iter()
                        .map(|&(a, b)| {
                            let q = hoop.centre + u * a + v * b;
                            project_point(cfg, f, &cpos, &catt_inv, &q)
                                .map(|(x, y, _)| (x as f32, y as f32))
                        })
                        .collect();
                    let depth = (hoop.centre - cpos).norm().max(0.1);
                    let hw = ((f * TAPE_M / depth) as f32 / 2.0).max(0.75);
                    let c = tape_rgb(hoop.colour);
                    for j in 0..pts.len() {
                        if let (Some(a), Some(b)) = (pts[j], pts[(j + 1) % pts.len()]) {
                            cv.segment(a, b, hw, c);
                        }
                    }
                }
            }
        }
    }

    /// Renders one image of blimp `i`'s view and runs the detector of camera mode `mode`:
    /// the balloon detector (with its per-cell filter over images) or the goal detector's
    /// colour path for the mode's tape colour. None when nothing was detected.
    pub fn detect(
        &mut self,
        world: &World,
        i: usize,
        cfg: &CameraConfig,
        mode: CameraMode,
    ) -> Option<Detection> {
        self.render(world, i, cfg);
        self.cells = 0;
        let (w, h) = self.size;
        let frame = Frame::rgb565(&self.px, w, h).ok()?;
        let det = match mode {
            CameraMode::Balloon => {
                let out = self.balloon.as_mut()?.detect(&frame).ok()?;
                self.cells = out.cells;
                out.detection
            }
            CameraMode::GoalYellow => {
                self.goal
                    .detect_colour(&frame, GoalColour::Yellow)
                    .ok()?
                    .detection
            }
            CameraMode::GoalOrange => {
                self.goal
                    .detect_colour(&frame, GoalColour::Orange)
                    .ok()?
                    .detection
            }
        };
        (det.kind != DetectionKind::None).then_some(det)
    }

    /// The seed this camera was built with.
    pub fn seed(&self) -> u64 {
        self.seed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::BlimpState;
    use crate::{Twin, TwinConfig};
    use nalgebra::Vector3;

    #[test]
    fn tape_colours_sit_in_the_goal_boxes() {
        for (c, b) in [
            (HoopColour::Yellow, LabBox::YELLOW),
            (HoopColour::Orange, LabBox::ORANGE),
        ] {
            let rgb = tape_rgb(c);
            let l = lab::srgb_to_lab(rgb[0], rgb[1], rgb[2]);
            assert!(b.contains(l), "{c:?} {rgb:?} {l:?}");
            let twin = goal_params();
            assert!(twin.yellow.contains(l) || twin.orange.contains(l));
            assert!(forbidden_background(rgb));
        }
        assert!(forbidden_background(BALLOON_RED));
    }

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
        let cam_off = t.world().cfg.net.mouth; // roughly the gondola front, below the COM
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
        let cfg = cam.cfg.clone();
        let mut rc = RenderedCamera::new(1);
        let mut last = None;
        for _ in 0..6 {
            last = rc.detect(t.world(), 0, &cfg, CameraMode::Balloon);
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
            seen = rc.detect(t.world(), 0, &cfg, CameraMode::Balloon);
        }
        assert!(seen.is_none(), "{seen:?}");
    }

    /// One blimp 4 m before each hoop, facing it, in the hoop's camera mode: the goal
    /// detector on the rendered view finds the hoop where the geometric camera projects it,
    /// with the right colour; facing away, neither mode finds a goal.
    #[test]
    fn rendered_and_geometric_modes_find_the_same_goals() {
        let mut t = Twin::new(TwinConfig {
            blimps: 1,
            arena: crate::world::ArenaConfig {
                balloons: 0,
                ..Default::default()
            },
            ..TwinConfig::default()
        });
        let cfg = t.blimps()[0].camera.cfg.clone();
        let hoops = t.hoops().to_vec();
        for (k, h) in hoops.iter().enumerate() {
            let mode = match h.colour {
                HoopColour::Yellow => CameraMode::GoalYellow,
                HoopColour::Orange => CameraMode::GoalOrange,
            };
            let yaw = h.facing + std::f64::consts::PI;
            let cam_at = h.centre + h.normal() * 4.0;
            let att = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
            t.world_mut().bodies[0].state = BlimpState::at_rest(cam_at - att * cfg.mount, yaw);
            let cam = t.blimps()[0].camera.clone();
            let geo = cam.visible(t.world(), 0);
            let want = geo
                .iter()
                .find(|p| p.object == ObjectRef::Hoop(k))
                .copied()
                .unwrap_or_else(|| panic!("hoop {k} not visible: {geo:?}"));
            let mut rc = RenderedCamera::new(10 + k as u64);
            for _ in 0..4 {
                let d = rc
                    .detect(t.world(), 0, &cfg, mode)
                    .unwrap_or_else(|| panic!("hoop {k} ({:?}) not found", h.shape));
                assert_eq!(d.kind, mode.target(), "hoop {k}");
                assert!(
                    (f64::from(d.cx) - want.cx).abs() < 0.1 * want.w + 4.0
                        && (f64::from(d.cy) - want.cy).abs() < 0.15 * want.h + 4.0,
                    "hoop {k}: rendered {d:?} vs geometric {want:?}"
                );
                assert!(
                    (f64::from(d.w) - want.w).abs() < 0.15 * want.w + 4.0,
                    "hoop {k}: rendered {d:?} vs geometric {want:?}"
                );
            }
            // The other colour's mode does not report this hoop.
            let other = match mode {
                CameraMode::GoalYellow => CameraMode::GoalOrange,
                _ => CameraMode::GoalYellow,
            };
            let d = rc.detect(t.world(), 0, &cfg, other);
            assert!(
                d.is_none_or(|d| (f64::from(d.cx) - want.cx).abs() > want.w / 2.0),
                "hoop {k} seen in the other colour: {d:?}"
            );
        }
        // Facing away from the hoops.
        let p = t.world().bodies[0].state.pos;
        t.world_mut().bodies[0].state = BlimpState::at_rest(p, 0.0 + std::f64::consts::PI);
        let cam = t.blimps()[0].camera.clone();
        assert!(
            !cam.visible(t.world(), 0)
                .iter()
                .any(|p| matches!(p.object, ObjectRef::Hoop(_)))
        );
        let mut rc = RenderedCamera::new(3);
        for mode in [CameraMode::GoalYellow, CameraMode::GoalOrange] {
            for _ in 0..3 {
                let d = rc.detect(t.world(), 0, &cfg, mode);
                assert!(d.is_none(), "{mode:?}: {d:?}");
            }
        }
    }

    /// A short twin run with rendered cameras: the blimp's camera draws images, the real
    /// detector finds the balloon ahead, the iBus reports reach the brain, and the brain
    /// charges it (the charge is triggered only by camera detections).
    #[test]
    fn a_twin_in_rendered_mode_detects_and_charges_balloons() {
        use crate::scenario::{experiment_twin_with, start};
        use crate::twin::STEP_US;
        use mochi_proto::radio::{FlightState, Mode};
        let seed = 4;
        let mut t = experiment_twin_with(seed, 1, 1, crate::CameraKind::Rendered);
        // Calm air: this is about the camera-to-brain path, not about holding a target in a
        // gust (the experiments measure that).
        t.world_mut().wind =
            crate::wind::Wind::new(crate::wind::WindConfig::calm(), crate::rng::stream(seed, 2));
        assert_eq!(t.blimps()[0].camera.kind(), crate::CameraKind::Rendered);
        start(&mut t, Mode::AutoBalloon);
        // Put the balloon 1.6 m ahead of the blimp's camera.
        let cfg = t.blimps()[0].camera.cfg.clone();
        let (cam, att) = crate::camera::pose(&cfg, t.world(), 0);
        let ahead = cam + att * Vector3::new(1.6, 0.0, 0.0);
        let w = t.world_mut();
        w.balloons[0].anchor = Vector3::new(ahead.x, ahead.y, 0.0);
        w.balloons[0].tether = ahead.z;
        w.balloons[0].pos = ahead;
        let frames0 = t.blimps()[0].camera.rendered().map_or(0, |r| r.frames());
        let (mut tracked, mut charged) = (false, false);
        let end = t.now_us() + 15_000_000;
        while t.now_us() + STEP_US <= end && !charged {
            t.step();
            tracked |= t.blimps()[0].camera.last_report().tracking();
            charged |= t.blimps()[0].brain.flight_state() == FlightState::PassThroughGoal;
        }
        let frames = t.blimps()[0].camera.rendered().map_or(0, |r| r.frames()) - frames0;
        assert!(frames >= 1, "{frames} images rendered");
        assert!(tracked, "the detector never reported the balloon");
        assert!(charged, "the brain never charged");
    }
}
