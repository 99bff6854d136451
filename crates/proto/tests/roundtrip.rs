//! Every message survives encode → decode unchanged (proptest).

#![allow(clippy::unwrap_used)] // tests may unwrap

mod common;

use common::*;
use mochi_proto::auth::{Key, open, seal};
use mochi_proto::frame::{self, FrameDecoder, MAX_FRAME};
use mochi_proto::ibus::{IbusFrame, IbusParser, NiclaReport, PerceptionFrame};
use mochi_proto::radio::{Header, MAX_RADIO_FRAME};
use mochi_proto::serial::{DongleToHost, HostToDongle};
use mochi_proto::usb::{BlimpUsbToHost, HostToBlimpUsb};
use proptest::prelude::*;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Frame `msg`, decode it both in one piece and through the streaming decoder.
fn serial_roundtrip<T: Serialize + DeserializeOwned + PartialEq + core::fmt::Debug>(msg: &T) {
    let mut buf = [0u8; MAX_FRAME];
    let n = frame::encode(msg, &mut buf).unwrap();
    assert!(n <= MAX_FRAME);
    assert_eq!(buf[n - 1], 0, "frame ends with the delimiter");
    assert!(!buf[..n - 1].contains(&0), "no 0x00 inside a frame");
    let mut copy = buf;
    let one: T = frame::decode(&mut copy[..n - 1]).unwrap();
    assert_eq!(&one, msg);
    let mut dec = FrameDecoder::<T>::new();
    let mut got = Vec::new();
    dec.feed_slice(&buf[..n], |r| got.push(r.unwrap()));
    assert_eq!(got.len(), 1);
    assert_eq!(&got[0], msg);
}

fn key() -> Key {
    let mut k = [0u8; 32];
    for (i, b) in k.iter_mut().enumerate() {
        *b = i as u8;
    }
    Key::new(k)
}

proptest! {
    #[test]
    fn host_to_dongle_roundtrip(m in host_to_dongle()) {
        serial_roundtrip::<HostToDongle>(&m);
    }

    #[test]
    fn dongle_to_host_roundtrip(m in dongle_to_host()) {
        serial_roundtrip::<DongleToHost>(&m);
    }

    #[test]
    fn host_to_blimp_usb_roundtrip(m in host_to_blimp_usb()) {
        serial_roundtrip::<HostToBlimpUsb>(&m);
    }

    #[test]
    fn blimp_usb_to_host_roundtrip(m in blimp_usb_to_host()) {
        serial_roundtrip::<BlimpUsbToHost>(&m);
    }

    #[test]
    fn perception_frame_roundtrip(m in perception_frame()) {
        serial_roundtrip::<PerceptionFrame>(&m);
    }

    #[test]
    fn header_bytes_roundtrip(h in header()) {
        let b = h.to_bytes();
        prop_assert_eq!(Header::from_bytes(&b), h);
    }

    #[test]
    fn radio_body_roundtrip(h in header(), body in body()) {
        let mut out = [0u8; 300];
        let n = seal(&key(), &h, &body, &mut out).unwrap();
        prop_assert!(n <= MAX_RADIO_FRAME);
        let (h2, b2) = open(&key(), &out[..n]).unwrap();
        let mut want = h;
        want.kind = body.kind() as u8;
        prop_assert_eq!(h2, want);
        prop_assert_eq!(b2, body);
    }

    #[test]
    fn nicla_report_roundtrip(r in nicla_report()) {
        let bytes = r.encode();
        let f = IbusFrame::decode(&bytes).unwrap();
        prop_assert_eq!(NiclaReport::from_frame(&f), r);
        let mut p = IbusParser::new();
        let mut got = Vec::new();
        p.feed_slice(&bytes, |x| got.push(x));
        prop_assert_eq!(got.len(), 1);
        prop_assert_eq!(NiclaReport::from_frame(got[0].as_ref().unwrap()), r);
    }
}
