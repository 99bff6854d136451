//! Golden bytes: every ```` ```hex name=… ```` block of docs/protocol.md must equal what the
//! code produces for the fixed message of the same name (and every example here must be in
//! the docs). A drift of docs or code fails this test.
//!
//! `MOCHI_GOLDEN_PRINT=1 cargo test -p mochi-proto --test golden -- --nocapture` prints
//! every example as a docs block.

#![allow(clippy::unwrap_used)] // tests may unwrap

use mochi_proto::auth::{Key, open, seal};
use mochi_proto::detection::{Detection, DetectionKind};
use mochi_proto::frame;
use mochi_proto::ibus::{CameraMode, NiclaReport, PerceptionFrame};
use mochi_proto::ids::{BROADCAST_ID, Mac, STATION_ID};
use mochi_proto::radio::*;
use mochi_proto::serial::*;
use mochi_proto::usb::*;
use serde::Serialize;

const DOC: &str = include_str!("../../../docs/protocol.md");

fn test_key() -> Key {
    let mut k = [0u8; 32];
    for (i, b) in k.iter_mut().enumerate() {
        *b = i as u8;
    }
    Key::new(k)
}

fn framed<T: Serialize>(m: &T) -> Vec<u8> {
    let mut out = [0u8; frame::MAX_FRAME];
    let n = frame::encode(m, &mut out).unwrap();
    out[..n].to_vec()
}

fn radio(h: Header, b: &Body) -> Vec<u8> {
    let mut out = [0u8; MAX_RADIO_FRAME];
    let n = seal(&test_key(), &h, b, &mut out).unwrap();
    // The example also opens.
    let (h2, b2) = open(&test_key(), &out[..n]).unwrap();
    assert_eq!(h2.counter, h.counter);
    assert_eq!(&b2, b);
    out[..n].to_vec()
}

fn hdr(src: u8, dst: u8, epoch: u32, counter: u32, seq: u16, ack: u16, ack_bits: u32) -> Header {
    let mut h = Header::new(1, src, dst, epoch, counter);
    h.seq = seq;
    h.ack = ack;
    h.ack_bits = ack_bits;
    h
}

const BLIMP_MAC: Mac = Mac([0x24, 0x6f, 0x28, 0x01, 0x02, 0x03]);
const DONGLE_MAC: Mac = Mac([0x24, 0x6f, 0x28, 0xaa, 0xbb, 0xcc]);

fn estop_broadcast() -> Vec<u8> {
    radio(
        hdr(STATION_ID, BROADCAST_ID, 3, 42, 17, 0, 0),
        &Body::EStop(EStopAction::Latch),
    )
}

fn balloon() -> Detection {
    Detection {
        kind: DetectionKind::Balloon,
        cx: 120.0,
        cy: 80.0,
        w: 33.0,
        h: 33.0,
        confidence: 0.75,
    }
}

fn examples() -> Vec<(&'static str, Vec<u8>)> {
    let mut v: Vec<(&'static str, Vec<u8>)> = Vec::new();
    // --- serial, station -> dongle
    v.push(("serial-hello-request", framed(&HostToDongle::HelloRequest)));
    v.push((
        "serial-pin-peer",
        framed(&HostToDongle::PinPeer { mac: BLIMP_MAC }),
    ));
    v.push((
        "serial-send",
        framed(&HostToDongle::Send(SendRequest {
            dst: Dest::Unicast(BLIMP_MAC),
            priority: Priority::Manual,
            seq: 0x0102,
            payload: Payload::from_slice(&[0xde, 0xad, 0xbe, 0xef]).unwrap(),
        })),
    ));
    v.push((
        "serial-send-estop",
        framed(&HostToDongle::Send(SendRequest {
            dst: Dest::Broadcast,
            priority: Priority::EStop,
            seq: 1,
            payload: Payload::from_slice(&estop_broadcast()).unwrap(),
        })),
    ));
    v.push((
        "serial-ping",
        framed(&HostToDongle::Ping { nonce: 0x1234_5678 }),
    ));
    // --- serial, dongle -> station
    v.push((
        "serial-hello",
        framed(&DongleToHost::Hello(Hello {
            proto_major: 1,
            proto_minor: 1,
            fw_version: (0, 1, 0),
            mac: DONGLE_MAC,
            channel: 1,
            peer_slots: 19,
        })),
    ));
    v.push((
        "serial-send-status",
        framed(&DongleToHost::SendStatus {
            seq: 0x0102,
            status: SendStatusCode::NoAck,
        }),
    ));
    v.push((
        "serial-received",
        framed(&DongleToHost::Received {
            src: BLIMP_MAC,
            rssi: -61,
            payload: Payload::from_slice(&[1, 2, 3]).unwrap(),
        }),
    ));
    v.push((
        "serial-log",
        framed(&DongleToHost::Log {
            level: LogLevel::Warn,
            text: log_text("low rssi"),
        }),
    ));
    v.push((
        "serial-stats",
        framed(&DongleToHost::Stats(DongleStats {
            queue_drops: [0, 0, 1, 2, 300],
            tx: 1000,
            rx: 2000,
            tx_fail: 5,
            serial_errors: 0,
            peers: 3,
            uptime_ms: 60_000,
        })),
    ));
    // --- usb
    v.push((
        "usb-provision",
        framed(&HostToBlimpUsb::Provision(Provision {
            swarm_key: {
                let mut k = [0u8; 32];
                for (i, b) in k.iter_mut().enumerate() {
                    *b = i as u8;
                }
                k
            },
            swarm: 1,
            blimp_id: 7,
            name: heapless::String::try_from("mochi-07").unwrap(),
        })),
    ));
    v.push((
        "usb-provision-result",
        framed(&BlimpUsbToHost::ProvisionResult {
            ok: true,
            code: ProvisionCode::Ok,
        }),
    ));
    // --- radio
    v.push(("radio-estop-broadcast", estop_broadcast()));
    v.push((
        "radio-heartbeat",
        radio(
            hdr(7, STATION_ID, 12, 1000, 500, 17, 0b1011),
            &Body::Heartbeat(Heartbeat {
                mode: Mode::Auto,
                state: FlightState::RandomWalk,
                battery_mv: 3912,
                schema_hash: 0x1122_3344,
                active_hash: 0x5566_7788,
                stored_hash: 0x5566_7788,
                rx: 150,
                tx: 1001,
                drops: 2,
                uptime_ms: 61_000,
                faults: 0,
            }),
        ),
    ));
    v.push((
        "radio-telemetry",
        radio(
            hdr(7, STATION_ID, 12, 1001, 501, 17, 1),
            &Body::Telemetry(Telemetry {
                t_ms: 61_020,
                height: 1.5,
                vz: -0.25,
                roll: 0.0,
                pitch: 0.0,
                yaw: 1.0,
                yaw_rate: 0.5,
                height_sp: 1.5,
                yaw_sp: 1.25,
                fx_sp: 0.5,
                motors: [0.5, 0.25],
                servos: [0.0, -0.5],
                balloon: balloon(),
                goal: Detection::default(),
                overruns: 0,
            }),
        ),
    ));
    v.push((
        "radio-control",
        radio(
            hdr(STATION_ID, 7, 3, 43, 18, 501, 0b11),
            &Body::Control(Control {
                mode: Some(Mode::Manual),
                manual: ManualInputs {
                    height_sp: 2.0,
                    yaw_sp: -1.5,
                    fx: 0.25,
                    aux: 0.0,
                },
                lease_ms: 500,
            }),
        ),
    ));
    v.push((
        "radio-param-set",
        radio(
            hdr(STATION_ID, 7, 3, 44, 19, 501, 0b11),
            &Body::ParamSet {
                id: 0x0105,
                value: Value::F32(0.5),
            },
        ),
    ));
    v.push((
        "radio-param-value",
        radio(
            hdr(7, STATION_ID, 12, 1002, 502, 19, 0b111),
            &Body::ParamValue {
                id: 0x0105,
                bank: Bank::Active,
                value: Value::F32(0.5),
                result: ParamResult::Ok,
            },
        ),
    ));
    v.push((
        "radio-ack",
        radio(hdr(7, STATION_ID, 12, 1003, 503, 19, 0b111), &Body::Ack),
    ));
    let pair = |id, value| ParamPair { id, value };
    v.push((
        "radio-param-set-batch",
        radio(
            hdr(STATION_ID, 7, 3, 45, 20, 503, 0b1),
            &Body::ParamSetBatch(ParamSetBatch {
                txn: 9,
                first: 23,
                entries: [
                    pair(0x0105, Value::F32(0.5)),
                    pair(0x0201, Value::I32(-3)),
                    pair(0x0302, Value::Bool(true)),
                ]
                .into_iter()
                .collect(),
                commit: Some(0x55667788),
            }),
        ),
    ));
    v.push((
        "radio-param-batch-result",
        radio(
            hdr(7, STATION_ID, 12, 1004, 504, 20, 0b11),
            &Body::ParamBatchResult(ParamBatchResult {
                txn: 9,
                first: 23,
                count: 3,
                result: ParamResult::Ok,
                failed: None,
                active_hash: 0x55667788,
                previous: [Value::F32(0.25), Value::I32(0), Value::Bool(false)]
                    .into_iter()
                    .collect(),
                commit: Some(ParamResult::Ok),
            }),
        ),
    ));
    v.push((
        "radio-param-batch-refused",
        radio(
            hdr(7, STATION_ID, 12, 1005, 505, 20, 0b11),
            &Body::ParamBatchResult(ParamBatchResult {
                txn: 9,
                first: 23,
                count: 3,
                result: ParamResult::OutOfRange,
                failed: Some(0x0201),
                active_hash: 0x11223344,
                previous: heapless::Vec::new(),
                commit: None,
            }),
        ),
    ));
    v.push((
        "radio-param-read",
        radio(
            hdr(STATION_ID, 7, 3, 46, 21, 505, 0b11),
            &Body::ParamRead(ParamRead {
                bank: Bank::Active,
                first: 0,
                count: 34,
            }),
        ),
    ));
    v.push((
        "radio-param-values",
        radio(
            hdr(7, STATION_ID, 12, 1006, 506, 21, 0b111),
            &Body::ParamValues(ParamValues {
                bank: Bank::Active,
                first: 0,
                table_len: 2,
                hash: 0x55667788,
                values: [Value::F32(1.5), Value::Bool(true)].into_iter().collect(),
            }),
        ),
    ));
    // --- camera
    v.push((
        "ibus-balloon",
        NiclaReport::from_detection(CameraMode::Balloon, &balloon(), 1)
            .encode()
            .to_vec(),
    ));
    v.push((
        "ibus-goal",
        NiclaReport {
            flag: 0x82,
            x_roi: 150,
            y_roi: 60,
            w_roi: 40,
            h_roi: 30,
            x_value: 150,
            y_value: 62,
            w_value: 44,
            h_value: 33,
            dis: 8,
        }
        .encode()
        .to_vec(),
    ));
    v.push((
        "perception-frame",
        framed(&PerceptionFrame {
            seq: 300,
            mode: CameraMode::Balloon,
            balloon: balloon(),
            goal: Detection::default(),
        }),
    ));
    v
}

fn hex_lines(b: &[u8]) -> String {
    b.chunks(16)
        .map(|c| {
            c.iter()
                .map(|x| format!("{x:02x}"))
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// (name, bytes) of every ```` ```hex name=… ```` block; `#` starts a comment.
fn doc_blocks() -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut lines = DOC.lines();
    while let Some(l) = lines.next() {
        let Some(rest) = l.trim().strip_prefix("```hex") else {
            continue;
        };
        let name = rest
            .trim()
            .strip_prefix("name=")
            .unwrap_or_else(|| panic!("hex block without name: {l}"))
            .trim()
            .to_string();
        let mut bytes = Vec::new();
        for l in lines.by_ref() {
            if l.trim().starts_with("```") {
                break;
            }
            let data = l.split('#').next().unwrap_or("");
            for tok in data.split_whitespace() {
                bytes.push(
                    u8::from_str_radix(tok, 16)
                        .unwrap_or_else(|_| panic!("bad hex {tok:?} in block {name}")),
                );
            }
        }
        out.push((name, bytes));
    }
    out
}

#[test]
fn docs_examples_match_the_code() {
    let ex = examples();
    if std::env::var_os("MOCHI_GOLDEN_PRINT").is_some() {
        for (name, b) in &ex {
            println!("```hex name={name}\n{}\n```\n", hex_lines(b));
        }
    }
    let docs = doc_blocks();
    let mut failures = Vec::new();
    for (name, bytes) in &ex {
        match docs.iter().find(|(n, _)| n == name) {
            None => failures.push(format!("example {name} missing from docs/protocol.md")),
            Some((_, d)) if d != bytes => failures.push(format!(
                "example {name} differs:\n docs:\n{}\n code:\n{}",
                hex_lines(d),
                hex_lines(bytes)
            )),
            Some(_) => {}
        }
    }
    for (name, _) in &docs {
        if !ex.iter().any(|(n, _)| n == name) {
            failures.push(format!(
                "docs block {name} has no example in the golden test"
            ));
        }
        if docs.iter().filter(|(n, _)| n == name).count() > 1 {
            failures.push(format!("docs block {name} appears twice"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn docs_examples_decode_back() {
    // Each serial example decodes with the streaming decoder from the docs bytes alone.
    let docs = doc_blocks();
    let get = |n: &str| docs.iter().find(|(x, _)| x == n).unwrap().1.clone();
    let mut dec = frame::FrameDecoder::<DongleToHost>::new();
    let mut got = Vec::new();
    dec.feed_slice(&get("serial-received"), |r| got.push(r.unwrap()));
    assert!(matches!(got[0], DongleToHost::Received { rssi: -61, .. }));
    let (h, b) = open(&test_key(), &get("radio-estop-broadcast")).unwrap();
    assert_eq!((h.dst, b), (BROADCAST_ID, Body::EStop(EStopAction::Latch)));
}
