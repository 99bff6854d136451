//! Streaming, sans-IO parser of what the original transceiver writes back.
//!
//! The transceiver mixes CRLF-ended text lines ("Sent Controls!", "Added peer
//! successfully.", "Failed to add peer", "No Data.", its boot banner) with one binary reply:
//! the answer to `I`, 24 raw bytes (6 × f32) then CRLF. Those floats may contain 0x0A or 0x0D,
//! so the original ground station's `readline()` lost such samples. This parser knows when an
//! `I` was sent (the caller tells it through [`ParserInput::Sent`]) and that the reply length
//! is fixed: while a telemetry reply is due, it reads exactly 24 bytes and expects CRLF after
//! them, and never splits them on a newline.
//!
//! Classification at the start of a reply, while a telemetry reply is pending:
//! 1. a complete known text line (exact match, e.g. "Sent Controls!\r\n" from an earlier
//!    `C`) is a text line — a 10-byte exact match inside random floats is a 2⁻⁸⁰ event;
//! 2. "No Data.\r\n" answers the pending request with [`Reply::NoData`];
//! 3. 24 bytes then CRLF, unless all 24 are printable ASCII (a text line of exactly 24
//!    characters; real floats of a flying blimp always have non-printable bytes), is the
//!    sample — except when those bytes also read as a short printable text line followed by
//!    a complete sample (a stray line whose length happens to put a CRLF of the sample's
//!    floats where the sample's own CRLF would be): then the bytes after decide, and if
//!    nothing follows before the timeout, the first reading wins;
//! 4. otherwise, with 26 bytes buffered, the head is a stray text line: it is reported
//!    ([`Reply::Line`]) up to its newline and the parser keeps waiting for the sample.
//!
//! A pending request that gets no reply within the timeout is reported as
//! [`Reply::Timeout`]; bytes left half-read at that moment are dropped
//! ([`Reply::Garbage`]), since the transceiver answers in milliseconds at 115200 baud.

use std::collections::VecDeque;

use mochi_proto::ids::Mac;

use crate::codec::{Frame, LegacyTelemetry, TELEMETRY_REPLY_LEN};

/// Lines the original transceiver prints.
pub mod lines {
    /// After every `C`.
    pub const SENT_CONTROLS: &str = "Sent Controls!";
    /// After an `A` that worked.
    pub const ADDED_PEER: &str = "Added peer successfully.";
    /// After an `A` that failed (peer exists, table full).
    pub const FAILED_PEER: &str = "Failed to add peer";
    /// Answer to `I` when slot 1 never received telemetry.
    pub const NO_DATA: &str = "No Data.";
    /// Second line of the boot banner, after the transceiver's MAC.
    pub const DO_NOT_USE: &str = "Do not use this MAC.";
}

/// Longest text line kept; longer runs without a newline are dropped as garbage.
pub const MAX_LINE: usize = 256;

/// A text line, classified.
#[derive(Debug, Clone, PartialEq)]
pub enum TextLine {
    /// "Sent Controls!" (the transceiver handed a `C` to ESP-NOW; not a delivery report).
    SentControls,
    /// "Added peer successfully."
    AddedPeer,
    /// "Failed to add peer".
    FailedToAddPeer,
    /// A line that is a MAC address: the first boot banner line (the transceiver's own MAC).
    Mac(Mac),
    /// "Do not use this MAC." (second banner line), with a MAC if on the same line.
    DoNotUse(Option<Mac>),
    /// Anything else (lossy UTF-8, CR/LF stripped).
    Other(String),
}

impl TextLine {
    fn classify(raw: &[u8]) -> TextLine {
        let s = String::from_utf8_lossy(raw);
        let t = s.trim();
        if t == lines::SENT_CONTROLS {
            TextLine::SentControls
        } else if t == lines::ADDED_PEER {
            TextLine::AddedPeer
        } else if t == lines::FAILED_PEER {
            TextLine::FailedToAddPeer
        } else if let Ok(mac) = t.parse::<Mac>() {
            TextLine::Mac(mac)
        } else if t.contains(lines::DO_NOT_USE) {
            let mac = t.split_whitespace().next().and_then(|w| w.parse().ok());
            TextLine::DoNotUse(mac)
        } else {
            TextLine::Other(t.to_string())
        }
    }
}

/// What the parser recognised.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// A text line.
    Line(TextLine),
    /// The telemetry reply to an `I` (the 24 bytes are kept for staleness checks).
    Telemetry(LegacyTelemetry, [u8; TELEMETRY_REPLY_LEN]),
    /// "No Data." — the transceiver never received telemetry in slot 1.
    NoData,
    /// No reply to an `I` within the timeout.
    Timeout,
    /// Bytes that formed nothing (dropped).
    Garbage(usize),
}

/// Inputs of [`ReplyParser::handle`].
#[derive(Debug, Clone, Copy)]
pub enum ParserInput<'a> {
    /// A frame was written to the transceiver.
    Sent(&'a Frame),
    /// Bytes arrived from the transceiver.
    Bytes(&'a [u8]),
    /// Time passed.
    Tick,
}

const CRLF: &[u8] = b"\r\n";
const KNOWN: [&str; 5] = [
    lines::SENT_CONTROLS,
    lines::ADDED_PEER,
    lines::FAILED_PEER,
    lines::NO_DATA,
    lines::DO_NOT_USE,
];

/// The streaming reply parser (see the module docs). Time is milliseconds, any origin.
#[derive(Debug, Clone)]
pub struct ReplyParser {
    buf: Vec<u8>,
    /// Deadlines of pending telemetry requests, oldest first.
    pending: VecDeque<u64>,
    timeout_ms: u64,
}

impl ReplyParser {
    /// A parser whose `I` requests time out after `timeout_ms`.
    pub fn new(timeout_ms: u64) -> Self {
        Self {
            buf: Vec::new(),
            pending: VecDeque::new(),
            timeout_ms: timeout_ms.max(1),
        }
    }

    /// Telemetry replies still due.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// When the oldest pending telemetry request times out, if any.
    pub fn next_deadline(&self) -> Option<u64> {
        self.pending.front().copied()
    }

    /// Feed one input at time `now`; returns what was recognised, in stream order.
    pub fn handle(&mut self, input: ParserInput<'_>, now: u64) -> Vec<Reply> {
        let mut out = Vec::new();
        match input {
            ParserInput::Sent(f) => {
                if matches!(f, Frame::TelemetryRequest) {
                    self.pending.push_back(now + self.timeout_ms);
                }
            }
            ParserInput::Bytes(b) => {
                self.buf.extend_from_slice(b);
                self.parse(&mut out);
            }
            ParserInput::Tick => {}
        }
        self.expire(now, &mut out);
        out
    }

    fn expire(&mut self, now: u64, out: &mut Vec<Reply>) {
        let mut expired = false;
        while self.pending.front().is_some_and(|&d| now >= d) {
            if self.sample_at(0) {
                // A sample held back by the stray-line check: nothing else came.
                self.take_sample(out);
                self.parse(out);
                continue;
            }
            self.pending.pop_front();
            out.push(Reply::Timeout);
            expired = true;
        }
        if expired && !self.buf.is_empty() {
            out.push(Reply::Garbage(self.buf.len()));
            self.buf.clear();
        }
    }

    fn take_line(&mut self, end: usize, out: &mut Vec<Reply>) {
        // `end` is the index of the '\n'.
        let raw: Vec<u8> = self.buf.drain(..=end).collect();
        let body = raw.strip_suffix(b"\n").unwrap_or(&raw);
        let body = body.strip_suffix(b"\r").unwrap_or(body);
        let line = TextLine::classify(body);
        if let TextLine::Other(ref s) = line
            && s == lines::NO_DATA
        {
            self.pending.pop_front();
            out.push(Reply::NoData);
            return;
        }
        out.push(Reply::Line(line));
    }

    /// Length of a known line (with CRLF) at the head, if complete.
    fn known_head(&self) -> Option<usize> {
        KNOWN.iter().find_map(|k| {
            let n = k.len();
            (self.buf.len() >= n + 2
                && &self.buf[..n] == k.as_bytes()
                && &self.buf[n..n + 2] == CRLF)
                .then_some(n + 2)
        })
    }

    /// A complete sample (24 bytes, CRLF, not all printable) starts at `at`.
    fn sample_at(&self, at: usize) -> bool {
        let end = at + TELEMETRY_REPLY_LEN;
        self.buf.len() >= end + 2
            && &self.buf[end..end + 2] == CRLF
            && !self.buf[at..end].iter().all(|b| (0x20..0x7f).contains(b))
    }

    /// Length (with its LF) of a non-empty printable text line ending within the first 24 bytes.
    fn text_line_len(&self) -> Option<usize> {
        let head = self.buf.get(..TELEMETRY_REPLY_LEN)?;
        let lf = head.iter().position(|&b| b == b'\n')?;
        let body = &head[..lf];
        let body = body.strip_suffix(b"\r").unwrap_or(body);
        (!body.is_empty() && body.iter().all(|b| (0x20..0x7f).contains(b))).then_some(lf + 1)
    }

    fn take_sample(&mut self, out: &mut Vec<Reply>) {
        let mut head = [0u8; TELEMETRY_REPLY_LEN];
        head.copy_from_slice(&self.buf[..TELEMETRY_REPLY_LEN]);
        self.buf.drain(..TELEMETRY_REPLY_LEN + 2);
        self.pending.pop_front();
        out.push(Reply::Telemetry(LegacyTelemetry::from_bytes(&head), head));
    }

    fn parse(&mut self, out: &mut Vec<Reply>) {
        loop {
            if self.buf.is_empty() {
                return;
            }
            if self.pending.is_empty() {
                // Text only: split on newlines.
                match self.buf.iter().position(|&b| b == b'\n') {
                    Some(end) => self.take_line(end, out),
                    None => {
                        if self.buf.len() > MAX_LINE {
                            out.push(Reply::Garbage(self.buf.len()));
                            self.buf.clear();
                        }
                        return;
                    }
                }
                continue;
            }
            // A telemetry reply is due.
            if let Some(n) = self.known_head() {
                self.take_line(n - 1, out);
                continue;
            }
            if self.buf.len() < TELEMETRY_REPLY_LEN + 2 {
                return; // wait (covers partial known lines too)
            }
            if self.sample_at(0) {
                // A text line ending inside these 24 bytes, followed by a complete sample,
                // is the other reading of the same bytes: decide with the bytes after.
                if let Some(k) = self.text_line_len() {
                    if self.buf.len() < k + TELEMETRY_REPLY_LEN + 2 {
                        return; // wait; at the timeout the sample reading wins
                    }
                    if self.sample_at(k) {
                        self.take_line(k - 1, out);
                        continue;
                    }
                }
                self.take_sample(out);
                continue;
            }
            // A stray text line where the sample was expected.
            match self.buf.iter().position(|&b| b == b'\n') {
                Some(end) => self.take_line(end, out),
                None => {
                    // No line and no sample: drop one byte and resynchronise.
                    self.buf.remove(0);
                    out.push(Reply::Garbage(1));
                }
            }
        }
    }
}
