//! Per-blimp link capabilities: blimps reached through an original MochiSwarm transceiver
//! (no lease, no confirmations, one telemetry slot at ≤ 3 Hz, no parameter read-back) are
//! marked in their row, the focus pane lists what their link cannot do, and the parameters
//! pane says read-back is unavailable instead of showing values it cannot know.

#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use crossterm::event::KeyCode;
use mochi_api::types::*;
use mochi_tui::app::{Pane, StationMsg, link_limits};
use mochi_tui::conn::ConnState;
use mochi_tui::{App, Request, fake};
use serde_json::json;

/// A console on 8 blimps, the last 3 on a legacy link (rows 6–8), row `sel` (1-based) selected.
fn mixed(sel: usize) -> App {
    let mut a = App::new();
    a.on_station(StationMsg::Conn(ConnState::Connected), 0);
    a.on_station(
        StationMsg::Info(StationInfo {
            client: ME.into(),
            ..Default::default()
        }),
        0,
    );
    a.on_station(
        StationMsg::Snapshot(Box::new(fake::fake_mixed_snapshot(8, 3, T))),
        0,
    );
    for e in fake::fake_events(8, T) {
        a.on_station(StationMsg::Event(e), 0);
    }
    key(&mut a, KeyCode::Char(char::from(b'0' + sel as u8)));
    key(&mut a, KeyCode::Enter);
    let series = fake::fake_series(sel - 1, T, 60_000);
    a.on_station(
        StationMsg::Reply {
            req: Request::Series {
                blimp: fake::fake_mac(sel - 1),
                since_ms: 0,
            },
            result: Ok(serde_json::to_value(series).unwrap()),
        },
        0,
    );
    a
}

fn row<'a>(screen: &'a str, name: &str) -> &'a str {
    screen
        .lines()
        .find(|l| l.contains(name) && !l.contains("02:4d"))
        .unwrap_or("")
}

#[test]
fn the_limits_of_a_legacy_link_in_words() {
    let legacy = link_limits(&fake::legacy_capabilities());
    assert_eq!(
        legacy,
        vec![
            "no lease",
            "no confirmations",
            "one telemetry slot ≤ 3 Hz",
            "no parameter read-back"
        ]
    );
    let native = fake::fake_snapshot(1, 0).links[0].capabilities;
    assert!(
        link_limits(&native).is_empty(),
        "a native link can do it all"
    );
    let replay = fake::fake_replay_snapshot(1, 0).links[0].capabilities;
    assert!(
        link_limits(&replay).is_empty(),
        "a replay's limits are its timeline bar's"
    );
}

#[test]
fn legacy_blimps_are_marked_in_their_rows_and_their_limits_listed() {
    let a = mixed(6);
    let s = render(&a, 80, 24);
    for name in ["orig-01", "orig-02", "orig-03"] {
        let r = row(&s, name);
        assert!(
            r.contains("~legacy"),
            "{name}: cannot confirm, no lease: {r}"
        );
        assert!(r.contains("n/a"), "{name}: no parameter hashes: {r}");
    }
    for name in ["blimp-01", "blimp-02", "blimp-05"] {
        assert!(!row(&s, name).contains('~'), "{name} is on a native link");
    }
    assert!(
        s.contains("link: no lease · no confirm · 1 telemetry slot ≤ 3 Hz · no param read-back"),
        "{s}"
    );
    insta::assert_snapshot!(s);
    // A native blimp in focus: no limits line.
    let a = mixed(2);
    assert!(!render(&a, 80, 24).contains("link: no"));
}

#[test]
fn legacy_focus_on_a_large_terminal_in_full_words() {
    let a = mixed(6);
    let s = render(&a, 160, 48);
    assert!(
        s.contains(
            "no lease · no confirmations · one telemetry slot ≤ 3 Hz · no parameter read-back"
        ),
        "{s}"
    );
    assert!(
        s.contains("link limits (legacy:ttyUSB0):"),
        "which link, when there are several: {s}"
    );
    insta::assert_snapshot!(s);
}

#[test]
fn the_parameters_pane_says_read_back_is_unavailable() {
    let mut a = mixed(6);
    let reqs = key(&mut a, KeyCode::Tab);
    assert_eq!(a.view.pane, Pane::Params);
    assert_eq!(
        reqs,
        vec![Request::ParamList],
        "no param.get to a blimp that cannot answer"
    );
    reply(
        &mut a,
        Request::ParamList,
        serde_json::to_value(fake::fake_param_info()).unwrap(),
    );
    let s = render(&a, 80, 24);
    assert!(s.contains("read-back unavailable on this link"), "{s}");
    let kpz = s.lines().find(|l| l.starts_with("kpz")).unwrap();
    assert!(kpz.contains("n/a"), "no stale value: {kpz}");
    insta::assert_snapshot!(s);

    // A value can still be pushed: the original stores preferences in its flash.
    edit_param(&mut a, "1.3");
    key(&mut a, KeyCode::Char('c'));
    let reqs = key(&mut a, KeyCode::Char('y'));
    let mut values = serde_json::Map::new();
    values.insert("kpz".into(), json!(1.3));
    assert_eq!(
        reqs,
        vec![Request::ParamSet {
            blimp: fake::fake_mac(5),
            values,
            commit: true
        }]
    );

    // Back on a native blimp, values are read again.
    key(&mut a, KeyCode::Esc);
    key(&mut a, KeyCode::Tab);
    key(&mut a, KeyCode::Char('k'));
    let reqs = key(&mut a, KeyCode::Tab);
    assert_eq!(
        reqs,
        vec![Request::ParamGet {
            blimp: fake::fake_mac(4)
        }]
    );
}

#[test]
fn manual_on_a_legacy_blimp_shows_sent_not_confirmed() {
    let mut a = mixed(6);
    let mac = fake::fake_mac(5);
    assert_eq!(
        key(&mut a, KeyCode::Char('m')),
        vec![Request::TakeManual { blimp: mac.clone() }]
    );
    let reqs = reply(
        &mut a,
        Request::TakeManual { blimp: mac.clone() },
        json!({"blimp":"orig-01","confirmed":false,"attempts":1,"elapsed_ms":0,
               "detail":"sent; this link cannot confirm"}),
    );
    assert!(
        matches!(reqs.as_slice(), [Request::ManualInput(_)]),
        "driving starts: {reqs:?}"
    );
    let st = a.current_status().unwrap().text.clone();
    assert!(
        st.contains("cannot confirm") && st.contains("no lease"),
        "{st}"
    );
    // The station's snapshot: our lease, never confirmed; the mode as last sent.
    let mut snap = fake::fake_mixed_snapshot(8, 3, T);
    let b = &mut snap.blimps[5];
    b.mode = Some("manual".into());
    b.lease = Some(LeaseView {
        holder: ME.into(),
        input_age_ms: 40,
        confirmed: false,
    });
    a.on_station(StationMsg::Snapshot(Box::new(snap)), 0);
    key(&mut a, KeyCode::Char('+'));
    a.view.status = None;
    let s = render(&a, 80, 24);
    let r = row(&s, "orig-01");
    assert!(r.contains("you ~"), "held, cannot be confirmed: {r}");
    assert!(
        r.contains("manual~"),
        "the mode was sent, not confirmed: {r}"
    );
    insta::assert_snapshot!(s);

    // A mode switch answered unconfirmed is "sent", not a failure.
    let reqs = key(&mut a, KeyCode::Char('a'));
    assert_eq!(
        reqs,
        vec![Request::Release {
            blimp: mac.clone(),
            mode: "auto".into()
        }]
    );
    reply(
        &mut a,
        Request::Release {
            blimp: mac,
            mode: "auto".into(),
        },
        json!({"blimp":"orig-01","confirmed":false,"attempts":1,"elapsed_ms":0,
               "detail":"sent; this link cannot confirm"}),
    );
    let st = a.current_status().unwrap();
    assert_eq!(st.text, "orig-01: mode auto sent; this link cannot confirm");
    assert_eq!(st.level, mochi_tui::app::Level::Info);
}

#[test]
fn a_station_with_only_a_legacy_link() {
    let mut a = App::new();
    a.on_station(StationMsg::Conn(ConnState::Connected), 0);
    a.on_station(
        StationMsg::Snapshot(Box::new(fake::fake_legacy_snapshot(2, T))),
        0,
    );
    let s = render(&a, 80, 24);
    assert!(row(&s, "orig-01").contains("~legacy"));
    assert!(row(&s, "orig-02").contains("~legacy"));
    assert!(s.contains("link: no lease"));
    assert!(a.can_transmit(), "a legacy link transmits");
    assert!(!a.is_replay());
}
