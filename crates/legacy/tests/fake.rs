//! The fake transceiver behaves as the documented original.

use mochi_legacy::codec::{Frame, LegacyTelemetry, PrefValue, ReceivedData};
use mochi_legacy::fake::{FakeBlimp, FakeRig, FakeTransceiver};
use mochi_proto::ids::Mac;

const T: Mac = Mac([0x34, 0x85, 0x18, 0, 0, 0x99]);
const B1: Mac = Mac([0xdc, 0xda, 0x0c, 0, 0, 1]);
const B2: Mac = Mac([0xdc, 0xda, 0x0c, 0, 0, 2]);

fn sample(h: f32) -> LegacyTelemetry {
    LegacyTelemetry {
        height: h,
        yaw: 0.25,
        nicla_x: 1.0,
        nicla_y: 2.0,
        nicla_w: 3.0,
        battery: 3.9,
    }
}

#[test]
fn peers_are_added_once_and_the_lines_are_the_originals() {
    let mut t = FakeTransceiver::new(T);
    assert_eq!(t.banner(), b"34:85:18:00:00:99\r\nDo not use this MAC.\r\n");
    assert_eq!(
        t.feed(&Frame::AddPeer(B1).encode()),
        b"Added peer successfully.\r\n"
    );
    assert_eq!(
        t.feed(&Frame::AddPeer(B1).encode()),
        b"Failed to add peer\r\n"
    );
    assert!(t.peers().contains(&B1) && t.peers().contains(&Mac::BROADCAST));
    assert!(t.feed(&Frame::RemovePeer(B1).encode()).is_empty());
    assert!(!t.peers().contains(&B1));
    // 20 peers in all, broadcast included.
    for i in 0..19u8 {
        assert_eq!(
            t.feed(&Frame::AddPeer(Mac([2, 0, 0, 0, 0, i])).encode()),
            b"Added peer successfully.\r\n"
        );
    }
    assert_eq!(
        t.feed(&Frame::AddPeer(B2).encode()),
        b"Failed to add peer\r\n"
    );
}

#[test]
fn control_goes_on_air_as_52_bytes_and_prints_sent_controls() {
    let mut t = FakeTransceiver::new(T);
    t.feed(&Frame::AddPeer(B1).encode());
    let mut v = [0f32; 13];
    v[0] = 1.0;
    v[2] = 0.1;
    let c = Frame::Control(B1, v).encode();
    // A body split over two USB transfers is still one frame.
    assert!(t.feed(&c[..20]).is_empty());
    assert_eq!(t.feed(&c[20..]), b"Sent Controls!\r\n");
    let air = t.take_air();
    assert_eq!(air.len(), 1);
    assert_eq!(air[0].dst, B1);
    assert_eq!(air[0].payload, c[7..].to_vec());
    // To a MAC that is not a peer: printed anyway, nothing sent.
    assert_eq!(
        t.feed(&Frame::Control(B2, v).encode()),
        b"Sent Controls!\r\n"
    );
    assert!(t.take_air().is_empty());
    assert_eq!(t.send_errors, 1);
    // G sends [0x70, own MAC].
    assert!(t.feed(&Frame::RegisterGround(B1).encode()).is_empty());
    assert_eq!(t.take_air()[0].payload, [&[0x70][..], &T.0].concat());
}

#[test]
fn a_preference_takes_the_rest_of_its_usb_transfer() {
    let mut t = FakeTransceiver::new(T);
    t.feed(&Frame::AddPeer(B1).encode());
    let d = Frame::pref(B1, "kpz", &PrefValue::Float(0.9))
        .unwrap()
        .encode();
    // Alone in its transfer: forwarded exactly.
    assert!(t.feed(&d).is_empty());
    assert_eq!(t.take_air()[0].payload, d[7..].to_vec());
    // A control frame in the same transfer is swallowed into the preference (the quirk
    // the driver's pacing avoids): no "Sent Controls!", one longer payload.
    let c = Frame::Control(B1, [0.0; 13]).encode();
    let out = t.feed(&[&d[..], &c[..]].concat());
    assert!(out.is_empty());
    let air = t.take_air();
    assert_eq!(air.len(), 1);
    assert_eq!(air[0].payload.len(), d.len() - 7 + c.len());
}

#[test]
fn telemetry_is_kept_by_slot_and_the_last_writer_wins() {
    let mut t = FakeTransceiver::new(T);
    assert_eq!(t.feed(b"I"), b"No Data.\r\n");
    let d1 = ReceivedData {
        flag: 1,
        values: sample(1.0),
    }
    .to_bytes();
    let d2 = ReceivedData {
        flag: 1,
        values: sample(2.0),
    }
    .to_bytes();
    let other = ReceivedData {
        flag: 2,
        values: sample(9.0),
    }
    .to_bytes();
    t.receive(&other);
    assert_eq!(t.feed(b"I"), b"No Data.\r\n", "only slot 1 is answered");
    t.receive(&d1);
    t.receive(&d2); // another blimp, same flag
    t.receive(&d1[..20]); // wrong length: ignored
    let r = t.feed(b"I");
    assert_eq!(r, [&sample(2.0).to_bytes()[..], b"\r\n"].concat());
    assert_eq!(t.feed(b"I"), r, "reading does not clear the slot");
    // Unknown bytes are ignored.
    assert!(t.feed(b"xyz").is_empty());
    assert_eq!(t.ignored, 3);
}

#[test]
fn a_fake_blimp_follows_the_original_semantics() {
    let mut rig = FakeRig {
        transceiver: FakeTransceiver::new(T),
        blimps: vec![FakeBlimp::new(B1)],
    };
    for f in mochi_legacy::control::setup(B1) {
        rig.transceiver.feed(&f.1.encode());
    }
    rig.deliver();
    let b = rig.blimp(B1).unwrap();
    assert_eq!(b.ground, Some(T));
    assert_eq!(b.reloads, 1);
    assert_eq!(b.telemetry(), None, "feedback off");
    b.sample = sample(2.0);
    let mut v = [0f32; 13];
    v[0] = 1.0;
    v[2] = 0.2;
    v[6] = 1.0;
    rig.transceiver.feed(&Frame::Control(B1, v).encode());
    rig.deliver();
    let b = rig.blimp(B1).unwrap();
    assert!((b.z_sp - 3.0).abs() < 1e-6, "z_sp = z + 5·v[2]");
    rig.report();
    assert_eq!(
        rig.transceiver.feed(b"I"),
        [&sample(2.0).to_bytes()[..], b"\r\n"].concat()
    );
}
