//! The camera link: parses the camera's iBus frames (the original NiclaVision format), manages
//! the camera mode (sends the mode byte and re-sends it every `resend_ms` until the camera's
//! flag bits show that mode) and turns reports into trusted detections with a real
//! new-detection edge.
//!
//! The original `detected()` had an operator-precedence bug that counted any frame with bit 0
//! set as a new detection; here a detection is *new* only when the flag's toggle bits (1:0)
//! are non-zero and differ from the previous frame's.

use crate::autonomy::Seen;
use mochi_proto::detection::{Detection, DetectionKind};
use mochi_proto::ibus::{CameraMode, IbusParser, NiclaReport};

/// The camera link state.
#[derive(Clone, Debug)]
pub struct CameraLink {
    parser: IbusParser,
    last: NiclaReport,
    desired: CameraMode,
    confirmed: bool,
    last_sent_ms: Option<u64>,
    last_frame_ms: Option<u64>,
    new_this_step: bool,
    frames: u32,
    mode_bytes_sent: u32,
}

impl CameraLink {
    /// A link that will ask for `mode` first.
    pub fn new(mode: CameraMode) -> Self {
        Self {
            parser: IbusParser::new(),
            last: NiclaReport::default(),
            desired: mode,
            confirmed: false,
            last_sent_ms: None,
            last_frame_ms: None,
            new_this_step: false,
            frames: 0,
            mode_bytes_sent: 0,
        }
    }

    /// Asks for another mode; detections are untrusted until the camera confirms it.
    pub fn set_mode(&mut self, mode: CameraMode) {
        if mode != self.desired {
            self.desired = mode;
            self.confirmed = false;
            self.last_sent_ms = None;
        }
    }

    /// The mode asked for.
    pub fn desired(&self) -> CameraMode {
        self.desired
    }

    /// The camera shows the asked-for mode.
    pub fn confirmed(&self) -> bool {
        self.confirmed
    }

    /// Good frames received.
    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// Mode bytes sent.
    pub fn mode_bytes_sent(&self) -> u32 {
        self.mode_bytes_sent
    }

    /// The latest report.
    pub fn last_report(&self) -> &NiclaReport {
        &self.last
    }

    /// Feeds this step's UART bytes and returns the bytes to send to the camera (the mode
    /// byte when unconfirmed and `resend_ms` has passed since the last one).
    pub fn step(
        &mut self,
        now_ms: u64,
        bytes: &[u8],
        resend_ms: u32,
        out: &mut heapless::Vec<u8, 8>,
    ) {
        self.new_this_step = false;
        let mut reports: heapless::Vec<NiclaReport, 8> = heapless::Vec::new();
        let mut parser = core::mem::take(&mut self.parser);
        parser.feed_slice(bytes, |r| {
            if let Ok(f) = r {
                let rep = NiclaReport::from_frame(&f);
                if reports.push(rep).is_err() {
                    // More than 8 frames in one step: keep the latest.
                    reports.remove(0);
                    let _ = reports.push(rep);
                }
            }
        });
        self.parser = parser;
        for rep in reports {
            if rep.is_new_detection(&self.last) {
                self.new_this_step = true;
            }
            self.last = rep;
            self.frames = self.frames.wrapping_add(1);
            self.last_frame_ms = Some(now_ms);
            self.confirmed = self.desired.shown_by(rep.flag);
        }
        if !self.confirmed {
            let due = self
                .last_sent_ms
                .is_none_or(|t| now_ms.saturating_sub(t) >= u64::from(resend_ms));
            if due && out.push(self.desired.byte()).is_ok() {
                self.last_sent_ms = Some(now_ms);
                self.mode_bytes_sent = self.mode_bytes_sent.wrapping_add(1);
            }
        }
    }

    /// No frame for longer than `lost_ms`.
    pub fn silent(&self, now_ms: u64, lost_ms: u32) -> bool {
        self.last_frame_ms
            .is_none_or(|t| now_ms.saturating_sub(t) > u64::from(lost_ms))
    }

    /// The tracked object, only when the mode is confirmed, the camera is not silent and
    /// it tracks something; `new` is the detection edge of this step.
    pub fn seen(&self, now_ms: u64, lost_ms: u32) -> Option<Seen> {
        if !self.confirmed || self.silent(now_ms, lost_ms) || !self.last.tracking() {
            return None;
        }
        Some(Seen {
            x: f32::from(self.last.x_value),
            y: f32::from(self.last.y_value),
            w: f32::from(self.last.w_value),
            h: f32::from(self.last.h_value),
            new: self.new_this_step,
        })
    }

    /// The current detection for telemetry (kind `None` when untrusted).
    pub fn detection(&self, now_ms: u64, lost_ms: u32) -> Detection {
        if !self.confirmed || self.silent(now_ms, lost_ms) {
            return Detection::default();
        }
        let goal = match self.desired {
            CameraMode::GoalOrange => DetectionKind::GoalOrange,
            _ => DetectionKind::GoalYellow,
        };
        self.last.detection_with_goal(goal)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use mochi_proto::ibus::{FLAG_BALLOON_MODE, FLAG_GOAL_MODE};

    fn frame(flag: u16, x: u16) -> [u8; 32] {
        NiclaReport {
            flag,
            x_value: x,
            y_value: 80,
            w_value: 30,
            h_value: 30,
            ..Default::default()
        }
        .encode()
    }

    #[test]
    fn mode_byte_resent_until_confirmed() {
        let mut c = CameraLink::new(CameraMode::GoalYellow);
        let mut out = heapless::Vec::new();
        c.step(0, &[], 50, &mut out);
        assert_eq!(out.as_slice(), &[0x80]);
        for t in [10, 20, 49] {
            out.clear();
            c.step(t, &[], 50, &mut out);
            assert!(out.is_empty(), "not before 50 ms");
        }
        out.clear();
        c.step(50, &frame(FLAG_BALLOON_MODE | 1, 100), 50, &mut out);
        assert_eq!(out.as_slice(), &[0x80], "camera still in balloon mode");
        assert!(
            c.seen(50, 1000).is_none(),
            "wrong mode: detections untrusted"
        );
        out.clear();
        c.step(60, &frame(FLAG_GOAL_MODE, 0), 50, &mut out);
        assert!(c.confirmed());
        out.clear();
        c.step(200, &[], 50, &mut out);
        assert!(out.is_empty(), "confirmed: no more bytes");
        assert_eq!(c.mode_bytes_sent(), 2);
        // Switching target restarts the handshake at once.
        c.set_mode(CameraMode::Balloon);
        c.step(205, &frame(FLAG_GOAL_MODE | 1, 10), 50, &mut out);
        assert_eq!(out.as_slice(), &[0x40]);
        assert!(c.seen(205, 1000).is_none());
    }

    #[test]
    fn new_detection_is_a_real_edge() {
        let mut c = CameraLink::new(CameraMode::Balloon);
        let mut out = heapless::Vec::new();
        c.step(0, &frame(FLAG_BALLOON_MODE | 1, 100), 50, &mut out);
        assert!(c.seen(0, 1000).unwrap().new);
        // Same toggle again: still tracked, not new (the original counted it as new).
        c.step(5, &frame(FLAG_BALLOON_MODE | 1, 110), 50, &mut out);
        let s = c.seen(5, 1000).unwrap();
        assert!(!s.new);
        assert_eq!(s.x, 110.0);
        // No frame this step: not new.
        c.step(10, &[], 50, &mut out);
        assert!(!c.seen(10, 1000).unwrap().new);
        c.step(15, &frame(FLAG_BALLOON_MODE | 2, 120), 50, &mut out);
        assert!(c.seen(15, 1000).unwrap().new);
        // Lost (toggle 0): nothing seen; the next 1 is new again.
        c.step(20, &frame(FLAG_BALLOON_MODE, 0), 50, &mut out);
        assert!(c.seen(20, 1000).is_none());
        c.step(25, &frame(FLAG_BALLOON_MODE | 1, 0), 50, &mut out);
        assert!(c.seen(25, 1000).unwrap().new);
        // Camera silent for longer than lost_ms: nothing trusted.
        assert!(c.seen(2000, 1000).is_none());
        assert_eq!(c.detection(2000, 1000).kind, DetectionKind::None);
    }

    #[test]
    fn split_and_corrupted_frames() {
        let mut c = CameraLink::new(CameraMode::Balloon);
        let mut out = heapless::Vec::new();
        let f = frame(FLAG_BALLOON_MODE | 1, 77);
        c.step(0, &f[..10], 50, &mut out);
        assert_eq!(c.frames(), 0);
        c.step(5, &f[10..], 50, &mut out);
        assert_eq!(c.frames(), 1);
        let mut bad = frame(FLAG_BALLOON_MODE | 2, 1);
        bad[5] ^= 0xff;
        c.step(10, &bad, 50, &mut out);
        assert_eq!(c.frames(), 1);
        assert_eq!(c.seen(10, 1000).unwrap().x, 77.0);
    }
}
