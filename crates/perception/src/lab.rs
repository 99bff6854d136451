//! sRGB → CIE L\*a\*b\* (D65): the exact floating-point conversion and the fast fixed-point and
//! table paths the detectors use per pixel.
//!
//! Fast paths: the RGB565 table and the integer RGB888 path give values in units of 1/8
//! (`L*8`, `a*8`, `b*8`); the f32 row path ([`srgb_row_to_lab`]) gives floats. The tests check
//! all of them against [`srgb_to_lab`]: every one of the 65536 RGB565 colours (worst 0.11 ΔE)
//! and 230 000 colours of the RGB888 cube (integer path worst 0.31 ΔE, f32 row path 0.01 ΔE)
//! lie within 1 ΔE (CIE76) of the exact value.

mod tables {
    include!(concat!(env!("OUT_DIR"), "/tables.rs"));
}

static RGB565_LAB: &[u8; 65536 * 4] = include_bytes!(concat!(env!("OUT_DIR"), "/rgb565_lab.bin"));

/// A colour in CIE L\*a\*b\* (D65 white).
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Lab {
    /// Lightness L\*, 0 (black) to 100 (white).
    pub l: f32,
    /// Green (−) to red (+) axis a\*.
    pub a: f32,
    /// Blue (−) to yellow (+) axis b\*.
    pub b: f32,
}

impl Lab {
    /// CIE76 colour difference ΔE (Euclidean distance in L\*a\*b\*).
    pub fn delta_e(self, other: Lab) -> f32 {
        let (dl, da, db) = (self.l - other.l, self.a - other.a, self.b - other.b);
        libm::sqrtf(dl * dl + da * da + db * db)
    }
}

const SRGB_TO_XYZ: [[f32; 3]; 3] = [
    [0.412_456_4, 0.357_576_1, 0.180_437_5],
    [0.212_672_9, 0.715_152_2, 0.072_175_0],
    [0.019_333_9, 0.119_192, 0.950_304_1],
];
const WHITE_D65: [f32; 3] = [0.95047, 1.0, 1.08883];

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        libm::powf((c + 0.055) / 1.055, 2.4)
    }
}

fn lab_f(t: f32) -> f32 {
    const E: f32 = 216.0 / 24389.0; // (6/29)^3
    if t > E {
        libm::cbrtf(t)
    } else {
        t * (841.0 / 108.0) + 4.0 / 29.0
    }
}

/// Exact sRGB (8 bits per channel) → L\*a\*b\*, in `f32` (the reference the fast paths are
/// tested against).
pub fn srgb_to_lab(r: u8, g: u8, b: u8) -> Lab {
    let lin = [
        srgb_to_linear(f32::from(r) / 255.0),
        srgb_to_linear(f32::from(g) / 255.0),
        srgb_to_linear(f32::from(b) / 255.0),
    ];
    let mut f = [0.0f32; 3];
    for (i, fi) in f.iter_mut().enumerate() {
        let m = SRGB_TO_XYZ[i];
        *fi = lab_f((m[0] * lin[0] + m[1] * lin[1] + m[2] * lin[2]) / WHITE_D65[i]);
    }
    Lab {
        l: 116.0 * f[1] - 16.0,
        a: 500.0 * (f[0] - f[1]),
        b: 200.0 * (f[1] - f[2]),
    }
}

/// Inverse of [`srgb_to_lab`] (clamped to the sRGB gamut); used to synthesise test colours.
pub fn lab_to_srgb(lab: Lab) -> [u8; 3] {
    let fy = (lab.l + 16.0) / 116.0;
    let fx = fy + lab.a / 500.0;
    let fz = fy - lab.b / 200.0;
    let finv = |f: f32| {
        if f > 6.0 / 29.0 {
            f * f * f
        } else {
            3.0 * (36.0 / 841.0) * (f - 4.0 / 29.0)
        }
    };
    let xyz = [
        finv(fx) * WHITE_D65[0],
        finv(fy) * WHITE_D65[1],
        finv(fz) * WHITE_D65[2],
    ];
    const INV: [[f32; 3]; 3] = [
        [3.240_454_2, -1.537_138_5, -0.498_531_4],
        [-0.969_266, 1.876_010_8, 0.041_556],
        [0.055_643_4, -0.204_025_9, 1.057_225_2],
    ];
    let mut out = [0u8; 3];
    for (i, o) in out.iter_mut().enumerate() {
        let lin = INV[i][0] * xyz[0] + INV[i][1] * xyz[1] + INV[i][2] * xyz[2];
        let lin = lin.clamp(0.0, 1.0);
        let c = if lin <= 0.003_130_8 {
            12.92 * lin
        } else {
            1.055 * libm::powf(lin, 1.0 / 2.4) - 0.055
        };
        *o = libm::roundf(c * 255.0).clamp(0.0, 255.0) as u8;
    }
    out
}

/// Expands an RGB565 pixel (R in bits 15..11, G in 10..5, B in 4..0) to 8-bit sRGB.
#[inline]
pub fn rgb565_to_rgb888(px: u16) -> [u8; 3] {
    let r5 = (px >> 11) & 31;
    let g6 = (px >> 5) & 63;
    let b5 = px & 31;
    [
        ((r5 << 3) | (r5 >> 2)) as u8,
        ((g6 << 2) | (g6 >> 4)) as u8,
        ((b5 << 3) | (b5 >> 2)) as u8,
    ]
}

/// Packs 8-bit sRGB into RGB565 (truncating the low bits).
#[inline]
pub fn rgb888_to_rgb565(r: u8, g: u8, b: u8) -> u16 {
    (u16::from(r >> 3) << 11) | (u16::from(g >> 2) << 5) | u16::from(b >> 3)
}

/// Packed L\*a\*b\* of an RGB565 pixel from the precomputed table: `L*8` in bits 0..10,
/// `a*8 + 1024` in bits 10..21, `b*8 + 1024` in bits 21..32. Use [`unpack`] to split it.
#[inline]
pub fn rgb565_lab_packed(px: u16) -> u32 {
    let i = usize::from(px) * 4;
    u32::from_le_bytes([
        RGB565_LAB[i],
        RGB565_LAB[i + 1],
        RGB565_LAB[i + 2],
        RGB565_LAB[i + 3],
    ])
}

/// Splits a packed table value into `(L*8, a*8 + 1024, b*8 + 1024)`.
#[inline]
pub fn unpack(p: u32) -> (u32, u32, u32) {
    (p & 0x3FF, (p >> 10) & 0x7FF, p >> 21)
}

/// L\*a\*b\* of an RGB565 pixel via the table, in units of 1/8: `(L*8, a*8, b*8)`.
#[inline]
pub fn rgb565_to_lab8(px: u16) -> (i32, i32, i32) {
    let (l, a, b) = unpack(rgb565_lab_packed(px));
    (l as i32, a as i32 - 1024, b as i32 - 1024)
}

/// f(t) by nearest sample of the fine table (t Q16, 4 steps per sample).
#[inline]
fn f_fine(t: i32) -> i32 {
    let i = ((t.max(0) as usize) + 2) >> 2;
    i32::from(tables::LAB_F_FINE_Q16[i.min(16384)])
}

/// Fast fixed-point sRGB (8 bits per channel) → L\*a\*b\* in units of 1/8:
/// `(L*8, a*8, b*8)`. Integer arithmetic and two tables only (sRGB → linear, 256 entries;
/// CIE f(t), 16385 entries of `u16`), no floating point.
#[inline]
pub fn srgb_to_lab8(r: u8, g: u8, b: u8) -> (i32, i32, i32) {
    let lin = [
        u32::from(tables::SRGB_TO_LINEAR_Q16[usize::from(r)]),
        u32::from(tables::SRGB_TO_LINEAR_Q16[usize::from(g)]),
        u32::from(tables::SRGB_TO_LINEAR_Q16[usize::from(b)]),
    ];
    let m = &tables::XYZN_Q15;
    // Coefficients are < 2^15 and sum to about 2^15 per row: the sum stays below 2^32.
    let t = |row: &[u32; 3]| {
        ((row[0] * lin[0] + row[1] * lin[1] + row[2] * lin[2] + 16384) >> 15) as i32
    };
    let fx = f_fine(t(&m[0]));
    let fy = f_fine(t(&m[1]));
    let fz = f_fine(t(&m[2]));
    let l8 = ((928 * fy + 32768) >> 16) - 128;
    let a8 = (4000 * (fx - fy) + 32768) >> 16;
    let b8 = (1600 * (fy - fz) + 32768) >> 16;
    (l8, a8, b8)
}

#[inline]
fn cbrt_fast(t: f32) -> f32 {
    // Division-free: a bit-level guess of t^(-1/3), three Newton steps z ← z(4 − t·z³)/3
    // (relative error below 1e-6 on the range used, t in (0.0088, 1.1)), then t·z².
    let mut z = f32::from_bits(0x548C_39CB - t.to_bits() / 3);
    for _ in 0..3 {
        z = z * (4.0 - t * z * z * z) * (1.0 / 3.0);
    }
    t * z * z
}

/// Row path for RGB888: converts `rgb` (3 bytes per pixel) to per-pixel L\*, a\*, b\* in
/// `l`, `a`, `b` (f32, as many pixels as all four slices hold). Written as two plain loops
/// over arrays (table gather + matrix, then the branch-free cube root) so the compiler can
/// vectorise the second; no `libm` calls. Tested within 1 ΔE of [`srgb_to_lab`].
pub fn srgb_row_to_lab(rgb: &[u8], l: &mut [f32], a: &mut [f32], b: &mut [f32]) {
    let n = (rgb.len() / 3).min(l.len()).min(a.len()).min(b.len());
    let (l, a, b) = (&mut l[..n], &mut a[..n], &mut b[..n]);
    let lin = &tables::SRGB_TO_LINEAR_F32;
    let m = [
        [
            SRGB_TO_XYZ[0][0] / WHITE_D65[0],
            SRGB_TO_XYZ[0][1] / WHITE_D65[0],
            SRGB_TO_XYZ[0][2] / WHITE_D65[0],
        ],
        SRGB_TO_XYZ[1],
        [
            SRGB_TO_XYZ[2][0] / WHITE_D65[2],
            SRGB_TO_XYZ[2][1] / WHITE_D65[2],
            SRGB_TO_XYZ[2][2] / WHITE_D65[2],
        ],
    ];
    for (((c, x), y), z) in rgb
        .chunks_exact(3)
        .zip(l.iter_mut())
        .zip(a.iter_mut())
        .zip(b.iter_mut())
    {
        let (r, g, bl) = (
            lin[usize::from(c[0])],
            lin[usize::from(c[1])],
            lin[usize::from(c[2])],
        );
        *x = m[0][0] * r + m[0][1] * g + m[0][2] * bl;
        *y = m[1][0] * r + m[1][1] * g + m[1][2] * bl;
        *z = m[2][0] * r + m[2][1] * g + m[2][2] * bl;
    }
    const E: f32 = 216.0 / 24389.0;
    let f = |t: f32| {
        let c = cbrt_fast(t.max(1e-12));
        let s = t * (841.0 / 108.0) + 4.0 / 29.0;
        if t > E { c } else { s }
    };
    for ((x, y), z) in l.iter_mut().zip(a.iter_mut()).zip(b.iter_mut()) {
        let (fx, fy, fz) = (f(*x), f(*y), f(*z));
        *x = 116.0 * fy - 16.0;
        *y = 500.0 * (fx - fy);
        *z = 200.0 * (fy - fz);
    }
}

/// Converts a `(L*8, a*8, b*8)` triple to [`Lab`].
#[inline]
pub fn lab8_to_lab(v: (i32, i32, i32)) -> Lab {
    Lab {
        l: v.0 as f32 / 8.0,
        a: v.1 as f32 / 8.0,
        b: v.2 as f32 / 8.0,
    }
}

/// 8-bit luma (Rec. 601 weights) of an sRGB pixel, used by the IR path.
#[inline]
pub fn luma(r: u8, g: u8, b: u8) -> u8 {
    ((77 * u32::from(r) + 150 * u32::from(g) + 29 * u32::from(b) + 128) >> 8) as u8
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn white_black_and_primaries_match_published_values() {
        let w = srgb_to_lab(255, 255, 255);
        assert!((w.l - 100.0).abs() < 0.01 && w.a.abs() < 0.01 && w.b.abs() < 0.01);
        let k = srgb_to_lab(0, 0, 0);
        assert!(k.l.abs() < 0.01);
        // sRGB red: L 53.24, a 80.09, b 67.20 (D65).
        let r = srgb_to_lab(255, 0, 0);
        assert!(
            (r.l - 53.24).abs() < 0.05 && (r.a - 80.09).abs() < 0.1 && (r.b - 67.20).abs() < 0.1
        );
    }

    #[test]
    fn rgb565_table_within_one_delta_e_of_exact_for_every_colour() {
        let mut worst = 0.0f32;
        for px in 0..=u16::MAX {
            let [r, g, b] = rgb565_to_rgb888(px);
            let exact = srgb_to_lab(r, g, b);
            let fast = lab8_to_lab(rgb565_to_lab8(px));
            worst = worst.max(exact.delta_e(fast));
        }
        eprintln!("worst ΔE {worst}");
        assert!(worst < 1.0, "worst ΔE {worst}");
    }

    #[test]
    fn fixed_point_path_within_one_delta_e_over_the_rgb_cube() {
        let mut worst = 0.0f32;
        let mut n = 0;
        for r in (0..=255u16).step_by(5) {
            for g in (0..=255u16).step_by(5) {
                for b in (0..=255u16).step_by(3) {
                    let (r, g, b) = (r as u8, g as u8, b as u8);
                    let exact = srgb_to_lab(r, g, b);
                    let fast = lab8_to_lab(srgb_to_lab8(r, g, b));
                    worst = worst.max(exact.delta_e(fast));
                    n += 1;
                }
            }
        }
        // Every darkest and grey code value too (where the curves bend).
        for c in 0..=255u8 {
            for (r, g, b) in [(c, c, c), (c, 0, 0), (0, c, 0), (0, 0, c), (c, 1, 2)] {
                let d = srgb_to_lab(r, g, b).delta_e(lab8_to_lab(srgb_to_lab8(r, g, b)));
                worst = worst.max(d);
                n += 1;
            }
        }
        assert!(n > 100_000);
        eprintln!("worst ΔE {worst}");
        assert!(worst < 1.0, "worst ΔE {worst}");
    }

    #[test]
    fn f32_row_path_within_one_delta_e_over_the_rgb_cube() {
        let mut rgb = Vec::new();
        for r in (0..=255u16).step_by(5) {
            for g in (0..=255u16).step_by(5) {
                for b in (0..=255u16).step_by(3) {
                    rgb.extend_from_slice(&[r as u8, g as u8, b as u8]);
                }
            }
        }
        for c in 0..=255u8 {
            rgb.extend_from_slice(&[c, c, c, c, 0, 0, 0, c, 0, 0, 0, c, c, 1, 2]);
        }
        let n = rgb.len() / 3;
        let (mut l, mut a, mut b) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        srgb_row_to_lab(&rgb, &mut l, &mut a, &mut b);
        let mut worst = 0.0f32;
        for (i, c) in rgb.chunks_exact(3).enumerate() {
            let fast = Lab {
                l: l[i],
                a: a[i],
                b: b[i],
            };
            worst = worst.max(srgb_to_lab(c[0], c[1], c[2]).delta_e(fast));
        }
        eprintln!("worst ΔE {worst}");
        assert!(n > 100_000);
        assert!(worst < 1.0, "worst ΔE {worst}");
    }

    #[test]
    fn lab_to_srgb_round_trips() {
        for &(r, g, b) in &[
            (200u8, 30u8, 40u8),
            (10, 200, 90),
            (250, 220, 30),
            (90, 90, 90),
        ] {
            assert_eq!(lab_to_srgb(srgb_to_lab(r, g, b)), [r, g, b]);
        }
    }
}
