//! Arbitrary bytes into `open` / `open_checked`: never panics. The first 32 bytes pick the
//! key so the fuzzer can also reach the decode path with frames it seals itself.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mochi_proto::auth::{Key, OpenError, ReplayWindow, authenticate, open, open_checked, seal};
use mochi_proto::radio::{Body, HEADER_LEN, Header, MAX_RADIO_FRAME, TAG_LEN};

fuzz_target!(|data: &[u8]| {
    let key = Key::new([0x11; 32]);
    // 1. Raw bytes as a frame.
    let mut w = ReplayWindow::new();
    let _ = open(&key, data);
    let _ = open_checked(&key, data, &mut w);

    // 2. The same bytes as header + body, correctly tagged: reaches the body decoders.
    if data.len() >= HEADER_LEN && data.len() <= MAX_RADIO_FRAME - TAG_LEN {
        let mut f = data.to_vec();
        f[0] = mochi_proto::version::PROTO_BYTE;
        let tag = key.tag(&f);
        f.extend_from_slice(&tag);
        match open(&key, &f) {
            Ok((h, body)) => {
                // Whatever opens re-seals to a frame that opens to the same body.
                let mut out = [0u8; MAX_RADIO_FRAME];
                let n = seal(&key, &h, &body, &mut out).expect("re-seal");
                let (h2, b2): (Header, Body) = open(&key, &out[..n]).expect("re-open");
                // Compare encodings, not values: a fuzzed f32 may be NaN.
                let (mut e1, mut e2) = ([0u8; 256], [0u8; 256]);
                let n1 = body.encode(&mut e1).expect("encode");
                let n2 = b2.encode(&mut e2).expect("encode");
                assert_eq!(e1[..n1], e2[..n2]);
                assert_eq!(h2.counter, h.counter);
            }
            Err(OpenError::UnknownKind(_) | OpenError::Decode) => {}
            Err(e) => panic!("authentic frame rejected with {e:?}"),
        }
        assert!(authenticate(&key, &f).is_ok());
    }
});
