//! Gamepad driving after the original's Xbox layout (left stick height, right stick yaw,
//! right trigger forward, left trigger back, RB − LB reel), with a deadzone and edge-detected
//! buttons (the original re-triggered a held button on every loop).
//!
//! - [`layout`]: which kernel codes of which pad play which part (Xbox wired, Xbox Bluetooth,
//!   generic fallbacks), extensible from the console's config file;
//! - [`device`]: the trait between the backend and the kernel ([`device::Kernel`]);
//! - [`backend`]: finds a pad by capability, normalises its axes by their absinfo, tracks
//!   its buttons, survives unplug and replug, and says what went wrong in [`PadNotice`]s;
//! - [`fake`]: named pads with their documented absinfo and codes, and a scripted kernel, so
//!   tests run the backend on synthesised event streams;
//! - `evdev` (Linux): the kernel through the pure-Rust `evdev` crate, in the default build;
//! - [`Pad`]: pad state → the console's drive and [`Action`]s; `App::on_pad` feeds both to
//!   the console.
//!
//! gilrs (feature `gamepad`, needs libudev) reads pads on systems other than Linux.

pub mod backend;
pub mod device;
#[cfg(target_os = "linux")]
pub mod evdev;
pub mod fake;
pub mod layout;

use crate::view::Action;

pub use layout::{ConfigError, Layout, Settings};

/// Stick and trigger values of one poll, after the deadzone: sticks -1…1, triggers 0…1.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PadState {
    /// Left stick vertical, up = +1.
    pub left_y: f32,
    /// Right stick horizontal, right = +1.
    pub right_x: f32,
    /// Left trigger, 0…1.
    pub lt: f32,
    /// Right trigger, 0…1.
    pub rt: f32,
    /// Roles held, a bit per [`Role`].
    pub buttons: u16,
}

/// What a button does in the console (a layout maps each pad's button codes to these).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u16)]
pub enum Role {
    /// Back to autonomy (Xbox A, also X and Y).
    Auto = 1,
    /// Take Manual, or stop when already holding (Xbox B), like the original's stop/manual
    /// toggle.
    Manual = 2,
    /// E-STOP ALL (Xbox Back / View).
    Estop = 4,
    /// Reel in (LB).
    ReelIn = 8,
    /// Reel out (RB).
    ReelOut = 16,
    /// Previous blimp (d-pad up).
    Prev = 32,
    /// Next blimp (d-pad down).
    Next = 64,
}

impl Role {
    /// Every role, with its name in the config file.
    pub const ALL: [(Role, &'static str); 7] = [
        (Role::Auto, "auto"),
        (Role::Manual, "manual"),
        (Role::Estop, "estop"),
        (Role::ReelIn, "reel_in"),
        (Role::ReelOut, "reel_out"),
        (Role::Prev, "prev"),
        (Role::Next, "next"),
    ];

    /// The role of a config-file name.
    pub fn from_name(s: &str) -> Option<Role> {
        Role::ALL.iter().find(|(_, n)| *n == s).map(|(r, _)| *r)
    }

    /// Its bit in [`PadState::buttons`].
    pub fn bit(self) -> u16 {
        self as u16
    }
}

/// Tuning of the mapping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PadConfig {
    /// Stick deadzone (the original used 0.15); a pad whose kernel flat is wider uses that.
    pub deadzone: f32,
    /// Height rate at full stick, m/s.
    pub height_rate: f32,
    /// Yaw rate at full stick, rad/s.
    pub yaw_rate: f32,
}

impl Default for PadConfig {
    fn default() -> Self {
        PadConfig {
            deadzone: 0.15,
            height_rate: 0.5,
            yaw_rate: 1.0,
        }
    }
}

/// Continuous driving from one poll: setpoint changes and absolute thrust.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Drive {
    /// Change of the height setpoint, m.
    pub d_height: f32,
    /// Change of the yaw setpoint, rad.
    pub d_yaw: f32,
    /// Forward thrust, -1…1.
    pub forward: f32,
    /// Reel, -1…1.
    pub aux: f32,
}

/// Deadzone with rescaling: |v| ≤ dz → 0, then linear up to ±1.
pub fn deadzone(v: f32, dz: f32) -> f32 {
    let v = v.clamp(-1.0, 1.0);
    let dz = dz.clamp(0.0, 0.95);
    if v.abs() <= dz {
        0.0
    } else {
        v.signum() * (v.abs() - dz) / (1.0 - dz)
    }
}

/// What the gamepad backend says, for the line on screen.
#[derive(Debug, Clone, PartialEq)]
pub enum PadNotice {
    /// A pad is read.
    Connected {
        /// The kernel's name of the device.
        name: String,
        /// The layout it is read with.
        layout: String,
    },
    /// No event device looks like a pad (buttons and absolute axes).
    NoPad,
    /// Event devices exist that this user may not read.
    NoPermission {
        /// How many were refused.
        denied: usize,
        /// One of them, for the message.
        example: String,
    },
    /// A pad that no layout reads.
    NoLayout {
        /// The kernel's name of the device.
        name: String,
    },
    /// The pad went away; its drive was zeroed.
    Unplugged {
        /// The kernel's name of the device.
        name: String,
    },
    /// This build has no way to read a pad on this system.
    NoBackend {
        /// Why.
        why: String,
    },
}

impl PadNotice {
    /// The line to show, and whether it is a problem (red) rather than a note; `None` when
    /// all is well.
    pub fn line(&self) -> Option<(String, bool)> {
        match self {
            PadNotice::Connected { .. } => None,
            PadNotice::NoPad => Some((
                "GAMEPAD: none found in /dev/input: plug one in (the console keeps looking); the keys work meanwhile".into(),
                false,
            )),
            PadNotice::NoPermission { denied, example } => Some((
                format!(
                    "GAMEPAD: no permission to read {example} ({denied} input devices refused): add yourself to the `input` group (sudo usermod -aG input $USER), then log in again"
                ),
                true,
            )),
            PadNotice::NoLayout { name } => Some((
                format!(
                    "GAMEPAD: no layout reads \"{name}\": add one under [gamepad] in the console config (docs/console.md)"
                ),
                true,
            )),
            PadNotice::Unplugged { name } => Some((
                format!(
                    "GAMEPAD UNPLUGGED ({name}): thrust zeroed, holding height; replug it or drive with the keys"
                ),
                true,
            )),
            PadNotice::NoBackend { why } => Some((format!("GAMEPAD: not available: {why}"), true)),
        }
    }
}

/// What the console knows of its gamepad.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PadView {
    /// The backend's last notice (`None`: no gamepad asked for).
    pub notice: Option<PadNotice>,
    /// The mapping's tuning.
    pub config: PadConfig,
}

/// What a gamepad backend sends the console.
#[derive(Debug, Clone, PartialEq)]
pub enum PadMsg {
    /// The pad's state of one poll (sent at a steady rate while a pad is read).
    State(PadState),
    /// Something to tell the operator (a pad found, lost, missing or unreadable).
    Notice(PadNotice),
}

/// The pad mapper: remembers the previous buttons for edge detection.
#[derive(Debug, Clone, Default)]
pub struct Pad {
    config: PadConfig,
    prev: u16,
}

impl Pad {
    /// A mapper with a configuration.
    pub fn new(config: PadConfig) -> Pad {
        Pad { config, prev: 0 }
    }

    /// Treat every button as held: a button already down when a pad (re)appears acts only
    /// after it was released and pressed again.
    pub fn hold_all(&mut self) {
        self.prev = u16::MAX;
    }

    /// Map one poll, `dt_s` seconds after the previous one: the drive, and the actions of
    /// buttons that went down since the last poll (held buttons do not repeat).
    pub fn update(&mut self, s: &PadState, dt_s: f32, holding: bool) -> (Drive, Vec<Action>) {
        let c = self.config;
        let held = |r: Role| s.buttons & r.bit() != 0;
        let drive = Drive {
            d_height: s.left_y.clamp(-1.0, 1.0) * c.height_rate * dt_s,
            d_yaw: -s.right_x.clamp(-1.0, 1.0) * c.yaw_rate * dt_s,
            forward: (s.rt.clamp(0.0, 1.0) - s.lt.clamp(0.0, 1.0)).clamp(-1.0, 1.0),
            aux: f32::from(u8::from(held(Role::ReelOut))) - f32::from(u8::from(held(Role::ReelIn))),
        };
        let pressed = s.buttons & !self.prev;
        self.prev = s.buttons;
        let mut actions = Vec::new();
        let down = |r: Role| pressed & r.bit() != 0;
        if down(Role::Estop) {
            actions.push(Action::EstopAll);
        }
        if down(Role::Prev) {
            actions.push(Action::SelectPrev);
        }
        if down(Role::Next) {
            actions.push(Action::SelectNext);
        }
        if down(Role::Manual) {
            actions.push(if holding {
                Action::Stop
            } else {
                Action::TakeManual
            });
        }
        if down(Role::Auto) {
            actions.push(Action::Autonomy);
        }
        (drive, actions)
    }
}

/// Where a backend's messages go (from its thread); `false` when the console is gone.
pub type Sink = Box<dyn FnMut(PadMsg) -> bool + Send>;

/// Start reading a pad for the console: on Linux the evdev backend on `/dev/input`;
/// elsewhere gilrs with the `gamepad` feature; otherwise a [`PadNotice::NoBackend`].
pub fn spawn(settings: Settings, sink: Sink) {
    #[cfg(target_os = "linux")]
    {
        spawn_backend(evdev::Evdev::new("/dev/input"), settings, sink);
    }
    #[cfg(all(not(target_os = "linux"), feature = "gamepad"))]
    {
        let mut sink = sink;
        let config = settings.config;
        if let Err(why) = spawn_gilrs(config, &mut sink) {
            sink(PadMsg::Notice(PadNotice::NoBackend {
                why: format!("gilrs: {why}"),
            }));
        }
    }
    #[cfg(all(not(target_os = "linux"), not(feature = "gamepad")))]
    {
        let (_, mut sink) = (settings, sink);
        sink(PadMsg::Notice(PadNotice::NoBackend {
            why: "this build reads pads on Linux only (build with the `gamepad` feature for gilrs)"
                .into(),
        }));
    }
}

/// Run a [`backend::Backend`] on `kernel` in a thread, polling every 10 ms, until the sink
/// refuses a message.
pub fn spawn_backend<K: device::Kernel + 'static>(kernel: K, settings: Settings, sink: Sink) {
    let sink = std::sync::Arc::new(std::sync::Mutex::new(sink));
    let s2 = sink.clone();
    let started = std::thread::Builder::new()
        .name("gamepad".into())
        .spawn(move || {
            let t0 = std::time::Instant::now();
            let mut b = backend::Backend::new(kernel, settings);
            loop {
                let now = t0.elapsed().as_millis() as u64;
                for m in b.poll(now) {
                    let Ok(mut send) = s2.lock() else { return };
                    if !send(m) {
                        return;
                    }
                }
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
        });
    if let Err(e) = started
        && let Ok(mut send) = sink.lock()
    {
        send(PadMsg::Notice(PadNotice::NoBackend {
            why: format!("cannot start the gamepad thread: {e}"),
        }));
    }
}

/// A real pad through gilrs (feature `gamepad`): polls in a thread and sends states.
#[cfg(feature = "gamepad")]
pub fn spawn_gilrs(config: PadConfig, sink: &mut Sink) -> Result<(), String> {
    use gilrs::{Axis, Button as GB, Gilrs};
    let mut gilrs = Gilrs::new().map_err(|e| e.to_string())?;
    let mut sink = std::mem::replace(sink, Box::new(|_| false));
    std::thread::Builder::new()
        .name("gamepad".into())
        .spawn(move || {
            loop {
                while gilrs.next_event().is_some() {}
                if let Some((_, pad)) = gilrs.gamepads().next() {
                    let b = |g: GB, r: Role| if pad.is_pressed(g) { r.bit() } else { 0 };
                    let trig = |g: GB| pad.button_data(g).map(|d| d.value()).unwrap_or(0.0);
                    let s = PadState {
                        left_y: deadzone(pad.value(Axis::LeftStickY), config.deadzone),
                        right_x: deadzone(pad.value(Axis::RightStickX), config.deadzone),
                        lt: trig(GB::LeftTrigger2),
                        rt: trig(GB::RightTrigger2),
                        buttons: b(GB::South, Role::Auto)
                            | b(GB::East, Role::Manual)
                            | b(GB::West, Role::Auto)
                            | b(GB::North, Role::Auto)
                            | b(GB::LeftTrigger, Role::ReelIn)
                            | b(GB::RightTrigger, Role::ReelOut)
                            | b(GB::Select, Role::Estop)
                            | b(GB::DPadUp, Role::Prev)
                            | b(GB::DPadDown, Role::Next),
                    };
                    if !sink(PadMsg::State(s)) {
                        return;
                    }
                }
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
        })
        .map_err(|e| e.to_string())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadzone_zeroes_small_deflections_and_rescales_the_rest() {
        assert_eq!(deadzone(0.1, 0.15), 0.0);
        assert_eq!(deadzone(-0.15, 0.15), 0.0);
        assert!((deadzone(1.0, 0.15) - 1.0).abs() < 1e-6);
        assert!((deadzone(-0.575, 0.15) + 0.5).abs() < 1e-6);
        assert!(
            (deadzone(3.0, 0.15) - 1.0).abs() < 1e-6,
            "out-of-range input is clamped"
        );
    }

    #[test]
    fn sticks_drive_height_and_yaw_rates_and_triggers_thrust() {
        let mut pad = Pad::new(PadConfig::default());
        let s = PadState {
            left_y: 1.0,
            right_x: 1.0,
            lt: 0.2,
            rt: 0.7,
            buttons: Role::ReelOut.bit(),
        };
        let (d, _) = pad.update(&s, 0.1, true);
        assert!(
            (d.d_height - 0.05).abs() < 1e-6,
            "full stick up for 0.1 s = 0.5 m/s · 0.1 s"
        );
        assert!(
            (d.d_yaw + 0.1).abs() < 1e-6,
            "right stick right turns clockwise (yaw decreases)"
        );
        assert!((d.forward - 0.5).abs() < 1e-6, "RT − LT");
        assert_eq!(d.aux, 1.0);
        let (idle, _) = pad.update(&PadState::default(), 0.1, true);
        assert_eq!(idle, Drive::default(), "a centred pad moves nothing");
    }

    #[test]
    fn held_buttons_fire_once_on_the_press_edge() {
        let mut pad = Pad::new(PadConfig::default());
        let b = PadState {
            buttons: Role::Manual.bit(),
            ..Default::default()
        };
        assert_eq!(pad.update(&b, 0.02, false).1, vec![Action::TakeManual]);
        assert!(
            pad.update(&b, 0.02, false).1.is_empty(),
            "still held: no repeat"
        );
        assert!(pad.update(&PadState::default(), 0.02, false).1.is_empty());
        assert_eq!(
            pad.update(&b, 0.02, true).1,
            vec![Action::Stop],
            "B while holding stops"
        );
        let estop = PadState {
            buttons: Role::Estop.bit() | Role::Auto.bit(),
            ..Default::default()
        };
        assert_eq!(
            pad.update(&estop, 0.02, true).1,
            vec![Action::EstopAll, Action::Autonomy]
        );
    }

    #[test]
    fn a_button_held_while_the_pad_appears_waits_for_its_next_press() {
        let mut pad = Pad::new(PadConfig::default());
        pad.hold_all();
        let b = PadState {
            buttons: Role::Estop.bit(),
            ..Default::default()
        };
        assert!(pad.update(&b, 0.02, false).1.is_empty());
        pad.update(&PadState::default(), 0.02, false);
        assert_eq!(pad.update(&b, 0.02, false).1, vec![Action::EstopAll]);
    }
}
