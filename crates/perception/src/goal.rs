//! Goal-hoop detector: a colour path (L\*a\*b\* box threshold) and an IR path (LED-on minus
//! LED-off luminance), both followed by run-length connected components (8-connected pixels)
//! and the hoop [shape filter](crate::shape). Fixed-size buffers, no allocation.

use mochi_proto::{Detection, DetectionKind};

use crate::balloon::DetectError;
use crate::frame::{Frame, Pixels};
use crate::lab;
use crate::shape::{self, HoopShape, ShapeGrid, ShapeMetrics, ShapeParams, ShapeVerdict};

/// Widest frame the goal detector accepts.
pub const MAX_WIDTH: usize = 640;
/// Most foreground runs per frame (a run is a horizontal stretch of mask pixels).
pub const MAX_RUNS: usize = 4096;
/// Largest motion tolerance (pixels) of the IR path.
pub const MAX_MOTION_TOLERANCE: u8 = 4;
/// How many of the largest blobs the shape filter examines per frame.
pub const MAX_CANDIDATES: usize = 8;

/// An axis-aligned box in L\*a\*b\*, as OpenMV's `(Lmin, Lmax, Amin, Amax, Bmin, Bmax)`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LabBox {
    /// L\* range.
    pub l: [f32; 2],
    /// a\* range.
    pub a: [f32; 2],
    /// b\* range.
    pub b: [f32; 2],
}

impl LabBox {
    /// The original's `TARGET_YELLOW = (25, 88, −42, −17, 30, 56)`.
    pub const YELLOW: LabBox = LabBox {
        l: [25.0, 88.0],
        a: [-42.0, -17.0],
        b: [30.0, 56.0],
    };
    /// The original's `TARGET_ORANGE = (16, 80, 36, 56, 10, 12)`.
    pub const ORANGE: LabBox = LabBox {
        l: [16.0, 80.0],
        a: [36.0, 56.0],
        b: [10.0, 12.0],
    };

    /// Whether a colour lies in the box.
    pub fn contains(&self, c: lab::Lab) -> bool {
        c.l >= self.l[0]
            && c.l <= self.l[1]
            && c.a >= self.a[0]
            && c.a <= self.a[1]
            && c.b >= self.b[0]
            && c.b <= self.b[1]
    }

    /// The box in the detectors' integer units (L\*·8, a\*·8 + 1024, b\*·8 + 1024).
    fn to_units(self) -> [[i32; 2]; 3] {
        let u = |v: f32, off: f32| libm::roundf(v * 8.0 + off) as i32;
        [
            [u(self.l[0], 0.0), u(self.l[1], 0.0)],
            [u(self.a[0], 1024.0), u(self.a[1], 1024.0)],
            [u(self.b[0], 1024.0), u(self.b[1], 1024.0)],
        ]
    }
}

/// Which goal colour the blimp is looking for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum GoalColour {
    /// Yellow hoops (`0x80` from the blimp in the original protocol).
    Yellow,
    /// Orange hoops (`0x81`).
    Orange,
}

impl GoalColour {
    /// The detection kind reported for this colour.
    pub fn kind(self) -> DetectionKind {
        match self {
            GoalColour::Yellow => DetectionKind::GoalYellow,
            GoalColour::Orange => DetectionKind::GoalOrange,
        }
    }
}

/// Goal detector settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GoalParams {
    /// Colour box of yellow hoops.
    pub yellow: LabBox,
    /// Colour box of orange hoops.
    pub orange: LabBox,
    /// Shape and size filter.
    pub shape: ShapeParams,
    /// IR path: a pixel is a reflection when its LED-on luma exceeds the LED-off luma by at
    /// least this (0..255).
    pub ir_threshold: u8,
    /// IR path: radius in pixels of the neighbourhood the LED-off frame is maxed over before
    /// subtracting, so camera motion of up to this many pixels between the two frames does
    /// not leave edge artefacts (0 = plain per-pixel difference).
    pub motion_tolerance: u8,
}

impl Default for GoalParams {
    fn default() -> Self {
        GoalParams {
            yellow: LabBox::YELLOW,
            orange: LabBox::ORANGE,
            shape: ShapeParams::default(),
            ir_threshold: 50,
            motion_tolerance: 2,
        }
    }
}

/// One connected blob of the mask.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Blob {
    /// Left edge (inclusive), pixels.
    pub x0: u16,
    /// Top edge (inclusive).
    pub y0: u16,
    /// Right edge (inclusive).
    pub x1: u16,
    /// Bottom edge (inclusive).
    pub y1: u16,
    /// Pixel count.
    pub area: u32,
}

impl Blob {
    /// Bounding-box width.
    pub fn width(&self) -> u16 {
        self.x1 - self.x0 + 1
    }
    /// Bounding-box height.
    pub fn height(&self) -> u16 {
        self.y1 - self.y0 + 1
    }
}

/// Result of one goal frame.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct GoalOutput {
    /// c_g (centre of the bounding box), the box size (n_g is its larger side), and
    /// confidence; kind `None` when no blob passed.
    pub detection: Detection,
    /// The accepted blob and its shape.
    pub hoop: Option<(Blob, HoopShape, ShapeMetrics)>,
    /// Connected blobs in the mask.
    pub blobs: u32,
    /// Blobs the shape filter examined and rejected.
    pub rejected: u8,
    /// The largest rejected blob, why, and its measurements (for tuning).
    pub largest_rejected: Option<(Blob, ShapeVerdict, ShapeMetrics)>,
}

#[derive(Clone, Copy, Debug, Default)]
struct Run {
    y: u16,
    x0: u16,
    /// Exclusive.
    x1: u16,
}

/// The goal detector. About 105 KB of fixed buffers; keep one per camera (in a `static` cell
/// on the MCU, boxed on the host).
#[derive(Clone, Debug)]
pub struct GoalDetector {
    params: GoalParams,
    /// RGB565 → in-box bit, per colour (65536 bits each).
    table: [[u8; 8192]; 2],
    units: [[[i32; 2]; 3]; 2],
    runs: [Run; MAX_RUNS],
    parent: [u16; MAX_RUNS],
    blobs: [Blob; MAX_RUNS],
    nruns: usize,
    line: [u8; MAX_WIDTH],
    line2: [u8; MAX_WIDTH],
    tmp: [u8; MAX_WIDTH],
    vmax: [u8; MAX_WIDTH],
    ring: [[u8; MAX_WIDTH]; 2 * MAX_MOTION_TOLERANCE as usize + 1],
}

impl GoalDetector {
    /// A detector with the given settings (builds the RGB565 colour tables: ~65k look-ups).
    pub fn new(params: GoalParams) -> Self {
        let units = [params.yellow.to_units(), params.orange.to_units()];
        let mut table = [[0u8; 8192]; 2];
        for px in 0..=u16::MAX {
            let (l, a, b) = lab::unpack(lab::rgb565_lab_packed(px));
            for (t, u) in table.iter_mut().zip(&units) {
                if in_units(u, l as i32, a as i32, b as i32) {
                    t[usize::from(px >> 3)] |= 1 << (px & 7);
                }
            }
        }
        GoalDetector {
            params,
            table,
            units,
            runs: [Run::default(); MAX_RUNS],
            parent: [0; MAX_RUNS],
            blobs: [Blob::default(); MAX_RUNS],
            nruns: 0,
            line: [0; MAX_WIDTH],
            line2: [0; MAX_WIDTH],
            tmp: [0; MAX_WIDTH],
            vmax: [0; MAX_WIDTH],
            ring: [[0; MAX_WIDTH]; 2 * MAX_MOTION_TOLERANCE as usize + 1],
        }
    }

    /// The settings in use.
    pub fn params(&self) -> &GoalParams {
        &self.params
    }

    /// Colour path: threshold `frame` with the colour's L\*a\*b\* box, label blobs, and return
    /// the largest blob that passes the size and shape filters.
    pub fn detect_colour(
        &mut self,
        frame: &Frame<'_>,
        colour: GoalColour,
    ) -> Result<GoalOutput, DetectError> {
        let (w, h) = (frame.width(), frame.height());
        if w > MAX_WIDTH {
            return Err(DetectError::FrameTooWide);
        }
        let ci = match colour {
            GoalColour::Yellow => 0,
            GoalColour::Orange => 1,
        };
        self.nruns = 0;
        let stride = frame.stride();
        for y in 0..h {
            match frame.pixels() {
                Pixels::Rgb565(d) => {
                    let row = d.get(y * stride..y * stride + w).unwrap_or(&[]);
                    let t = &self.table[ci];
                    for (o, &p) in self.line.iter_mut().zip(row) {
                        *o = (t[usize::from(p >> 3)] >> (p & 7)) & 1;
                    }
                }
                Pixels::Rgb888(d) => {
                    let row = d.get(y * stride * 3..(y * stride + w) * 3).unwrap_or(&[]);
                    let u = &self.units[ci];
                    for (o, c) in self.line.iter_mut().zip(row.chunks_exact(3)) {
                        let (l, a, b) = lab::srgb_to_lab8(c[0], c[1], c[2]);
                        *o = u8::from(in_units(u, l, a + 1024, b + 1024));
                    }
                }
            }
            self.encode_row(y, w)?;
        }
        Ok(self.finish(colour))
    }

    /// IR path: `led_on` and `led_off` are taken in quick succession with the IR LED on and
    /// off. A pixel is a reflection when luma(on) − max luma(off) over a
    /// (2·motion_tolerance+1)² neighbourhood ≥ `ir_threshold`; the largest blob passing the
    /// size and shape filters is the closest hoop. `colour` only names the reported kind.
    pub fn detect_ir(
        &mut self,
        led_on: &Frame<'_>,
        led_off: &Frame<'_>,
        colour: GoalColour,
    ) -> Result<GoalOutput, DetectError> {
        let (w, h) = (led_on.width(), led_on.height());
        if (w, h) != (led_off.width(), led_off.height()) {
            return Err(DetectError::FrameSizeMismatch);
        }
        if w > MAX_WIDTH {
            return Err(DetectError::FrameTooWide);
        }
        let r = usize::from(self.params.motion_tolerance.min(MAX_MOTION_TOLERANCE));
        let nring = 2 * r + 1;
        let thr = self.params.ir_threshold;
        self.nruns = 0;
        let mut ready = 0usize; // LED-off rows [0, ready) are in the ring, horizontally maxed
        for y in 0..h {
            let need = (y + r + 1).min(h);
            while ready < need {
                let slot = &mut self.ring[ready % nring][..w];
                led_off.luma_row(ready, slot);
                for _ in 0..r {
                    max3(slot, &mut self.tmp[..w]);
                    slot.copy_from_slice(&self.tmp[..w]);
                }
                ready += 1;
            }
            let y_lo = y.saturating_sub(r);
            let y_hi = (y + r + 1).min(h);
            let vm = &mut self.vmax[..w];
            vm.copy_from_slice(&self.ring[y_lo % nring][..w]);
            for k in y_lo + 1..y_hi {
                for (v, &o) in vm.iter_mut().zip(&self.ring[k % nring][..w]) {
                    *v = (*v).max(o);
                }
            }
            led_on.luma_row(y, &mut self.line2[..w]);
            for ((o, &a), &m) in self.line[..w]
                .iter_mut()
                .zip(&self.line2[..w])
                .zip(vm.iter())
            {
                *o = u8::from(a.saturating_sub(m) >= thr);
            }
            self.encode_row(y, w)?;
        }
        Ok(self.finish(colour))
    }

    /// Appends the runs of `self.line[..w]` for row `y` and unites them with overlapping
    /// runs of the previous row (8-connectivity).
    fn encode_row(&mut self, y: usize, w: usize) -> Result<(), DetectError> {
        // Previous row's runs are the tail with y - 1.
        let mut prev = self.nruns;
        while prev > 0 && usize::from(self.runs[prev - 1].y) + 1 == y {
            prev -= 1;
        }
        let prev_end = self.nruns;
        let mut j = prev;
        let mut x = 0;
        while x < w {
            if self.line[x] == 0 {
                x += 1;
                continue;
            }
            let x0 = x;
            while x < w && self.line[x] != 0 {
                x += 1;
            }
            if self.nruns >= MAX_RUNS {
                return Err(DetectError::TooManyRuns);
            }
            let id = self.nruns;
            self.runs[id] = Run {
                y: y as u16,
                x0: x0 as u16,
                x1: x as u16,
            };
            self.parent[id] = id as u16;
            self.nruns += 1;
            // 8-connected: previous run [p0, p1) touches [x0, x) when p0 <= x and x0 <= p1.
            while j < prev_end && usize::from(self.runs[j].x1) < x0 {
                j += 1;
            }
            let mut k = j;
            while k < prev_end && usize::from(self.runs[k].x0) <= x {
                self.union(k, id);
                k += 1;
            }
        }
        Ok(())
    }

    fn find(&mut self, mut i: usize) -> usize {
        while usize::from(self.parent[i]) != i {
            let p = usize::from(self.parent[i]);
            self.parent[i] = self.parent[p];
            i = p;
        }
        i
    }

    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra < rb {
            self.parent[rb] = ra as u16;
        } else if rb < ra {
            self.parent[ra] = rb as u16;
        }
    }

    /// Aggregates blobs, examines the largest through the shape filter.
    fn finish(&mut self, colour: GoalColour) -> GoalOutput {
        let n = self.nruns;
        let mut nblobs = 0u32;
        for i in 0..n {
            let r = self.find(i);
            self.parent[i] = r as u16; // fully compressed: parent is the root
            let run = self.runs[i];
            let len = u32::from(run.x1 - run.x0);
            if r == i {
                nblobs += 1;
                self.blobs[i] = Blob {
                    x0: run.x0,
                    y0: run.y,
                    x1: run.x1 - 1,
                    y1: run.y,
                    area: len,
                };
            } else {
                let b = &mut self.blobs[r];
                b.x0 = b.x0.min(run.x0);
                b.x1 = b.x1.max(run.x1 - 1);
                b.y1 = b.y1.max(run.y);
                b.area += len;
            }
        }
        // The largest roots passing the size filter, by area.
        let sp = self.params.shape;
        let mut cand = [(0u32, 0usize); MAX_CANDIDATES];
        let mut nc = 0;
        for i in 0..n {
            if usize::from(self.parent[i]) != i {
                continue;
            }
            let b = self.blobs[i];
            if b.area < sp.min_area || b.width().min(b.height()) < sp.min_side {
                continue;
            }
            if nc < MAX_CANDIDATES {
                cand[nc] = (b.area, i);
                nc += 1;
            } else if let Some(slot) = cand.iter_mut().min_by_key(|c| c.0)
                && b.area > slot.0
            {
                *slot = (b.area, i);
            }
        }
        let cand = &mut cand[..nc];
        cand.sort_unstable_by_key(|c| core::cmp::Reverse(c.0));
        let mut out = GoalOutput {
            blobs: nblobs,
            ..GoalOutput::default()
        };
        for &(_, root) in cand.iter() {
            let b = self.blobs[root];
            let grid = self.rasterise(root, &b);
            let (verdict, metrics) = shape::classify(&grid, &sp);
            if let ShapeVerdict::Hoop(s) = verdict {
                out.detection = Detection {
                    kind: colour.kind(),
                    cx: f32::from(b.x0) + f32::from(b.width()) / 2.0,
                    cy: f32::from(b.y0) + f32::from(b.height()) / 2.0,
                    w: f32::from(b.width()),
                    h: f32::from(b.height()),
                    confidence: metrics.convexity.clamp(0.0, 1.0),
                };
                out.hoop = Some((b, s, metrics));
                break;
            }
            if out.rejected == 0 {
                out.largest_rejected = Some((b, verdict, metrics));
            }
            out.rejected += 1;
        }
        out
    }

    fn rasterise(&self, root: usize, b: &Blob) -> ShapeGrid {
        let (bw, bh) = (usize::from(b.width()), usize::from(b.height()));
        let mut g = ShapeGrid::new(bw, bh);
        let (gw, gh) = (g.width(), g.height());
        for i in 0..self.nruns {
            if usize::from(self.parent[i]) != root {
                continue;
            }
            let run = self.runs[i];
            let gy = (usize::from(run.y - b.y0)) * gh / bh;
            let gx0 = usize::from(run.x0 - b.x0) * gw / bw;
            let gx1 = usize::from(run.x1 - 1 - b.x0) * gw / bw;
            g.set_span(gx0, gx1, gy);
        }
        g
    }
}

/// `out[x] = max(a[x-1], a[x], a[x+1])` (edges use what exists).
fn max3(a: &[u8], out: &mut [u8]) {
    let n = a.len().min(out.len());
    if n == 0 {
        return;
    }
    if n == 1 {
        out[0] = a[0];
        return;
    }
    out[0] = a[0].max(a[1]);
    out[n - 1] = a[n - 2].max(a[n - 1]);
    for (o, win) in out[1..n - 1].iter_mut().zip(a.windows(3)) {
        *o = win[0].max(win[1]).max(win[2]);
    }
}

#[inline]
fn in_units(u: &[[i32; 2]; 3], l: i32, a: i32, b: i32) -> bool {
    l >= u[0][0] && l <= u[0][1] && a >= u[1][0] && a <= u[1][1] && b >= u[2][0] && b <= u[2][1]
}
