//! The replay controls: pause, speed and seek, as this console last asked them and as the
//! station's replay clock answers.

use mochi_api::codes;
use mochi_api::types::ReplayStatus;
use serde_json::Value;

use super::App;
use crate::request::{CallError, Request};
use crate::view::Level;

/// The replay controls as this console last asked them (what `p` and `[ ]` start from when
/// the station reports no replay status).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayControl {
    /// Paused.
    pub paused: bool,
    /// Speed factor.
    pub speed: f32,
}

impl Default for ReplayControl {
    fn default() -> Self {
        ReplayControl {
            paused: false,
            speed: 1.0,
        }
    }
}

/// Replay speeds `[`/`]` step through (the station takes 0.1…64).
pub const SPEEDS: &[f32] = &[0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0];

/// How far `{`/`}` seek, ms.
pub const SEEK_STEP_MS: u64 = 10_000;

/// The speed `d` steps faster (`d > 0`) or slower than `speed` in [`SPEEDS`]; a speed
/// between two steps moves to the neighbouring step in that direction.
pub fn next_speed(speed: f32, d: i8) -> f32 {
    let last = SPEEDS.len() - 1;
    let i = if d > 0 {
        // The last step not faster than `speed`, then up.
        SPEEDS.iter().rposition(|s| *s <= speed + 1e-4).unwrap_or(0)
    } else {
        // The first step not slower than `speed`, then down.
        SPEEDS
            .iter()
            .position(|s| *s >= speed - 1e-4)
            .unwrap_or(last)
    };
    let j = (i as isize + isize::from(d)).clamp(0, last as isize) as usize;
    SPEEDS[j]
}

impl App {
    /// The replay's clock, when the station reports one.
    pub fn replay_status(&self) -> Option<&ReplayStatus> {
        self.state.snapshot.replay.as_ref()
    }

    /// `p`: pause the replay, or play it on.
    pub(super) fn toggle_replay_pause(&mut self) -> Vec<Request> {
        if !self.is_replay() {
            self.set_status(Level::Warn, "p pauses a replay; this is a live link");
            return Vec::new();
        }
        let paused = !self
            .replay_status()
            .map(|r| r.paused)
            .unwrap_or(self.replay.paused);
        self.replay.paused = paused;
        if let Some(r) = self.state.snapshot.replay.as_mut() {
            r.paused = paused;
        }
        vec![Request::ReplayPause { paused }]
    }

    /// `[ ]`: the replay `d` speed steps faster or slower.
    pub(super) fn step_replay_speed(&mut self, d: i8) -> Vec<Request> {
        if !self.is_replay() {
            self.set_status(
                Level::Warn,
                "[ ] change a replay's speed; this is a live link",
            );
            return Vec::new();
        }
        let now = self
            .replay_status()
            .map(|r| r.speed)
            .unwrap_or(self.replay.speed);
        let speed = next_speed(now, d);
        self.replay.speed = speed;
        if let Some(r) = self.state.snapshot.replay.as_mut() {
            r.speed = speed;
        }
        vec![Request::ReplaySpeed { speed }]
    }

    /// `{ }`: seek `d` steps of [`SEEK_STEP_MS`] back or on.
    pub(super) fn replay_seek(&mut self, d: i8) -> Vec<Request> {
        if !self.is_replay() {
            self.set_status(Level::Warn, "{ } seek in a replay; this is a live link");
            return Vec::new();
        }
        // Relative to where the replay stands, within the recording.
        let (pos, end) = match self.replay_status() {
            Some(r) => (r.position_ms, Some(r.duration_ms)),
            None => (self.state.snapshot.t_ms, None),
        };
        let t = if d < 0 {
            pos.saturating_sub(SEEK_STEP_MS * u64::from(d.unsigned_abs()))
        } else {
            let t = pos.saturating_add(SEEK_STEP_MS * d as u64);
            end.map_or(t, |e| t.min(e))
        };
        vec![Request::ReplaySeek { t_ms: t }]
    }

    /// The answers to `replay.pause`, `replay.speed` and `replay.seek`.
    pub(super) fn on_replay_reply(
        &mut self,
        req: Request,
        result: Result<Value, CallError>,
    ) -> Vec<Request> {
        match (req, result) {
            (
                Request::ReplayPause { .. }
                | Request::ReplaySpeed { .. }
                | Request::ReplaySeek { .. },
                Ok(v),
            ) => {
                // The answer is the replay's status: show it at once, before the next snapshot.
                if let Ok(r) = serde_json::from_value::<ReplayStatus>(v) {
                    self.replay.paused = r.paused;
                    self.replay.speed = r.speed;
                    self.state.snapshot.replay = Some(r);
                }
                Vec::new()
            }
            (
                Request::ReplayPause { .. }
                | Request::ReplaySpeed { .. }
                | Request::ReplaySeek { .. },
                Err(e),
            ) => {
                let text = if e.code == Some(codes::METHOD_NOT_FOUND) {
                    "replay control is not offered by this station".to_string()
                } else {
                    format!("replay: {}", e.message)
                };
                self.set_status(Level::Warn, text);
                Vec::new()
            }
            (req, r) => self.other_answer(&req, r),
        }
    }
}
