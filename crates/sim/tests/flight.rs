//! Closed loop: a station (this test) tells the blimps to fly autonomously through the
//! simulated dongle; the real brain then flies the simulated airframe.

use mochi_proto::auth::{Key, open, seal};
use mochi_proto::frame::{FrameDecoder, encode_to_array};
use mochi_proto::ids::{BROADCAST_ID, STATION_ID};
use mochi_proto::radio::{Body, FlightState, Header, Mode, ServiceRequest};
use mochi_proto::serial::{Dest, DongleToHost, HostToDongle, Payload, Priority, SendRequest};
use mochi_sim::{Twin, TwinConfig};

const KEY: [u8; 32] = [3; 32];

fn set_mode(t: &mut Twin, mode: Mode, counter: u32) {
    send_mode(t, mode, counter, BROADCAST_ID, Dest::Broadcast);
}

fn send_mode(t: &mut Twin, mode: Mode, counter: u32, dst_id: u8, dst: Dest) {
    send_body(t, &Body::SetMode(mode), counter, dst_id, dst);
}

fn send_body(t: &mut Twin, body: &Body, counter: u32, dst_id: u8, dst: Dest) {
    let key = Key::new(KEY);
    let mut h = Header::new(1, STATION_ID, dst_id, 1, counter);
    h.seq = 1;
    let mut buf = [0u8; 250];
    let n = seal(&key, &h, body, &mut buf).expect("seal");
    let mut payload = Payload::new();
    payload.extend_from_slice(&buf[..n]).expect("fits");
    let req = HostToDongle::Send(SendRequest {
        dst,
        priority: Priority::Command,
        seq: counter as u16,
        payload,
    });
    let (f, len) = encode_to_array(&req).expect("frame");
    t.write_serial(0, &f[..len]);
}

#[test]
fn autonomous_blimps_climb_and_wander_and_report_true_heights() {
    let mut t = Twin::new(TwinConfig {
        blimps: 3,
        key: Some(KEY),
        seed: 11,
        ..TwinConfig::default()
    });
    // Boot (power-on within 1 s): barometer calibration (≈ 1.5 s: the ground level is the
    // height then) and arming.
    t.step_until(2_500_000);
    let ground: Vec<f64> = t.blimp_truth().iter().map(|b| b.pos.z).collect();
    t.step_until(7_000_000);
    let start: Vec<_> = t.blimp_truth();
    for k in 0..5 {
        set_mode(&mut t, Mode::AutoBalloon, 10 + k);
        t.step_until(7_000_000 + (k as u64 + 1) * 200_000);
    }
    t.take_serial(0);
    t.step_until(60_000_000);
    let end = t.blimp_truth();
    let mut dec = FrameDecoder::<DongleToHost>::new();
    let mut telem = vec![];
    dec.feed_slice(&t.take_serial(0), |m| {
        if let Ok(DongleToHost::Received { payload, .. }) = m
            && let Ok((h, Body::Telemetry(tm))) = open(&Key::new(KEY), &payload)
        {
            telem.push((h.src, tm));
        }
    });
    for (i, (a, b)) in start.iter().zip(&end).enumerate() {
        let moved = ((b.pos - a.pos).xy()).norm();
        eprintln!(
            "blimp {i}: start {:?} end {:?} moved {moved:.2} state {:?}",
            a.pos,
            b.pos,
            t.blimps()[i].brain.flight_state()
        );
        assert!(moved > 1.0, "blimp {i} did not wander: {moved}");
        assert!(
            b.pos.z > 0.8 && b.pos.z < 11.0,
            "blimp {i} height {}",
            b.pos.z
        );
    }
    // The brain's height estimate (relative to its boot ground) tracks the truth.
    for i in 0..3 {
        let last = telem
            .iter()
            .rev()
            .find(|(s, _)| *s == i as u8 + 1)
            .map(|x| x.1);
        let last = last.unwrap_or_else(|| panic!("no telemetry from blimp {i}"));
        let truth_rel = end[i].pos.z - ground[i];
        eprintln!(
            "blimp {i}: telemetry height {} truth rel {truth_rel:.2} sp {}",
            last.height, last.height_sp
        );
        assert!(
            (f64::from(last.height) - truth_rel).abs() < 0.6,
            "estimate {} vs truth {truth_rel}",
            last.height
        );
    }
}

/// 24 blimps on one dongle, 21 of them commanded by unicast: the 19-slot cache holds 19, the
/// others are reached by broadcast carrying their destination id; every blimp obeys its own
/// command and only its own.
#[test]
fn more_blimps_than_peer_slots() {
    let n = 24;
    let mut t = Twin::new(TwinConfig {
        blimps: n,
        key: Some(KEY),
        seed: 2,
        ..TwinConfig::default()
    });
    t.step_until(7_000_000);
    // The station paces its commands (one every 10 ms): no queue overflows.
    for i in 0..21u32 {
        let mac = mochi_sim::twin::blimp_mac(i as usize);
        send_mode(
            &mut t,
            Mode::AutoBalloon,
            100 + i,
            i as u8 + 1,
            Dest::Unicast(mac),
        );
        t.step_until(7_000_000 + u64::from(i + 1) * 10_000);
    }
    t.step_until(8_000_000);
    let d = &t.dongles()[0].core;
    assert!(d.peers().count() <= 19);
    let extra = d.extra_stats();
    eprintln!(
        "stats {:?} peers {} air {:?}",
        d.stats(0),
        d.peers().count(),
        t.channel_stats(1)
    );
    assert!(extra.broadcast_fallbacks > 0, "{extra:?}");
    for (i, b) in t.blimps().iter().enumerate() {
        let flying = !matches!(
            b.brain.flight_state(),
            mochi_proto::radio::FlightState::Disarmed
        );
        assert_eq!(flying, i < 21, "blimp {i}: {:?}", b.brain.flight_state());
    }
    assert_eq!(t.dongles()[0].core.stats(0).queue_drops, [0; 5]);
    // Heartbeats and telemetry of 24 blimps keep the channel busy but not saturated.
    let before = t.channel_stats(1);
    t.step_until(11_000_000);
    let after = t.channel_stats(1);
    let frames = (after.frames - before.frames) as f64 / 3.0;
    let busy = (after.busy_us - before.busy_us) as f64 / 3e6;
    eprintln!(
        "{n} blimps: {frames:.0} frames/s on the channel, {:.0} % airtime",
        busy * 100.0
    );
    assert!(busy < 0.9, "airtime {busy}");
}

/// Blimps are switched on resting on the floor, so their barometer's zero is the floor; over
/// a 5-minute autonomous flight the height each one reports by telemetry agrees with its true
/// height above that launch point within 0.3 m at the 95th percentile (sim time).
#[test]
fn telemetry_heights_are_heights_above_the_launch_point_on_the_floor() {
    let n = 3;
    let mut t = Twin::new(TwinConfig {
        blimps: n,
        key: Some(KEY),
        seed: 5,
        ..TwinConfig::default()
    });
    let at_launch = t.blimp_truth();
    let rest = mochi_sim::world::launch_height(&t.world().bodies[0].params);
    for (i, b) in at_launch.iter().enumerate() {
        assert!(
            (b.pos.z - rest).abs() < 1e-9 && b.launch == b.pos,
            "blimp {i} launched at {:?}, not resting on the floor (centre {rest:.3} m up)",
            b.pos
        );
    }
    t.step_until(7_000_000);
    for k in 0..5 {
        set_mode(&mut t, Mode::AutoBalloon, 10 + k);
        t.step_until(7_000_000 + (k as u64 + 1) * 200_000);
    }
    t.take_serial(0);
    let key = Key::new(KEY);
    let mut dec = FrameDecoder::<DongleToHost>::new();
    let mut errors = Vec::new();
    let mut highest = 0.0f64;
    let end_us = 8_000_000 + 300_000_000;
    let mut now = t.now_us();
    while now < end_us {
        now += 100_000;
        t.step_until(now);
        let truth = t.blimp_truth();
        dec.feed_slice(&t.take_serial(0), |m| {
            if let Ok(DongleToHost::Received { payload, .. }) = m
                && let Ok((h, Body::Telemetry(tm))) = open(&key, &payload)
                && let Some(b) = truth.get(usize::from(h.src).wrapping_sub(1))
            {
                let above = b.height_above_launch();
                highest = highest.max(above);
                errors.push((f64::from(tm.height) - above).abs());
            }
        });
    }
    assert!(
        errors.len() > 300 * n,
        "telemetry over 5 minutes: {} frames",
        errors.len()
    );
    assert!(highest > 1.0, "the blimps flew (highest {highest:.2} m)");
    errors.sort_by(f64::total_cmp);
    let p95 = errors[errors.len() * 95 / 100];
    eprintln!(
        "{} frames, |telemetry height - true height above launch|: p50 {:.3} m, p95 {p95:.3} m, max {:.3} m",
        errors.len(),
        errors[errors.len() / 2],
        errors[errors.len() - 1]
    );
    assert!(p95 < 0.3, "p95 {p95:.3} m");
}

/// ESC calibration runs the motors at full throttle with the propellers off, as the operator
/// guide asks: the twin's blimp stays where it stands on the floor while its ESCs learn the
/// range (and a test of one motor, propellers on, does lift it a little).
#[test]
fn esc_calibration_on_the_floor_moves_nothing() {
    let mut t = Twin::new(TwinConfig {
        blimps: 1,
        key: Some(KEY),
        seed: 3,
        ..TwinConfig::default()
    });
    t.step_until(7_000_000);
    let mac = mochi_sim::twin::blimp_mac(0);
    send_body(
        &mut t,
        &Body::Service(ServiceRequest::CalibrateEsc),
        40,
        1,
        Dest::Unicast(mac),
    );
    let (mut calibrating, mut highest) = (false, 0.0f64);
    let mut now = t.now_us();
    while now < 90_000_000 {
        now += 50_000;
        t.step_until(now);
        let esc = t.blimps()[0].brain.flight_state() == FlightState::CalibratingEsc;
        highest = highest.max(t.blimp_truth()[0].height_above_launch());
        if calibrating && !esc {
            break;
        }
        calibrating |= esc;
    }
    assert!(calibrating, "the blimp ran the calibration");
    assert_eq!(t.blimps()[0].brain.flight_state(), FlightState::Disarmed);
    assert!(highest < 0.01, "rose {highest:.3} m during the calibration");

    // Positive control: a motor test (propellers on) at full level pushes the blimp.
    send_body(
        &mut t,
        &Body::Service(ServiceRequest::TestActuator {
            index: 0,
            level: 1.0,
            ms: 2000,
        }),
        41,
        1,
        Dest::Unicast(mac),
    );
    let start = t.blimp_truth()[0].pos;
    let mut moved = 0.0f64;
    let until = now + 3_000_000;
    while now < until {
        now += 50_000;
        t.step_until(now);
        moved = moved.max((t.blimp_truth()[0].pos - start).norm());
    }
    assert!(moved > 0.02, "a motor test moves the blimp ({moved:.3} m)");
}
