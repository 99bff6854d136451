//! The fast paths of the serial frame decoder (a run at a time, slice-by-16 CRC, COBS runs
//! moved whole) give exactly what the byte-at-a-time path and the reference `cobs` crate
//! give, on arbitrary bytes cut into arbitrary chunks.

#![allow(clippy::unwrap_used)] // tests may unwrap

use mochi_proto::frame::{self, FrameDecoder, FrameError, RawFrameDecoder};
use mochi_proto::serial::DongleToHost;
use proptest::collection::vec;
use proptest::prelude::*;

/// Reference: the `cobs` crate and the byte-wise CRC-32C.
fn reference_raw(frame: &[u8]) -> Result<Vec<u8>, FrameError> {
    if frame.len() > frame::MAX_FRAME {
        return Err(FrameError::TooLong);
    }
    let mut buf = frame.to_vec();
    let n = cobs::decode_in_place(&mut buf).map_err(|_| FrameError::Cobs)?;
    if n < frame::CRC_LEN + 1 {
        return Err(FrameError::TooShort);
    }
    let (body, crc) = buf[..n].split_at(n - frame::CRC_LEN);
    if frame::CRC32C.checksum(body).to_le_bytes() != crc {
        return Err(FrameError::BadCrc);
    }
    Ok(body.to_vec())
}

/// Bytes that are mostly valid frames of random bodies, with damage mixed in.
fn stream() -> impl Strategy<Value = Vec<u8>> {
    vec((vec(any::<u8>(), 0..300), 0u8..4, any::<u16>()), 0..12).prop_map(|parts| {
        let mut out = Vec::new();
        for (body, how, at) in parts {
            let mut f = [0u8; frame::MAX_FRAME];
            let n = frame::encode_raw(&body, &mut f).unwrap_or(0);
            let mut f = f[..n].to_vec();
            match how {
                0 => {}
                1 if !f.is_empty() => {
                    let i = usize::from(at) % f.len();
                    f[i] ^= 0x5a;
                }
                2 => f.truncate(usize::from(at) % (f.len() + 1)),
                _ => f = body.clone(),
            }
            out.extend_from_slice(&f);
        }
        out
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn raw_decode_matches_the_reference(bytes in vec(any::<u8>(), 0..400)) {
        let mut buf = bytes.clone();
        let got = frame::decode_raw_in_place(&mut buf).map(<[u8]>::to_vec);
        prop_assert_eq!(got, reference_raw(&bytes));
    }

    #[test]
    fn chunked_feeding_matches_byte_feeding(bytes in stream(), cuts in vec(1usize..64, 1..40)) {
        // Byte at a time.
        let mut one = RawFrameDecoder::new();
        let mut want = Vec::new();
        for &b in &bytes {
            if let Some(r) = one.feed(b) {
                want.push(r.map(<[u8]>::to_vec));
            }
        }
        // In chunks of the given sizes, each through feed_chunk until used up.
        let mut many = RawFrameDecoder::new();
        let mut got = Vec::new();
        let mut rest = &bytes[..];
        let mut k = 0;
        while !rest.is_empty() {
            let take = cuts[k % cuts.len()].min(rest.len());
            k += 1;
            let mut chunk = &rest[..take];
            rest = &rest[take..];
            while !chunk.is_empty() {
                let (used, r) = many.feed_chunk(chunk);
                if let Some(r) = r {
                    got.push(r.map(<[u8]>::to_vec));
                }
                chunk = &chunk[used..];
            }
        }
        prop_assert_eq!(got, want);
        prop_assert_eq!(many.stats(), one.stats());
    }

    #[test]
    fn typed_feed_slice_matches_typed_feed(bytes in stream()) {
        let mut one: FrameDecoder<DongleToHost> = FrameDecoder::new();
        let want: Vec<_> = bytes.iter().filter_map(|&b| one.feed(b)).collect();
        let mut many: FrameDecoder<DongleToHost> = FrameDecoder::new();
        let mut got = Vec::new();
        many.feed_slice(&bytes, |r| got.push(r));
        prop_assert_eq!(got, want);
        prop_assert_eq!(many.stats(), one.stats());
    }
}

#[test]
fn a_run_longer_than_the_frame_limit_is_too_long_then_recovers() {
    let mut dec = RawFrameDecoder::new();
    let long = vec![7u8; frame::MAX_FRAME + 10];
    let (used, r) = dec.feed_chunk(&long);
    assert_eq!((used, r.is_none()), (long.len(), true));
    let (used, r) = dec.feed_chunk(&[0]);
    assert_eq!(used, 1);
    assert_eq!(r, Some(Err(FrameError::TooLong)));
    let mut f = [0u8; frame::MAX_FRAME];
    let n = frame::encode_raw(b"hello", &mut f).unwrap();
    let (used, r) = dec.feed_chunk(&f[..n]);
    assert_eq!(used, n);
    assert_eq!(r, Some(Ok(&b"hello"[..])));
}
