//! Colour-family balloon detector: grid of cells, per-cell mean L\*a\*b\*, Mahalanobis distance
//! of the cell's (a\*, b\*) to each colour family, luminance gate, per-cell log-odds filter,
//! largest 4-connected cluster of activated cells.

use mochi_proto::{Detection, DetectionKind};

use crate::filter::{FilterParamError, LogOddsFilter, LogOddsParams, MAX_CELLS};
use crate::frame::{Frame, Pixels};
use crate::lab::Lab;

/// Most grid columns (and rows) a detector accepts.
pub const MAX_GRID_SIDE: u16 = 64;
/// Most pixels in one cell (keeps the per-cell integer sums far from overflow).
pub const MAX_CELL_PIXELS: usize = 1 << 20;
/// Most colour families one detector tests each cell against.
pub const MAX_FAMILIES: usize = 8;

/// Placement of the cell grid in the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct GridSpec {
    /// Number of cell columns.
    pub cols: u16,
    /// Number of cell rows.
    pub rows: u16,
    /// Cell width in pixels.
    pub cell_w: u16,
    /// Cell height in pixels.
    pub cell_h: u16,
    /// Left edge of the grid in pixels.
    pub x0: u16,
    /// Top edge of the grid in pixels.
    pub y0: u16,
}

impl GridSpec {
    /// The original's grid: 21 × 14 cells of 11 × 11 px from the top-left of a 240 × 160
    /// frame (`int(240/21)` by `int(160/14)`).
    pub const NICLA: GridSpec = GridSpec {
        cols: 21,
        rows: 14,
        cell_w: 11,
        cell_h: 11,
        x0: 0,
        y0: 0,
    };

    /// `cols × rows` cells of `width/cols × height/rows` pixels from the top-left, as the
    /// original computes them; `None` if a cell would be empty or the grid too large.
    pub fn fit(width: usize, height: usize, cols: u16, rows: u16) -> Option<GridSpec> {
        if cols == 0 || rows == 0 || cols > MAX_GRID_SIDE || rows > MAX_GRID_SIDE {
            return None;
        }
        if usize::from(cols) * usize::from(rows) > MAX_CELLS {
            return None;
        }
        let cw = width / usize::from(cols);
        let ch = height / usize::from(rows);
        if cw == 0 || ch == 0 || cw > usize::from(u16::MAX) || ch > usize::from(u16::MAX) {
            return None;
        }
        Some(GridSpec {
            cols,
            rows,
            cell_w: cw as u16,
            cell_h: ch as u16,
            x0: 0,
            y0: 0,
        })
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        usize::from(self.cols) * usize::from(self.rows)
    }

    /// Pixel centre of cell (row, col).
    pub fn cell_centre(&self, row: f32, col: f32) -> (f32, f32) {
        (
            f32::from(self.x0) + (col + 0.5) * f32::from(self.cell_w),
            f32::from(self.y0) + (row + 0.5) * f32::from(self.cell_h),
        )
    }

    fn fits(&self, width: usize, height: usize) -> bool {
        usize::from(self.x0) + usize::from(self.cols) * usize::from(self.cell_w) <= width
            && usize::from(self.y0) + usize::from(self.rows) * usize::from(self.cell_h) <= height
    }
}

/// One colour family: a 2-D Gaussian N(μ, Σ) over (a\*, b\*), stored with Σ⁻¹, plus the
/// decision threshold and the luminance gate.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ColorFamily {
    /// μ = (a\*, b\*) mean.
    pub mean: [f32; 2],
    /// Σ⁻¹, the inverse covariance (the Mahalanobis distance needs the inverse).
    pub inv_cov: [[f32; 2]; 2],
    /// A cell matches when its Mahalanobis distance is below this (3 ≈ 98.9 % of the family).
    pub max_distance: f32,
    /// Luminance gate: the cell's mean L\* must lie in `[l_min, l_max]`.
    pub l_min: f32,
    /// Upper end of the luminance gate.
    pub l_max: f32,
}

impl ColorFamily {
    /// A family from its covariance Σ (inverted here); `None` unless Σ is positive definite.
    pub fn from_covariance(
        mean: [f32; 2],
        cov: [[f32; 2]; 2],
        max_distance: f32,
        l_range: [f32; 2],
    ) -> Option<ColorFamily> {
        let s = [
            [cov[0][0], 0.5 * (cov[0][1] + cov[1][0])],
            [0.5 * (cov[0][1] + cov[1][0]), cov[1][1]],
        ];
        let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
        if !(s[0][0] > 0.0 && det > 0.0 && det.is_finite()) {
            return None;
        }
        Some(ColorFamily {
            mean,
            inv_cov: [
                [s[1][1] / det, -s[0][1] / det],
                [-s[1][0] / det, s[0][0] / det],
            ],
            max_distance,
            l_min: l_range[0],
            l_max: l_range[1],
        })
    }

    /// Squared Mahalanobis distance d² = (x − μ)ᵀ Σ⁻¹ (x − μ) of (a\*, b\*).
    #[inline]
    pub fn distance_sq(&self, a: f32, b: f32) -> f32 {
        let da = a - self.mean[0];
        let db = b - self.mean[1];
        let m = &self.inv_cov;
        da * (m[0][0] * da + m[0][1] * db) + db * (m[1][0] * da + m[1][1] * db)
    }

    /// Mahalanobis distance (square root of [`Self::distance_sq`]).
    pub fn distance(&self, a: f32, b: f32) -> f32 {
        libm::sqrtf(self.distance_sq(a, b).max(0.0))
    }

    /// Whether a cell mean passes the luminance gate and lies within `max_distance`.
    #[inline]
    pub fn matches(&self, lab: Lab) -> bool {
        lab.l >= self.l_min
            && lab.l <= self.l_max
            && self.distance_sq(lab.a, lab.b) <= self.max_distance * self.max_distance
    }
}

/// Balloon detector settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BalloonParams {
    /// Grid placement.
    pub grid: GridSpec,
    /// Log-odds filter.
    pub filter: LogOddsParams,
}

impl Default for BalloonParams {
    fn default() -> Self {
        BalloonParams {
            grid: GridSpec::NICLA,
            filter: LogOddsParams::default(),
        }
    }
}

/// Errors while configuring or running a detector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DetectError {
    /// The grid has zero or too many cells (at most 64 × 64 and 1024 cells), or a cell
    /// larger than [`MAX_CELL_PIXELS`].
    BadGrid,
    /// The grid does not fit inside the frame.
    GridOutsideFrame,
    /// More than [`MAX_FAMILIES`] colour families.
    TooManyFamilies,
    /// Invalid filter parameters.
    Filter(FilterParamError),
    /// The frame is wider than the detector's row buffers.
    FrameTooWide,
    /// The two frames of the IR path differ in size.
    FrameSizeMismatch,
    /// The binary mask has more runs than the detector can label; treat as no detection.
    TooManyRuns,
}

impl core::fmt::Display for DetectError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DetectError::BadGrid => write!(f, "grid has zero or too many cells"),
            DetectError::GridOutsideFrame => write!(f, "grid does not fit inside the frame"),
            DetectError::TooManyFamilies => {
                write!(f, "more than {MAX_FAMILIES} colour families")
            }
            DetectError::Filter(e) => write!(f, "log-odds filter: {e}"),
            DetectError::FrameTooWide => write!(f, "frame wider than the detector supports"),
            DetectError::FrameSizeMismatch => write!(f, "LED-on and LED-off frames differ in size"),
            DetectError::TooManyRuns => write!(f, "binary mask too fragmented to label"),
        }
    }
}

/// Result of one balloon frame.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct BalloonOutput {
    /// Centre of the largest cluster (c_b), its bounding box in pixels, and its mean cell
    /// probability as confidence; kind `None` when no cell is on.
    pub detection: Detection,
    /// n_b: number of cells in the largest cluster.
    pub cells: u16,
    /// Number of 4-connected clusters of on-cells in this frame.
    pub clusters: u16,
    /// Cells whose raw measurement matched a family this frame (before filtering).
    pub raw_hits: u16,
}

/// The balloon detector. Holds the per-cell state between frames; fixed size, no allocation.
#[derive(Clone, Debug)]
pub struct BalloonDetector {
    params: BalloonParams,
    families: [Option<ColorFamily>; MAX_FAMILIES],
    filter: LogOddsFilter,
    means: [Lab; MAX_CELLS],
    hits: [bool; MAX_CELLS],
    labels: [u16; MAX_CELLS],
    stack: [u16; MAX_CELLS],
    row_l: [f32; ROW_BUF],
    row_a: [f32; ROW_BUF],
    row_b: [f32; ROW_BUF],
}

/// Widest grid span (pixels) the RGB888 row path handles; wider grids use the per-pixel
/// fixed-point path.
const ROW_BUF: usize = 1024;

impl BalloonDetector {
    /// A detector for the given families (at most [`MAX_FAMILIES`]); a cell is a hit when it
    /// matches any of them.
    pub fn new(params: BalloonParams, families: &[ColorFamily]) -> Result<Self, DetectError> {
        let g = params.grid;
        if g.cols == 0
            || g.rows == 0
            || g.cols > MAX_GRID_SIDE
            || g.rows > MAX_GRID_SIDE
            || g.cell_w == 0
            || g.cell_h == 0
            || usize::from(g.cell_w) * usize::from(g.cell_h) > MAX_CELL_PIXELS
            || g.cells() > MAX_CELLS
        {
            return Err(DetectError::BadGrid);
        }
        if families.len() > MAX_FAMILIES {
            return Err(DetectError::TooManyFamilies);
        }
        let mut fam = [None; MAX_FAMILIES];
        for (slot, f) in fam.iter_mut().zip(families) {
            *slot = Some(*f);
        }
        let filter = LogOddsFilter::new(g.cells(), &params.filter).map_err(DetectError::Filter)?;
        Ok(BalloonDetector {
            params,
            families: fam,
            filter,
            means: [Lab::default(); MAX_CELLS],
            hits: [false; MAX_CELLS],
            labels: [0; MAX_CELLS],
            stack: [0; MAX_CELLS],
            row_l: [0.0; ROW_BUF],
            row_a: [0.0; ROW_BUF],
            row_b: [0.0; ROW_BUF],
        })
    }

    /// The settings in use.
    pub fn params(&self) -> &BalloonParams {
        &self.params
    }

    /// Forget all history (e.g. after switching from goal mode back to balloon mode).
    pub fn reset(&mut self) {
        self.filter.reset();
    }

    /// Mean L\*a\*b\* of cell (row, col) in the last frame.
    pub fn cell_mean(&self, row: u16, col: u16) -> Option<Lab> {
        self.index(row, col).map(|i| self.means[i])
    }

    /// Filtered probability of cell (row, col).
    pub fn cell_probability(&self, row: u16, col: u16) -> Option<f32> {
        self.index(row, col).map(|i| self.filter.probability(i))
    }

    /// Whether cell (row, col) is on after filtering.
    pub fn cell_on(&self, row: u16, col: u16) -> bool {
        self.index(row, col).is_some_and(|i| self.filter.is_on(i))
    }

    /// Whether the raw measurement of cell (row, col) matched a family in the last frame.
    pub fn cell_hit(&self, row: u16, col: u16) -> bool {
        self.index(row, col).is_some_and(|i| self.hits[i])
    }

    fn index(&self, row: u16, col: u16) -> Option<usize> {
        let g = &self.params.grid;
        (row < g.rows && col < g.cols)
            .then(|| usize::from(row) * usize::from(g.cols) + usize::from(col))
    }

    /// Computes the per-cell mean L\*a\*b\* of `frame` into the detector (no filtering).
    pub fn measure(&mut self, frame: &Frame<'_>) -> Result<(), DetectError> {
        let g = self.params.grid;
        if !g.fits(frame.width(), frame.height()) {
            return Err(DetectError::GridOutsideFrame);
        }
        let cols = usize::from(g.cols);
        let (cw, ch) = (usize::from(g.cell_w), usize::from(g.cell_h));
        if let Pixels::Rgb888(data) = frame.pixels()
            && cols * cw <= ROW_BUF
        {
            self.measure_rgb888(data, frame.stride(), &g);
            return Ok(());
        }
        let n = (cw * ch) as f32 * 8.0;
        let mut acc = [[0u32; 3]; MAX_GRID_SIDE as usize];
        for row in 0..usize::from(g.rows) {
            acc[..cols].fill([0; 3]);
            let y_top = usize::from(g.y0) + row * ch;
            for y in y_top..y_top + ch {
                for (c, a) in acc[..cols].iter_mut().enumerate() {
                    let x = usize::from(g.x0) + c * cw;
                    let (mut sl, mut sa, mut sb) = (0u32, 0u32, 0u32);
                    frame.for_each_lab8(y, x, x + cw, |_, l, aa, bb| {
                        sl += l;
                        sa += aa;
                        sb += bb;
                    });
                    a[0] += sl;
                    a[1] += sa;
                    a[2] += sb;
                }
            }
            for (c, a) in acc[..cols].iter().enumerate() {
                self.means[row * cols + c] = Lab {
                    l: a[0] as f32 / n,
                    a: a[1] as f32 / n - 128.0,
                    b: a[2] as f32 / n - 128.0,
                };
            }
        }
        Ok(())
    }

    /// RGB888 through the vectorisable f32 row path.
    fn measure_rgb888(&mut self, data: &[u8], stride: usize, g: &GridSpec) {
        let cols = usize::from(g.cols);
        let (cw, ch) = (usize::from(g.cell_w), usize::from(g.cell_h));
        let span = cols * cw;
        let x0 = usize::from(g.x0);
        let n = (cw * ch) as f32;
        let mut acc = [[0.0f32; 3]; MAX_GRID_SIDE as usize];
        for row in 0..usize::from(g.rows) {
            acc[..cols].fill([0.0; 3]);
            let y_top = usize::from(g.y0) + row * ch;
            for y in y_top..y_top + ch {
                let start = (y * stride + x0) * 3;
                let Some(px) = data.get(start..start + span * 3) else {
                    continue;
                };
                let (l, a, b) = (
                    &mut self.row_l[..span],
                    &mut self.row_a[..span],
                    &mut self.row_b[..span],
                );
                crate::lab::srgb_row_to_lab(px, l, a, b);
                for (c, s) in acc[..cols].iter_mut().enumerate() {
                    let r = c * cw..(c + 1) * cw;
                    s[0] += l[r.clone()].iter().sum::<f32>();
                    s[1] += a[r.clone()].iter().sum::<f32>();
                    s[2] += b[r].iter().sum::<f32>();
                }
            }
            for (c, s) in acc[..cols].iter().enumerate() {
                self.means[row * cols + c] = Lab {
                    l: s[0] / n,
                    a: s[1] / n,
                    b: s[2] / n,
                };
            }
        }
    }

    /// Runs one frame: measure, match, filter, cluster.
    pub fn detect(&mut self, frame: &Frame<'_>) -> Result<BalloonOutput, DetectError> {
        self.measure(frame)?;
        let g = self.params.grid;
        let n = g.cells();
        for i in 0..n {
            let m = self.means[i];
            let hit = self.families.iter().flatten().any(|f| f.matches(m));
            self.hits[i] = hit;
            self.filter.update(i, hit);
        }
        Ok(self.cluster())
    }

    /// Largest 4-connected cluster of on-cells.
    fn cluster(&mut self) -> BalloonOutput {
        let g = self.params.grid;
        let (cols, rows) = (usize::from(g.cols), usize::from(g.rows));
        let n = cols * rows;
        self.labels[..n].fill(0);
        let mut clusters = 0u16;
        let mut best: Option<(u16, f32, f32, f32, [usize; 4])> = None; // count, Σp, Σr, Σc, bbox
        let mut best_rc = (0.0f32, 0.0f32);
        let mut raw_hits = 0u16;
        for i in 0..n {
            raw_hits += u16::from(self.hits[i]);
            if self.labels[i] != 0 || !self.filter.is_on(i) {
                continue;
            }
            clusters += 1;
            let label = clusters;
            self.labels[i] = label;
            self.stack[0] = i as u16;
            let mut sp = 1usize;
            let (mut count, mut sum_p, mut sum_r, mut sum_c) = (0u16, 0.0f32, 0.0f32, 0.0f32);
            let mut bbox = [usize::MAX, usize::MAX, 0, 0]; // rmin, cmin, rmax, cmax
            while sp > 0 {
                sp -= 1;
                let j = usize::from(self.stack[sp]);
                let (r, c) = (j / cols, j % cols);
                let p = self.filter.probability(j);
                count += 1;
                sum_p += p;
                sum_r += r as f32;
                sum_c += c as f32;
                bbox = [
                    bbox[0].min(r),
                    bbox[1].min(c),
                    bbox[2].max(r),
                    bbox[3].max(c),
                ];
                let mut push =
                    |k: usize, stack: &mut [u16; MAX_CELLS], labels: &mut [u16; MAX_CELLS]| {
                        if labels[k] == 0 && self.filter.is_on(k) {
                            labels[k] = label;
                            stack[sp] = k as u16;
                            sp += 1;
                        }
                    };
                if r > 0 {
                    push(j - cols, &mut self.stack, &mut self.labels);
                }
                if r + 1 < rows {
                    push(j + cols, &mut self.stack, &mut self.labels);
                }
                if c > 0 {
                    push(j - 1, &mut self.stack, &mut self.labels);
                }
                if c + 1 < cols {
                    push(j + 1, &mut self.stack, &mut self.labels);
                }
            }
            let better = match best {
                None => true,
                Some((bc, bp, ..)) => count > bc || (count == bc && sum_p > bp),
            };
            if better {
                best = Some((count, sum_p, sum_r, sum_c, bbox));
                best_rc = (sum_r / f32::from(count), sum_c / f32::from(count));
            }
        }
        let detection = match best {
            None => Detection::default(),
            Some((count, sum_p, _, _, bbox)) => {
                let (cx, cy) = g.cell_centre(best_rc.0, best_rc.1);
                Detection {
                    kind: DetectionKind::Balloon,
                    cx,
                    cy,
                    w: ((bbox[3] - bbox[1] + 1) * usize::from(g.cell_w)) as f32,
                    h: ((bbox[2] - bbox[0] + 1) * usize::from(g.cell_h)) as f32,
                    confidence: sum_p / f32::from(count),
                }
            }
        };
        BalloonOutput {
            detection,
            cells: best.map_or(0, |b| b.0),
            clusters,
            raw_hits,
        }
    }
}
