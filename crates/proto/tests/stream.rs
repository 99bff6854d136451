//! The streaming frame decoder recovers every intact frame from a stream with garbage
//! between and inside frames, reports every damaged one, and never panics.

#![allow(clippy::unwrap_used)] // tests may unwrap

mod common;

use common::*;
use mochi_proto::frame::{self, FrameDecoder, FrameError, MAX_FRAME};
use mochi_proto::serial::DongleToHost;
use proptest::collection::vec;
use proptest::prelude::*;

#[derive(Debug, Clone)]
enum Damage {
    None,
    /// Insert these bytes at a position inside the frame (before its delimiter).
    Insert(usize, Vec<u8>),
    /// XOR one byte inside the frame with a non-zero mask.
    Flip(usize, u8),
    /// Cut the frame short (keep its delimiter).
    Truncate(usize),
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        3 => Just(Damage::None),
        1 => (any::<usize>(), vec(any::<u8>(), 1..20)).prop_map(|(p, g)| Damage::Insert(p, g)),
        1 => (any::<usize>(), 1u8..=255).prop_map(|(p, m)| Damage::Flip(p, m)),
        1 => any::<usize>().prop_map(Damage::Truncate),
    ]
}

/// Garbage before a frame. `Some(bytes)` is followed by a 0x00 so the next frame starts
/// clean; the bool says whether a delimiter ends it.
fn garbage() -> impl Strategy<Value = Option<(Vec<u8>, bool)>> {
    proptest::option::of((vec(any::<u8>(), 0..40), any::<bool>()))
}

fn chunked_feed(
    dec: &mut FrameDecoder<DongleToHost>,
    bytes: &[u8],
    chunks: &[usize],
) -> Vec<Result<DongleToHost, FrameError>> {
    let mut out = Vec::new();
    let mut i = 0;
    let mut c = 0;
    while i < bytes.len() {
        let n = chunks
            .get(c)
            .copied()
            .unwrap_or(7)
            .clamp(1, 64)
            .min(bytes.len() - i);
        dec.feed_slice(&bytes[i..i + n], |r| out.push(r));
        i += n;
        c += 1;
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn garbage_between_and_inside_frames(
        items in vec((dongle_to_host(), damage(), garbage()), 1..12),
        chunks in vec(1usize..64, 0..200),
    ) {
        let mut stream = Vec::new();
        // Expected outcome per frame: Some(msg) if it must be recovered, None if damaged.
        let mut expect: Vec<Option<DongleToHost>> = Vec::new();
        for (msg, dmg, garb) in &items {
            let mut clean_start = true;
            if let Some((g, delim)) = garb {
                stream.extend_from_slice(g);
                if *delim {
                    stream.push(0);
                } else if g.last().is_some_and(|b| *b != 0) {
                    // Garbage glued to the frame's start: the frame is damaged.
                    clean_start = false;
                }
            }
            let mut buf = [0u8; MAX_FRAME];
            let n = frame::encode(msg, &mut buf).unwrap();
            let mut body = buf[..n - 1].to_vec();
            let damaged = match dmg {
                Damage::None => false,
                Damage::Insert(p, g) => {
                    // Strictly inside, so no fragment is the whole original frame.
                    let p = 1 + p % (body.len() - 1);
                    for (k, b) in g.iter().enumerate() {
                        body.insert(p + k, *b);
                    }
                    true
                }
                Damage::Flip(p, m) => {
                    let p = p % body.len();
                    body[p] ^= m;
                    true
                }
                Damage::Truncate(p) => {
                    // Keep at least one byte: an empty frame is indistinguishable from an
                    // idle delimiter and rightly not reported.
                    body.truncate(1 + p % (body.len() - 1));
                    true
                }
            };
            stream.extend_from_slice(&body);
            stream.push(0);
            expect.push(if damaged || !clean_start { None } else { Some(msg.clone()) });
        }

        let mut dec = FrameDecoder::<DongleToHost>::new();
        let got = chunked_feed(&mut dec, &stream, &chunks);

        // Every intact frame comes out, in order; between two intact frames there is at
        // least one error per damaged frame.
        let mut gi = 0;
        let mut pending_damaged = 0;
        for e in &expect {
            match e {
                None => pending_damaged += 1,
                Some(m) => {
                    let mut errors = 0;
                    loop {
                        prop_assert!(gi < got.len(), "intact frame {:?} not recovered", m);
                        let r = &got[gi];
                        gi += 1;
                        match r {
                            Ok(x) => {
                                prop_assert_eq!(x, m);
                                break;
                            }
                            Err(_) => errors += 1,
                        }
                    }
                    prop_assert!(errors >= pending_damaged,
                        "{} damaged frames but {} errors", pending_damaged, errors);
                    pending_damaged = 0;
                }
            }
        }
        let tail_errors = got[gi..].iter().filter(|r| r.is_err()).count();
        prop_assert_eq!(got[gi..].len(), tail_errors, "no phantom messages at the end");
        prop_assert!(tail_errors >= pending_damaged);

        let st = dec.stats();
        prop_assert_eq!(st.frames as usize, got.iter().filter(|r| r.is_ok()).count());
        prop_assert_eq!(st.dropped() as usize, got.iter().filter(|r| r.is_err()).count());
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in vec(any::<u8>(), 0..2000)) {
        let mut dec = FrameDecoder::<DongleToHost>::new();
        let mut n = 0u32;
        dec.feed_slice(&bytes, |_| n += 1);
        let st = dec.stats();
        prop_assert_eq!(st.frames + st.dropped(), n);
    }
}

#[test]
fn too_long_is_reported_and_next_frame_recovered() {
    let mut stream = vec![0x55u8; MAX_FRAME * 3];
    stream.push(0);
    let msg = DongleToHost::Pong { nonce: 0xdead_beef };
    let mut buf = [0u8; MAX_FRAME];
    let n = frame::encode(&msg, &mut buf).unwrap();
    stream.extend_from_slice(&buf[..n]);
    let mut dec = FrameDecoder::<DongleToHost>::new();
    let mut got = Vec::new();
    dec.feed_slice(&stream, |r| got.push(r));
    assert_eq!(got, vec![Err(FrameError::TooLong), Ok(msg)]);
    assert_eq!(dec.stats().too_long, 1);
    assert_eq!(dec.stats().frames, 1);
}

#[test]
fn each_error_kind_is_counted() {
    let msg = DongleToHost::Pong { nonce: 1 };
    let mut buf = [0u8; MAX_FRAME];
    let n = frame::encode(&msg, &mut buf).unwrap();

    // Bad CRC: a valid COBS frame whose CRC is off by one.
    let body = [5u8, 1];
    let crc = frame::CRC32C.checksum(&body).wrapping_add(1).to_le_bytes();
    let raw = [body[0], body[1], crc[0], crc[1], crc[2], crc[3]];
    let mut bad_crc = vec![0u8; 16];
    let bn = cobs::encode(&raw, &mut bad_crc);
    bad_crc.truncate(bn);
    bad_crc.push(0);
    // Invalid COBS: a code byte pointing past the end of the frame.
    let cobs = [0x09u8, 0x01, 0x02, 0x00];
    // Too short: valid COBS of 2 bytes.
    let short = [0x03u8, 0x01, 0x02, 0x00];
    // Decode: correct CRC over a body that is not a DongleToHost (variant 200).
    let mut decode = [0u8; MAX_FRAME];
    let dn = frame::encode_raw(&[200, 1, 2], &mut decode).unwrap();

    let mut dec = FrameDecoder::<DongleToHost>::new();
    let mut got = Vec::new();
    for chunk in [
        &bad_crc[..],
        &cobs[..],
        &short[..],
        &decode[..dn],
        &buf[..n],
    ] {
        dec.feed_slice(chunk, |r| got.push(r));
    }
    assert_eq!(
        got,
        vec![
            Err(FrameError::BadCrc),
            Err(FrameError::Cobs),
            Err(FrameError::TooShort),
            Err(FrameError::Decode),
            Ok(msg)
        ]
    );
    let st = dec.stats();
    assert_eq!(
        (st.bad_crc, st.cobs, st.too_short, st.decode, st.frames),
        (1, 1, 1, 1, 1)
    );
}

#[test]
fn largest_messages_fit_max_frame() {
    use mochi_proto::serial::*;
    let payload = Payload::from_slice(&[0u8; 250]).unwrap();
    let big = [
        DongleToHost::Received {
            src: mochi_proto::Mac([0xff; 6]),
            rssi: -128,
            payload: payload.clone(),
        },
        DongleToHost::Log {
            level: LogLevel::Trace,
            text: log_text(&"é".repeat(100)),
        },
    ];
    for m in &big {
        let mut buf = [0u8; MAX_FRAME];
        assert!(frame::encode(m, &mut buf).is_ok(), "{m:?}");
    }
    let send = HostToDongle::Send(SendRequest {
        dst: Dest::Unicast(mochi_proto::Mac([0xff; 6])),
        priority: Priority::Bulk,
        seq: u16::MAX,
        payload,
    });
    let mut buf = [0u8; MAX_FRAME];
    assert!(frame::encode(&send, &mut buf).is_ok());
    // A too-small buffer is an error, not a panic.
    let mut small = [0u8; 10];
    assert_eq!(
        frame::encode(&send, &mut small),
        Err(frame::EncodeError::BufferTooSmall)
    );
}
