//! Servo and ESC pulse widths, and their mapping onto a PWM timer's duty.
//!
//! Both run at 50 Hz (20 000 µs period). A servo takes 0–180° over a configurable pulse
//! range (the original's ESP32Servo used 550–2450 µs); an ESC takes 1100 µs (off) to
//! 2000 µs (full). The brain already produces ESC pulse widths (`Actuators::motors_us`) and
//! servo degrees; this module clamps them and turns them into timer duty counts.

/// A PWM timer's period and resolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PwmTiming {
    /// Period in µs (20 000 at 50 Hz).
    pub period_us: u32,
    /// Duty resolution in bits (LEDC allows up to 14 at 50 Hz on the ESP32-C3).
    pub resolution_bits: u8,
}

impl PwmTiming {
    /// 50 Hz with 14-bit duty: one count ≈ 1.22 µs.
    pub const SERVO_50HZ_14BIT: PwmTiming = PwmTiming {
        period_us: 20_000,
        resolution_bits: 14,
    };

    /// Largest duty count (= always high).
    pub fn max_duty(&self) -> u32 {
        (1u32 << self.resolution_bits.min(20)) - 1
    }

    /// Duty count for a pulse of `pulse_us`, rounded to nearest, clamped to the period.
    pub fn duty_for_us(&self, pulse_us: u32) -> u32 {
        if self.period_us == 0 {
            return 0;
        }
        let pulse = u64::from(pulse_us.min(self.period_us));
        let full = u64::from(self.max_duty()) + 1;
        let duty = (pulse * full + u64::from(self.period_us) / 2) / u64::from(self.period_us);
        (duty as u32).min(self.max_duty())
    }

    /// Pulse width in µs that a duty count produces (for checks and logs).
    pub fn us_for_duty(&self, duty: u32) -> u32 {
        let full = u64::from(self.max_duty()) + 1;
        ((u64::from(duty.min(self.max_duty())) * u64::from(self.period_us) + full / 2) / full)
            as u32
    }
}

/// Servo pulse range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ServoRange {
    /// Pulse at 0°, µs.
    pub min_us: u16,
    /// Pulse at 180°, µs.
    pub max_us: u16,
}

impl ServoRange {
    /// The original firmware's range (ESP32Servo attach 550–2450 µs).
    pub const ORIGINAL: ServoRange = ServoRange {
        min_us: 550,
        max_us: 2450,
    };

    /// Pulse for `deg` (clamped to 0–180; NaN parks at 90°).
    pub fn pulse_us(&self, deg: f32) -> u16 {
        let d = if deg.is_nan() {
            90.0
        } else {
            deg.clamp(0.0, 180.0)
        };
        let lo = f32::from(self.min_us);
        let hi = f32::from(self.max_us);
        let us = lo + (hi - lo) * d / 180.0;
        libm::roundf(us) as u16
    }
}

/// ESC pulse limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EscRange {
    /// Off / arming pulse, µs.
    pub min_us: u16,
    /// Full-throttle pulse, µs (also the calibration high).
    pub max_us: u16,
}

impl EscRange {
    /// 1100–2000 µs, the original's attach range.
    pub const ORIGINAL: EscRange = EscRange {
        min_us: 1100,
        max_us: 2000,
    };

    /// `pulse_us` clamped into the range (the brain's output passes through here, so a
    /// bad value can never leave the pin outside it).
    pub fn clamp(&self, pulse_us: u16) -> u16 {
        pulse_us.clamp(self.min_us, self.max_us)
    }
}

/// The four outputs of a blimp, as timer duty counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OutputDuties {
    /// Servo 0, servo 1.
    pub servos: [u32; 2],
    /// ESC 0, ESC 1.
    pub escs: [u32; 2],
}

/// Maps the brain's servo degrees and ESC pulse widths to duty counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OutputMap {
    /// Timer of all four channels.
    pub timing: PwmTiming,
    /// Servo range (both servos).
    pub servo: ServoRange,
    /// ESC range (both ESCs).
    pub esc: EscRange,
}

impl Default for OutputMap {
    fn default() -> Self {
        Self {
            timing: PwmTiming::SERVO_50HZ_14BIT,
            servo: ServoRange::ORIGINAL,
            esc: EscRange::ORIGINAL,
        }
    }
}

impl OutputMap {
    /// Duties for servo angles (deg) and ESC pulses (µs).
    pub fn duties(&self, servos_deg: [f32; 2], motors_us: [u16; 2]) -> OutputDuties {
        OutputDuties {
            servos: servos_deg.map(|d| self.timing.duty_for_us(u32::from(self.servo.pulse_us(d)))),
            escs: motors_us.map(|us| self.timing.duty_for_us(u32::from(self.esc.clamp(us)))),
        }
    }

    /// The safe output: servos at 90°, ESCs at their minimum pulse.
    pub fn safe(&self) -> OutputDuties {
        self.duties([90.0; 2], [self.esc.min_us; 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::prelude::rust_2024::*;

    #[test]
    fn esc_limits_map_to_expected_duty_at_50hz_14bit() {
        let t = PwmTiming::SERVO_50HZ_14BIT;
        // 1100/20000 * 16384 = 901.12 ; 2000/20000 * 16384 = 1638.4
        assert_eq!(t.duty_for_us(1100), 901);
        assert_eq!(t.duty_for_us(2000), 1638);
        assert_eq!(t.duty_for_us(0), 0);
        assert_eq!(t.duty_for_us(50_000), t.max_duty());
    }

    #[test]
    fn duty_round_trips_within_one_count() {
        let t = PwmTiming::SERVO_50HZ_14BIT;
        for us in (500..2600).step_by(7) {
            let back = t.us_for_duty(t.duty_for_us(us));
            assert!(back.abs_diff(us) <= 1, "{us} -> {back}");
        }
    }

    #[test]
    fn servo_maps_degrees_over_the_original_range_and_clamps() {
        let s = ServoRange::ORIGINAL;
        assert_eq!(s.pulse_us(0.0), 550);
        assert_eq!(s.pulse_us(90.0), 1500);
        assert_eq!(s.pulse_us(180.0), 2450);
        assert_eq!(s.pulse_us(-40.0), 550);
        assert_eq!(s.pulse_us(400.0), 2450);
        assert_eq!(s.pulse_us(f32::NAN), 1500);
    }

    #[test]
    fn esc_pulses_outside_range_are_clamped_before_the_pin() {
        let m = OutputMap::default();
        let d = m.duties([90.0, 90.0], [0, 65_000]);
        assert_eq!(d.escs[0], m.timing.duty_for_us(1100));
        assert_eq!(d.escs[1], m.timing.duty_for_us(2000));
        assert_eq!(m.safe().escs, [m.timing.duty_for_us(1100); 2]);
        assert_eq!(m.safe().servos, [m.timing.duty_for_us(1500); 2]);
    }
}
