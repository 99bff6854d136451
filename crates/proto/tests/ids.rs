//! Identity and small helper types: MAC text form, versions, priorities, grid bits.

#![allow(clippy::unwrap_used)] // tests may unwrap

use mochi_proto::ids::{Mac, MacParseError, is_blimp_id};
use mochi_proto::radio::CameraGrid;
use mochi_proto::serial::Priority;
use mochi_proto::version::{
    PROTO_BYTE, PROTO_MAJOR, PROTO_MINOR, VersionError, check_major, split_proto_byte,
};

#[test]
fn mac_displays_and_parses() {
    let m = Mac([0x24, 0x6f, 0x28, 0x0a, 0xbb, 0x0c]);
    assert_eq!(m.to_string(), "24:6f:28:0a:bb:0c");
    assert_eq!("24:6f:28:0a:bb:0c".parse::<Mac>(), Ok(m));
    assert_eq!("24-6F-28-0A-BB-0C".parse::<Mac>(), Ok(m));
    assert_eq!(" 24:6f:28:a:bb:c ".parse::<Mac>(), Ok(m));
    assert_eq!(
        "24:6f:28:0a:bb".parse::<Mac>(),
        Err(MacParseError::WrongLength)
    );
    assert_eq!(
        "24:6f:28:0a:bb:0c:01".parse::<Mac>(),
        Err(MacParseError::WrongLength)
    );
    assert_eq!(
        "24:6f:28:0a:bb:zz".parse::<Mac>(),
        Err(MacParseError::BadHex)
    );
    assert_eq!("24:6f:28:0a:bb:".parse::<Mac>(), Err(MacParseError::BadHex));
    assert_eq!(
        "246f:28:0a:bb:0c".parse::<Mac>(),
        Err(MacParseError::BadHex)
    );
    assert_eq!(format!("{m:?}"), "Mac(24:6f:28:0a:bb:0c)");
}

#[test]
fn radio_ids() {
    assert!(!is_blimp_id(0));
    assert!(!is_blimp_id(255));
    assert!(is_blimp_id(1) && is_blimp_id(254));
}

#[test]
fn versions() {
    assert_eq!(split_proto_byte(PROTO_BYTE), (PROTO_MAJOR, PROTO_MINOR));
    assert_eq!(check_major(PROTO_MAJOR), Ok(()));
    let e = check_major(PROTO_MAJOR + 1).unwrap_err();
    assert_eq!(
        e,
        VersionError::VersionNotSupported {
            found: PROTO_MAJOR + 1,
            supported: PROTO_MAJOR
        }
    );
    assert!(e.to_string().contains("not supported"));
}

#[test]
fn priority_indices_are_stable() {
    for (i, p) in Priority::ALL.iter().enumerate() {
        assert_eq!(p.index(), i);
        assert_eq!(Priority::from_index(i), Some(*p));
    }
    assert_eq!(Priority::from_index(5), None);
    assert!(Priority::EStop < Priority::Bulk, "EStop sorts first");
}

#[test]
fn camera_grid_bits_are_row_major_lsb_first() {
    let mut g = CameraGrid::empty(0);
    g.set(0, 0, true);
    g.set(0, 8, true);
    g.set(13, 20, true);
    assert_eq!(g.bits[0], 0x01);
    assert_eq!(g.bits[1], 0x01);
    // Cell 13·21 + 20 = 293 → byte 36, bit 5.
    assert_eq!(g.bits[36], 1 << 5);
    assert!(g.get(13, 20) && !g.get(13, 19));
    assert!(!g.get(14, 0), "out of range is never set");
    g.set(14, 0, true);
    g.set(0, 0, false);
    assert!(!g.get(0, 0));
}

#[test]
fn reliability_and_priority_classes() {
    use mochi_proto::radio::{Body, EStopAction, Mode};
    assert!(Body::SetMode(Mode::Auto).reliable());
    assert!(Body::ParamCommit.reliable());
    assert!(Body::EStop(EStopAction::Release).reliable());
    assert!(
        !Body::EStop(EStopAction::Latch).reliable(),
        "latch goes as a burst"
    );
    assert!(!Body::Ack.reliable());
    assert_eq!(Body::EStop(EStopAction::Latch).priority(), Priority::EStop);
    assert_eq!(Body::ParamCommit.priority(), Priority::Param);
}
