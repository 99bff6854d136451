//! The blimp's sensors with noise, drift and injectable faults: barometer (BMP390-like),
//! IMU (BNO085-like: attitude and body rates), battery (1-cell LiPo under load) and the
//! forward range sensor to walls and obstacles (GY-US42V2-like ultrasonic, 0.2–7.2 m).

use crate::rng::{Rng, RngExt, normal};
use crate::world::World;
use nalgebra::{UnitQuaternion, Vector3};

/// Noise and battery parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorConfig {
    /// Altitude of the arena floor above sea level, m.
    pub site_altitude: f64,
    /// Barometer white noise (1 σ), m.
    pub baro_noise: f64,
    /// Barometer drift: random walk, m/√s (weather, HVAC, temperature).
    pub baro_drift: f64,
    /// Barometer output period, s (the original firmware reads it at ≤ 50 Hz).
    pub baro_period: f64,
    /// Roll/pitch noise (1 σ), rad.
    pub tilt_noise: f64,
    /// Heading noise (1 σ), rad.
    pub yaw_noise: f64,
    /// Magnetic heading bias bound, rad (drawn once per blimp, uniform ±).
    pub yaw_bias: f64,
    /// Gyro white noise (1 σ), rad/s.
    pub gyro_noise: f64,
    /// Gyro bias bound, rad/s (drawn once per blimp, uniform ±).
    pub gyro_bias: f64,
    /// IMU output period, s.
    pub imu_period: f64,
    /// Range sensor limits, m.
    pub range_limits: (f64, f64),
    /// Range sensor noise: absolute (m) and relative parts.
    pub range_noise: (f64, f64),
    /// Range sensor output period, s.
    pub range_period: f64,
    /// Battery capacity, Ah.
    pub battery_capacity: f64,
    /// Initial state of charge, 0..=1.
    pub battery_soc: f64,
    /// Current with motors off (MCU, radio, camera), A.
    pub base_current: f64,
    /// Current of one rotor at full thrust, A.
    pub motor_current: f64,
    /// Internal resistance, Ω.
    pub internal_resistance: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            site_altitude: 110.0,
            baro_noise: 0.05,
            baro_drift: 0.003,
            baro_period: 0.02,
            tilt_noise: 0.5f64.to_radians(),
            yaw_noise: 1.0f64.to_radians(),
            yaw_bias: 3.0f64.to_radians(),
            gyro_noise: 0.01,
            gyro_bias: 0.005,
            imu_period: 0.01,
            range_limits: (0.2, 7.2),
            range_noise: (0.01, 0.01),
            range_period: 0.1,
            battery_capacity: 0.45,
            battery_soc: 1.0,
            base_current: 0.2,
            motor_current: 1.6,
            internal_resistance: 0.15,
        }
    }
}

/// Faults that can be injected into one blimp's sensors.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Faults {
    /// The IMU stops producing reports (outputs freeze, `imu_fresh` stays false).
    pub imu_stalled: bool,
    /// The range sensor answers nothing (always invalid).
    pub range_dead: bool,
    /// The barometer freezes at its last value.
    pub baro_stuck: bool,
}

/// One sample of every sensor.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SensorReadings {
    /// Time, s.
    pub t: f64,
    /// Barometric altitude above sea level, m.
    pub baro_altitude: f64,
    /// Air temperature, °C.
    pub temperature: f64,
    /// A new barometer value arrived this step.
    pub baro_fresh: bool,
    /// Attitude quaternion `[w, x, y, z]`, body → world, as the BNO085's rotation-vector
    /// report gives it (yaw from magnetic north = {W} x). All zero before the first report;
    /// [`SensorReadings::euler`] gives roll, pitch, yaw.
    pub quat: [f64; 4],
    /// Body rates, rad/s.
    pub rates: [f64; 3],
    /// A new IMU report arrived this step.
    pub imu_fresh: bool,
    /// Battery voltage under load, V.
    pub battery_voltage: f64,
    /// Battery state of charge, 0..=1 (ground truth; the blimp sees only the voltage).
    pub battery_soc: f64,
    /// Forward range to the nearest wall or obstacle, m (None: nothing in range or dead).
    pub range: Option<f64>,
}

impl SensorReadings {
    /// Static pressure behind [`SensorReadings::baro_altitude`], Pa (the standard
    /// atmosphere, as the BMP390 driver's `readAltitude` inverts it).
    pub fn pressure(&self) -> f64 {
        101_325.0 * (1.0 - 2.255_77e-5 * self.baro_altitude).powf(5.255_88)
    }

    /// Roll, pitch, yaw of [`SensorReadings::quat`], rad (zeros before the first report).
    pub fn euler(&self) -> [f64; 3] {
        let [w, x, y, z] = self.quat;
        let q = nalgebra::Quaternion::new(w, x, y, z);
        if q.norm() < 1e-12 {
            return [0.0; 3];
        }
        let (r, p, yaw) = UnitQuaternion::new_normalize(q).euler_angles();
        [r, p, yaw]
    }
}

/// The sensors of one blimp.
#[derive(Clone, Debug)]
pub struct SensorSuite {
    /// Configuration.
    pub cfg: SensorConfig,
    /// Injected faults.
    pub faults: Faults,
    rng: Rng,
    baro_bias: f64,
    /// Time the barometer drift has walked since it was last drawn, s.
    baro_walk_s: f64,
    /// The heading bias as a rotation about {W} z (applied on the left).
    yaw_bias: UnitQuaternion<f64>,
    gyro_bias: [f64; 3],
    soc: f64,
    next_baro: f64,
    next_imu: f64,
    next_range: f64,
    last: SensorReadings,
}

/// Open-circuit voltage of a 1-cell LiPo at state of charge `soc`.
pub fn lipo_ocv(soc: f64) -> f64 {
    const CURVE: [(f64, f64); 7] = [
        (0.0, 3.3),
        (0.05, 3.5),
        (0.1, 3.6),
        (0.2, 3.7),
        (0.5, 3.8),
        (0.9, 4.08),
        (1.0, 4.2),
    ];
    let s = soc.clamp(0.0, 1.0);
    for w in CURVE.windows(2) {
        let ((s0, v0), (s1, v1)) = (w[0], w[1]);
        if s <= s1 {
            return v0 + (v1 - v0) * (s - s0) / (s1 - s0);
        }
    }
    4.2
}

impl SensorSuite {
    /// A new sensor set drawing its noise from `rng`.
    pub fn new(cfg: SensorConfig, mut rng: Rng) -> Self {
        let yaw_bias = rng.range(-cfg.yaw_bias, cfg.yaw_bias);
        let gb = cfg.gyro_bias;
        let gyro_bias = [rng.range(-gb, gb), rng.range(-gb, gb), rng.range(-gb, gb)];
        let soc = cfg.battery_soc;
        Self {
            cfg,
            faults: Faults::default(),
            rng,
            baro_bias: 0.0,
            baro_walk_s: 0.0,
            yaw_bias: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_bias),
            gyro_bias,
            soc,
            next_baro: 0.0,
            next_imu: 0.0,
            next_range: 0.0,
            last: SensorReadings::default(),
        }
    }

    /// Ground-truth state of charge.
    pub fn soc(&self) -> f64 {
        self.soc
    }

    /// Samples blimp `i` of `world` after a step of `dt` seconds.
    /// The readings live in the suite and are updated in place (no copies per step).
    pub fn sample(&mut self, world: &World, i: usize, dt: f64) -> &SensorReadings {
        let t = world.t;
        let body = &world.bodies[i];
        let st = &body.state;
        let out = &mut self.last;
        out.t = t;
        out.baro_fresh = false;
        out.imu_fresh = false;
        // Barometer. The drift is a random walk, drawn at each output over the time since
        // the last one (the same distribution as drawing it every step).
        self.baro_walk_s += dt;
        if t + 1e-9 >= self.next_baro {
            self.next_baro = t + self.cfg.baro_period;
            self.baro_bias += self.cfg.baro_drift * self.baro_walk_s.sqrt() * normal(&mut self.rng);
            self.baro_walk_s = 0.0;
            if !self.faults.baro_stuck {
                let h = self.cfg.site_altitude
                    + st.pos.z
                    + self.baro_bias
                    + self.cfg.baro_noise * normal(&mut self.rng);
                out.baro_altitude = h;
                out.temperature = 21.0 + 0.05 * normal(&mut self.rng);
                out.baro_fresh = true;
            }
        }
        // IMU.
        if t + 1e-9 >= self.next_imu {
            self.next_imu = t + self.cfg.imu_period;
            if !self.faults.imu_stalled {
                // Heading bias about {W} z, then white noise as a small body-frame rotation
                // (roll, pitch: tilt noise; yaw: heading noise), first-order, renormalised.
                let n = Vector3::new(
                    self.cfg.tilt_noise * normal(&mut self.rng),
                    self.cfg.tilt_noise * normal(&mut self.rng),
                    self.cfg.yaw_noise * normal(&mut self.rng),
                ) * 0.5;
                let noise =
                    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(1.0, n.x, n.y, n.z));
                let q = (self.yaw_bias * st.att * noise).into_inner();
                out.quat = [q.w, q.i, q.j, q.k];
                for k in 0..3 {
                    out.rates[k] = st.omega[k]
                        + self.gyro_bias[k]
                        + self.cfg.gyro_noise * normal(&mut self.rng);
                }
                out.imu_fresh = true;
            }
        }
        // Battery: coulomb counting under the rotors' load.
        let frac: f64 = st
            .thrust
            .iter()
            .map(|f| {
                let x = (f / body.params.max_thrust).clamp(0.0, 1.0);
                x * x.sqrt() // x^1.5
            })
            .sum();
        let current = self.cfg.base_current + self.cfg.motor_current * frac;
        self.soc =
            (self.soc - current * dt / 3600.0 / self.cfg.battery_capacity.max(1e-6)).max(0.0);
        out.battery_soc = self.soc;
        out.battery_voltage = lipo_ocv(self.soc) - current * self.cfg.internal_resistance;
        // Range: along the body x axis from the gondola, to walls and obstacles.
        if t + 1e-9 >= self.next_range {
            self.next_range = t + self.cfg.range_period;
            out.range = if self.faults.range_dead {
                None
            } else {
                let origin = st.pos + st.att * Vector3::new(0.1, 0.0, -body.params.arm_drop);
                let dir = st.att * Vector3::x();
                let (lo, hi) = self.cfg.range_limits;
                match world.raycast(&origin, &dir, hi, Some(i)) {
                    Some((d, _)) if d >= lo => {
                        let (a, rel) = self.cfg.range_noise;
                        Some((d + (a + rel * d) * normal(&mut self.rng)).max(lo))
                    }
                    _ => None,
                }
            };
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::{BlimpParams, BlimpState};
    use crate::rng::stream;
    use crate::wind::WindConfig;
    use crate::world::ArenaConfig;

    fn world_with_blimp(pos: Vector3<f64>, yaw: f64) -> World {
        let mut w = World::new(
            ArenaConfig {
                wind: WindConfig::calm(),
                ..ArenaConfig::default()
            },
            1,
        );
        w.add_blimp(BlimpParams::default(), BlimpState::at_rest(pos, yaw));
        w
    }

    #[test]
    fn barometer_is_noisy_and_drifts_but_tracks_height() {
        let mut w = world_with_blimp(Vector3::new(10.0, 7.0, 3.0), 0.0);
        let mut s = SensorSuite::new(SensorConfig::default(), stream(5, 1));
        let mut vals = vec![];
        for _ in 0..2000 {
            w.step(0.005);
            let r = *s.sample(&w, 0, 0.005);
            if r.baro_fresh {
                vals.push(r.baro_altitude - 110.0 - w.bodies[0].state.pos.z);
            }
        }
        let n = vals.len() as f64;
        assert!((480.0..520.0).contains(&n), "50 Hz: {n}");
        let mean = vals.iter().sum::<f64>() / n;
        let sd = (vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(sd > 0.03 && sd < 0.08, "sd {sd}");
        assert!(mean.abs() < 0.2, "drift {mean}");
    }

    /// Attitude noise: white about the truth with the configured spread, plus a constant
    /// heading bias within its bound.
    #[test]
    fn imu_attitude_noise_and_heading_bias() {
        let (roll, pitch, yaw) = (0.1, -0.05, 2.0);
        let mut w = World::new(
            ArenaConfig {
                wind: WindConfig::calm(),
                ..ArenaConfig::default()
            },
            1,
        );
        let mut st = BlimpState::at_rest(Vector3::new(10.0, 7.0, 3.0), 0.0);
        st.att = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        w.add_blimp(BlimpParams::default(), st);
        let cfg = SensorConfig::default();
        let mut s = SensorSuite::new(cfg.clone(), stream(9, 3));
        let mut errs = [vec![], vec![], vec![]];
        for k in 0..4000 {
            w.t = k as f64 * 0.005;
            let r = *s.sample(&w, 0, 0.005);
            if r.imu_fresh {
                let e = r.euler();
                for (i, truth) in [roll, pitch, yaw].into_iter().enumerate() {
                    errs[i].push(
                        (e[i] - truth + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU)
                            - core::f64::consts::PI,
                    );
                }
            }
        }
        let stats = |v: &[f64]| {
            let n = v.len() as f64;
            let m = v.iter().sum::<f64>() / n;
            (
                m,
                (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt(),
            )
        };
        assert!(errs[0].len() > 1500, "100 Hz: {}", errs[0].len());
        for (i, sd_want) in [cfg.tilt_noise, cfg.tilt_noise, cfg.yaw_noise]
            .into_iter()
            .enumerate()
        {
            let (m, sd) = stats(&errs[i]);
            assert!(
                sd > 0.7 * sd_want && sd < 1.3 * sd_want,
                "axis {i}: sd {sd} want {sd_want}"
            );
            if i < 2 {
                assert!(m.abs() < 0.2 * sd_want, "axis {i} is biased: {m}");
            }
        }
        let (bias, _) = stats(&errs[2]);
        assert!(bias.abs() <= cfg.yaw_bias + 0.01, "heading bias {bias}");
    }

    #[test]
    fn imu_reports_attitude_and_a_stalled_imu_freezes() {
        let mut w = world_with_blimp(Vector3::new(10.0, 7.0, 3.0), 1.0);
        let mut s = SensorSuite::new(SensorConfig::default(), stream(5, 2));
        w.step(0.005);
        let r = *s.sample(&w, 0, 0.005);
        assert!(r.imu_fresh);
        assert!((r.euler()[2] - 1.0).abs() < 0.1);
        s.faults.imu_stalled = true;
        w.bodies[0].state.omega.z = 0.3;
        let mut fresh = 0;
        for _ in 0..100 {
            w.step(0.005);
            let q = *s.sample(&w, 0, 0.005);
            fresh += q.imu_fresh as u32;
            assert_eq!(q.quat, r.quat);
        }
        assert_eq!(fresh, 0);
    }

    #[test]
    fn range_sees_the_wall_ahead_and_a_dead_sensor_sees_nothing() {
        let mut w = world_with_blimp(Vector3::new(16.0, 7.0, 3.0), 0.0);
        let mut s = SensorSuite::new(SensorConfig::default(), stream(5, 3));
        w.step(0.005);
        let r = *s.sample(&w, 0, 0.005);
        let d = r.range.unwrap_or(0.0);
        assert!((d - 3.9).abs() < 0.2, "range {d}");
        // Facing the far wall (16 m away): out of range.
        let mut w2 = world_with_blimp(Vector3::new(16.0, 7.0, 3.0), core::f64::consts::PI);
        let mut s2 = SensorSuite::new(SensorConfig::default(), stream(5, 3));
        w2.step(0.005);
        assert_eq!(s2.sample(&w2, 0, 0.005).range, None);
        s.faults.range_dead = true;
        for _ in 0..40 {
            w.step(0.005);
            s.sample(&w, 0, 0.005);
        }
        assert_eq!(s.sample(&w, 0, 0.005).range, None);
    }

    #[test]
    fn a_stuck_barometer_stops_reporting() {
        let mut w = world_with_blimp(Vector3::new(10.0, 7.0, 3.0), 0.0);
        let mut s = SensorSuite::new(SensorConfig::default(), stream(5, 5));
        w.step(0.005);
        let first = *s.sample(&w, 0, 0.005);
        assert!(first.baro_fresh);
        s.faults.baro_stuck = true;
        w.bodies[0].state.pos.z = 6.0;
        for _ in 0..100 {
            w.step(0.005);
            let r = *s.sample(&w, 0, 0.005);
            assert!(!r.baro_fresh);
            assert_eq!(r.baro_altitude, first.baro_altitude);
        }
    }

    #[test]
    fn battery_drains_faster_under_thrust() {
        let mut w = world_with_blimp(Vector3::new(10.0, 7.0, 3.0), 0.0);
        let mut s = SensorSuite::new(SensorConfig::default(), stream(5, 4));
        let v0 = {
            w.step(0.005);
            s.sample(&w, 0, 0.005).battery_voltage
        };
        assert!(v0 > 4.0 && v0 < 4.2);
        let soc_idle = {
            for _ in 0..2000 {
                w.step(0.005);
                s.sample(&w, 0, 0.005);
            }
            1.0 - s.soc()
        };
        w.bodies[0].cmd.thrust = [1.0, 1.0];
        let before = s.soc();
        let mut v = 0.0;
        for _ in 0..2000 {
            w.step(0.005);
            v = s.sample(&w, 0, 0.005).battery_voltage;
        }
        let used = before - s.soc();
        assert!(used > 5.0 * soc_idle, "idle {soc_idle} full {used}");
        assert!(v < v0 - 0.3, "voltage sags under load: {v}");
    }
}
