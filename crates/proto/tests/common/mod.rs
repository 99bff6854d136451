//! Proptest strategies for every message type (shared by the integration tests).
#![allow(dead_code, clippy::unwrap_used)]

use mochi_proto::detection::{Detection, DetectionKind};
use mochi_proto::ibus::{CameraMode, IBUS_CHANNELS, IbusFrame, NiclaReport, PerceptionFrame};
use mochi_proto::ids::Mac;
use mochi_proto::radio::*;
use mochi_proto::serial::*;
use mochi_proto::usb::*;
use proptest::collection::vec;
use proptest::prelude::*;
use serde::de::DeserializeOwned;

/// Any variant of a field-less message enum. The variants come from mochi-proto itself (every
/// one-byte encoding its decoder accepts), so no test lists them by hand and a new variant is
/// generated as soon as it exists; `tests/golden.rs` pins their wire bytes.
pub fn unit_variant<T>() -> impl Strategy<Value = T>
where
    T: DeserializeOwned + Clone + core::fmt::Debug + 'static,
{
    let all: Vec<T> = (0..=u8::MAX)
        .filter_map(|b| postcard::from_bytes(&[b]).ok())
        .collect();
    assert!(!all.is_empty(), "not a field-less enum");
    proptest::sample::select(all)
}

pub fn f() -> impl Strategy<Value = f32> {
    prop_oneof![
        -1.0e6f32..1.0e6f32,
        Just(0.0f32),
        Just(f32::MAX),
        Just(f32::MIN),
        Just(f32::INFINITY)
    ]
}

pub fn mac() -> impl Strategy<Value = Mac> {
    any::<[u8; 6]>().prop_map(Mac)
}

pub fn hstring<const N: usize>() -> impl Strategy<Value = heapless::String<N>> {
    "[a-zA-Z0-9_ éß]{0,40}".prop_map(|s| mochi_proto::serial::log_text::<N>(&s))
}

pub fn payload() -> impl Strategy<Value = Payload> {
    vec(any::<u8>(), 0..=250).prop_map(|v| Payload::from_slice(&v).unwrap())
}

pub fn detection_kind() -> impl Strategy<Value = DetectionKind> {
    unit_variant()
}

pub fn detection() -> impl Strategy<Value = Detection> {
    (detection_kind(), f(), f(), f(), f(), f()).prop_map(|(kind, cx, cy, w, h, confidence)| {
        Detection {
            kind,
            cx,
            cy,
            w,
            h,
            confidence,
        }
    })
}

pub fn priority() -> impl Strategy<Value = Priority> {
    proptest::sample::select(Priority::ALL.to_vec())
}

pub fn dest() -> impl Strategy<Value = Dest> {
    prop_oneof![mac().prop_map(Dest::Unicast), Just(Dest::Broadcast)]
}

pub fn host_to_dongle() -> impl Strategy<Value = HostToDongle> {
    prop_oneof![
        Just(HostToDongle::HelloRequest),
        mac().prop_map(|mac| HostToDongle::PinPeer { mac }),
        mac().prop_map(|mac| HostToDongle::UnpinPeer { mac }),
        (dest(), priority(), any::<u16>(), payload()).prop_map(|(dst, priority, seq, payload)| {
            HostToDongle::Send(SendRequest {
                dst,
                priority,
                seq,
                payload,
            })
        }),
        Just(HostToDongle::StatsRequest),
        any::<u8>().prop_map(|channel| HostToDongle::SetChannel { channel }),
        any::<u32>().prop_map(|nonce| HostToDongle::Ping { nonce }),
        Just(HostToDongle::Reboot),
    ]
}

pub fn status_code() -> impl Strategy<Value = SendStatusCode> {
    unit_variant()
}

pub fn log_level() -> impl Strategy<Value = LogLevel> {
    unit_variant()
}

pub fn hello() -> impl Strategy<Value = Hello> {
    (
        any::<(u8, u8)>(),
        any::<(u8, u8, u8)>(),
        mac(),
        any::<(u8, u8)>(),
    )
        .prop_map(
            |((proto_major, proto_minor), fw_version, mac, (channel, peer_slots))| Hello {
                proto_major,
                proto_minor,
                fw_version,
                mac,
                channel,
                peer_slots,
            },
        )
}

pub fn dongle_stats() -> impl Strategy<Value = DongleStats> {
    (
        any::<[u32; 5]>(),
        any::<(u32, u32, u32, u32)>(),
        any::<u8>(),
        any::<u32>(),
    )
        .prop_map(
            |(queue_drops, (tx, rx, tx_fail, serial_errors), peers, uptime_ms)| DongleStats {
                queue_drops,
                tx,
                rx,
                tx_fail,
                serial_errors,
                peers,
                uptime_ms,
            },
        )
}

pub fn dongle_to_host() -> impl Strategy<Value = DongleToHost> {
    prop_oneof![
        hello().prop_map(DongleToHost::Hello),
        (any::<u16>(), status_code())
            .prop_map(|(seq, status)| DongleToHost::SendStatus { seq, status }),
        (mac(), any::<i8>(), payload()).prop_map(|(src, rssi, payload)| DongleToHost::Received {
            src,
            rssi,
            payload
        }),
        dongle_stats().prop_map(DongleToHost::Stats),
        (log_level(), hstring::<96>()).prop_map(|(level, text)| DongleToHost::Log { level, text }),
        any::<u32>().prop_map(|nonce| DongleToHost::Pong { nonce }),
    ]
}

pub fn host_to_blimp_usb() -> impl Strategy<Value = HostToBlimpUsb> {
    prop_oneof![
        Just(HostToBlimpUsb::HelloRequest),
        (
            any::<[u8; 32]>(),
            any::<u16>(),
            any::<u8>(),
            hstring::<15>()
        )
            .prop_map(
                |(swarm_key, swarm, blimp_id, name)| HostToBlimpUsb::Provision(Provision {
                    swarm_key,
                    swarm,
                    blimp_id,
                    name
                })
            ),
    ]
}

pub fn provision_code() -> impl Strategy<Value = ProvisionCode> {
    unit_variant()
}

pub fn blimp_usb_to_host() -> impl Strategy<Value = BlimpUsbToHost> {
    prop_oneof![
        (
            mac(),
            any::<(u8, u8)>(),
            any::<(u8, u8, u8)>(),
            any::<bool>(),
            any::<u16>(),
            any::<u8>(),
            hstring::<15>(),
            any::<u32>()
        )
            .prop_map(
                |(
                    mac,
                    (proto_major, proto_minor),
                    fw_version,
                    provisioned,
                    swarm,
                    blimp_id,
                    name,
                    schema_hash,
                )| {
                    BlimpUsbToHost::Hello(BlimpHello {
                        mac,
                        proto_major,
                        proto_minor,
                        fw_version,
                        provisioned,
                        swarm,
                        blimp_id,
                        name,
                        schema_hash,
                    })
                }
            ),
        (any::<bool>(), provision_code())
            .prop_map(|(ok, code)| BlimpUsbToHost::ProvisionResult { ok, code }),
        (log_level(), hstring::<96>())
            .prop_map(|(level, text)| BlimpUsbToHost::Log { level, text }),
    ]
}

pub fn mode() -> impl Strategy<Value = Mode> {
    unit_variant()
}

pub fn flight_state() -> impl Strategy<Value = FlightState> {
    unit_variant()
}

pub fn heartbeat() -> impl Strategy<Value = Heartbeat> {
    (
        mode(),
        flight_state(),
        any::<u16>(),
        any::<(u32, u32, u32)>(),
        any::<(u32, u32, u32, u32)>(),
        any::<u8>(),
    )
        .prop_map(
            |(
                mode,
                state,
                battery_mv,
                (schema_hash, active_hash, stored_hash),
                (rx, tx, drops, uptime_ms),
                faults,
            )| {
                Heartbeat {
                    mode,
                    state,
                    battery_mv,
                    schema_hash,
                    active_hash,
                    stored_hash,
                    rx,
                    tx,
                    drops,
                    uptime_ms,
                    faults,
                }
            },
        )
}

pub fn telemetry() -> impl Strategy<Value = Telemetry> {
    (
        any::<u32>(),
        [f(), f(), f(), f(), f(), f(), f(), f(), f()],
        [f(), f(), f(), f()],
        detection(),
        detection(),
        any::<u16>(),
    )
        .prop_map(|(t_ms, a, m, balloon, goal, overruns)| Telemetry {
            t_ms,
            height: a[0],
            vz: a[1],
            roll: a[2],
            pitch: a[3],
            yaw: a[4],
            yaw_rate: a[5],
            height_sp: a[6],
            yaw_sp: a[7],
            fx_sp: a[8],
            motors: [m[0], m[1]],
            servos: [m[2], m[3]],
            balloon,
            goal,
            overruns,
        })
}

pub fn camera_grid() -> impl Strategy<Value = CameraGrid> {
    (
        any::<u32>(),
        any::<(u8, u8)>(),
        vec(any::<u8>(), GRID_BYTES),
        proptest::option::of(any::<(u8, u8)>()),
    )
        .prop_map(|(t_ms, (rows, cols), b, centre)| {
            let mut bits = [0u8; GRID_BYTES];
            bits.copy_from_slice(&b);
            CameraGrid {
                t_ms,
                rows,
                cols,
                bits,
                centre,
            }
        })
}

pub fn manual() -> impl Strategy<Value = ManualInputs> {
    (f(), f(), f(), f()).prop_map(|(height_sp, yaw_sp, fx, aux)| ManualInputs {
        height_sp,
        yaw_sp,
        fx,
        aux,
    })
}

pub fn value() -> impl Strategy<Value = Value> {
    prop_oneof![
        any::<bool>().prop_map(Value::Bool),
        any::<i32>().prop_map(Value::I32),
        f().prop_map(Value::F32)
    ]
}

pub fn bank() -> impl Strategy<Value = Bank> {
    unit_variant()
}

pub fn param_result() -> impl Strategy<Value = ParamResult> {
    unit_variant()
}

pub fn service_request() -> impl Strategy<Value = ServiceRequest> {
    prop_oneof![
        Just(ServiceRequest::CalibrateEsc),
        (any::<u8>(), f(), any::<u16>())
            .prop_map(|(index, level, ms)| ServiceRequest::TestActuator { index, level, ms }),
    ]
}

pub fn service_status() -> impl Strategy<Value = ServiceStatus> {
    unit_variant()
}

pub fn value_type() -> impl Strategy<Value = ValueType> {
    unit_variant()
}

pub fn param_entry() -> impl Strategy<Value = ParamEntry> {
    (
        any::<(u16, u16, u16)>(),
        hstring::<15>(),
        value_type(),
        (value(), value(), value()),
        hstring::<7>(),
        any::<u8>(),
    )
        .prop_map(
            |((index, count, id), name, ty, (default, min, max), unit, flags)| ParamEntry {
                index,
                count,
                id,
                name,
                ty,
                default,
                min,
                max,
                unit,
                flags,
            },
        )
}

pub fn body() -> impl Strategy<Value = Body> {
    prop_oneof![
        heartbeat().prop_map(Body::Heartbeat),
        telemetry().prop_map(Body::Telemetry),
        camera_grid().prop_map(Body::CameraGrid),
        (proptest::option::of(mode()), manual(), any::<u16>()).prop_map(
            |(mode, manual, lease_ms)| Body::Control(Control {
                mode,
                manual,
                lease_ms
            })
        ),
        mode().prop_map(Body::SetMode),
        Just(Body::Stop),
        unit_variant().prop_map(Body::EStop),
        unit_variant().prop_map(Body::Land),
        service_request().prop_map(Body::Service),
        (service_request(), service_status())
            .prop_map(|(request, status)| Body::ServiceResult(ServiceResult { request, status })),
        (any::<u16>(), bank()).prop_map(|(id, bank)| Body::ParamGet { id, bank }),
        (any::<u16>(), value()).prop_map(|(id, value)| Body::ParamSet { id, value }),
        (any::<u16>(), bank(), value(), param_result()).prop_map(|(id, bank, value, result)| {
            Body::ParamValue {
                id,
                bank,
                value,
                result,
            }
        }),
        Just(Body::ParamCommit),
        Just(Body::ParamRevert),
        (param_result(), any::<u32>()).prop_map(|(result, stored_hash)| Body::ParamCommitResult {
            result,
            stored_hash
        }),
        any::<u8>().prop_map(|page| Body::ParamTable { page }),
        param_entry().prop_map(Body::ParamEntry),
        (
            any::<u16>(),
            any::<u16>(),
            vec((any::<u16>(), value()), 0..=MAX_PARAM_BATCH),
            proptest::option::of(any::<u32>())
        )
            .prop_map(
                |(txn, first, e, commit)| Body::ParamSetBatch(ParamSetBatch {
                    txn,
                    first,
                    entries: e
                        .into_iter()
                        .map(|(id, value)| ParamPair { id, value })
                        .collect(),
                    commit,
                })
            ),
        (
            any::<u16>(),
            any::<u16>(),
            any::<u8>(),
            param_result(),
            proptest::option::of(any::<u16>()),
            any::<u32>(),
            vec(value(), 0..=MAX_PARAM_BATCH),
            proptest::option::of(param_result())
        )
            .prop_map(
                |(txn, first, count, result, failed, active_hash, p, commit)| {
                    Body::ParamBatchResult(ParamBatchResult {
                        txn,
                        first,
                        count,
                        result,
                        failed,
                        active_hash,
                        previous: p.into_iter().collect(),
                        commit,
                    })
                }
            ),
        (bank(), any::<u16>(), any::<u8>())
            .prop_map(|(bank, first, count)| Body::ParamRead(ParamRead { bank, first, count })),
        (
            bank(),
            any::<u16>(),
            any::<u16>(),
            any::<u32>(),
            vec(value(), 0..=MAX_PARAM_VALUES)
        )
            .prop_map(
                |(bank, first, table_len, hash, v)| Body::ParamValues(ParamValues {
                    bank,
                    first,
                    table_len,
                    hash,
                    values: v.into_iter().collect(),
                })
            ),
        any::<u8>().prop_map(|hz| Body::TelemetryRate { hz }),
        Just(Body::Ack),
    ]
}

pub fn header() -> impl Strategy<Value = Header> {
    (
        any::<(u16, u8, u8)>(),
        any::<(u32, u32)>(),
        any::<(u16, u16, u32)>(),
    )
        .prop_map(
            |((swarm, src, dst), (epoch, counter), (seq, ack, ack_bits))| {
                let mut h = Header::new(swarm, src, dst, epoch, counter);
                h.seq = seq;
                h.ack = ack;
                h.ack_bits = ack_bits;
                h
            },
        )
}

pub fn camera_mode() -> impl Strategy<Value = CameraMode> {
    unit_variant()
}

pub fn perception_frame() -> impl Strategy<Value = PerceptionFrame> {
    (any::<u16>(), camera_mode(), detection(), detection()).prop_map(
        |(seq, mode, balloon, goal)| PerceptionFrame {
            seq,
            mode,
            balloon,
            goal,
        },
    )
}

/// A report read from a frame of random channels (the channel meanings are the crate's).
pub fn nicla_report() -> impl Strategy<Value = NiclaReport> {
    any::<[u16; IBUS_CHANNELS]>()
        .prop_map(|channels| NiclaReport::from_frame(&IbusFrame { channels }))
}
