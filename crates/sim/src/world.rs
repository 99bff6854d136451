//! The arena: a 20 m × 15 m highbay with walls, obstacles, tethered target balloons, three
//! goal hoops near the ceiling, the blimps' bodies, collisions and task events.
//!
//! Frame {W}: origin at a floor corner, x along the 20 m side, y along the 15 m side, z up.

use crate::physics::{self, Actuation, BlimpParams, BlimpState};
use crate::rng::{Rng, RngExt, stream};
use crate::wind::{Jet, Wind, WindConfig};
use nalgebra::{UnitQuaternion, Vector3};

/// Restitution of blimp collisions (soft foil envelopes bounce little).
const RESTITUTION: f64 = 0.3;

/// Radius of a hoop's frame tube, m (a contact is the envelope or the net's balloon within
/// this of the hoop's outline).
pub const HOOP_TUBE: f64 = 0.02;

/// Diameter of the net's opening, m (see `docs/sim.md`: twice the target balloon's diameter).
pub const NET_DIAMETER: f64 = 0.6;

/// Outlet diameter of an AC unit's jet, m (see `docs/sim.md`).
pub const AC_OUTLET: f64 = 0.8;

/// The capture net under the gondola: a round opening facing forward (+x_B), the direction a
/// blimp charges in, with a bag behind it.
#[derive(Clone, Debug, PartialEq)]
pub struct Net {
    /// Centre of the opening, body frame, m.
    pub mouth: Vector3<f64>,
    /// Diameter of the opening, m.
    pub diameter: f64,
    /// Depth of the bag behind the opening, m.
    pub depth: f64,
}

impl Default for Net {
    fn default() -> Self {
        Self {
            mouth: Vector3::new(0.55, 0.0, -0.62),
            diameter: NET_DIAMETER,
            depth: 0.3,
        }
    }
}

impl Net {
    /// Where a caught balloon sits, body frame: in the middle of the bag.
    pub fn pocket(&self) -> Vector3<f64> {
        self.mouth - Vector3::x() * (0.5 * self.depth)
    }

    /// Whether a balloon of `radius` centred at `pos` is in a net whose opening is centred
    /// at `mouth` facing `axis` (unit; both {W}): the whole balloon fits through the
    /// opening (its centre within `diameter/2 − radius` of the axis) and its centre is past
    /// the opening, inside the bag.
    pub fn holds(
        &self,
        mouth: &Vector3<f64>,
        axis: &Vector3<f64>,
        pos: &Vector3<f64>,
        radius: f64,
    ) -> bool {
        let d = pos - mouth;
        let s = d.dot(axis);
        let slack = 0.5 * self.diameter - radius;
        if s > 0.0 || s < -self.depth || slack <= 0.0 {
            return false;
        }
        d.norm_squared() - s * s <= slack * slack
    }
}

/// An axis-aligned box obstacle (a column, an AC unit, a cable tray).
#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    /// Name, for events and logs.
    pub name: String,
    /// Minimum corner, m.
    pub min: Vector3<f64>,
    /// Maximum corner, m.
    pub max: Vector3<f64>,
}

/// Shape of a goal hoop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HoopShape {
    /// A circle of this radius, m.
    Circle {
        /// Radius, m.
        radius: f64,
    },
    /// A rectangle of these half extents (horizontal, vertical), m.
    Rectangle {
        /// Half width, m.
        half_w: f64,
        /// Half height, m.
        half_h: f64,
    },
    /// An equilateral triangle (apex up) of this side, m.
    Triangle {
        /// Side length, m.
        side: f64,
    },
}

impl HoopShape {
    /// Radius of the circle that encloses the shape, m.
    pub fn outer_radius(&self) -> f64 {
        match *self {
            HoopShape::Circle { radius } => radius,
            HoopShape::Rectangle { half_w, half_h } => (half_w * half_w + half_h * half_h).sqrt(),
            HoopShape::Triangle { side } => side / 3f64.sqrt(),
        }
    }

    /// Whether the point (u, v) of the hoop's plane (relative to the centre) is inside the
    /// outline.
    pub fn contains(&self, u: f64, v: f64) -> bool {
        match *self {
            HoopShape::Circle { radius } => u * u + v * v < radius * radius,
            HoopShape::Rectangle { half_w, half_h } => u.abs() < half_w && v.abs() < half_h,
            HoopShape::Triangle { side } => {
                let p = triangle(side);
                (0..3).all(|k| {
                    let (a, b) = (p[k], p[(k + 1) % 3]);
                    (b.0 - a.0) * (v - a.1) - (b.1 - a.1) * (u - a.0) > 0.0
                })
            }
        }
    }

    /// Distance in the hoop's plane from (u, v) to the outline (the frame), m.
    pub fn rim_distance(&self, u: f64, v: f64) -> f64 {
        match *self {
            HoopShape::Circle { radius } => ((u * u + v * v).sqrt() - radius).abs(),
            HoopShape::Rectangle { half_w, half_h } => {
                let (du, dv) = (u.abs() - half_w, v.abs() - half_h);
                if du < 0.0 && dv < 0.0 {
                    (-du).min(-dv)
                } else {
                    (du.max(0.0).powi(2) + dv.max(0.0).powi(2)).sqrt()
                }
            }
            HoopShape::Triangle { side } => {
                let p = triangle(side);
                (0..3)
                    .map(|k| segment_distance((u, v), p[k], p[(k + 1) % 3]))
                    .fold(f64::INFINITY, f64::min)
            }
        }
    }

    /// Outline in the hoop's plane (u horizontal, v up), relative to the centre, m.
    pub fn outline(&self) -> Vec<(f64, f64)> {
        match *self {
            HoopShape::Circle { radius } => unit_16gon()
                .iter()
                .map(|&(c, s)| (radius * c, radius * s))
                .collect(),
            HoopShape::Rectangle { half_w, half_h } => {
                vec![
                    (-half_w, -half_h),
                    (half_w, -half_h),
                    (half_w, half_h),
                    (-half_w, half_h),
                ]
            }
            HoopShape::Triangle { side } => triangle(side).to_vec(),
        }
    }
}

/// Vertices of the apex-up equilateral triangle of `side`, counter-clockwise.
fn triangle(side: f64) -> [(f64, f64); 3] {
    let r = side / 3f64.sqrt();
    core::array::from_fn(|k| {
        let a = core::f64::consts::FRAC_PI_2 + core::f64::consts::TAU * k as f64 / 3.0;
        (r * a.cos(), r * a.sin())
    })
}

/// Distance from `p` to the segment `a`–`b` (plane points).
fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (ex, ey) = (b.0 - a.0, b.1 - a.1);
    let len2 = ex * ex + ey * ey;
    let t = if len2 > 0.0 {
        (((p.0 - a.0) * ex + (p.1 - a.1) * ey) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((p.0 - a.0 - t * ex).powi(2) + (p.1 - a.1 - t * ey).powi(2)).sqrt()
}

/// The 16 vertices of the unit circle's 16-gon, (cos, sin), computed once (the cameras ask
/// for hoop outlines at every frame).
fn unit_16gon() -> &'static [(f64, f64); 16] {
    static GON: std::sync::OnceLock<[(f64, f64); 16]> = std::sync::OnceLock::new();
    GON.get_or_init(|| {
        core::array::from_fn(|k| {
            let a = core::f64::consts::TAU * k as f64 / 16.0;
            (a.cos(), a.sin())
        })
    })
}

/// Colour of a hoop's retro-reflective tape (the camera's goal modes 0x80 / 0x81).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HoopColour {
    /// Yellow tape (camera mode 0x80).
    Yellow,
    /// Orange tape (camera mode 0x81).
    Orange,
}

/// A goal hoop hanging from the ceiling.
#[derive(Clone, Debug, PartialEq)]
pub struct Hoop {
    /// Shape and size.
    pub shape: HoopShape,
    /// Tape colour.
    pub colour: HoopColour,
    /// Centre, m.
    pub centre: Vector3<f64>,
    /// Direction the hoop's opening faces (yaw of its normal), rad.
    pub facing: f64,
}

impl Hoop {
    /// Unit normal of the hoop's plane.
    pub fn normal(&self) -> Vector3<f64> {
        Vector3::new(self.facing.cos(), self.facing.sin(), 0.0)
    }
    /// Unit horizontal in-plane axis.
    pub fn u_axis(&self) -> Vector3<f64> {
        Vector3::new(-self.facing.sin(), self.facing.cos(), 0.0)
    }
    /// Whether a sphere at `c` of radius `r` touches this hoop's frame (within
    /// [`HOOP_TUBE`]) or passes through it (its centre inside the outline, the sphere across
    /// the hoop's plane).
    pub fn touched_or_passed(&self, c: &Vector3<f64>, r: f64) -> bool {
        let d = c - self.centre;
        let along = d.dot(&self.normal());
        if along.abs() > r + HOOP_TUBE {
            return false;
        }
        let (u, v) = (d.dot(&self.u_axis()), d.z);
        let reach = r + HOOP_TUBE;
        let rim = self.shape.rim_distance(u, v);
        along * along + rim * rim < reach * reach || (along.abs() < r && self.shape.contains(u, v))
    }

    /// Outline points in {W}.
    pub fn outline_world(&self) -> Vec<Vector3<f64>> {
        let u = self.u_axis();
        let v = Vector3::z();
        self.shape
            .outline()
            .into_iter()
            .map(|(a, b)| self.centre + u * a + v * b)
            .collect()
    }
}

/// A target balloon tied to a weight on the floor.
#[derive(Clone, Debug, PartialEq)]
pub struct Balloon {
    /// Anchor (the weight) on the floor, m.
    pub anchor: Vector3<f64>,
    /// Tether length, m: the balloon floats about this high.
    pub tether: f64,
    /// Radius, m.
    pub radius: f64,
    /// Current centre, m.
    pub pos: Vector3<f64>,
    /// Blimp carrying it, if captured.
    pub captured_by: Option<usize>,
    /// Seconds until it reappears at its anchor after a delivery (None: in play).
    pub respawn_in: Option<f64>,
}

impl Balloon {
    /// In the arena and not carried or delivered.
    pub fn in_play(&self) -> bool {
        self.captured_by.is_none() && self.respawn_in.is_none()
    }
}

/// Which wall (or floor, ceiling) of the arena.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Wall {
    /// x = 0.
    West,
    /// x = size_x.
    East,
    /// y = 0.
    South,
    /// y = size_y.
    North,
    /// z = 0.
    Floor,
    /// z = ceiling.
    Ceiling,
}

/// Something that happened in the arena.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// A balloon entered a blimp's net.
    Capture {
        /// Time, s.
        t: f64,
        /// Blimp index.
        blimp: usize,
        /// Balloon index.
        balloon: usize,
    },
    /// A blimp carrying a balloon touched or passed through a hoop.
    Delivery {
        /// Time, s.
        t: f64,
        /// Blimp index.
        blimp: usize,
        /// Balloon index.
        balloon: usize,
        /// Hoop index.
        hoop: usize,
    },
    /// A delivered balloon is back at its anchor.
    BalloonRespawn {
        /// Time, s.
        t: f64,
        /// Balloon index.
        balloon: usize,
    },
    /// Two blimps touched (start of contact).
    BlimpCollision {
        /// Time, s.
        t: f64,
        /// Lower blimp index.
        a: usize,
        /// Higher blimp index.
        b: usize,
        /// Closing speed, m/s.
        speed: f64,
    },
    /// A blimp touched a wall, the floor or the ceiling (start of contact).
    WallCollision {
        /// Time, s.
        t: f64,
        /// Blimp index.
        blimp: usize,
        /// Which wall.
        wall: Wall,
    },
    /// A blimp touched an obstacle (start of contact).
    ObstacleCollision {
        /// Time, s.
        t: f64,
        /// Blimp index.
        blimp: usize,
        /// Obstacle index.
        obstacle: usize,
    },
}

/// Arena configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct ArenaConfig {
    /// Length along x, m.
    pub size_x: f64,
    /// Width along y, m.
    pub size_y: f64,
    /// Ceiling height, m.
    pub ceiling: f64,
    /// Box obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Goal hoops.
    pub hoops: Vec<Hoop>,
    /// Number of target balloons, placed in the central `balloon_area` square.
    pub balloons: usize,
    /// Side of the central square holding the balloons, m.
    pub balloon_area: f64,
    /// Range of balloon heights (tether lengths), m.
    pub balloon_heights: (f64, f64),
    /// Balloon radius, m.
    pub balloon_radius: f64,
    /// Side of the central square the blimps start in, m.
    pub start_area: f64,
    /// Range of heights a blimp is put back at when it is redeployed during a run, m. A blimp
    /// is launched on the floor ([`World::spawn_blimp`]).
    pub start_heights: (f64, f64),
    /// Seconds before a delivered balloon reappears at its anchor (the paper's human reset).
    pub respawn_after: f64,
    /// The capture net every blimp carries.
    pub net: Net,
    /// The hall's air (the AC units' jets are placed with their boxes in `obstacles`).
    pub wind: WindConfig,
}

impl Default for ArenaConfig {
    fn default() -> Self {
        let ceiling = 12.0;
        let hz = ceiling - 3.0;
        Self {
            size_x: 20.0,
            size_y: 15.0,
            ceiling,
            obstacles: vec![
                Obstacle {
                    name: "column-west".into(),
                    min: Vector3::new(4.0, 3.0, 0.0),
                    max: Vector3::new(4.4, 3.4, ceiling),
                },
                Obstacle {
                    name: "column-east".into(),
                    min: Vector3::new(15.6, 11.6, 0.0),
                    max: Vector3::new(16.0, 12.0, ceiling),
                },
                Obstacle {
                    name: "ac-unit".into(),
                    min: Vector3::new(1.0, 12.5, ceiling - 1.2),
                    max: Vector3::new(3.0, 15.0, ceiling),
                },
                Obstacle {
                    name: "ac-unit-wall".into(),
                    min: Vector3::new(0.0, 1.5, 2.4),
                    max: Vector3::new(0.6, 3.0, 3.6),
                },
            ],
            hoops: vec![
                Hoop {
                    shape: HoopShape::Circle { radius: 0.75 },
                    colour: HoopColour::Yellow,
                    centre: Vector3::new(18.0, 4.0, hz),
                    facing: core::f64::consts::PI,
                },
                Hoop {
                    shape: HoopShape::Rectangle {
                        half_w: 0.75,
                        half_h: 0.6,
                    },
                    colour: HoopColour::Yellow,
                    centre: Vector3::new(18.0, 7.5, hz),
                    facing: core::f64::consts::PI,
                },
                Hoop {
                    shape: HoopShape::Triangle { side: 1.7 },
                    colour: HoopColour::Yellow,
                    centre: Vector3::new(18.0, 11.0, hz),
                    facing: core::f64::consts::PI,
                },
            ],
            balloons: 8,
            balloon_area: 5.0,
            balloon_heights: (1.5, 4.0),
            balloon_radius: 0.15,
            start_area: 10.0,
            start_heights: (1.5, 3.0),
            respawn_after: 5.0,
            net: Net::default(),
            // The ceiling unit throws its air south and 30° down into the hall, the wall unit
            // east across it at 3 m (docs/sim.md: positions assumed, the paper gives none).
            wind: WindConfig {
                jets: vec![
                    Jet::new(
                        Vector3::new(2.0, 12.5, ceiling - 0.6),
                        Vector3::new(0.0, -(30f64.to_radians().cos()), -0.5),
                        AC_OUTLET,
                    ),
                    Jet::new(Vector3::new(0.6, 2.25, 3.0), Vector3::x(), AC_OUTLET),
                ],
                ..WindConfig::default()
            },
        }
    }
}

/// One blimp's body in the arena.
#[derive(Clone, Debug)]
pub struct Body {
    /// Model constants.
    pub params: BlimpParams,
    /// Dynamic state.
    pub state: BlimpState,
    /// Actuation applied over the next steps.
    pub cmd: Actuation,
    /// Balloon carried, if any.
    pub carrying: Option<usize>,
}

/// The arena and everything in it.
#[derive(Clone, Debug)]
pub struct World {
    /// Configuration.
    pub cfg: ArenaConfig,
    /// Simulated time, s.
    pub t: f64,
    /// Blimp bodies.
    pub bodies: Vec<Body>,
    /// Target balloons.
    pub balloons: Vec<Balloon>,
    /// The wind field.
    pub wind: Wind,
    events: Vec<Event>,
    contacts: Contacts,
    /// Envelope centres, current after the collision pass.
    centres: Vec<Vector3<f64>>,
    /// Each blimp's net opening of this step (after the collision pass): centre and axis,
    /// {W}.
    nets: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Wind held at each blimp's envelope and at each balloon since the last sample.
    wind_bodies: Vec<Vector3<f64>>,
    wind_balloons: Vec<Vector3<f64>>,
    /// Steps since the wind was last sampled, modulo [`WIND_EVERY`].
    wind_due: u32,
    /// Wind samples taken (balloons are sampled on every fourth).
    wind_samples: u32,
    rng: Rng,
}

/// The world samples the wind every this many steps and holds it in between.
pub const WIND_EVERY: u32 = 8;

/// Which contacts are ongoing (blimp pairs, blimp–wall, blimp–obstacle), so that only the
/// start of a contact is an event. Dense tables grown on demand (a set lookup per pair and
/// step was a measurable share of the world step).
#[derive(Clone, Debug, Default)]
struct Contacts {
    /// `[kind][i]` → touching flags of blimp i against j (kind 0: blimps, 1: walls,
    /// 2: obstacles).
    rows: [Vec<Vec<bool>>; 3],
    /// `[kind][i]`: blimp i had some contact of this kind after the last pass.
    any: [Vec<bool>; 3],
    /// Scratch for the blimp–blimp pass.
    scratch: Vec<bool>,
}

impl Contacts {
    /// Whether blimp `i`'s contacts of `kind` need a pass (something touches now or did
    /// before); records `any_now` for the next step.
    #[inline]
    fn pass_needed(&mut self, kind: usize, i: usize, any_now: bool) -> bool {
        let any = &mut self.any[kind];
        if any.len() <= i {
            any.resize(i + 1, false);
        }
        let was = std::mem::replace(&mut any[i], any_now);
        any_now || was
    }

    /// Records whether contact `(kind, i, j)` is on; true when it just started.
    #[inline]
    fn edge(&mut self, kind: usize, i: usize, j: usize, touching: bool) -> bool {
        let rows = &mut self.rows[kind];
        if !touching {
            if let Some(c) = rows.get_mut(i).and_then(|r| r.get_mut(j)) {
                *c = false;
            }
            return false;
        }
        if rows.len() <= i {
            rows.resize_with(i + 1, Vec::new);
        }
        let row = &mut rows[i];
        if row.len() <= j {
            row.resize(j + 1, false);
        }
        !std::mem::replace(&mut row[j], true)
    }
}

/// A ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Hit {
    /// A wall of the arena.
    Wall(Wall),
    /// An obstacle.
    Obstacle(usize),
    /// Another blimp's envelope.
    Blimp(usize),
}

/// Height of the centre of mass of a blimp resting on the floor, m: its gondola's bottom
/// (the contact point of the floor check in [`World::step`]) just touches the floor.
pub fn launch_height(p: &BlimpParams) -> f64 {
    p.arm_drop + GONDOLA_CLEARANCE
}

/// How far the gondola's bottom hangs below the motor arms, m.
const GONDOLA_CLEARANCE: f64 = 0.05;

impl World {
    /// A new arena; balloons and the wind field are drawn from `seed`.
    pub fn new(cfg: ArenaConfig, seed: u64) -> Self {
        let mut rng = stream(seed, 1);
        let cx = cfg.size_x / 2.0;
        let cy = cfg.size_y / 2.0;
        let mut balloons = Vec::new();
        for _ in 0..cfg.balloons {
            let h = cfg.balloon_area / 2.0;
            let anchor = Vector3::new(cx + rng.range(-h, h), cy + rng.range(-h, h), 0.0);
            let tether = rng.range(cfg.balloon_heights.0, cfg.balloon_heights.1);
            balloons.push(Balloon {
                anchor,
                tether,
                radius: cfg.balloon_radius,
                pos: anchor + Vector3::new(0.0, 0.0, tether),
                captured_by: None,
                respawn_in: None,
            });
        }
        let wind = Wind::new(cfg.wind.clone(), stream(seed, 2));
        Self {
            cfg,
            t: 0.0,
            bodies: Vec::new(),
            balloons,
            wind,
            events: Vec::new(),
            contacts: Contacts::default(),
            centres: Vec::new(),
            nets: Vec::new(),
            wind_bodies: Vec::new(),
            wind_balloons: Vec::new(),
            wind_due: 0,
            wind_samples: 0,
            rng,
        }
    }

    /// Adds a blimp at a random free spot of the central start square, resting on the floor
    /// (where an operator switches it on, so its barometer is zeroed there and its heights
    /// are heights above the floor); returns its index.
    pub fn spawn_blimp(&mut self, params: BlimpParams) -> usize {
        let h = self.cfg.start_area / 2.0;
        let (cx, cy) = (self.cfg.size_x / 2.0, self.cfg.size_y / 2.0);
        let z = launch_height(&params);
        let mut best = None;
        for _ in 0..200 {
            let p = Vector3::new(cx + self.rng.range(-h, h), cy + self.rng.range(-h, h), z);
            let free = self
                .bodies
                .iter()
                .all(|b| (b.state.pos - p).norm() > 2.0 * b.params.radius + 0.1);
            best = Some(p);
            if free {
                break;
            }
        }
        let pos = best.unwrap_or(Vector3::new(cx, cy, z));
        let yaw = self
            .rng
            .range(-core::f64::consts::PI, core::f64::consts::PI);
        self.add_blimp(params, BlimpState::at_rest(pos, yaw))
    }

    /// Adds a blimp in a given state; returns its index.
    pub fn add_blimp(&mut self, params: BlimpParams, state: BlimpState) -> usize {
        self.bodies.push(Body {
            params,
            state,
            cmd: Actuation::default(),
            carrying: None,
        });
        self.bodies.len() - 1
    }

    /// Takes the events since the last call.
    pub fn drain_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    /// Centre of blimp `i`'s net opening and the direction it faces, {W}.
    pub fn net_mouth(&self, i: usize) -> (Vector3<f64>, Vector3<f64>) {
        let b = &self.bodies[i];
        (
            b.state.pos + b.state.att * self.cfg.net.mouth,
            b.state.att * Vector3::x(),
        )
    }

    /// Where blimp `i` holds a caught balloon, {W}.
    pub fn net_centre(&self, i: usize) -> Vector3<f64> {
        let b = &self.bodies[i];
        b.state.pos + b.state.att * self.cfg.net.pocket()
    }

    /// Advances the whole arena by `dt` seconds.
    ///
    /// The wind is sampled every [`WIND_EVERY`] steps (25 Hz at the twin's 200 Hz) and held
    /// in between: its gusts change over seconds and metres, so the held value differs from
    /// a fresh one by millimetres per second, while the samples were the largest single cost
    /// of the world step.
    pub fn step(&mut self, dt: f64) {
        let sample_wind = self.wind_due == 0 || self.wind_bodies.len() != self.bodies.len();
        if sample_wind {
            self.wind.advance(dt * f64::from(WIND_EVERY));
            self.wind_bodies.clear();
            self.wind_bodies.extend(
                self.bodies
                    .iter()
                    .map(|b| self.wind.at(&b.state.balloon_centre(&b.params))),
            );
            self.wind_due = 0;
            self.wind_samples = self.wind_samples.wrapping_add(1);
        }
        for (b, w) in self.bodies.iter_mut().zip(&self.wind_bodies) {
            physics::step(&b.params, &mut b.state, &b.cmd, w, &Vector3::zeros(), dt);
        }
        self.t += dt;
        self.collide();
        self.move_balloons(dt);
        self.task_events();
        self.wind_due = (self.wind_due + 1) % WIND_EVERY;
    }

    /// The wind at blimp `i`'s envelope as the last step used it (held between samples).
    pub fn wind_at_blimp(&self, i: usize) -> Option<Vector3<f64>> {
        self.wind_bodies.get(i).copied()
    }

    // `i` indexes the bodies, their centres and the contact tables alike.
    #[allow(clippy::needless_range_loop)]
    fn collide(&mut self) {
        let t = self.t;
        let n = self.bodies.len();
        // Blimp–blimp. Envelope centres are computed once and again only for a blimp that
        // was pushed (exactly what computing them per pair gives).
        let mut centres = std::mem::take(&mut self.centres);
        centres.clear();
        centres.extend(
            self.bodies
                .iter()
                .map(|b| b.state.balloon_centre(&b.params)),
        );
        // A pair's contact flag can only be on if both blimps had some blimp contact after
        // the last step: other pairs that do not touch now need no bookkeeping.
        let mut had = std::mem::take(&mut self.contacts.any[0]);
        had.resize(n, false);
        let mut has = std::mem::take(&mut self.contacts.scratch);
        has.clear();
        has.resize(n, false);
        for i in 0..n {
            for j in (i + 1)..n {
                let (ci, cj) = (centres[i], centres[j]);
                let rsum = self.bodies[i].params.radius + self.bodies[j].params.radius;
                let d = cj - ci;
                // Square first: a sqrt per pair only for pairs that touch.
                let touching = d.norm_squared() < rsum * rsum;
                let mut speed = 0.0;
                if touching {
                    let dist = d.norm();
                    let nrm = if dist > 1e-9 { d / dist } else { Vector3::x() };
                    let pen = rsum - dist;
                    self.bodies[i].state.pos -= nrm * (pen / 2.0);
                    self.bodies[j].state.pos += nrm * (pen / 2.0);
                    let vrel = (self.bodies[j].state.vel - self.bodies[i].state.vel).dot(&nrm);
                    if vrel < 0.0 {
                        speed = -vrel;
                        let jimp = -(1.0 + RESTITUTION) * vrel / 2.0;
                        self.bodies[i].state.vel -= nrm * jimp;
                        self.bodies[j].state.vel += nrm * jimp;
                    }
                    for k in [i, j] {
                        centres[k] = self.bodies[k].state.balloon_centre(&self.bodies[k].params);
                    }
                }
                if touching {
                    has[i] = true;
                    has[j] = true;
                }
                if (touching || (had[i] && had[j])) && self.contacts.edge(0, i, j, touching) {
                    self.events.push(Event::BlimpCollision {
                        t,
                        a: i,
                        b: j,
                        speed,
                    });
                }
            }
        }
        self.contacts.any[0] = has;
        self.contacts.scratch = had;
        // Walls, floor, ceiling, obstacles (wall events before obstacle events, per blimp).
        let mut obstacle_events = Vec::new();
        for i in 0..n {
            let (sx, sy, ceil) = (self.cfg.size_x, self.cfg.size_y, self.cfg.ceiling);
            let b = &mut self.bodies[i];
            let r = b.params.radius;
            // Exact: the pair pass keeps `centres` current.
            let c = centres[i];
            let bottom = b.state.pos.z - b.params.arm_drop - GONDOLA_CLEARANCE;
            let checks = [
                (Wall::West, r - c.x, Vector3::x()),
                (Wall::East, c.x + r - sx, -Vector3::x()),
                (Wall::South, r - c.y, Vector3::y()),
                (Wall::North, c.y + r - sy, -Vector3::y()),
                (Wall::Floor, -bottom, Vector3::z()),
                (Wall::Ceiling, c.z + r - ceil, -Vector3::z()),
            ];
            let mut touched = [(Wall::West, false); 6];
            for (slot, (wall, pen, nrm)) in touched.iter_mut().zip(checks) {
                let touching = pen > 0.0;
                if touching {
                    b.state.pos += nrm * pen;
                    let vn = b.state.vel.dot(&nrm);
                    if vn < 0.0 {
                        b.state.vel -= nrm * ((1.0 + RESTITUTION) * vn);
                    }
                }
                *slot = (wall, touching);
            }
            let mut c = if touched.iter().any(|&(_, on)| on) {
                b.state.balloon_centre(&b.params)
            } else {
                c
            };
            // Obstacles touching now (the first 64; any further ones are tracked one by one).
            let mut obstacles_on = 0u64;
            for (k, o) in self.cfg.obstacles.iter().enumerate() {
                let b = &mut self.bodies[i];
                let q = Vector3::new(
                    c.x.clamp(o.min.x, o.max.x),
                    c.y.clamp(o.min.y, o.max.y),
                    c.z.clamp(o.min.z, o.max.z),
                );
                let d = c - q;
                let touching = d.norm_squared() < r * r;
                if touching {
                    let dist = d.norm();
                    let nrm = if dist > 1e-9 { d / dist } else { Vector3::z() };
                    b.state.pos += nrm * (r - dist);
                    let vn = b.state.vel.dot(&nrm);
                    if vn < 0.0 {
                        b.state.vel -= nrm * ((1.0 + RESTITUTION) * vn);
                    }
                    c = b.state.balloon_centre(&b.params);
                }
                if k >= 64 {
                    if self.contacts.edge(2, i, k, touching) {
                        obstacle_events.push(Event::ObstacleCollision {
                            t,
                            blimp: i,
                            obstacle: k,
                        });
                    }
                } else if touching {
                    obstacles_on |= 1 << k;
                }
            }
            centres[i] = c;
            // Contact bookkeeping only for a blimp touching something now or before (most
            // blimps touch nothing most of the time).
            let walls_on = touched.iter().any(|&(_, on)| on);
            if self.contacts.pass_needed(1, i, walls_on) {
                for (wall, touching) in touched {
                    if self.contacts.edge(1, i, wall as usize, touching) {
                        self.events.push(Event::WallCollision { t, blimp: i, wall });
                    }
                }
            }
            if self.contacts.pass_needed(2, i, obstacles_on != 0) {
                let first = self.cfg.obstacles.len().min(64);
                for k in 0..first {
                    if self.contacts.edge(2, i, k, obstacles_on >> k & 1 == 1) {
                        obstacle_events.push(Event::ObstacleCollision {
                            t,
                            blimp: i,
                            obstacle: k,
                        });
                    }
                }
                obstacle_events.sort_by_key(|e| match e {
                    Event::ObstacleCollision { obstacle, .. } => *obstacle,
                    _ => 0,
                });
            }
            self.events.append(&mut obstacle_events);
        }
        self.centres = centres;
    }

    fn move_balloons(&mut self, dt: f64) {
        let t = self.t;
        let follow = 1.0 - (-dt).exp();
        // Net openings: computed once per step, used by `task_events` too (nothing moves the
        // blimps in between).
        let mut nets = std::mem::take(&mut self.nets);
        nets.clear();
        nets.extend((0..self.bodies.len()).map(|i| self.net_mouth(i)));
        let back = 0.5 * self.cfg.net.depth;
        // Envelope centres: `collide` leaves them current.
        let centres = &self.centres;
        // Tethered balloons only lean with the wind (through a 1 s lag): every fourth wind
        // sample is plenty (6.25 Hz).
        let sample_wind = (self.wind_due == 0 && self.wind_samples.is_multiple_of(4))
            || self.wind_balloons.len() != self.balloons.len();
        if sample_wind {
            self.wind_balloons.clear();
            self.wind_balloons
                .extend(self.balloons.iter().map(|bl| self.wind.at(&bl.pos)));
        }
        for (k, bl) in self.balloons.iter_mut().enumerate() {
            if let Some(left) = bl.respawn_in.as_mut() {
                *left -= dt;
                if *left <= 0.0 {
                    bl.respawn_in = None;
                    bl.pos = bl.anchor + Vector3::new(0.0, 0.0, bl.tether);
                    self.events.push(Event::BalloonRespawn { t, balloon: k });
                }
                continue;
            }
            if let Some(i) = bl.captured_by {
                let (mouth, axis) = nets[i];
                bl.pos = mouth - axis * back;
                continue;
            }
            // Tethered: the balloon leans with the wind (drag against net lift, ~1:10) and
            // follows that equilibrium with a 1 s lag.
            let w = self.wind_balloons[k];
            let lean = Vector3::new(w.x * w.x.abs() * 0.6, w.y * w.y.abs() * 0.6, 1.0).normalize();
            let target = bl.anchor + lean * bl.tether;
            bl.pos += (target - bl.pos) * follow;
            // Pushed aside by envelopes.
            for (b, &c) in self.bodies.iter().zip(centres) {
                let d = bl.pos - c;
                let min = b.params.radius + bl.radius;
                if d.norm_squared() < min * min {
                    let dist = d.norm();
                    if dist > 1e-9 {
                        bl.pos = c + d / dist * min;
                    }
                }
            }
        }
        self.nets = nets;
    }

    fn task_events(&mut self) {
        let t = self.t;
        // Captures.
        for i in 0..self.bodies.len() {
            if self.bodies[i].carrying.is_some() {
                continue;
            }
            let (mouth, axis) = self.nets[i];
            let net = &self.cfg.net;
            let found = self
                .balloons
                .iter()
                .position(|bl| bl.in_play() && net.holds(&mouth, &axis, &bl.pos, bl.radius));
            if let Some(k) = found {
                self.balloons[k].captured_by = Some(i);
                self.bodies[i].carrying = Some(k);
                self.events.push(Event::Capture {
                    t,
                    blimp: i,
                    balloon: k,
                });
            }
        }
        // Deliveries (the paper's rule): a blimp with a balloon in its net makes contact with
        // a hoop or passes through it; the blimp is its envelope and the balloon it carries.
        for i in 0..self.bodies.len() {
            let Some(k) = self.bodies[i].carrying else {
                continue;
            };
            let c = self.bodies[i].state.balloon_centre(&self.bodies[i].params);
            let r = self.bodies[i].params.radius;
            let (held, held_r) = (self.balloons[k].pos, self.balloons[k].radius);
            let hoop = self
                .cfg
                .hoops
                .iter()
                .position(|h| h.touched_or_passed(&c, r) || h.touched_or_passed(&held, held_r));
            if let Some(h) = hoop {
                self.bodies[i].carrying = None;
                let bl = &mut self.balloons[k];
                bl.captured_by = None;
                bl.respawn_in = Some(self.cfg.respawn_after.max(1e-3));
                self.events.push(Event::Delivery {
                    t,
                    blimp: i,
                    balloon: k,
                    hoop: h,
                });
            }
        }
    }

    /// First thing a ray from `origin` along unit `dir` hits within `max` m, ignoring blimp
    /// `skip`'s own envelope.
    pub fn raycast(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        max: f64,
        skip: Option<usize>,
    ) -> Option<(f64, Hit)> {
        let mut best: Option<(f64, Hit)> = None;
        let mut consider = |d: f64, h: Hit| {
            if d >= 0.0 && d <= max && best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, h));
            }
        };
        let planes = [
            (Wall::West, 0, 0.0),
            (Wall::East, 0, self.cfg.size_x),
            (Wall::South, 1, 0.0),
            (Wall::North, 1, self.cfg.size_y),
            (Wall::Floor, 2, 0.0),
            (Wall::Ceiling, 2, self.cfg.ceiling),
        ];
        for (w, ax, v) in planes {
            if dir[ax].abs() > 1e-12 {
                let d = (v - origin[ax]) / dir[ax];
                if d > 0.0 {
                    consider(d, Hit::Wall(w));
                }
            }
        }
        for (k, o) in self.cfg.obstacles.iter().enumerate() {
            if let Some(d) = ray_box(origin, dir, &o.min, &o.max) {
                consider(d, Hit::Obstacle(k));
            }
        }
        for (i, b) in self.bodies.iter().enumerate() {
            if Some(i) == skip {
                continue;
            }
            // Cheap reject first: the envelope lies inside a sphere of radius r + l about
            // the body origin (l: centre-of-buoyancy offset), no rotation needed.
            let (r, l) = (b.params.radius, b.params.cob_height.abs());
            let oc = origin - b.state.pos;
            let (bb, cc) = (oc.dot(dir), oc.norm_squared() - (r + l) * (r + l));
            if bb * bb < cc || (bb > 0.0 && cc > 0.0) {
                continue;
            }
            if let Some(d) = ray_sphere(
                origin,
                dir,
                &b.state.balloon_centre(&b.params),
                b.params.radius,
            ) {
                consider(d, Hit::Blimp(i));
            }
        }
        best
    }

    /// Attitude of blimp `i`.
    pub fn attitude(&self, i: usize) -> UnitQuaternion<f64> {
        self.bodies[i].state.att
    }
}

/// Distance along a ray to a sphere, if hit (from outside).
pub fn ray_sphere(o: &Vector3<f64>, d: &Vector3<f64>, c: &Vector3<f64>, r: f64) -> Option<f64> {
    let oc = o - c;
    let b = oc.dot(d);
    let cc = oc.norm_squared() - r * r;
    let disc = b * b - cc;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let t0 = -b - s;
    let t1 = -b + s;
    if t0 >= 0.0 {
        Some(t0)
    } else if t1 >= 0.0 && cc > 0.0 {
        Some(t1)
    } else {
        None
    }
}

/// Distance along a ray to an axis-aligned box (slab method), if hit.
pub fn ray_box(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    min: &Vector3<f64>,
    max: &Vector3<f64>,
) -> Option<f64> {
    let mut t0 = 0.0f64;
    let mut t1 = f64::INFINITY;
    for ax in 0..3 {
        if d[ax].abs() < 1e-12 {
            if o[ax] < min[ax] || o[ax] > max[ax] {
                return None;
            }
        } else {
            let a = (min[ax] - o[ax]) / d[ax];
            let b = (max[ax] - o[ax]) / d[ax];
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
            if t0 > t1 {
                return None;
            }
        }
    }
    Some(t0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calm_world() -> World {
        let cfg = ArenaConfig {
            wind: WindConfig::calm(),
            ..ArenaConfig::default()
        };
        World::new(cfg, 3)
    }

    fn run(w: &mut World, secs: f64) -> Vec<Event> {
        let mut ev = vec![];
        for _ in 0..(secs * 200.0) as usize {
            w.step(0.005);
            ev.extend(w.drain_events());
        }
        ev
    }

    #[test]
    fn balloons_sit_in_the_central_square_and_hoops_near_the_ceiling() {
        let w = World::new(
            ArenaConfig {
                balloons: 30,
                ..ArenaConfig::default()
            },
            9,
        );
        for b in &w.balloons {
            assert!((7.5..=12.5).contains(&b.anchor.x) && (5.0..=10.0).contains(&b.anchor.y));
            assert!((1.5..=4.0).contains(&b.pos.z));
        }
        let shapes: Vec<_> = w
            .cfg
            .hoops
            .iter()
            .map(|h| std::mem::discriminant(&h.shape))
            .collect();
        assert_eq!(shapes.len(), 3);
        assert!(shapes[0] != shapes[1] && shapes[1] != shapes[2] && shapes[0] != shapes[2]);
        for h in &w.cfg.hoops {
            assert!(h.centre.z > w.cfg.ceiling - 4.0);
            // The paper: "three yellow retroreflective hoops".
            assert_eq!(h.colour, HoopColour::Yellow);
        }
    }

    #[test]
    fn blimps_collide_and_bounce() {
        let mut w = calm_world();
        let p = BlimpParams::default();
        let a = w.add_blimp(
            p.clone(),
            BlimpState::at_rest(Vector3::new(8.0, 2.0, 5.0), 0.0),
        );
        let b = w.add_blimp(p, BlimpState::at_rest(Vector3::new(10.0, 2.0, 5.0), 0.0));
        w.bodies[a].state.vel.x = 0.5;
        w.bodies[b].state.vel.x = -0.5;
        let ev = run(&mut w, 3.0);
        let hits: Vec<_> = ev
            .iter()
            .filter(|e| matches!(e, Event::BlimpCollision { .. }))
            .collect();
        assert_eq!(hits.len(), 1, "{ev:?}");
        // Separated and moving apart afterwards.
        assert!(w.bodies[a].state.vel.x < 0.0 && w.bodies[b].state.vel.x > 0.0);
        let d = (w.bodies[a].state.pos - w.bodies[b].state.pos).norm();
        assert!(d >= 1.27 - 1e-6);
    }

    #[test]
    fn walls_floor_and_obstacles_stop_a_blimp() {
        let mut w = calm_world();
        let p = BlimpParams::default();
        let i = w.add_blimp(
            p.clone(),
            BlimpState::at_rest(Vector3::new(1.5, 7.0, 5.0), 0.0),
        );
        w.bodies[i].state.vel.x = -0.8;
        let j = w.add_blimp(
            p.clone(),
            BlimpState::at_rest(Vector3::new(10.0, 7.0, 1.2), 0.0),
        );
        w.bodies[j].state.vel.z = -0.5;
        let k = w.add_blimp(p, BlimpState::at_rest(Vector3::new(4.2, 5.0, 5.0), 0.0));
        w.bodies[k].state.vel.y = -0.8;
        let ev = run(&mut w, 4.0);
        assert!(
            ev.iter().any(|e| matches!(
                e,
                Event::WallCollision {
                    blimp: 0,
                    wall: Wall::West,
                    ..
                }
            )),
            "{ev:?}"
        );
        assert!(ev.iter().any(|e| matches!(
            e,
            Event::WallCollision {
                blimp: 1,
                wall: Wall::Floor,
                ..
            }
        )));
        assert!(ev.iter().any(|e| matches!(
            e,
            Event::ObstacleCollision {
                blimp: 2,
                obstacle: 0,
                ..
            }
        )));
        let c = w.bodies[i].state.balloon_centre(&w.bodies[i].params);
        assert!(c.x >= 0.635 - 1e-6);
    }

    #[test]
    fn capture_then_delivery_then_respawn() {
        let mut cfg = ArenaConfig {
            wind: WindConfig::calm(),
            balloons: 1,
            respawn_after: 1.0,
            ..ArenaConfig::default()
        };
        cfg.balloon_heights = (3.0, 3.0);
        let mut w = World::new(cfg, 4);
        let target = w.balloons[0].pos;
        let p = BlimpParams::default();
        // Place the blimp so its net is 1 m behind the balloon, nose toward it.
        let net = w.cfg.net.mouth;
        let start = target - Vector3::new(1.0 + net.x, 0.0, net.z);
        let i = w.add_blimp(p, BlimpState::at_rest(start, 0.0));
        w.bodies[i].state.vel.x = 0.5;
        let ev = run(&mut w, 4.0);
        assert!(
            ev.iter().any(|e| matches!(
                e,
                Event::Capture {
                    blimp: 0,
                    balloon: 0,
                    ..
                }
            )),
            "{ev:?}"
        );
        assert_eq!(w.bodies[i].carrying, Some(0));
        // Carry it to the rectangle hoop.
        let h = w.cfg.hoops[1].centre;
        let st = &mut w.bodies[i].state;
        st.pos = h - Vector3::new(2.0, 0.0, 0.0);
        st.vel = Vector3::new(0.6, 0.0, 0.0);
        let ev = run(&mut w, 5.0);
        assert!(
            ev.iter().any(|e| matches!(
                e,
                Event::Delivery {
                    blimp: 0,
                    balloon: 0,
                    hoop: 1,
                    ..
                }
            )),
            "{ev:?}"
        );
        assert!(
            ev.iter()
                .any(|e| matches!(e, Event::BalloonRespawn { balloon: 0, .. }))
        );
        assert!(w.balloons[0].in_play());
    }

    #[test]
    fn raycast_finds_walls_obstacles_and_blimps() {
        let mut w = calm_world();
        let o = Vector3::new(10.0, 7.0, 5.0);
        let r = w.raycast(&o, &Vector3::x(), 50.0, None);
        assert_eq!(r.map(|x| x.1), Some(Hit::Wall(Wall::East)));
        assert!((r.map(|x| x.0).unwrap_or(0.0) - 10.0).abs() < 1e-9);
        let r = w.raycast(&Vector3::new(4.2, 8.0, 5.0), &-Vector3::y(), 50.0, None);
        assert_eq!(r.map(|x| x.1), Some(Hit::Obstacle(0)));
        w.add_blimp(
            BlimpParams::default(),
            BlimpState::at_rest(Vector3::new(13.0, 7.0, 5.0 - 0.064), 0.0),
        );
        let r = w.raycast(&o, &Vector3::x(), 50.0, None);
        assert_eq!(r.map(|x| x.1), Some(Hit::Blimp(0)));
    }

    /// A blimp trimmed neutral (so that only the air moves it), its envelope centred at `c`,
    /// heading `yaw`.
    fn neutral_blimp_at(w: &mut World, c: Vector3<f64>, yaw: f64) -> usize {
        let p = neutral();
        let pos = c - Vector3::new(0.0, 0.0, p.cob_height);
        w.add_blimp(p, BlimpState::at_rest(pos, yaw))
    }

    fn neutral() -> BlimpParams {
        BlimpParams::derive(&physics::PhysicalSpec {
            trim_heavy: 0.0,
            ..physics::PhysicalSpec::default()
        })
    }

    fn horizontal(v: Vector3<f64>) -> f64 {
        v.xy().norm()
    }

    /// The figures: a blimp with its motors off in the core of a plume blowing
    /// 1 m/s is carried at least 3 m in 10 s; one 5 m beside the plume less than 0.5 m.
    #[test]
    fn a_plume_carries_a_blimp_with_motors_off_and_not_one_beside_it() {
        let cfg = ArenaConfig {
            balloons: 0,
            obstacles: vec![],
            wind: WindConfig {
                jets: vec![Jet::new(
                    Vector3::new(1.0, 5.0, 5.0),
                    Vector3::x(),
                    AC_OUTLET,
                )],
                jet_speed: 1.0,
                ..WindConfig::calm()
            },
            ..ArenaConfig::default()
        };
        let mut w = World::new(cfg, 5);
        let start_in = Vector3::new(2.0, 5.0, 5.0);
        let start_out = Vector3::new(2.0, 10.0, 5.0);
        // The air the blimp in the core meets: the outlet speed.
        assert!((w.wind.at(&start_in).x - 1.0).abs() < 1e-9);
        let a = neutral_blimp_at(&mut w, start_in, 0.0);
        let b = neutral_blimp_at(&mut w, start_out, 0.0);
        let (pa, pb) = (w.bodies[a].state.pos, w.bodies[b].state.pos);
        run(&mut w, 10.0);
        let carried = horizontal(w.bodies[a].state.pos - pa);
        let beside = horizontal(w.bodies[b].state.pos - pb);
        assert!(carried >= 3.0, "carried {carried} m");
        assert!(beside < 0.5, "beside the plume {beside} m");
    }

    /// The default hall: near its units the air reaches the paper's 1 m/s; in the middle of
    /// the hall, where the balloons are, it is the ambient turbulence's.
    #[test]
    fn the_default_hall_blows_near_its_units_and_little_elsewhere() {
        let cfg = ArenaConfig::default();
        let jets = cfg.wind.jets.clone();
        assert_eq!(jets.len(), 2);
        let w = World::new(cfg, 5);
        for j in &jets {
            let near = w.wind.at(&(j.outlet + j.dir * 1.5));
            assert!(
                near.norm() > 0.8 && near.norm() < 1.3,
                "near a unit {near:?}"
            );
        }
        let centre = w.wind.at(&Vector3::new(10.0, 7.5, 3.0));
        assert!(centre.norm() < 0.4, "hall centre {centre:?}");
    }

    /// A blimp heading +x with its net opening `lateral` m beside a balloon's centre, 0.5 m
    /// short of it, flies on at 0.4 m/s for 3 s: whether it caught the balloon.
    fn charge_past_a_balloon(lateral: f64) -> bool {
        let cfg = ArenaConfig {
            balloons: 0,
            obstacles: vec![],
            wind: WindConfig::calm(),
            ..ArenaConfig::default()
        };
        let mut w = World::new(cfg, 6);
        let target = Vector3::new(10.0, 7.5, 3.0);
        let r = w.cfg.balloon_radius;
        w.balloons.push(Balloon {
            anchor: Vector3::new(target.x, target.y, 0.0),
            tether: target.z,
            radius: r,
            pos: target,
            captured_by: None,
            respawn_in: None,
        });
        let mouth = w.cfg.net.mouth;
        let start = target - Vector3::new(0.5 + mouth.x, lateral, mouth.z);
        let i = w.add_blimp(neutral(), BlimpState::at_rest(start, 0.0));
        w.bodies[i].state.vel.x = 0.4;
        let ev = run(&mut w, 3.0);
        ev.iter()
            .any(|e| matches!(e, Event::Capture { balloon: 0, .. }))
    }

    /// The net is an opening: a balloon that fits through it is caught; one whose centre
    /// passes 0.25 m off the axis (its side on the 0.3 m rim) is not, though its centre
    /// comes within 0.3 m of the opening's centre.
    #[test]
    fn a_balloon_through_the_opening_is_caught_and_one_beside_it_is_not() {
        assert!(charge_past_a_balloon(0.0));
        assert!(charge_past_a_balloon(0.1));
        assert!(!charge_past_a_balloon(0.25));
        assert!(!charge_past_a_balloon(0.6));
    }

    /// A calm world with a blimp carrying balloon 0, its envelope centred at `c` moving at
    /// `v`, heading `yaw`; the events of `secs` seconds.
    fn carry(c: Vector3<f64>, v: Vector3<f64>, yaw: f64, secs: f64) -> Vec<Event> {
        let cfg = ArenaConfig {
            balloons: 1,
            wind: WindConfig::calm(),
            ..ArenaConfig::default()
        };
        let mut w = World::new(cfg, 7);
        let i = neutral_blimp_at(&mut w, c, yaw);
        w.bodies[i].state.vel = v;
        w.bodies[i].carrying = Some(0);
        w.balloons[0].captured_by = Some(i);
        w.balloons[0].pos = w.net_centre(i);
        run(&mut w, secs)
    }

    /// The paper's delivery rule: contact with a hoop's frame counts; passing 15 cm beside
    /// it, through its plane, does not.
    #[test]
    fn contact_with_a_hoops_frame_counts_a_near_miss_does_not() {
        let hoop = ArenaConfig::default().hoops[0].clone();
        let HoopShape::Circle { radius } = hoop.shape else {
            panic!("hoop 0 is the circle");
        };
        let r_env = BlimpParams::default().radius;
        // Sideways onto the ring, in its plane: the envelope's side touches the frame.
        let c = hoop.centre - hoop.u_axis() * (radius + r_env + 0.2);
        let ev = carry(c, hoop.u_axis() * 0.3, 0.0, 3.0);
        assert!(
            ev.iter()
                .any(|e| matches!(e, Event::Delivery { hoop: 0, .. })),
            "{ev:?}"
        );
        // Through the hoop's plane with the envelope's side 15 cm outside the ring.
        let c = hoop.centre - hoop.u_axis() * (radius + r_env + 0.15) + hoop.normal() * 1.5;
        let ev = carry(
            c,
            -hoop.normal() * 0.4,
            hoop.facing + core::f64::consts::PI,
            8.0,
        );
        assert!(
            !ev.iter().any(|e| matches!(e, Event::Delivery { .. })),
            "{ev:?}"
        );
    }
}
