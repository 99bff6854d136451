//! # mochi-link — the host side of a mochi dongle
//!
//! Every host crate talks to a dongle (or to a blimp's own USB serial port) only through this
//! crate. It carries mochi-proto's serial frames (`COBS(postcard(body) ‖ CRC-32C)`, 0x00
//! delimited) over any byte stream:
//!
//! * a serial port (`/dev/ttyACM0`; 8N1, opened without libudev),
//! * a pseudo-terminal path (the digital twin's simulated dongle),
//! * an in-memory duplex ([`tokio::io::duplex`]) for tests and the embedded twin.
//!
//! It also owns the swarm key file ([`keyfile`]).
//!
//! May depend on mochi-proto (with `std`), tokio, tokio-serial, thiserror, hex, getrandom and
//! tracing. It knows nothing about the station, the twin or the radio protocol above framing.

pub mod framed;
pub mod keyfile;

pub use framed::{
    DEFAULT_BAUD, DongleLink, FramedLink, Incoming, LinkError, LinkReceiver, LinkSender, UsbLink,
};
