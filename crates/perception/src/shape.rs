//! Hoop shape filter: is a blob the outline of a circle, rectangle or triangle?
//!
//! The blob is rasterised into a small occupancy grid spanning its bounding box (at most
//! 32 × 32 cells, fewer when the box is smaller, so no cell row is skipped). Then:
//! 1. the background reachable from the grid border is flood-filled; what remains is the filled
//!    shape, and `hole_fraction` = enclosed background / filled shape. A solid blob has no hole
//!    and is rejected as [`ShapeVerdict::Solid`];
//! 2. the convex hull of the filled shape gives `convexity` = filled cells / lattice points in
//!    the hull (Pick's theorem, exactly 1 for a digitally convex shape); a dented or ragged
//!    blob is rejected as [`ShapeVerdict::Irregular`];
//! 3. the corners of the outer contour are counted: the hull, in bounding-box-normalised
//!    coordinates (so an ellipse seen obliquely counts as a circle), is simplified by
//!    Douglas–Peucker with a tolerance relative to the size, and vertices where the contour
//!    turns by less than 30° are dropped. A contour at a near-constant distance from its
//!    centre (coefficient of variation below `max_circle_cv`; a square has 0.11, a triangle
//!    about 0.2) is a circle; otherwise 3 corners → triangle, 4 → rectangle, and anything
//!    else is irregular.

/// Side of the normalised grid.
pub const SHAPE_GRID: usize = 32;

/// The hoop outlines the goal detector accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum HoopShape {
    /// Round hoop (or an ellipse: a round hoop seen at an angle).
    Circle,
    /// Four corners.
    Rectangle,
    /// Three corners.
    Triangle,
}

/// Outcome of the shape filter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShapeVerdict {
    /// An accepted hoop outline.
    Hoop(HoopShape),
    /// No enclosed hole: a solid blob (a disc, a lamp, a wall patch).
    Solid,
    /// Hollow but not convex, or not a circle/rectangle/triangle.
    Irregular,
}

/// Thresholds of the shape filter.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShapeParams {
    /// Minimum blob area in pixels.
    pub min_area: u32,
    /// Minimum bounding-box side in pixels.
    pub min_side: u16,
    /// Minimum enclosed-hole fraction of the filled shape.
    pub min_hole_fraction: f32,
    /// Minimum filled/hull ratio.
    pub min_convexity: f32,
    /// Maximum coefficient of variation of the contour radius for a circle.
    pub max_circle_cv: f32,
    /// Douglas–Peucker tolerance as a fraction of the normalised size.
    pub corner_epsilon: f32,
}

impl Default for ShapeParams {
    fn default() -> Self {
        ShapeParams {
            min_area: 30,
            min_side: 8,
            min_hole_fraction: 0.2,
            min_convexity: 0.93,
            max_circle_cv: 0.08,
            corner_epsilon: 0.1,
        }
    }
}

/// Measurements the verdict was based on (for tuning and logs).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ShapeMetrics {
    /// Enclosed holes / filled shape.
    pub hole_fraction: f32,
    /// Filled cells / lattice points of the convex hull.
    pub convexity: f32,
    /// Corners of the simplified outer contour.
    pub corners: u8,
    /// Coefficient of variation of the boundary's distance from the centroid.
    pub radius_cv: f32,
}

/// A blob rasterised into at most 32 × 32 cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShapeGrid {
    rows: [u32; SHAPE_GRID],
    w: usize,
    h: usize,
}

impl ShapeGrid {
    /// An empty grid of `w × h` cells (each clamped to 1..=32).
    pub fn new(w: usize, h: usize) -> Self {
        ShapeGrid {
            rows: [0; SHAPE_GRID],
            w: w.clamp(1, SHAPE_GRID),
            h: h.clamp(1, SHAPE_GRID),
        }
    }

    /// Grid width in cells.
    pub fn width(&self) -> usize {
        self.w
    }

    /// Grid height in cells.
    pub fn height(&self) -> usize {
        self.h
    }

    /// Sets cell (x, y); ignored outside.
    pub fn set(&mut self, x: usize, y: usize) {
        if x < self.w && y < self.h {
            self.rows[y] |= 1 << x;
        }
    }

    /// Sets cells `x0..=x1` of row `y` (clipped).
    pub fn set_span(&mut self, x0: usize, x1: usize, y: usize) {
        if y >= self.h || x0 > x1 || x0 >= self.w {
            return;
        }
        let x1 = x1.min(self.w - 1);
        let hi = if x1 == 31 {
            u32::MAX
        } else {
            (1u32 << (x1 + 1)) - 1
        };
        let lo = (1u32 << x0) - 1;
        self.rows[y] |= hi & !lo;
    }

    /// Whether cell (x, y) is set.
    pub fn get(&self, x: usize, y: usize) -> bool {
        x < self.w && y < self.h && self.rows[y] & (1 << x) != 0
    }

    fn wmask(&self) -> u32 {
        if self.w == 32 {
            u32::MAX
        } else {
            (1u32 << self.w) - 1
        }
    }
}

/// Classifies a rasterised blob.
pub fn classify(grid: &ShapeGrid, p: &ShapeParams) -> (ShapeVerdict, ShapeMetrics) {
    let (w, h) = (grid.w, grid.h);
    let wm = grid.wmask();
    let blob = &grid.rows;
    // 1. Flood the background from the border (4-connected, bit-parallel).
    let mut out = [0u32; SHAPE_GRID];
    let edge = 1u32 | (1u32 << (w - 1));
    for y in 0..h {
        let free = !blob[y] & wm;
        out[y] = if y == 0 || y + 1 == h {
            free
        } else {
            free & edge
        };
    }
    loop {
        let mut changed = false;
        for y in 0..h {
            let free = !blob[y] & wm;
            let mut grow = out[y] | (out[y] << 1) | (out[y] >> 1);
            if y > 0 {
                grow |= out[y - 1];
            }
            if y + 1 < h {
                grow |= out[y + 1];
            }
            let next = (grow & free) | out[y];
            if next != out[y] {
                out[y] = next;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    let mut filled = [0u32; SHAPE_GRID];
    let (mut n_filled, mut n_blob) = (0u32, 0u32);
    for y in 0..h {
        filled[y] = !out[y] & wm;
        n_filled += filled[y].count_ones();
        n_blob += (blob[y] & wm).count_ones();
    }
    let mut m = ShapeMetrics::default();
    if n_filled == 0 {
        return (ShapeVerdict::Irregular, m);
    }
    m.hole_fraction = (n_filled - n_blob) as f32 / n_filled as f32;

    // 2. Convex hull of the filled cells (row extremes suffice), monotone chain over (y, x).
    let mut pts = [(0i32, 0i32); 2 * SHAPE_GRID];
    let mut np = 0;
    for (y, &row) in filled.iter().enumerate().take(h) {
        if row != 0 {
            let xmin = row.trailing_zeros() as i32;
            let xmax = 31 - row.leading_zeros() as i32;
            pts[np] = (xmin, y as i32);
            np += 1;
            if xmax != xmin {
                pts[np] = (xmax, y as i32);
                np += 1;
            }
        }
    }
    let mut hull = [(0i32, 0i32); 4 * SHAPE_GRID + 2];
    let nh = convex_hull(&pts[..np], &mut hull);
    let hull = &hull[..nh];
    let (mut area2, mut boundary) = (0i64, 0i64);
    for i in 0..nh {
        let (a, b) = (hull[i], hull[(i + 1) % nh]);
        area2 += i64::from(a.0) * i64::from(b.1) - i64::from(b.0) * i64::from(a.1);
        boundary += i64::from(gcd((a.0 - b.0).unsigned_abs(), (a.1 - b.1).unsigned_abs()));
    }
    let lattice = if nh >= 3 {
        (area2.abs() + boundary) / 2 + 1
    } else {
        boundary.max(0) + 1
    };
    m.convexity = n_filled as f32 / lattice as f32;

    // Normalised (square) coordinates for corner counting and roundness.
    let sx = SHAPE_GRID as f32 / w as f32;
    let sy = SHAPE_GRID as f32 / h as f32;
    let norm = |x: i32, y: i32| ((x as f32 + 0.5) * sx, (y as f32 + 0.5) * sy);

    // Roundness: distance of boundary cells from the centroid of the filled shape.
    let (mut cx, mut cy) = (0.0f32, 0.0f32);
    for (y, &row) in filled.iter().enumerate().take(h) {
        for x in 0..w {
            if row & (1 << x) != 0 {
                let (px, py) = norm(x as i32, y as i32);
                cx += px;
                cy += py;
            }
        }
    }
    cx /= n_filled as f32;
    cy /= n_filled as f32;
    let (mut s1, mut s2, mut nb) = (0.0f32, 0.0f32, 0u32);
    for y in 0..h {
        for x in 0..w {
            if filled[y] & (1 << x) == 0 {
                continue;
            }
            let inner = x > 0
                && x + 1 < w
                && y > 0
                && y + 1 < h
                && filled[y] & (1 << (x - 1)) != 0
                && filled[y] & (1 << (x + 1)) != 0
                && filled[y - 1] & (1 << x) != 0
                && filled[y + 1] & (1 << x) != 0;
            if !inner {
                let (px, py) = norm(x as i32, y as i32);
                let r = libm::sqrtf((px - cx) * (px - cx) + (py - cy) * (py - cy));
                s1 += r;
                s2 += r * r;
                nb += 1;
            }
        }
    }
    if nb > 0 && s1 > 0.0 {
        let mean = s1 / nb as f32;
        let var = (s2 / nb as f32 - mean * mean).max(0.0);
        m.radius_cv = libm::sqrtf(var) / mean;
    }

    // 3. Corners: Douglas–Peucker on the normalised hull.
    let mut npts = [(0.0f32, 0.0f32); 4 * SHAPE_GRID + 2];
    for (d, &(x, y)) in npts.iter_mut().zip(hull) {
        *d = norm(x, y);
    }
    let eps = p.corner_epsilon * SHAPE_GRID as f32;
    let (corners, poly_area) = simplify_closed(&npts[..nh], eps);
    m.corners = corners;

    if m.hole_fraction < p.min_hole_fraction {
        return (ShapeVerdict::Solid, m);
    }
    if m.convexity < p.min_convexity {
        return (ShapeVerdict::Irregular, m);
    }
    let hull_area = polygon_area(&npts[..nh]);
    let fits = hull_area > 0.0 && poly_area / hull_area > 0.7;
    let verdict = if m.radius_cv <= p.max_circle_cv && corners >= 4 {
        ShapeVerdict::Hoop(HoopShape::Circle)
    } else {
        match corners {
            3 if fits => ShapeVerdict::Hoop(HoopShape::Triangle),
            4 if fits => ShapeVerdict::Hoop(HoopShape::Rectangle),
            _ => ShapeVerdict::Irregular,
        }
    };
    (verdict, m)
}

fn gcd(mut a: u32, mut b: u32) -> u32 {
    while b != 0 {
        let t = a % b;
        a = b;
        b = t;
    }
    a
}

fn cross(o: (i32, i32), a: (i32, i32), b: (i32, i32)) -> i64 {
    i64::from(a.0 - o.0) * i64::from(b.1 - o.1) - i64::from(a.1 - o.1) * i64::from(b.0 - o.0)
}

/// Andrew's monotone chain on points sorted by (y, x); writes the hull (no collinear points)
/// into `out` and returns its length.
fn convex_hull(pts: &[(i32, i32)], out: &mut [(i32, i32)]) -> usize {
    let n = pts.len();
    if n < 3 {
        out[..n].copy_from_slice(pts);
        return n;
    }
    let mut k = 0usize;
    for &p in pts {
        while k >= 2 && cross(out[k - 2], out[k - 1], p) <= 0 {
            k -= 1;
        }
        out[k] = p;
        k += 1;
    }
    let lower = k + 1;
    for &p in pts.iter().rev().skip(1) {
        while k >= lower && cross(out[k - 2], out[k - 1], p) <= 0 {
            k -= 1;
        }
        out[k] = p;
        k += 1;
    }
    k.saturating_sub(1)
}

/// A vertex is a corner only if the contour turns by at least this (radians, 30°).
const MIN_CORNER_TURN: f32 = core::f32::consts::FRAC_PI_6;

fn turning_angle(a: (f32, f32), b: (f32, f32), c: (f32, f32)) -> f32 {
    let (ux, uy) = (b.0 - a.0, b.1 - a.1);
    let (vx, vy) = (c.0 - b.0, c.1 - b.1);
    let cross = ux * vy - uy * vx;
    let dot = ux * vx + uy * vy;
    libm::atan2f(cross, dot).abs()
}

fn polygon_area(p: &[(f32, f32)]) -> f32 {
    let n = p.len();
    let mut a = 0.0;
    for i in 0..n {
        let (u, v) = (p[i], p[(i + 1) % n]);
        a += u.0 * v.1 - v.0 * u.1;
    }
    0.5 * a.abs()
}

/// Douglas–Peucker over a closed polygon; returns the number of kept vertices and the area
/// of the simplified polygon.
fn simplify_closed(p: &[(f32, f32)], eps: f32) -> (u8, f32) {
    let n = p.len();
    if n < 3 {
        return (n as u8, 0.0);
    }
    let (mut cx, mut cy) = (0.0f32, 0.0f32);
    for q in p {
        cx += q.0;
        cy += q.1;
    }
    cx /= n as f32;
    cy /= n as f32;
    let d2 = |a: (f32, f32), b: (f32, f32)| (a.0 - b.0) * (a.0 - b.0) + (a.1 - b.1) * (a.1 - b.1);
    let i0 = (0..n)
        .max_by(|&i, &j| d2(p[i], (cx, cy)).total_cmp(&d2(p[j], (cx, cy))))
        .unwrap_or(0);
    let i1 = (0..n)
        .max_by(|&i, &j| d2(p[i], p[i0]).total_cmp(&d2(p[j], p[i0])))
        .unwrap_or(0);
    let mut keep = [false; 4 * SHAPE_GRID + 2];
    keep[i0] = true;
    keep[i1] = true;
    // Segments as (start, len): interior points start+1 .. start+len-1 (mod n).
    let mut stack = [(0usize, 0usize); 4 * SHAPE_GRID + 4];
    let mut sp = 0;
    let span = |a: usize, b: usize| (b + n - a) % n;
    stack[sp] = (i0, span(i0, i1));
    sp += 1;
    stack[sp] = (i1, span(i1, i0));
    sp += 1;
    while sp > 0 {
        sp -= 1;
        let (a, len) = stack[sp];
        if len < 2 {
            continue;
        }
        let (pa, pb) = (p[a], p[(a + len) % n]);
        let (dx, dy) = (pb.0 - pa.0, pb.1 - pa.1);
        let norm = libm::sqrtf(dx * dx + dy * dy);
        let (mut best, mut best_k) = (0.0f32, 0usize);
        for k in 1..len {
            let q = p[(a + k) % n];
            let dist = if norm > 1e-6 {
                ((q.0 - pa.0) * dy - (q.1 - pa.1) * dx).abs() / norm
            } else {
                libm::sqrtf(d2(q, pa))
            };
            if dist > best {
                best = dist;
                best_k = k;
            }
        }
        if best > eps && sp + 2 <= stack.len() {
            keep[(a + best_k) % n] = true;
            stack[sp] = (a, best_k);
            stack[sp + 1] = ((a + best_k) % n, len - best_k);
            sp += 2;
        }
    }
    let mut poly = [(0.0f32, 0.0f32); 4 * SHAPE_GRID + 2];
    let mut m = 0;
    for i in 0..n {
        if keep[i] {
            poly[m] = p[i];
            m += 1;
        }
    }
    // Drop vertices where the contour barely turns (split points on a straight edge), the
    // flattest first, so a corner means a real change of direction.
    while m > 3 {
        let mut flat = (f32::MAX, 0usize);
        for i in 0..m {
            let (a, b, c) = (poly[(i + m - 1) % m], poly[i], poly[(i + 1) % m]);
            let t = turning_angle(a, b, c);
            if t < flat.0 {
                flat = (t, i);
            }
        }
        if flat.0 >= MIN_CORNER_TURN {
            break;
        }
        poly.copy_within(flat.1 + 1..m, flat.1);
        m -= 1;
    }
    (m as u8, polygon_area(&poly[..m]))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn ring(r_out: f32, r_in: f32, n: usize) -> ShapeGrid {
        let mut g = ShapeGrid::new(n, n);
        let c = n as f32 / 2.0;
        for y in 0..n {
            for x in 0..n {
                let d = libm::sqrtf((x as f32 + 0.5 - c).powi(2) + (y as f32 + 0.5 - c).powi(2));
                if d <= r_out && d >= r_in {
                    g.set(x, y);
                }
            }
        }
        g
    }

    #[test]
    fn ring_is_circle_disc_is_solid() {
        let p = ShapeParams::default();
        assert_eq!(
            classify(&ring(16.0, 12.0, 32), &p).0,
            ShapeVerdict::Hoop(HoopShape::Circle)
        );
        assert_eq!(classify(&ring(16.0, 0.0, 32), &p).0, ShapeVerdict::Solid);
    }

    #[test]
    fn square_frame_is_rectangle() {
        let mut g = ShapeGrid::new(20, 12);
        for y in 0..12 {
            for x in 0..20 {
                if !(2..18).contains(&x) || !(2..10).contains(&y) {
                    g.set(x, y);
                }
            }
        }
        let (v, m) = classify(&g, &ShapeParams::default());
        assert_eq!(v, ShapeVerdict::Hoop(HoopShape::Rectangle), "{m:?}");
    }

    #[test]
    fn spans_set_expected_bits() {
        let mut g = ShapeGrid::new(32, 2);
        g.set_span(30, 40, 0);
        assert!(g.get(30, 0) && g.get(31, 0) && !g.get(29, 0));
        g.set_span(0, 0, 1);
        assert!(g.get(0, 1) && !g.get(1, 1));
    }
}
