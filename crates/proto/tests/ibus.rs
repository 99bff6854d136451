//! Original NiclaVision iBus frames: decoding with the original channel meanings, bad
//! checksums rejected and counted, resynchronisation, camera-mode bytes.

#![allow(clippy::unwrap_used)] // tests may unwrap

use mochi_proto::detection::{Detection, DetectionKind};
use mochi_proto::ibus::*;
use proptest::prelude::*;

/// A frame built by hand exactly as the original `IBus_message()` does.
fn original_frame(ch: [u16; 10]) -> [u8; 32] {
    let mut b = vec![0x20u8, 0x40];
    for c in ch.iter().chain([0u16; 4].iter()) {
        b.push((c & 0xff) as u8);
        b.push((c >> 8) as u8);
    }
    let sum: u32 = b.iter().map(|&x| u32::from(x)).sum();
    let chk = 0xFFFFu32.wrapping_sub(sum) as u16;
    b.push((chk & 0xff) as u8);
    b.push((chk >> 8) as u8);
    b.try_into().unwrap()
}

#[test]
fn balloon_frame_decodes_with_original_meanings() {
    // Balloon: flag|0x40 with toggle 1, [x, y, w, h, x, y, w, h], dis 9999.
    let bytes = original_frame([0x41, 120, 80, 35, 35, 120, 80, 35, 35, 9999]);
    let f = IbusFrame::decode(&bytes).unwrap();
    let r = NiclaReport::from_frame(&f);
    assert!(r.balloon_mode() && !r.goal_mode());
    assert_eq!(r.toggle(), 1);
    assert_eq!(r.mode(), Some(CameraMode::Balloon));
    assert_eq!(
        r.detection(),
        Detection {
            kind: DetectionKind::Balloon,
            cx: 120.0,
            cy: 80.0,
            w: 35.0,
            h: 35.0,
            confidence: 1.0
        }
    );
    // The encoder produces the original's bytes.
    assert_eq!(r.encode(), bytes);
}

#[test]
fn goal_frame_uses_value_channels() {
    // Nicla goal: ch1 carries x_value; roi box differs from the tracked values.
    let bytes = original_frame([0x82, 150, 60, 40, 30, 150, 62, 44, 33, 8]);
    let r = NiclaReport::from_frame(&IbusFrame::decode(&bytes).unwrap());
    assert!(r.goal_mode());
    assert_eq!(r.toggle(), 2);
    let d = r.detection_with_goal(DetectionKind::GoalOrange);
    assert_eq!(d.kind, DetectionKind::GoalOrange);
    assert_eq!((d.cx, d.cy, d.w, d.h), (150.0, 62.0, 44.0, 33.0));
    assert_eq!(r.detection().kind, DetectionKind::GoalYellow);
}

#[test]
fn lost_track_is_no_detection() {
    let bytes = original_frame([0x80, 0, 0, 0, 0, 0, 0, 0, 0, 9999]);
    let r = NiclaReport::from_frame(&IbusFrame::decode(&bytes).unwrap());
    assert!(r.goal_mode() && !r.tracking());
    assert_eq!(r.detection(), Detection::default());
}

#[test]
fn new_detection_edge_is_the_toggle_change() {
    let a = NiclaReport {
        flag: 0x41,
        ..Default::default()
    };
    let b = NiclaReport {
        flag: 0x42,
        ..Default::default()
    };
    let none = NiclaReport {
        flag: 0x40,
        ..Default::default()
    };
    assert!(b.is_new_detection(&a));
    assert!(!a.is_new_detection(&a));
    assert!(
        !none.is_new_detection(&a),
        "losing the track is not a detection"
    );
    assert!(a.is_new_detection(&none));
}

#[test]
fn bad_checksum_is_rejected_and_counted() {
    let mut bytes = original_frame([0x41, 1, 2, 3, 4, 5, 6, 7, 8, 9999]);
    bytes[10] ^= 0x10;
    assert!(matches!(
        IbusFrame::decode(&bytes),
        Err(IbusError::BadChecksum { .. })
    ));
    let good = original_frame([0x42, 10, 20, 30, 40, 50, 60, 70, 80, 9999]);
    let mut p = IbusParser::new();
    let mut got = Vec::new();
    p.feed_slice(&bytes, |r| got.push(r));
    p.feed_slice(&good, |r| got.push(r));
    assert!(matches!(got[0], Err(IbusError::BadChecksum { .. })));
    assert_eq!(got.last().unwrap().as_ref().unwrap().channels[1], 10);
    assert_eq!(got.iter().filter(|r| r.is_ok()).count(), 1);
    assert_eq!(p.stats().bad_checksum, 1);
    assert_eq!(p.stats().frames, 1);
}

#[test]
fn camera_mode_bytes_are_the_originals() {
    assert_eq!(CameraMode::Balloon.byte(), 0x40);
    assert_eq!(CameraMode::GoalYellow.byte(), 0x80);
    assert_eq!(CameraMode::GoalOrange.byte(), 0x81);
    for m in [
        CameraMode::Balloon,
        CameraMode::GoalYellow,
        CameraMode::GoalOrange,
    ] {
        assert_eq!(CameraMode::from_byte(m.byte()), Some(m));
    }
    assert_eq!(CameraMode::from_byte(0x41), None);
    assert!(CameraMode::Balloon.shown_by(0x42));
    assert!(!CameraMode::Balloon.shown_by(0x81));
    assert!(CameraMode::GoalOrange.shown_by(0x81));
}

#[test]
fn twin_encoding_matches_the_camera_script() {
    let d = Detection {
        kind: DetectionKind::Balloon,
        cx: 119.6,
        cy: 80.2,
        w: 27.0,
        h: 27.0,
        confidence: 0.8,
    };
    let r = NiclaReport::from_detection(CameraMode::Balloon, &d, 2);
    assert_eq!(r.flag, 0x42);
    assert_eq!((r.x_roi, r.y_roi, r.x_value, r.y_value), (120, 80, 120, 80));
    assert_eq!(r.dis, 9999);
    let back = r.detection();
    assert_eq!(back.kind, DetectionKind::Balloon);
    assert_eq!((back.cx, back.cy), (120.0, 80.0));
    let g = NiclaReport::from_detection(CameraMode::GoalYellow, &d, 1);
    assert_eq!(g.flag, 0x81);
    assert_eq!(g.dis, 8);
    let none = NiclaReport::from_detection(CameraMode::GoalOrange, &Detection::default(), 1);
    assert_eq!(none.flag, 0x80);
    assert!(!none.tracking());
}

proptest! {
    /// Garbage between frames never hides a good frame that follows it, and nothing
    /// panics. (Garbage that happens to contain 0x20 0x40 can delay the parser into a
    /// checksum error, after which it rescans.)
    #[test]
    fn resyncs_after_garbage(
        frames in proptest::collection::vec(any::<[u16; 10]>(), 1..8),
        garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..50), 8),
    ) {
        let mut stream = Vec::new();
        for (i, ch) in frames.iter().enumerate() {
            stream.extend_from_slice(&garbage[i]);
            stream.extend_from_slice(&original_frame(*ch));
        }
        let mut p = IbusParser::new();
        let mut got = Vec::new();
        p.feed_slice(&stream, |r| { if let Ok(f) = r { got.push(f) } });
        // Every frame is found (in order); extra frames could only come from garbage with a
        // valid checksum, so check the wanted ones form a subsequence.
        let mut it = got.iter();
        for ch in &frames {
            prop_assert!(it.any(|f| f.channels[..10] == ch[..]), "frame {:?} lost", ch);
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..500)) {
        let mut p = IbusParser::new();
        p.feed_slice(&bytes, |_| {});
    }
}
