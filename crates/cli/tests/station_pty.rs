//! The station's native driver against the twin on a real pseudo-terminal
//! (`mochi sim --pty`), driven through the station's API like any client.

mod station_common;

use mochi_api::methods::{ParamGetParams, ParamSetParams};
use mochi_api::{Client, Outcome, SwarmSnapshot};
use nix::sys::signal::Signal;
use station_common::{Proc, SimPty, sim_pty, wait_for};

/// The twin on a pty and a station on it (`--no-record`).
struct Rig {
    pty: SimPty,
    _station: Proc,
}

fn start(n: usize, sim_extra: &[&str]) -> Rig {
    let pty = sim_pty(n, 3, sim_extra);
    let station = pty.station(["--no-record"]);
    Rig {
        pty,
        _station: station,
    }
}

async fn connect(r: &Rig) -> Client {
    station_common::connect(&r.pty.socket, "pty-test").await
}

fn ready(s: &SwarmSnapshot, n: usize) -> bool {
    s.blimps.len() == n
        && s.blimps.iter().all(|b| {
            b.online
                && b.telemetry.is_some()
                && !matches!(
                    b.state.map(|s| s.as_str()),
                    None | Some("booting") | Some("arming")
                )
        })
}

fn kpz(v: f32) -> ParamSetParams {
    let mut values = serde_json::Map::new();
    values.insert("kpz".into(), serde_json::json!(v));
    ParamSetParams {
        blimps: vec!["all".into()],
        values,
        commit: true,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twelve_blimps_over_a_pty_push_manual_stop_and_estop_confirmed() {
    let r = start(12, &[]);
    let c = connect(&r).await;
    wait_for(&c, 30, "12 blimps up with telemetry", |s| ready(s, 12)).await;
    let rep = c.param_set(&kpz(1.1)).await.expect("push");
    assert_eq!(rep.results.len(), 12);
    assert!(
        rep.results.iter().all(|x| x.outcome == Outcome::Committed),
        "{rep:#?}"
    );
    let take = c.take_manual("mochi-03").await.expect("take");
    assert!(take.confirmed, "{take:?}");
    wait_for(&c, 5, "mochi-03 reports manual", |s| {
        s.blimps[2].mode == Some(mochi_api::Mode::Manual)
    })
    .await;
    let rel = c
        .release_manual("mochi-03", Some(mochi_api::Mode::Stop))
        .await
        .expect("release");
    assert!(rel.confirmed);
    let stop = c.stop("mochi-04").await.expect("stop");
    assert!(stop.iter().all(|r| r.confirmed) && stop.len() == 1);
    let e = c.estop_all().await.expect("estop");
    assert_eq!(e.confirmed.len(), 12, "{e:?}");
    assert!(e.unreachable.is_empty());
    let rel = c.estop_release().await.expect("estop release");
    assert!(rel.iter().all(|x| x.confirmed), "{rel:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_push_through_30_percent_loss_duplication_and_reordering_is_never_wrong() {
    let r = start(6, &["--loss", "0.3", "--dup", "0.1", "--reorder", "0.1"]);
    let c = connect(&r).await;
    wait_for(&c, 40, "6 blimps up", |s| ready(s, 6)).await;
    let rep = c.param_set(&kpz(1.3)).await.expect("push");
    assert_eq!(rep.results.len(), 6);
    for x in &rep.results {
        assert!(
            matches!(x.outcome, Outcome::Committed | Outcome::Failed),
            "{x:?}"
        );
        if x.outcome == Outcome::Failed {
            assert!(x.reason.is_some(), "a failure is named: {x:?}");
            continue;
        }
        // Committed: read it back (through the same lossy air) — it must be the pushed value.
        let got = c
            .call::<mochi_api::methods::ParamGet>(&ParamGetParams {
                blimps: vec![x.blimp.clone()],
                names: Some(vec!["kpz".into()]),
            })
            .await
            .expect("get");
        if got[0].error.is_none() {
            assert_eq!(
                got[0].entries[0].stored,
                Some(serde_json::json!(1.3)),
                "{x:?}"
            );
            assert_eq!(
                got[0].entries[0].active,
                Some(serde_json::json!(1.3)),
                "{x:?}"
            );
        }
    }
    assert!(
        rep.results
            .iter()
            .filter(|x| x.outcome == Outcome::Committed)
            .count()
            >= 3,
        "{rep:#?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ten_unplugs_each_reconnect_with_state_kept() {
    let r = start(4, &[]);
    let c = connect(&r).await;
    wait_for(&c, 30, "4 blimps up", |s| ready(s, 4)).await;
    let take = c.take_manual("mochi-02").await.expect("take");
    assert!(take.confirmed);
    for k in 0..10u32 {
        r.pty.sim.signal(Signal::SIGUSR1);
        let s = wait_for(&c, 15, "reconnected", |s| {
            s.links[0].connects >= k + 2 && s.links[0].state == "up"
        })
        .await;
        assert_eq!(s.blimps.len(), 4);
    }
    let s = wait_for(&c, 10, "all blimps heard again", |s| {
        s.blimps.iter().all(|b| b.online)
    })
    .await;
    assert_eq!(
        s.blimps[1].lease.as_ref().map(|l| l.holder.as_str()),
        Some("pty-test"),
        "the lease survived"
    );
    wait_for(&c, 5, "mochi-02 still in manual", |s| {
        s.blimps[1].mode == Some(mochi_api::Mode::Manual)
    })
    .await;
    let ev: Vec<mochi_api::Event> = c
        .call::<mochi_api::methods::Events>(&mochi_api::methods::EventsParams { since_ms: 0 })
        .await
        .expect("events");
    assert!(ev.iter().filter(|e| e.kind == "link_down").count() >= 10);
}
