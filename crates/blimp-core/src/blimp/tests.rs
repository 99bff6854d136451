use super::*;
use crate::store::RamFlash;
use mochi_proto::auth::{open, seal};
use mochi_proto::ibus::{FLAG_BALLOON_MODE, NiclaReport};
use mochi_proto::radio::{
    Control, EStopAction, FlightState, Header, ManualInputs, Mode, ServiceRequest, ServiceStatus,
};

const KEY: [u8; 32] = [7; 32];
const ID: RadioId = 5;
const SWARM: SwarmId = 42;
const DONGLE: Mac = Mac([0xd0, 0, 0, 0, 0, 1]);

struct Station {
    key: Key,
    tx: TxCounter,
    peer: PeerLink,
}

impl Station {
    fn new(epoch: u32) -> Self {
        Self::with_key(epoch, KEY)
    }
    fn with_key(epoch: u32, key: [u8; 32]) -> Self {
        Self {
            key: Key::new(key),
            tx: TxCounter::new(epoch),
            peer: PeerLink::new(),
        }
    }
    fn frame(&mut self, dst: RadioId, body: &Body) -> RadioRx {
        let mut buf = [0u8; MAX_RADIO_FRAME];
        let (n, _) = self
            .peer
            .seal_new(
                &self.key.keyed(),
                &mut self.tx,
                SWARM,
                STATION_ID,
                dst,
                body,
                &mut buf,
            )
            .unwrap();
        RadioRx {
            src_mac: DONGLE,
            data: heapless::Vec::from_slice(&buf[..n]).unwrap(),
            rssi: -40,
        }
    }
    fn unicast(&mut self, body: Body) -> RadioRx {
        self.frame(ID, &body)
    }
    fn read(&mut self, out: &StepOutput) -> heapless::Vec<Body, MAX_TX_PER_STEP> {
        let mut v = heapless::Vec::new();
        for f in &out.radio_out {
            let (h, b) = open(&self.key, &f.data).unwrap();
            assert_eq!((h.src, h.dst, h.swarm), (ID, STATION_ID, SWARM));
            self.peer.receive(&h);
            v.push(b).unwrap();
        }
        v
    }
}

fn config() -> BlimpConfig {
    let mut c = BlimpConfig::new(Mac([2, 0, 0, 0, 0, 5]), ID, SWARM);
    c.key = Some(Key::new(KEY));
    c.seed = 11;
    c
}

fn level() -> Sensors {
    Sensors {
        baro_alt_m: Some(100.0),
        accel: Some([0.0, 0.0, crate::estimate::G]),
        gyro: Some([0.0; 3]),
        quat: Some([1.0, 0.0, 0.0, 0.0]),
        range_cm: Some(600.0),
        battery_v: Some(4.0),
    }
}

struct Rig {
    b: Blimp<RamFlash>,
    st: Station,
    now: u64,
}

impl Rig {
    fn new() -> Self {
        Self::on(RamFlash::new(), 1)
    }
    fn on(flash: RamFlash, station_epoch: u32) -> Self {
        Self {
            b: Blimp::new(config(), flash),
            st: Station::new(station_epoch),
            now: 0,
        }
    }
    /// One 5 ms step. The blimp is switched on at 0 ms: its reports are due at 0 and every
    /// period after (heartbeats at each 500 ms), so the steps between carry only what
    /// answers the station.
    fn step(&mut self, rx: &[RadioRx]) -> StepOutput {
        let t = self.now;
        self.now += 5;
        self.b.step(t, &level(), &[], rx)
    }
    fn run(&mut self, ms: u64) -> heapless::Vec<Body, 64> {
        let mut bodies = heapless::Vec::new();
        for _ in 0..ms / 5 {
            let out = self.step(&[]);
            for b in self.st.read(&out) {
                let _ = bodies.push(b);
            }
        }
        bodies
    }
    fn send(&mut self, body: Body) -> heapless::Vec<Body, MAX_TX_PER_STEP> {
        let f = self.st.unicast(body);
        let out = self.step(&[f]);
        self.st.read(&out)
    }
    /// Calibrated and disarmed, just after the reports at 6000 ms.
    fn armed() -> Self {
        let mut r = Self::new();
        r.run(6005);
        assert_eq!(r.b.flight_state(), FlightState::Disarmed);
        r
    }
}

#[test]
fn boots_calibrates_arms_and_sends_heartbeats() {
    let mut r = Rig::new();
    let bodies = r.run(995);
    assert_eq!(
        r.b.flight_state(),
        FlightState::Booting,
        "waiting for the barometer"
    );
    let hb: heapless::Vec<_, 8> = bodies
        .iter()
        .filter_map(|b| {
            if let Body::Heartbeat(h) = b {
                Some(*h)
            } else {
                None
            }
        })
        .collect();
    assert_eq!(hb.len(), 2, "2 Hz heartbeat");
    assert_eq!(hb[0].schema_hash, mochi_params::schema_hash());
    assert_eq!(hb[0].active_hash, Params::defaults().hash());
    assert_eq!(hb[0].state, FlightState::Booting);
    assert_ne!(hb[0].faults & faults::BARO, 0);
    let telem = bodies
        .iter()
        .filter(|b| matches!(b, Body::Telemetry(_)))
        .count();
    assert_eq!(telem, 10, "10 Hz telemetry");
    r.run(5000);
    assert_eq!(r.b.flight_state(), FlightState::Disarmed);
    assert_eq!(r.b.boot_epoch(), 1);
}

#[test]
fn forged_replayed_and_foreign_frames_are_counted_not_obeyed() {
    let mut r = Rig::armed();
    // Wrong key.
    let mut other = Station::new(1);
    other.key = Key::new([9; 32]);
    let f = other.unicast(Body::SetMode(Mode::Auto));
    r.step(&[f]);
    assert_eq!(r.b.drops().bad_tag, 1);
    assert_eq!(r.b.flight_state(), FlightState::Disarmed);
    // Another blimp's frame: ignored.
    let f = r.st.frame(9, &Body::SetMode(Mode::Auto));
    r.step(&[f]);
    assert_eq!(r.b.drops().not_for_us, 1);
    // Genuine, then replayed.
    let f = r.st.unicast(Body::SetMode(Mode::AutoBalloon));
    r.step(core::slice::from_ref(&f));
    assert_eq!(r.b.flight_state(), FlightState::RandomWalk);
    r.send(Body::Stop);
    r.step(&[f]);
    assert_eq!(r.b.drops().replayed, 1);
    assert_eq!(
        r.b.flight_state(),
        FlightState::Disarmed,
        "a replayed SetMode does nothing"
    );
    // Garbage.
    let pb = mochi_proto::version::PROTO_BYTE;
    let junk = RadioRx {
        src_mac: DONGLE,
        data: heapless::Vec::from_slice(&[pb, 2, 3]).unwrap(),
        rssi: 0,
    };
    r.step(&[junk]);
    assert_eq!(r.b.drops().malformed, 1);
    let alien = RadioRx {
        src_mac: DONGLE,
        data: heapless::Vec::from_slice(&[0xf0; 40]).unwrap(),
        rssi: 0,
    };
    r.step(&[alien]);
    assert_eq!(r.b.drops().version, 1);
    let hb = r.run(1000).into_iter().find_map(|b| {
        if let Body::Heartbeat(h) = b {
            Some(h)
        } else {
            None
        }
    });
    assert_eq!(hb.unwrap().drops, 5);
}

#[test]
fn duplicate_seq_is_acked_not_acted_on() {
    let mut r = Rig::armed();
    let mut buf = [0u8; MAX_RADIO_FRAME];
    // Same seq twice with fresh counters: a retransmission whose ack was lost.
    let (e, c) = r.st.tx.take().unwrap();
    let mut h = Header::new(SWARM, STATION_ID, ID, e, c);
    h.seq = 7;
    let n = seal(&r.st.key, &h, &Body::SetMode(Mode::Auto), &mut buf).unwrap();
    let f1 = RadioRx {
        src_mac: DONGLE,
        data: heapless::Vec::from_slice(&buf[..n]).unwrap(),
        rssi: 0,
    };
    let out = r.step(&[f1]);
    assert!(matches!(r.st.read(&out).as_slice(), [Body::Ack]));
    assert_eq!(r.b.flight_state(), FlightState::RandomWalk);
    r.send(Body::Stop);
    h.counter = r.st.tx.take().unwrap().1;
    let n = seal(&r.st.key, &h, &Body::SetMode(Mode::Auto), &mut buf).unwrap();
    let f2 = RadioRx {
        src_mac: DONGLE,
        data: heapless::Vec::from_slice(&buf[..n]).unwrap(),
        rssi: 0,
    };
    let out = r.step(&[f2]);
    assert!(matches!(r.st.read(&out).as_slice(), [Body::Ack]));
    assert_eq!(r.b.flight_state(), FlightState::Disarmed);
    assert_eq!(r.b.drops().duplicates, 1);
    assert_eq!(
        out.radio_out[0].dst,
        Mac::BROADCAST,
        "no station announcement heard yet: replies are broadcast"
    );
}

#[test]
fn replies_go_where_the_station_announced_never_to_a_relay() {
    const ATTACKER: Mac = Mac([0xa7, 0, 0, 0, 0, 1]);
    let mut r = Rig::armed();
    // A fresh, authentic station frame relayed by another dongle is obeyed (it is the
    // station's), but does not move where replies go.
    let mut f = r.st.unicast(Body::SetMode(Mode::AutoBalloon));
    f.src_mac = ATTACKER;
    let out = r.step(&[f]);
    assert_eq!(r.b.flight_state(), FlightState::RandomWalk);
    assert!(out.radio_out.iter().all(|t| t.dst == Mac::BROADCAST));
    // The station's announcement names its dongle: replies go there, whoever carried it.
    let mut hello =
        r.st.frame(BROADCAST_ID, &Body::StationHello { dongle: DONGLE });
    hello.src_mac = ATTACKER;
    r.step(&[hello]);
    let mut f = r.st.unicast(Body::Stop);
    f.src_mac = ATTACKER;
    let out = r.step(&[f]);
    assert!(!out.radio_out.is_empty());
    assert!(out.radio_out.iter().all(|t| t.dst == DONGLE), "{out:?}");
    // A forged announcement naming the attacker is refused.
    let mut other = Station::new(1);
    other.key = Key::new([9; 32]);
    let mut forged = other.frame(BROADCAST_ID, &Body::StationHello { dongle: ATTACKER });
    forged.src_mac = ATTACKER;
    r.step(&[forged]);
    assert_eq!(r.b.drops().bad_tag, 1);
    let f = r.st.unicast(Body::Stop);
    let out = r.step(&[f]);
    assert!(out.radio_out.iter().all(|t| t.dst == DONGLE));
}

#[test]
fn manual_lease_over_the_radio() {
    let mut r = Rig::armed();
    let ctl = |mode| {
        Body::Control(Control {
            mode,
            manual: ManualInputs {
                height_sp: 1.5,
                yaw_sp: 0.0,
                fx: 0.5,
                aux: 0.0,
            },
            lease_ms: 0,
        })
    };
    r.send(ctl(Some(Mode::Manual)));
    assert_eq!(r.b.flight_state(), FlightState::Manual);
    let out = r.step(&[]);
    assert!(
        out.actuators.motors.iter().any(|m| *m > 0.02),
        "{:?}",
        out.actuators
    );
    for _ in 0..10 {
        r.run(100);
        r.send(ctl(None));
    }
    assert_eq!(r.b.flight_state(), FlightState::Manual);
    r.run(505);
    assert_eq!(r.b.flight_state(), FlightState::LeaseHold);
    let hb = r.run(1000).into_iter().find_map(|b| {
        if let Body::Heartbeat(h) = b {
            Some(h)
        } else {
            None
        }
    });
    assert_ne!(hb.unwrap().faults & faults::LEASE_LAPSED, 0);
}

#[test]
fn estop_broadcast_latches_motors_off() {
    let mut r = Rig::armed();
    r.send(Body::SetMode(Mode::Auto));
    r.run(100);
    let f = r.st.frame(BROADCAST_ID, &Body::EStop(EStopAction::Latch));
    let out = r.step(&[f]);
    assert_eq!(out.actuators.motors_us, [1100, 1100]);
    assert_eq!(out.actuators.servos_deg, [90.0, 90.0]);
    r.send(Body::SetMode(Mode::Auto));
    let out = r.step(&[]);
    assert_eq!(out.actuators.motors_us, [1100, 1100]);
    assert_eq!(r.b.flight_state(), FlightState::EStopped);
    let f = r.st.frame(BROADCAST_ID, &Body::EStop(EStopAction::Release));
    r.step(&[f]);
    assert_eq!(r.b.flight_state(), FlightState::Disarmed);
}

#[test]
fn params_set_get_commit_only_when_safe_and_survive_reboot() {
    let mut r = Rig::armed();
    let kpz = mochi_params::ids::KPZ.id();
    let got = r.send(Body::ParamSet {
        id: kpz,
        value: Value::F32(1.5),
    });
    assert_eq!(
        got.as_slice(),
        &[Body::ParamValue {
            id: kpz,
            bank: Bank::Active,
            value: Value::F32(1.5),
            result: ParamResult::Ok
        }]
    );
    assert_eq!(r.b.tuning().control.height.kp, 1.5, "acts in RAM at once");
    let got = r.send(Body::ParamGet {
        id: kpz,
        bank: Bank::Stored,
    });
    assert!(matches!(got.as_slice(), [Body::ParamValue { value: Value::F32(v), .. }] if *v == 0.9));
    let got = r.send(Body::ParamSet {
        id: kpz,
        value: Value::F32(1e6),
    });
    assert!(matches!(
        got.as_slice(),
        [Body::ParamValue {
            result: ParamResult::OutOfRange,
            ..
        }]
    ));
    let got = r.send(Body::ParamGet {
        id: 9999,
        bank: Bank::Active,
    });
    assert!(matches!(
        got.as_slice(),
        [Body::ParamValue {
            result: ParamResult::UnknownId,
            ..
        }]
    ));
    // SAFE_ONLY parameter and commit refused while flying.
    r.send(Body::SetMode(Mode::Auto));
    let mixer = mochi_params::ids::MIXER.id();
    let got = r.send(Body::ParamSet {
        id: mixer,
        value: Value::I32(0),
    });
    assert!(matches!(
        got.as_slice(),
        [Body::ParamValue {
            result: ParamResult::NotSafe,
            ..
        }]
    ));
    let got = r.send(Body::ParamCommit);
    assert!(matches!(
        got.as_slice(),
        [Body::ParamCommitResult {
            result: ParamResult::NotSafe,
            ..
        }]
    ));
    r.send(Body::Stop);
    let active = r.b.params().hash();
    let got = r.send(Body::ParamCommit);
    assert_eq!(
        got.as_slice(),
        &[Body::ParamCommitResult {
            result: ParamResult::Ok,
            stored_hash: active
        }]
    );
    // Reboot on the same flash: the stored value is active, the epoch moved on.
    let flash = core::mem::replace(&mut r.b, Blimp::new(config(), RamFlash::new())).into_flash();
    let b2 = Blimp::new(config(), flash);
    assert_eq!(b2.params().f32(mochi_params::ids::KPZ), 1.5);
    assert_eq!(b2.boot_epoch(), 2);
}

#[test]
fn revert_and_table_pages() {
    let mut r = Rig::armed();
    let kpz = mochi_params::ids::KPZ.id();
    r.send(Body::ParamSet {
        id: kpz,
        value: Value::F32(2.0),
    });
    let got = r.send(Body::ParamRevert);
    assert!(matches!(
        got.as_slice(),
        [Body::ParamCommitResult {
            result: ParamResult::Ok,
            ..
        }]
    ));
    assert_eq!(r.b.params().f32(mochi_params::ids::KPZ), 0.9);
    let got = r.send(Body::ParamTable { page: 0 });
    assert_eq!(got.len(), 8);
    assert!(
        matches!(&got[0], Body::ParamEntry(e) if e.index == 0 && usize::from(e.count) == COUNT)
    );
    let last_page = ((COUNT - 1) / 8) as u8;
    let got = r.send(Body::ParamTable { page: last_page });
    assert_eq!(got.len(), COUNT - usize::from(last_page) * 8);
    let got = r.send(Body::ParamTable { page: 200 });
    assert!(matches!(got.as_slice(), [Body::Ack]));
}

#[test]
fn service_only_when_disarmed_and_reports_done() {
    let mut r = Rig::armed();
    let req = ServiceRequest::TestActuator {
        index: 0,
        level: 0.1,
        ms: 200,
    };
    let got = r.send(Body::Service(req));
    assert_eq!(
        got.as_slice(),
        &[Body::ServiceResult(ServiceResult {
            request: req,
            status: ServiceStatus::Started
        })]
    );
    let out = r.step(&[]);
    assert!(out.actuators.motors_us[0] > 1100 && out.actuators.motors_us[1] == 1100);
    let bodies = r.run(300);
    assert!(bodies.iter().any(|b| matches!(
        b,
        Body::ServiceResult(ServiceResult {
            status: ServiceStatus::Done,
            ..
        })
    )));
    r.send(Body::SetMode(Mode::Auto));
    let got = r.send(Body::Service(ServiceRequest::CalibrateEsc));
    assert!(matches!(
        got.as_slice(),
        [Body::ServiceResult(ServiceResult {
            status: ServiceStatus::NotSafe,
            ..
        })]
    ));
}

#[test]
fn late_steps_count_as_overruns() {
    let mut r = Rig::armed();
    assert_eq!(r.b.overruns(), 0);
    r.now += 25;
    r.step(&[]);
    assert_eq!(r.b.overruns(), 1);
    let bodies = r.run(1000);
    let t = bodies.iter().find_map(|b| {
        if let Body::Telemetry(t) = b {
            Some(t.overruns)
        } else {
            None
        }
    });
    assert_eq!(t, Some(1));
    let hb = bodies.iter().find_map(|b| {
        if let Body::Heartbeat(h) = b {
            Some(h.faults)
        } else {
            None
        }
    });
    assert_ne!(hb.unwrap() & faults::OVERRUN, 0);
}

#[test]
fn telemetry_rate_is_settable() {
    let mut r = Rig::armed();
    r.send(Body::TelemetryRate { hz: 0 });
    assert!(!r.run(1000).iter().any(|b| matches!(b, Body::Telemetry(_))));
    r.send(Body::TelemetryRate { hz: 20 });
    let n = r
        .run(1000)
        .iter()
        .filter(|b| matches!(b, Body::Telemetry(_)))
        .count();
    assert!((19..=21).contains(&n), "{n}");
}

#[test]
fn provisioning_only_over_usb() {
    let mut c = config();
    c.key = None;
    let mut b = Blimp::new(c, RamFlash::new());
    let p = Provision {
        swarm_key: KEY,
        swarm: SWARM,
        blimp_id: ID,
        name: heapless::String::try_from("mochi-5").unwrap(),
    };
    // The same thing by radio (a USB frame, or its raw postcard) is refused and counted.
    let (frame, n) =
        mochi_proto::frame::encode_to_array(&HostToBlimpUsb::Provision(p.clone())).unwrap();
    let data = heapless::Vec::from_slice(&frame[..n.min(MAX_RADIO_FRAME)]).unwrap();
    b.step(
        0,
        &level(),
        &[],
        &[RadioRx {
            src_mac: DONGLE,
            data,
            rssi: 0,
        }],
    );
    assert_eq!(b.drops().provision_by_radio, 1);
    assert_eq!(
        b.stored_identity(),
        None,
        "nothing written by the radio frame"
    );
    assert!(!b.has_key());
    let mut st = Station::new(1);
    let f = st.unicast(Body::SetMode(Mode::Auto));
    b.step(5, &level(), &[], &[f]);
    assert_eq!(b.drops().no_key, 1);
    let bad = Provision {
        blimp_id: BROADCAST_ID,
        ..p.clone()
    };
    assert_eq!(b.provision_usb(bad), ProvisionCode::InvalidId);
    assert_eq!(b.provision_usb(p), ProvisionCode::Ok);
    let f = st.unicast(Body::ParamGet {
        id: mochi_params::ids::KPZ.id(),
        bank: Bank::Active,
    });
    let out = b.step(10, &level(), &[], &[f]);
    assert!(
        st.read(&out)
            .iter()
            .any(|x| matches!(x, Body::ParamValue { .. }))
    );
}

#[test]
fn camera_mode_byte_until_confirmed() {
    let mut r = Rig::new();
    let out = r.step(&[]);
    assert_eq!(out.camera_out.as_slice(), &[0x40]);
    let mut sent = 0;
    for _ in 0..40 {
        sent += r.step(&[]).camera_out.len();
    }
    assert_eq!(sent, 4, "every 50 ms over 200 ms");
    let frame = NiclaReport {
        flag: FLAG_BALLOON_MODE,
        ..Default::default()
    }
    .encode();
    r.now += 5;
    let out = r.b.step(r.now, &level(), &frame, &[]);
    assert!(out.camera_out.is_empty());
    for _ in 0..40 {
        assert!(r.step(&[]).camera_out.is_empty());
    }
}

#[test]
fn station_epoch_floor_survives_reboot() {
    let mut r = Rig::on(RamFlash::new(), 5);
    r.run(6000);
    r.send(Body::ParamGet {
        id: mochi_params::ids::KPZ.id(),
        bank: Bank::Active,
    });
    r.run(10_100); // safe state: the raised floor is persisted
    let flash = core::mem::replace(&mut r.b, Blimp::new(config(), RamFlash::new())).into_flash();
    let mut b2 = Blimp::new(config(), flash);
    let mut old = Station::new(4);
    let f = old.unicast(Body::SetMode(Mode::Auto));
    b2.step(0, &level(), &[], &[f]);
    assert_eq!(
        b2.drops().replayed,
        1,
        "an older station epoch is refused after reboot"
    );
}

/// A toy rigid-body model (vertical + yaw) closing the loop through the real mixer outputs:
/// checks the signs from the controller through the mixer to the actuators end to end.
fn fly_closed_loop(mixer: MixerKind) -> (f32, f32) {
    let mut c = config();
    c.mixer = Some(mixer);
    let mut b = Blimp::new(c, RamFlash::new());
    let mut st = Station::new(1);
    let f_max = 0.035 * crate::estimate::G;
    let d = 0.1; // lx default
    let (m, jz, drag_v, drag_r) = (0.2f32, 0.02f32, 0.3f32, 0.02f32);
    let (mut h, mut vz, mut yaw, mut r) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    let mut now = 0;
    for i in 0..24_000u32 {
        now += 5;
        let q = [libm::cosf(yaw / 2.0), 0.0, 0.0, libm::sinf(yaw / 2.0)];
        let s = Sensors {
            baro_alt_m: (i % 4 == 0).then_some(50.0 + h),
            accel: Some([0.0, 0.0, crate::estimate::G]),
            gyro: Some([0.0, 0.0, r]),
            quat: Some(q),
            range_cm: None,
            battery_v: Some(4.0),
        };
        let rx: heapless::Vec<RadioRx, 1> = if now >= 6000 && now % 100 == 0 {
            let ctl = Body::Control(Control {
                mode: Some(Mode::Manual),
                manual: ManualInputs {
                    height_sp: 2.0,
                    yaw_sp: 1.0,
                    fx: 0.0,
                    aux: 0.0,
                },
                lease_ms: 0,
            });
            heapless::Vec::from_slice(&[st.unicast(ctl)]).unwrap()
        } else {
            heapless::Vec::new()
        };
        let out = b.step(now, &s, &[], &rx);
        let a = out.actuators;
        let f = [a.motors[0] * f_max, a.motors[1] * f_max];
        let fz = f[0] * libm::sinf(a.tilt[0]) + f[1] * libm::sinf(a.tilt[1]);
        let tz = d * (f[0] * libm::cosf(a.tilt[0]) - f[1] * libm::cosf(a.tilt[1]));
        let dt = 0.005;
        vz += (fz - drag_v * vz) / m * dt;
        h = (h + vz * dt).max(0.0);
        r += (tz - drag_r * r) / jz * dt;
        yaw = crate::math::wrap_pi(yaw + r * dt);
    }
    assert_eq!(b.flight_state(), FlightState::Manual);
    (h, yaw)
}

#[test]
fn closed_loop_reaches_height_and_yaw_setpoints_bicopter() {
    let (h, yaw) = fly_closed_loop(MixerKind::Bicopter);
    assert!((h - 2.0).abs() < 0.15, "height {h}");
    assert!((yaw - 1.0).abs() < 0.15, "yaw {yaw}");
}

#[test]
fn closed_loop_reaches_height_and_yaw_setpoints_differential() {
    let (h, yaw) = fly_closed_loop(MixerKind::Differential);
    assert!((h - 2.0).abs() < 0.15, "height {h}");
    assert!((yaw - 1.0).abs() < 0.2, "yaw {yaw}");
}

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    fn any_sensors() -> impl Strategy<Value = Sensors> {
        let f = prop_oneof![any::<f32>(), -200.0f32..200.0];
        (
            proptest::option::of(f.clone()),
            proptest::option::of([f.clone(), f.clone(), f.clone()]),
            proptest::option::of([f.clone(), f.clone(), f.clone(), f.clone()]),
            proptest::option::of(f.clone()),
            proptest::option::of(f),
        )
            .prop_map(|(baro, acc, q, range, batt)| Sensors {
                baro_alt_m: baro,
                accel: acc,
                gyro: acc,
                quat: q,
                range_cm: range,
                battery_v: batt,
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn any_input_never_panics_and_outputs_stay_in_range(
            steps in proptest::collection::vec(
                (any_sensors(), proptest::collection::vec(any::<u8>(), 0..40),
                 proptest::collection::vec(any::<u8>(), 0..250), 0u64..50),
                1..60),
            mode in prop_oneof![Just(Mode::Auto), Just(Mode::Manual), Just(Mode::AutoGoal)],
        ) {
            let mut b = Blimp::new(config(), RamFlash::new());
            let mut st = Station::new(1);
            let mut now = 0u64;
            for _ in 0..1300 {
                now += 5;
                b.step(now, &level(), &[], &[]);
            }
            let f = st.unicast(Body::SetMode(mode));
            b.step(now + 5, &level(), &[], &[f]);
            for (s, cam, radio, dt) in steps {
                now += dt;
                let rx = RadioRx { src_mac: DONGLE, data: heapless::Vec::from_slice(&radio).unwrap(), rssi: 0 };
                let out = b.step(now, &s, &cam, &[rx]);
                let a = out.actuators;
                prop_assert!(a.motors_us.iter().all(|u| (1100..=2000).contains(u)));
                prop_assert!(a.servos_deg.iter().all(|d| d.is_finite() && (0.0..=180.0).contains(d)));
                prop_assert!(a.motors.iter().chain(a.tilt.iter()).all(|x| x.is_finite()));
                prop_assert!(out.radio_out.iter().all(|t| t.data.len() <= MAX_RADIO_FRAME));
            }
        }
    }
}

fn provision(key: [u8; 32], name: &str) -> Provision {
    Provision {
        swarm_key: key,
        swarm: SWARM,
        blimp_id: ID,
        name: heapless::String::try_from(name).unwrap(),
    }
}

/// A config as the firmware builds it before reading flash: no key, placeholder ids.
fn unprovisioned_config() -> BlimpConfig {
    let mut c = BlimpConfig::new(Mac([2, 0, 0, 0, 0, 5]), 1, 0);
    c.seed = 11;
    c
}

/// Sends a ParamGet sealed with `key` to `b` at `now`; true if the blimp answered it.
fn answered(b: &mut Blimp<RamFlash>, key: [u8; 32], now: u64) -> bool {
    let mut st = Station::with_key(100 + now as u32, key);
    let f = st.unicast(Body::ParamGet {
        id: mochi_params::ids::KPZ.id(),
        bank: Bank::Active,
    });
    let bad = b.drops().bad_tag;
    let out = b.step(now, &level(), &[], &[f]);
    let ok = out.radio_out.iter().any(|f| {
        open(&st.key, &f.data).is_ok_and(|(_, body)| matches!(body, Body::ParamValue { .. }))
    });
    assert_eq!(
        b.drops().bad_tag,
        bad + u32::from(!ok),
        "a refusal is a bad tag"
    );
    ok
}

#[test]
fn provisioning_survives_a_reboot() {
    const OLD: [u8; 32] = [0x11; 32];
    const NEW: [u8; 32] = [0x22; 32];
    let mut b = Blimp::new(unprovisioned_config(), RamFlash::new());
    assert!(!b.has_key());
    assert_eq!(b.provision_usb(provision(OLD, "b05")), ProvisionCode::Ok);
    assert!(answered(&mut b, OLD, 5));
    assert_eq!(
        b.provision_usb(provision(NEW, "b05-new")),
        ProvisionCode::Ok
    );
    assert!(answered(&mut b, NEW, 10));
    assert!(!answered(&mut b, OLD, 15));
    // Power off, power on: a new brain over the same flash.
    let mut b2 = Blimp::new(unprovisioned_config(), b.into_flash());
    assert!(b2.has_key());
    assert_eq!(b2.radio_id(), ID, "radio id from flash");
    assert_eq!(b2.swarm(), SWARM, "swarm id from flash");
    assert_eq!(b2.name(), Some("b05-new"));
    assert_eq!(b2.stored_identity().map(|p| p.swarm_key), Some(NEW));
    assert_eq!(b2.boot_epoch(), 2);
    assert!(answered(&mut b2, NEW, 5));
    assert!(!answered(&mut b2, OLD, 10));
    // And once more: it stays.
    let mut b3 = Blimp::new(unprovisioned_config(), b2.into_flash());
    assert!(answered(&mut b3, NEW, 5));
}

#[test]
fn a_configured_key_wins_over_the_stored_identity() {
    const STORED: [u8; 32] = [0x33; 32];
    let mut b = Blimp::new(unprovisioned_config(), RamFlash::new());
    let mut p = provision(STORED, "stored");
    p.blimp_id = 9;
    assert_eq!(b.provision_usb(p), ProvisionCode::Ok);
    // The twin passes its own key and ids: they are used as given.
    let mut b2 = Blimp::new(config(), b.into_flash());
    assert_eq!(b2.radio_id(), ID);
    assert!(answered(&mut b2, KEY, 5));
    assert!(!answered(&mut b2, STORED, 10));
    assert_eq!(
        b2.name(),
        Some("stored"),
        "the stored identity is still reported"
    );
}

#[test]
fn provisioning_is_refused_unless_safe() {
    let mut r = Rig::armed();
    r.send(Body::SetMode(Mode::AutoBalloon));
    assert_eq!(r.b.flight_state(), FlightState::RandomWalk);
    let erases = r.b.flash().total_erases();
    assert_eq!(
        r.b.provision_usb(provision([0x44; 32], "flying")),
        ProvisionCode::NotSafe
    );
    assert_eq!(
        r.b.flash().total_erases(),
        erases,
        "no flash erase in flight"
    );
    assert_eq!(r.b.stored_identity(), None);
    // the old key still works
    let bodies = r.send(Body::ParamGet {
        id: mochi_params::ids::KPZ.id(),
        bank: Bank::Active,
    });
    assert!(bodies.iter().any(|x| matches!(x, Body::ParamValue { .. })));
    // disarmed again: accepted and stored
    r.send(Body::Stop);
    assert_eq!(r.b.flight_state(), FlightState::Disarmed);
    assert_eq!(
        r.b.provision_usb(provision([0x44; 32], "landed")),
        ProvisionCode::Ok
    );
    assert_eq!(r.b.name(), Some("landed"));
}

#[test]
fn a_failed_provisioning_write_is_reported_and_keeps_the_old_identity() {
    const OLD: [u8; 32] = [0x55; 32];
    const NEW: [u8; 32] = [0x66; 32];
    let mut b = Blimp::new(unprovisioned_config(), RamFlash::new());
    assert_eq!(b.provision_usb(provision(OLD, "old")), ProvisionCode::Ok);
    let flash = b.into_flash();
    // Bytes the next boot writes (its epoch commit), so the cut falls after them.
    let mut probe = flash.clone();
    probe.power_on();
    let boot_bytes = Blimp::new(unprovisioned_config(), probe)
        .into_flash()
        .bytes_written();
    for k in [0, 30, 67, 68, 70] {
        let mut f = flash.clone();
        f.arm(crate::store::Cut::AfterBytes(boot_bytes + k));
        let mut b = Blimp::new(unprovisioned_config(), f);
        assert!(b.has_key());
        assert_eq!(
            b.provision_usb(provision(NEW, "new")),
            ProvisionCode::FlashError,
            "k={k}"
        );
        assert_eq!(b.name(), Some("old"), "k={k}");
        assert!(answered(&mut b, OLD, 5), "RAM keeps the old key, k={k}");
        let mut f = b.into_flash();
        f.power_on();
        let mut b = Blimp::new(unprovisioned_config(), f);
        assert_eq!(b.name(), Some("old"), "k={k}");
        assert!(answered(&mut b, OLD, 5), "k={k}");
        assert!(!answered(&mut b, NEW, 10), "k={k}");
    }
}

/// A flash image in the store's documented layout (`store` module docs), laid out by hand:
/// parameter slot 0 (generation 3, boot epoch 20, station floor 9, two records) and
/// identity slot 0 (generation 1). Protocol 1.1 (the dongle binding) changed nothing in
/// flash, so this is also what a 1.0 firmware left behind.
fn flash_in_the_documented_layout(key: [u8; 32], id: RadioId, name: &str) -> RamFlash {
    use crc::{CRC_32_ISCSI, Crc};
    let crc = Crc::<u32>::new(&CRC_32_ISCSI);
    let mut f = RamFlash::new();
    // Parameter slot 0.
    let recs: [(u16, u8, u32); 2] = [
        (mochi_params::ids::KPZ.id(), 2, 1.25f32.to_bits()),
        (mochi_params::ids::LEASE_MS.id(), 1, 650),
    ];
    let mut slot = [0xFFu8; 32 + 8 * 2];
    slot[0..4].copy_from_slice(b"MOCH");
    slot[4] = 1;
    slot[5] = 32;
    slot[6..8].copy_from_slice(&(recs.len() as u16).to_le_bytes());
    slot[8..12].copy_from_slice(&3u32.to_le_bytes());
    slot[12..16].copy_from_slice(&mochi_params::SCHEMA_HASH.to_le_bytes());
    slot[16..20].copy_from_slice(&20u32.to_le_bytes());
    slot[20..24].copy_from_slice(&9u32.to_le_bytes());
    for (k, (pid, ty, v)) in recs.iter().enumerate() {
        let r = &mut slot[32 + 8 * k..40 + 8 * k];
        r[0..2].copy_from_slice(&pid.to_le_bytes());
        r[2] = *ty;
        r[3] = 0xFF;
        r[4..8].copy_from_slice(&v.to_le_bytes());
    }
    let mut d = crc.digest();
    d.update(&slot[0..24]);
    d.update(&slot[32..]);
    let c = d.finalize();
    slot[24..28].copy_from_slice(&c.to_le_bytes());
    slot[28..32].copy_from_slice(&0x600D_5E7Cu32.to_le_bytes());
    f.data_mut()[..slot.len()].copy_from_slice(&slot);
    // Identity slot 0 (sector 2).
    let mut rec = [0xFFu8; 72];
    rec[0..4].copy_from_slice(b"MOID");
    rec[4] = 1;
    rec[5] = name.len() as u8;
    rec[6..8].copy_from_slice(&SWARM.to_le_bytes());
    rec[8] = id;
    rec[12..16].copy_from_slice(&1u32.to_le_bytes());
    rec[16..48].copy_from_slice(&key);
    rec[48..48 + name.len()].copy_from_slice(name.as_bytes());
    let c = crc.checksum(&rec[..64]);
    rec[64..68].copy_from_slice(&c.to_le_bytes());
    rec[68..72].copy_from_slice(&0x1DC0_FFEEu32.to_le_bytes());
    let at = 2 * crate::store::SECTOR_SIZE;
    f.data_mut()[at..at + 72].copy_from_slice(&rec);
    f
}

#[test]
fn a_flash_store_in_the_documented_layout_boots_with_its_key_identity_and_parameters() {
    const STORED: [u8; 32] = [0x5c; 32];
    let f = flash_in_the_documented_layout(STORED, ID, "b05");
    let mut b = Blimp::new(unprovisioned_config(), f);
    assert_eq!(
        (b.radio_id(), b.swarm(), b.name()),
        (ID, SWARM, Some("b05"))
    );
    assert_eq!(b.stored_identity().map(|p| p.swarm_key), Some(STORED));
    assert_eq!(b.params().f32(mochi_params::ids::KPZ), 1.25);
    assert_eq!(b.params().i32(mochi_params::ids::LEASE_MS), 650);
    assert_eq!(b.boot_epoch(), 21, "the stored boot epoch is bumped");
    // The provisioned key answers the station; another key does not.
    assert!(answered(&mut b, STORED, 5));
    assert!(!answered(&mut b, KEY, 10));
    // A station frame of an epoch below the stored floor (9) is a replay.
    let mut old = Station::with_key(8, STORED);
    let replayed = b.drops().replayed;
    b.step(15, &level(), &[], &[old.unicast(Body::Stop)]);
    assert_eq!(b.drops().replayed, replayed + 1);
}

#[test]
fn a_blimp_that_speaks_1_0_replies_to_the_last_sender_and_skips_station_hello() {
    let mut c = config();
    c.proto_minor = 0;
    let mut b = Blimp::new(c, RamFlash::new());
    let mut st = Station::new(1);
    let other = Mac([2, 9, 9, 9, 9, 9]);
    // StationHello is an unknown kind to it.
    let unknown = b.drops().unknown_kind;
    let hello = st.frame(BROADCAST_ID, &Body::StationHello { dongle: other });
    b.step(0, &level(), &[], &[hello]);
    assert_eq!(b.drops().unknown_kind, unknown + 1);
    // It answers the MAC the frame came from, sealed as 1.0.
    let mut q = st.unicast(Body::ParamGet {
        id: mochi_params::ids::KPZ.id(),
        bank: Bank::Active,
    });
    q.src_mac = Mac([2, 7, 7, 7, 7, 7]);
    let out = b.step(5, &level(), &[], &[q]);
    let f = out.radio_out.first().expect("an answer");
    assert_eq!(f.dst, Mac([2, 7, 7, 7, 7, 7]));
    assert_eq!(f.data[0], 0x10);
    assert!(open(&st.key, &f.data).is_ok());
    // A current brain answers broadcast until a StationHello names the dongle.
    let mut b = Blimp::new(config(), RamFlash::new());
    let mut st = Station::new(1);
    let out = b.step(0, &level(), &[], &[st.unicast(Body::Stop)]);
    let f = out.radio_out.first().expect("an answer");
    assert_eq!(
        (f.dst, f.data[0]),
        (Mac::BROADCAST, mochi_proto::version::PROTO_BYTE)
    );
}

// ---- batched parameters (protocol 1.2) ----------------------------------------------------

extern crate std;
use mochi_proto::radio::{MAX_PARAM_BATCH, ParamPair};
use std::vec::Vec;

/// A value for `d` other than its default and inside its range.
fn other_value(d: &mochi_params::ParamDef) -> Value {
    match (d.default, d.max, d.min) {
        (Value::Bool(b), _, _) => Value::Bool(!b),
        (Value::I32(x), Value::I32(hi), Value::I32(lo)) => {
            Value::I32(if x < hi { x + 1 } else { lo })
        }
        (Value::F32(x), Value::F32(hi), Value::F32(lo)) => {
            Value::F32(if x < hi { (x + hi) / 2.0 } else { lo })
        }
        (v, _, _) => v,
    }
}

fn batch(txn: u16, first: u16, entries: &[(u16, Value)]) -> Body {
    Body::ParamSetBatch(ParamSetBatch {
        txn,
        first,
        entries: entries
            .iter()
            .map(|&(id, value)| ParamPair { id, value })
            .collect(),
        commit: None,
    })
}

/// A batch that asks for the commit of the bank whose hash is `expect`.
fn batch_commit(txn: u16, first: u16, entries: &[(u16, Value)], expect: u32) -> Body {
    match batch(txn, first, entries) {
        Body::ParamSetBatch(mut b) => {
            b.commit = Some(expect);
            Body::ParamSetBatch(b)
        }
        other => other,
    }
}

fn only_result(got: &[Body]) -> ParamBatchResult {
    match got {
        [Body::ParamBatchResult(r)] => r.clone(),
        other => panic!("expected one ParamBatchResult, got {other:?}"),
    }
}

#[test]
fn the_whole_table_in_several_batches_reaches_the_active_bank_with_its_hash() {
    let mut r = Rig::armed();
    let defaults = Params::defaults();
    let mut want = defaults.clone();
    let all: Vec<(u16, Value)> = mochi_params::TABLE
        .iter()
        .filter(|d| d.flags & param_flags::READ_ONLY == 0)
        .map(|d| (d.id, other_value(d)))
        .collect();
    for &(id, v) in &all {
        want.set(id, v).unwrap();
    }
    let chunks: Vec<&[(u16, Value)]> = all.chunks(MAX_PARAM_BATCH).collect();
    assert!(chunks.len() > 1, "the table spans several frames");
    for (k, c) in chunks.iter().enumerate() {
        let first = (k * MAX_PARAM_BATCH) as u16;
        let got = only_result(&r.send(batch(4, first, c)));
        assert_eq!(
            (got.txn, got.first, got.result, got.failed),
            (4, first, ParamResult::Ok, None)
        );
        assert_eq!(usize::from(got.count), c.len());
        let before: Vec<Value> = c.iter().map(|&(id, _)| defaults.get(id).unwrap()).collect();
        assert_eq!(
            got.previous.as_slice(),
            before.as_slice(),
            "previous values, in order"
        );
        assert_eq!(got.active_hash, r.b.params().hash());
    }
    assert_eq!(r.b.params(), &want);
    assert_eq!(
        r.b.params().hash(),
        want.hash(),
        "the station can predict the hash"
    );
    // The brain acts on the values at once (tuning follows the active bank).
    assert_eq!(
        r.b.tuning().control.height.kp,
        want.f32(mochi_params::ids::KPZ)
    );
}

#[test]
fn the_last_batch_commits_only_the_bank_the_station_expects() {
    let mut r = Rig::armed();
    let stored = r.b.stored_params().clone();
    let kpz = mochi_params::ids::KPZ.id();
    let kiz = mochi_params::ids::KIZ.id();
    let mut want = r.b.params().clone();
    want.set(kpz, Value::F32(1.5)).unwrap();
    want.set(kiz, Value::F32(0.25)).unwrap();
    // The first batch was lost: the bank after the last one is not the expected one, so
    // nothing is stored.
    let got = only_result(&r.send(batch_commit(5, 1, &[(kiz, Value::F32(0.25))], want.hash())));
    assert_eq!((got.result, got.commit), (ParamResult::Ok, None));
    assert_ne!(got.active_hash, want.hash());
    assert_eq!(r.b.stored_params(), &stored, "nothing stored");
    // Every batch arrived: the bank is the expected one and is stored.
    only_result(&r.send(batch(6, 0, &[(kpz, Value::F32(1.5))])));
    let got = only_result(&r.send(batch_commit(6, 1, &[(kiz, Value::F32(0.25))], want.hash())));
    assert_eq!(
        (got.result, got.commit, got.active_hash),
        (ParamResult::Ok, Some(ParamResult::Ok), want.hash())
    );
    assert_eq!(r.b.stored_params(), &want);
    // In flight the values apply but the commit is refused: active, not stored.
    r.send(Body::SetMode(Mode::Auto));
    let mut next = want.clone();
    next.set(kpz, Value::F32(2.0)).unwrap();
    let got = only_result(&r.send(batch_commit(7, 0, &[(kpz, Value::F32(2.0))], next.hash())));
    assert_eq!(
        (got.result, got.commit),
        (ParamResult::Ok, Some(ParamResult::NotSafe))
    );
    assert_eq!(r.b.params(), &next);
    assert_eq!(r.b.stored_params(), &want);
}

#[test]
fn a_batch_with_one_bad_value_applies_nothing_and_names_it() {
    let mut r = Rig::armed();
    let kpz = mochi_params::ids::KPZ.id();
    let mixer = mochi_params::ids::MIXER.id();
    let before = r.b.params().clone();
    let cases = [
        ((kpz, Value::F32(1e6)), ParamResult::OutOfRange),
        ((kpz, Value::I32(1)), ParamResult::WrongType),
        ((9999, Value::I32(1)), ParamResult::UnknownId),
        ((kpz, Value::F32(f32::NAN)), ParamResult::OutOfRange),
    ];
    for (bad, why) in cases {
        let got = only_result(&r.send(batch(
            1,
            0,
            &[(mixer, Value::I32(0)), bad, (kpz, Value::F32(1.5))],
        )));
        assert_eq!((got.result, got.failed), (why, Some(bad.0)), "{bad:?}");
        assert!(got.previous.is_empty());
        assert_eq!(got.active_hash, before.hash());
        assert_eq!(
            r.b.params(),
            &before,
            "nothing of a refused batch is applied"
        );
    }
    // Positive control: the same batch without the bad value applies.
    let got = only_result(&r.send(batch(
        2,
        0,
        &[(mixer, Value::I32(0)), (kpz, Value::F32(1.5))],
    )));
    assert_eq!(got.result, ParamResult::Ok);
    assert_eq!(r.b.params().f32(mochi_params::ids::KPZ), 1.5);
    assert_eq!(r.b.params().i32(mochi_params::ids::MIXER), 0);
}

#[test]
fn a_batch_with_a_safe_only_parameter_is_refused_whole_in_flight() {
    let mut r = Rig::armed();
    let kpz = mochi_params::ids::KPZ.id();
    let mixer = mochi_params::ids::MIXER.id();
    r.send(Body::SetMode(Mode::Auto));
    let before = r.b.params().clone();
    let b = [(kpz, Value::F32(1.5)), (mixer, Value::I32(0))];
    let got = only_result(&r.send(batch(7, 0, &b)));
    assert_eq!(
        (got.result, got.failed),
        (ParamResult::NotSafe, Some(mixer))
    );
    assert_eq!(r.b.params(), &before, "the first value did not stay active");
    r.send(Body::Stop);
    let got = only_result(&r.send(batch(8, 0, &b)));
    assert_eq!(got.result, ParamResult::Ok);
    assert_eq!(r.b.params().f32(mochi_params::ids::KPZ), 1.5);
}

#[test]
fn a_retransmitted_batch_gets_its_first_result_and_is_not_applied_again() {
    let mut r = Rig::armed();
    let kpz = mochi_params::ids::KPZ.id();
    let mut buf = [0u8; MAX_RADIO_FRAME];
    let (e, c) = r.st.tx.take().unwrap();
    let mut h = Header::new(SWARM, STATION_ID, ID, e, c);
    h.seq = r.st.peer.next_seq();
    let body = batch(3, 0, &[(kpz, Value::F32(1.5))]);
    let mut frame = |st: &mut Station, h: &Header| {
        let n = seal(&st.key, h, &body, &mut buf).unwrap();
        RadioRx {
            src_mac: DONGLE,
            data: heapless::Vec::from_slice(&buf[..n]).unwrap(),
            rssi: 0,
        }
    };
    let f = frame(&mut r.st, &h);
    let out = r.step(&[f]);
    let first = only_result(&r.st.read(&out));
    assert_eq!(first.previous.as_slice(), &[Value::F32(0.9)]);
    // Another client's value lands between the original and its retransmission.
    r.send(Body::ParamSet {
        id: kpz,
        value: Value::F32(2.0),
    });
    h.counter = r.st.tx.take().unwrap().1;
    let f = frame(&mut r.st, &h);
    let out = r.step(&[f]);
    assert_eq!(
        only_result(&r.st.read(&out)),
        first,
        "the first answer, again"
    );
    assert_eq!(
        r.b.params().f32(mochi_params::ids::KPZ),
        2.0,
        "not applied twice"
    );
    assert_eq!(r.b.drops().duplicates, 1);
}

#[test]
fn param_read_gives_a_bank_by_position_with_its_hash() {
    let mut r = Rig::armed();
    let kpz = mochi_params::ids::KPZ.id();
    r.send(Body::ParamSet {
        id: kpz,
        value: Value::F32(1.5),
    });
    for bank in [Bank::Active, Bank::Stored, Bank::Default] {
        let mut values = Vec::new();
        let mut hash = None;
        while values.len() < COUNT {
            let got = r.send(Body::ParamRead(ParamRead {
                bank,
                first: values.len() as u16,
                count: u8::MAX,
            }));
            let [Body::ParamValues(v)] = got.as_slice() else {
                panic!("expected ParamValues, got {got:?}");
            };
            assert_eq!(
                (v.bank, usize::from(v.first), usize::from(v.table_len)),
                (bank, values.len(), COUNT)
            );
            assert!(!v.values.is_empty());
            values.extend(v.values.iter().copied());
            hash = Some(v.hash);
        }
        let want = match bank {
            Bank::Active => r.b.params().clone(),
            Bank::Stored => r.b.stored_params().clone(),
            Bank::Default => Params::defaults(),
        };
        let want_values: Vec<Value> = want.iter().map(|(_, v)| v).collect();
        assert_eq!(values, want_values, "{bank:?}");
        assert_eq!(hash, Some(want.hash()), "{bank:?}");
    }
    // Past the end of the table: no values, still the table length.
    let got = r.send(Body::ParamRead(ParamRead {
        bank: Bank::Active,
        first: COUNT as u16,
        count: 10,
    }));
    assert!(matches!(got.as_slice(), [Body::ParamValues(v)] if v.values.is_empty()));
}

#[test]
fn a_brain_of_minor_1_skips_batches_and_answers_single_parameters() {
    let mut c = config();
    c.proto_minor = 1;
    let mut b = Blimp::new(c, RamFlash::new());
    let mut st = Station::new(1);
    let kpz = mochi_params::ids::KPZ.id();
    let unknown = b.drops().unknown_kind;
    let out = b.step(
        0,
        &level(),
        &[],
        &[st.unicast(batch(1, 0, &[(kpz, Value::F32(1.5))]))],
    );
    assert_eq!(b.drops().unknown_kind, unknown + 1);
    for f in &out.radio_out {
        let (_, body) = open(&st.key, &f.data).unwrap();
        assert!(
            !matches!(body, Body::ParamBatchResult(_) | Body::Ack),
            "no answer to a kind it does not know: {body:?}"
        );
    }
    assert_eq!(b.params().f32(mochi_params::ids::KPZ), 0.9);
    let out = b.step(
        5,
        &level(),
        &[],
        &[st.unicast(Body::ParamSet {
            id: kpz,
            value: Value::F32(1.5),
        })],
    );
    let answers: Vec<(Header, Body)> = out
        .radio_out
        .iter()
        .map(|f| open(&st.key, &f.data).unwrap())
        .collect();
    assert!(
        answers.iter().all(|(h, _)| h.proto == 0x11),
        "sealed as 1.1"
    );
    assert!(answers.iter().any(|(_, b)| matches!(
        b,
        Body::ParamValue {
            result: ParamResult::Ok,
            ..
        }
    )));
    assert_eq!(b.params().f32(mochi_params::ids::KPZ), 1.5);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// Any batch is all or nothing, and a refusal names the first entry that a single
    /// `ParamSet` on the same bank would refuse.
    #[test]
    fn any_batch_is_all_or_nothing(
        picks in proptest::collection::vec((0usize..COUNT + 4, proptest::prelude::any::<i32>(), proptest::prelude::any::<bool>(), 0u8..3), 0..=MAX_PARAM_BATCH),
        flying in proptest::prelude::any::<bool>(),
    ) {
        let mut r = Rig::armed();
        if flying {
            r.send(Body::SetMode(Mode::Auto));
        }
        let safe = !flying;
        let entries: Vec<(u16, Value)> = picks
            .iter()
            .map(|&(i, x, b, ty)| {
                let id = mochi_params::TABLE.get(i).map_or(9000 + i as u16, |d| d.id);
                let v = match ty {
                    0 => Value::Bool(b),
                    1 => Value::I32(x % 50),
                    _ => Value::F32((x % 2000) as f32 / 100.0),
                };
                (id, v)
            })
            .collect();
        let before = r.b.params().clone();
        let mut model = before.clone();
        let mut refusal = None;
        for &(id, v) in &entries {
            let res = set_checked(&mut model, id, v, safe);
            if res != ParamResult::Ok {
                refusal = Some((res, id));
                break;
            }
        }
        let got = only_result(&r.send(batch(1, 0, &entries)));
        match refusal {
            Some((res, id)) => {
                proptest::prop_assert_eq!((got.result, got.failed), (res, Some(id)));
                proptest::prop_assert_eq!(r.b.params(), &before);
            }
            None => {
                proptest::prop_assert_eq!(got.result, ParamResult::Ok);
                proptest::prop_assert_eq!(r.b.params(), &model);
                proptest::prop_assert_eq!(got.active_hash, model.hash());
            }
        }
    }
}

#[test]
fn a_report_schedule_starts_at_the_blimps_first_step_whatever_the_clock_reads() {
    // Two blimps whose first steps are 300 ms apart on one clock: their heartbeats (2 Hz)
    // keep that offset instead of falling into step at the clock's 500 ms marks.
    let fires = |boot: u64| -> Vec<u64> {
        let mut p = Periodic::new(2);
        (boot..boot + 1600)
            .step_by(5)
            .filter(|t| p.due(*t))
            .collect()
    };
    assert_eq!(fires(0), [0, 500, 1000, 1500]);
    assert_eq!(fires(300), [300, 800, 1300, 1800]);
    // A step that comes late (a stalled loop) moves the schedule instead of bursting to catch up.
    let mut p = Periodic::new(2);
    assert!(p.due(100));
    assert!(p.due(1700));
    assert!(!p.due(1800));
    assert!(p.due(2200));
}
