#![allow(clippy::unwrap_used)]
//! The legacy driver under the real mochi station, over an in-memory duplex to the byte-exact
//! fake transceiver and fake original blimps: blimps listed with telemetry and honest
//! capabilities, parameters pushed, modes switched as the original does.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use mochi_legacy::codec::{LegacyTelemetry, PrefValue};
use mochi_legacy::driver::{LegacyLink, LegacyOptions, blimps_from_roster};
use mochi_legacy::fake::{FakeBlimp, FakeRig, FakeTransceiver, serve};
use mochi_params::ids;
use mochi_proto::ids::Mac;
use mochi_proto::radio::{ManualInputs, Mode, Value};
use mochi_station::config::{Member, Roster};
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
            "/../config/legacy.toml"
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
