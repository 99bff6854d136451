//! host side of the dongle link: serial port, pty or in-memory duplex; framed async I/O; key file.
//!
//! (skeleton: filled in by its issue)
