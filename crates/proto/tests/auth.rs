//! Sealing and opening: size limits, rejection of forged / wrong-key / truncated /
//! replayed frames with distinct errors, and the reboot / restart epoch rules.

#![allow(clippy::unwrap_used)] // tests may unwrap

use mochi_proto::auth::*;
use mochi_proto::detection::{Detection, DetectionKind};
use mochi_proto::ids::{BROADCAST_ID, STATION_ID};
use mochi_proto::radio::*;
use mochi_proto::version::{PROTO_MAJOR, VersionError};

fn key() -> Key {
    let mut k = [0u8; 32];
    for (i, b) in k.iter_mut().enumerate() {
        *b = i as u8;
    }
    Key::new(k)
}

fn other_key() -> Key {
    Key::new([0xa5; 32])
}

fn sealed(h: &Header, body: &Body) -> Vec<u8> {
    let mut out = [0u8; MAX_RADIO_FRAME];
    let n = seal(&key(), h, body, &mut out).unwrap();
    out[..n].to_vec()
}

fn big_det() -> Detection {
    Detection {
        kind: DetectionKind::GoalOrange,
        cx: f32::MAX,
        cy: f32::MIN,
        w: f32::MAX,
        h: f32::MAX,
        confidence: f32::MAX,
    }
}

fn full_string<const N: usize>() -> heapless::String<N> {
    // Multi-byte characters to hit the byte limit exactly where possible.
    let mut s = heapless::String::new();
    while s.push('é').is_ok() {}
    while s.push('x').is_ok() {}
    s
}

/// Each radio message filled with its largest values.
fn largest_bodies() -> Vec<Body> {
    let m = u32::MAX;
    let big_value = Value::I32(i32::MIN);
    vec![
        Body::Heartbeat(Heartbeat {
            mode: Mode::Land,
            state: FlightState::Service,
            battery_mv: u16::MAX,
            schema_hash: m,
            active_hash: m,
            stored_hash: m,
            rx: m,
            tx: m,
            drops: m,
            uptime_ms: m,
            faults: u8::MAX,
        }),
        Body::Telemetry(Telemetry {
            t_ms: m,
            height: f32::MAX,
            vz: f32::MAX,
            roll: f32::MAX,
            pitch: f32::MAX,
            yaw: f32::MAX,
            yaw_rate: f32::MAX,
            height_sp: f32::MAX,
            yaw_sp: f32::MAX,
            fx_sp: f32::MAX,
            motors: [f32::MAX; 2],
            servos: [f32::MAX; 2],
            balloon: big_det(),
            goal: big_det(),
            overruns: u16::MAX,
        }),
        Body::CameraGrid(CameraGrid {
            t_ms: m,
            rows: u8::MAX,
            cols: u8::MAX,
            bits: [0xff; GRID_BYTES],
            centre: Some((u8::MAX, u8::MAX)),
        }),
        Body::Control(Control {
            mode: Some(Mode::Land),
            manual: ManualInputs {
                height_sp: f32::MAX,
                yaw_sp: f32::MAX,
                fx: f32::MAX,
                aux: f32::MAX,
            },
            lease_ms: u16::MAX,
        }),
        Body::SetMode(Mode::Land),
        Body::Stop,
        Body::EStop(EStopAction::Release),
        Body::Land(LandScope::All),
        Body::Service(ServiceRequest::TestActuator {
            index: u8::MAX,
            level: f32::MAX,
            ms: u16::MAX,
        }),
        Body::ServiceResult(ServiceResult {
            request: ServiceRequest::TestActuator {
                index: u8::MAX,
                level: f32::MAX,
                ms: u16::MAX,
            },
            status: ServiceStatus::Failed,
        }),
        Body::ParamGet {
            id: u16::MAX,
            bank: Bank::Stored,
        },
        Body::ParamSet {
            id: u16::MAX,
            value: big_value,
        },
        Body::ParamValue {
            id: u16::MAX,
            bank: Bank::Stored,
            value: big_value,
            result: ParamResult::Busy,
        },
        Body::ParamCommit,
        Body::ParamRevert,
        Body::ParamCommitResult {
            result: ParamResult::Busy,
            stored_hash: m,
        },
        Body::ParamTable { page: u8::MAX },
        Body::ParamEntry(ParamEntry {
            index: u16::MAX,
            count: u16::MAX,
            id: u16::MAX,
            name: full_string(),
            ty: ValueType::F32,
            default: big_value,
            min: big_value,
            max: big_value,
            unit: full_string(),
            flags: u8::MAX,
        }),
        Body::ParamSetBatch(ParamSetBatch {
            txn: u16::MAX,
            first: u16::MAX,
            entries: core::iter::repeat_n(
                ParamPair {
                    id: u16::MAX,
                    value: big_value,
                },
                MAX_PARAM_BATCH,
            )
            .collect(),
            commit: Some(m),
        }),
        Body::ParamBatchResult(ParamBatchResult {
            txn: u16::MAX,
            first: u16::MAX,
            count: u8::MAX,
            result: ParamResult::Busy,
            failed: Some(u16::MAX),
            active_hash: m,
            previous: core::iter::repeat_n(big_value, MAX_PARAM_BATCH).collect(),
            commit: Some(ParamResult::FlashError),
        }),
        Body::ParamRead(ParamRead {
            bank: Bank::Stored,
            first: u16::MAX,
            count: u8::MAX,
        }),
        Body::ParamValues(ParamValues {
            bank: Bank::Stored,
            first: u16::MAX,
            table_len: u16::MAX,
            hash: m,
            values: core::iter::repeat_n(big_value, MAX_PARAM_VALUES).collect(),
        }),
        Body::TelemetryRate { hz: u8::MAX },
        Body::Ack,
        Body::StationHello {
            dongle: mochi_proto::ids::Mac([0xff; 6]),
        },
    ]
}

fn max_header() -> Header {
    let mut h = Header::new(u16::MAX, 254, BROADCAST_ID, u32::MAX, u32::MAX);
    h.seq = u16::MAX;
    h.ack = u16::MAX;
    h.ack_bits = u32::MAX;
    h
}

#[test]
fn every_message_at_its_largest_fits_250_bytes() {
    let bodies = largest_bodies();
    // Every kind is covered.
    for k in Kind::ALL {
        assert!(bodies.iter().any(|b| b.kind() == k), "{k:?} not covered");
    }
    for b in &bodies {
        let mut out = [0u8; 1024];
        let n = seal(&key(), &max_header(), b, &mut out).unwrap();
        assert!(n <= MAX_RADIO_FRAME, "{:?} sealed to {n} bytes", b.kind());
        let (_, back) = open(&key(), &out[..n]).unwrap();
        assert_eq!(&back, b);
    }
}

/// The "max body" column of the kinds table in docs/protocol.md is what the code produces
/// for the largest values.
#[test]
fn docs_max_body_sizes_are_true() {
    let doc = include_str!("../../../docs/protocol.md");
    for b in largest_bodies() {
        let mut out = [0u8; 1024];
        let n = b.encode(&mut out).unwrap();
        let code = format!("| `0x{:02x}` |", b.kind() as u8);
        let row = doc
            .lines()
            .find(|l| l.starts_with(&code))
            .unwrap_or_else(|| panic!("no docs row for {:?}", b.kind()));
        let documented: usize = row
            .trim_end_matches('|')
            .rsplit('|')
            .next()
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert_eq!(
            documented,
            n,
            "{:?}: docs say {documented}, code {n}",
            b.kind()
        );
    }
}

#[test]
fn seal_refuses_a_too_small_buffer() {
    let b = &largest_bodies()[1];
    let mut out = [0u8; 40];
    assert_eq!(
        seal(&key(), &max_header(), b, &mut out),
        Err(SealError::TooLong)
    );
}

#[test]
fn rejections_are_distinct() {
    let h = Header::new(1, STATION_ID, 7, 3, 10);
    let frame = sealed(&h, &Body::EStop(EStopAction::Latch));

    // Intact: accepted.
    let mut w = ReplayWindow::new();
    assert!(open_checked(&key(), &frame, &mut w).is_ok());

    // Replayed.
    assert_eq!(
        open_checked(&key(), &frame, &mut w),
        Err(OpenError::Replayed(ReplayError::Duplicate))
    );

    // Forged: one body/header bit changed, tag kept.
    for i in [1usize, 5, 12, frame.len() - 9] {
        let mut f = frame.clone();
        f[i] ^= 0x01;
        assert_eq!(open(&key(), &f), Err(OpenError::BadTag), "byte {i}");
    }
    // Forged tag.
    let mut f = frame.clone();
    let last = f.len() - 1;
    f[last] ^= 0x80;
    assert_eq!(open(&key(), &f), Err(OpenError::BadTag));

    // Wrong key.
    assert_eq!(open(&other_key(), &frame), Err(OpenError::BadTag));

    // Truncated: any prefix shorter than header + tag, and the empty frame.
    for n in [0usize, 1, 10, HEADER_LEN, HEADER_LEN + TAG_LEN - 1] {
        assert_eq!(
            open(&key(), &frame[..n]),
            Err(OpenError::Truncated),
            "len {n}"
        );
    }
    // A longer prefix loses tag bytes: the tag no longer matches.
    assert_eq!(
        open(&key(), &frame[..frame.len() - 1]),
        Err(OpenError::BadTag)
    );

    // Other major version: refused before anything else is read.
    let mut f = frame.clone();
    f[0] = (PROTO_MAJOR + 1) << 4;
    assert_eq!(
        open(&key(), &f),
        Err(OpenError::Version(VersionError::VersionNotSupported {
            found: PROTO_MAJOR + 1,
            supported: PROTO_MAJOR
        }))
    );

    // Too long.
    let mut f = frame.clone();
    f.resize(MAX_RADIO_FRAME + 1, 0);
    assert_eq!(open(&key(), &f), Err(OpenError::TooLong));
}

/// Seal arbitrary body bytes under an arbitrary kind (what a newer minor version, or a
/// buggy sender holding the key, would produce).
fn seal_raw(h: &Header, kind: u8, body: &[u8]) -> Vec<u8> {
    let mut hh = *h;
    hh.kind = kind;
    let mut f = hh.to_bytes().to_vec();
    f.extend_from_slice(body);
    let tag = key().tag(&f);
    f.extend_from_slice(&tag);
    f
}

#[test]
fn unknown_kind_is_authentic_skipped_and_still_advances_the_window() {
    let mut w = ReplayWindow::new();
    let h = Header::new(1, 7, STATION_ID, 2, 5);
    let f = seal_raw(&h, 0x7e, &[1, 2, 3]);
    assert_eq!(
        open_checked(&key(), &f, &mut w),
        Err(OpenError::UnknownKind(0x7e))
    );
    // Replaying it is a replay, not another unknown kind.
    assert_eq!(
        open_checked(&key(), &f, &mut w),
        Err(OpenError::Replayed(ReplayError::Duplicate))
    );
    // A minor version with a higher minor number is still read.
    let mut h2 = Header::new(1, 7, STATION_ID, 2, 6);
    h2.proto = (PROTO_MAJOR << 4) | 0x0f;
    let f2 = sealed(&h2, &Body::Ack);
    assert!(open_checked(&key(), &f2, &mut w).is_ok());
}

#[test]
fn authentic_garbage_body_is_a_decode_error() {
    let h = Header::new(1, 7, STATION_ID, 2, 5);
    // Heartbeat with a mode variant out of range.
    let f = seal_raw(&h, Kind::Heartbeat as u8, &[0x55]);
    assert_eq!(open(&key(), &f), Err(OpenError::Decode));
    // Empty body for a kind that needs one.
    let f = seal_raw(&h, Kind::Telemetry as u8, &[]);
    assert_eq!(open(&key(), &f), Err(OpenError::Decode));
}

#[test]
fn key_debug_does_not_leak() {
    let s = format!("{:?}", key());
    assert!(
        !s.contains("1f") && !s.contains("31") && s.contains("redacted"),
        "{s}"
    );
    let p = mochi_proto::usb::Provision {
        swarm_key: [0x42; 32],
        swarm: 1,
        blimp_id: 3,
        name: heapless::String::try_from("mochi-3").unwrap(),
    };
    let s = format!("{p:?}");
    assert!(
        !s.contains("66") && !s.contains("42") && s.contains("redacted"),
        "{s}"
    );
}

#[test]
fn tag_matches_hmac_sha256_truncated() {
    // RFC 4231 test case 2 style check of the construction, key "Jefe" padded by us to
    // 32 bytes with zeros: HMAC pads short keys with zeros, so the result equals HMAC with
    // the unpadded key. Expected value from RFC 4231 test case 2.
    let mut k = [0u8; 32];
    k[..4].copy_from_slice(b"Jefe");
    let tag = Key::new(k).tag(b"what do ya want for nothing?");
    assert_eq!(hex::encode(tag), "5bdcc146bf60754e");
}

// ---- replay windows ----

#[test]
fn window_accepts_reordered_rejects_duplicates_and_stale() {
    let mut w = ReplayWindow::new();
    assert_eq!(w.accept(1, 100), Ok(()));
    assert_eq!(w.accept(1, 98), Ok(()), "reordered within the window");
    assert_eq!(w.accept(1, 98), Err(ReplayError::Duplicate));
    assert_eq!(w.accept(1, 100), Err(ReplayError::Duplicate));
    assert_eq!(w.accept(1, 101), Ok(()));
    assert_eq!(w.accept(1, 101 - 64), Err(ReplayError::TooOld));
    assert_eq!(
        w.accept(1, 101 - 63),
        Ok(()),
        "oldest slot still in the window"
    );
    assert_eq!(w.accept(1, 500), Ok(()), "a big jump clears the bitmap");
    assert_eq!(w.accept(1, 499), Ok(()));
    assert_eq!(w.accept(1, 101), Err(ReplayError::TooOld));
    assert_eq!(w.accept(0, 1000), Err(ReplayError::OldEpoch));
    assert_eq!(w.newest(), Some((1, 500)));
}

/// A station and one blimp, each with persisted epochs, exchanging sealed frames.
struct Station {
    epoch_file: u32,
    tx: TxCounter,
    /// Persisted floor of the blimp's epoch.
    blimp_floor: u32,
    rx: ReplayWindow,
}

struct Blimp {
    flash_epoch: u32,
    flash_station_floor: u32,
    tx: TxCounter,
    rx_unicast: ReplayWindow,
}

impl Station {
    fn start(epoch_file: &mut u32, blimp_floor: u32) -> Station {
        *epoch_file += 1; // persisted before the first frame
        Station {
            epoch_file: *epoch_file,
            tx: TxCounter::new(*epoch_file),
            blimp_floor,
            rx: ReplayWindow::with_floor(blimp_floor),
        }
    }
    fn send(&mut self, body: &Body) -> Vec<u8> {
        let (e, c) = self.tx.take().unwrap();
        sealed(&Header::new(1, STATION_ID, 7, e, c), body)
    }
    fn recv(&mut self, f: &[u8]) -> Result<Body, OpenError> {
        let r = open_checked(&key(), f, &mut self.rx).map(|(_, b)| b);
        self.blimp_floor = self.rx.floor_epoch();
        r
    }
}

impl Blimp {
    fn boot(flash_epoch: &mut u32, station_floor: u32) -> Blimp {
        *flash_epoch += 1; // bumped and stored at every boot
        Blimp {
            flash_epoch: *flash_epoch,
            flash_station_floor: station_floor,
            tx: TxCounter::new(*flash_epoch),
            rx_unicast: ReplayWindow::with_floor(station_floor),
        }
    }
    fn send(&mut self, body: &Body) -> Vec<u8> {
        let (e, c) = self.tx.take().unwrap();
        sealed(&Header::new(1, 7, STATION_ID, e, c), body)
    }
    fn recv(&mut self, f: &[u8]) -> Result<Body, OpenError> {
        let r = open_checked(&key(), f, &mut self.rx_unicast).map(|(_, b)| b);
        self.flash_station_floor = self.rx_unicast.floor_epoch();
        r
    }
}

#[test]
fn after_a_blimp_reboot_estop_is_accepted_and_old_frames_are_not() {
    let mut station_file = 0;
    let mut blimp_flash = 0;
    let mut st = Station::start(&mut station_file, 0);
    let mut bl = Blimp::boot(&mut blimp_flash, 0);

    // Normal traffic both ways; an attacker records everything.
    let mut recorded = Vec::new();
    for i in 0..20 {
        let f = st.send(&Body::TelemetryRate { hz: i });
        assert!(bl.recv(&f).is_ok());
        recorded.push(f);
        let hb = bl.send(&Body::Ack);
        assert!(st.recv(&hb).is_ok());
    }
    let old_blimp_frame = bl.send(&Body::Ack);
    assert!(st.recv(&old_blimp_frame).is_ok());

    // Blimp reboots: RAM lost, flash keeps its epoch and the station's floor.
    let floor = bl.flash_station_floor;
    let _ = bl.flash_epoch;
    let mut bl = Blimp::boot(&mut blimp_flash, floor);

    // The station's E-stop (same station epoch, next counter) is accepted.
    let estop = st.send(&Body::EStop(EStopAction::Latch));
    assert_eq!(bl.recv(&estop), Ok(Body::EStop(EStopAction::Latch)));

    // Every recorded frame of the station is refused after that.
    for f in &recorded {
        assert!(
            matches!(bl.recv(f), Err(OpenError::Replayed(_))),
            "replay accepted after blimp reboot"
        );
    }

    // The station accepts the rebooted blimp's frames (higher epoch) ...
    let hb = bl.send(&Body::Ack);
    assert!(st.recv(&hb).is_ok());
    // ... and refuses a replayed frame of the blimp's previous life.
    assert_eq!(
        st.recv(&old_blimp_frame),
        Err(OpenError::Replayed(ReplayError::OldEpoch))
    );

    // Seeing the blimp's new epoch, the station starts a new epoch of its own: from then
    // on every frame of its old epoch is refused outright.
    station_file += 1;
    assert!(st.tx.bump_epoch(station_file));
    let f = st.send(&Body::Ack);
    assert!(bl.recv(&f).is_ok());
    assert_eq!(
        bl.recv(&recorded[19]),
        Err(OpenError::Replayed(ReplayError::OldEpoch))
    );
}

#[test]
fn after_a_station_restart_the_blimp_accepts_it_and_refuses_old_frames() {
    let mut station_file = 0;
    let mut blimp_flash = 0;
    let mut st = Station::start(&mut station_file, 0);
    let mut bl = Blimp::boot(&mut blimp_flash, 0);
    let mut recorded = Vec::new();
    for _ in 0..100 {
        let f = st.send(&Body::Stop);
        assert!(bl.recv(&f).is_ok());
        recorded.push(f);
    }
    // Station restarts: new process, epoch file bumped; keeps the blimp floor it persisted.
    let blimp_floor = st.blimp_floor;
    let _ = st.epoch_file;
    let mut st = Station::start(&mut station_file, blimp_floor);
    let estop = st.send(&Body::EStop(EStopAction::Latch));
    assert_eq!(bl.recv(&estop), Ok(Body::EStop(EStopAction::Latch)));
    for f in &recorded {
        assert_eq!(
            bl.recv(f),
            Err(OpenError::Replayed(ReplayError::OldEpoch)),
            "old station frame accepted after station restart"
        );
    }
    // And the blimp's frames still reach the restarted station.
    let hb = bl.send(&Body::Ack);
    assert!(st.recv(&hb).is_ok());
    assert_eq!(
        st.recv(&hb),
        Err(OpenError::Replayed(ReplayError::Duplicate))
    );
}

#[test]
fn both_reboot_then_estop_still_accepted() {
    let mut station_file = 7;
    let mut blimp_flash = 3;
    let mut st = Station::start(&mut station_file, 0);
    let mut bl = Blimp::boot(&mut blimp_flash, 0);
    let old = st.send(&Body::Stop);
    assert!(bl.recv(&old).is_ok());
    let floor = bl.flash_station_floor;
    let mut bl = Blimp::boot(&mut blimp_flash, floor);
    let mut st = Station::start(&mut station_file, 0);
    let estop = st.send(&Body::EStop(EStopAction::Latch));
    assert!(bl.recv(&estop).is_ok());
    assert!(matches!(bl.recv(&old), Err(OpenError::Replayed(_))));
}

#[test]
fn counter_exhaustion_is_an_error_and_epochs_never_go_back() {
    let mut c = TxCounter::new(5);
    assert!(!c.bump_epoch(5));
    assert!(!c.bump_epoch(4));
    assert_eq!(c.take(), Ok((5, 0)));
    assert!(c.bump_epoch(6));
    assert_eq!(c.take(), Ok((6, 0)));
    assert_eq!(c.take(), Ok((6, 1)));
    let mut c = TxCounter::resume(6, u32::MAX - 1);
    assert_eq!(c.take(), Ok((6, u32::MAX - 1)));
    assert_eq!(c.take(), Err(SealError::CounterExhausted));
    assert!(c.bump_epoch(7));
    assert_eq!(c.take(), Ok((7, 0)));
}

// ---- the pre-keyed HMAC state ----

#[test]
fn prekeyed_state_gives_the_same_tags_and_frames_as_the_key() {
    let k = key();
    let ak = k.keyed();
    // RFC 4231 test case 2 again, through the pre-keyed state, used twice: the keyed
    // state must not carry the first message into the second tag.
    let mut jefe = [0u8; 32];
    jefe[..4].copy_from_slice(b"Jefe");
    let jk = AuthKey::new(&Key::new(jefe));
    for _ in 0..2 {
        assert_eq!(
            hex::encode(jk.tag(b"what do ya want for nothing?")),
            "5bdcc146bf60754e"
        );
    }
    for (i, b) in largest_bodies().iter().enumerate() {
        let h = Header::new(1, 7, STATION_ID, 3, i as u32);
        let mut a = [0u8; MAX_RADIO_FRAME];
        let mut z = [0u8; MAX_RADIO_FRAME];
        let n = seal(&k, &h, b, &mut a).unwrap();
        let m = seal_with(&ak, &h, b, &mut z).unwrap();
        assert_eq!(a[..n], z[..m], "{:?}", b.kind());
        assert_eq!(open_with(&ak, &a[..n]).unwrap(), open(&k, &a[..n]).unwrap());
        assert!(ak.verify(&a[..n - TAG_LEN], &a[n - TAG_LEN..n]));
    }
    // A different key's state refuses the frame; the replay window still applies.
    let h = Header::new(1, 7, STATION_ID, 3, 99);
    let f = sealed(&h, &Body::Stop);
    assert_eq!(open_with(&other_key().keyed(), &f), Err(OpenError::BadTag));
    let mut w = ReplayWindow::new();
    assert!(open_checked_with(&ak, &f, &mut w).is_ok());
    assert_eq!(
        open_checked_with(&ak, &f, &mut w),
        Err(OpenError::Replayed(ReplayError::Duplicate))
    );
    let mut f2 = f.clone();
    f2[3] ^= 1;
    assert_eq!(authenticate_with(&ak, &f2), Err(OpenError::BadTag));
    // Debug never shows the key.
    let s = format!("{ak:?}");
    assert!(s.contains("redacted") && !s.contains("1f"), "{s}");
}

#[test]
fn a_window_resumed_from_its_floor_refuses_what_came_before_it() {
    let mut w = ReplayWindow::new();
    for c in 0..10 {
        w.accept(5, c).unwrap();
    }
    let (epoch, next) = w.floor();
    assert_eq!((epoch, next), (5, 10));
    let mut r = ReplayWindow::resume_at(epoch, next);
    // Everything accepted before the restart is refused, older epochs too.
    for c in 0..10 {
        assert_eq!(r.accept(5, c), Err(ReplayError::TooOld), "counter {c}");
    }
    assert_eq!(r.accept(4, 99), Err(ReplayError::OldEpoch));
    // The next fresh frame is accepted and closes the gap below it.
    r.accept(5, 12).unwrap();
    assert_eq!(r.accept(5, 11), Err(ReplayError::Duplicate));
    assert_eq!(r.floor(), (5, 13));
    // A newer epoch is accepted as usual.
    r.accept(6, 0).unwrap();
}
