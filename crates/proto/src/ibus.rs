//! Camera ↔ blimp UART.
//!
//! Two protocols: the original NiclaVision/OpenMV **iBus** frame (so a camera running the
//! original OpenMV script works unchanged), and mochi's own [`PerceptionFrame`] carried in
//! the serial framing of [`crate::frame`]. Both directions of the original: the camera sends
//! 32-byte iBus frames, the blimp answers with single [`CameraMode`] bytes.
//!
//! iBus frame (32 bytes, little-endian):
//! `0x20 0x40, ch0..ch13 (u16 each), checksum (u16) = 0xFFFF − Σ bytes[0..30]`.
//! Channels 0..9 = `flag, x_roi, y_roi, w_roi, h_roi, x_value, y_value, w_value, h_value,
//! dis`; 10..13 = 0.

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::detection::{Detection, DetectionKind};

/// Length of an iBus frame.
pub const IBUS_FRAME_LEN: usize = 32;
/// Channels in an iBus frame.
pub const IBUS_CHANNELS: usize = 14;
/// First header byte (the frame length, 0x20 = 32).
pub const IBUS_HEADER0: u8 = 0x20;
/// Second header byte (command 0x40).
pub const IBUS_HEADER1: u8 = 0x40;

/// `dis` value the balloon tracker sends (and goal mode on OpenMV / with no track).
pub const DIS_BALLOON: u16 = 9999;
/// `dis` value of the NiclaVision goal tracker.
pub const DIS_GOAL_NICLA: u16 = 8;

/// Why an iBus frame was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IbusError {
    /// The checksum does not match.
    BadChecksum {
        /// Checksum computed over bytes 0..30.
        expected: u16,
        /// Checksum in the frame.
        found: u16,
    },
    /// The frame does not start with `0x20 0x40`.
    BadHeader,
}

impl fmt::Display for IbusError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IbusError::BadChecksum { expected, found } => write!(
                f,
                "iBus checksum mismatch: computed 0x{expected:04x}, frame has 0x{found:04x}"
            ),
            IbusError::BadHeader => f.write_str("iBus frame does not start with 0x20 0x40"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for IbusError {}

/// The iBus checksum: `0xFFFF − Σ bytes` (wrapping).
pub fn ibus_checksum(bytes: &[u8]) -> u16 {
    bytes
        .iter()
        .fold(0xFFFFu16, |acc, &b| acc.wrapping_sub(u16::from(b)))
}

/// The 14 channels of an iBus frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct IbusFrame {
    /// Channel values.
    pub channels: [u16; IBUS_CHANNELS],
}

impl IbusFrame {
    /// The 32 bytes of this frame.
    pub fn encode(&self) -> [u8; IBUS_FRAME_LEN] {
        let mut b = [0u8; IBUS_FRAME_LEN];
        b[0] = IBUS_HEADER0;
        b[1] = IBUS_HEADER1;
        for (i, c) in self.channels.iter().enumerate() {
            b[2 + 2 * i..4 + 2 * i].copy_from_slice(&c.to_le_bytes());
        }
        let chk = ibus_checksum(&b[..30]);
        b[30..32].copy_from_slice(&chk.to_le_bytes());
        b
    }

    /// Parse and check 32 bytes.
    pub fn decode(b: &[u8; IBUS_FRAME_LEN]) -> Result<Self, IbusError> {
        if b[0] != IBUS_HEADER0 || b[1] != IBUS_HEADER1 {
            return Err(IbusError::BadHeader);
        }
        let expected = ibus_checksum(&b[..30]);
        let found = u16::from_le_bytes([b[30], b[31]]);
        if expected != found {
            return Err(IbusError::BadChecksum { expected, found });
        }
        let mut channels = [0u16; IBUS_CHANNELS];
        for (i, c) in channels.iter_mut().enumerate() {
            *c = u16::from_le_bytes([b[2 + 2 * i], b[3 + 2 * i]]);
        }
        Ok(Self { channels })
    }
}

/// Counters of an [`IbusParser`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IbusStats {
    /// Good frames.
    pub frames: u32,
    /// Frames with a bad checksum.
    pub bad_checksum: u32,
    /// Bytes skipped while looking for a header.
    pub skipped: u32,
}

/// Streaming iBus parser: finds `0x20 0x40`, collects 32 bytes, checks the checksum; after a
/// bad frame it rescans the bytes it holds for the next header, so it resynchronises
/// without relying on the inter-frame gap.
#[derive(Clone, Debug, Default)]
pub struct IbusParser {
    buf: [u8; IBUS_FRAME_LEN],
    len: usize,
    stats: IbusStats,
}

impl IbusParser {
    /// A parser waiting for a header.
    pub const fn new() -> Self {
        Self {
            buf: [0; IBUS_FRAME_LEN],
            len: 0,
            stats: IbusStats {
                frames: 0,
                bad_checksum: 0,
                skipped: 0,
            },
        }
    }

    /// Counters.
    pub fn stats(&self) -> IbusStats {
        self.stats
    }

    /// Feed one byte; yields a frame or a checksum error when 32 bytes are complete.
    pub fn feed(&mut self, byte: u8) -> Option<Result<IbusFrame, IbusError>> {
        self.buf[self.len] = byte;
        self.len += 1;
        self.trim_to_header();
        if self.len < IBUS_FRAME_LEN {
            return None;
        }
        let frame = self.buf;
        match IbusFrame::decode(&frame) {
            Ok(f) => {
                self.len = 0;
                self.stats.frames = self.stats.frames.wrapping_add(1);
                Some(Ok(f))
            }
            Err(e) => {
                self.stats.bad_checksum = self.stats.bad_checksum.wrapping_add(1);
                // Drop the first byte and rescan for a header inside the bad frame.
                self.buf.copy_within(1.., 0);
                self.len -= 1;
                self.trim_to_header();
                Some(Err(e))
            }
        }
    }

    /// Feed a slice, calling `f` per frame or error.
    pub fn feed_slice<F: FnMut(Result<IbusFrame, IbusError>)>(&mut self, bytes: &[u8], mut f: F) {
        for &b in bytes {
            if let Some(r) = self.feed(b) {
                f(r);
            }
        }
    }

    /// Drop leading bytes until the buffer starts with a (possible) header.
    fn trim_to_header(&mut self) {
        let mut start = 0;
        while start < self.len {
            let b0 = self.buf[start] == IBUS_HEADER0;
            let b1 = start + 1 >= self.len || self.buf[start + 1] == IBUS_HEADER1;
            if b0 && b1 {
                break;
            }
            start += 1;
        }
        if start > 0 {
            self.buf.copy_within(start..self.len, 0);
            self.len -= start;
            self.stats.skipped = self.stats.skipped.wrapping_add(start as u32);
        }
    }
}

/// Flag bit 7: the camera is in goal mode.
pub const FLAG_GOAL_MODE: u16 = 0x80;
/// Flag bit 6: the camera is in balloon mode.
pub const FLAG_BALLOON_MODE: u16 = 0x40;
/// Flag bits 1:0: 1 ↔ 2 toggle on each new detection frame, 0 = nothing tracked.
pub const FLAG_DETECTION_MASK: u16 = 0x03;

/// The ten meaningful channels of the original camera's iBus frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct NiclaReport {
    /// Mode and detection bits.
    pub flag: u16,
    /// Detection box x (goal mode on the Nicla: carries `x_value`).
    pub x_roi: u16,
    /// Detection box y.
    pub y_roi: u16,
    /// Detection box width.
    pub w_roi: u16,
    /// Detection box height.
    pub h_roi: u16,
    /// Tracked centre x, px.
    pub x_value: u16,
    /// Tracked centre y, px.
    pub y_value: u16,
    /// Tracked width (balloon: confidence mass ≈ 10 × smoothed probability sum).
    pub w_value: u16,
    /// Tracked height.
    pub h_value: u16,
    /// 9999 (balloon, OpenMV, no track) or 8 (Nicla goal).
    pub dis: u16,
}

impl NiclaReport {
    /// Read channels 0..9 of a frame.
    pub fn from_frame(f: &IbusFrame) -> Self {
        let c = f.channels;
        Self {
            flag: c[0],
            x_roi: c[1],
            y_roi: c[2],
            w_roi: c[3],
            h_roi: c[4],
            x_value: c[5],
            y_value: c[6],
            w_value: c[7],
            h_value: c[8],
            dis: c[9],
        }
    }

    /// The frame carrying this report (channels 10..13 zero).
    pub fn to_frame(&self) -> IbusFrame {
        let mut channels = [0u16; IBUS_CHANNELS];
        channels[..10].copy_from_slice(&[
            self.flag,
            self.x_roi,
            self.y_roi,
            self.w_roi,
            self.h_roi,
            self.x_value,
            self.y_value,
            self.w_value,
            self.h_value,
            self.dis,
        ]);
        IbusFrame { channels }
    }

    /// The 32 bytes of this report.
    pub fn encode(&self) -> [u8; IBUS_FRAME_LEN] {
        self.to_frame().encode()
    }

    /// Camera is in goal mode (flag bit 7).
    pub const fn goal_mode(&self) -> bool {
        self.flag & FLAG_GOAL_MODE != 0
    }

    /// Camera is in balloon mode (flag bit 6).
    pub const fn balloon_mode(&self) -> bool {
        self.flag & FLAG_BALLOON_MODE != 0
    }

    /// Detection toggle, flag bits 1:0 (1 or 2 = tracking, alternating per new frame).
    pub const fn toggle(&self) -> u8 {
        (self.flag & FLAG_DETECTION_MASK) as u8
    }

    /// Something is tracked (toggle bits non-zero).
    pub const fn tracking(&self) -> bool {
        self.toggle() != 0
    }

    /// Is this a new detection compared with `previous` (the toggle changed and is
    /// non-zero)? This is what the original's `detected()` meant to compute.
    pub const fn is_new_detection(&self, previous: &NiclaReport) -> bool {
        self.tracking() && self.toggle() != previous.toggle()
    }

    /// The camera mode shown by the flag bits (goal colour unknown: yellow is assumed).
    pub const fn mode(&self) -> Option<CameraMode> {
        if self.goal_mode() {
            Some(CameraMode::GoalYellow)
        } else if self.balloon_mode() {
            Some(CameraMode::Balloon)
        } else {
            None
        }
    }

    /// The detection with the original's channel meanings; a goal is reported as yellow.
    pub fn detection(&self) -> Detection {
        self.detection_with_goal(DetectionKind::GoalYellow)
    }

    /// The detection, labelling a goal as `goal_kind` (the blimp knows which colour it
    /// asked for). Centre = (`x_value`, `y_value`), size = (`w_value`, `h_value`);
    /// confidence 1 while tracking (iBus carries none); kind `None` when nothing is tracked
    /// or no mode bit is set.
    pub fn detection_with_goal(&self, goal_kind: DetectionKind) -> Detection {
        let kind = if !self.tracking() {
            DetectionKind::None
        } else if self.goal_mode() {
            goal_kind
        } else if self.balloon_mode() {
            DetectionKind::Balloon
        } else {
            DetectionKind::None
        };
        if kind == DetectionKind::None {
            return Detection::default();
        }
        Detection {
            kind,
            cx: f32::from(self.x_value),
            cy: f32::from(self.y_value),
            w: f32::from(self.w_value),
            h: f32::from(self.h_value),
            confidence: 1.0,
        }
    }

    /// What the original camera script would send for `det` in `mode`, with detection
    /// toggle `toggle` (1 or 2; ignored when `det` is `None`). Used by the twin.
    ///
    /// Balloon: `[0x40|t, x, y, w, h, x, y, w, h, 9999]`. Goal (NiclaVision):
    /// `[0x80|t, x, y, w, h, x, y, w, h, 8]` (channel 1 carries `x_value`). No track:
    /// mode bits only, zeros, 9999.
    pub fn from_detection(mode: CameraMode, det: &Detection, toggle: u8) -> Self {
        let mode_bits = match mode {
            CameraMode::Balloon => FLAG_BALLOON_MODE,
            CameraMode::GoalYellow | CameraMode::GoalOrange => FLAG_GOAL_MODE,
        };
        if det.kind == DetectionKind::None {
            return Self {
                flag: mode_bits,
                dis: DIS_BALLOON,
                ..Self::default()
            };
        }
        let t = match toggle & 0x03 {
            0 | 1 => 1,
            _ => 2,
        };
        let px = |v: f32| -> u16 {
            if v.is_nan() || v <= 0.0 {
                0
            } else if v >= 65535.0 {
                u16::MAX
            } else {
                (v + 0.5) as u16
            }
        };
        let (x, y, w, h) = (px(det.cx), px(det.cy), px(det.w), px(det.h));
        let dis = if mode == CameraMode::Balloon {
            DIS_BALLOON
        } else {
            DIS_GOAL_NICLA
        };
        Self {
            flag: mode_bits | t,
            x_roi: x,
            y_roi: y,
            w_roi: w,
            h_roi: h,
            x_value: x,
            y_value: y,
            w_value: w,
            h_value: h,
            dis,
        }
    }
}

/// Camera mode bytes the blimp sends to the camera (single bytes on the UART).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum CameraMode {
    /// Balloon detection.
    Balloon = 0x40,
    /// Goal detection, yellow hoops.
    GoalYellow = 0x80,
    /// Goal detection, orange hoops.
    GoalOrange = 0x81,
}

impl CameraMode {
    /// The byte to send.
    pub const fn byte(self) -> u8 {
        self as u8
    }

    /// The mode a received byte asks for.
    pub const fn from_byte(b: u8) -> Option<CameraMode> {
        match b {
            0x40 => Some(CameraMode::Balloon),
            0x80 => Some(CameraMode::GoalYellow),
            0x81 => Some(CameraMode::GoalOrange),
            _ => None,
        }
    }

    /// The detection kind this mode looks for.
    pub const fn target(self) -> DetectionKind {
        match self {
            CameraMode::Balloon => DetectionKind::Balloon,
            CameraMode::GoalYellow => DetectionKind::GoalYellow,
            CameraMode::GoalOrange => DetectionKind::GoalOrange,
        }
    }

    /// Does an iBus flag show this mode active (bit 6 for balloon, bit 7 for goals)?
    pub const fn shown_by(self, flag: u16) -> bool {
        match self {
            CameraMode::Balloon => flag & FLAG_BALLOON_MODE != 0,
            _ => flag & FLAG_GOAL_MODE != 0,
        }
    }
}

/// mochi's own perception frame, camera → blimp, in the serial framing of
/// [`crate::frame`] (`COBS(postcard ‖ CRC-32C)`, 0x00-delimited).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerceptionFrame {
    /// Frame number (wraps).
    pub seq: u16,
    /// Mode the detector is in.
    pub mode: CameraMode,
    /// Best balloon detection (kind `None` if none).
    pub balloon: Detection,
    /// Best goal detection (kind `None` if none).
    pub goal: Detection,
}
