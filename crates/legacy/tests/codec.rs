//! Byte-exact frames of the original protocol, and the ground-side key check.

use mochi_legacy::codec::{
    Frame, LegacyTelemetry, PrefError, PrefValue, ReceivedData, parse_pref_message, pref_message,
};
use mochi_proto::ids::Mac;

const M: Mac = Mac([0x34, 0x85, 0x18, 0x9a, 0xbc, 0x01]);

#[test]
fn peer_ground_and_telemetry_frames_are_opcode_then_mac() {
    let mac = [0x34, 0x85, 0x18, 0x9a, 0xbc, 0x01];
    assert_eq!(Frame::AddPeer(M).encode(), [&[b'A'][..], &mac].concat());
    assert_eq!(Frame::RemovePeer(M).encode(), [&[b'R'][..], &mac].concat());
    assert_eq!(
        Frame::RegisterGround(M).encode(),
        [&[b'G'][..], &mac].concat()
    );
    assert_eq!(Frame::TelemetryRequest.encode(), vec![b'I']);
}

#[test]
fn a_control_frame_is_59_bytes_of_mac_and_13_le_floats() {
    let mut v = [0f32; 13];
    v[0] = 1.0;
    v[1] = -0.5;
    v[11] = 1.0;
    let b = Frame::Control(M, v).encode();
    assert_eq!(b.len(), 59);
    assert_eq!(b[0], b'C');
    assert_eq!(&b[1..7], &M.0);
    assert_eq!(&b[7..11], &[0x00, 0x00, 0x80, 0x3f]); // 1.0
    assert_eq!(&b[11..15], &[0x00, 0x00, 0x00, 0xbf]); // -0.5
    assert_eq!(&b[7 + 44..7 + 48], &1.0f32.to_le_bytes()); // [11]
    assert!(b[15..7 + 44].iter().all(|&x| x == 0));
}

#[test]
fn preference_messages_are_byte_exact_for_every_type() {
    assert_eq!(
        pref_message("kpz", &PrefValue::Float(0.9)).unwrap(),
        [&[0x68, 0x02, 3][..], b"kpz", &0.9f32.to_le_bytes()].concat()
    );
    assert_eq!(
        pref_message("num_charges", &PrefValue::Int(-4)).unwrap(),
        [
            &[0x68, 0x01, 11][..],
            b"num_charges",
            &[0xfc, 0xff, 0xff, 0xff]
        ]
        .concat()
    );
    assert_eq!(
        pref_message("zEn", &PrefValue::Bool(true)).unwrap(),
        [&[0x68, 0x04, 3][..], b"zEn", &[1]].concat()
    );
    assert_eq!(
        pref_message("name", &PrefValue::Str("b1".into())).unwrap(),
        [&[0x68, 0x03, 4][..], b"name", b"b1"].concat()
    );
    let d = Frame::pref(M, "kpz", &PrefValue::Float(0.9))
        .unwrap()
        .encode();
    assert_eq!(d[0], b'D');
    assert_eq!(&d[1..7], &M.0);
    assert_eq!(d.len(), 1 + 6 + 3 + 3 + 4);
    assert_eq!(
        parse_pref_message(&d[7..]),
        Some(("kpz".to_string(), PrefValue::Float(0.9)))
    );
}

#[test]
fn keys_over_15_characters_are_refused_on_the_ground() {
    let e = Frame::pref(M, "range_for_forward", &PrefValue::Float(0.16)).unwrap_err();
    assert_eq!(
        e,
        PrefError::KeyTooLong {
            key: "range_for_forward".into(),
            len: 17
        }
    );
    let msg = e.to_string();
    assert!(msg.contains("range_for_forward") && msg.contains("15") && msg.contains("silently"));
    // 15 is fine.
    assert!(pref_message("abcdefghijklmno", &PrefValue::Int(1)).is_ok());
    assert_eq!(
        pref_message("", &PrefValue::Int(1)),
        Err(PrefError::EmptyKey)
    );
    assert!(matches!(
        pref_message("a b", &PrefValue::Int(1)),
        Err(PrefError::BadKey(_))
    ));
}

#[test]
fn received_data_is_28_bytes_flag_then_six_floats() {
    let d = ReceivedData {
        flag: 1,
        values: LegacyTelemetry {
            height: 2.5,
            yaw: -1.0,
            nicla_x: 120.0,
            nicla_y: 80.0,
            nicla_w: 30.0,
            battery: 3.9,
        },
    };
    let b = d.to_bytes();
    assert_eq!(&b[..4], &[1, 0, 0, 0]);
    assert_eq!(&b[4..8], &2.5f32.to_le_bytes());
    assert_eq!(&b[24..28], &3.9f32.to_le_bytes());
    assert_eq!(ReceivedData::from_bytes(&b), Some(d));
    assert_eq!(ReceivedData::from_bytes(&b[..27]), None);
}
