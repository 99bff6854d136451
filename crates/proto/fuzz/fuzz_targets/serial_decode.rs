//! Arbitrary bytes into the streaming serial decoders of every direction: never panics,
//! every frame or error is counted, and whatever decodes re-encodes to a frame that decodes
//! to the same message.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mochi_proto::frame::{self, FrameDecoder, MAX_FRAME};
use mochi_proto::ibus::PerceptionFrame;
use mochi_proto::serial::{DongleToHost, HostToDongle};
use mochi_proto::usb::{BlimpUsbToHost, HostToBlimpUsb};
use serde::Serialize;
use serde::de::DeserializeOwned;

fn check<T: Serialize + DeserializeOwned>(data: &[u8]) {
    let mut dec = FrameDecoder::<T>::new();
    let mut n = 0u32;
    dec.feed_slice(data, |r| {
        n += 1;
        if let Ok(m) = r {
            let mut out = [0u8; MAX_FRAME];
            let len = frame::encode(&m, &mut out).expect("a decoded message re-encodes");
            let mut scratch = out;
            let back: T = frame::decode(&mut scratch[..len - 1]).expect("and decodes again");
            // Compare encodings, not values: a fuzzed f32 may be NaN.
            let mut again = [0u8; MAX_FRAME];
            let len2 = frame::encode(&back, &mut again).expect("re-encode");
            assert_eq!(out[..len], again[..len2]);
        }
    });
    let st = dec.stats();
    assert_eq!(st.frames + st.dropped(), n);
}

fn all(data: &[u8]) {
    check::<HostToDongle>(data);
    check::<DongleToHost>(data);
    check::<HostToBlimpUsb>(data);
    check::<BlimpUsbToHost>(data);
    check::<PerceptionFrame>(data);
}

fuzz_target!(|data: &[u8]| {
    // 1. Raw bytes as a stream.
    all(data);
    // 2. The bytes as a body, correctly framed (valid COBS and CRC): reaches postcard.
    let mut framed = [0u8; MAX_FRAME];
    if let Ok(n) = frame::encode_raw(data, &mut framed) {
        all(&framed[..n]);
    }
});
