//! The sans-IO driver core against the fake transceiver and fake blimps, time by hand.

use mochi_legacy::codec::{Frame, LegacyTelemetry, PrefValue};
use mochi_legacy::control::{ControlVector, LegacyMode};
use mochi_legacy::driver::{LegacyBlimp, LegacyCore};
use mochi_legacy::fake::{FakeBlimp, FakeRig, FakeTransceiver};
use mochi_legacy::params::LegacyConfig;
use mochi_link::driver::{Inbound, Outbound, RadioTx};
use mochi_params::ids;
use mochi_proto::ids::Mac;
use mochi_proto::radio::{Body, Control, ManualInputs, Mode, Value};
use mochi_proto::serial::{Dest, LogLevel, Priority};

const T: Mac = Mac([0x34, 0x85, 0x18, 0, 0, 0x99]);
const B1: Mac = Mac([0xdc, 0xda, 0x0c, 0, 0, 1]);
const B2: Mac = Mac([0xdc, 0xda, 0x0c, 0, 0, 2]);

struct H {
    core: LegacyCore,
    rig: FakeRig,
    now: u64,
    inbound: Vec<Inbound>,
    next_report: u64,
}

impl H {
    fn new() -> Self {
        let blimps = [
            LegacyBlimp { mac: B1, id: 1 },
            LegacyBlimp { mac: B2, id: 2 },
        ];
        let mut core =
            LegacyCore::new("legacy:test".into(), 0, 7, &blimps, LegacyConfig::default());
        core.connect(0);
        H {
            core,
            rig: FakeRig {
                transceiver: FakeTransceiver::new(T),
                blimps: vec![FakeBlimp::new(B1), FakeBlimp::new(B2)],
            },
            now: 0,
            inbound: Vec::new(),
            next_report: 0,
        }
    }

    /// Run `ms` milliseconds in 5 ms steps; blimps with feedback on report every 333 ms.
    fn run(&mut self, ms: u64) {
        let end = self.now + ms;
        while self.now < end {
            self.core.tick(self.now);
            while let Some(b) = self.core.next_write(self.now) {
                let out = self.rig.transceiver.feed(&b);
                self.rig.deliver();
                self.core.bytes(&out, self.now);
            }
            if self.now >= self.next_report {
                self.rig.report();
                self.next_report = self.now + 333;
            }
            self.inbound.extend(self.core.drain_inbound());
            self.now += 5;
        }
    }

    fn send(&mut self, mac: Mac, body: Body) {
        let tx = RadioTx {
            dest: Dest::Unicast(mac),
            dst_id: 1,
            swarm: 7,
            priority: Priority::Command,
            seq: 1,
            ack: 0,
            ack_bits: 0,
            tag: 0,
            body,
        };
        self.core.outbound(Outbound::Radio(tx), self.now);
    }

    fn telemetry(&self) -> Vec<(Mac, mochi_proto::radio::Telemetry)> {
        self.inbound
            .iter()
            .filter_map(|e| match e {
                Inbound::Radio(r) => match &r.body {
                    Body::Telemetry(t) => Some((r.mac, *t)),
                    _ => None,
                },
                _ => None,
            })
            .collect()
    }

    fn warnings(&self) -> Vec<String> {
        self.inbound
            .iter()
            .filter_map(|e| match e {
                Inbound::Log {
                    level: LogLevel::Warn,
                    text,
                    ..
                } => Some(text.clone()),
                _ => None,
            })
            .collect()
    }
}

fn nasty(h: f32) -> LegacyTelemetry {
    LegacyTelemetry {
        height: h,
        yaw: f32::from_bits(0x3e0a_0d0a), // LF CR LF inside
        nicla_x: 120.0,
        nicla_y: f32::from_bits(0x4248_0d0a),
        nicla_w: 30.0,
        battery: 3.9,
    }
}

#[test]
fn every_roster_blimp_is_set_up_as_the_original_did_and_the_link_comes_up() {
    let mut h = H::new();
    h.run(50);
    let mut expect = Vec::new();
    for (mac, focus) in [(B1, true), (B2, false)] {
        expect.extend(Frame::AddPeer(mac).encode());
        expect.extend(Frame::RegisterGround(mac).encode());
        expect.extend(
            ControlVector::mode(LegacyMode::Stop)
                .feedback(focus)
                .reload()
                .to(mac)
                .encode(),
        );
    }
    expect.push(b'I');
    assert_eq!(h.rig.transceiver.serial_in, expect);
    assert!(h.rig.transceiver.peers().contains(&B1) && h.rig.transceiver.peers().contains(&B2));
    assert_eq!(h.rig.blimps[0].ground, Some(T));
    assert!(h.inbound.iter().any(|e| matches!(e, Inbound::Up { .. })));
}

#[test]
fn telemetry_with_newlines_in_its_floats_is_mapped_to_the_focus_blimp_once_per_sample() {
    let mut h = H::new();
    h.rig.blimps[0].sample = nasty(2.5);
    h.run(2000);
    let t = h.telemetry();
    assert_eq!(t.len(), 1, "the unchanged slot is not a new sample: {t:?}");
    let (mac, tel) = t[0];
    assert_eq!(mac, B1);
    assert_eq!(tel.height.to_bits(), 2.5f32.to_bits());
    assert_eq!(tel.yaw.to_bits(), 0x3e0a_0d0a);
    assert_eq!(tel.balloon.cx, 120.0);
    assert_eq!(tel.balloon.cy.to_bits(), 0x4248_0d0a);
    assert_eq!(tel.balloon.w, 30.0);
    h.rig.blimps[0].sample = nasty(2.75);
    h.run(1000);
    let t = h.telemetry();
    assert_eq!(t.len(), 2);
    assert_eq!(t[1].1.height, 2.75);
    // ≤ 3 Hz polling: in 3 s at most 10 'I' requests.
    let polls = h
        .rig
        .transceiver
        .serial_in
        .iter()
        .filter(|&&b| b == b'I')
        .count();
    assert!((8..=10).contains(&polls), "{polls}");
}

#[test]
fn manual_driving_is_sent_as_increments_the_original_expects() {
    let mut h = H::new();
    h.rig.blimps[0].sample = nasty(2.0);
    h.run(1000);
    let inputs = ManualInputs {
        height_sp: 3.0,
        yaw_sp: 0.0,
        fx: 0.5,
        aux: 0.25,
    };
    h.send(
        B1,
        Body::Control(Control {
            mode: Some(Mode::Manual),
            manual: inputs,
            lease_ms: 0,
        }),
    );
    h.run(50);
    let b = &h.rig.blimps[0];
    let v = b.control.unwrap();
    assert_eq!(v[0], 1.0, "mode 1");
    assert_eq!(v[1], 0.5, "fx");
    assert_eq!(v[5], 0.25, "aux");
    assert_eq!(v[6], 1.0, "feedback stays on for the driven blimp");
    assert!((v[2] - 0.2).abs() < 1e-6, "(3 − 2) / 5, got {}", v[2]);
    // The firmware lands on the console's absolute setpoints.
    assert!((b.z_sp - 3.0).abs() < 1e-5);
    assert!(b.yaw_sp.abs() < 1e-5, "{}", b.yaw_sp);
    // Byte-exact on the serial line.
    let frame = Frame::Control(B1, v).encode();
    assert!(
        h.rig
            .transceiver
            .serial_in
            .windows(59)
            .any(|w| w == frame.as_slice())
    );
}

#[test]
fn driving_another_blimp_moves_the_single_telemetry_slot_to_it() {
    let mut h = H::new();
    h.rig.blimps[0].sample = nasty(1.0);
    h.rig.blimps[1].sample = nasty(4.0);
    h.run(1000);
    h.send(
        B2,
        Body::Control(Control {
            mode: Some(Mode::Manual),
            manual: ManualInputs::default(),
            lease_ms: 0,
        }),
    );
    h.run(1500);
    assert_eq!(h.rig.blimps[0].control.unwrap()[6], 0.0, "B1 feedback off");
    assert_eq!(
        h.rig.blimps[0].control.unwrap()[0],
        0.0,
        "B1 keeps its mode (stop)"
    );
    assert_eq!(h.rig.blimps[1].control.unwrap()[6], 1.0);
    let t = h.telemetry();
    assert!(
        t.iter().all(|(m, x)| (*m == B1) == (x.height == 1.0)),
        "{t:?}"
    );
    assert_eq!(t.last().map(|x| x.0), Some(B2));
}

#[test]
fn a_pushed_preference_is_a_paced_d_frame_then_a_reload() {
    let mut h = H::new();
    h.run(50);
    h.send(
        B1,
        Body::ParamSet {
            id: ids::KPZ.id(),
            value: Value::F32(1.5),
        },
    );
    h.send(
        B1,
        Body::ParamSet {
            id: ids::Z_EN.id(),
            value: Value::Bool(false),
        },
    );
    h.send(
        B1,
        Body::Control(Control {
            mode: Some(Mode::Manual),
            manual: ManualInputs::default(),
            lease_ms: 0,
        }),
    );
    h.run(300);
    let b = &h.rig.blimps[0];
    assert_eq!(b.nvs.get("kpz"), Some(&PrefValue::Float(1.5)));
    assert_eq!(b.nvs.get("zEn"), Some(&PrefValue::Bool(false)));
    assert_eq!(
        b.nvs.len(),
        2,
        "nothing swallowed into a preference: {:?}",
        b.nvs
    );
    assert_eq!(b.reloads, 2, "setup + one reload after the push");
    assert_eq!(b.controls.last().unwrap()[11], 1.0);
    assert_eq!(
        b.controls.last().unwrap()[0],
        1.0,
        "the reload keeps its mode"
    );
    // What the original cannot do is refused with a reason, nothing sent.
    let before = h.rig.transceiver.serial_in.len();
    h.send(
        B1,
        Body::ParamSet {
            id: ids::LEASE_MS.id(),
            value: Value::I32(400),
        },
    );
    h.send(
        B1,
        Body::ParamGet {
            id: ids::KPZ.id(),
            bank: mochi_proto::radio::Bank::Active,
        },
    );
    h.send(
        B1,
        Body::ParamGet {
            id: ids::KPZ.id(),
            bank: mochi_proto::radio::Bank::Active,
        },
    );
    h.send(B1, Body::Land(mochi_proto::radio::LandScope::One));
    h.run(20);
    let w = h.warnings();
    assert_eq!(w.len(), 3, "{w:?}");
    assert!(w[0].contains("lease_ms") && w[0].contains("original"));
    assert!(w[1].contains("read parameters back"));
    assert!(w[2].contains("Land"));
    let sent = &h.rig.transceiver.serial_in[before..];
    assert!(!sent.contains(&b'D') && !sent.contains(&b'C'), "{sent:?}");
}

#[test]
fn mode_switches_use_the_original_canned_sequences() {
    let mut h = H::new();
    h.run(50);
    let n = h.rig.blimps[0].controls.len();
    h.send(B1, Body::SetMode(Mode::AutoBalloon));
    h.run(100);
    let modes: Vec<f32> = h.rig.blimps[0].controls[n..].iter().map(|c| c[0]).collect();
    assert_eq!(modes, vec![3.0], "0.2 s before the second packet");
    h.run(200);
    let modes: Vec<f32> = h.rig.blimps[0].controls[n..].iter().map(|c| c[0]).collect();
    assert_eq!(modes, vec![3.0, 2.0]);
    h.send(B1, Body::Stop);
    h.run(100);
    let modes: Vec<f32> = h.rig.blimps[0].controls[n..].iter().map(|c| c[0]).collect();
    assert_eq!(modes, vec![3.0, 2.0, 5.0, 0.0]);
    h.send(B1, Body::SetMode(Mode::AutoGoal));
    h.run(300);
    let modes: Vec<f32> = h.rig.blimps[0].controls[n + 4..]
        .iter()
        .map(|c| c[0])
        .collect();
    assert_eq!(modes, vec![4.0, 2.0]);
    // E-stop: a broadcast stop reaches every blimp.
    h.send(B2, Body::EStop(mochi_proto::radio::EStopAction::Latch));
    h.run(20);
    assert_eq!(h.rig.blimps[0].control.unwrap()[0], 0.0);
    assert_eq!(h.rig.blimps[1].control.unwrap()[0], 0.0);
}

#[test]
fn a_rebooted_transceiver_gets_its_peers_again() {
    let mut h = H::new();
    h.run(50);
    h.rig.transceiver = FakeTransceiver::new(T); // power cycle: peers gone
    let banner = h.rig.transceiver.banner();
    h.core.bytes(&banner, h.now);
    h.run(50);
    assert!(h.rig.transceiver.peers().contains(&B1) && h.rig.transceiver.peers().contains(&B2));
    assert_eq!(h.core.transceiver_mac(), Some(T));
}
