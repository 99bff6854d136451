//! The reply parser: telemetry with 0x0A/0x0D inside, stray text lines, timeouts.

use mochi_legacy::codec::{Frame, LegacyTelemetry};
use mochi_legacy::parser::{ParserInput, Reply, ReplyParser, TextLine};
use mochi_proto::ids::Mac;
use proptest::prelude::*;

/// Floats whose bytes contain LF and CR, including a CRLF pair inside the 24 bytes.
fn nasty() -> LegacyTelemetry {
    LegacyTelemetry {
        height: f32::from_bits(0x3f0a_0d0a),
        yaw: f32::from_bits(0x0a0d_0a3f),
        nicla_x: f32::from_bits(0x430a_0000),
        nicla_y: f32::from_bits(0x4248_0d0a),
        nicla_w: 0.0,
        battery: f32::from_bits(0x0a0d_7a40), // ends the 24 bytes with "\r\n"? no: LE 40 7a 0d 0a
    }
}

fn reply(t: &LegacyTelemetry) -> Vec<u8> {
    [&t.to_bytes()[..], b"\r\n"].concat()
}

fn sent_i(p: &mut ReplyParser, now: u64) {
    assert!(
        p.handle(ParserInput::Sent(&Frame::TelemetryRequest), now)
            .is_empty()
    );
}

fn samples(r: &[Reply]) -> Vec<LegacyTelemetry> {
    r.iter()
        .filter_map(|r| match r {
            Reply::Telemetry(t, _) => Some(*t),
            _ => None,
        })
        .collect()
}

#[test]
fn telemetry_with_newline_bytes_inside_is_read_whole() {
    let t = nasty();
    let bytes = reply(&t);
    assert!(bytes[..24].contains(&b'\n') && bytes[..24].contains(&b'\r'));
    assert_eq!(&bytes[22..24], b"\r\n"); // a CRLF inside the floats, right before the real one
    // In one piece.
    let mut p = ReplyParser::new(250);
    sent_i(&mut p, 0);
    let r = p.handle(ParserInput::Bytes(&bytes), 1);
    assert_eq!(samples(&r), vec![t]);
    assert_eq!(r.len(), 1);
    // Byte by byte.
    let mut p = ReplyParser::new(250);
    sent_i(&mut p, 0);
    let mut all = Vec::new();
    for b in &bytes {
        all.extend(p.handle(ParserInput::Bytes(std::slice::from_ref(b)), 1));
    }
    assert_eq!(all.len(), 1);
    assert_eq!(samples(&all), vec![t]);
    assert_eq!(p.pending(), 0);
}

#[test]
fn a_stray_text_line_before_the_sample_is_reported_and_the_sample_kept() {
    let t = nasty();
    for stray in [
        &b"Sent Controls!\r\n"[..],
        b"E (1234) wifi: oops\r\n",
        b"x\n",
    ] {
        let mut p = ReplyParser::new(250);
        sent_i(&mut p, 0);
        let r = p.handle(ParserInput::Bytes(&[stray, &reply(&t)[..]].concat()), 1);
        assert_eq!(r.len(), 2, "{r:?}");
        assert!(matches!(r[0], Reply::Line(_)));
        assert_eq!(samples(&r), vec![t]);
    }
}

#[test]
fn a_known_line_then_no_data_is_not_mistaken_for_a_sample() {
    // 16 + 10 bytes: a CRLF sits exactly where a sample's would.
    let mut p = ReplyParser::new(250);
    sent_i(&mut p, 0);
    let r = p.handle(ParserInput::Bytes(b"Sent Controls!\r\nNo Data.\r\n"), 1);
    assert_eq!(r, vec![Reply::Line(TextLine::SentControls), Reply::NoData]);
    assert_eq!(p.pending(), 0);
}

#[test]
fn a_24_character_text_line_is_text_not_a_sample() {
    let mut p = ReplyParser::new(250);
    sent_i(&mut p, 0);
    let r = p.handle(ParserInput::Bytes(b"Added peer successfully.\r\n"), 1);
    assert_eq!(r, vec![Reply::Line(TextLine::AddedPeer)]);
    let r = p.handle(ParserInput::Bytes(b"abcdefghijklmnopqrstuvwx\r\n"), 2);
    assert_eq!(
        r,
        vec![Reply::Line(TextLine::Other(
            "abcdefghijklmnopqrstuvwx".into()
        ))]
    );
    assert_eq!(p.pending(), 1, "still waiting for the sample");
}

#[test]
fn no_reply_times_out_and_half_a_sample_is_dropped() {
    let t = nasty();
    let mut p = ReplyParser::new(250);
    sent_i(&mut p, 1000);
    assert!(
        p.handle(ParserInput::Bytes(&t.to_bytes()[..10]), 1001)
            .is_empty()
    );
    assert!(p.handle(ParserInput::Tick, 1249).is_empty());
    let r = p.handle(ParserInput::Tick, 1250);
    assert_eq!(r, vec![Reply::Timeout, Reply::Garbage(10)]);
    // The stream goes on cleanly.
    let r = p.handle(ParserInput::Bytes(b"Sent Controls!\r\n"), 1300);
    assert_eq!(r, vec![Reply::Line(TextLine::SentControls)]);
    sent_i(&mut p, 1400);
    assert_eq!(
        samples(&p.handle(ParserInput::Bytes(&reply(&t)), 1401)),
        vec![t]
    );
}

#[test]
fn the_boot_banner_gives_the_transceiver_mac() {
    let mut p = ReplyParser::new(250);
    let r = p.handle(
        ParserInput::Bytes(b"34:85:18:00:AB:CD\r\nDo not use this MAC.\r\n"),
        0,
    );
    assert_eq!(
        r,
        vec![
            Reply::Line(TextLine::Mac(Mac([0x34, 0x85, 0x18, 0x00, 0xab, 0xcd]))),
            Reply::Line(TextLine::DoNotUse(None)),
        ]
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    /// Any floats (raw bits, so every byte value), split anywhere, with stray known lines
    /// in between: every sample comes out exactly once, bit for bit, in order.
    #[test]
    fn no_sample_is_lost_or_misread(
        bits in proptest::collection::vec(proptest::array::uniform6(any::<u32>()), 1..8),
        strays in proptest::collection::vec(0u8..3, 8),
        cuts in proptest::collection::vec(1usize..40, 1..30),
    ) {
        let sent: Vec<[u8; 24]> = bits.iter().map(|b| {
            LegacyTelemetry::from_values(b.map(f32::from_bits)).to_bytes()
        }).collect();
        // Skip the 2^-100-probability inputs that are all printable (they are text by design).
        prop_assume!(sent.iter().all(|s| !s.iter().all(|b| (0x20..0x7f).contains(b))));
        let mut p = ReplyParser::new(250);
        let mut got = Vec::new();
        let mut now = 0;
        for (k, s) in sent.iter().enumerate() {
            sent_i(&mut p, now);
            let mut stream = Vec::new();
            match strays[k % strays.len()] {
                1 => stream.extend_from_slice(b"Sent Controls!\r\n"),
                2 => stream.extend_from_slice(b"E (12) wifi\r\n"),
                _ => {}
            }
            stream.extend_from_slice(s);
            stream.extend_from_slice(b"\r\n");
            let mut i = 0;
            let mut c = 0;
            while i < stream.len() {
                let n = cuts[c % cuts.len()].min(stream.len() - i);
                c += 1;
                for r in p.handle(ParserInput::Bytes(&stream[i..i + n]), now) {
                    if let Reply::Telemetry(_, raw) = r { got.push(raw); }
                    else { prop_assert!(matches!(r, Reply::Line(_)), "{:?}", r); }
                }
                i += n;
            }
            now += 10;
        }
        // A sample held back by the stray-line check is released at its timeout.
        for r in p.handle(ParserInput::Tick, now + 1000) {
            if let Reply::Telemetry(_, raw) = r { got.push(raw); }
            else { prop_assert!(false, "{:?}", r); }
        }
        prop_assert_eq!(got, sent);
    }
}
