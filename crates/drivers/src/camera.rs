//! The camera UART as a non-blocking byte pump.
//!
//! The brain (`mochi_blimp::Blimp::step`) takes the raw bytes the camera sent since the last
//! step and returns the camera-mode bytes to send back; it parses iBus (and mochi's own
//! frames) itself. This adapter moves those bytes between the UART and the brain without
//! ever blocking the control loop: it reads only what [`embedded_io::ReadReady`] says is
//! there, up to the step buffer, and counts what it had to leave or drop. It also runs
//! mochi-proto's [`IbusParser`] over the same bytes so the firmware can log whether a camera
//! is talking and at what frame rate, independent of the brain.

use embedded_io::{Read, ReadReady, Write};
use mochi_proto::ibus::{IbusParser, IbusStats};

/// Counters of the camera link.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CameraStats {
    /// Bytes received.
    pub rx_bytes: u32,
    /// Bytes sent.
    pub tx_bytes: u32,
    /// UART read or write errors (framing, overrun, noise).
    pub errors: u32,
    /// Mode bytes that could not be sent (UART TX full).
    pub tx_dropped: u32,
}

/// Non-blocking camera port over any `embedded-io` UART.
#[derive(Debug)]
pub struct CameraPort<U> {
    uart: U,
    ibus: IbusParser,
    stats: CameraStats,
}

impl<U: Read + ReadReady + Write> CameraPort<U> {
    /// Wraps a UART configured for the camera (115200 8N1).
    pub fn new(uart: U) -> Self {
        Self {
            uart,
            ibus: IbusParser::new(),
            stats: CameraStats::default(),
        }
    }

    /// Reads what is already received into `buf` (never waits); returns the bytes read.
    pub fn poll_rx<'b>(&mut self, buf: &'b mut [u8]) -> &'b [u8] {
        let mut n = 0;
        while n < buf.len() {
            match self.uart.read_ready() {
                Ok(true) => {}
                Ok(false) => break,
                Err(_) => {
                    self.stats.errors = self.stats.errors.wrapping_add(1);
                    break;
                }
            }
            match self.uart.read(&mut buf[n..]) {
                Ok(0) => break,
                Ok(k) => n += k.min(buf.len() - n),
                Err(_) => {
                    self.stats.errors = self.stats.errors.wrapping_add(1);
                    break;
                }
            }
        }
        let got = &buf[..n];
        self.stats.rx_bytes = self.stats.rx_bytes.wrapping_add(n as u32);
        self.ibus.feed_slice(got, |_| {});
        got
    }

    /// Sends mode bytes; counts what the UART refused.
    pub fn send(&mut self, bytes: &[u8]) {
        let mut rest = bytes;
        while !rest.is_empty() {
            match self.uart.write(rest) {
                Ok(0) => break,
                Ok(k) => {
                    let k = k.min(rest.len());
                    self.stats.tx_bytes = self.stats.tx_bytes.wrapping_add(k as u32);
                    rest = &rest[k..];
                }
                Err(_) => {
                    self.stats.errors = self.stats.errors.wrapping_add(1);
                    break;
                }
            }
        }
        self.stats.tx_dropped = self.stats.tx_dropped.wrapping_add(rest.len() as u32);
    }

    /// Link counters.
    pub fn stats(&self) -> CameraStats {
        self.stats
    }

    /// iBus frames seen on the wire (diagnostics; the brain parses its own copy).
    pub fn ibus_stats(&self) -> IbusStats {
        self.ibus.stats()
    }

    /// Gives the UART back.
    pub fn release(self) -> U {
        self.uart
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mochi_proto::ibus::NiclaReport;
    use std::collections::VecDeque;
    use std::prelude::rust_2024::*;

    /// A UART model: a receive queue that delivers at most `chunk` bytes a read, and a
    /// transmit FIFO of limited room.
    struct FakeUart {
        rx: VecDeque<u8>,
        chunk: usize,
        tx: Vec<u8>,
        tx_room: usize,
        fail_read: bool,
    }

    #[derive(Debug)]
    struct E;
    impl core::fmt::Display for E {
        fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
            f.write_str("uart error")
        }
    }
    impl core::error::Error for E {}
    impl embedded_io::Error for E {
        fn kind(&self) -> embedded_io::ErrorKind {
            embedded_io::ErrorKind::Other
        }
    }
    impl embedded_io::ErrorType for FakeUart {
        type Error = E;
    }
    impl Read for FakeUart {
        fn read(&mut self, buf: &mut [u8]) -> Result<usize, E> {
            if self.fail_read {
                return Err(E);
            }
            let n = buf.len().min(self.chunk).min(self.rx.len());
            for b in buf.iter_mut().take(n) {
                *b = self.rx.pop_front().unwrap_or(0);
            }
            Ok(n)
        }
    }
    impl ReadReady for FakeUart {
        fn read_ready(&mut self) -> Result<bool, E> {
            Ok(!self.rx.is_empty() || self.fail_read)
        }
    }
    impl Write for FakeUart {
        fn write(&mut self, buf: &[u8]) -> Result<usize, E> {
            let n = buf.len().min(self.tx_room - self.tx.len());
            self.tx.extend_from_slice(&buf[..n]);
            Ok(n)
        }
        fn flush(&mut self) -> Result<(), E> {
            Ok(())
        }
    }

    fn uart(rx: &[u8]) -> FakeUart {
        FakeUart {
            rx: rx.iter().copied().collect(),
            chunk: 5,
            tx: Vec::new(),
            tx_room: 4,
            fail_read: false,
        }
    }

    #[test]
    fn drains_what_is_there_without_waiting_and_respects_the_buffer() {
        let frame = NiclaReport {
            flag: 0x41,
            x_roi: 120,
            ..Default::default()
        }
        .to_frame()
        .encode();
        let mut bytes = frame.to_vec();
        bytes.extend_from_slice(&frame);
        let mut cam = CameraPort::new(uart(&bytes));
        let mut buf = [0u8; 40];
        assert_eq!(
            cam.poll_rx(&mut buf),
            &bytes[..40],
            "fills the buffer in chunks"
        );
        let mut buf2 = [0u8; 64];
        assert_eq!(cam.poll_rx(&mut buf2), &bytes[40..], "then the rest");
        assert!(
            cam.poll_rx(&mut buf2).is_empty(),
            "nothing more: returns at once"
        );
        assert_eq!(cam.stats().rx_bytes, 64);
        assert_eq!(cam.ibus_stats().frames, 2);
    }

    #[test]
    fn mode_bytes_beyond_tx_room_are_counted_as_dropped() {
        let mut cam = CameraPort::new(uart(&[]));
        cam.send(&[0x80, 0x80, 0x40]);
        cam.send(&[0x40, 0x40]);
        assert_eq!(cam.stats().tx_bytes, 4);
        assert_eq!(cam.stats().tx_dropped, 1);
        assert_eq!(cam.release().tx, vec![0x80, 0x80, 0x40, 0x40]);
    }

    #[test]
    fn uart_errors_are_counted_not_fatal() {
        let mut u = uart(&[1, 2, 3]);
        u.fail_read = true;
        let mut cam = CameraPort::new(u);
        let mut buf = [0u8; 8];
        assert!(cam.poll_rx(&mut buf).is_empty());
        assert_eq!(cam.stats().errors, 1);
    }
}
