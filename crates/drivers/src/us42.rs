//! GY-US42V2 ultrasonic range finder on I²C (address 0x70).
//!
//! Writing command `0x51` starts a measurement; after the echo time (the module needs about
//! 70 ms; the driver waits [`Us42::MEASURE_MS`]) two bytes read back the distance in cm,
//! big-endian. `0xFFFF` (and 0) mean no echo. Like the original, the reported distance is
//! the minimum of the last three valid readings, which rejects single long outliers.
//!
//! The driver is polled: [`Us42::poll`] takes the time and never blocks, so the control
//! loop can call it every tick.

use embedded_hal::i2c::I2c;

/// Default I²C address.
pub const ADDRESS: u8 = 0x70;
/// Start-ranging command.
pub const CMD_RANGE: u8 = 0x51;
/// Reading that means "no echo".
pub const NO_ECHO: u16 = 0xFFFF;

/// What one poll did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Us42Event {
    /// Nothing due yet.
    Idle,
    /// A measurement was started.
    Triggered,
    /// A reading arrived; `Some(cm)` is the filtered distance, `None` no echo.
    Reading(Option<u16>),
    /// The bus failed (the driver retries at the next interval).
    BusError,
}

/// Polled GY-US42V2 driver.
#[derive(Debug)]
pub struct Us42<I> {
    i2c: I,
    address: u8,
    interval_ms: u32,
    pending_since: Option<u64>,
    last_trigger: Option<u64>,
    history: [Option<u16>; 3],
    filtered: Option<u16>,
    errors: u32,
}

impl<I: I2c> Us42<I> {
    /// Echo time waited after a trigger, ms.
    pub const MEASURE_MS: u32 = 80;

    /// A driver measuring every `interval_ms` (≥ [`Self::MEASURE_MS`]).
    pub fn new(i2c: I, address: u8, interval_ms: u32) -> Self {
        Self {
            i2c,
            address,
            interval_ms: interval_ms.max(Self::MEASURE_MS),
            pending_since: None,
            last_trigger: None,
            history: [None; 3],
            filtered: None,
            errors: 0,
        }
    }

    /// The latest filtered distance, cm (None = no echo in the last three readings).
    pub fn distance_cm(&self) -> Option<u16> {
        self.filtered
    }

    /// Bus errors so far.
    pub fn errors(&self) -> u32 {
        self.errors
    }

    /// Gives the bus back.
    pub fn release(self) -> I {
        self.i2c
    }

    /// Advances the measurement cycle at time `now_ms`.
    pub fn poll(&mut self, now_ms: u64) -> Us42Event {
        if let Some(t0) = self.pending_since {
            if now_ms.saturating_sub(t0) < u64::from(Self::MEASURE_MS) {
                return Us42Event::Idle;
            }
            self.pending_since = None;
            let mut b = [0u8; 2];
            if self.i2c.read(self.address, &mut b).is_err() {
                self.errors = self.errors.wrapping_add(1);
                return Us42Event::BusError;
            }
            let raw = u16::from_be_bytes(b);
            let reading = if raw == NO_ECHO || raw == 0 {
                None
            } else {
                Some(raw)
            };
            self.history = [self.history[1], self.history[2], reading];
            self.filtered = self.history.iter().flatten().copied().min();
            return Us42Event::Reading(self.filtered);
        }
        let due = self
            .last_trigger
            .is_none_or(|t| now_ms.saturating_sub(t) >= u64::from(self.interval_ms));
        if !due {
            return Us42Event::Idle;
        }
        self.last_trigger = Some(now_ms);
        if self.i2c.write(self.address, &[CMD_RANGE]).is_err() {
            self.errors = self.errors.wrapping_add(1);
            return Us42Event::BusError;
        }
        self.pending_since = Some(now_ms);
        Us42Event::Triggered
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal::i2c::ErrorKind;
    use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};
    use std::prelude::rust_2024::*;

    fn cycle(v: u16) -> [T; 2] {
        [
            T::write(ADDRESS, vec![CMD_RANGE]),
            T::read(ADDRESS, v.to_be_bytes().to_vec()),
        ]
    }

    #[test]
    fn triggers_waits_then_reads_big_endian_centimetres() {
        let mut exp = Vec::new();
        exp.extend(cycle(0x0123));
        let mut d = Us42::new(Mock::new(&exp), ADDRESS, 100);
        assert_eq!(d.poll(0), Us42Event::Triggered);
        assert_eq!(d.poll(40), Us42Event::Idle, "echo time not over");
        assert_eq!(d.poll(80), Us42Event::Reading(Some(0x0123)));
        assert_eq!(
            d.poll(90),
            Us42Event::Idle,
            "next trigger waits for the interval"
        );
        d.release().done();
    }

    #[test]
    fn reports_minimum_of_last_three_and_no_echo_as_none() {
        let mut exp = Vec::new();
        for v in [300, 120, 250, 260, 270, NO_ECHO, NO_ECHO, NO_ECHO] {
            exp.extend(cycle(v));
        }
        let mut d = Us42::new(Mock::new(&exp), ADDRESS, 100);
        let mut got = Vec::new();
        let mut t = 0;
        while got.len() < 8 {
            if let Us42Event::Reading(r) = d.poll(t) {
                got.push(r);
            }
            t += 10;
        }
        assert_eq!(
            got,
            vec![
                Some(300),
                Some(120),
                Some(120),
                Some(120),
                Some(250),
                Some(260),
                Some(270),
                None
            ]
        );
        assert_eq!(d.distance_cm(), None);
        d.release().done();
    }

    #[test]
    fn bus_error_is_counted_and_retried_next_interval() {
        let exp = [
            T::write(ADDRESS, vec![CMD_RANGE]).with_error(ErrorKind::Other),
            T::write(ADDRESS, vec![CMD_RANGE]),
            T::read(ADDRESS, vec![0, 200]),
        ];
        let mut d = Us42::new(Mock::new(&exp), ADDRESS, 100);
        assert_eq!(d.poll(0), Us42Event::BusError);
        assert_eq!(d.poll(50), Us42Event::Idle);
        assert_eq!(d.poll(100), Us42Event::Triggered);
        assert_eq!(d.poll(180), Us42Event::Reading(Some(200)));
        assert_eq!(d.errors(), 1);
        d.release().done();
    }
}
