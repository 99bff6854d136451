#![allow(clippy::unwrap_used)]
//! A snapshot served many times: the `swarm.snapshot` requests between two inputs of the swarm
//! state share one serialisation of it, an input is in the next answer, and the shared text
//! is the snapshot's JSON value (numbers as `serde_json::to_value` of the snapshot has them).
//! The link is driven by hand and the clock is paused, so nothing else changes the state.

mod common;

use mochi_station::fake::fake_mac;
use mochi_station::link::{BoxFuture, Capabilities, Inbound, Link, LinkIo};
use mochi_station::station::{Reply, SnapshotJson};
use mochi_station::swarm::{ClientId, Command};
use mochi_station::{Station, StationHandle, StationOptions};
use tokio::sync::{mpsc, oneshot};

/// A link that hands its inbound channel to the test and sends nothing of its own.
struct HandLink(oneshot::Sender<mpsc::Sender<Inbound>>);

impl Link for HandLink {
    fn name(&self) -> String {
        "hand".into()
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities::default()
    }

    fn run(self: Box<Self>, mut io: LinkIo) -> BoxFuture<'static, ()> {
        Box::pin(async move {
            let _ = self.0.send(io.inbound.clone());
            while io.outbound.recv().await.is_some() {}
        })
    }
}

async fn snapshot(h: &StationHandle, me: ClientId) -> SnapshotJson {
    match h.ask(me, Command::Snapshot).await.unwrap() {
        Reply::Snapshot(j) => j,
        Reply::Value(v) => panic!("a snapshot answered as a value: {v}"),
    }
}

#[tokio::test(flavor = "current_thread", start_paused = true)]
async fn snapshots_between_two_inputs_share_one_serialisation_and_an_input_is_in_the_next() {
    let (give, take) = oneshot::channel();
    let station = Station::spawn(
        StationOptions::new(common::roster(2, common::short_name), 3),
        Box::new(HandLink(give)),
    );
    let inbound = take.await.unwrap();
    let h = station.handle.clone();
    let (notes, _keep) = mpsc::channel(4);
    let me = h.register(notes).await;

    // Three requests queued together: no input comes between them, one serialisation
    // answers all three.
    let (a, b, c) = tokio::join!(snapshot(&h, me), snapshot(&h, me), snapshot(&h, me));
    assert!(
        a.shares(&b) && b.shares(&c),
        "{} / {}",
        a.as_str(),
        b.as_str()
    );
    let before = a.to_value().unwrap();
    assert_eq!(before["blimps"][0]["battery_v"], serde_json::Value::Null);

    // An input (a battery reading of b1), then a request: its answer shows the reading.
    inbound
        .send(Inbound::Battery {
            mac: fake_mac(1),
            volts: 3.7,
        })
        .await
        .unwrap();
    let d = snapshot(&h, me).await;
    assert!(!d.shares(&c), "an answer from before the input");
    let after = d.to_value().unwrap();
    assert_eq!(after["blimps"][0]["name"], "b1");
    assert_eq!(
        after["blimps"][0]["battery_v"],
        serde_json::to_value(3.7f32).unwrap()
    );
    assert_eq!(after["blimps"][1]["battery_v"], serde_json::Value::Null);

    // The text is the JSON value of the typed snapshot: an f32 reads as the f64 it widens to
    // (3.700000047683716, not 3.7), as the snapshot's `serde_json::Value` has it.
    let typed: mochi_api::SwarmSnapshot = serde_json::from_str(d.as_str()).unwrap();
    assert_eq!(typed.blimps[0].battery_v, Some(3.7));
    assert_eq!(after, serde_json::to_value(&typed).unwrap());
    assert!(d.as_str().contains("3.700000047683716"), "{}", d.as_str());

    // `request` gives the same snapshot as a value.
    let v = h.request(me, Command::Snapshot).await.unwrap();
    assert_eq!(v, after);
    station.shutdown();
}
