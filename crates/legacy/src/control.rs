//! mochi intentions → the original's 13-float control vector, and the original ground
//! station's canned sequences.
//!
//! Vector semantics (original §1.3): `[0]` mode (0 stop, 1 manual, 2 autonomous with
//! balloon/goal alternation, 3 balloon, 4 goal, 5 select/feedback), `[1]` fx, `[2]` height
//! **increment**, `[3]` roll torque (always 0), `[4]` yaw **increment**, `[5]` aux (reel),
//! `[6]` feedback enable, `[7]` target colour (0), `[11]` reload parameters.
//!
//! In Manual the firmware sets `z_sp = z_now + 5·v[2]` while `v[2] ≠ 0` and holds otherwise
//! (yaw likewise with `v[4]`). mochi's console sends absolute setpoints; [`ManualMapper`]
//! turns them into `(target − last telemetry) / 5`, clamped, with a dead band so a blimp at its
//! setpoint gets 0 (hold). Without telemetry it sends 0 (hold): it cannot know the error.

use mochi_proto::ids::Mac;
use mochi_proto::radio::{ManualInputs, Mode};

use crate::codec::{CONTROL_LEN, Frame};

/// Indices into the control vector.
pub mod idx {
    /// Mode.
    pub const MODE: usize = 0;
    /// Forward force.
    pub const FX: usize = 1;
    /// Height increment.
    pub const HEIGHT: usize = 2;
    /// Roll torque (unused by the ground station).
    pub const TX: usize = 3;
    /// Yaw increment.
    pub const YAW: usize = 4;
    /// Aux / reel.
    pub const AUX: usize = 5;
    /// Feedback (telemetry) enable.
    pub const FEEDBACK: usize = 6;
    /// Target colour.
    pub const COLOUR: usize = 7;
    /// Reload parameters from flash.
    pub const RELOAD: usize = 11;
}

/// The original's mode codes (`params[0]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegacyMode {
    /// 0: motors off, servos parked.
    Stop = 0,
    /// 1: manual (increments).
    Manual = 1,
    /// 2: autonomous, balloon ↔ goal alternation (also "keep running" after 3 or 4).
    Auto = 2,
    /// 3: autonomous, balloon.
    Ball = 3,
    /// 4: autonomous, goal.
    Goal = 4,
    /// 5: select/feedback (the firmware turns it into manual hold).
    Select = 5,
}

impl LegacyMode {
    /// The float sent in `[0]`.
    pub fn code(self) -> f32 {
        self as u8 as f32
    }
}

/// A control vector under construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlVector(pub [f32; CONTROL_LEN]);

impl ControlVector {
    /// Mode `m`, everything else 0.
    pub fn mode(m: LegacyMode) -> Self {
        let mut v = [0.0; CONTROL_LEN];
        v[idx::MODE] = m.code();
        Self(v)
    }

    /// With feedback enable `[6]`.
    pub fn feedback(mut self, on: bool) -> Self {
        self.0[idx::FEEDBACK] = if on { 1.0 } else { 0.0 };
        self
    }

    /// With reload `[11]` = 1.
    pub fn reload(mut self) -> Self {
        self.0[idx::RELOAD] = 1.0;
        self
    }

    /// The `C` frame to `mac`.
    pub fn to(self, mac: Mac) -> Frame {
        Frame::Control(mac, self.0)
    }
}

/// A frame and the delay before it, relative to the start of its sequence.
pub type Timed = (u64, Frame);

/// Setup of one blimp: `A` + `G` + `C(0, …, [11]=1)`.
pub fn setup(mac: Mac) -> Vec<Timed> {
    vec![
        (0, Frame::AddPeer(mac)),
        (0, Frame::RegisterGround(mac)),
        (0, ControlVector::mode(LegacyMode::Stop).reload().to(mac)),
    ]
}

/// Delay between the two packets of the original's autonomy starts and stop, ms.
pub const CANNED_GAP_MS: u64 = 200;

/// A mochi mode request as the original ground station sent it. `None` for modes the
/// original has no equivalent of (Manual goes through [`ManualMapper`]; Land does not exist).
pub fn mode_sequence(mac: Mac, mode: Mode, feedback: bool) -> Option<Vec<Timed>> {
    let c = |m| ControlVector::mode(m).feedback(feedback).to(mac);
    Some(match mode {
        // stopOne: (5, …) then (0, …).
        Mode::Stop => vec![(0, c(LegacyMode::Select)), (50, c(LegacyMode::Stop))],
        // startAutonomousBall / Goal: (3|4, …), 0.2 s later (2, …).
        Mode::AutoBalloon => vec![
            (0, c(LegacyMode::Ball)),
            (CANNED_GAP_MS, c(LegacyMode::Auto)),
        ],
        Mode::AutoGoal => vec![
            (0, c(LegacyMode::Goal)),
            (CANNED_GAP_MS, c(LegacyMode::Auto)),
        ],
        Mode::Auto => vec![(0, c(LegacyMode::Auto))],
        Mode::Manual => vec![(0, c(LegacyMode::Manual))],
        Mode::Land => return None,
    })
}

/// The mode code a blimp keeps running with after a mochi mode (used in reload packets).
pub fn steady_code(mode: Mode) -> LegacyMode {
    match mode {
        Mode::Stop | Mode::Land => LegacyMode::Stop,
        Mode::Manual => LegacyMode::Manual,
        Mode::Auto | Mode::AutoBalloon | Mode::AutoGoal => LegacyMode::Auto,
    }
}

/// Settings of the absolute → increment translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManualSettings {
    /// The firmware's factor on the increment (5 in the original).
    pub gain: f32,
    /// Largest increment sent (|v[2]|, |v[4]|); the original stick gave at most 0.3.
    pub max_increment: f32,
    /// Height error below which 0 (hold) is sent, m.
    pub height_deadband: f32,
    /// Yaw error below which 0 (hold) is sent, in the firmware's yaw unit.
    pub yaw_deadband: f32,
    /// The firmware's yaw unit is degrees (mochi's is radians).
    pub yaw_in_degrees: bool,
}

impl Default for ManualSettings {
    fn default() -> Self {
        Self {
            gain: 5.0,
            max_increment: 0.6,
            height_deadband: 0.05,
            yaw_deadband: 0.02,
            yaw_in_degrees: false,
        }
    }
}

/// Translates the console's absolute Manual setpoints into the original's increments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManualMapper {
    /// Settings.
    pub settings: ManualSettings,
}

fn wrap(a: f32, half_turn: f32) -> f32 {
    let full = 2.0 * half_turn;
    let mut x = (a + half_turn) % full;
    if x < 0.0 {
        x += full;
    }
    x - half_turn
}

impl ManualMapper {
    /// A mapper with these settings.
    pub fn new(settings: ManualSettings) -> Self {
        Self { settings }
    }

    /// The increment that moves `now` to `target` in one firmware step, or 0 inside the band.
    fn increment(&self, error: f32, band: f32) -> f32 {
        if !error.is_finite() || error.abs() < band {
            return 0.0;
        }
        let m = self.settings.max_increment;
        (error / self.settings.gain).clamp(-m, m)
    }

    /// The manual `C` vector for `inputs` (mochi: height m, yaw rad, fx and aux −1..1),
    /// given the last telemetry `(height, yaw in the firmware's unit)` if any.
    pub fn vector(
        &self,
        inputs: &ManualInputs,
        last: Option<(f32, f32)>,
        feedback: bool,
    ) -> ControlVector {
        let mut v = ControlVector::mode(LegacyMode::Manual).feedback(feedback);
        v.0[idx::FX] = if inputs.fx.is_finite() {
            inputs.fx.clamp(-1.0, 1.0)
        } else {
            0.0
        };
        v.0[idx::AUX] = if inputs.aux.is_finite() {
            inputs.aux.clamp(-1.0, 1.0)
        } else {
            0.0
        };
        if let Some((h, y)) = last {
            v.0[idx::HEIGHT] = self.increment(inputs.height_sp - h, self.settings.height_deadband);
            let (target, half) = if self.settings.yaw_in_degrees {
                (inputs.yaw_sp.to_degrees(), 180.0)
            } else {
                (inputs.yaw_sp, core::f32::consts::PI)
            };
            v.0[idx::YAW] = self.increment(wrap(target - y, half), self.settings.yaw_deadband);
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const M: Mac = Mac([1, 2, 3, 4, 5, 6]);

    fn inputs(h: f32, y: f32) -> ManualInputs {
        ManualInputs {
            height_sp: h,
            yaw_sp: y,
            fx: 0.4,
            aux: -0.5,
        }
    }

    #[test]
    fn absolute_setpoints_become_increments_the_firmware_multiplies_by_five() {
        let m = ManualMapper::new(ManualSettings::default());
        let v = m.vector(&inputs(3.0, 0.5), Some((2.0, 0.3)), true);
        assert_eq!(v.0[idx::MODE], 1.0);
        // The firmware sets z_sp = z + 5·v[2]: it must land on the target.
        assert!((2.0 + 5.0 * v.0[idx::HEIGHT] - 3.0).abs() < 1e-6);
        assert!((0.3 + 5.0 * v.0[idx::YAW] - 0.5).abs() < 1e-6);
        assert_eq!(v.0[idx::FX], 0.4);
        assert_eq!(v.0[idx::AUX], -0.5);
        assert_eq!(v.0[idx::FEEDBACK], 1.0);
    }

    #[test]
    fn at_the_setpoint_or_without_telemetry_it_holds() {
        let m = ManualMapper::new(ManualSettings::default());
        let v = m.vector(&inputs(2.01, 0.3), Some((2.0, 0.3)), false);
        assert_eq!((v.0[idx::HEIGHT], v.0[idx::YAW]), (0.0, 0.0));
        let v = m.vector(&inputs(9.0, 2.0), None, false);
        assert_eq!((v.0[idx::HEIGHT], v.0[idx::YAW]), (0.0, 0.0));
        assert_eq!(v.0[idx::FEEDBACK], 0.0);
    }

    #[test]
    fn large_errors_are_clamped_and_yaw_takes_the_short_way() {
        let m = ManualMapper::new(ManualSettings::default());
        let v = m.vector(&inputs(50.0, -3.0), Some((0.0, 3.0)), true);
        assert_eq!(v.0[idx::HEIGHT], 0.6);
        // From +3.0 to −3.0 rad is +0.28 rad across ±π, not −6 rad.
        assert!(
            v.0[idx::YAW] > 0.0 && v.0[idx::YAW] < 0.1,
            "{}",
            v.0[idx::YAW]
        );
    }

    #[test]
    fn yaw_in_degrees_when_the_firmware_reports_degrees() {
        let s = ManualSettings {
            yaw_in_degrees: true,
            ..Default::default()
        };
        let v =
            ManualMapper::new(s).vector(&inputs(1.0, 0.5f32.to_radians()), Some((1.0, 0.0)), true);
        assert!((5.0 * v.0[idx::YAW] - 0.5).abs() < 1e-4);
    }

    #[test]
    fn canned_sequences_are_the_original_ground_stations() {
        let s = mode_sequence(M, Mode::AutoBalloon, false).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0], (0, ControlVector::mode(LegacyMode::Ball).to(M)));
        assert_eq!(s[1], (200, ControlVector::mode(LegacyMode::Auto).to(M)));
        let s = mode_sequence(M, Mode::AutoGoal, false).unwrap();
        assert_eq!(s[0].1, ControlVector::mode(LegacyMode::Goal).to(M));
        let s = mode_sequence(M, Mode::Stop, false).unwrap();
        assert_eq!(s[0].1, ControlVector::mode(LegacyMode::Select).to(M));
        assert_eq!(s[1].1, ControlVector::mode(LegacyMode::Stop).to(M));
        assert!(mode_sequence(M, Mode::Land, false).is_none());
        let s = setup(M);
        assert_eq!(s[0].1, Frame::AddPeer(M));
        assert_eq!(s[1].1, Frame::RegisterGround(M));
        match &s[2].1 {
            Frame::Control(m, v) => {
                assert_eq!(*m, M);
                assert_eq!(v[idx::MODE], 0.0);
                assert_eq!(v[idx::RELOAD], 1.0);
            }
            f => panic!("{f:?}"),
        }
    }
}
