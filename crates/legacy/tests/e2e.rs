//! End to end over an in-memory duplex: the legacy driver ↔ the byte-exact fake
//! transceiver ↔ fake original blimps; once through bare link channels, once under the real
//! mochi station.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use mochi_legacy::codec::{Frame, LegacyTelemetry, PrefValue};
use mochi_legacy::driver::{
    LegacyBlimp, LegacyLink, LegacyOptions, blimps_from_roster, legacy_capabilities,
};
use mochi_legacy::fake::{FakeBlimp, FakeRig, FakeTransceiver, serve};
use mochi_params::ids;
use mochi_proto::ids::Mac;
use mochi_proto::radio::{Body, Control, ManualInputs, Mode, Value};
use mochi_proto::serial::{Dest, Priority};
use mochi_station::config::{Member, Roster};
use mochi_station::link::{Inbound, Link, LinkDrops, LinkIo, Outbound, RadioTx};
use mochi_station::swarm::{Command, ParamPlan};
use mochi_station::{Station, StationOptions};
use tokio::sync::mpsc;

const T: Mac = Mac([0x34, 0x85, 0x18, 0, 0, 0x99]);
const B1: Mac = Mac([0xdc, 0xda, 0x0c, 0, 0, 1]);
const B2: Mac = Mac([0xdc, 0xda, 0x0c, 0, 0, 2]);

fn rig() -> Arc<Mutex<FakeRig>> {
    let mut b1 = FakeBlimp::new(B1);
    // Floats with LF and CR bytes inside.
    b1.sample = LegacyTelemetry {
        height: 2.0,
        yaw: f32::from_bits(0x3e0a_0d0a),
        nicla_x: f32::from_bits(0x430a_0d00),
        nicla_y: 80.0,
        nicla_w: 30.0,
        battery: 3.9,
    };
    Arc::new(Mutex::new(FakeRig {
        transceiver: FakeTransceiver::new(T),
        blimps: vec![b1, FakeBlimp::new(B2)],
    }))
}

fn link(stream: tokio::io::DuplexStream) -> LegacyLink {
    LegacyLink::from_stream(
        "legacy:duplex".into(),
        stream,
        vec![
            LegacyBlimp { mac: B1, id: 1 },
            LegacyBlimp { mac: B2, id: 2 },
        ],
        LegacyOptions::default(),
    )
}

async fn until(what: &str, mut f: impl FnMut() -> bool) {
    for _ in 0..400 {
        if f() {
            return;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    panic!("timed out waiting for {what}");
}

#[tokio::test]
async fn the_driver_lists_maps_drives_and_pushes_over_the_fake_transceiver() {
    let rig = rig();
    let (a, b) = tokio::io::duplex(4096);
    tokio::spawn(serve(a, rig.clone(), Duration::from_millis(333)));
    let (out_tx, out_rx) = mpsc::channel(64);
    let (in_tx, mut in_rx) = mpsc::channel(256);
    let io = LinkIo {
        link: 0,
        outbound: out_rx,
        inbound: in_tx,
        drops: Arc::new(LinkDrops::default()),
    };
    let l = link(b);
    assert_eq!(l.capabilities(), legacy_capabilities());
    tokio::spawn(Box::new(l).run(io));

    // Up, then telemetry of the focus blimp, bit-exact.
    let mut up = false;
    let tel = loop {
        let ev = tokio::time::timeout(Duration::from_secs(3), in_rx.recv())
            .await
            .expect("no inbound")
            .expect("driver ended");
        match ev {
            Inbound::Up { hello, .. } => {
                up = true;
                assert_eq!(hello.mac, T, "transceiver MAC from its boot banner");
            }
            Inbound::Radio(r) => {
                if let Body::Telemetry(t) = r.body {
                    assert_eq!(r.mac, B1);
                    break t;
                }
            }
            _ => {}
        }
    };
    assert!(up);
    assert_eq!(tel.height, 2.0);
    assert_eq!(tel.yaw.to_bits(), 0x3e0a_0d0a);
    assert_eq!(tel.balloon.cx.to_bits(), 0x430a_0d00);

    // Manual driving: absolute height 3 m from 2 m → increment 0.2, fx 0.6.
    let tx = |body| {
        Outbound::Radio(RadioTx {
            dest: Dest::Unicast(B1),
            dst_id: 1,
            swarm: 0,
            priority: Priority::Manual,
            seq: 1,
            ack: 0,
            ack_bits: 0,
            tag: 0,
            body,
        })
    };
    let manual = ManualInputs {
        height_sp: 3.0,
        yaw_sp: f32::from_bits(0x3e0a_0d0a),
        fx: 0.6,
        aux: 0.0,
    };
    out_tx
        .send(tx(Body::Control(Control {
            mode: Some(Mode::Manual),
            manual,
            lease_ms: 0,
        })))
        .await
        .unwrap();
    let mut expect = [0f32; 13];
    expect[0] = 1.0;
    expect[1] = 0.6;
    expect[2] = 0.2;
    expect[6] = 1.0;
    let frame = Frame::Control(B1, expect).encode();
    until("the manual C frame", || {
        rig.lock()
            .unwrap()
            .transceiver
            .serial_in
            .windows(59)
            .any(|w| w == frame.as_slice())
    })
    .await;
    assert_eq!(rig.lock().unwrap().blimps[0].control, Some(expect));
    assert!((rig.lock().unwrap().blimps[0].z_sp - 3.0).abs() < 1e-6);

    // A preference pushed, then reloaded.
    out_tx
        .send(tx(Body::ParamSet {
            id: ids::BDEFAULT_HEIGHT.id(),
            value: Value::F32(2.5),
        }))
        .await
        .unwrap();
    until("the preference in the blimp's flash", || {
        rig.lock().unwrap().blimps[0].nvs.get("bdefault_height") == Some(&PrefValue::Float(2.5))
    })
    .await;
    until("the reload packet", || {
        rig.lock().unwrap().blimps[0].reloads == 2
    })
    .await;
    drop(out_tx); // station shut down: the driver ends
}

#[tokio::test]
async fn under_the_station_blimps_are_listed_with_telemetry_and_honest_capabilities() {
    let rig = rig();
    let (a, b) = tokio::io::duplex(4096);
    tokio::spawn(serve(a, rig.clone(), Duration::from_millis(333)));
    let mut roster = Roster::empty(0);
    for (name, id, mac) in [("b1", 1, B1), ("b2", 2, B2)] {
        roster
            .add(Member {
                name: name.into(),
                id,
                mac,
                channel: 1,
            })
            .unwrap();
    }
    let opts = LegacyOptions::load(
        Some(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/legacy.toml"
        ))),
        roster.swarm,
    )
    .unwrap();
    let l = LegacyLink::from_stream("legacy:duplex".into(), b, blimps_from_roster(&roster), opts);
    let st = Station::spawn(StationOptions::new(roster, 1), Box::new(l));
    let h = st.handle.clone();
    let _watch = h.watch(); // the station publishes snapshots while someone watches
    until("link up and b1 telemetry", || {
        let s = h.latest();
        s.links.first().is_some_and(|l| l.state == "up")
            && s.blimps
                .iter()
                .any(|b| b.name.as_deref() == Some("b1") && b.telemetry.is_some())
    })
    .await;
    let s = h.latest();
    assert_eq!(s.blimps.len(), 2, "{s:?}");
    let caps = s.links[0].capabilities;
    assert!(caps.transmit && !caps.leases && !caps.confirmations && !caps.read_back);
    let b1 = s
        .blimps
        .iter()
        .find(|b| b.name.as_deref() == Some("b1"))
        .unwrap();
    let t = b1.telemetry.as_ref().unwrap();
    assert_eq!(t.height, 2.0);
    assert_eq!(t.yaw.to_bits(), 0x3e0a_0d0a);

    // A pushed parameter reaches the original blimp's flash and is reloaded.
    let client = h.register(mpsc::channel(64).0).await;
    let h2 = h.clone();
    tokio::spawn(async move {
        let _ = h2
            .request(
                client,
                Command::Params {
                    blimps: vec!["b1".into()],
                    plan: ParamPlan::Set {
                        values: vec![(ids::KPZ.id(), Value::F32(1.3))],
                        commit: false,
                    },
                },
            )
            .await;
    });
    until("kpz in b1's flash", || {
        rig.lock().unwrap().blimps[0].nvs.get("kpz") == Some(&PrefValue::Float(1.3))
    })
    .await;
    until("the reload", || rig.lock().unwrap().blimps[0].reloads >= 2).await;

    // A mode switch goes out as the original's canned sequence (3, then 2).
    let h3 = h.clone();
    tokio::spawn(async move {
        let _ = h3
            .request(
                client,
                Command::SetMode {
                    blimp: "b1".into(),
                    mode: Mode::AutoBalloon,
                },
            )
            .await;
    });
    until("(3, …) then (2, …)", || {
        let r = rig.lock().unwrap();
        let m: Vec<f32> = r.blimps[0].controls.iter().map(|c| c[0]).collect();
        m.windows(2).any(|w| w == [3.0, 2.0])
    })
    .await;

    // Manual through the station: answered at once as sent-but-unconfirmed (the link cannot
    // confirm), then driven as the original expects: mode 1 vectors whose height increment
    // moves the original firmware's setpoint towards the console's absolute setpoint.
    let r = h
        .request(client, Command::ManualTake { blimp: "b1".into() })
        .await
        .expect("Manual is taken on a link without leases");
    assert_eq!(r["confirmed"], false, "{r}");
    assert!(
        r["detail"].as_str().unwrap().contains("cannot confirm"),
        "{r}"
    );
    h.request(
        client,
        Command::ManualInput {
            blimp: "b1".into(),
            inputs: ManualInputs {
                height_sp: 3.0,
                yaw_sp: t.yaw,
                fx: 0.2,
                aux: 0.0,
            },
        },
    )
    .await
    .expect("manual input accepted");
    until(
        "mode-1 vectors with forward thrust and a height increment",
        || {
            let r = rig.lock().unwrap();
            r.blimps[0]
                .controls
                .iter()
                .any(|c| c[0] == 1.0 && (c[1] - 0.2).abs() < 1e-6 && c[2] > 0.0)
        },
    )
    .await;
    st.shutdown();
}
