//! Arbitrary bytes into the iBus parser: never panics, counters stay consistent, every
//! frame it yields has a valid checksum and re-encodes to itself.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mochi_proto::ibus::{IbusFrame, IbusParser, NiclaReport};

fuzz_target!(|data: &[u8]| {
    let mut p = IbusParser::new();
    let mut ok = 0u32;
    let mut bad = 0u32;
    p.feed_slice(data, |r| match r {
        Ok(f) => {
            ok += 1;
            let bytes = f.encode();
            assert_eq!(IbusFrame::decode(&bytes), Ok(f));
            let r = NiclaReport::from_frame(&f);
            let _ = r.detection();
            assert_eq!(NiclaReport::from_frame(&r.to_frame()), r);
        }
        Err(_) => bad += 1,
    });
    let st = p.stats();
    assert_eq!((st.frames, st.bad_checksum), (ok, bad));
});
