//! Which kernel codes of a pad play which part: a table of layouts, the user's own (from the
//! `[gamepad]` table of the console's config file) before the built-in ones for the common
//! pads. The first layout that matches a pad (vendor, product, name, and the axes it maps
//! exist on the device) reads it.

use std::path::Path;

use serde::Deserialize;

use super::device::DeviceInfo;
use super::{PadConfig, Role};

/// The Linux input-event codes the built-in layouts use (`linux/input-event-codes.h`).
pub mod codes {
    /// Left stick X.
    pub const ABS_X: u16 = 0x00;
    /// Left stick Y (down = positive).
    pub const ABS_Y: u16 = 0x01;
    /// xpad: left trigger; HID pads: right stick X.
    pub const ABS_Z: u16 = 0x02;
    /// Right stick X.
    pub const ABS_RX: u16 = 0x03;
    /// Right stick Y.
    pub const ABS_RY: u16 = 0x04;
    /// xpad: right trigger; HID pads: right stick Y.
    pub const ABS_RZ: u16 = 0x05;
    /// HID pads (Xbox over Bluetooth): right trigger.
    pub const ABS_GAS: u16 = 0x09;
    /// HID pads (Xbox over Bluetooth): left trigger.
    pub const ABS_BRAKE: u16 = 0x0a;
    /// D-pad horizontal, -1 left … 1 right.
    pub const ABS_HAT0X: u16 = 0x10;
    /// D-pad vertical, -1 up … 1 down.
    pub const ABS_HAT0Y: u16 = 0x11;
    /// Xbox over Bluetooth: View.
    pub const KEY_BACK: u16 = 158;
    /// A.
    pub const BTN_SOUTH: u16 = 0x130;
    /// B.
    pub const BTN_EAST: u16 = 0x131;
    /// X on Xbox pads (`BTN_X`).
    pub const BTN_NORTH: u16 = 0x133;
    /// Y on Xbox pads (`BTN_Y`).
    pub const BTN_WEST: u16 = 0x134;
    /// LB.
    pub const BTN_TL: u16 = 0x136;
    /// RB.
    pub const BTN_TR: u16 = 0x137;
    /// Back / View.
    pub const BTN_SELECT: u16 = 0x13a;
    /// D-pad up as a button.
    pub const BTN_DPAD_UP: u16 = 0x220;
    /// D-pad down as a button.
    pub const BTN_DPAD_DOWN: u16 = 0x221;
    /// xpad with `dpad_to_buttons`: d-pad up.
    pub const BTN_TRIGGER_HAPPY3: u16 = 0x2c2;
    /// xpad with `dpad_to_buttons`: d-pad down.
    pub const BTN_TRIGGER_HAPPY4: u16 = 0x2c3;
}

use codes::*;

/// An axis of the device, maybe inverted (written `-ABS_Y` in the config file).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Axis {
    /// Its `EV_ABS` code.
    pub code: u16,
    /// Negate it.
    pub invert: bool,
}

impl Axis {
    const fn plain(code: u16) -> Axis {
        Axis {
            code,
            invert: false,
        }
    }
    const fn inverted(code: u16) -> Axis {
        Axis { code, invert: true }
    }
}

/// How to read one kind of pad.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Its name (shown when a pad is found).
    pub name: String,
    /// Only pads of this vendor id.
    pub vendor: Option<u16>,
    /// Only pads of this product id.
    pub product: Option<u16>,
    /// Only pads whose kernel name contains this (any case).
    pub name_contains: Option<String>,
    /// Height: up = +1 (the kernel's Y axes grow downwards, so usually inverted).
    pub left_y: Axis,
    /// Yaw: right = +1.
    pub right_x: Axis,
    /// Backward thrust, 0…1.
    pub lt: Option<Axis>,
    /// Forward thrust, 0…1.
    pub rt: Option<Axis>,
    /// A d-pad as an axis (negative = up = previous blimp); pads that report it as buttons
    /// map `prev` and `next` in `buttons`.
    pub dpad_y: Option<Axis>,
    /// Button codes and what they do.
    pub buttons: Vec<(u16, Role)>,
}

impl Layout {
    /// It reads `d`: the filters hold and the device has the stick axes this layout maps.
    pub fn matches(&self, d: &DeviceInfo) -> bool {
        self.vendor.is_none_or(|v| v == d.vendor)
            && self.product.is_none_or(|p| p == d.product)
            && self
                .name_contains
                .as_ref()
                .is_none_or(|n| d.name.to_lowercase().contains(&n.to_lowercase()))
            && [Some(self.left_y), Some(self.right_x), self.lt, self.rt]
                .into_iter()
                .flatten()
                .all(|a| d.axis(a.code).is_some())
    }
}

const MICROSOFT: u16 = 0x045e;

fn xbox_buttons(back: &[u16], dpad: &[(u16, Role)]) -> Vec<(u16, Role)> {
    let mut v = vec![
        (BTN_SOUTH, Role::Auto),
        (BTN_EAST, Role::Manual),
        (BTN_NORTH, Role::Auto),
        (BTN_WEST, Role::Auto),
        (BTN_TL, Role::ReelIn),
        (BTN_TR, Role::ReelOut),
    ];
    v.extend(back.iter().map(|&c| (c, Role::Estop)));
    v.extend_from_slice(dpad);
    v
}

/// The built-in layouts, in the order they are tried.
pub fn builtin() -> Vec<Layout> {
    vec![
        // xpad (USB): sticks ±32767, triggers ABS_Z / ABS_RZ 0…255 (360) or 0…1023 (One).
        Layout {
            name: "xbox-wired".into(),
            vendor: Some(MICROSOFT),
            product: None,
            name_contains: None,
            left_y: Axis::inverted(ABS_Y),
            right_x: Axis::plain(ABS_RX),
            lt: Some(Axis::plain(ABS_Z)),
            rt: Some(Axis::plain(ABS_RZ)),
            dpad_y: Some(Axis::plain(ABS_HAT0Y)),
            buttons: xbox_buttons(
                &[BTN_SELECT],
                &[
                    (BTN_TRIGGER_HAPPY3, Role::Prev),
                    (BTN_TRIGGER_HAPPY4, Role::Next),
                ],
            ),
        },
        // hid-microsoft / hid-generic (Bluetooth): sticks 0…65535 with the right stick on
        // ABS_Z / ABS_RZ, triggers ABS_BRAKE / ABS_GAS 0…1023.
        Layout {
            name: "xbox-bluetooth".into(),
            vendor: Some(MICROSOFT),
            product: None,
            name_contains: None,
            left_y: Axis::inverted(ABS_Y),
            right_x: Axis::plain(ABS_Z),
            lt: Some(Axis::plain(ABS_BRAKE)),
            rt: Some(Axis::plain(ABS_GAS)),
            dpad_y: Some(Axis::plain(ABS_HAT0Y)),
            buttons: xbox_buttons(&[BTN_SELECT, KEY_BACK], &[]),
        },
        generic("generic", ABS_RX, Some((ABS_Z, ABS_RZ))),
        generic("generic-hid", ABS_Z, Some((ABS_BRAKE, ABS_GAS))),
        generic("generic-hid", ABS_Z, None),
    ]
}

/// A pad after the kernel's gamepad conventions (`Documentation/input/gamepad.rst`).
fn generic(name: &str, right_x: u16, triggers: Option<(u16, u16)>) -> Layout {
    Layout {
        name: name.into(),
        vendor: None,
        product: None,
        name_contains: None,
        left_y: Axis::inverted(ABS_Y),
        right_x: Axis::plain(right_x),
        lt: triggers.map(|t| Axis::plain(t.0)),
        rt: triggers.map(|t| Axis::plain(t.1)),
        dpad_y: Some(Axis::plain(ABS_HAT0Y)),
        buttons: xbox_buttons(
            &[BTN_SELECT],
            &[(BTN_DPAD_UP, Role::Prev), (BTN_DPAD_DOWN, Role::Next)],
        ),
    }
}

/// The gamepad's settings: the mapping's tuning and the layouts to try, the user's first.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Deadzone and rates.
    pub config: PadConfig,
    /// Layouts in the order they are tried.
    pub layouts: Vec<Layout>,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            config: PadConfig::default(),
            layouts: builtin(),
        }
    }
}

/// A console config file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// It could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Something in it is wrong.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

#[derive(Deserialize)]
struct FileToml {
    #[serde(default)]
    gamepad: Option<GamepadToml>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GamepadToml {
    deadzone: Option<f32>,
    height_rate: Option<f32>,
    yaw_rate: Option<f32>,
    #[serde(default)]
    layout: Vec<LayoutToml>,
}

type Sp<T> = toml::Spanned<T>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LayoutToml {
    name: String,
    vendor: Option<u16>,
    product: Option<u16>,
    name_contains: Option<String>,
    left_y: Sp<String>,
    right_x: Sp<String>,
    lt: Option<Sp<String>>,
    rt: Option<Sp<String>>,
    dpad_y: Option<Sp<String>>,
    buttons: Option<Sp<toml::Table>>,
}

/// An `EV_ABS` or `EV_KEY` code by its kernel name (`ABS_RX`, `BTN_EAST`, `KEY_BACK`) or its
/// number.
pub fn parse_code(s: &str, abs: bool) -> Option<u16> {
    let s = s.trim();
    if let Some(hex) = s.strip_prefix("0x") {
        return u16::from_str_radix(hex, 16).ok();
    }
    if let Ok(n) = s.parse::<u16>() {
        return Some(n);
    }
    by_name(s, abs)
}

#[cfg(target_os = "linux")]
fn by_name(s: &str, abs: bool) -> Option<u16> {
    use std::str::FromStr;
    if abs {
        ::evdev::AbsoluteAxisCode::from_str(s).ok().map(|c| c.0)
    } else {
        ::evdev::KeyCode::from_str(s).ok().map(|c| c.code())
    }
}

#[cfg(not(target_os = "linux"))]
fn by_name(_s: &str, _abs: bool) -> Option<u16> {
    None
}

fn line_of(text: &str, offset: usize) -> usize {
    text.get(..offset).unwrap_or(text).matches('\n').count() + 1
}

impl Settings {
    /// The settings of the console config file at `path` (its `[gamepad]` table; the built-in
    /// layouts follow the file's own).
    pub fn load(path: &Path) -> Result<Settings, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Settings::parse(&text, &path.display().to_string())
    }

    /// [`Settings::load`] on the text of a file named `path` (for messages).
    pub fn parse(text: &str, path: &str) -> Result<Settings, ConfigError> {
        let err = |offset: usize, message: String| ConfigError::Parse {
            path: path.into(),
            line: line_of(text, offset),
            message,
        };
        let file: FileToml = toml::from_str(text).map_err(|e| {
            err(
                e.span().map(|s| s.start).unwrap_or(0),
                e.message().to_string(),
            )
        })?;
        let mut settings = Settings::default();
        let Some(g) = file.gamepad else {
            return Ok(settings);
        };
        let c = &mut settings.config;
        c.deadzone = g.deadzone.unwrap_or(c.deadzone);
        c.height_rate = g.height_rate.unwrap_or(c.height_rate);
        c.yaw_rate = g.yaw_rate.unwrap_or(c.yaw_rate);
        if !(0.0..0.95).contains(&c.deadzone) {
            return Err(err(
                text.find("deadzone").unwrap_or(0),
                format!("deadzone {} is outside 0…0.95", c.deadzone),
            ));
        }
        let axis = |s: &Sp<String>| -> Result<Axis, ConfigError> {
            let raw = s.get_ref().trim();
            let (invert, name) = match raw.strip_prefix('-') {
                Some(n) => (true, n),
                None => (false, raw),
            };
            let code = parse_code(name, true).ok_or_else(|| {
                err(
                    s.span().start,
                    format!("unknown axis `{raw}` (an ABS_ name or number, `-` to invert)"),
                )
            })?;
            Ok(Axis { code, invert })
        };
        let opt = |s: &Option<Sp<String>>| s.as_ref().map(axis).transpose();
        let mut own = Vec::new();
        for l in &g.layout {
            let mut buttons = Vec::new();
            let table = l.buttons.as_ref();
            let start = table.map(|t| t.span().start).unwrap_or(0);
            for (key, v) in table.map(|t| t.get_ref().iter()).into_iter().flatten() {
                let at = start
                    + text
                        .get(start..)
                        .and_then(|t| t.find(key.as_str()))
                        .unwrap_or(0);
                let code = parse_code(key, false).ok_or_else(|| {
                    err(
                        at,
                        format!("unknown button `{key}` (a BTN_ or KEY_ name or number)"),
                    )
                })?;
                let role = v.as_str().and_then(Role::from_name).ok_or_else(|| {
                    let names: Vec<&str> = Role::ALL.iter().map(|(_, n)| *n).collect();
                    err(
                        at,
                        format!("button `{key}`: {v} is not one of {}", names.join(", ")),
                    )
                })?;
                buttons.push((code, role));
            }
            own.push(Layout {
                name: l.name.clone(),
                vendor: l.vendor,
                product: l.product,
                name_contains: l.name_contains.clone(),
                left_y: axis(&l.left_y)?,
                right_x: axis(&l.right_x)?,
                lt: opt(&l.lt)?,
                rt: opt(&l.rt)?,
                dpad_y: opt(&l.dpad_y)?,
                buttons,
            });
        }
        own.append(&mut settings.layouts);
        settings.layouts = own;
        Ok(settings)
    }

    /// The first layout that reads `d`.
    pub fn layout_for(&self, d: &DeviceInfo) -> Option<&Layout> {
        self.layouts.iter().find(|l| l.matches(d))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_users_layout_comes_first_and_names_resolve_to_kernel_codes() {
        let text = r#"
[gamepad]
deadzone = 0.2

[[gamepad.layout]]
name = "8bitdo"
vendor = 0x2dc8
left_y = "-ABS_Y"
right_x = "ABS_Z"
rt = "ABS_GAS"
buttons = { BTN_EAST = "manual", KEY_BACK = "estop", 0x130 = "auto" }
"#;
        let s = Settings::parse(text, "console.toml").expect("valid");
        assert_eq!(s.config.deadzone, 0.2);
        let l = &s.layouts[0];
        assert_eq!(l.name, "8bitdo");
        assert_eq!(l.vendor, Some(0x2dc8));
        assert_eq!(l.left_y, Axis::inverted(ABS_Y));
        assert_eq!(l.right_x, Axis::plain(ABS_Z));
        assert_eq!(l.rt, Some(Axis::plain(ABS_GAS)));
        assert!(l.buttons.contains(&(BTN_EAST, Role::Manual)));
        assert!(l.buttons.contains(&(KEY_BACK, Role::Estop)));
        assert!(l.buttons.contains(&(BTN_SOUTH, Role::Auto)));
        assert_eq!(s.layouts.len(), builtin().len() + 1, "the built-ins follow");
    }

    #[test]
    fn the_example_config_parses() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/console.example.toml"
        );
        let s = Settings::load(Path::new(path)).expect("the example is valid");
        assert_eq!(s.layouts[0].name, "t16000m");
        assert_eq!(s.layouts[0].right_x, Axis::plain(0x07));
        assert!(s.layouts[0].buttons.contains(&(0x120, Role::Manual)));
    }

    #[test]
    fn mistakes_name_the_file_and_line() {
        let bad_axis = "[gamepad]\n[[gamepad.layout]]\nname = \"x\"\nleft_y = \"ABS_NOPE\"\nright_x = \"ABS_RX\"\n";
        let e = Settings::parse(bad_axis, "c.toml").unwrap_err().to_string();
        assert!(e.starts_with("c.toml:4: unknown axis `ABS_NOPE`"), "{e}");
        let bad_role = "[gamepad]\n[[gamepad.layout]]\nname = \"x\"\nleft_y = \"ABS_Y\"\nright_x = \"ABS_RX\"\nbuttons = { BTN_EAST = \"fly\" }\n";
        let e = Settings::parse(bad_role, "c.toml").unwrap_err().to_string();
        assert!(e.starts_with("c.toml:6: button `BTN_EAST`"), "{e}");
        assert!(e.contains("manual"), "lists the roles: {e}");
        let unknown = "[gamepad]\ndeadzon = 0.1\n";
        let e = Settings::parse(unknown, "c.toml").unwrap_err().to_string();
        assert!(e.starts_with("c.toml:2:"), "{e}");
        assert!(Settings::parse("[gamepad]\ndeadzone = 1.5\n", "c.toml").is_err());
        assert_eq!(
            Settings::parse("[other]\nx = 1\n", "c.toml").expect("no gamepad table"),
            Settings::default()
        );
    }
}
