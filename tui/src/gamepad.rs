//! Gamepad driving after the original's Xbox layout (left stick height, right stick yaw,
//! right trigger forward, left trigger back, RB − LB reel), with a deadzone and edge-detected
//! buttons (the original re-triggered a held button on every loop). The mapping is plain code;
//! reading a real pad (gilrs, which needs libudev) sits behind the `gamepad` feature.

use crate::action::Action;

/// Stick and trigger values of one poll, each -1…1 (triggers 0…1).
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
    /// Buttons held, a bit per [`Button`].
    pub buttons: u16,
}

/// The buttons the console uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u16)]
pub enum Button {
    /// A: back to autonomy.
    A = 1,
    /// B: take Manual (or stop, when already holding), like the original's stop/manual toggle.
    B = 2,
    /// X: autonomy, balloon only (not offered yet: maps to autonomy).
    X = 4,
    /// Y: autonomy, goal only (not offered yet: maps to autonomy).
    Y = 8,
    /// LB: reel in.
    Lb = 16,
    /// RB: reel out.
    Rb = 32,
    /// Back / View: E-STOP ALL.
    Back = 64,
    /// D-pad up: previous blimp.
    Up = 128,
    /// D-pad down: next blimp.
    Down = 256,
}

/// Tuning of the mapping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PadConfig {
    /// Stick deadzone (the original used 0.15).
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
    if v.abs() <= dz {
        0.0
    } else {
        v.signum() * (v.abs() - dz) / (1.0 - dz)
    }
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

    /// Map one poll, `dt_s` seconds after the previous one: the drive, and the actions of
    /// buttons that went down since the last poll (held buttons do not repeat).
    pub fn update(&mut self, s: &PadState, dt_s: f32, holding: bool) -> (Drive, Vec<Action>) {
        let c = self.config;
        let drive = Drive {
            d_height: deadzone(s.left_y, c.deadzone) * c.height_rate * dt_s,
            d_yaw: -deadzone(s.right_x, c.deadzone) * c.yaw_rate * dt_s,
            forward: (s.rt.clamp(0.0, 1.0) - s.lt.clamp(0.0, 1.0)).clamp(-1.0, 1.0),
            aux: f32::from(u8::from(s.buttons & Button::Rb as u16 != 0))
                - f32::from(u8::from(s.buttons & Button::Lb as u16 != 0)),
        };
        let pressed = s.buttons & !self.prev;
        self.prev = s.buttons;
        let mut actions = Vec::new();
        let down = |b: Button| pressed & b as u16 != 0;
        if down(Button::Back) {
            actions.push(Action::EstopAll);
        }
        if down(Button::Up) {
            actions.push(Action::SelectPrev);
        }
        if down(Button::Down) {
            actions.push(Action::SelectNext);
        }
        if down(Button::B) {
            actions.push(if holding {
                Action::Stop
            } else {
                Action::TakeManual
            });
        }
        if down(Button::A) || down(Button::X) || down(Button::Y) {
            actions.push(Action::Autonomy);
        }
        (drive, actions)
    }
}

/// A real pad through gilrs (feature `gamepad`): polls in a thread and sends states.
#[cfg(feature = "gamepad")]
pub fn spawn_gilrs(tx: tokio::sync::mpsc::Sender<PadState>) -> Result<(), String> {
    use gilrs::{Axis, Button as GB, Gilrs};
    let mut gilrs = Gilrs::new().map_err(|e| e.to_string())?;
    std::thread::Builder::new()
        .name("gamepad".into())
        .spawn(move || {
            loop {
                while gilrs.next_event().is_some() {}
                if let Some((_, pad)) = gilrs.gamepads().next() {
                    let b = |g: GB, m: Button| if pad.is_pressed(g) { m as u16 } else { 0 };
                    let trig = |g: GB| pad.button_data(g).map(|d| d.value()).unwrap_or(0.0);
                    let s = PadState {
                        left_y: pad.value(Axis::LeftStickY),
                        right_x: pad.value(Axis::RightStickX),
                        lt: trig(GB::LeftTrigger2),
                        rt: trig(GB::RightTrigger2),
                        buttons: b(GB::South, Button::A)
                            | b(GB::East, Button::B)
                            | b(GB::West, Button::X)
                            | b(GB::North, Button::Y)
                            | b(GB::LeftTrigger, Button::Lb)
                            | b(GB::RightTrigger, Button::Rb)
                            | b(GB::Select, Button::Back)
                            | b(GB::DPadUp, Button::Up)
                            | b(GB::DPadDown, Button::Down),
                    };
                    if tx.blocking_send(s).is_err() {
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
            buttons: Button::Rb as u16,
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
        let (idle, _) = pad.update(
            &PadState {
                left_y: 0.1,
                right_x: -0.1,
                ..Default::default()
            },
            0.1,
            true,
        );
        assert_eq!(idle, Drive::default(), "inside the deadzone nothing moves");
    }

    #[test]
    fn held_buttons_fire_once_on_the_press_edge() {
        let mut pad = Pad::new(PadConfig::default());
        let b = PadState {
            buttons: Button::B as u16,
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
            buttons: Button::Back as u16 | Button::A as u16,
            ..Default::default()
        };
        assert_eq!(
            pad.update(&estop, 0.02, true).1,
            vec![Action::EstopAll, Action::Autonomy]
        );
    }
}
