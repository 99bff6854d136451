//! `mochi decode`: print every frame (or every error) of a captured serial byte stream.

use std::io::{Read, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use mochi_proto::auth::{self, Key};
use mochi_proto::frame::{self, FrameError, RawFrameDecoder};
use mochi_proto::serial::{DongleToHost, HostToDongle};
use mochi_proto::usb::{BlimpUsbToHost, HostToBlimpUsb};
use serde::Serialize;
use serde_json::json;

/// Which side wrote the bytes being decoded.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Bytes a dongle sent to the station (`DongleToHost`).
    Dongle,
    /// Bytes the station sent to a dongle (`HostToDongle`).
    Host,
    /// Bytes a host sent to a blimp's USB port (`HostToBlimpUsb`).
    UsbHost,
    /// Bytes a blimp's USB port sent to a host (`BlimpUsbToHost`).
    UsbBlimp,
}

/// Arguments of `mochi decode`.
#[derive(clap::Args, Debug)]
pub struct DecodeArgs {
    /// Capture file to read; `-` or nothing reads standard input.
    pub file: Option<PathBuf>,
    /// Which side wrote the bytes.
    #[arg(long, value_enum, default_value_t = Direction::Dongle)]
    pub from: Direction,
    /// One JSON object per line instead of text.
    #[arg(long)]
    pub json: bool,
    /// Swarm key file: authenticate and decode the radio frames carried inside.
    #[arg(long, value_name = "FILE")]
    pub key: Option<PathBuf>,
}

/// Runs `mochi decode`. Exit status 0 even when frames were damaged (they are reported);
/// 1 only when the input cannot be read.
pub fn run(args: DecodeArgs) -> anyhow::Result<ExitCode> {
    let mut input = Vec::new();
    match &args.file {
        Some(p) if p.as_os_str() != "-" => {
            input = std::fs::read(p).with_context(|| format!("reading {}", p.display()))?;
        }
        _ => {
            std::io::stdin()
                .read_to_end(&mut input)
                .context("reading standard input")?;
        }
    }
    let key = match &args.key {
        Some(p) => Some(mochi_link::keyfile::load(p)?),
        None => None,
    };
    // A closed pipe (`mochi decode cap.bin | head`) ends the process quietly.
    let mut out = crate::out::stdout();
    let summary = decode_stream(&input, args.from, args.json, key.as_ref(), &mut out)?;
    out.flush()?;
    eprintln!(
        "{} frames, {} errors, {} bytes",
        summary.frames, summary.errors, summary.bytes
    );
    Ok(ExitCode::SUCCESS)
}

/// Counts of one decode run.
pub struct Summary {
    frames: usize,
    errors: usize,
    bytes: usize,
}

fn decode_stream(
    input: &[u8],
    from: Direction,
    json: bool,
    key: Option<&Key>,
    out: &mut impl Write,
) -> anyhow::Result<Summary> {
    let mut dec = RawFrameDecoder::new();
    let mut start = 0usize; // offset of the first byte of the frame being read
    let mut s = Summary {
        frames: 0,
        errors: 0,
        bytes: input.len(),
    };
    for (i, &b) in input.iter().enumerate() {
        let Some(res) = dec.feed(b) else {
            if b == 0 {
                start = i + 1;
            }
            continue;
        };
        let offset = start;
        start = i + 1;
        let line = match res {
            Ok(body) => match describe(body, from, key) {
                Ok((name, value, radio)) => {
                    s.frames += 1;
                    if json {
                        let mut o = json!({ "offset": offset, "type": name, "frame": value });
                        if let Some(r) = radio {
                            o["radio"] = r;
                        }
                        o.to_string()
                    } else {
                        let mut t = format!("@{offset} {name} {}", compact(&value));
                        if let Some(r) = radio {
                            t.push_str(&format!(" radio={}", compact(&r)));
                        }
                        t
                    }
                }
                Err(e) => {
                    s.errors += 1;
                    error_line(offset, e, json)
                }
            },
            Err(e) => {
                s.errors += 1;
                error_line(offset, e, json)
            }
        };
        writeln!(out, "{line}")?;
    }
    if dec_has_partial(input) {
        let line = if json {
            json!({ "offset": start, "error": "incomplete", "message": "stream ends inside a frame" })
                .to_string()
        } else {
            format!("@{start} error: stream ends inside a frame (incomplete)")
        };
        writeln!(out, "{line}")?;
    }
    Ok(s)
}

fn dec_has_partial(input: &[u8]) -> bool {
    input.last().is_some_and(|&b| b != 0)
}

fn error_line(offset: usize, e: FrameError, json: bool) -> String {
    if json {
        json!({ "offset": offset, "error": format!("{e:?}"), "message": e.to_string() }).to_string()
    } else {
        format!("@{offset} error: {e} ({e:?})")
    }
}

fn compact(v: &serde_json::Value) -> String {
    v.to_string()
}

type Described = (&'static str, serde_json::Value, Option<serde_json::Value>);

fn describe(body: &[u8], from: Direction, key: Option<&Key>) -> Result<Described, FrameError> {
    fn val<T: Serialize>(t: &T) -> serde_json::Value {
        serde_json::to_value(t).unwrap_or(serde_json::Value::Null)
    }
    Ok(match from {
        Direction::Dongle => {
            let m: DongleToHost = frame::decode_body(body)?;
            let radio = match &m {
                DongleToHost::Received { payload, .. } => Some(radio(payload, key)),
                _ => None,
            };
            (dongle_name(&m), val(&m), radio)
        }
        Direction::Host => {
            let m: HostToDongle = frame::decode_body(body)?;
            let radio = match &m {
                HostToDongle::Send(req) => Some(radio(&req.payload, key)),
                _ => None,
            };
            (host_name(&m), val(&m), radio)
        }
        Direction::UsbHost => {
            let m: HostToBlimpUsb = frame::decode_body(body)?;
            let name = match &m {
                HostToBlimpUsb::HelloRequest => "HelloRequest",
                // Never print a key, even from a capture.
                HostToBlimpUsb::Provision(p) => {
                    return Ok((
                        "Provision",
                        json!({ "swarm": p.swarm, "blimp_id": p.blimp_id,
                                "name": p.name.as_str(), "swarm_key": "<redacted>" }),
                        None,
                    ));
                }
            };
            (name, val(&m), None)
        }
        Direction::UsbBlimp => {
            let m: BlimpUsbToHost = frame::decode_body(body)?;
            let name = match &m {
                BlimpUsbToHost::Hello(_) => "Hello",
                BlimpUsbToHost::ProvisionResult { .. } => "ProvisionResult",
                BlimpUsbToHost::Log { .. } => "Log",
            };
            (name, val(&m), None)
        }
    })
}

/// The radio frame inside a `Received`/`Send`: authenticated and decoded with a key, or just
/// its (untrusted) header without one.
fn radio(payload: &[u8], key: Option<&Key>) -> serde_json::Value {
    match key {
        Some(k) => match auth::open(k, payload) {
            Ok((h, b)) => {
                json!({ "header": h, "kind": format!("{:?}", h.kind), "body": format!("{b:?}"), "authentic": true })
            }
            Err(e) => json!({ "error": format!("{e:?}"), "message": e.to_string() }),
        },
        None => match auth::peek_header(payload) {
            Ok(h) => json!({ "header": h, "authentic": null }),
            Err(e) => json!({ "error": format!("{e:?}"), "message": e.to_string() }),
        },
    }
}

fn dongle_name(m: &DongleToHost) -> &'static str {
    match m {
        DongleToHost::Hello(_) => "Hello",
        DongleToHost::SendStatus { .. } => "SendStatus",
        DongleToHost::Received { .. } => "Received",
        DongleToHost::Stats(_) => "Stats",
        DongleToHost::Log { .. } => "Log",
        DongleToHost::Pong { .. } => "Pong",
    }
}

fn host_name(m: &HostToDongle) -> &'static str {
    match m {
        HostToDongle::HelloRequest => "HelloRequest",
        HostToDongle::PinPeer { .. } => "PinPeer",
        HostToDongle::UnpinPeer { .. } => "UnpinPeer",
        HostToDongle::Send(_) => "Send",
        HostToDongle::StatsRequest => "StatsRequest",
        HostToDongle::SetChannel { .. } => "SetChannel",
        HostToDongle::Ping { .. } => "Ping",
        HostToDongle::Reboot => "Reboot",
    }
}
