//! The driver contract: what a link driver (native dongle, replay, legacy transceiver)
//! delivers to the station's swarm state and takes from it.
//!
//! A driver is a [`Link`]: it declares its [`Capabilities`] and runs as one task that owns
//! its I/O, reading [`Outbound`] messages and writing [`Inbound`] ones over bounded channels
//! ([`LinkIo`]). Frames reaching the swarm state are already authenticated and decoded; the
//! driver counts what it rejected. Blimps are named by the [`crate::roster`] types.
//!
//! Nothing here knows the station: a driver depends on this module, the station consumes
//! it. Controls only one kind of driver has (a replay's pause, speed and seek) are that
//! driver's own API, not part of [`Link`].

use std::future::Future;
use std::pin::Pin;

use mochi_proto::ids::{Mac, RadioId, SwarmId};
use mochi_proto::radio::{Body, Header};
use mochi_proto::serial::{Dest, DongleStats, Hello, LogLevel, Priority, SendStatusCode};
use std::sync::Arc;
use std::sync::atomic::AtomicU64;

use tokio::sync::mpsc;

/// What a link driver can do; the station refuses what it cannot, and reports it to its
/// clients (the API's `LinkStatus.capabilities`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Capabilities {
    /// It can transmit at all (a replay cannot).
    pub transmit: bool,
    /// Blimps honour a Manual lease.
    pub leases: bool,
    /// Blimps confirm commands (mode switches, stop, e-stop).
    pub confirmations: bool,
    /// Parameter values can be read back, hashes are reported.
    pub read_back: bool,
    /// Parameters can be committed to flash.
    pub commit: bool,
    /// Time can be paused and sought (replay).
    pub seek: bool,
    /// Frames are authenticated.
    pub authenticated: bool,
    /// Highest telemetry rate per blimp the link can carry, Hz (`None`: no limit of its own).
    pub max_telemetry_hz: Option<f32>,
    /// How many blimps' telemetry the link can carry at once (`None`: every blimp).
    pub telemetry_slots: Option<u16>,
}

impl Capabilities {
    /// A link that speaks the whole protocol (a mochi dongle): every capability but seeking
    /// — leases, confirmations, read-back, commits, authenticated frames — and no telemetry
    /// limit of its own.
    pub const FULL_LINK: Capabilities = Capabilities {
        transmit: true,
        leases: true,
        confirmations: true,
        read_back: true,
        commit: true,
        seek: false,
        authenticated: true,
        max_telemetry_hz: None,
        telemetry_slots: None,
    };
}

/// The clock of a driver that plays recorded time (a replay): where it stands and how fast
/// it runs. From the first one on, the swarm state runs on this time.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReplayClock {
    /// Length of the recording, ms (first to last message).
    pub duration_ms: u64,
    /// Where the driver stands, ms from the start of the recording.
    pub position_ms: u64,
    /// Speed factor.
    pub speed: f32,
    /// Paused.
    pub paused: bool,
    /// Past the last message.
    pub ended: bool,
}

/// A boxed future, for object-safe drivers.
pub type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = T> + Send + 'a>>;

/// A link driver.
pub trait Link: Send + 'static {
    /// Short description, e.g. `native:/dev/ttyACM0`.
    fn name(&self) -> String;
    /// What this driver can do.
    fn capabilities(&self) -> Capabilities;
    /// Run until `io.outbound` closes (the station shut down). Reconnecting, pacing and
    /// version checks are the driver's business; it reports them as [`Inbound`] events.
    fn run(self: Box<Self>, io: LinkIo) -> BoxFuture<'static, ()>;
}

/// The channels between a driver and the swarm state.
pub struct LinkIo {
    /// Index of this link in the station (several dongles later).
    pub link: usize,
    /// Messages to transmit.
    pub outbound: mpsc::Receiver<Outbound>,
    /// Messages received.
    pub inbound: mpsc::Sender<Inbound>,
    /// Where the driver counts what it had to drop.
    pub drops: Arc<LinkDrops>,
}

/// Drop counters of a driver's channels.
#[derive(Debug, Default)]
pub struct LinkDrops {
    /// Received messages dropped because the swarm state did not keep up.
    pub rx: AtomicU64,
    /// Outbound messages dropped (link down, or the driver did not keep up).
    pub tx: AtomicU64,
}

/// A radio frame to transmit: the driver fills epoch and counter, seals and sends it.
#[derive(Debug, Clone, PartialEq)]
pub struct RadioTx {
    /// Unicast to a MAC or broadcast.
    pub dest: Dest,
    /// Radio id of the receiver (255 for broadcast).
    pub dst_id: RadioId,
    /// Swarm id.
    pub swarm: SwarmId,
    /// Queue class on the dongle.
    pub priority: Priority,
    /// Message sequence number (kept by retransmissions).
    pub seq: u16,
    /// Highest sequence received from the receiver.
    pub ack: u16,
    /// Acknowledgement bitmap (bit i ⇔ `ack − i` received).
    pub ack_bits: u32,
    /// Tag echoed in the dongle's send status.
    pub tag: u16,
    /// The body.
    pub body: Body,
}

/// From the swarm state to a driver.
// A radio frame is nearly every message, and a parameter batch makes it the largest (about
// 330 bytes); boxing it would allocate for every frame.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Outbound {
    /// Transmit a radio frame.
    Radio(RadioTx),
    /// Keep this peer in the dongle's unicast cache (a blimp in Manual); the driver re-pins
    /// after a dongle reboot.
    Pin(Mac),
    /// Release a pin.
    Unpin(Mac),
}

/// An authenticated radio frame from a blimp.
#[derive(Debug, Clone, PartialEq)]
pub struct RadioRx {
    /// Sender MAC.
    pub mac: Mac,
    /// RSSI, dBm.
    pub rssi: i8,
    /// Header (authentic).
    pub header: Header,
    /// Body.
    pub body: Body,
}

/// Why a received frame was dropped (by the driver, or by the swarm state for
/// [`Reject::WrongMac`] and [`Reject::UnknownSender`]).
///
/// [`Reject::BadTag`], [`Reject::Version`], [`Reject::OtherSwarm`] and [`Reject::Malformed`]
/// are known before authentication: the sender id in such a frame is only a claim. The
/// others are decided on authentic frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// Bad authentication tag (wrong key or damaged).
    BadTag,
    /// A counter already accepted, or too far behind the newest (same epoch).
    Replay,
    /// Another protocol major version.
    Version,
    /// Another swarm id.
    OtherSwarm,
    /// Truncated or undecodable.
    Malformed,
    /// An epoch older than the newest accepted from this sender (or its persisted floor).
    StaleEpoch,
    /// Authentic, but claiming the station's id (0) or the broadcast id (255) as its sender:
    /// the station's own frame sent back to it.
    Reflected,
    /// Authentic, from a roster blimp's id, carried by a MAC that is not that blimp's.
    WrongMac,
    /// Authentic, from an id and MAC the station does not know, and not a heartbeat.
    UnknownSender,
}

impl Reject {
    /// Known before authentication (the claimed sender may be anyone).
    pub const fn pre_auth(self) -> bool {
        matches!(
            self,
            Reject::BadTag | Reject::Version | Reject::OtherSwarm | Reject::Malformed
        )
    }
}

/// From a driver to the swarm state.
// As `Outbound`: received radio frames are nearly every message.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Inbound {
    /// The dongle answered Hello with a compatible version (also after a reconnect or a
    /// dongle reboot).
    Up {
        /// Link index.
        link: usize,
        /// The dongle's Hello.
        hello: Hello,
        /// Driver name.
        name: String,
    },
    /// The link is gone (unplugged); the driver is reconnecting.
    Down {
        /// Link index.
        link: usize,
        /// Why.
        reason: String,
    },
    /// The dongle speaks another protocol major version: nothing is decoded.
    Incompatible {
        /// Link index.
        link: usize,
        /// The error shown to the operator.
        error: String,
    },
    /// A radio frame.
    Radio(RadioRx),
    /// The dongle's outcome of a send.
    SendStatus {
        /// The [`RadioTx::tag`].
        tag: u16,
        /// Outcome.
        status: SendStatusCode,
    },
    /// Dongle counters.
    Stats {
        /// Link index.
        link: usize,
        /// Counters.
        stats: DongleStats,
    },
    /// A dongle log line.
    Log {
        /// Link index.
        link: usize,
        /// Level.
        level: LogLevel,
        /// Text.
        text: String,
    },
    /// A frame the driver dropped.
    Rejected {
        /// Link index.
        link: usize,
        /// Sender MAC.
        mac: Mac,
        /// Sender radio id the header claims, when the header reads.
        id: Option<RadioId>,
        /// Why.
        why: Reject,
    },
    /// Serial frames that failed to decode since the last report.
    BadFrames {
        /// Count.
        count: u32,
    },
    /// A radio frame exactly as it crossed the serial line, for the recorder (only when the
    /// driver taps frames, e.g. `NativeOptions::tap_frames`). The swarm state ignores it.
    Frame(RawFrame),
    /// A blimp's battery voltage read outside mochi's heartbeat (the legacy transceiver's
    /// telemetry carries it).
    Battery {
        /// The blimp.
        mac: Mac,
        /// Volts.
        volts: f32,
    },
    /// A replay driver's clock, sent on every change and about every 100 ms while playing.
    /// From the first one on, the swarm state runs on the recording's time (ms since its
    /// start) instead of the station's.
    Replay(ReplayClock),
    /// A replay driver jumped (seek): the swarm state forgets what it learnt from the frames
    /// (telemetry, series, heartbeats, link health, events) and keeps the roster and links.
    Reset,
}

/// Direction of a [`RawFrame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameDir {
    /// Received from the radio.
    Rx,
    /// Sealed and written to the dongle.
    Tx,
}

/// What the driver made of a [`RawFrame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameVerdict {
    /// Received, authentic and fresh: it also reached the swarm state as [`Inbound::Radio`].
    Accepted,
    /// Received and dropped.
    Rejected(Reject),
    /// Sealed and sent.
    Sent,
}

/// A radio frame exactly as it crossed the serial line (see [`Inbound::Frame`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RawFrame {
    /// Link index.
    pub link: usize,
    /// Direction.
    pub dir: FrameDir,
    /// Sender (rx) or destination (tx; [`Mac::BROADCAST`] for a broadcast).
    pub mac: Mac,
    /// RSSI, dBm (0 for tx).
    pub rssi: i8,
    /// What the driver made of it.
    pub verdict: FrameVerdict,
    /// The sealed radio frame, bit-exact.
    pub bytes: Vec<u8>,
}
