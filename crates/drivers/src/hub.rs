//! One control tick's [`Sensors`], from the blimp's I²C sensors and battery ADC.
//!
//! The brain wants only *new* samples each step (`None` = nothing new), so the hub decides
//! what is read when: the IMU is polled every tick, the barometer every
//! [`HubConfig::baro_ms`] (and re-probed every [`HubConfig::baro_retry_ms`] while absent,
//! where the original gave up after five boot-time attempts), the range finder runs its own
//! cycle (a "no echo" reading becomes the brain's invalid marker 999 cm), and the battery is
//! sampled every [`HubConfig::battery_ms`] and smoothed.

use embedded_hal::i2c::I2c;
use mochi_blimp::Sensors;

use crate::battery::{BatteryScale, Ema};
use crate::bmp390::{self, Bmp390};
use crate::bno08x::{Bno08x, ImuEvent};
use crate::us42::{Us42, Us42Event};

/// The range the brain treats as "no echo", cm.
pub const NO_ECHO_CM: f32 = 999.0;

/// Sampling cadence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HubConfig {
    /// Barometer read spacing, ms (the original's 20 ms = 50 Hz).
    pub baro_ms: u64,
    /// Re-probe spacing of an absent barometer, ms.
    pub baro_retry_ms: u64,
    /// Barometer I²C address.
    pub baro_address: u8,
    /// Battery read spacing, ms.
    pub battery_ms: u64,
    /// Battery ADC scaling.
    pub battery: BatteryScale,
    /// Weight of the old value in the battery EMA.
    pub battery_gamma: f32,
}

impl Default for HubConfig {
    fn default() -> Self {
        Self {
            baro_ms: 20,
            baro_retry_ms: 1000,
            baro_address: bmp390::ADDRESS_HIGH,
            battery_ms: 50,
            battery: BatteryScale::ORIGINAL,
            battery_gamma: 0.95,
        }
    }
}

/// The blimp's sensors. `I` is one I²C device handle (e.g. embedded-hal-bus's
/// `RefCellDevice` on a shared bus); `M` makes a fresh one to re-probe the barometer.
pub struct SensorHub<I, M> {
    imu: Bno08x<I>,
    baro: Option<Bmp390<I>>,
    range: Us42<I>,
    new_bus: M,
    cfg: HubConfig,
    battery: Ema,
    last_baro: Option<u64>,
    last_probe: Option<u64>,
    last_battery: Option<u64>,
    baro_probes: u32,
}

impl<I: I2c, M: FnMut() -> I> SensorHub<I, M> {
    /// A hub around configured drivers; `baro` is `None` when it was absent at boot.
    pub fn new(
        imu: Bno08x<I>,
        baro: Option<Bmp390<I>>,
        range: Us42<I>,
        new_bus: M,
        cfg: HubConfig,
    ) -> Self {
        Self {
            imu,
            baro,
            range,
            new_bus,
            battery: Ema::new(cfg.battery_gamma),
            cfg,
            last_baro: None,
            last_probe: None,
            last_battery: None,
            baro_probes: 0,
        }
    }

    /// The IMU driver (stats).
    pub fn imu(&self) -> &Bno08x<I> {
        &self.imu
    }

    /// Is a barometer present?
    pub fn has_baro(&self) -> bool {
        self.baro.is_some()
    }

    /// Barometer probes after boot.
    pub fn baro_probes(&self) -> u32 {
        self.baro_probes
    }

    fn due(last: &mut Option<u64>, now: u64, every: u64) -> bool {
        if last.is_some_and(|t| now.saturating_sub(t) < every) {
            return false;
        }
        *last = Some(now);
        true
    }

    /// The samples of the tick at `now_ms`; `battery_raw` is called only when the battery
    /// is due (it reads the ADC; `None` = the read failed).
    pub fn sample(&mut self, now_ms: u64, battery_raw: impl FnOnce() -> Option<u16>) -> Sensors {
        let mut s = Sensors::default();
        if let ImuEvent::Reports(_) = self.imu.poll(now_ms) {
            let r = self.imu.reading();
            s.quat = r.quat;
            s.gyro = r.gyro;
            s.accel = r.accel;
        }
        if self.baro.is_some() {
            if Self::due(&mut self.last_baro, now_ms, self.cfg.baro_ms)
                && let Some(Ok(m)) = self.baro.as_mut().map(|b| b.read())
            {
                s.baro_alt_m = Some(bmp390::altitude_m(m.pressure_pa, bmp390::SEA_LEVEL_PA));
            }
        } else if Self::due(&mut self.last_probe, now_ms, self.cfg.baro_retry_ms) {
            self.baro_probes = self.baro_probes.wrapping_add(1);
            self.baro = Bmp390::new((self.new_bus)(), self.cfg.baro_address).ok();
        }
        match self.range.poll(now_ms) {
            Us42Event::Reading(Some(cm)) => s.range_cm = Some(f32::from(cm)),
            Us42Event::Reading(None) => s.range_cm = Some(NO_ECHO_CM),
            _ => {}
        }
        if Self::due(&mut self.last_battery, now_ms, self.cfg.battery_ms)
            && let Some(raw) = battery_raw()
        {
            s.battery_v = self.battery.update(self.cfg.battery.volts(raw));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use std::prelude::rust_2024::*;

    use super::*;
    use crate::{bno08x, us42};
    use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};

    const NO_DATA: [u8; 4] = [0, 0, 0, 0];

    fn idle_imu(ticks: usize) -> Mock {
        let v: Vec<T> = (0..ticks)
            .map(|_| T::read(bno08x::ADDRESS, NO_DATA.to_vec()))
            .collect();
        Mock::new(&v)
    }

    /// A BMP390 whose calibration makes pressure = 8 * P5 = 96 000 Pa.
    fn baro_probe(addr: u8) -> Vec<T> {
        let mut cal = [0u8; 21];
        cal[5..7].copy_from_slice(&(1i16 << 14).to_le_bytes());
        cal[7..9].copy_from_slice(&(1i16 << 14).to_le_bytes());
        cal[11..13].copy_from_slice(&12_000u16.to_le_bytes());
        vec![
            T::write_read(addr, vec![0x00], vec![0x60]),
            T::write_read(addr, vec![0x31], cal.to_vec()),
            T::write(addr, vec![0x1C, bmp390::OSR_VALUE]),
            T::write(addr, vec![0x1D, bmp390::ODR_VALUE]),
            T::write(addr, vec![0x1F, bmp390::CONFIG_VALUE]),
            T::write(addr, vec![0x1B, bmp390::PWR_CTRL_VALUE]),
            T::write_read(addr, vec![0x02], vec![0]),
        ]
    }

    fn baro_read(addr: u8) -> T {
        T::write_read(addr, vec![0x04], vec![0; 6])
    }

    #[test]
    fn barometer_read_every_20_ms_only() {
        let a = bmp390::ADDRESS_HIGH;
        let mut exp = baro_probe(a);
        exp.extend([baro_read(a), baro_read(a)]);
        let mut baro_mock = Mock::new(&exp);
        let baro = Bmp390::new(baro_mock.clone(), a).unwrap();
        let mut imu_mock = idle_imu(6);
        let imu = Bno08x::new(imu_mock.clone(), bno08x::ADDRESS);
        // Range finder: the first poll triggers, then nothing is due within 25 ms.
        let mut range_mock = Mock::new(&[T::write(us42::ADDRESS, vec![us42::CMD_RANGE])]);
        let range = Us42::new(range_mock.clone(), us42::ADDRESS, 100);
        let mut hub = SensorHub::new(
            imu,
            Some(baro),
            range,
            || Mock::new(&[]),
            HubConfig::default(),
        );
        let got: Vec<bool> = [0, 5, 10, 15, 20, 21]
            .iter()
            .map(|&t| hub.sample(t, || None).baro_alt_m.is_some())
            .collect();
        assert_eq!(got, vec![true, false, false, false, true, false]);
        baro_mock.done();
        range_mock.done();
        imu_mock.done();
    }

    #[test]
    fn absent_barometer_is_re_probed_every_second_and_then_used() {
        let a = bmp390::ADDRESS_HIGH;
        let mut second = baro_probe(a);
        second.push(baro_read(a));
        let mut first_bus = Mock::new(&[T::write_read(a, vec![0x00], vec![0xFF])]); // wrong chip
        let mut second_bus = Mock::new(&second);
        let mut buses = vec![first_bus.clone(), second_bus.clone()].into_iter();
        // A silent IMU: polled every tick, reset by its driver after a second of silence.
        let idle = || T::read(bno08x::ADDRESS, NO_DATA.to_vec());
        let mut imu_mock = Mock::new(&[
            idle(),
            idle(),
            idle(),
            T::write(bno08x::ADDRESS, vec![5, 0, bno08x::CH_EXECUTABLE, 0, 1]),
            idle(),
        ]);
        let imu = Bno08x::new(imu_mock.clone(), bno08x::ADDRESS);
        let mut range_mock = Mock::new(&[
            T::write(us42::ADDRESS, vec![us42::CMD_RANGE]),
            T::read(us42::ADDRESS, vec![0xFF, 0xFF]),
            T::write(us42::ADDRESS, vec![us42::CMD_RANGE]),
        ]);
        let range = Us42::new(range_mock.clone(), us42::ADDRESS, 100);
        let mut hub = SensorHub::new(
            imu,
            None,
            range,
            move || buses.next().unwrap_or_else(|| Mock::new(&[])),
            HubConfig::default(),
        );
        assert_eq!(hub.sample(0, || None).baro_alt_m, None);
        assert!(!hub.has_baro());
        let s = hub.sample(500, || None);
        assert_eq!(
            s.range_cm,
            Some(NO_ECHO_CM),
            "no echo -> the brain's invalid marker"
        );
        assert_eq!(hub.baro_probes(), 1, "not re-probed before a second");
        hub.sample(1000, || None);
        assert!(hub.has_baro());
        assert_eq!(hub.baro_probes(), 2);
        let s = hub.sample(1020, || None);
        assert!(s.baro_alt_m.is_some_and(|h| h.is_finite()));
        first_bus.done();
        second_bus.done();
        imu_mock.done();
        range_mock.done();
    }

    #[test]
    fn battery_sampled_on_its_period_and_imu_only_when_new() {
        let mut pl = vec![0xFB, 0, 0, 0, 0, bno08x::REPORT_GYRO, 0, 0, 0];
        pl.extend([0u8, 0, 0, 0, 0, 2]); // yaw rate 512/512 = 1 rad/s
        let mut pkt = ((pl.len() + 4) as u16).to_le_bytes().to_vec();
        pkt.extend([bno08x::CH_REPORTS, 0]);
        pkt.extend(&pl);
        let mut imu_mock = Mock::new(&[
            T::read(bno08x::ADDRESS, pkt[..4].to_vec()),
            T::read(bno08x::ADDRESS, pkt.clone()),
            T::read(bno08x::ADDRESS, NO_DATA.to_vec()),
            T::read(bno08x::ADDRESS, NO_DATA.to_vec()),
        ]);
        let imu = Bno08x::new(imu_mock.clone(), bno08x::ADDRESS);
        let mut range_mock = Mock::new(&[T::write(us42::ADDRESS, vec![us42::CMD_RANGE])]);
        let range = Us42::new(range_mock.clone(), us42::ADDRESS, 100);
        let mut baro_bus = Mock::new(&[T::write_read(bmp390::ADDRESS_HIGH, vec![0x00], vec![0])]);
        let mut once = Some(baro_bus.clone());
        let mut hub = SensorHub::new(
            imu,
            None,
            range,
            move || once.take().unwrap_or_else(|| Mock::new(&[])),
            HubConfig::default(),
        );
        let mut reads = 0;
        let s0 = hub.sample(0, || {
            reads += 1;
            Some(1023)
        });
        assert_eq!(s0.gyro, Some([0.0, 0.0, 1.0]));
        assert!((s0.battery_v.unwrap_or(0.0) - 1.7).abs() < 1e-6);
        let s1 = hub.sample(5, || {
            reads += 1;
            Some(0)
        });
        assert_eq!(s1.gyro, None, "no new IMU report, no sample");
        assert_eq!(s1.battery_v, None, "battery not due");
        let s2 = hub.sample(50, || {
            reads += 1;
            Some(0)
        });
        assert!(
            s2.battery_v.is_some_and(|v| v < 1.7),
            "smoothed towards the new value"
        );
        assert_eq!(reads, 2);
        imu_mock.done();
        range_mock.done();
        baro_bus.done();
    }
}
