//! Named pads as the Linux drivers describe them (codes from `linux/input-event-codes.h`,
//! ranges as `evtest` prints them for each driver), and a scripted [`Kernel`] that lists them,
//! plays event streams, unplugs and replugs them, or refuses them. Tests of the backend and
//! of the console run on these; no pad, `/dev/input` or uinput is needed.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use super::device::{AbsRange, DeviceInfo, Kernel, OpenError, RawEvent, ReadError, Scanned};
use super::layout::codes::*;

const XBOX_KEYS: [u16; 11] = [
    BTN_SOUTH, BTN_EAST, BTN_NORTH, BTN_WEST, BTN_TL, BTN_TR, BTN_SELECT, 0x13b, 0x13c, 0x13d,
    0x13e,
];

fn range(min: i32, max: i32, flat: i32, value: i32) -> AbsRange {
    AbsRange {
        min,
        max,
        flat,
        value,
    }
}

/// A pad with the Xbox buttons, these axes and a d-pad on `ABS_HAT0X/Y`.
fn pad(path: &str, name: &str, id: (u16, u16), axes: &[(u16, AbsRange)]) -> DeviceInfo {
    let mut axes = axes.to_vec();
    axes.push((ABS_HAT0X, range(-1, 1, 0, 0)));
    axes.push((ABS_HAT0Y, range(-1, 1, 0, 0)));
    DeviceInfo {
        path: path.into(),
        name: name.into(),
        vendor: id.0,
        product: id.1,
        keys: XBOX_KEYS.to_vec(),
        axes,
        keys_down: Vec::new(),
    }
}

/// An Xbox One S pad on USB (driver xpad): sticks -32768…32767 with flat 128, triggers
/// `ABS_Z` / `ABS_RZ` 0…1023, the d-pad on `ABS_HAT0X/Y`.
pub fn xbox_wired() -> DeviceInfo {
    let stick = range(-32768, 32767, 128, 0);
    let trig = range(0, 1023, 0, 0);
    pad(
        "/dev/input/event20",
        "Microsoft X-Box One S pad",
        (0x045e, 0x02ea),
        &[
            (ABS_X, stick),
            (ABS_Y, stick),
            (ABS_Z, trig),
            (ABS_RX, stick),
            (ABS_RY, stick),
            (ABS_RZ, trig),
        ],
    )
}

/// An Xbox Wireless Controller on Bluetooth (driver hid-microsoft): sticks 0…65535 with
/// flat 4095 and the right stick on `ABS_Z` / `ABS_RZ`, triggers `ABS_BRAKE` (LT) /
/// `ABS_GAS` (RT) 0…1023 with flat 63.
pub fn xbox_bluetooth() -> DeviceInfo {
    let stick = range(0, 65535, 4095, 32768);
    let trig = range(0, 1023, 63, 0);
    pad(
        "/dev/input/event21",
        "Xbox Wireless Controller",
        (0x045e, 0x0b13),
        &[
            (ABS_X, stick),
            (ABS_Y, stick),
            (ABS_Z, stick),
            (ABS_RZ, stick),
            (ABS_GAS, trig),
            (ABS_BRAKE, trig),
        ],
    )
}

/// A pad no built-in layout names (a DualShock 4, driver hid-playstation): sticks and
/// triggers 0…255 with no flat, the right stick on `ABS_RX` / `ABS_RY`, triggers `ABS_Z` /
/// `ABS_RZ`: read by the generic layout.
pub fn generic_pad() -> DeviceInfo {
    let stick = range(0, 255, 0, 128);
    let trig = range(0, 255, 0, 0);
    pad(
        "/dev/input/event22",
        "Sony Interactive Entertainment Wireless Controller",
        (0x054c, 0x09cc),
        &[
            (ABS_X, stick),
            (ABS_Y, stick),
            (ABS_Z, trig),
            (ABS_RX, stick),
            (ABS_RY, stick),
            (ABS_RZ, trig),
        ],
    )
}

/// A touchpad: buttons and absolute axes, but no gamepad buttons (`BTN_LEFT`, `BTN_TOUCH`).
pub fn touchpad() -> DeviceInfo {
    DeviceInfo {
        path: "/dev/input/event5".into(),
        name: "SYNA8004:00 06CB:CD8B Touchpad".into(),
        vendor: 0x06cb,
        product: 0xcd8b,
        keys: vec![0x110, 0x14a],
        axes: vec![(ABS_X, range(0, 1236, 0, 0)), (ABS_Y, range(0, 898, 0, 0))],
        keys_down: Vec::new(),
    }
}

/// A button went down.
pub fn press(code: u16) -> RawEvent {
    RawEvent::Key { code, down: true }
}

/// A button went up.
pub fn release(code: u16) -> RawEvent {
    RawEvent::Key { code, down: false }
}

/// An axis moved to `value`.
pub fn abs(code: u16, value: i32) -> RawEvent {
    RawEvent::Abs { code, value }
}

/// A scripted kernel: the devices a scan lists, the events the open device delivers next.
#[derive(Debug, Default)]
pub struct FakeKernel {
    present: Vec<DeviceInfo>,
    denied: Vec<PathBuf>,
    open: Option<PathBuf>,
    queued: VecDeque<RawEvent>,
    /// How many times a device was opened.
    pub opens: usize,
}

impl FakeKernel {
    /// A machine with these devices plugged in.
    pub fn with(devices: impl IntoIterator<Item = DeviceInfo>) -> FakeKernel {
        FakeKernel {
            present: devices.into_iter().collect(),
            ..Default::default()
        }
    }

    /// Plug a device in.
    pub fn plug(&mut self, d: DeviceInfo) {
        self.present.push(d);
    }

    /// Pull a device out: reads of it fail from now on, like `ENODEV`.
    pub fn unplug(&mut self, path: &Path) {
        self.present.retain(|d| d.path != path);
    }

    /// This user may not open the device at `path`.
    pub fn deny(&mut self, path: &Path) {
        self.denied.push(path.to_path_buf());
    }

    /// Events the open device delivers on the next read.
    pub fn send(&mut self, events: &[RawEvent]) {
        self.queued.extend(events);
    }
}

impl Kernel for FakeKernel {
    fn scan(&mut self) -> Vec<Scanned> {
        self.present
            .iter()
            .map(|d| {
                if self.denied.contains(&d.path) {
                    Scanned::Denied(d.path.clone())
                } else {
                    Scanned::Device(d.clone())
                }
            })
            .collect()
    }

    fn open(&mut self, path: &Path) -> Result<DeviceInfo, OpenError> {
        if self.denied.iter().any(|p| p == path) {
            return Err(OpenError::Denied(path.to_path_buf()));
        }
        let d = self
            .present
            .iter()
            .find(|d| d.path == path)
            .cloned()
            .ok_or_else(|| OpenError::Other(path.to_path_buf(), "no such device".into()))?;
        self.open = Some(path.to_path_buf());
        self.queued.clear();
        self.opens += 1;
        Ok(d)
    }

    fn read(&mut self, out: &mut Vec<RawEvent>) -> Result<(), ReadError> {
        let Some(p) = &self.open else {
            return Err(ReadError::Gone("not open".into()));
        };
        if !self.present.iter().any(|d| &d.path == p) {
            return Err(ReadError::Gone("No such device (os error 19)".into()));
        }
        out.extend(self.queued.drain(..));
        Ok(())
    }

    fn close(&mut self) {
        self.open = None;
    }
}
