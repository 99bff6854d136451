//! What the camera sends: mochi's own [`PerceptionFrame`] and, for blimps still running the
//! original firmware's reader, the original iBus report (via `mochi-proto`).

use mochi_proto::ibus::IBUS_FRAME_LEN;
use mochi_proto::{CameraMode, Detection, DetectionKind, NiclaReport, PerceptionFrame};

/// Numbers frames and keeps the original's 1 ↔ 2 detection toggle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Emitter {
    seq: u16,
    toggle: u8,
}

impl Emitter {
    /// A fresh emitter (sequence 0).
    pub fn new() -> Self {
        Self::default()
    }

    /// The perception frame for one processed image in `mode`: the detection goes into the
    /// balloon or the goal slot according to its kind; the other slot is `None`.
    pub fn frame(&mut self, mode: CameraMode, det: &Detection) -> PerceptionFrame {
        let seq = self.seq;
        self.seq = self.seq.wrapping_add(1);
        let none = Detection::default();
        let (balloon, goal) = match det.kind {
            DetectionKind::Balloon => (*det, none),
            DetectionKind::GoalYellow | DetectionKind::GoalOrange => (none, *det),
            DetectionKind::None => (none, none),
        };
        PerceptionFrame {
            seq,
            mode,
            balloon,
            goal,
        }
    }

    /// The original camera's 32-byte iBus frame for `det` in `mode`; the detection toggle
    /// alternates 1, 2, 1, … on every frame that carries a detection.
    pub fn ibus(&mut self, mode: CameraMode, det: &Detection) -> [u8; IBUS_FRAME_LEN] {
        if det.kind != DetectionKind::None {
            self.toggle = if self.toggle == 1 { 2 } else { 1 };
        }
        NiclaReport::from_detection(mode, det, self.toggle).encode()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use mochi_proto::ibus::IbusFrame;

    #[test]
    fn frames_are_numbered_and_slotted_by_kind() {
        let mut e = Emitter::new();
        let b = Detection {
            kind: DetectionKind::Balloon,
            cx: 10.0,
            cy: 20.0,
            w: 11.0,
            h: 22.0,
            confidence: 0.9,
        };
        let f0 = e.frame(CameraMode::Balloon, &b);
        assert_eq!(
            (f0.seq, f0.balloon, f0.goal.kind),
            (0, b, DetectionKind::None)
        );
        let g = Detection {
            kind: DetectionKind::GoalOrange,
            ..b
        };
        let f1 = e.frame(CameraMode::GoalOrange, &g);
        assert_eq!(
            (f1.seq, f1.goal, f1.balloon.kind),
            (1, g, DetectionKind::None)
        );
    }

    #[test]
    fn ibus_reports_decode_to_the_detection_with_a_toggling_flag() {
        let mut e = Emitter::new();
        let b = Detection {
            kind: DetectionKind::Balloon,
            cx: 100.0,
            cy: 50.0,
            w: 33.0,
            h: 22.0,
            confidence: 0.9,
        };
        let r1 =
            NiclaReport::from_frame(&IbusFrame::decode(&e.ibus(CameraMode::Balloon, &b)).unwrap());
        let r2 =
            NiclaReport::from_frame(&IbusFrame::decode(&e.ibus(CameraMode::Balloon, &b)).unwrap());
        assert!(r2.is_new_detection(&r1));
        let d = r2.detection();
        assert_eq!(
            (d.kind, d.cx, d.cy, d.w, d.h),
            (DetectionKind::Balloon, 100.0, 50.0, 33.0, 22.0)
        );
    }
}
