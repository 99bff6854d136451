//! Battery voltage from an ADC reading: linear scaling and the original's EMA.
//!
//! The original read a 10-bit value on pin D8 and computed `V = raw · 1.7 / 1023`
//! (a divider in front of the ADC), smoothed by an EMA with γ = 0.999 per loop. The scale
//! here is explicit: ADC millivolts at full scale, full-scale count and divider ratio, so
//! the same code serves the ESP32-C3's 12-bit ADC with its own attenuation.

/// Linear ADC → battery volts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BatteryScale {
    /// Count at full scale (1023 for 10 bits, 4095 for 12 bits).
    pub full_scale_count: u16,
    /// Volts at the pin for `full_scale_count`.
    pub full_scale_v: f32,
    /// Battery volts per pin volt (divider ratio, ≥ 1).
    pub divider: f32,
}

impl BatteryScale {
    /// The original firmware's constant: `raw · 1.7 / 1023`.
    pub const ORIGINAL: BatteryScale = BatteryScale {
        full_scale_count: 1023,
        full_scale_v: 1.7,
        divider: 1.0,
    };

    /// Volts for a raw count (counts above full scale are clamped).
    pub fn volts(&self, raw: u16) -> f32 {
        if self.full_scale_count == 0 {
            return 0.0;
        }
        let r = raw.min(self.full_scale_count);
        f32::from(r) * self.full_scale_v / f32::from(self.full_scale_count) * self.divider
    }

    /// Volts for a pin reading already in millivolts (esp-hal's calibrated ADC).
    pub fn volts_from_pin_mv(&self, mv: u16) -> f32 {
        f32::from(mv) * 1e-3 * self.divider
    }
}

/// Exponential moving average seeded by the first sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ema {
    gamma: f32,
    value: Option<f32>,
}

impl Ema {
    /// `gamma` is the weight of the old value (0.999 in the original), clamped to 0..1.
    pub fn new(gamma: f32) -> Self {
        let gamma = if gamma.is_nan() {
            0.0
        } else {
            gamma.clamp(0.0, 1.0)
        };
        Self { gamma, value: None }
    }

    /// Adds a sample (non-finite samples are ignored) and returns the average.
    pub fn update(&mut self, x: f32) -> Option<f32> {
        if x.is_finite() {
            self.value = Some(match self.value {
                None => x,
                Some(v) => self.gamma * v + (1.0 - self.gamma) * x,
            });
        }
        self.value
    }

    /// The current average (None before the first sample).
    pub fn value(&self) -> Option<f32> {
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::prelude::rust_2024::*;

    #[test]
    fn original_scale_matches_formula() {
        let s = BatteryScale::ORIGINAL;
        assert!((s.volts(1023) - 1.7).abs() < 1e-6);
        assert!((s.volts(512) - 512.0 * 1.7 / 1023.0).abs() < 1e-6);
        assert_eq!(s.volts(0), 0.0);
        assert!((s.volts(4000) - 1.7).abs() < 1e-6, "over-range clamps");
    }

    #[test]
    fn divider_scales_pin_millivolts() {
        let s = BatteryScale {
            full_scale_count: 4095,
            full_scale_v: 2.5,
            divider: 2.0,
        };
        assert!((s.volts_from_pin_mv(1850) - 3.7).abs() < 1e-5);
        assert!((s.volts(4095) - 5.0).abs() < 1e-5);
    }

    #[test]
    fn ema_seeds_then_converges_and_ignores_nan() {
        let mut e = Ema::new(0.9);
        assert_eq!(e.value(), None);
        assert_eq!(e.update(4.0), Some(4.0));
        assert_eq!(e.update(f32::NAN), Some(4.0));
        for _ in 0..200 {
            e.update(3.0);
        }
        assert!((e.value().unwrap_or(0.0) - 3.0).abs() < 1e-3);
    }
}
