//! The gamepad backend on any [`Kernel`]: finds a pad by capability (gamepad buttons and
//! stick axes) and the first layout that reads it, normalises each axis by the device's own
//! absinfo (min, max, flat) and applies the deadzone, tracks the buttons (the mapper
//! edge-detects them), notices an unplug, and looks again once a second until a pad is back.
//! Everything the operator must know comes out as a [`PadNotice`], once per change.

use std::collections::{BTreeMap, BTreeSet};

use super::device::{AbsRange, DeviceInfo, Kernel, OpenError, RawEvent, Scanned};
use super::layout::{Axis, Layout, Settings};
use super::{PadMsg, PadNotice, PadState, Role, deadzone};

/// While no pad is read, the devices are listed again this often, ms.
pub const RESCAN_MS: u64 = 1000;
/// While a pad is read, its state goes out this often, ms (50 Hz).
pub const STATE_MS: u64 = 20;

/// A stick axis at `raw`, -1…1 around the centre of `r`, with the larger of the device's
/// flat and `dz` as deadzone.
pub fn stick(raw: i32, r: AbsRange, dz: f32) -> f32 {
    let half = (f64::from(r.max) - f64::from(r.min)) / 2.0;
    if half <= 0.0 {
        return 0.0;
    }
    let centre = (f64::from(r.max) + f64::from(r.min)) / 2.0;
    let v = ((f64::from(raw) - centre) / half) as f32;
    let flat = (f64::from(r.flat.max(0)) / half) as f32;
    deadzone(v, dz.max(flat))
}

/// A trigger at `raw`, 0…1 from the bottom of `r`, the device's flat at the bottom cut off.
pub fn trigger(raw: i32, r: AbsRange) -> f32 {
    let span = f64::from(r.max) - f64::from(r.min);
    if span <= 0.0 {
        return 0.0;
    }
    let v = ((f64::from(raw) - f64::from(r.min)) / span).clamp(0.0, 1.0) as f32;
    let flat = (f64::from(r.flat.max(0)) / span).clamp(0.0, 0.95) as f32;
    if v <= flat {
        0.0
    } else {
        (v - flat) / (1.0 - flat)
    }
}

/// The pad being read.
#[derive(Debug, Clone)]
struct Reading {
    info: DeviceInfo,
    layout: Layout,
    values: BTreeMap<u16, i32>,
    down: BTreeSet<u16>,
}

impl Reading {
    fn new(info: DeviceInfo, layout: Layout) -> Reading {
        Reading {
            values: info.axes.iter().map(|(c, r)| (*c, r.value)).collect(),
            down: info.keys_down.iter().copied().collect(),
            info,
            layout,
        }
    }

    fn apply(&mut self, e: RawEvent) {
        match e {
            RawEvent::Key { code, down: true } => {
                self.down.insert(code);
            }
            RawEvent::Key { code, down: false } => {
                self.down.remove(&code);
            }
            RawEvent::Abs { code, value } => {
                self.values.insert(code, value);
            }
        }
    }

    /// An axis's normalised value (sign per the layout), or 0 if the device lacks it.
    fn axis(&self, a: Axis, f: impl Fn(i32, AbsRange) -> f32) -> f32 {
        let Some(r) = self.info.axis(a.code) else {
            return 0.0;
        };
        let v = f(self.values.get(&a.code).copied().unwrap_or(r.value), r);
        if a.invert { -v } else { v }
    }

    fn state(&self, dz: f32) -> PadState {
        let l = &self.layout;
        let mut buttons = l
            .buttons
            .iter()
            .filter(|(c, _)| self.down.contains(c))
            .fold(0, |b, (_, r)| b | r.bit());
        if let Some(d) = l.dpad_y {
            let v = self.axis(d, |raw, _| raw.signum() as f32);
            if v < 0.0 {
                buttons |= Role::Prev.bit();
            } else if v > 0.0 {
                buttons |= Role::Next.bit();
            }
        }
        let trig = |a: Option<Axis>| a.map(|a| self.axis(a, trigger)).unwrap_or(0.0);
        PadState {
            left_y: self.axis(l.left_y, |raw, r| stick(raw, r, dz)),
            right_x: self.axis(l.right_x, |raw, r| stick(raw, r, dz)),
            lt: trig(l.lt),
            rt: trig(l.rt),
            buttons,
        }
    }
}

/// The backend: call [`Backend::poll`] often (every 10 ms); it reads what came and says
/// what to tell the console.
pub struct Backend<K: Kernel> {
    kernel: K,
    settings: Settings,
    reading: Option<Reading>,
    next_scan_ms: u64,
    next_state_ms: u64,
    said: Option<PadNotice>,
    events: Vec<RawEvent>,
}

impl<K: Kernel> Backend<K> {
    /// A backend on `kernel` with these layouts and tuning; it looks for a pad at once.
    pub fn new(kernel: K, settings: Settings) -> Backend<K> {
        Backend {
            kernel,
            settings,
            reading: None,
            next_scan_ms: 0,
            next_state_ms: 0,
            said: None,
            events: Vec::new(),
        }
    }

    /// The kernel (tests script it between polls).
    pub fn kernel_mut(&mut self) -> &mut K {
        &mut self.kernel
    }

    /// What happened by `now_ms`: notices when something changed, and the pad's state every
    /// [`STATE_MS`] while one is read.
    pub fn poll(&mut self, now_ms: u64) -> Vec<PadMsg> {
        let mut out = Vec::new();
        if self.reading.is_some() {
            self.read(now_ms, &mut out);
        }
        if self.reading.is_none() && now_ms >= self.next_scan_ms {
            self.scan(now_ms, &mut out);
        }
        if let Some(r) = &self.reading
            && now_ms >= self.next_state_ms
        {
            out.push(PadMsg::State(r.state(self.settings.config.deadzone)));
            self.next_state_ms = now_ms + STATE_MS;
        }
        out
    }

    fn say(&mut self, n: PadNotice, out: &mut Vec<PadMsg>) {
        if self.said.as_ref() != Some(&n) {
            self.said = Some(n.clone());
            out.push(PadMsg::Notice(n));
        }
    }

    fn read(&mut self, now_ms: u64, out: &mut Vec<PadMsg>) {
        self.events.clear();
        let r = self.kernel.read(&mut self.events);
        let Some(reading) = self.reading.as_mut() else {
            return;
        };
        for e in &self.events {
            reading.apply(*e);
        }
        if r.is_err() {
            let name = reading.info.name.clone();
            self.reading = None;
            self.kernel.close();
            self.next_scan_ms = now_ms + RESCAN_MS;
            self.say(PadNotice::Unplugged { name }, out);
        }
    }

    fn scan(&mut self, now_ms: u64, out: &mut Vec<PadMsg>) {
        self.next_scan_ms = now_ms + RESCAN_MS;
        let mut denied = Vec::new();
        let mut pads = Vec::new();
        for s in self.kernel.scan() {
            match s {
                Scanned::Device(d) if d.is_pad() => pads.push(d),
                Scanned::Device(_) => {}
                Scanned::Denied(p) => denied.push(p),
            }
        }
        pads.sort_by(|a, b| a.path.cmp(&b.path));
        let mut unmapped = None;
        for d in pads {
            let Some(layout) = self.settings.layout_for(&d).cloned() else {
                unmapped.get_or_insert(d.name);
                continue;
            };
            match self.kernel.open(&d.path) {
                Ok(info) => {
                    let name = info.name.clone();
                    let layout_name = layout.name.clone();
                    self.reading = Some(Reading::new(info, layout));
                    self.next_state_ms = now_ms;
                    self.say(
                        PadNotice::Connected {
                            name,
                            layout: layout_name,
                        },
                        out,
                    );
                    return;
                }
                Err(OpenError::Denied(p)) => denied.push(p),
                Err(OpenError::Other(..)) => {}
            }
        }
        denied.sort();
        let notice = match (denied.first(), unmapped) {
            (_, Some(name)) => PadNotice::NoLayout { name },
            (Some(p), None) => PadNotice::NoPermission {
                denied: denied.len(),
                example: p.display().to_string(),
            },
            (None, None) => PadNotice::NoPad,
        };
        // After an unplug the screen keeps saying so until a pad is back.
        if notice == PadNotice::NoPad && matches!(self.said, Some(PadNotice::Unplugged { .. })) {
            return;
        }
        self.say(notice, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const XPAD_STICK: AbsRange = AbsRange {
        min: -32768,
        max: 32767,
        flat: 128,
        value: 0,
    };
    const HID_STICK: AbsRange = AbsRange {
        min: 0,
        max: 65535,
        flat: 4095,
        value: 32768,
    };

    #[test]
    fn sticks_are_centred_and_scaled_by_their_absinfo() {
        assert!(stick(0, XPAD_STICK, 0.15).abs() < 1e-6);
        assert!((stick(32767, XPAD_STICK, 0.15) - 1.0).abs() < 1e-4);
        assert!((stick(-32768, XPAD_STICK, 0.15) + 1.0).abs() < 1e-4);
        // The same half deflection on a 0…65535 pad reads the same.
        let half_xpad = stick(16384, XPAD_STICK, 0.15);
        let half_hid = stick(32768 + 16384, HID_STICK, 0.15);
        assert!(
            (half_xpad - (0.5 - 0.15) / 0.85).abs() < 1e-3,
            "{half_xpad}"
        );
        assert!((half_hid - half_xpad).abs() < 1e-3, "{half_hid}");
        assert_eq!(
            stick(32768 + 3000, HID_STICK, 0.05),
            0.0,
            "inside the device's flat"
        );
    }

    #[test]
    fn triggers_run_from_their_minimum_with_the_flat_cut_off() {
        let r = AbsRange {
            min: 0,
            max: 1023,
            flat: 63,
            value: 0,
        };
        assert_eq!(trigger(40, r), 0.0);
        assert!((trigger(1023, r) - 1.0).abs() < 1e-6);
        assert!(trigger(512, r) > 0.45 && trigger(512, r) < 0.5);
        let byte = AbsRange {
            min: 0,
            max: 255,
            flat: 0,
            value: 0,
        };
        assert!((trigger(255, byte) - 1.0).abs() < 1e-6);
        let broken = AbsRange {
            min: 5,
            max: 5,
            flat: 0,
            value: 5,
        };
        assert_eq!(trigger(5, broken), 0.0);
        assert_eq!(stick(5, broken, 0.1), 0.0);
    }
}
