//! The trait between the gamepad backend and the kernel: list the event devices with their
//! capabilities, open one, read its events without waiting. The Linux implementation is
//! [`super::evdev`]; tests use [`super::fake::FakeKernel`], which plays scripted event
//! streams of named pads.

use std::path::{Path, PathBuf};

use super::layout::codes as layout_codes;

/// Linux `EV_KEY` codes of the gamepad and joystick button ranges (`BTN_JOYSTICK` 0x120 to
/// `BTN_THUMBR` 0x13e): a device with one of these and absolute axes is a pad.
pub const PAD_BUTTONS: std::ops::RangeInclusive<u16> = 0x120..=0x13e;

/// One absolute axis's calibration, as the kernel reports it (`struct input_absinfo`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AbsRange {
    /// Smallest value.
    pub min: i32,
    /// Largest value.
    pub max: i32,
    /// Values within ±flat of the centre (of the bottom, for a trigger) are noise.
    pub flat: i32,
    /// The value when the device was opened.
    pub value: i32,
}

/// What a device is and can do.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DeviceInfo {
    /// Its node, e.g. `/dev/input/event17`.
    pub path: PathBuf,
    /// The kernel's name of it, e.g. `Microsoft X-Box One S pad`.
    pub name: String,
    /// USB / Bluetooth vendor id.
    pub vendor: u16,
    /// Product id.
    pub product: u16,
    /// The `EV_KEY` codes it has.
    pub keys: Vec<u16>,
    /// The `EV_ABS` codes it has, with their calibration.
    pub axes: Vec<(u16, AbsRange)>,
    /// The `EV_KEY` codes held when it was opened.
    pub keys_down: Vec<u16>,
}

impl DeviceInfo {
    /// The calibration of axis `code`, if the device has it.
    pub fn axis(&self, code: u16) -> Option<AbsRange> {
        self.axes.iter().find(|(c, _)| *c == code).map(|(_, r)| *r)
    }

    /// A pad: gamepad or joystick buttons, and the two axes of a stick.
    pub fn is_pad(&self) -> bool {
        self.keys.iter().any(|k| PAD_BUTTONS.contains(k))
            && self.axis(layout_codes::ABS_X).is_some()
            && self.axis(layout_codes::ABS_Y).is_some()
    }
}

/// One entry of a scan of the event devices.
#[derive(Debug, Clone, PartialEq)]
pub enum Scanned {
    /// A device that opened, with what it can do.
    Device(DeviceInfo),
    /// A device this user may not open.
    Denied(PathBuf),
}

/// An input event of the device being read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RawEvent {
    /// `EV_KEY`: a button went down (`true`) or up.
    Key {
        /// Its code.
        code: u16,
        /// Down.
        down: bool,
    },
    /// `EV_ABS`: an axis moved.
    Abs {
        /// Its code.
        code: u16,
        /// The new value.
        value: i32,
    },
}

/// Reading the device failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReadError {
    /// The device is gone (unplugged: `ENODEV`), or no device is open.
    #[error("device gone: {0}")]
    Gone(String),
}

/// Opening a device failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OpenError {
    /// This user may not read it.
    #[error("{0}: permission denied")]
    Denied(PathBuf),
    /// Anything else (it went away between the scan and the open, …).
    #[error("{path}: {why}", path = .0.display(), why = .1)]
    Other(PathBuf, String),
}

/// The kernel's side of reading a pad.
pub trait Kernel: Send {
    /// Every event device, each with its capabilities or refused.
    fn scan(&mut self) -> Vec<Scanned>;
    /// Start reading the device at `path` (closing any other), and say what it is now.
    fn open(&mut self, path: &Path) -> Result<DeviceInfo, OpenError>;
    /// Append the events since the last call to `out`, without waiting.
    fn read(&mut self, out: &mut Vec<RawEvent>) -> Result<(), ReadError>;
    /// Stop reading the open device.
    fn close(&mut self);
}
