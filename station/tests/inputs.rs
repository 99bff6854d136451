#![allow(clippy::unwrap_used)]
//! Bad inputs over the API: `roster.add` with names selectors cannot tell apart, beside the
//! valid name that still works.

mod common;

use std::time::Duration;

use mochi_api::methods as m;
use mochi_api::{Client, ClientError, codes};
use mochi_proto::auth::Key;
use mochi_station::fake::{FakeOptions, fake_mac};
use mochi_station::native::NativeOptions;
use mochi_station::{Station, StationOptions, server};

#[tokio::test]
async fn roster_add_refuses_names_selectors_cannot_tell_apart() {
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("station.sock");
    // Three fake blimps, two in the roster: the third is heard as unknown.
    let key = Key::new([7; 32]);
    let (link, _swarm) =
        common::fake_link(3, &key, 5, FakeOptions::default(), NativeOptions::default());
    let station = Station::spawn(
        StationOptions::new(common::roster(2, common::short_name), 5),
        Box::new(link),
    );
    let listener = mochi_station::socket::bind(&socket).await.unwrap();
    let srv = server::serve(station.handle.clone(), listener, socket.clone());
    let (c, _n) = Client::connect(&socket).await.unwrap();
    c.hello("t").await.unwrap();
    let mac = fake_mac(3).to_string();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    while !c
        .snapshot()
        .await
        .unwrap()
        .blimps
        .iter()
        .any(|b| b.mac == mac)
    {
        assert!(
            tokio::time::Instant::now() < deadline,
            "blimp 3 never heard"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    for bad in [
        "all",
        "3",
        "a,b",
        "bell\u{7}",
        "new\nline",
        "",
        "b1",
        "02:00:00:00:00:07",
    ] {
        match c
            .call::<m::RosterAdd>(&m::RosterAddParams {
                mac: mac.clone(),
                name: Some(bad.into()),
            })
            .await
        {
            Err(ClientError::Rpc(e)) => {
                assert_eq!(e.code, codes::INVALID_PARAMS, "{bad:?}: {e}");
                assert!(e.message.contains("name"), "{bad:?}: {}", e.message);
            }
            other => panic!("{bad:?} accepted: {other:?}"),
        }
    }
    assert_eq!(
        c.call::<m::RosterList>(&m::NoParams {})
            .await
            .unwrap()
            .len(),
        2,
        "nothing was added"
    );
    // Positive control: a valid name adopts the blimp, which is then selectable by it.
    let e = c
        .call::<m::RosterAdd>(&m::RosterAddParams {
            mac: mac.clone(),
            name: Some("newbie".into()),
        })
        .await
        .unwrap();
    assert_eq!(e.name, "newbie");
    assert_eq!(
        c.call::<m::RosterList>(&m::NoParams {})
            .await
            .unwrap()
            .len(),
        3
    );
    srv.abort();
    station.shutdown();
}
