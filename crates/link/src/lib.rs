//! # mochi-link — the host side of a mochi dongle, and the driver contract
//!
//! Every host crate talks to a dongle (or to a blimp's own USB serial port) only through this
//! crate. It carries mochi-proto's serial frames (`COBS(postcard(body) ‖ CRC-32C)`, 0x00
//! delimited) over any byte stream:
//!
//! * a serial port (`/dev/ttyACM0`; 8N1, opened without libudev),
//! * a pseudo-terminal path (the digital twin's simulated dongle),
//! * an in-memory duplex ([`tokio::io::duplex`]) for tests and the embedded twin.
//!
//! It also owns the swarm key file ([`keyfile`]), and the contract between the station and
//! its link drivers: the [`driver::Link`] trait with its inbound and outbound messages and
//! [`driver::Capabilities`], and the [`roster`] that names the blimps. The native dongle
//! driver, the replay driver (both in mochi-station) and the legacy driver (mochi-legacy)
//! implement it.
//!
//! May depend on mochi-proto (with `std`), tokio, tokio-serial, thiserror, serde, toml,
//! toml_edit, hex and getrandom. It knows nothing about the station, its API, the
//! twin or the recorder.

pub mod driver;
pub mod framed;
pub mod keyfile;
pub mod roster;

pub use driver::{Capabilities, Link};
pub use framed::{
    DEFAULT_BAUD, DongleLink, FramedLink, Incoming, LinkError, LinkReceiver, LinkSender, UsbLink,
};
pub use roster::{Member, Roster};
