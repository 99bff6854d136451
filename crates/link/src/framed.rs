//! Framed async send/receive of mochi-proto serial messages over any byte stream.

use std::io;
use std::marker::PhantomData;
use std::path::Path;
use std::time::Duration;

use mochi_proto::frame::{self, FrameDecoder, FrameError, MAX_FRAME};
use mochi_proto::serial::{DongleToHost, Hello, HostToDongle};
use mochi_proto::usb::{BlimpUsbToHost, HostToBlimpUsb};
use serde::Serialize;
use serde::de::DeserializeOwned;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadHalf, WriteHalf};

/// Baud rate used for real dongles (USB CDC ignores it; a UART bridge does not).
pub const DEFAULT_BAUD: u32 = 921_600;

/// A boxed byte stream: serial port, pty or in-memory duplex.
pub trait ByteStream: AsyncRead + AsyncWrite + Unpin + Send + 'static {}
impl<T: AsyncRead + AsyncWrite + Unpin + Send + 'static> ByteStream for T {}

type BoxStream = Box<dyn ByteStream>;

/// Errors of the link.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The serial device could not be opened.
    #[error("cannot open serial port {path}: {source}")]
    Open {
        /// The path that was opened.
        path: String,
        /// Why it failed.
        #[source]
        source: tokio_serial::Error,
    },
    /// The byte stream ended: the port vanished (unplug) or the peer closed it.
    #[error("link closed (device unplugged or peer gone)")]
    Closed,
    /// An I/O error on the byte stream.
    #[error("link I/O error: {0}")]
    Io(#[from] io::Error),
    /// A message could not be encoded (too long for a frame).
    #[error("cannot encode frame: {0:?}")]
    Encode(frame::EncodeError),
    /// No answer in time.
    #[error("no answer within {0:?}")]
    Timeout(Duration),
}

/// One item read from the link: a decoded message or a damaged frame (which was dropped).
#[derive(Debug, Clone, PartialEq)]
pub enum Incoming<Rx> {
    /// A frame that decoded.
    Frame(Rx),
    /// A frame that did not (bad CRC, COBS, too long, undecodable body); the stream went on.
    Bad(FrameError),
}

/// The sending half of a framed link.
pub struct LinkSender<Tx> {
    w: WriteHalf<BoxStream>,
    buf: Vec<u8>,
    _tx: PhantomData<fn(Tx)>,
}

/// The receiving half of a framed link.
pub struct LinkReceiver<Rx> {
    r: ReadHalf<BoxStream>,
    decoder: FrameDecoder<Rx>,
    chunk: Vec<u8>,
    pending: std::collections::VecDeque<Incoming<Rx>>,
}

/// A framed link: sends `Tx` messages and receives `Rx` messages.
pub struct FramedLink<Tx, Rx> {
    tx: LinkSender<Tx>,
    rx: LinkReceiver<Rx>,
}

/// Host ↔ dongle link.
pub type DongleLink = FramedLink<HostToDongle, DongleToHost>;
/// Host ↔ a blimp's own USB serial port (provisioning).
pub type UsbLink = FramedLink<HostToBlimpUsb, BlimpUsbToHost>;

impl<Tx: Serialize, Rx: DeserializeOwned> FramedLink<Tx, Rx> {
    /// Wraps any byte stream (a pty, an in-memory duplex, an already opened port).
    pub fn from_stream<S: ByteStream>(stream: S) -> Self {
        let boxed: BoxStream = Box::new(stream);
        let (r, w) = tokio::io::split(boxed);
        FramedLink {
            tx: LinkSender {
                w,
                buf: vec![0; MAX_FRAME],
                _tx: PhantomData,
            },
            rx: LinkReceiver {
                r,
                decoder: FrameDecoder::new(),
                chunk: vec![0; 4096],
                pending: std::collections::VecDeque::new(),
            },
        }
    }

    /// Opens a serial port or pty path, 8N1 at `baud` (ignored by USB CDC and ptys).
    pub fn open_serial(path: impl AsRef<Path>, baud: u32) -> Result<Self, LinkError> {
        let path_str = path.as_ref().to_string_lossy().into_owned();
        let builder = tokio_serial::new(path_str.clone(), baud)
            .data_bits(tokio_serial::DataBits::Eight)
            .parity(tokio_serial::Parity::None)
            .stop_bits(tokio_serial::StopBits::One)
            .flow_control(tokio_serial::FlowControl::None);
        let port =
            tokio_serial::SerialStream::open(&builder).map_err(|source| LinkError::Open {
                path: path_str,
                source,
            })?;
        Ok(Self::from_stream(port))
    }

    /// Sends one message as one frame.
    pub async fn send(&mut self, msg: &Tx) -> Result<(), LinkError> {
        self.tx.send(msg).await
    }

    /// Receives the next message or damaged-frame report.
    pub async fn recv(&mut self) -> Result<Incoming<Rx>, LinkError> {
        self.rx.recv().await
    }

    /// Splits into independently usable halves (e.g. one task each).
    pub fn split(self) -> (LinkSender<Tx>, LinkReceiver<Rx>) {
        (self.tx, self.rx)
    }

    /// Frames dropped so far by the decoder, per kind of error.
    pub fn decoder_stats(&self) -> frame::FrameStats {
        self.rx.decoder.stats()
    }
}

impl<Tx: Serialize> LinkSender<Tx> {
    /// Sends one message as one frame.
    pub async fn send(&mut self, msg: &Tx) -> Result<(), LinkError> {
        let n = frame::encode(msg, &mut self.buf).map_err(LinkError::Encode)?;
        self.w.write_all(&self.buf[..n]).await.map_err(map_io)?;
        self.w.flush().await.map_err(map_io)?;
        Ok(())
    }
}

impl<Rx: DeserializeOwned> LinkReceiver<Rx> {
    /// Receives the next message or damaged-frame report. Returns [`LinkError::Closed`] when
    /// the stream ends.
    pub async fn recv(&mut self) -> Result<Incoming<Rx>, LinkError> {
        loop {
            if let Some(item) = self.pending.pop_front() {
                return Ok(item);
            }
            let n = self.r.read(&mut self.chunk).await.map_err(map_io)?;
            if n == 0 {
                return Err(LinkError::Closed);
            }
            // A run at a time (the same frames as feeding byte by byte, several times faster).
            let pending = &mut self.pending;
            self.decoder.feed_slice(&self.chunk[..n], |r| {
                pending.push_back(match r {
                    Ok(msg) => Incoming::Frame(msg),
                    Err(e) => Incoming::Bad(e),
                })
            });
        }
    }

    /// Frames dropped so far by the decoder, per kind of error.
    pub fn decoder_stats(&self) -> frame::FrameStats {
        self.decoder.stats()
    }
}

/// A vanished pty/serial device shows as EIO; treat it like end of stream.
fn map_io(e: io::Error) -> LinkError {
    match e.kind() {
        io::ErrorKind::UnexpectedEof
        | io::ErrorKind::BrokenPipe
        | io::ErrorKind::ConnectionReset
        | io::ErrorKind::ConnectionAborted => LinkError::Closed,
        _ if e.raw_os_error() == Some(5) => LinkError::Closed, // EIO: device gone
        _ => LinkError::Io(e),
    }
}

impl DongleLink {
    /// Asks the dongle who it is (`HelloRequest`) and waits for its `Hello`, skipping any
    /// other traffic (the dongle forwards radio frames whether or not the host spoke).
    pub async fn hello(&mut self, timeout: Duration) -> Result<Hello, LinkError> {
        self.send(&HostToDongle::HelloRequest).await?;
        let wait = async {
            loop {
                if let Incoming::Frame(DongleToHost::Hello(h)) = self.recv().await? {
                    return Ok(h);
                }
            }
        };
        tokio::time::timeout(timeout, wait)
            .await
            .map_err(|_| LinkError::Timeout(timeout))?
    }
}
