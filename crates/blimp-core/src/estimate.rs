//! State estimation: barometer ground calibration, height and vertical speed, attitude, body
//! rates, battery, range, and sensor-fault detection.
//!
//! # Height filter
//! Height `h`, vertical speed `v` and an accelerometer bias `b` are estimated by a third-order
//! complementary filter (a fixed-gain observer, equivalent to a steady-state Kalman filter):
//! - *predict* every step with the world-vertical acceleration from the IMU,
//!   `a = (R·a_body)_z − g − b`: `h += v·dt + a·dt²/2`, `v += a·dt`;
//! - *correct* on every barometer sample with the innovation `e = z_baro − h` and the time since
//!   the last barometer sample `Δ`: `h += 3ω·Δ·e`, `v += 3ω²·Δ·e`, `b −= ω³·Δ·e`.
//!
//! The error dynamics have a triple pole at `−ω` (`height_omega`, rad/s): below `ω` the
//! barometer dominates (no drift), above it the accelerometer (no barometer noise and lag).
//! Without accelerometer samples the filter degrades gracefully to a barometer tracker whose
//! bias state absorbs the missing acceleration.
//!
//! # Barometer calibration
//! As the original: the first `baro_discard` samples (5) are thrown away, the next
//! `baro_average` (10) are averaged into the ground level; heights are relative to it.
//! Until then [`Estimate::calibrated`] is false and the height is 0.

use crate::math::{clamp, euler_from_quat, finite_or, unit_quat, wrap_pi};

/// Standard gravity, m/s².
pub const G: f32 = 9.80665;

/// Readings handed to [`crate::Blimp::step`] each step. `None` = no new sample this step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sensors {
    /// Barometric altitude in metres (any datum, e.g. `readAltitude(1013.25)`); the ground
    /// calibration removes the offset.
    pub baro_alt_m: Option<f32>,
    /// Body-frame specific force in m/s² (what an accelerometer reads: `[0, 0, +g]` at rest).
    pub accel: Option<[f32; 3]>,
    /// Body rates (roll, pitch, yaw rate) in rad/s.
    pub gyro: Option<[f32; 3]>,
    /// Orientation as a unit quaternion `[w, x, y, z]`, body → world (z up, yaw from north).
    pub quat: Option<[f32; 4]>,
    /// Forward range sensor in cm; values ≥ the invalid marker (999) or ≤ 0 count as no echo.
    pub range_cm: Option<f32>,
    /// Battery voltage in volts.
    pub battery_v: Option<f32>,
}

/// Fault bit: no IMU sample (quaternion or gyro) for longer than `imu_timeout_ms`.
pub const FAULT_IMU_STALLED: u16 = 1 << 0;
/// Fault bit: no barometer sample for longer than `baro_timeout_ms`.
pub const FAULT_BARO_STALLED: u16 = 1 << 1;
/// Fault bit: no valid range reading for longer than `range_timeout_ms`.
pub const FAULT_RANGE_ABSENT: u16 = 1 << 2;
/// Fault bit: battery below the low-battery threshold (set by the supervisor).
pub const FAULT_BATTERY_LOW: u16 = 1 << 3;
/// Fault bit: barometer ground calibration not finished.
pub const FAULT_UNCALIBRATED: u16 = 1 << 4;
/// Fault bit: the camera has not confirmed the requested mode (set by the camera manager).
pub const FAULT_CAMERA: u16 = 1 << 5;

/// Tuning of the estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorConfig {
    /// Barometer samples discarded at boot.
    pub baro_discard: u8,
    /// Barometer samples averaged into the ground level.
    pub baro_average: u8,
    /// Minimum spacing of calibration samples, ms (original 100).
    pub calib_spacing_ms: u32,
    /// Use the accelerometer in the height filter (false = barometer only).
    pub use_accel: bool,
    /// Crossover of the height complementary filter, rad/s.
    pub height_omega: f32,
    /// IMU stall timeout, ms.
    pub imu_timeout_ms: u32,
    /// Barometer stall timeout, ms.
    pub baro_timeout_ms: u32,
    /// Range-absent timeout, ms.
    pub range_timeout_ms: u32,
    /// Range readings at or above this value (cm) are invalid (the original's 999).
    pub range_invalid_cm: f32,
    /// Battery low-pass time constant, s.
    pub battery_tau_s: f32,
    /// EMA weights of the previous value for roll, pitch and yaw rate (0 = no smoothing).
    pub rate_gamma: [f32; 3],
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            baro_discard: 5,
            baro_average: 10,
            calib_spacing_ms: 100,
            use_accel: true,
            height_omega: 1.5,
            imu_timeout_ms: 200,
            baro_timeout_ms: 500,
            range_timeout_ms: 1000,
            range_invalid_cm: 999.0,
            battery_tau_s: 4.0,
            rate_gamma: [0.0; 3],
        }
    }
}

/// The current estimate of the blimp's state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Estimate {
    /// Height above the boot ground level, m.
    pub height: f32,
    /// Vertical speed, m/s (up positive).
    pub vz: f32,
    /// Estimated accelerometer bias along world z, m/s².
    pub accel_bias: f32,
    /// Roll, rad, in `[-π, π)`.
    pub roll: f32,
    /// Pitch, rad.
    pub pitch: f32,
    /// Yaw from north, rad, in `[-π, π)`.
    pub yaw: f32,
    /// Body rates (p, q, r), rad/s, smoothed.
    pub rates: [f32; 3],
    /// Filtered battery voltage, V (0 until the first sample).
    pub battery_v: f32,
    /// Latest valid range, cm.
    pub range_cm: Option<f32>,
    /// Barometer ground calibration done.
    pub calibrated: bool,
    /// `FAULT_*` bits.
    pub faults: u16,
}

/// The estimator (sans-IO; call [`Estimator::update`] every step).
#[derive(Clone, Debug)]
pub struct Estimator {
    cfg: EstimatorConfig,
    est: Estimate,
    baro_seen: u8,
    baro_sum: f32,
    ground: f32,
    started_ms: Option<u64>,
    last_ms: Option<u64>,
    last_imu_ms: Option<u64>,
    last_baro_ms: Option<u64>,
    last_range_ms: Option<u64>,
    last_calib_ms: Option<u64>,
    have_battery: bool,
    have_attitude: bool,
}

impl Estimator {
    /// A fresh estimator; the barometer calibration starts with the first sample.
    pub fn new(cfg: EstimatorConfig) -> Self {
        Self {
            cfg,
            est: Estimate::default(),
            baro_seen: 0,
            baro_sum: 0.0,
            ground: 0.0,
            started_ms: None,
            last_ms: None,
            last_imu_ms: None,
            last_baro_ms: None,
            last_range_ms: None,
            last_calib_ms: None,
            have_battery: false,
            have_attitude: false,
        }
    }

    /// Replaces the tuning (e.g. after a parameter change); the state is kept.
    pub fn set_config(&mut self, cfg: EstimatorConfig) {
        self.cfg = cfg;
    }

    /// The latest estimate.
    pub fn estimate(&self) -> &Estimate {
        &self.est
    }

    /// The barometer ground level (valid once calibrated), m.
    pub fn ground_level(&self) -> f32 {
        self.ground
    }

    /// Folds the samples of one step into the estimate.
    pub fn update(&mut self, now_ms: u64, s: &Sensors) -> &Estimate {
        let start = *self.started_ms.get_or_insert(now_ms);
        let dt = match self.last_ms {
            Some(t) => clamp(now_ms.saturating_sub(t) as f32 * 1e-3, 0.0, 0.1),
            None => 0.0,
        };
        self.last_ms = Some(now_ms);

        // Attitude and rates.
        if let Some((r, p, y)) = s.quat.and_then(euler_from_quat) {
            self.est.roll = wrap_pi(r);
            self.est.pitch = wrap_pi(p);
            self.est.yaw = wrap_pi(y);
            self.have_attitude = true;
            self.last_imu_ms = Some(now_ms);
        }
        if let Some(g) = s.gyro.filter(|g| g.iter().all(|c| c.is_finite())) {
            for (i, gi) in g.iter().enumerate() {
                let gamma = clamp(self.cfg.rate_gamma[i], 0.0, 0.999);
                self.est.rates[i] = gamma * self.est.rates[i] + (1.0 - gamma) * gi;
            }
            self.last_imu_ms = Some(now_ms);
        }

        // Height: predict with the accelerometer.
        let mut a = -self.est.accel_bias;
        let accel = s
            .accel
            .filter(|acc| self.cfg.use_accel && acc.iter().all(|c| c.is_finite()));
        if let Some(acc) = accel {
            // Only the world-vertical component is needed: the third row of R. From this
            // step's quaternion when there is one (no trigonometry), else from roll and
            // pitch (yaw does not enter it).
            let up = if !self.have_attitude {
                [0.0, 0.0, 1.0]
            } else if let Some([w, x, y, z]) = s.quat.and_then(unit_quat) {
                [
                    2.0 * (x * z - w * y),
                    2.0 * (y * z + w * x),
                    1.0 - 2.0 * (x * x + y * y),
                ]
            } else {
                let (sr, cr) = (libm::sinf(self.est.roll), libm::cosf(self.est.roll));
                let (sp, cp) = (libm::sinf(self.est.pitch), libm::cosf(self.est.pitch));
                [-sp, cp * sr, cp * cr]
            };
            let vertical = up[0] * acc[0] + up[1] * acc[1] + up[2] * acc[2];
            a = vertical - G - self.est.accel_bias;
        }
        if self.est.calibrated {
            self.est.height += self.est.vz * dt + 0.5 * a * dt * dt;
            self.est.vz += a * dt;
        }

        // Height: correct with the barometer (or calibrate).
        if let Some(z) = s.baro_alt_m.filter(|z| z.is_finite()) {
            let spaced = self
                .last_calib_ms
                .is_none_or(|t| now_ms.saturating_sub(t) >= u64::from(self.cfg.calib_spacing_ms));
            if !self.est.calibrated && spaced {
                self.last_calib_ms = Some(now_ms);
                self.baro_seen = self.baro_seen.saturating_add(1);
                if self.baro_seen > self.cfg.baro_discard {
                    self.baro_sum += z;
                    let n = self.baro_seen - self.cfg.baro_discard;
                    if n >= self.cfg.baro_average.max(1) {
                        self.ground = self.baro_sum / n as f32;
                        self.est.calibrated = true;
                        self.est.height = 0.0;
                        self.est.vz = 0.0;
                        self.est.accel_bias = 0.0;
                    }
                }
            } else if self.est.calibrated {
                let since = self
                    .last_baro_ms
                    .map_or(0.02, |t| now_ms.saturating_sub(t) as f32 * 1e-3);
                let d = clamp(since, 0.0, 0.1);
                let w = clamp(self.cfg.height_omega, 0.0, 20.0);
                let e = (z - self.ground) - self.est.height;
                self.est.height += 3.0 * w * d * e;
                self.est.vz += 3.0 * w * w * d * e;
                self.est.accel_bias -= w * w * w * d * e;
            }
            self.last_baro_ms = Some(now_ms);
        }
        self.est.height = finite_or(self.est.height, 0.0);
        self.est.vz = finite_or(self.est.vz, 0.0);
        self.est.accel_bias = finite_or(self.est.accel_bias, 0.0);

        // Range.
        let valid = |r: &f32| r.is_finite() && *r > 0.0 && *r < self.cfg.range_invalid_cm;
        if let Some(r) = s.range_cm.filter(valid) {
            self.est.range_cm = Some(r);
            self.last_range_ms = Some(now_ms);
        }
        let range_old = now_ms.saturating_sub(self.last_range_ms.unwrap_or(start))
            > u64::from(self.cfg.range_timeout_ms);
        if range_old {
            self.est.range_cm = None;
        }

        // Battery.
        if let Some(v) = s.battery_v.filter(|v| v.is_finite()) {
            if self.have_battery {
                let tau = self.cfg.battery_tau_s.max(0.0);
                let k = if tau + dt > 0.0 { dt / (tau + dt) } else { 1.0 };
                self.est.battery_v += k * (v - self.est.battery_v);
            } else {
                self.est.battery_v = v;
                self.have_battery = true;
            }
        }

        // Faults.
        let stale = |last: Option<u64>, timeout: u32| {
            now_ms.saturating_sub(last.unwrap_or(start)) > u64::from(timeout)
        };
        let mut f = 0;
        if stale(self.last_imu_ms, self.cfg.imu_timeout_ms) {
            f |= FAULT_IMU_STALLED;
        }
        if stale(self.last_baro_ms, self.cfg.baro_timeout_ms) {
            f |= FAULT_BARO_STALLED;
        }
        if range_old {
            f |= FAULT_RANGE_ABSENT;
        }
        if !self.est.calibrated {
            f |= FAULT_UNCALIBRATED;
        }
        self.est.faults = f;
        &self.est
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn level_quat(yaw: f32) -> [f32; 4] {
        [libm::cosf(yaw / 2.0), 0.0, 0.0, libm::sinf(yaw / 2.0)]
    }

    fn calibrated(ground: f32) -> (Estimator, u64) {
        let mut e = Estimator::new(EstimatorConfig::default());
        let mut t = 0;
        for _ in 0..15 {
            e.update(
                t,
                &Sensors {
                    baro_alt_m: Some(ground),
                    ..Default::default()
                },
            );
            t += 100;
        }
        (e, t)
    }

    #[test]
    fn ground_calibration_discards_five_and_averages_ten() {
        let mut e = Estimator::new(EstimatorConfig::default());
        // Five wild readings that must be discarded, then ten around 100 m.
        let readings = [
            500.0, -300.0, 1e4, 7.0, 42.0, 99.0, 101.0, 99.5, 100.5, 100.0, 100.0, 99.0, 101.0,
            100.2, 99.8,
        ];
        // Readings closer than 100 ms to the previous calibration sample are skipped.
        for (i, r) in readings.iter().enumerate() {
            assert!(!e.estimate().calibrated, "calibrated too early at {i}");
            e.update(
                i as u64 * 100 + 100,
                &Sensors {
                    baro_alt_m: Some(*r),
                    ..Default::default()
                },
            );
            let junk = Sensors {
                baro_alt_m: Some(-1e3),
                ..Default::default()
            };
            e.update(i as u64 * 100 + 150, &junk);
        }
        assert!(e.estimate().calibrated);
        assert!((e.ground_level() - 100.0).abs() < 1e-4);
        assert_eq!(e.estimate().faults & FAULT_UNCALIBRATED, 0);
    }

    #[test]
    fn height_converges_to_barometer_step() {
        let (mut e, mut t) = calibrated(50.0);
        for _ in 0..2000 {
            t += 5;
            let baro = (t % 20 == 0).then_some(52.0);
            e.update(
                t,
                &Sensors {
                    baro_alt_m: baro,
                    accel: Some([0.0, 0.0, G]),
                    quat: Some(level_quat(0.0)),
                    ..Default::default()
                },
            );
        }
        assert!(
            (e.estimate().height - 2.0).abs() < 0.02,
            "{:?}",
            e.estimate()
        );
        assert!(e.estimate().vz.abs() < 0.02);
    }

    #[test]
    fn accelerometer_gives_speed_before_barometer_catches_up() {
        let (mut e, mut t) = calibrated(0.0);
        // Constant 0.5 m/s² upward acceleration for 1 s; barometer follows the true height.
        let mut v_true = 0.0f32;
        let mut h_true = 0.0f32;
        for _ in 0..200 {
            t += 5;
            v_true += 0.5 * 0.005;
            h_true += v_true * 0.005;
            let baro = (t % 20 == 0).then_some(h_true);
            e.update(
                t,
                &Sensors {
                    baro_alt_m: baro,
                    accel: Some([0.0, 0.0, G + 0.5]),
                    quat: Some(level_quat(1.0)),
                    ..Default::default()
                },
            );
        }
        assert!(
            (e.estimate().vz - v_true).abs() < 0.05,
            "{} vs {v_true}",
            e.estimate().vz
        );
        assert!((e.estimate().height - h_true).abs() < 0.05);
    }

    #[test]
    fn accel_bias_is_learned() {
        let (mut e, mut t) = calibrated(0.0);
        for _ in 0..8000 {
            t += 5;
            let baro = (t % 20 == 0).then_some(1.0);
            e.update(
                t,
                &Sensors {
                    baro_alt_m: baro,
                    accel: Some([0.0, 0.0, G + 0.2]), // biased accelerometer, blimp at rest
                    quat: Some(level_quat(0.0)),
                    ..Default::default()
                },
            );
        }
        assert!((e.estimate().accel_bias - 0.2).abs() < 0.01);
        assert!((e.estimate().height - 1.0).abs() < 0.02);
    }

    #[test]
    fn yaw_is_wrapped_and_rates_smoothed() {
        let cfg = EstimatorConfig {
            rate_gamma: [0.0, 0.0, 0.5],
            ..Default::default()
        };
        let mut e = Estimator::new(cfg);
        e.update(
            0,
            &Sensors {
                quat: Some(level_quat(3.5)),
                gyro: Some([0.0, 0.0, 1.0]),
                ..Default::default()
            },
        );
        let y = e.estimate().yaw;
        assert!((y - (3.5 - 2.0 * core::f32::consts::PI)).abs() < 1e-4);
        assert!((e.estimate().rates[2] - 0.5).abs() < 1e-6);
    }

    #[test]
    fn stalled_imu_and_absent_range_raise_fault_bits() {
        let mut e = Estimator::new(EstimatorConfig::default());
        let imu = Sensors {
            quat: Some(level_quat(0.0)),
            gyro: Some([0.0; 3]),
            range_cm: Some(300.0),
            ..Default::default()
        };
        e.update(0, &imu);
        e.update(100, &imu);
        assert_eq!(e.estimate().faults & FAULT_IMU_STALLED, 0);
        assert_eq!(e.estimate().faults & FAULT_RANGE_ABSENT, 0);
        assert_eq!(e.estimate().range_cm, Some(300.0));
        // IMU stops; range keeps reporting 999 (no echo).
        let dead = Sensors {
            range_cm: Some(999.0),
            ..Default::default()
        };
        e.update(250, &dead);
        assert_eq!(e.estimate().faults & FAULT_IMU_STALLED, 0);
        e.update(301, &dead);
        assert_ne!(e.estimate().faults & FAULT_IMU_STALLED, 0);
        assert_eq!(e.estimate().faults & FAULT_RANGE_ABSENT, 0);
        e.update(1101, &dead);
        assert_ne!(e.estimate().faults & FAULT_RANGE_ABSENT, 0);
        assert_eq!(e.estimate().range_cm, None);
        // IMU resumes: the bit clears.
        e.update(1105, &imu);
        assert_eq!(e.estimate().faults & FAULT_IMU_STALLED, 0);
    }

    #[test]
    fn battery_is_low_passed_and_garbage_ignored() {
        let mut e = Estimator::new(EstimatorConfig::default());
        e.update(
            0,
            &Sensors {
                battery_v: Some(4.0),
                ..Default::default()
            },
        );
        assert_eq!(e.estimate().battery_v, 4.0);
        let mut t = 0;
        for _ in 0..100 {
            t += 5;
            e.update(
                t,
                &Sensors {
                    battery_v: Some(3.0),
                    ..Default::default()
                },
            );
        }
        // 0.5 s against a 4 s time constant: about 12 % of the way.
        let v = e.estimate().battery_v;
        assert!(v < 3.95 && v > 3.8, "{v}");
        e.update(
            t + 5,
            &Sensors {
                battery_v: Some(f32::NAN),
                ..Default::default()
            },
        );
        assert!(e.estimate().battery_v.is_finite());
    }
}
