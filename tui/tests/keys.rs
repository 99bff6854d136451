//! Key → Action → API request: what each key sends to the station, and what the station's
//! answers do to the console's Manual session.

#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use crossterm::event::{KeyCode, KeyModifiers};
use mochi_api::methods;
use mochi_api::types::*;
use mochi_tui::app::{INPUT_REPEAT_MS, StationMsg};
use mochi_tui::conn::ConnState;
use mochi_tui::{Request, fake};
use serde_json::json;

fn held(n: usize) -> mochi_tui::App {
    let mut a = app(n);
    key(&mut a, KeyCode::Char('m'));
    grant_manual(&mut a, 30);
    a
}

#[test]
fn selection_by_arrows_vim_keys_and_number() {
    let mut a = app(8);
    assert_eq!(a.view.selected, 1);
    key(&mut a, KeyCode::Up);
    key(&mut a, KeyCode::Char('k'));
    assert_eq!(a.view.selected, 0, "stops at the top");
    for _ in 0..20 {
        key(&mut a, KeyCode::Char('j'));
    }
    assert_eq!(a.view.selected, 7, "stops at the bottom");
    key(&mut a, KeyCode::Char('3'));
    let reqs = key(&mut a, KeyCode::Enter);
    assert_eq!(a.view.selected, 2);
    assert_eq!(
        a.view.selected_mac.as_deref(),
        Some(fake::fake_mac(2).as_str())
    );
    assert_eq!(
        reqs,
        vec![Request::Series {
            blimp: fake::fake_mac(2),
            since_ms: 0
        }],
        "its history is fetched"
    );
    key(&mut a, KeyCode::Char('9'));
    key(&mut a, KeyCode::Enter);
    assert_eq!(a.view.selected, 2, "no blimp 9: the selection stays");
}

#[test]
fn selection_follows_the_blimp_when_rows_move() {
    let mut a = app(8);
    snapshot(&mut a, 8, |s| s.blimps.reverse());
    assert_eq!(a.selected_blimp().unwrap().mac, fake::fake_mac(1));
}

#[test]
fn m_takes_manual_from_the_current_height_and_yaw() {
    let mut a = app(8);
    take_manual(&mut a);
    let t = a.selected_blimp().unwrap().telemetry.clone().unwrap();
    let m = a.manual.clone().unwrap();
    assert!((m.height - t.height).abs() < 0.01 && (m.yaw - t.yaw).abs() < 1e-6 && m.forward == 0.0);
    assert!(!m.granted);
    // Granted: the console sends its first input at once.
    let reqs = grant_manual(&mut a, 30);
    assert!(matches!(&reqs[..], [Request::ManualInput(p)] if p.blimp == fake::fake_mac(1)));
    assert!(a.manual.as_ref().unwrap().granted);
}

#[test]
fn driving_keys_nudge_setpoints_by_one_step_each() {
    let mut a = held(8);
    let h0 = a.manual.as_ref().unwrap().height;
    let y0 = a.manual.as_ref().unwrap().yaw;
    let input = |r: Vec<Request>| match &r[..] {
        [Request::ManualInput(p)] => p.clone(),
        other => panic!("expected one manual input, got {other:?}"),
    };
    let p = input(key(&mut a, KeyCode::Char('+')));
    assert!((p.height - (h0 + 0.1)).abs() < 0.011);
    let p = input(key(&mut a, KeyCode::Char('-')));
    assert!((p.height - h0).abs() < 0.011);
    let p = input(key(&mut a, KeyCode::Left));
    assert!((p.yaw - (y0 + 10f32.to_radians())).abs() < 1e-4);
    let p = input(key(&mut a, KeyCode::Char('.')));
    assert!((p.yaw - y0).abs() < 1e-4);
    for _ in 0..3 {
        key(&mut a, KeyCode::Char('f'));
    }
    assert!((a.manual.as_ref().unwrap().forward - 0.3).abs() < 1e-6);
    for _ in 0..30 {
        key(&mut a, KeyCode::Char('f'));
    }
    assert_eq!(
        a.manual.as_ref().unwrap().forward,
        1.0,
        "thrust is capped at 1"
    );
    let p = input(key(&mut a, KeyCode::Char(' ')));
    assert_eq!(p.forward, 0.0, "Space zeroes thrust");
    // The params of a manual.input parse as the API's type.
    let v = Request::ManualInput(p).params();
    let back: methods::ManualInputParams = serde_json::from_value(v).unwrap();
    assert_eq!(back.blimp, fake::fake_mac(1));
}

#[test]
fn driving_without_holding_sends_nothing_and_says_why() {
    let mut a = app(8);
    assert!(key(&mut a, KeyCode::Char('+')).is_empty());
    assert!(a.current_status().unwrap().text.contains("m takes"));
}

#[test]
fn held_input_repeats_on_the_tick() {
    let mut a = held(8);
    let t = a.now_ms;
    assert!(a.on_tick(t + 10).is_empty(), "just sent");
    let r = a.on_tick(t + INPUT_REPEAT_MS + 1);
    assert!(matches!(&r[..], [Request::ManualInput(_)]));
}

#[test]
fn a_hands_back_s_stops_l_lands_e_estops() {
    let mut a = held(8);
    assert_eq!(
        key(&mut a, KeyCode::Char('a')),
        vec![Request::Release {
            blimp: fake::fake_mac(1),
            mode: "auto".into()
        }]
    );
    assert!(a.manual.is_none());
    assert_eq!(
        key(&mut a, KeyCode::Char('a')),
        vec![Request::SetMode {
            blimp: fake::fake_mac(1),
            mode: "auto".into()
        }],
        "not held: a plain mode switch"
    );
    assert_eq!(
        key(&mut a, KeyCode::Char('s')),
        vec![Request::Stop {
            blimp: fake::fake_mac(1)
        }]
    );
    assert_eq!(key(&mut a, KeyCode::Char('L')), vec![Request::LandAll]);
    assert_eq!(Request::LandAll.params(), json!({"blimp": "all"}));
    assert_eq!(key(&mut a, KeyCode::Char('E')), vec![Request::EstopAll]);
    assert!(matches!(
        a.view.modal,
        Some(mochi_tui::app::Modal::EstopGrid)
    ));
    assert_eq!(
        key(&mut a, KeyCode::Char('E')),
        vec![Request::EstopAll],
        "E works over the grid too"
    );
}

#[test]
fn taking_another_blimp_hands_the_first_back() {
    let mut a = held(8);
    key(&mut a, KeyCode::Char('j'));
    let reqs = key(&mut a, KeyCode::Char('m'));
    assert_eq!(
        reqs,
        vec![
            Request::Release {
                blimp: fake::fake_mac(1),
                mode: "auto".into()
            },
            Request::TakeManual {
                blimp: fake::fake_mac(2)
            },
        ]
    );
}

#[test]
fn the_station_ending_the_lease_ends_the_session() {
    let mut a = held(8);
    snapshot(&mut a, 8, |_| {});
    assert!(
        a.manual.is_some(),
        "a snapshot older than the lease does not end it"
    );
    snapshot(&mut a, 8, |s| {
        s.blimps[1].lease = Some(LeaseView {
            holder: ME.into(),
            input_age_ms: 10,
            confirmed: true,
        })
    });
    assert!(a.manual.is_some());
    snapshot(&mut a, 8, |_| {});
    assert!(a.manual.is_none(), "lease gone from the snapshot");
    assert!(a.current_status().unwrap().text.contains("ended"));
}

#[test]
fn a_reconnection_ends_the_manual_session_and_reloads() {
    let mut a = held(8);
    let now = a.now_ms;
    a.on_station(
        StationMsg::Conn(ConnState::Reconnecting {
            attempt: 1,
            retry_ms: 200,
            error: "closed".into(),
        }),
        now,
    );
    let reqs = a.on_station(StationMsg::Conn(ConnState::Connected), now);
    assert!(a.manual.is_none());
    assert!(reqs.contains(&Request::Events { since_ms: 0 }));
    assert!(reqs.contains(&Request::Series {
        blimp: fake::fake_mac(1),
        since_ms: 0
    }));
}

#[test]
fn q_quits_at_once_when_not_holding_and_ctrl_c_too() {
    let mut a = app(8);
    key(&mut a, KeyCode::Char('q'));
    assert!(a.quit);
    let mut a = app(8);
    key_mod(&mut a, KeyCode::Char('c'), KeyModifiers::CONTROL);
    assert!(a.quit);
    let mut a = held(8);
    key(&mut a, KeyCode::Char('q'));
    assert!(!a.quit);
    key(&mut a, KeyCode::Esc);
    assert!(
        !a.quit && a.view.modal.is_none() && a.manual.is_some(),
        "Esc stays, still holding"
    );
}

#[test]
fn every_request_names_an_api_method_with_params_it_accepts() {
    let mac = fake::fake_mac(0);
    let r = Request::ParamPush {
        blimps: vec![mac.clone()],
        profile: "kpz = 1".into(),
        path: "p.toml".into(),
    };
    let p: methods::ParamPushParams = serde_json::from_value(r.params()).unwrap();
    assert!(p.commit && p.blimps == vec![mac.clone()] && r.method() == methods::name::PARAM_PUSH);
    let r = Request::ParamSet {
        blimp: mac.clone(),
        values: serde_json::Map::new(),
        commit: true,
    };
    let p: methods::ParamSetParams = serde_json::from_value(r.params()).unwrap();
    assert!(p.commit);
    let r = Request::Release {
        blimp: mac.clone(),
        mode: "auto".into(),
    };
    let p: methods::ReleaseParams = serde_json::from_value(r.params()).unwrap();
    assert_eq!(p.mode, Some(mochi_api::Mode::Auto));
    let p: methods::ConfirmParams = serde_json::from_value(Request::EstopRelease.params()).unwrap();
    assert!(p.confirm);
    let p: methods::SeriesParams = serde_json::from_value(
        Request::Series {
            blimp: mac,
            since_ms: 5,
        }
        .params(),
    )
    .unwrap();
    assert_eq!(p.since_ms, 5);
    assert!(!Request::ParamList.transmits() && Request::EstopAll.transmits());
}

#[test]
fn validation_against_type_and_bounds() {
    use mochi_tui::app::validate;
    let info = fake::fake_param_info();
    let kpz = &info[0];
    assert_eq!(validate(kpz, " 1.25 ").unwrap(), json!(1.25));
    assert!(
        validate(kpz, "-0.1")
            .unwrap_err()
            .contains("below the minimum")
    );
    assert!(
        validate(kpz, "abc")
            .unwrap_err()
            .contains("expected a number")
    );
    assert!(validate(kpz, "NaN").is_err());
    let lease = &info[3];
    assert_eq!(validate(lease, "250").unwrap(), json!(250));
    assert!(validate(lease, "2.5").unwrap_err().contains("whole number"));
    assert!(validate(lease, "50").unwrap_err().contains("below"));
    let b = &info[4];
    assert_eq!(validate(b, "true").unwrap(), json!(true));
    assert!(validate(b, "maybe").is_err());
}

#[test]
fn notifications_decode_into_station_messages() {
    use mochi_api::rpc::Notification;
    let s = fake::fake_snapshot(2, 100);
    let n = Notification::new("swarm.snapshot", json!({"subscription": 1, "snapshot": s}));
    assert_eq!(
        StationMsg::from_notification(&n),
        Some(StationMsg::Snapshot(Box::new(s)))
    );
    let e = Event {
        t_ms: 5,
        level: "info".into(),
        blimp: None,
        kind: "link_up".into(),
        message: "up".into(),
    };
    let n = Notification::new("swarm.event", json!({"subscription": 1, "event": e}));
    assert_eq!(
        StationMsg::from_notification(&n),
        Some(StationMsg::Event(e))
    );
    let p = PushProgress {
        op: 1,
        blimp: "b".into(),
        stage: "set".into(),
        done: 0,
        total: 2,
        ..Default::default()
    };
    let n = Notification::new("param.progress", serde_json::to_value(&p).unwrap());
    assert_eq!(
        StationMsg::from_notification(&n),
        Some(StationMsg::Progress(p))
    );
    assert_eq!(
        StationMsg::from_notification(&Notification::new("other", json!({}))),
        None
    );
}
