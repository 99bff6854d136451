//! Geometric camera: a NiclaVision-like pinhole camera (240 × 160, about 70° × 50° field of
//! view) on the front of the gondola. It projects the visible balloons and hoops (with
//! occlusion by envelopes and obstacles), adds pixel noise, misses and false positives,
//! imitates the original camera script's tracker, and speaks to the brain exactly as the
//! real camera does: one 32-byte iBus frame per processed image (about 10 Hz) in, single
//! camera-mode bytes (0x40 balloon, 0x80 yellow goal, 0x81 orange goal) back.
//!
//! Two kinds of camera ([`CameraKind`], chosen per run in `TwinConfig::camera_kind`): the
//! **geometric** one turns the projections into detections with configured miss and
//! false-positive rates and pixel noise; the **rendered** one ([`crate::render`]) rasterises
//! each image and runs the real mochi-perception detectors (balloon grid, goal hoop colour
//! path) on it. Both feed the same tracker and the same iBus frames to the brain.

use crate::render::RenderedCamera;
use crate::rng::{Rng, RngExt, normal};
use crate::world::{Hit, HoopColour, World};
use mochi_proto::ibus::{CameraMode, NiclaReport};
use mochi_proto::{Detection, DetectionKind};
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::VecDeque;

/// Where a camera's detections come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CameraKind {
    /// Projected geometry with misses, false positives and pixel noise drawn at the
    /// configured rates (cheap).
    #[default]
    Geometric,
    /// Every image is rasterised ([`crate::render`]) and goes through mochi-perception's
    /// balloon and goal detectors, as on the NiclaVision.
    Rendered,
}

impl CameraKind {
    /// Short name (`geometric`, `rendered`).
    pub fn name(self) -> &'static str {
        match self {
            CameraKind::Geometric => "geometric",
            CameraKind::Rendered => "rendered",
        }
    }
}

impl core::str::FromStr for CameraKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "geometric" => Ok(CameraKind::Geometric),
            "rendered" => Ok(CameraKind::Rendered),
            other => Err(format!(
                "unknown camera kind {other:?} (geometric or rendered)"
            )),
        }
    }
}

impl core::fmt::Display for CameraKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// Camera configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraConfig {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// Time between processed images, s (NiclaVision: 10 Hz).
    pub period: f64,
    /// Capture-to-UART latency, s.
    pub latency: f64,
    /// Mount position in the body frame, m.
    pub mount: Vector3<f64>,
    /// Mount pitch, rad (positive looks up).
    pub tilt_up: f64,
    /// Probability of missing a visible object in one image.
    pub miss: f64,
    /// Probability of a false positive in one image.
    pub false_positive: f64,
    /// Centre noise (1 σ), px.
    pub pixel_noise: f64,
    /// Objects smaller than this on the image (px across) are not detected.
    pub min_size_px: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width: 240,
            height: 160,
            hfov_deg: 70.0,
            period: 0.1,
            latency: 0.05,
            mount: Vector3::new(0.12, 0.0, -0.62),
            tilt_up: 0.0,
            miss: 0.05,
            false_positive: 0.01,
            pixel_noise: 1.5,
            min_size_px: 6.0,
        }
    }
}

impl CameraConfig {
    /// Focal length, px.
    pub fn focal_px(&self) -> f64 {
        (self.width as f64 / 2.0) / (self.hfov_deg.to_radians() / 2.0).tan()
    }
}

/// What a visible object is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObjectRef {
    /// Target balloon (index into `World::balloons`).
    Balloon(usize),
    /// Goal hoop (index into the arena's hoops).
    Hoop(usize),
}

/// An object's projection on the image (ground truth, before noise).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection {
    /// Which object.
    pub object: ObjectRef,
    /// Centre, px (x right, y down, origin top-left).
    pub cx: f64,
    /// Centre y, px.
    pub cy: f64,
    /// Bounding-box width, px.
    pub w: f64,
    /// Bounding-box height, px.
    pub h: f64,
    /// Distance from the camera, m.
    pub distance: f64,
}

/// The camera of one blimp.
#[derive(Clone, Debug)]
pub struct Camera {
    /// Configuration.
    pub cfg: CameraConfig,
    rng: Rng,
    mode: CameraMode,
    last_byte: Option<u8>,
    next_frame: f64,
    outbox: VecDeque<(f64, [u8; 32])>,
    toggle: u8,
    lost: u32,
    smooth: Option<(f64, f64, f64, f64)>,
    report: NiclaReport,
    /// Images processed.
    pub frames: u64,
    /// The rasteriser and real detectors, in rendered mode.
    rendered: Option<Box<RenderedCamera>>,
}

/// Frames without a detection after which the balloon track is dropped.
const LOST_BALLOON: u32 = 20;
/// Frames without a detection after which the goal track is dropped.
const LOST_GOAL: u32 = 40;

impl Camera {
    /// A camera starting in balloon mode (the Nicla's boot mode).
    pub fn new(cfg: CameraConfig, rng: Rng) -> Self {
        Self {
            cfg,
            rng,
            mode: CameraMode::Balloon,
            last_byte: None,
            next_frame: 0.0,
            outbox: VecDeque::new(),
            toggle: 0,
            lost: u32::MAX,
            smooth: None,
            report: NiclaReport::from_detection(CameraMode::Balloon, &Detection::default(), 0),
            frames: 0,
            rendered: None,
        }
    }

    /// A camera of the given kind; `seed` seeds the rendered camera's scene (clutter,
    /// foil streaks, sensor noise).
    pub fn with_kind(cfg: CameraConfig, kind: CameraKind, rng: Rng, seed: u64) -> Self {
        let mut c = Self::new(cfg, rng);
        if kind == CameraKind::Rendered {
            c.rendered = Some(Box::new(RenderedCamera::new(seed)));
        }
        c
    }

    /// Which kind of camera this is.
    pub fn kind(&self) -> CameraKind {
        if self.rendered.is_some() {
            CameraKind::Rendered
        } else {
            CameraKind::Geometric
        }
    }

    /// The rendered camera (rendered mode only): its last image and detector state.
    pub fn rendered(&self) -> Option<&RenderedCamera> {
        self.rendered.as_deref()
    }

    /// The mode the camera is in.
    pub fn mode(&self) -> CameraMode {
        self.mode
    }

    /// The last report the camera produced.
    pub fn last_report(&self) -> NiclaReport {
        self.report
    }

    /// Bytes the brain wrote to the camera's UART. The camera acts on the last byte at
    /// its next image, with the original script's rules.
    pub fn receive(&mut self, bytes: &[u8]) {
        if let Some(&b) = bytes.last() {
            self.last_byte = Some(b);
        }
    }

    fn apply_mode_byte(&mut self) {
        let Some(b) = self.last_byte.take() else {
            return;
        };
        let new = match (CameraMode::from_byte(b), self.mode) {
            // 0x40 → balloon only from goal mode.
            (Some(CameraMode::Balloon), CameraMode::GoalYellow | CameraMode::GoalOrange) => {
                Some(CameraMode::Balloon)
            }
            // 0x80 → yellow goal from anywhere.
            (Some(CameraMode::GoalYellow), m) if m != CameraMode::GoalYellow => {
                Some(CameraMode::GoalYellow)
            }
            // 0x81 → orange goal only from balloon mode.
            (Some(CameraMode::GoalOrange), CameraMode::Balloon) => Some(CameraMode::GoalOrange),
            _ => None,
        };
        if let Some(m) = new {
            self.mode = m;
            self.toggle = 0;
            self.lost = u32::MAX;
            self.smooth = None;
            if let Some(r) = &mut self.rendered {
                r.reset();
            }
        }
    }

    /// Ground-truth projections of every visible balloon and hoop, nearest first.
    pub fn visible(&self, world: &World, i: usize) -> Vec<Projection> {
        visible_in(&self.cfg, world, i, false, Wanted::All)
    }

    /// Advances to time `world.t`; returns the bytes that reach the brain's UART now.
    pub fn step(&mut self, world: &World, i: usize) -> Vec<u8> {
        let t = world.t;
        if t + 1e-9 >= self.next_frame {
            self.next_frame = t + self.cfg.period * (1.0 + 0.05 * (self.rng.unit() - 0.5));
            self.apply_mode_byte();
            let (det, cells) = match &mut self.rendered {
                Some(r) => {
                    let d = r.detect(world, i, &self.cfg, self.mode).map(|d| {
                        (
                            f64::from(d.cx),
                            f64::from(d.cy),
                            f64::from(d.w),
                            f64::from(d.h),
                        )
                    });
                    (d, Some(f64::from(r.cells())))
                }
                None => (self.detect(world, i), None),
            };
            let report = self.track(det, cells);
            self.report = report;
            self.frames += 1;
            self.outbox
                .push_back((t + self.cfg.latency, report.encode()));
        }
        let mut bytes = Vec::new();
        while let Some((due, _)) = self.outbox.front() {
            if *due > t + 1e-9 {
                break;
            }
            if let Some((_, frame)) = self.outbox.pop_front() {
                bytes.extend_from_slice(&frame);
            }
        }
        bytes
    }

    /// One image: the detection the camera's detector would make (before tracking).
    fn detect(&mut self, world: &World, i: usize) -> Option<(f64, f64, f64, f64)> {
        let want = self.mode;
        // Only the kind of object the mode looks for is projected.
        let wanted = match want {
            CameraMode::Balloon => Wanted::Balloons,
            _ => Wanted::Hoops,
        };
        let candidates: Vec<Projection> = visible_in(&self.cfg, world, i, false, wanted)
            .into_iter()
            .filter(|p| match (p.object, want) {
                (ObjectRef::Balloon(_), CameraMode::Balloon) => true,
                (ObjectRef::Hoop(h), CameraMode::GoalYellow) => {
                    world.cfg.hoops[h].colour == HoopColour::Yellow
                }
                (ObjectRef::Hoop(h), CameraMode::GoalOrange) => {
                    world.cfg.hoops[h].colour == HoopColour::Orange
                }
                _ => false,
            })
            .filter(|p| p.w.min(p.h) >= self.cfg.min_size_px)
            .collect();
        // The detector reports the largest blob.
        let best = candidates
            .iter()
            .max_by(|a, b| (a.w * a.h).total_cmp(&(b.w * b.h)))
            .copied();
        let hit = match best {
            Some(p) if !self.rng.chance(self.cfg.miss) => {
                let n = self.cfg.pixel_noise * (1.0 + p.w / 60.0);
                Some((
                    p.cx + n * normal(&mut self.rng),
                    p.cy + n * normal(&mut self.rng),
                    p.w,
                    p.h,
                ))
            }
            _ => None,
        };
        if hit.is_none() && self.rng.chance(self.cfg.false_positive) {
            let s = self.rng.range(8.0, 20.0);
            return Some((
                self.rng.range(0.0, self.cfg.width as f64),
                self.rng.range(0.0, self.cfg.height as f64),
                s,
                s,
            ));
        }
        hit
    }

    /// The original script's tracker: smoothing, toggle bits, lost-frame limits, and the
    /// balloon "size" as a confidence mass (10 × kernel-weighted activated cells, ≤ 270).
    /// `cells`: the detector's activated cells (rendered camera); the geometric camera
    /// estimates them from the balloon's area on the image (11 × 11 px cells).
    fn track(&mut self, det: Option<(f64, f64, f64, f64)>, cells: Option<f64>) -> NiclaReport {
        let balloon = self.mode == CameraMode::Balloon;
        match det {
            Some((x, y, w, h)) => {
                let (sx, sy, sw, sh) = if balloon {
                    let cells = cells
                        .unwrap_or(core::f64::consts::FRAC_PI_4 * w * h / 121.0)
                        .min(25.0);
                    let val = if cells >= 1.0 { cells + 2.0 } else { cells };
                    let v = 10.0 * val;
                    match self.smooth {
                        Some((ox, oy, ow, _)) if self.lost <= LOST_BALLOON => {
                            let nv = 0.65 * v + 0.35 * ow;
                            (0.55 * x + 0.45 * ox, 0.55 * y + 0.45 * oy, nv, nv)
                        }
                        _ => (x, y, v, v),
                    }
                } else {
                    (x, y, w, h)
                };
                self.smooth = Some((sx, sy, sw, sh));
                self.toggle = if self.toggle == 1 { 2 } else { 1 };
                self.lost = 0;
                let kind = if balloon {
                    DetectionKind::Balloon
                } else {
                    self.mode.target()
                };
                let d = Detection {
                    kind,
                    cx: sx as f32,
                    cy: sy as f32,
                    w: sw as f32,
                    h: sh as f32,
                    confidence: 1.0,
                };
                NiclaReport::from_detection(self.mode, &d, self.toggle)
            }
            None => {
                self.lost = self.lost.saturating_add(1);
                let limit = if balloon { LOST_BALLOON } else { LOST_GOAL };
                if self.lost > limit {
                    self.toggle = 0;
                    self.smooth = None;
                    NiclaReport::from_detection(self.mode, &Detection::default(), 0)
                } else {
                    // Track kept: same values, same toggle (no new-detection edge).
                    self.report
                }
            }
        }
    }
}

/// Camera position and attitude of blimp `i` in {W}.
pub(crate) fn pose(
    cfg: &CameraConfig,
    world: &World,
    i: usize,
) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let st = &world.bodies[i].state;
    let mount = UnitQuaternion::from_euler_angles(0.0, -cfg.tilt_up, 0.0);
    (st.pos + st.att * cfg.mount, st.att * mount)
}

/// Pinhole projection of a world point: (u, v, depth) if in front of the camera
/// (`f`: [`CameraConfig::focal_px`]; `att_inv`: the inverse of the camera attitude).
pub(crate) fn project_point(
    cfg: &CameraConfig,
    f: f64,
    pos: &Vector3<f64>,
    att_inv: &UnitQuaternion<f64>,
    p: &Vector3<f64>,
) -> Option<(f64, f64, f64)> {
    let c = att_inv * (p - pos);
    if c.x <= 0.05 {
        return None;
    }
    let u = cfg.width as f64 / 2.0 - f * c.y / c.x;
    let v = cfg.height as f64 / 2.0 - f * c.z / c.x;
    Some((u, v, c.x))
}

fn occluded(world: &World, i: usize, from: &Vector3<f64>, to: &Vector3<f64>, slack: f64) -> bool {
    let d = to - from;
    let dist = d.norm();
    if dist < 1e-9 {
        return false;
    }
    match world.raycast(from, &(d / dist), dist, Some(i)) {
        Some((t, Hit::Blimp(_) | Hit::Obstacle(_))) => t < dist - slack,
        _ => false,
    }
}

/// Projections of every visible balloon and hoop, nearest first. With `partial` (the
/// rendered camera) objects that overlap the image at all count, not only those whose
/// centre is on it, and hoop boxes are not clipped to the image.
/// Which objects [`visible_in`] projects.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Wanted {
    /// Balloons and hoops.
    All,
    /// Balloons only.
    Balloons,
    /// Hoops only.
    Hoops,
}

pub(crate) fn visible_in(
    cfg: &CameraConfig,
    world: &World,
    i: usize,
    partial: bool,
    wanted: Wanted,
) -> Vec<Projection> {
    let (pos, att) = pose(cfg, world, i);
    let att_inv = att.inverse();
    let (wpx, hpx) = (cfg.width as f64, cfg.height as f64);
    let f = cfg.focal_px();
    let in_frame = |u: f64, v: f64, m: f64| u >= -m && u < wpx + m && v >= -m && v < hpx + m;
    let mut out = Vec::new();
    let balloons = if wanted == Wanted::Hoops {
        &[][..]
    } else {
        &world.balloons[..]
    };
    let hoops = if wanted == Wanted::Balloons {
        &[][..]
    } else {
        &world.cfg.hoops[..]
    };
    for (k, b) in balloons.iter().enumerate() {
        let carried_by_other = b.captured_by.is_some_and(|j| j != i);
        if !(b.in_play() || carried_by_other) {
            continue;
        }
        let Some((u, v, depth)) = project_point(cfg, f, &pos, &att_inv, &b.pos) else {
            continue;
        };
        let margin = if partial { f * b.radius / depth } else { 0.0 };
        if !in_frame(u, v, margin) || occluded(world, i, &pos, &b.pos, b.radius) {
            continue;
        }
        let d = 2.0 * f * b.radius / depth;
        out.push(Projection {
            object: ObjectRef::Balloon(k),
            cx: u,
            cy: v,
            w: d,
            h: d,
            distance: (b.pos - pos).norm(),
        });
    }
    for (k, h) in hoops.iter().enumerate() {
        let Some((u, v, _)) = project_point(cfg, f, &pos, &att_inv, &h.centre) else {
            continue;
        };
        let pts: Vec<_> = h
            .outline_world()
            .iter()
            .filter_map(|p| project_point(cfg, f, &pos, &att_inv, p))
            .collect();
        if pts.len() < 3 || occluded(world, i, &pos, &h.centre, 0.05) {
            continue;
        }
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for (a, b, _) in &pts {
            x0 = x0.min(*a);
            x1 = x1.max(*a);
            y0 = y0.min(*b);
            y1 = y1.max(*b);
        }
        // Geometric: clip the box to the image, the centre must be on it. Rendered: the
        // whole outline, if any of it is on the image.
        let (cx0, cx1, cy0, cy1) = if partial {
            (x0, x1, y0, y1)
        } else {
            (x0.max(0.0), x1.min(wpx), y0.max(0.0), y1.min(hpx))
        };
        let overlaps = x1 > 0.0 && x0 < wpx && y1 > 0.0 && y0 < hpx;
        if cx1 <= cx0 || cy1 <= cy0 || !overlaps || (!partial && !in_frame(u, v, 0.0)) {
            continue;
        }
        out.push(Projection {
            object: ObjectRef::Hoop(k),
            cx: (cx0 + cx1) / 2.0,
            cy: (cy0 + cy1) / 2.0,
            w: cx1 - cx0,
            h: cy1 - cy0,
            distance: (h.centre - pos).norm(),
        });
    }
    out.sort_by(|a, b| a.distance.total_cmp(&b.distance));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::{BlimpParams, BlimpState};
    use crate::rng::stream;
    use crate::wind::WindConfig;
    use crate::world::ArenaConfig;
    use mochi_proto::ibus::IbusParser;

    fn quiet() -> CameraConfig {
        CameraConfig {
            miss: 0.0,
            false_positive: 0.0,
            pixel_noise: 0.0,
            ..CameraConfig::default()
        }
    }

    /// One balloon 3 m straight ahead of the camera.
    fn scene() -> World {
        let cfg = ArenaConfig {
            wind: WindConfig::calm(),
            balloons: 1,
            balloon_heights: (3.0, 3.0),
            ..ArenaConfig::default()
        };
        let mut w = World::new(cfg, 2);
        let b = w.balloons[0].pos;
        let cam = CameraConfig::default().mount;
        w.add_blimp(
            BlimpParams::default(),
            BlimpState::at_rest(b - Vector3::new(3.0 + cam.x, 0.0, cam.z), 0.0),
        );
        w
    }

    fn frames(bytes: &[u8]) -> Vec<NiclaReport> {
        let mut p = IbusParser::new();
        let mut out = vec![];
        p.feed_slice(bytes, |r| {
            if let Ok(f) = r {
                out.push(NiclaReport::from_frame(&f));
            }
        });
        out
    }

    #[test]
    fn balloon_ahead_projects_to_the_image_centre_with_pinhole_size() {
        let w = scene();
        let cam = Camera::new(quiet(), stream(1, 1));
        let v = cam.visible(&w, 0);
        let p = v
            .iter()
            .find(|p| p.object == ObjectRef::Balloon(0))
            .copied();
        let p = p.unwrap_or_else(|| panic!("not visible: {v:?}"));
        assert!(
            (p.cx - 120.0).abs() < 0.5 && (p.cy - 80.0).abs() < 0.5,
            "{p:?}"
        );
        let expect = 2.0 * cam.cfg.focal_px() * 0.15 / 3.0;
        assert!((p.w - expect).abs() < 0.1);
    }

    #[test]
    fn another_envelope_occludes_the_balloon() {
        let mut w = scene();
        let b = w.balloons[0].pos;
        w.add_blimp(
            BlimpParams::default(),
            BlimpState::at_rest(b - Vector3::new(1.5, 0.0, 0.064), 0.0),
        );
        let cam = Camera::new(quiet(), stream(1, 1));
        assert!(
            cam.visible(&w, 0)
                .iter()
                .all(|p| p.object != ObjectRef::Balloon(0))
        );
    }

    #[test]
    fn speaks_ibus_at_ten_hertz_with_toggling_flags() {
        let mut w = scene();
        let mut cam = Camera::new(quiet(), stream(1, 1));
        let mut bytes = vec![];
        for _ in 0..200 {
            w.t += 0.005;
            bytes.extend(cam.step(&w, 0));
        }
        let f = frames(&bytes);
        assert!((9..=11).contains(&f.len()), "{} frames in 1 s", f.len());
        for pair in f.windows(2) {
            assert!(pair[1].balloon_mode());
            assert!(pair[1].is_new_detection(&pair[0]));
        }
        let last = f[f.len() - 1];
        assert_eq!(last.dis, 9999);
        assert!((last.x_value as i32 - 120).abs() <= 1);
        // Balloon 3 m away: ~17 px across → ~3 cells → confidence mass ~ 50.
        assert!((20..120).contains(&last.w_value), "w {}", last.w_value);
    }

    #[test]
    fn honours_mode_bytes_with_the_original_rules() {
        let mut w = scene();
        // Put the blimp before the yellow circle hoop, 4 m away, facing it.
        let h = w.cfg.hoops[0].centre;
        let cam_m = CameraConfig::default().mount;
        w.bodies[0].state =
            BlimpState::at_rest(h + Vector3::new(-4.0 - cam_m.x, 0.0, -cam_m.z), 0.0);
        let mut cam = Camera::new(quiet(), stream(1, 1));
        // 0x40 in balloon mode is ignored; 0x81 from balloon mode → orange goal.
        cam.receive(&[0x40]);
        let run = |cam: &mut Camera, w: &mut World| {
            let mut bytes = vec![];
            for _ in 0..100 {
                w.t += 0.005;
                bytes.extend(cam.step(w, 0));
            }
            frames(&bytes)
        };
        let f = run(&mut cam, &mut w);
        assert!(f.iter().all(|r| r.balloon_mode()));
        cam.receive(&[0x81]);
        let f = run(&mut cam, &mut w);
        assert_eq!(cam.mode(), CameraMode::GoalOrange);
        assert!(f.iter().skip(1).all(|r| r.goal_mode()));
        // Orange mode sees no yellow hoop.
        assert!(f.iter().all(|r| !r.tracking()));
        // 0x80 → yellow: the circle hoop straight ahead is detected, dis = 8.
        cam.receive(&[0x80]);
        let f = run(&mut cam, &mut w);
        let last = f[f.len() - 1];
        assert!(last.goal_mode() && last.tracking(), "{last:?}");
        assert_eq!(last.dis, 8);
        assert!((last.x_value as i32 - 120).abs() <= 2 && (last.y_value as i32 - 80).abs() <= 2);
        let expect = 2.0 * cam.cfg.focal_px() * 0.75 / 4.0;
        assert!(
            (last.w_value as f64 - expect).abs() < 3.0,
            "{} vs {expect}",
            last.w_value
        );
        // 0x81 from goal mode is refused.
        cam.receive(&[0x81]);
        run(&mut cam, &mut w);
        assert_eq!(cam.mode(), CameraMode::GoalYellow);
    }

    #[test]
    fn misses_and_false_positives_happen_at_their_rates() {
        let mut w = World::new(
            ArenaConfig {
                wind: WindConfig::calm(),
                balloons: 0,
                ..ArenaConfig::default()
            },
            2,
        );
        w.add_blimp(
            BlimpParams::default(),
            BlimpState::at_rest(Vector3::new(10.0, 7.0, 3.0), 0.0),
        );
        let cfg = CameraConfig {
            false_positive: 0.2,
            ..quiet()
        };
        let mut cam = Camera::new(cfg, stream(1, 2));
        let mut hits = 0;
        for _ in 0..500 {
            hits += cam.detect(&w, 0).is_some() as u32;
        }
        assert!((60..140).contains(&hits), "false positives {hits}/500");
        let w2 = scene();
        let mut cam = Camera::new(
            CameraConfig {
                miss: 0.3,
                ..quiet()
            },
            stream(1, 3),
        );
        let mut seen = 0;
        for _ in 0..500 {
            seen += cam.detect(&w2, 0).is_some() as u32;
        }
        assert!((300..400).contains(&seen), "seen {seen}/500");
    }
}
