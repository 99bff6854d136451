//! End to end over an in-memory duplex: the legacy driver ↔ the byte-exact fake
//! transceiver ↔ fake original blimps, through bare link channels (under the real mochi
//! station: `station/tests/legacy.rs`).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use mochi_legacy::codec::{Frame, LegacyTelemetry, PrefValue};
use mochi_legacy::driver::{LegacyBlimp, LegacyLink, LegacyOptions, legacy_capabilities};
use mochi_legacy::fake::{FakeBlimp, FakeRig, FakeTransceiver, serve};
use mochi_link::driver::{Inbound, Link, LinkDrops, LinkIo, Outbound, RadioTx};
use mochi_params::ids;
use mochi_proto::ids::Mac;
use mochi_proto::radio::{Body, Control, ManualInputs, Mode, Value};
use mochi_proto::serial::{Dest, Priority};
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
