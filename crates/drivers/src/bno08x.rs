//! BNO085 / BNO080 9-DoF IMU on I²C: SHTP framing and the SH-2 reports the blimp uses.
//!
//! Every SHTP packet starts with a 4-byte header `len_lo, len_hi (bit 15 = continuation),
//! channel, sequence`. The host sends SH-2 *Set Feature* commands (report 0xFD, 17 bytes) on
//! channel 2 and receives input reports on channel 3, each batch preceded by a 0xFB base
//! timestamp. Reports decoded here: accelerometer (0x01, Q8 m/s²), calibrated gyroscope
//! (0x02, Q9 rad/s), linear acceleration (0x04, Q8), rotation vector (0x05, Q14 + Q12
//! accuracy), game rotation vector (0x08, Q14), and the gyro-integrated rotation vector on
//! channel 5 (Q14 quaternion + Q10 rates; the original firmware's source).
//!
//! Quaternions are returned as `[w, x, y, z]` in the chip's world frame (SH-2's default is
//! east-north-up: z up, heading referenced to magnetic north for 0x05, to the start
//! orientation for 0x08 and 0x2A).
//!
//! The driver is polled ([`Bno08x::poll`] with the time, never blocking). It re-enables its
//! reports whenever the chip announces a reset (channel 1, "reset complete"), and resets a
//! chip that has sent no report for [`Bno08x::STALL_MS`] — the original re-initialised only
//! a BNO that was missing at boot, never one that stalled later.
//!
//! No maintained embedded-hal 1.0 BNO08x crate exists for I²C (`bno08x-rs` is a Linux
//! user-space driver, `bno080` targets embedded-hal 0.2), hence this small one.

use embedded_hal::i2c::I2c;

/// I²C address with SA0 low (the original's 0x4A).
pub const ADDRESS: u8 = 0x4A;
/// I²C address with SA0 high.
pub const ADDRESS_ALT: u8 = 0x4B;

/// SHTP channel: executable (reset).
pub const CH_EXECUTABLE: u8 = 1;
/// SHTP channel: sensor hub control.
pub const CH_CONTROL: u8 = 2;
/// SHTP channel: input sensor reports.
pub const CH_REPORTS: u8 = 3;
/// SHTP channel: gyro-integrated rotation vector.
pub const CH_GYRO_RV: u8 = 5;

/// Report id: accelerometer (with gravity).
pub const REPORT_ACCEL: u8 = 0x01;
/// Report id: calibrated gyroscope.
pub const REPORT_GYRO: u8 = 0x02;
/// Report id: linear acceleration.
pub const REPORT_LINEAR_ACCEL: u8 = 0x04;
/// Report id: rotation vector (magnetometer-referenced).
pub const REPORT_ROTATION: u8 = 0x05;
/// Report id: game rotation vector (no magnetometer).
pub const REPORT_GAME_ROTATION: u8 = 0x08;
/// Report id: gyro-integrated rotation vector (delivered on channel 5).
pub const REPORT_GYRO_INTEGRATED: u8 = 0x2A;
const SET_FEATURE: u8 = 0xFD;
const BASE_TIMESTAMP: u8 = 0xFB;
const TIMESTAMP_REBASE: u8 = 0xFA;

const BUF: usize = 128;

/// Length of an input report on channel 3 (None = unknown id).
fn report_len(id: u8) -> Option<usize> {
    Some(match id {
        0x01..=0x04 | 0x06 => 10,
        0x05 | 0x09 => 14,
        0x07 => 16,
        0x08 => 12,
        BASE_TIMESTAMP | TIMESTAMP_REBASE => 5,
        _ => return None,
    })
}

fn q(b: &[u8], i: usize, frac_bits: i32) -> f32 {
    let v = i16::from_le_bytes([b[i], b[i + 1]]);
    f32::from(v) * libm::ldexpf(1.0, -frac_bits)
}

/// The latest values, with the time each was received.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuReading {
    /// Orientation `[w, x, y, z]` (body → world).
    pub quat: Option<[f32; 4]>,
    /// Body rates `[x, y, z]`, rad/s.
    pub gyro: Option<[f32; 3]>,
    /// Specific force `[x, y, z]`, m/s² (gravity included).
    pub accel: Option<[f32; 3]>,
    /// Linear acceleration (gravity removed), m/s².
    pub linear_accel: Option<[f32; 3]>,
    /// Rotation-vector heading accuracy estimate, rad (0x05 only).
    pub heading_accuracy: Option<f32>,
    /// Time of the last report, ms.
    pub last_ms: Option<u64>,
}

/// What one poll saw.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImuEvent {
    /// Nothing pending.
    Idle,
    /// Reports were decoded (how many).
    Reports(u8),
    /// The chip announced a reset; reports were re-enabled.
    ChipReset,
    /// No report for too long: a soft reset was sent.
    StallReset,
    /// Another packet (advertisement, command response, continuation) was skipped.
    Other,
    /// The bus failed.
    BusError,
}

/// Counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ImuStats {
    /// Input reports decoded.
    pub reports: u32,
    /// Resets the chip announced.
    pub chip_resets: u32,
    /// Soft resets sent because the chip stalled.
    pub stall_resets: u32,
    /// Bus errors.
    pub bus_errors: u32,
    /// Packets longer than the buffer (truncated).
    pub truncated: u32,
}

/// Polled BNO08x driver.
#[derive(Debug)]
pub struct Bno08x<I> {
    i2c: I,
    address: u8,
    seq: [u8; 6],
    features: heapless::Vec<(u8, u32), 6>,
    reading: ImuReading,
    stats: ImuStats,
    last_activity_ms: Option<u64>,
}

impl<I: I2c> Bno08x<I> {
    /// A chip silent for this long (ms) gets a soft reset.
    pub const STALL_MS: u64 = 1000;

    /// A driver for the chip at `address`; call [`Self::enable`] for each report wanted.
    pub fn new(i2c: I, address: u8) -> Self {
        Self {
            i2c,
            address,
            seq: [0; 6],
            features: heapless::Vec::new(),
            reading: ImuReading::default(),
            stats: ImuStats::default(),
            last_activity_ms: None,
        }
    }

    /// The latest values.
    pub fn reading(&self) -> &ImuReading {
        &self.reading
    }

    /// Counters.
    pub fn stats(&self) -> ImuStats {
        self.stats
    }

    /// Gives the bus back.
    pub fn release(self) -> I {
        self.i2c
    }

    fn send(&mut self, channel: u8, payload: &[u8]) -> Result<(), I::Error> {
        let mut pkt = [0u8; 4 + 17];
        let n = 4 + payload.len().min(17);
        pkt[0..2].copy_from_slice(&(n as u16).to_le_bytes());
        pkt[2] = channel;
        let slot = usize::from(channel).min(self.seq.len() - 1);
        pkt[3] = self.seq[slot];
        self.seq[slot] = self.seq[slot].wrapping_add(1);
        pkt[4..n].copy_from_slice(&payload[..n - 4]);
        self.i2c.write(self.address, &pkt[..n])
    }

    fn set_feature(&mut self, report: u8, interval_us: u32) -> Result<(), I::Error> {
        let mut p = [0u8; 17];
        p[0] = SET_FEATURE;
        p[1] = report;
        p[5..9].copy_from_slice(&interval_us.to_le_bytes());
        self.send(CH_CONTROL, &p)
    }

    /// Enables `report` every `interval_us` (remembered and re-sent after every reset).
    pub fn enable(&mut self, report: u8, interval_us: u32) -> Result<(), I::Error> {
        if let Some(f) = self.features.iter_mut().find(|f| f.0 == report) {
            f.1 = interval_us;
        } else if self.features.push((report, interval_us)).is_err() {
            // Table full: still send it, it just will not survive a reset.
        }
        self.set_feature(report, interval_us)
    }

    /// Asks the chip to reset (it answers with "reset complete", then reports resume).
    pub fn soft_reset(&mut self) -> Result<(), I::Error> {
        self.send(CH_EXECUTABLE, &[1])
    }

    fn reenable_all(&mut self) -> Result<(), I::Error> {
        let feats = self.features.clone();
        for (r, iv) in feats {
            self.set_feature(r, iv)?;
        }
        Ok(())
    }

    /// Reads at most one packet and updates the reading; resets a stalled chip.
    pub fn poll(&mut self, now_ms: u64) -> ImuEvent {
        let since = *self.last_activity_ms.get_or_insert(now_ms);
        match self.read_packet(now_ms) {
            Err(_) => {
                self.stats.bus_errors = self.stats.bus_errors.wrapping_add(1);
                self.check_stall(now_ms, since)
                    .unwrap_or(ImuEvent::BusError)
            }
            Ok(ImuEvent::Idle) => self.check_stall(now_ms, since).unwrap_or(ImuEvent::Idle),
            Ok(ev) => ev,
        }
    }

    fn check_stall(&mut self, now_ms: u64, since: u64) -> Option<ImuEvent> {
        if now_ms.saturating_sub(since) < Self::STALL_MS {
            return None;
        }
        self.last_activity_ms = Some(now_ms);
        self.stats.stall_resets = self.stats.stall_resets.wrapping_add(1);
        let _ = self.soft_reset();
        Some(ImuEvent::StallReset)
    }

    fn read_packet(&mut self, now_ms: u64) -> Result<ImuEvent, I::Error> {
        let mut hdr = [0u8; 4];
        self.i2c.read(self.address, &mut hdr)?;
        let raw_len = u16::from_le_bytes([hdr[0], hdr[1]]);
        let len = usize::from(raw_len & 0x7FFF);
        if len <= 4 || raw_len == 0xFFFF {
            return Ok(ImuEvent::Idle);
        }
        let n = if len > BUF {
            self.stats.truncated = self.stats.truncated.wrapping_add(1);
            BUF
        } else {
            len
        };
        let mut buf = [0u8; BUF];
        self.i2c.read(self.address, &mut buf[..n])?;
        let channel = buf[2];
        let continuation = raw_len & 0x8000 != 0 || len > BUF;
        let payload = &buf[4..n];
        let ev = match channel {
            _ if continuation && channel != CH_REPORTS => ImuEvent::Other,
            CH_EXECUTABLE if payload.first() == Some(&1) => {
                self.stats.chip_resets = self.stats.chip_resets.wrapping_add(1);
                self.last_activity_ms = Some(now_ms);
                self.reenable_all()?;
                ImuEvent::ChipReset
            }
            CH_REPORTS => self.parse_reports(payload, now_ms),
            CH_GYRO_RV if payload.len() >= 14 => {
                let p = payload;
                self.reading.quat = Some([q(p, 6, 14), q(p, 0, 14), q(p, 2, 14), q(p, 4, 14)]);
                self.reading.gyro = Some([q(p, 8, 10), q(p, 10, 10), q(p, 12, 10)]);
                self.note_report(now_ms, 1)
            }
            _ => ImuEvent::Other,
        };
        Ok(ev)
    }

    fn note_report(&mut self, now_ms: u64, n: u8) -> ImuEvent {
        if n == 0 {
            return ImuEvent::Other;
        }
        self.reading.last_ms = Some(now_ms);
        self.last_activity_ms = Some(now_ms);
        self.stats.reports = self.stats.reports.wrapping_add(u32::from(n));
        ImuEvent::Reports(n)
    }

    fn parse_reports(&mut self, p: &[u8], now_ms: u64) -> ImuEvent {
        let mut i = 0;
        let mut n = 0u8;
        while i < p.len() {
            let id = p[i];
            let Some(len) = report_len(id) else { break };
            if i + len > p.len() {
                break;
            }
            let r = &p[i..i + len];
            match id {
                REPORT_ACCEL => self.reading.accel = Some([q(r, 4, 8), q(r, 6, 8), q(r, 8, 8)]),
                REPORT_GYRO => self.reading.gyro = Some([q(r, 4, 9), q(r, 6, 9), q(r, 8, 9)]),
                REPORT_LINEAR_ACCEL => {
                    self.reading.linear_accel = Some([q(r, 4, 8), q(r, 6, 8), q(r, 8, 8)])
                }
                REPORT_ROTATION | REPORT_GAME_ROTATION => {
                    self.reading.quat = Some([q(r, 10, 14), q(r, 4, 14), q(r, 6, 14), q(r, 8, 14)]);
                    if id == REPORT_ROTATION {
                        self.reading.heading_accuracy = Some(q(r, 12, 12));
                    }
                }
                _ => {}
            }
            if id != BASE_TIMESTAMP && id != TIMESTAMP_REBASE {
                n = n.saturating_add(1);
            }
            i += len;
        }
        self.note_report(now_ms, n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal::i2c::ErrorKind;
    use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};
    use std::prelude::rust_2024::*;

    fn packet(channel: u8, seq: u8, payload: &[u8]) -> Vec<u8> {
        let n = (payload.len() + 4) as u16;
        let mut v = n.to_le_bytes().to_vec();
        v.push(channel);
        v.push(seq);
        v.extend_from_slice(payload);
        v
    }

    /// The two reads of one packet: header, then the whole packet.
    fn incoming(pkt: &[u8]) -> [T; 2] {
        [
            T::read(ADDRESS, pkt[..4].to_vec()),
            T::read(ADDRESS, pkt.to_vec()),
        ]
    }

    fn set_feature_pkt(seq: u8, report: u8, interval_us: u32) -> Vec<u8> {
        let mut p = vec![0xFD, report, 0, 0, 0];
        p.extend_from_slice(&interval_us.to_le_bytes());
        p.extend_from_slice(&[0; 8]);
        packet(CH_CONTROL, seq, &p)
    }

    fn i16s(v: &[i16]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    #[test]
    fn enable_sends_set_feature_with_interval_and_channel_sequence() {
        let exp = [
            T::write(ADDRESS, set_feature_pkt(0, REPORT_GAME_ROTATION, 5000)),
            T::write(ADDRESS, set_feature_pkt(1, REPORT_GYRO, 5000)),
        ];
        let mut d = Bno08x::new(Mock::new(&exp), ADDRESS);
        d.enable(REPORT_GAME_ROTATION, 5000).unwrap();
        d.enable(REPORT_GYRO, 5000).unwrap();
        d.release().done();
    }

    #[test]
    fn decodes_a_batch_of_game_rotation_gyro_and_accel_with_q_scaling() {
        let mut pl = vec![BASE_TIMESTAMP, 0, 0, 0, 0];
        // game RV: id seq status delay i j k real (Q14): 90° about z -> (0,0,0.7071,0.7071)
        pl.extend_from_slice(&[REPORT_GAME_ROTATION, 1, 3, 0]);
        pl.extend(i16s(&[0, 0, 11585, 11585]));
        // gyro Q9: yaw rate 1 rad/s = 512
        pl.extend_from_slice(&[REPORT_GYRO, 1, 3, 0]);
        pl.extend(i16s(&[0, -256, 512]));
        // accel Q8: 9.80665 m/s^2 ≈ 2510
        pl.extend_from_slice(&[REPORT_ACCEL, 1, 3, 0]);
        pl.extend(i16s(&[0, 0, 2510]));
        let pkt = packet(CH_REPORTS, 0, &pl);
        let mut d = Bno08x::new(Mock::new(&incoming(&pkt)), ADDRESS);
        assert_eq!(d.poll(10), ImuEvent::Reports(3));
        let r = *d.reading();
        let qv = r.quat.unwrap();
        assert!(
            (qv[0] - 0.70709).abs() < 1e-3 && (qv[3] - 0.70709).abs() < 1e-3,
            "{qv:?}"
        );
        assert!(qv[1].abs() < 1e-6 && qv[2].abs() < 1e-6);
        assert_eq!(r.gyro, Some([0.0, -0.5, 1.0]));
        assert!((r.accel.unwrap()[2] - 9.8047).abs() < 1e-3);
        assert_eq!(r.last_ms, Some(10));
        d.release().done();
    }

    #[test]
    fn gyro_integrated_channel_gives_quaternion_and_rates() {
        let pl = i16s(&[0, 0, 0, 16384, 1024, 0, -2048]);
        let pkt = packet(CH_GYRO_RV, 7, &pl);
        let mut d = Bno08x::new(Mock::new(&incoming(&pkt)), ADDRESS);
        assert_eq!(d.poll(0), ImuEvent::Reports(1));
        assert_eq!(d.reading().quat, Some([1.0, 0.0, 0.0, 0.0]));
        assert_eq!(d.reading().gyro, Some([1.0, 0.0, -2.0]));
        d.release().done();
    }

    #[test]
    fn chip_reset_re_enables_every_configured_report() {
        let reset = packet(CH_EXECUTABLE, 0, &[1]);
        let mut exp = vec![
            T::write(ADDRESS, set_feature_pkt(0, REPORT_GAME_ROTATION, 5000)),
            T::write(ADDRESS, set_feature_pkt(1, REPORT_GYRO, 2500)),
        ];
        exp.extend(incoming(&reset));
        exp.push(T::write(
            ADDRESS,
            set_feature_pkt(2, REPORT_GAME_ROTATION, 5000),
        ));
        exp.push(T::write(ADDRESS, set_feature_pkt(3, REPORT_GYRO, 2500)));
        let mut d = Bno08x::new(Mock::new(&exp), ADDRESS);
        d.enable(REPORT_GAME_ROTATION, 5000).unwrap();
        d.enable(REPORT_GYRO, 2500).unwrap();
        assert_eq!(d.poll(3), ImuEvent::ChipReset);
        assert_eq!(d.stats().chip_resets, 1);
        d.release().done();
    }

    #[test]
    fn silent_chip_is_reset_after_the_stall_time() {
        let empty = [0u8, 0, 0, 0];
        let exp = [
            T::read(ADDRESS, empty.to_vec()),
            T::read(ADDRESS, empty.to_vec()),
            T::read(ADDRESS, empty.to_vec()),
            T::write(ADDRESS, packet(CH_EXECUTABLE, 0, &[1])),
        ];
        let mut d = Bno08x::new(Mock::new(&exp), ADDRESS);
        assert_eq!(d.poll(0), ImuEvent::Idle);
        assert_eq!(d.poll(500), ImuEvent::Idle);
        assert_eq!(d.poll(1000), ImuEvent::StallReset);
        assert_eq!(d.stats().stall_resets, 1);
        d.release().done();
    }

    #[test]
    fn truncated_unknown_and_bus_errors_never_panic() {
        // A 300-byte advertisement: truncated to the buffer and skipped.
        let mut big = packet(0, 0, &[0xAA; 296]);
        big.truncate(BUF);
        let hdr = [0x2C, 0x01, 0, 0];
        // A report packet whose last report is cut short, and one with an unknown id.
        let cut = packet(CH_REPORTS, 1, &[REPORT_GYRO, 0, 0, 0, 1]);
        let unknown = packet(CH_REPORTS, 2, &[0x77, 1, 2, 3]);
        let mut exp = vec![T::read(ADDRESS, hdr.to_vec()), T::read(ADDRESS, big)];
        exp.extend(incoming(&cut));
        exp.extend(incoming(&unknown));
        exp.push(T::read(ADDRESS, vec![0; 4]).with_error(ErrorKind::Other));
        let mut d = Bno08x::new(Mock::new(&exp), ADDRESS);
        assert_eq!(d.poll(0), ImuEvent::Other);
        assert_eq!(d.poll(1), ImuEvent::Other);
        assert_eq!(d.poll(2), ImuEvent::Other);
        assert_eq!(d.poll(3), ImuEvent::BusError);
        assert_eq!(d.reading().gyro, None);
        assert_eq!(d.stats().truncated, 1);
        assert_eq!(d.stats().bus_errors, 1);
        d.release().done();
    }
}
