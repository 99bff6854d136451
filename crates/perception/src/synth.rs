//! Image synthesis for tests, benchmarks, sample training sets and the twin's rendered camera
//! (feature `std`): cluttered backgrounds, shaded foil balloons with specular highlights, hoop
//! outlines, discs, random blobs, IR LED-on/off pairs, and labelled sample sets.
//!
//! Everything is deterministic given the [`Rng`] seed.

use std::path::{Path, PathBuf};

use crate::frame::Frame;
use crate::lab::{self, Lab};
use crate::shape::HoopShape;

/// A small deterministic generator (SplitMix64).
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f32 {
        let u1 = self.unit().max(1e-7);
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
    }
}

/// An RGB888 image owned by the synthesiser.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// R, G, B bytes, row-major.
    pub data: Vec<u8>,
}

impl Image {
    /// A uniformly coloured image.
    pub fn new(width: usize, height: usize, rgb: [u8; 3]) -> Self {
        let mut data = Vec::with_capacity(width * height * 3);
        for _ in 0..width * height {
            data.extend_from_slice(&rgb);
        }
        Image {
            width,
            height,
            data,
        }
    }

    /// Pixel (x, y).
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width + x) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Sets pixel (x, y) if inside.
    pub fn set(&mut self, x: i64, y: i64, rgb: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.data[i..i + 3].copy_from_slice(&rgb);
        }
    }

    /// Borrowed RGB888 frame of this image.
    pub fn frame(&self) -> Frame<'_> {
        Frame::rgb888(&self.data, self.width, self.height).unwrap_or_else(|_| unreachable_frame())
    }

    /// The image as RGB565 pixels (pass to [`Frame::rgb565`]).
    pub fn to_rgb565(&self) -> Vec<u16> {
        self.data
            .chunks_exact(3)
            .map(|c| lab::rgb888_to_rgb565(c[0], c[1], c[2]))
            .collect()
    }

    /// Adds Gaussian noise of `sigma` code values per channel.
    pub fn add_noise(&mut self, rng: &mut Rng, sigma: f32) {
        for v in &mut self.data {
            *v = (f32::from(*v) + sigma * rng.normal())
                .round()
                .clamp(0.0, 255.0) as u8;
        }
    }

    /// The image shifted by (dx, dy) pixels (camera motion), edges repeated.
    pub fn shifted(&self, dx: i64, dy: i64) -> Image {
        let mut out = self.clone();
        for y in 0..self.height as i64 {
            for x in 0..self.width as i64 {
                let sx = (x - dx).clamp(0, self.width as i64 - 1) as usize;
                let sy = (y - dy).clamp(0, self.height as i64 - 1) as usize;
                out.set(x, y, self.get(sx, sy));
            }
        }
        out
    }

    /// Writes a PNG.
    pub fn save_png(&self, path: &Path) -> Result<(), image::ImageError> {
        image::save_buffer(
            path,
            &self.data,
            self.width as u32,
            self.height as u32,
            image::ExtendedColorType::Rgb8,
        )
    }

    /// Paints every pixel where `inside(x, y)` holds.
    pub fn paint(&mut self, rgb: [u8; 3], mut inside: impl FnMut(f32, f32) -> bool) {
        for y in 0..self.height {
            for x in 0..self.width {
                if inside(x as f32 + 0.5, y as f32 + 0.5) {
                    self.set(x as i64, y as i64, rgb);
                }
            }
        }
    }
}

fn unreachable_frame() -> Frame<'static> {
    // Only reached if an Image was built with inconsistent fields by hand.
    static ONE: [u8; 3] = [0; 3];
    match Frame::rgb888(&ONE, 1, 1) {
        Ok(f) => f,
        Err(_) => unreachable!("a 1x1 frame of 3 bytes is valid"),
    }
}

/// sRGB of a L\*a\*b\* colour.
pub fn rgb_of(l: f32, a: f32, b: f32) -> [u8; 3] {
    lab::lab_to_srgb(Lab { l, a, b })
}

/// A random colour for which `forbid` is false (gives up after 100 tries with grey).
pub fn random_colour(rng: &mut Rng, forbid: &dyn Fn([u8; 3]) -> bool) -> [u8; 3] {
    for _ in 0..100 {
        let c = [
            (rng.unit() * 255.0) as u8,
            (rng.unit() * 255.0) as u8,
            (rng.unit() * 255.0) as u8,
        ];
        if !forbid(c) {
            return c;
        }
    }
    [128, 128, 128]
}

/// A cluttered background: a vertical gradient plus `n` random rectangles, ellipses and
/// stripes in random colours, none of which `forbid` accepts.
pub fn clutter(
    rng: &mut Rng,
    width: usize,
    height: usize,
    n: usize,
    forbid: &dyn Fn([u8; 3]) -> bool,
) -> Image {
    let top = random_colour(rng, forbid);
    let bottom = random_colour(rng, forbid);
    let mut img = Image::new(width, height, top);
    for y in 0..height {
        let t = y as f32 / height.max(1) as f32;
        let c = [0, 1, 2].map(|k| (f32::from(top[k]) * (1.0 - t) + f32::from(bottom[k]) * t) as u8);
        let c = if forbid(c) { top } else { c };
        for x in 0..width {
            img.set(x as i64, y as i64, c);
        }
    }
    for _ in 0..n {
        let c = random_colour(rng, forbid);
        let cx = rng.range(0.0, width as f32);
        let cy = rng.range(0.0, height as f32);
        let rx = rng.range(4.0, width as f32 / 5.0);
        let ry = rng.range(4.0, height as f32 / 5.0);
        match rng.next_u64() % 3 {
            0 => img.paint(c, |x, y| (x - cx).abs() < rx && (y - cy).abs() < ry),
            1 => img.paint(c, |x, y| {
                ((x - cx) / rx).powi(2) + ((y - cy) / ry).powi(2) < 1.0
            }),
            _ => {
                let period = rng.range(3.0, 9.0);
                img.paint(c, |x, y| {
                    (x - cx).abs() < rx && (y - cy).abs() < ry && (x / period) as i64 % 2 == 0
                })
            }
        }
    }
    img
}

/// 8-bit sRGB → linear light (0..=1), the sRGB transfer curve (also the twin's renderer's).
pub fn srgb_to_lin(c: u8) -> f32 {
    let c = f32::from(c) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear light (clamped to 0..=1) → 8-bit sRGB, rounded.
pub fn lin_to_srgb(v: f32) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let c = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (c * 255.0).round() as u8
}

/// A shaded foil balloon: Lambert shading of `base` under a light from the upper left, a
/// strong Phong highlight, and `streaks` small bright, desaturated foil reflections.
pub fn draw_sphere(
    img: &mut Image,
    rng: &mut Rng,
    cx: f32,
    cy: f32,
    r: f32,
    base: [u8; 3],
    streaks: usize,
) {
    let light = {
        let (x, y, z) = (-0.5f32, -0.6f32, 0.8f32);
        let n = (x * x + y * y + z * z).sqrt();
        [x / n, y / n, z / n]
    };
    let half = {
        let h = [light[0], light[1], light[2] + 1.0];
        let n = (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
        [h[0] / n, h[1] / n, h[2] / n]
    };
    let base_lin = base.map(srgb_to_lin);
    let mut spots = Vec::new();
    for _ in 0..streaks {
        let a = rng.range(0.0, std::f32::consts::TAU);
        let d = rng.range(0.2, 0.8) * r;
        spots.push((
            cx + d * a.cos(),
            cy + d * a.sin(),
            rng.range(0.06, 0.14) * r,
            rng.range(0.02, 0.06) * r,
            rng.range(0.0, std::f32::consts::PI),
        ));
    }
    let (x0, x1) = (
        (cx - r).floor().max(0.0) as usize,
        ((cx + r).ceil() as usize).min(img.width),
    );
    let (y0, y1) = (
        (cy - r).floor().max(0.0) as usize,
        ((cy + r).ceil() as usize).min(img.height),
    );
    for y in y0..y1 {
        for x in x0..x1 {
            let (px, py) = ((x as f32 + 0.5 - cx) / r, (y as f32 + 0.5 - cy) / r);
            let d2 = px * px + py * py;
            if d2 >= 1.0 {
                continue;
            }
            let n = [px, py, (1.0 - d2).sqrt()];
            let lambert = (n[0] * light[0] + n[1] * light[1] + n[2] * light[2]).max(0.0);
            let spec = (n[0] * half[0] + n[1] * half[1] + n[2] * half[2])
                .max(0.0)
                .powf(60.0);
            let mut c = base_lin.map(|b| b * (0.3 + 0.9 * lambert) + 0.9 * spec);
            for &(sx, sy, a, b, th) in &spots {
                let (u, v) = unrotate(x as f32 + 0.5 - sx, y as f32 + 0.5 - sy, th);
                if (u / a).powi(2) + (v / b).powi(2) < 1.0 {
                    c = c.map(|v| 0.35 * v + 0.65 * 0.9);
                }
            }
            img.set(x as i64, y as i64, c.map(lin_to_srgb));
        }
    }
}

/// Whether point (x, y) lies on the outline of a hoop of the given shape, centred at
/// (cx, cy), `size` across (circle diameter, rectangle width, triangle side), rotated by
/// `angle` radians, with tape `thickness` pixels wide. Rectangles are 1.4 : 1.
#[allow(clippy::too_many_arguments)]
pub fn on_hoop(
    shape: HoopShape,
    cx: f32,
    cy: f32,
    size: f32,
    thickness: f32,
    angle: f32,
    x: f32,
    y: f32,
) -> bool {
    let (u, v) = unrotate(x - cx, y - cy, angle);
    match shape {
        HoopShape::Circle => ((u * u + v * v).sqrt() - size / 2.0).abs() <= thickness / 2.0,
        HoopShape::Rectangle => {
            let (hw, hh) = (size / 2.0, size / 2.8);
            let d = (u.abs() - hw).max(v.abs() - hh);
            d.abs() <= thickness / 2.0
        }
        HoopShape::Triangle => {
            let rad = size / 3f32.sqrt(); // circumradius
            let pts: Vec<(f32, f32)> = (0..3)
                .map(|k| {
                    let a = -std::f32::consts::FRAC_PI_2 + k as f32 * std::f32::consts::TAU / 3.0;
                    (rad * a.cos(), rad * a.sin())
                })
                .collect();
            polygon_edge_distance(&pts, u, v) <= thickness / 2.0
        }
    }
}

/// Offset (dx, dy) in the frame of a shape rotated by `angle` radians.
fn unrotate(dx: f32, dy: f32, angle: f32) -> (f32, f32) {
    let (s, c) = angle.sin_cos();
    (dx * c + dy * s, -dx * s + dy * c)
}

fn polygon_edge_distance(pts: &[(f32, f32)], x: f32, y: f32) -> f32 {
    let mut best = f32::MAX;
    for i in 0..pts.len() {
        let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
        let (ex, ey) = (b.0 - a.0, b.1 - a.1);
        let t = (((x - a.0) * ex + (y - a.1) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
        let (px, py) = (a.0 + t * ex - x, a.1 + t * ey - y);
        best = best.min((px * px + py * py).sqrt());
    }
    best
}

/// Draws a hoop outline (see [`on_hoop`]).
#[allow(clippy::too_many_arguments)]
pub fn draw_hoop(
    img: &mut Image,
    shape: HoopShape,
    cx: f32,
    cy: f32,
    size: f32,
    thickness: f32,
    angle: f32,
    rgb: [u8; 3],
) {
    img.paint(rgb, |x, y| {
        on_hoop(shape, cx, cy, size, thickness, angle, x, y)
    });
}

/// Draws a solid disc.
pub fn draw_disc(img: &mut Image, cx: f32, cy: f32, r: f32, rgb: [u8; 3]) {
    img.paint(rgb, |x, y| (x - cx).powi(2) + (y - cy).powi(2) <= r * r);
}

/// A random star-shaped blob around (cx, cy) of mean radius `r`: solid, or (with
/// `outline = Some(thickness)`) only its wobbly outline.
pub fn draw_random_blob(
    img: &mut Image,
    rng: &mut Rng,
    cx: f32,
    cy: f32,
    r: f32,
    outline: Option<f32>,
    rgb: [u8; 3],
) {
    let harmonics: Vec<(f32, f32, f32)> = (2..=5)
        .map(|k| {
            (
                k as f32,
                rng.range(0.12, 0.25),
                rng.range(0.0, std::f32::consts::TAU),
            )
        })
        .collect();
    let radius = |th: f32| {
        r * (1.0
            + harmonics
                .iter()
                .map(|&(k, a, p)| a * (k * th + p).sin())
                .sum::<f32>())
    };
    img.paint(rgb, |x, y| {
        let (dx, dy) = (x - cx, y - cy);
        let d = (dx * dx + dy * dy).sqrt();
        let rr = radius(dy.atan2(dx));
        match outline {
            None => d <= rr,
            Some(t) => (d - rr).abs() <= t / 2.0,
        }
    });
}

/// Luma `v` as a grey pixel.
pub fn grey(v: u8) -> [u8; 3] {
    [v, v, v]
}

/// An IR pair: the LED-off frame is a grey cluttered scene with an unlit hoop (tape grey
/// `unlit`); the LED-on frame shows the same scene shifted by (dx, dy) pixels (camera motion),
/// a little brighter, with the tape reflecting at `lit`. Returns (led_on, led_off).
#[allow(clippy::too_many_arguments)]
pub fn ir_pair(
    rng: &mut Rng,
    width: usize,
    height: usize,
    shape: HoopShape,
    cx: f32,
    cy: f32,
    size: f32,
    dx: i64,
    dy: i64,
) -> (Image, Image) {
    // Background: high-contrast grey clutter (edges that a plain difference would pick up).
    let mut scene = Image::new(width, height, grey(60));
    for _ in 0..40 {
        let v = rng.range(10.0, 170.0) as u8;
        let (x, y) = (rng.range(0.0, width as f32), rng.range(0.0, height as f32));
        let (rx, ry) = (rng.range(3.0, 30.0), rng.range(3.0, 30.0));
        scene.paint(grey(v), |px, py| (px - x).abs() < rx && (py - y).abs() < ry);
    }
    let mut off = scene.clone();
    draw_hoop(&mut off, shape, cx, cy, size, 4.0, 0.1, grey(110));
    let mut on = scene;
    for v in &mut on.data {
        *v = v.saturating_add(6);
    }
    draw_hoop(&mut on, shape, cx, cy, size, 4.0, 0.1, grey(250));
    let mut on = on.shifted(dx, dy);
    on.add_noise(rng, 3.0);
    off.add_noise(rng, 3.0);
    (on, off)
}

/// Colour of the synthetic red foil balloon used by sample sets, tests and benchmarks.
pub const BALLOON_RED: [u8; 3] = [200, 30, 45];

/// Whether a colour is too close to the synthetic balloon red (backgrounds avoid it).
pub fn near_balloon_red(c: [u8; 3]) -> bool {
    let l = lab::srgb_to_lab(c[0], c[1], c[2]);
    let r = lab::srgb_to_lab(BALLOON_RED[0], BALLOON_RED[1], BALLOON_RED[2]);
    // Reject reds/pinks/magentas of any lightness: hue within ±35° of the balloon's, chroma > 15.
    let hue = l.b.atan2(l.a);
    let hr = r.b.atan2(r.a);
    let dh =
        (hue - hr + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI;
    (l.a * l.a + l.b * l.b).sqrt() > 15.0 && dh.abs() < 35f32.to_radians()
}

/// One synthesised balloon scene: clutter plus a foil balloon; returns the image, the
/// balloon's centre and radius.
pub fn balloon_scene(rng: &mut Rng, width: usize, height: usize) -> (Image, (f32, f32, f32)) {
    let mut img = clutter(rng, width, height, 25, &near_balloon_red);
    let r = rng.range(18.0, 40.0);
    let cx = rng.range(r, width as f32 - r);
    let cy = rng.range(r, height as f32 - r);
    draw_sphere(&mut img, rng, cx, cy, r, BALLOON_RED, 4);
    img.add_noise(rng, 4.0);
    (img, (cx, cy, r))
}

/// Writes a labelled training set of `n` balloon scenes into `dir`: `imgNNN.png`, a mask
/// `imgNNN_mask.png` (balloon pixels pure red `[255, 0, 0]`, the rest black) for even
/// images and explicit cell lists for odd ones, and `labels.toml` (format in
/// [`crate::train`]). Returns the path of `labels.toml`.
pub fn write_sample_set(dir: &Path, n: usize, seed: u64) -> std::io::Result<PathBuf> {
    use std::fmt::Write as _;
    std::fs::create_dir_all(dir)?;
    let mut rng = Rng::new(seed);
    let (w, h) = (240usize, 160usize);
    let grid = crate::balloon::GridSpec::NICLA;
    let mut labels = String::from(
        "# Synthesised balloon sample set (mochi-perception synth::write_sample_set).\n\
         cols = 21\nrows = 14\nholdout_every = 4\n\n[families.red]\nmask_color = [255, 0, 0]\n",
    );
    for i in 0..n {
        let (img, (cx, cy, r)) = balloon_scene(&mut rng, w, h);
        let file = format!("img{i:03}.png");
        img.save_png(&dir.join(&file))
            .map_err(std::io::Error::other)?;
        let _ = write!(labels, "\n[[image]]\nfile = \"{file}\"\n");
        if i % 2 == 0 {
            let mut mask = Image::new(w, h, [0, 0, 0]);
            mask.paint([255, 0, 0], |x, y| {
                (x - cx).powi(2) + (y - cy).powi(2) < r * r
            });
            let mfile = format!("img{i:03}_mask.png");
            mask.save_png(&dir.join(&mfile))
                .map_err(std::io::Error::other)?;
            let _ = writeln!(labels, "mask = \"{mfile}\"");
        } else {
            // Cells whose centre lies well inside the balloon.
            // Cells near the rim are ambiguous: listed under the reserved name "ignore".
            let (mut cells, mut ignore) = (Vec::new(), Vec::new());
            for row in 0..grid.rows {
                for col in 0..grid.cols {
                    let (x, y) = grid.cell_centre(f32::from(row), f32::from(col));
                    let d = ((x - cx).powi(2) + (y - cy).powi(2)).sqrt();
                    if d < 0.8 * r {
                        cells.push(format!("[{row}, {col}]"));
                    } else if d < r + 8.0 {
                        ignore.push(format!("[{row}, {col}]"));
                    }
                }
            }
            let _ = writeln!(labels, "cells.red = [{}]", cells.join(", "));
            let _ = writeln!(labels, "cells.ignore = [{}]", ignore.join(", "));
        }
    }
    let path = dir.join("labels.toml");
    std::fs::write(&path, labels)?;
    Ok(path)
}
