//! Generates the colour-conversion tables of mochi-perception at build time (f64 reference
//! maths, quantised): sRGB → linear tables (Q16 and f32), a 16385-entry CIE f(t) table, and a
//! 65536-entry RGB565 → packed L*a*b* table. The tests check every table against the crate's
//! own exact conversion.
use std::io::Write;
use std::path::PathBuf;

fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn lab_f(t: f64) -> f64 {
    let e = (6.0f64 / 29.0).powi(3);
    if t > e {
        t.cbrt()
    } else {
        t / (3.0 * (6.0f64 / 29.0).powi(2)) + 4.0 / 29.0
    }
}

const M: [[f64; 3]; 3] = [
    [0.4124564, 0.3575761, 0.1804375],
    [0.2126729, 0.7151522, 0.0721750],
    [0.0193339, 0.1191920, 0.9503041],
];
const WHITE: [f64; 3] = [0.95047, 1.0, 1.08883];

#[allow(clippy::needless_range_loop)]
fn lab(r: u8, g: u8, b: u8) -> [f64; 3] {
    let lin = [
        srgb_to_linear(f64::from(r) / 255.0),
        srgb_to_linear(f64::from(g) / 255.0),
        srgb_to_linear(f64::from(b) / 255.0),
    ];
    let mut f = [0.0; 3];
    for i in 0..3 {
        let v = M[i][0] * lin[0] + M[i][1] * lin[1] + M[i][2] * lin[2];
        f[i] = lab_f(v / WHITE[i]);
    }
    [
        116.0 * f[1] - 16.0,
        500.0 * (f[0] - f[1]),
        200.0 * (f[1] - f[2]),
    ]
}

#[allow(clippy::needless_range_loop)]
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR set by cargo"));

    // RGB565 -> packed Lab: L*8 in bits 0..10, a*8+1024 in bits 10..21, b*8+1024 in 21..32.
    let mut bytes = Vec::with_capacity(65536 * 4);
    for px in 0u32..65536 {
        let r5 = (px >> 11) & 31;
        let g6 = (px >> 5) & 63;
        let b5 = px & 31;
        let r = ((r5 << 3) | (r5 >> 2)) as u8;
        let g = ((g6 << 2) | (g6 >> 4)) as u8;
        let b = ((b5 << 3) | (b5 >> 2)) as u8;
        let [l, a, bb] = lab(r, g, b);
        let l8 = (l * 8.0).round().clamp(0.0, 1023.0) as u32;
        let a8 = (a * 8.0 + 1024.0).round().clamp(0.0, 2047.0) as u32;
        let b8 = (bb * 8.0 + 1024.0).round().clamp(0.0, 2047.0) as u32;
        let packed = l8 | (a8 << 10) | (b8 << 21);
        bytes.extend_from_slice(&packed.to_le_bytes());
    }
    std::fs::write(out.join("rgb565_lab.bin"), &bytes).expect("write rgb565 table");

    // Rust source for the small fixed-point tables.
    let mut src = Vec::new();
    writeln!(
        src,
        "/// sRGB 8-bit code value -> linear light, Q16 (65535 = 1.0)."
    )
    .ok();
    write!(src, "pub(crate) const SRGB_TO_LINEAR_Q16: [u16; 256] = [").ok();
    for c in 0..256u32 {
        let v = (srgb_to_linear(f64::from(c) / 255.0) * 65535.0).round() as u32;
        write!(src, "{v},").ok();
    }
    writeln!(src, "];").ok();
    writeln!(
        src,
        "/// CIE f(t) sampled at t = i/16384 for i in 0..=16384, Q16 saturated at 65535."
    )
    .ok();
    write!(src, "pub(crate) static LAB_F_FINE_Q16: [u16; 16385] = [").ok();
    for i in 0..16385u32 {
        let v = (lab_f(f64::from(i) / 16384.0) * 65536.0)
            .round()
            .min(65535.0) as u32;
        write!(src, "{v},").ok();
    }
    writeln!(src, "];").ok();
    writeln!(
        src,
        "/// sRGB->XYZ matrix rows divided by the D65 white point, Q15."
    )
    .ok();
    write!(src, "pub(crate) const XYZN_Q15: [[u32; 3]; 3] = [").ok();
    for i in 0..3 {
        write!(src, "[").ok();
        for j in 0..3 {
            let v = (M[i][j] / WHITE[i] * 32768.0).round() as u32;
            write!(src, "{v},").ok();
        }
        write!(src, "],").ok();
    }
    writeln!(src, "];").ok();
    writeln!(src, "/// sRGB 8-bit code value -> linear light, f32.").ok();
    write!(src, "pub(crate) static SRGB_TO_LINEAR_F32: [f32; 256] = [").ok();
    for c in 0..256u32 {
        let v = srgb_to_linear(f64::from(c) / 255.0) as f32;
        write!(src, "{v:?},").ok();
    }
    writeln!(src, "];").ok();
    std::fs::write(out.join("tables.rs"), src).expect("write tables.rs");
}
