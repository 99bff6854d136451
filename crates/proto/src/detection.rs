//! Perception output shared by the perception crate, the blimp brain and the twin.

use serde::{Deserialize, Serialize};

/// What a detection is of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
pub enum DetectionKind {
    /// Nothing tracked.
    #[default]
    None,
    /// A target balloon.
    Balloon,
    /// A yellow goal hoop.
    GoalYellow,
    /// An orange goal hoop.
    GoalOrange,
}

/// One detected object in camera pixel coordinates (origin top-left, x right, y down).
///
/// `size` is the object's apparent size: for balloons the number of activated grid cells
/// scaled to pixels, for goals the larger side of the bounding box, in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
pub struct Detection {
    /// What was detected.
    pub kind: DetectionKind,
    /// Centre x in pixels.
    pub cx: f32,
    /// Centre y in pixels.
    pub cy: f32,
    /// Width of the bounding box in pixels.
    pub w: f32,
    /// Height of the bounding box in pixels.
    pub h: f32,
    /// Confidence in [0, 1].
    pub confidence: f32,
}
