//! Bosch BMP390 (and BMP388) barometer on I²C.
//!
//! A small blocking driver: checks the chip id, reads the 21 calibration bytes, configures
//! normal mode and reads compensated pressure and temperature with the datasheet's
//! floating-point compensation (§8.4–8.6 of the BMP390 datasheet), computed in `f64`.
//!
//! Configuration: pressure oversampling ×8, temperature ×1, IIR coefficient 7, 50 Hz output
//! rate. The original asked for P×16/T×8 at 100 Hz, which needs ~49 ms per conversion and
//! so cannot run at 100 Hz (the chip flags it as a configuration error); ×8/×1 converts in
//! ~19 ms and keeps the original's 50 Hz read rate and IIR smoothing.
//!
//! Why not the `bmp390` crate: it is async-first and pre-release (0.5.0-alpha); the control
//! loop reads the barometer synchronously at 50 Hz and this driver is ~150 lines.

use embedded_hal::i2c::I2c;

/// I²C address with SDO low.
pub const ADDRESS_LOW: u8 = 0x76;
/// I²C address with SDO high (most breakout boards).
pub const ADDRESS_HIGH: u8 = 0x77;
/// Chip id of the BMP390.
pub const CHIP_ID_BMP390: u8 = 0x60;
/// Chip id of the BMP388.
pub const CHIP_ID_BMP388: u8 = 0x50;

const REG_CHIP_ID: u8 = 0x00;
const REG_ERR: u8 = 0x02;
const REG_DATA: u8 = 0x04;
const REG_PWR_CTRL: u8 = 0x1B;
const REG_OSR: u8 = 0x1C;
const REG_ODR: u8 = 0x1D;
const REG_CONFIG: u8 = 0x1F;
const REG_CALIB: u8 = 0x31;
const CALIB_LEN: usize = 21;

/// OSR register: osr_t ×1 (0) in bits 5:3, osr_p ×8 (3) in bits 2:0.
pub const OSR_VALUE: u8 = 0x03;
/// ODR register: 50 Hz.
pub const ODR_VALUE: u8 = 0x02;
/// CONFIG register: IIR coefficient 7 (code 2 in bits 3:1).
pub const CONFIG_VALUE: u8 = 0x04;
/// PWR_CTRL: pressure and temperature enabled, normal mode.
pub const PWR_CTRL_VALUE: u8 = 0x33;

/// Standard sea-level pressure, Pa (the original's `readAltitude(1013.25)`).
pub const SEA_LEVEL_PA: f32 = 101_325.0;

/// Driver errors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bmp390Error<E> {
    /// The bus failed.
    Bus(E),
    /// The chip id is neither BMP390 nor BMP388.
    WrongChip(u8),
    /// The chip reports a configuration or command error (ERR_REG value).
    Config(u8),
}

/// Calibration coefficients, already scaled to the datasheet's floating-point form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibration {
    t1: f64,
    t2: f64,
    t3: f64,
    p: [f64; 11],
}

impl Calibration {
    /// Parses the 21 bytes read from register 0x31.
    pub fn from_bytes(b: &[u8; CALIB_LEN]) -> Self {
        let u16le = |i: usize| f64::from(u16::from_le_bytes([b[i], b[i + 1]]));
        let i16le = |i: usize| f64::from(i16::from_le_bytes([b[i], b[i + 1]]));
        let i8at = |i: usize| f64::from(b[i] as i8);
        let two = |e: i32| libm::pow(2.0, f64::from(e));
        Self {
            t1: u16le(0) / two(-8),
            t2: u16le(2) / two(30),
            t3: i8at(4) / two(48),
            p: [
                (i16le(5) - two(14)) / two(20),
                (i16le(7) - two(14)) / two(29),
                i8at(9) / two(32),
                i8at(10) / two(37),
                u16le(11) / two(-3),
                u16le(13) / two(6),
                i8at(15) / two(8),
                i8at(16) / two(15),
                i16le(17) / two(48),
                i8at(19) / two(48),
                i8at(20) / two(65),
            ],
        }
    }

    /// Linearised temperature (°C) from the raw 24-bit reading.
    pub fn temperature(&self, raw: u32) -> f64 {
        let d1 = f64::from(raw) - self.t1;
        let d2 = d1 * self.t2;
        d2 + d1 * d1 * self.t3
    }

    /// Pressure (Pa) from the raw 24-bit reading and the linearised temperature.
    pub fn pressure(&self, raw: u32, t_lin: f64) -> f64 {
        let p = &self.p;
        let t2 = t_lin * t_lin;
        let t3 = t2 * t_lin;
        let up = f64::from(raw);
        let out1 = p[4] + p[5] * t_lin + p[6] * t2 + p[7] * t3;
        let out2 = up * (p[0] + p[1] * t_lin + p[2] * t2 + p[3] * t3);
        let up2 = up * up;
        let out3 = up2 * (p[8] + p[9] * t_lin) + up2 * up * p[10];
        out1 + out2 + out3
    }
}

/// One compensated reading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    /// Pressure, Pa.
    pub pressure_pa: f32,
    /// Temperature, °C.
    pub temperature_c: f32,
}

/// Altitude (m) of `pressure_pa` relative to `sea_level_pa`, international barometric
/// formula (as Adafruit's `readAltitude`).
pub fn altitude_m(pressure_pa: f32, sea_level_pa: f32) -> f32 {
    if !(pressure_pa > 0.0 && sea_level_pa > 0.0) {
        return f32::NAN;
    }
    44_330.0 * (1.0 - libm::powf(pressure_pa / sea_level_pa, 0.190_295))
}

/// The driver.
#[derive(Debug)]
pub struct Bmp390<I> {
    i2c: I,
    address: u8,
    cal: Calibration,
    chip_id: u8,
}

impl<I: I2c> Bmp390<I> {
    /// Probes the chip at `address`, reads its calibration and starts normal mode.
    pub fn new(mut i2c: I, address: u8) -> Result<Self, Bmp390Error<I::Error>> {
        let mut id = [0u8; 1];
        i2c.write_read(address, &[REG_CHIP_ID], &mut id)
            .map_err(Bmp390Error::Bus)?;
        if id[0] != CHIP_ID_BMP390 && id[0] != CHIP_ID_BMP388 {
            return Err(Bmp390Error::WrongChip(id[0]));
        }
        let mut c = [0u8; CALIB_LEN];
        i2c.write_read(address, &[REG_CALIB], &mut c)
            .map_err(Bmp390Error::Bus)?;
        for (reg, val) in [
            (REG_OSR, OSR_VALUE),
            (REG_ODR, ODR_VALUE),
            (REG_CONFIG, CONFIG_VALUE),
            (REG_PWR_CTRL, PWR_CTRL_VALUE),
        ] {
            i2c.write(address, &[reg, val]).map_err(Bmp390Error::Bus)?;
        }
        let mut err = [0u8; 1];
        i2c.write_read(address, &[REG_ERR], &mut err)
            .map_err(Bmp390Error::Bus)?;
        if err[0] & 0x07 != 0 {
            return Err(Bmp390Error::Config(err[0]));
        }
        Ok(Self {
            i2c,
            address,
            cal: Calibration::from_bytes(&c),
            chip_id: id[0],
        })
    }

    /// The chip id read at probe time.
    pub fn chip_id(&self) -> u8 {
        self.chip_id
    }

    /// The calibration in use.
    pub fn calibration(&self) -> &Calibration {
        &self.cal
    }

    /// Reads the latest conversion.
    pub fn read(&mut self) -> Result<Measurement, Bmp390Error<I::Error>> {
        let mut d = [0u8; 6];
        self.i2c
            .write_read(self.address, &[REG_DATA], &mut d)
            .map_err(Bmp390Error::Bus)?;
        let raw_p = u32::from_le_bytes([d[0], d[1], d[2], 0]);
        let raw_t = u32::from_le_bytes([d[3], d[4], d[5], 0]);
        let t = self.cal.temperature(raw_t);
        let p = self.cal.pressure(raw_p, t);
        Ok(Measurement {
            pressure_pa: p as f32,
            temperature_c: t as f32,
        })
    }

    /// Gives the bus back.
    pub fn release(self) -> I {
        self.i2c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};
    use std::prelude::rust_2024::*;

    /// Calibration bytes for given raw register values.
    #[allow(clippy::too_many_arguments)]
    fn calib(t1: u16, t2: u16, t3: i8, p1: i16, p2: i16, p5: u16, p9: i16, p11: i8) -> [u8; 21] {
        let mut b = [0u8; 21];
        b[0..2].copy_from_slice(&t1.to_le_bytes());
        b[2..4].copy_from_slice(&t2.to_le_bytes());
        b[4] = t3 as u8;
        b[5..7].copy_from_slice(&p1.to_le_bytes());
        b[7..9].copy_from_slice(&p2.to_le_bytes());
        b[11..13].copy_from_slice(&p5.to_le_bytes());
        b[17..19].copy_from_slice(&p9.to_le_bytes());
        b[20] = p11 as u8;
        b
    }

    fn probe(id: u8, cal: [u8; 21], err: u8) -> Vec<T> {
        vec![
            T::write_read(ADDRESS_HIGH, vec![REG_CHIP_ID], vec![id]),
            T::write_read(ADDRESS_HIGH, vec![REG_CALIB], cal.to_vec()),
            T::write(ADDRESS_HIGH, vec![REG_OSR, OSR_VALUE]),
            T::write(ADDRESS_HIGH, vec![REG_ODR, ODR_VALUE]),
            T::write(ADDRESS_HIGH, vec![REG_CONFIG, CONFIG_VALUE]),
            T::write(ADDRESS_HIGH, vec![REG_PWR_CTRL, PWR_CTRL_VALUE]),
            T::write_read(ADDRESS_HIGH, vec![REG_ERR], vec![err]),
        ]
    }

    #[test]
    fn temperature_uses_t1_offset_t2_gain_and_signed_t3() {
        // par_t2 = 2^14 / 2^30 = 2^-16, par_t1 = 100 * 256 -> t = (raw - 25600) / 65536
        let c = Calibration::from_bytes(&calib(100, 1 << 14, 0, 1 << 14, 1 << 14, 0, 0, 0));
        assert!((c.temperature(25_600 + 25) - 25.0 / 65_536.0).abs() < 1e-12);
        let c = Calibration::from_bytes(&calib(0, 0, -128, 1 << 14, 1 << 14, 0, 0, 0));
        // d1 = raw; t = raw^2 * (-128 / 2^48): negative, so T3 is read as signed
        let t = c.temperature(1 << 20);
        assert!((t - (-128.0 * 2f64.powi(40) / 2f64.powi(48))).abs() < 1e-9);
    }

    #[test]
    fn pressure_terms_follow_the_datasheet_scaling() {
        // par_p1 = (P1 - 2^14) / 2^20 = 1 with P1 = 2^14 + 2^20? does not fit i16: use
        // P1 = 2^14 + 2^13 -> par_p1 = 2^13 / 2^20 = 1/128.
        // par_p5 = P5 * 8. With t_lin = 0 and P9 = P11 = 0: p = 8*P5 + raw/128.
        let c = Calibration::from_bytes(&calib(
            0,
            0,
            0,
            (1 << 14) + (1 << 13),
            1 << 14,
            12_000,
            0,
            0,
        ));
        let p = c.pressure(6_400_000, 0.0);
        assert!((p - (96_000.0 + 50_000.0)).abs() < 1e-6, "{p}");
        // P2 enters with t_lin: par_p2 = (P2 - 2^14) / 2^29.
        let c = Calibration::from_bytes(&calib(0, 0, 0, 1 << 14, (1 << 14) + 1024, 0, 0, 0));
        let p = c.pressure(1 << 20, 8.0);
        assert!((p - f64::from(1u32 << 20) * 8.0 * 1024.0 / 2f64.powi(29)).abs() < 1e-9);
        // P9 multiplies raw^2 by P9 / 2^48; P11 multiplies raw^3 by P11 / 2^65 (signed).
        let c = Calibration::from_bytes(&calib(0, 0, 0, 1 << 14, 1 << 14, 0, 4096, -2));
        let up = 4_000_000.0f64;
        let want = up * up * 4096.0 / 2f64.powi(48) - 2.0 * up * up * up / 2f64.powi(65);
        assert!((c.pressure(4_000_000, 0.0) - want).abs() < 1e-6);
    }

    #[test]
    fn probe_configures_and_reads_little_endian_24_bit_data() {
        let cal = calib(0, 0, 0, (1 << 14) + (1 << 13), 1 << 14, 12_000, 0, 0);
        let mut exp = probe(CHIP_ID_BMP390, cal, 0);
        // raw_p = 0x61A800 = 6_400_000 -> 146_000 Pa (see above); raw_t = 0x000001
        exp.push(T::write_read(
            ADDRESS_HIGH,
            vec![REG_DATA],
            vec![0x00, 0xA8, 0x61, 0x01, 0x00, 0x00],
        ));
        let mut d = Bmp390::new(Mock::new(&exp), ADDRESS_HIGH).unwrap();
        assert_eq!(d.chip_id(), CHIP_ID_BMP390);
        let m = d.read().unwrap();
        assert!((m.pressure_pa - 146_000.0).abs() < 0.05, "{m:?}");
        d.release().done();
    }

    #[test]
    fn wrong_chip_and_config_error_are_reported() {
        let exp = [T::write_read(ADDRESS_HIGH, vec![REG_CHIP_ID], vec![0x58])];
        let mut m = Mock::new(&exp);
        assert_eq!(
            Bmp390::new(m.clone(), ADDRESS_HIGH).err(),
            Some(Bmp390Error::WrongChip(0x58))
        );
        m.done();
        let exp = probe(CHIP_ID_BMP388, [0; 21], 0x02);
        let mut m = Mock::new(&exp);
        assert_eq!(
            Bmp390::new(m.clone(), ADDRESS_HIGH).err(),
            Some(Bmp390Error::Config(0x02))
        );
        m.done();
    }

    #[test]
    fn altitude_formula_matches_standard_atmosphere() {
        assert!(altitude_m(SEA_LEVEL_PA, SEA_LEVEL_PA).abs() < 1e-3);
        // 1000 hPa is about 110.9 m in the standard atmosphere.
        assert!((altitude_m(100_000.0, SEA_LEVEL_PA) - 110.9).abs() < 0.2);
        // 1 m of height near sea level is about 12 Pa.
        let dz = altitude_m(101_313.0, SEA_LEVEL_PA);
        assert!((dz - 1.0).abs() < 0.05, "{dz}");
        assert!(altitude_m(-1.0, SEA_LEVEL_PA).is_nan());
    }
}
