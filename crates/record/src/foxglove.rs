//! Foxglove's message types as this project writes them (JSON, encoding `json`), typed so
//! that every field the official schema requires ([`crate::schemas`]) is always written:
//! a [`SceneEntity`] carries every primitive array, empty when unused.
//!
//! Only the subset mochi writes is modelled; field names and meanings are Foxglove's
//! (`crates/record/schemas/foxglove/*.json`).

use serde::Serialize;

/// `time`: seconds and nanoseconds since the Unix epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct Time {
    /// Seconds.
    pub sec: u64,
    /// Nanoseconds, 0..1e9.
    pub nsec: u32,
}

impl Time {
    /// The time of `t_ns` nanoseconds since the Unix epoch.
    pub fn from_ns(t_ns: u64) -> Time {
        Time {
            sec: t_ns / 1_000_000_000,
            nsec: (t_ns % 1_000_000_000) as u32,
        }
    }
}

/// `duration`: seconds and nanoseconds (zero: forever, for a lifetime).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct Duration {
    /// Seconds.
    pub sec: i64,
    /// Nanoseconds.
    pub nsec: u32,
}

/// `foxglove.Vector3` (also `foxglove.Point3`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `foxglove.Point3`.
pub type Point3 = Vector3;

/// `foxglove.Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    /// A rotation by `yaw` rad about z.
    pub fn yaw(yaw: f64) -> Quaternion {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: (yaw / 2.0).sin(),
            w: (yaw / 2.0).cos(),
        }
    }
}

/// `foxglove.Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// At (x, y, z), turned by `yaw` rad about z.
    pub fn at(x: f64, y: f64, z: f64, yaw: f64) -> Pose {
        Pose {
            position: Vector3 { x, y, z },
            orientation: Quaternion::yaw(yaw),
        }
    }
}

/// `foxglove.Color`, components 0..1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

/// A [`Color`].
pub const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

/// `foxglove.KeyValuePair`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// `foxglove.ArrowPrimitive`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArrowPrimitive {
    /// Pose of the tail, the shaft along +x.
    pub pose: Pose,
    /// Shaft length.
    pub shaft_length: f64,
    /// Shaft diameter.
    pub shaft_diameter: f64,
    /// Head length.
    pub head_length: f64,
    /// Head diameter.
    pub head_diameter: f64,
    /// Colour.
    pub color: Color,
}

/// `foxglove.CubePrimitive` and `foxglove.SpherePrimitive` (same fields).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SizedPrimitive {
    /// Pose of the centre.
    pub pose: Pose,
    /// Size along each axis.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// `foxglove.LinePrimitive`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinePrimitive {
    /// 0 line strip, 1 line loop, 2 line list.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Origin of the points.
    pub pose: Pose,
    /// Thickness.
    pub thickness: f64,
    /// Thickness in pixels rather than metres.
    pub scale_invariant: bool,
    /// Points.
    pub points: Vec<Point3>,
    /// Colour of every point (when `colors` is empty).
    pub color: Color,
    /// Per-point colours (empty: `color`).
    pub colors: Vec<Color>,
    /// Indices into `points` (empty: in order).
    pub indices: Vec<u32>,
}

/// `foxglove.TextPrimitive`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TextPrimitive {
    /// Position of the text.
    pub pose: Pose,
    /// Always face the camera.
    pub billboard: bool,
    /// Font size.
    pub font_size: f64,
    /// Size in pixels rather than metres.
    pub scale_invariant: bool,
    /// Colour.
    pub color: Color,
    /// The text.
    pub text: String,
}

/// A primitive kind mochi never draws (cylinders, triangles, models): always empty.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Unused {}

/// `foxglove.SceneEntity`: every primitive array is written, empty when unused.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneEntity {
    /// Time of the entity.
    pub timestamp: Time,
    /// Frame it is drawn in.
    pub frame_id: String,
    /// Id (replaces the entity of the same id).
    pub id: String,
    /// How long it stays (zero: until replaced).
    pub lifetime: Duration,
    /// Moves with its frame.
    pub frame_locked: bool,
    /// Key/value pairs shown on selection.
    pub metadata: Vec<KeyValuePair>,
    /// Arrows.
    pub arrows: Vec<ArrowPrimitive>,
    /// Cubes.
    pub cubes: Vec<SizedPrimitive>,
    /// Spheres (ellipsoids).
    pub spheres: Vec<SizedPrimitive>,
    /// Cylinders (unused).
    pub cylinders: Vec<Unused>,
    /// Lines.
    pub lines: Vec<LinePrimitive>,
    /// Triangles (unused).
    pub triangles: Vec<Unused>,
    /// Texts.
    pub texts: Vec<TextPrimitive>,
    /// Models (unused).
    pub models: Vec<Unused>,
}

impl SceneEntity {
    /// An empty entity `id` in `frame_id` at `t_ns` (ns since the Unix epoch).
    pub fn new(t_ns: u64, frame_id: &str, id: &str) -> SceneEntity {
        SceneEntity {
            timestamp: Time::from_ns(t_ns),
            frame_id: frame_id.into(),
            id: id.into(),
            lifetime: Duration::default(),
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }
}

/// `foxglove.SceneEntityDeletion`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneEntityDeletion {
    /// Deletes entities older than this.
    pub timestamp: Time,
    /// 0 the entity `id`, 1 every entity.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Id (type 0).
    pub id: String,
}

/// `foxglove.SceneUpdate`.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct SceneUpdate {
    /// Deletions, applied first.
    pub deletions: Vec<SceneEntityDeletion>,
    /// Entities added or replaced.
    pub entities: Vec<SceneEntity>,
}

/// `foxglove.FrameTransform`: where `child_frame_id` is in `parent_frame_id`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameTransform {
    /// Time.
    pub timestamp: Time,
    /// Parent frame.
    pub parent_frame_id: String,
    /// Child frame.
    pub child_frame_id: String,
    /// Translation of the child's origin in the parent.
    pub translation: Vector3,
    /// Rotation of the child in the parent.
    pub rotation: Quaternion,
}

/// `foxglove.RawImage`; `data` is base64 (the JSON form of a bytes field).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RawImage {
    /// Time.
    pub timestamp: Time,
    /// Frame of the camera.
    pub frame_id: String,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Pixel encoding (`mono8`).
    pub encoding: String,
    /// Bytes per row.
    pub step: u32,
    /// Pixels, base64.
    pub data: String,
}

/// `foxglove.Log`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Log {
    /// Time.
    pub timestamp: Time,
    /// 0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal.
    pub level: u8,
    /// Text.
    pub message: String,
    /// Process or node name (mochi: the event kind, `kind/blimp` when it concerns one).
    pub name: String,
    /// File.
    pub file: String,
    /// Line.
    pub line: u32,
}
