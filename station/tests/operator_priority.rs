#![allow(clippy::unwrap_used)]
//! The operator ahead of everyone: with the swarm state's request queue full of other
//! clients' requests, the operator's Manual and e-stop reach the blimps next, and their
//! confirmations (link input) are not held behind the queue either; every queued request is
//! still answered.

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use mochi_proto::auth::Key;
use mochi_proto::radio::{FlightState, Mode};
use mochi_station::fake::FakeOptions;
use mochi_station::native::NativeOptions;
use mochi_station::station::CMD_CAP;
use mochi_station::swarm::{ClientId, Command};
use mochi_station::{Station, StationHandle, StationOptions};
use tokio::sync::mpsc;

async fn client(h: &StationHandle) -> (ClientId, mpsc::Receiver<mochi_api::rpc::Notification>) {
    let (tx, rx) = mpsc::channel(64);
    (h.register(tx).await, rx)
}

async fn wait_online(h: &StationHandle, c: ClientId, n: usize) {
    for _ in 0..500 {
        let v = h.request(c, Command::Snapshot).await.unwrap();
        let online = v["blimps"]
            .as_array()
            .map(|b| b.iter().filter(|b| b["online"] == true).count())
            .unwrap_or(0);
        if online >= n {
            return;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("{n} blimps did not come online");
}

/// Queues `n` snapshot requests of `c` (each a task waiting for its answer). `answered`
/// counts the answers, `ahead` those answered before `reached` says the operator's frame
/// reached the blimps.
fn flood(
    h: &StationHandle,
    c: ClientId,
    n: usize,
    answered: &Arc<AtomicUsize>,
    ahead: &Arc<AtomicUsize>,
    reached: impl Fn() -> bool + Clone + Send + 'static,
) {
    for _ in 0..n {
        let h = h.clone();
        let answered = answered.clone();
        let ahead = ahead.clone();
        let reached = reached.clone();
        tokio::spawn(async move {
            if h.request(c, Command::Snapshot).await.is_ok() {
                answered.fetch_add(1, Ordering::Relaxed);
                if !reached() {
                    ahead.fetch_add(1, Ordering::Relaxed);
                }
            }
        });
    }
}

/// Lets the flood's tasks run until the request queue holds them (the state task serves at
/// most a coop budget of them per wake-up).
async fn fill() {
    for _ in 0..4 {
        tokio::task::yield_now().await;
    }
}

#[tokio::test(flavor = "current_thread")]
async fn the_operators_manual_and_estop_go_ahead_of_a_full_request_queue() {
    let key = Key::new([7; 32]);
    let (link, swarm) =
        common::fake_link(4, &key, 5, FakeOptions::default(), NativeOptions::default());
    let station = Station::spawn(
        StationOptions::new(common::roster(4, common::short_name), 5),
        Box::new(link),
    );
    let h = station.handle.clone();
    let (script, _n1) = client(&h).await;
    let (operator, _n2) = client(&h).await;
    wait_online(&h, script, 4).await;

    // Positive control: with nothing queued, Manual is confirmed.
    let v = h
        .request(operator, Command::ManualTake { blimp: "b1".into() })
        .await
        .unwrap();
    assert_eq!(v["confirmed"], true, "{v}");
    let v = h
        .request(
            operator,
            Command::ManualRelease {
                blimp: "b1".into(),
                mode: Mode::Auto,
            },
        )
        .await
        .unwrap();
    assert_eq!(v["confirmed"], true, "{v}");

    // Three queues' worth of another client's requests, then the operator's Manual: it
    // reaches the blimp ahead of them, and is confirmed.
    let answered = Arc::new(AtomicUsize::new(0));
    let ahead = Arc::new(AtomicUsize::new(0));
    let sw = swarm.clone();
    let manual = move || sw.with(2, |b| b.mode == Mode::Manual).unwrap_or(false);
    flood(&h, script, 3 * CMD_CAP, &answered, &ahead, manual);
    fill().await;
    let before = answered.load(Ordering::Relaxed);
    let v = h
        .request(operator, Command::ManualTake { blimp: "b2".into() })
        .await
        .unwrap();
    let until_confirmed = answered.load(Ordering::Relaxed) - before;
    assert_eq!(v["confirmed"], true, "{v}");
    // Behind the queue, Manual would reach the blimp after at least CMD_CAP other answers,
    // and be confirmed after all 3·CMD_CAP.
    let first = ahead.swap(0, Ordering::Relaxed);
    assert!(
        first < CMD_CAP / 4,
        "{first} other requests were answered before the operator's Manual reached the blimp"
    );
    // The blimp's answer is taken ahead of the queue too (others are served meanwhile).
    println!(
        "manual: {first} answered before it reached the blimp, {until_confirmed} before it was confirmed"
    );
    assert!(
        until_confirmed < CMD_CAP / 4,
        "{until_confirmed} other requests were answered before the operator's Manual was confirmed"
    );

    // The same for the e-stop.
    let sw = swarm.clone();
    let latched = move || {
        sw.with(1, |b| b.state == FlightState::EStopped)
            .unwrap_or(false)
    };
    flood(&h, script, 3 * CMD_CAP, &answered, &ahead, latched);
    fill().await;
    let before = answered.load(Ordering::Relaxed);
    let v = h.request(operator, Command::EstopAll).await.unwrap();
    let until_confirmed = answered.load(Ordering::Relaxed) - before;
    assert_eq!(v["confirmed"].as_array().map(Vec::len), Some(4), "{v}");
    let first = ahead.load(Ordering::Relaxed);
    assert!(
        first < CMD_CAP / 4,
        "{first} other requests were answered before the operator's e-stop reached the blimps"
    );
    println!(
        "e-stop: {first} answered before it reached the blimps, {until_confirmed} before it was confirmed"
    );
    assert!(
        until_confirmed < CMD_CAP,
        "{until_confirmed} other requests were answered before every blimp confirmed the e-stop"
    );
    // Every queued request is still answered: nothing is dropped to make room.
    for _ in 0..500 {
        if answered.load(Ordering::Relaxed) == 6 * CMD_CAP {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert_eq!(answered.load(Ordering::Relaxed), 6 * CMD_CAP);
    station.shutdown();
}
