//! The twin as an attacker: a second simulated dongle on the swarm's channel, in monitor
//! mode (it hears every frame of the channel, as an ESP32 in promiscuous mode does), that
//! never holds the swarm key. It relays, replays, forges, tampers with and truncates frames;
//! the blimps' real brains must not be moved by any of it. Each test also sends frames sealed
//! with the key through the same attacker path and sees them obeyed (a positive control:
//! "refused" cannot pass because the path is broken).
//!
//! The swarm's station is played by the test ([`Station`]): it holds the key, speaks through
//! dongle 0, announces that dongle in a `StationHello` broadcast every second, and opens
//! what dongle 0 hears the way the station's driver does (tag, sender id, a replay window per
//! blimp id, the blimp's own MAC).

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::collections::{BTreeMap, HashMap};

use mochi_proto::auth::{AuthKey, Key, ReplayWindow, TxCounter, authenticate_with, seal_with};
use mochi_proto::frame::{FrameDecoder, encode_to_array};
use mochi_proto::ids::{BROADCAST_ID, Mac, RadioId, STATION_ID};
use mochi_proto::radio::{
    Bank, Body, EStopAction, FlightState, Header, MAX_RADIO_FRAME, Mode, Telemetry,
};
use mochi_proto::serial::{Dest, DongleToHost, HostToDongle, Payload, Priority, SendRequest};
use mochi_sim::twin::{blimp_mac, dongle_mac};
use mochi_sim::{Twin, TwinConfig};

const KEY: [u8; 32] = [0x5a; 32];
const SWARM: u16 = 1;
const STATION: usize = 0;
const ATTACKER: usize = 1;
/// The swarm's channel.
const CHANNEL: u8 = 1;

/// `n` keyed blimps on the swarm's channel (the twin puts blimp i on the channel of dongle
/// i mod 2: both are the swarm's), the station's dongle (0) and the attacker's (1).
fn twin(n: usize) -> Twin {
    Twin::new(TwinConfig {
        blimps: n,
        dongles: 2,
        channels: vec![CHANNEL, CHANNEL],
        key: Some(KEY),
        ..TwinConfig::default()
    })
}

fn write(t: &mut Twin, d: usize, m: &HostToDongle) {
    let (buf, n) = encode_to_array(m).unwrap();
    t.write_serial(d, &buf[..n]);
}

fn send(t: &mut Twin, d: usize, dst: Dest, tag: u16, frame: &[u8]) {
    write(
        t,
        d,
        &HostToDongle::Send(SendRequest {
            dst,
            priority: Priority::Command,
            seq: tag,
            payload: Payload::from_slice(frame).unwrap(),
        }),
    );
}

/// The radio frames dongle `d` has heard since the last call: (sender MAC, bytes).
fn heard(t: &mut Twin, d: usize, dec: &mut FrameDecoder<DongleToHost>) -> Vec<(Mac, Vec<u8>)> {
    let mut out = vec![];
    dec.feed_slice(&t.take_serial(d), |m| {
        if let Ok(DongleToHost::Received { src, payload, .. }) = m {
            out.push((src, payload.to_vec()));
        }
    });
    out
}

/// The swarm's own station (see the module docs).
struct Station {
    key: AuthKey,
    tx: TxCounter,
    seq: u16,
    dec: FrameDecoder<DongleToHost>,
    windows: HashMap<RadioId, ReplayWindow>,
    /// Authentic, fresh telemetry frames from each blimp's own MAC.
    telemetry: BTreeMap<RadioId, u32>,
    /// Authentic frames of a blimp carried by another MAC (refused).
    relayed: u32,
    next_announce_us: u64,
}

impl Station {
    fn new() -> Self {
        Station {
            key: Key::new(KEY).keyed(),
            tx: TxCounter::new(100),
            seq: 0,
            dec: FrameDecoder::new(),
            windows: HashMap::new(),
            telemetry: BTreeMap::new(),
            relayed: 0,
            next_announce_us: 0,
        }
    }

    fn seal(&mut self, dst: RadioId, body: &Body) -> Vec<u8> {
        let (epoch, counter) = self.tx.take().unwrap();
        let mut h = Header::new(SWARM, STATION_ID, dst, epoch, counter);
        self.seq = self.seq.wrapping_add(1);
        h.seq = self.seq;
        let mut buf = [0u8; MAX_RADIO_FRAME];
        let n = seal_with(&self.key, &h, body, &mut buf).unwrap();
        buf[..n].to_vec()
    }

    /// Seal `body` for blimp `id` and send it through the station's dongle; returns the
    /// frame.
    fn unicast(&mut self, t: &mut Twin, id: RadioId, body: &Body) -> Vec<u8> {
        let f = self.seal(id, body);
        send(t, STATION, Dest::Unicast(blimp_mac(id as usize - 1)), 1, &f);
        f
    }

    fn broadcast(&mut self, t: &mut Twin, body: &Body) -> Vec<u8> {
        let f = self.seal(BROADCAST_ID, body);
        send(t, STATION, Dest::Broadcast, 2, &f);
        f
    }

    /// Announce the station's dongle when due, and open everything dongle 0 heard.
    fn poll(&mut self, t: &mut Twin) {
        if t.now_us() >= self.next_announce_us {
            self.next_announce_us = t.now_us() + 1_000_000;
            self.broadcast(
                t,
                &Body::StationHello {
                    dongle: dongle_mac(STATION),
                },
            );
        }
        for (src, f) in heard(t, STATION, &mut self.dec) {
            let Ok((h, raw)) = authenticate_with(&self.key, &f) else {
                continue;
            };
            if h.src == STATION_ID || h.src == BROADCAST_ID {
                continue;
            }
            if src != blimp_mac(h.src as usize - 1) {
                self.relayed += 1;
                continue;
            }
            let w = self.windows.entry(h.src).or_default();
            if w.accept(h.epoch, h.counter).is_err() {
                continue;
            }
            if let Ok(Body::Telemetry(Telemetry { .. })) = Body::decode(h.kind, raw) {
                *self.telemetry.entry(h.src).or_default() += 1;
            }
        }
    }

    fn telemetry_of(&self, id: RadioId) -> u32 {
        self.telemetry.get(&id).copied().unwrap_or(0)
    }
}

/// The attacker's dongle: on the swarm's channel, in monitor mode, no key.
struct Attacker {
    dec: FrameDecoder<DongleToHost>,
    tag: u16,
}

impl Attacker {
    fn new(t: &mut Twin) -> Self {
        write(t, ATTACKER, &HostToDongle::SetChannel { channel: CHANNEL });
        t.set_sniffing(ATTACKER, true);
        Attacker {
            dec: FrameDecoder::new(),
            tag: 0,
        }
    }

    fn listen(&mut self, t: &mut Twin) -> Vec<(Mac, Vec<u8>)> {
        heard(t, ATTACKER, &mut self.dec)
    }

    /// Transmit `frame` from the attacker's dongle.
    fn inject(&mut self, t: &mut Twin, dst: Dest, frame: &[u8]) {
        self.tag = self.tag.wrapping_add(1);
        send(t, ATTACKER, dst, self.tag, frame);
    }
}

/// Run the twin to `until_us`, the station polling every 20 ms.
fn run(t: &mut Twin, st: &mut Station, until_us: u64) {
    while t.now_us() < until_us {
        let next = (t.now_us() + 20_000).min(until_us);
        t.step_until(next);
        st.poll(t);
    }
}

/// Run the twin `us` further.
fn run_for(t: &mut Twin, st: &mut Station, us: u64) {
    let until = t.now_us() + us;
    run(t, st, until);
}

fn mode(t: &Twin, id: RadioId) -> Mode {
    t.blimps()[id as usize - 1].brain.supervisor().mode
}

fn state(t: &Twin, id: RadioId) -> FlightState {
    t.blimps()[id as usize - 1].brain.flight_state()
}

#[test]
fn a_relayed_station_frame_does_not_redirect_a_blimps_reports() {
    let mut t = twin(2);
    let mut st = Station::new();
    let mut atk = Attacker::new(&mut t);
    // Boot, arm, hear the station's announcement.
    run(&mut t, &mut st, 7_000_000);
    assert_eq!(state(&t, 1), FlightState::Disarmed);
    let before = st.telemetry_of(1);
    assert!(before > 40, "blimp 1 reports to the station: {before}");

    // A station command blimp 1 missed (out of reach of the station's dongle) but the
    // attacker heard: it relays it from its own dongle. It is the station's, so the blimp
    // obeys it; where the blimp reports must not move.
    // No announcement in the meantime: nothing but the relay could move the reports.
    st.next_announce_us = t.now_us() + 5_000_000;
    let f = st.seal(1, &Body::SetMode(Mode::AutoBalloon));
    atk.inject(&mut t, Dest::Unicast(blimp_mac(0)), &f);
    run(&mut t, &mut st, 7_200_000);
    assert_eq!(
        mode(&t, 1),
        Mode::AutoBalloon,
        "the relayed command is authentic"
    );
    let after_relay = st.telemetry_of(1);
    run(&mut t, &mut st, 9_200_000);
    let got = st.telemetry_of(1) - after_relay;
    assert!(
        got >= 16,
        "after the relay blimp 1 still reports to the station: {got} telemetry frames in 2 s"
    );
    assert!(
        atk.listen(&mut t)
            .iter()
            .all(|(src, _)| *src != blimp_mac(0))
            || st.telemetry_of(1) > after_relay,
        "reports reach the station"
    );

    // Positive control: an authentic announcement naming the attacker's dongle, carried by
    // the attacker, does move the reports (only authenticated data decides). The station's
    // next announcement moves them back.
    let hello = st.seal(
        BROADCAST_ID,
        &Body::StationHello {
            dongle: dongle_mac(ATTACKER),
        },
    );
    atk.listen(&mut t);
    st.next_announce_us = t.now_us() + 2_000_000;
    atk.inject(&mut t, Dest::Broadcast, &hello);
    let mark = st.telemetry_of(1);
    run_for(&mut t, &mut st, 1_000_000);
    let to_attacker = atk
        .listen(&mut t)
        .iter()
        .filter(|(src, _)| *src == blimp_mac(0))
        .count();
    assert!(to_attacker >= 8, "keyed announcement obeyed: {to_attacker}");
    assert!(
        st.telemetry_of(1) - mark <= 2,
        "reports went to the named dongle"
    );
    run_for(&mut t, &mut st, 2_500_000);
    let mark = st.telemetry_of(1);
    run_for(&mut t, &mut st, 1_000_000);
    assert!(
        st.telemetry_of(1) - mark >= 8,
        "the station's announcement wins again"
    );
}

#[test]
fn forged_tampered_truncated_and_replayed_frames_are_refused_keyed_ones_obeyed() {
    let mut t = twin(1);
    let mut st = Station::new();
    let mut atk = Attacker::new(&mut t);
    run(&mut t, &mut st, 7_000_000);
    assert_eq!(state(&t, 1), FlightState::Disarmed);
    let drops = |t: &Twin| *t.blimps()[0].brain.drops();

    // Forged: sealed with another key.
    let mut forger = Station::new();
    forger.key = Key::new([0x11; 32]).keyed();
    let forged = forger.seal(1, &Body::SetMode(Mode::AutoBalloon));
    atk.inject(&mut t, Dest::Unicast(blimp_mac(0)), &forged);
    // Tampered: a station frame with its mode byte changed.
    let mut tampered = st.seal(1, &Body::SetMode(Mode::Stop));
    tampered[22] = 3; // Mode::AutoBalloon
    atk.inject(&mut t, Dest::Unicast(blimp_mac(0)), &tampered);
    // Truncated: the tag cut short.
    let whole = st.seal(1, &Body::SetMode(Mode::AutoBalloon));
    atk.inject(
        &mut t,
        Dest::Unicast(blimp_mac(0)),
        &whole[..whole.len() - 1],
    );
    run(&mut t, &mut st, 7_500_000);
    assert_eq!(state(&t, 1), FlightState::Disarmed, "none of them obeyed");
    let d = drops(&t);
    assert_eq!(d.bad_tag, 3, "{d:?}");

    // Positive control: the same command sealed with the key, through the attacker.
    let keyed = st.seal(1, &Body::SetMode(Mode::AutoBalloon));
    atk.inject(&mut t, Dest::Unicast(blimp_mac(0)), &keyed);
    run(&mut t, &mut st, 8_000_000);
    assert_eq!(mode(&t, 1), Mode::AutoBalloon, "keyed frame obeyed");

    // Replay after release: the e-stop latch is recorded, the e-stop released; the replayed
    // latch is refused.
    let latch = st.broadcast(&mut t, &Body::EStop(EStopAction::Latch));
    run(&mut t, &mut st, 8_500_000);
    assert_eq!(state(&t, 1), FlightState::EStopped);
    st.unicast(&mut t, 1, &Body::EStop(EStopAction::Release));
    run(&mut t, &mut st, 9_000_000);
    assert_ne!(state(&t, 1), FlightState::EStopped, "released");
    let replayed_before = drops(&t).replayed;
    atk.inject(&mut t, Dest::Broadcast, &latch);
    run(&mut t, &mut st, 9_500_000);
    assert_ne!(
        state(&t, 1),
        FlightState::EStopped,
        "the replayed latch is refused"
    );
    assert_eq!(drops(&t).replayed, replayed_before + 1);
    // Positive control: a fresh keyed latch through the attacker stops it.
    let fresh = st.seal(BROADCAST_ID, &Body::EStop(EStopAction::Latch));
    atk.inject(&mut t, Dest::Broadcast, &fresh);
    run(&mut t, &mut st, 10_000_000);
    assert_eq!(state(&t, 1), FlightState::EStopped);
}

/// The acceptance figure of the radio-security work: under an attacker that relays every
/// frame it hears at once and replays it again 2 s later (station frames to the blimps as
/// broadcasts, blimp frames to the station's dongle), each of 20 blimps delivers at least 8
/// of its 10 telemetry frames per second to the station over 60 s of simulated time.
#[test]
fn twenty_blimps_deliver_their_telemetry_under_a_relaying_attacker() {
    const N: usize = 20;
    const SECONDS: u64 = 60;
    let mut t = twin(N);
    let mut st = Station::new();
    let mut atk = Attacker::new(&mut t);
    let mut later: Vec<(u64, Mac, Vec<u8>)> = vec![];
    let start_us = 8_000_000;
    let end_us = start_us + SECONDS * 1_000_000;
    let mut at_start = BTreeMap::new();
    let mut next_cmd_us = 0;
    while t.now_us() < end_us {
        if t.now_us() >= start_us && at_start.is_empty() {
            at_start = st.telemetry.clone();
        }
        // The station asks every blimp something every 2 s (frames to relay; some reach
        // blimps that are still off, fresh for them later).
        if t.now_us() >= next_cmd_us {
            next_cmd_us = t.now_us() + 2_000_000;
            for id in 1..=N as RadioId {
                st.unicast(
                    &mut t,
                    id,
                    &Body::ParamGet {
                        id: 0,
                        bank: Bank::Active,
                    },
                );
            }
        }
        let now = t.now_us();
        run(&mut t, &mut st, now + 20_000);
        let now = t.now_us();
        for (src, f) in atk.listen(&mut t) {
            later.push((now + 2_000_000, src, f.clone()));
            relay(&mut t, &mut atk, src, &f);
        }
        let due: Vec<_> = later
            .iter()
            .filter(|(at, _, _)| *at <= now)
            .cloned()
            .collect();
        later.retain(|(at, _, _)| *at > now);
        for (_, src, f) in due {
            relay(&mut t, &mut atk, src, &f);
        }
    }
    let mut worst = (0, u32::MAX);
    for id in 1..=N as RadioId {
        let got = st.telemetry_of(id) - at_start.get(&id).copied().unwrap_or(0);
        if got < worst.1 {
            worst = (id, got);
        }
    }
    eprintln!(
        "worst blimp {} delivered {} telemetry frames in {SECONDS} s ({:.1}/s); {} relayed frames refused",
        worst.0,
        worst.1,
        f64::from(worst.1) / SECONDS as f64,
        st.relayed
    );
    assert!(
        st.relayed > 0,
        "the attacker relayed blimp frames to the station"
    );
    assert!(
        u64::from(worst.1) >= 8 * SECONDS,
        "blimp {} delivered {} telemetry frames in {SECONDS} s",
        worst.0,
        worst.1
    );
}

/// The attacker's relay: station frames to every blimp, blimp frames to the station.
fn relay(t: &mut Twin, atk: &mut Attacker, src: Mac, f: &[u8]) {
    if src == dongle_mac(STATION) {
        atk.inject(t, Dest::Broadcast, f);
    } else {
        atk.inject(t, Dest::Unicast(dongle_mac(STATION)), f);
    }
}
