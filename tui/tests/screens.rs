//! Snapshot tests of every screen, drawn on ratatui's TestBackend from the deterministic fake
//! station. A missing or changed snapshot fails (`cargo insta review` to accept a change).

#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use crossterm::event::KeyCode;
use mochi_api::types::*;
use mochi_tui::app::StationMsg;
use mochi_tui::conn::ConnState;
use mochi_tui::{App, Request, fake};
use serde_json::json;

#[test]
fn swarm_at_80x24() {
    let a = app(8);
    insta::assert_snapshot!(render(&a, 80, 24));
}

#[test]
fn hundred_blimps_on_a_large_terminal() {
    let mut a = app(100);
    for _ in 0..40 {
        key(&mut a, KeyCode::Down);
    }
    let s = render(&a, 160, 48);
    assert!(s.contains("blimp-42"), "the selection scrolls into view");
    insta::assert_snapshot!(s);
}

#[test]
fn help_overlay() {
    let mut a = app(8);
    key(&mut a, KeyCode::Char('?'));
    insta::assert_snapshot!(render(&a, 80, 24));
}

#[test]
fn manual_requested_then_confirmed_by_the_blimp() {
    let mut a = app(8);
    take_manual(&mut a);
    let requested = render(&a, 80, 24);
    assert!(
        requested.contains("auto→manual…"),
        "the row shows the request, unconfirmed"
    );
    insta::assert_snapshot!("manual_requested", requested);

    // The station grants it; the blimp's heartbeat confirms Manual.
    grant_manual(&mut a, 38);
    snapshot(&mut a, 8, |s| {
        let b = &mut s.blimps[1];
        b.mode = Some("manual".into());
        b.state = Some("manual".into());
        b.lease = Some(LeaseView {
            holder: ME.into(),
            input_age_ms: 20,
            confirmed: true,
        });
    });
    key(&mut a, KeyCode::Char('+'));
    key(&mut a, KeyCode::Char('+'));
    key(&mut a, KeyCode::Left);
    key(&mut a, KeyCode::Char('f'));
    a.view.status = None;
    let driving = render(&a, 80, 24);
    assert!(driving.contains("you ✓"));
    insta::assert_snapshot!("manual_confirmed_driving", driving);
}

#[test]
fn second_console_is_told_who_holds_the_blimp() {
    let mut a = app(8);
    key(&mut a, KeyCode::Char('4'));
    key(&mut a, KeyCode::Enter);
    let reqs = key(&mut a, KeyCode::Char('m'));
    assert_eq!(
        reqs,
        vec![Request::TakeManual {
            blimp: fake::fake_mac(3)
        }]
    );
    let now = a.now_ms;
    a.on_station(
        StationMsg::Reply {
            req: Request::TakeManual {
                blimp: fake::fake_mac(3),
            },
            result: Err(mochi_tui::request::CallError {
                code: Some(mochi_api::codes::LEASE_HELD),
                message: "blimp-04 is held in Manual by console@lab-pc".into(),
                holder: Some("console@lab-pc".into()),
            }),
        },
        now,
    );
    assert!(a.manual.is_none());
    let s = render(&a, 80, 24);
    assert!(s.contains("held in Manual by console@lab-pc"));
    insta::assert_snapshot!(s);
}

fn params_app() -> App {
    let mut a = app(8);
    let reqs = key(&mut a, KeyCode::Tab);
    assert_eq!(
        reqs,
        vec![
            Request::ParamList,
            Request::ParamGet {
                blimp: fake::fake_mac(1)
            }
        ]
    );
    reply(
        &mut a,
        Request::ParamList,
        serde_json::to_value(fake::fake_param_info()).unwrap(),
    );
    reply(
        &mut a,
        Request::ParamGet {
            blimp: fake::fake_mac(1),
        },
        serde_json::to_value(vec![fake::fake_params(1)]).unwrap(),
    );
    a
}

#[test]
fn parameters_pane_with_a_staged_value() {
    let mut a = params_app();
    key(&mut a, KeyCode::Down);
    edit_param(&mut a, "0.9");
    assert!(a.view.modal.is_none(), "a valid value closes the editor");
    a.view.status = None;
    insta::assert_snapshot!(render(&a, 80, 24));
}

#[test]
fn parameter_edit_refuses_a_value_out_of_bounds() {
    let mut a = params_app();
    edit_param(&mut a, "7.5");
    assert!(a.staged.is_empty());
    let s = render(&a, 80, 24);
    assert!(s.contains("above the maximum 5"));
    insta::assert_snapshot!(s);
}

#[test]
fn commit_asks_then_shows_per_blimp_results() {
    let mut a = params_app();
    edit_param(&mut a, "1.5");
    assert!(
        key(&mut a, KeyCode::Char('c')).is_empty(),
        "commit asks first"
    );
    insta::assert_snapshot!("commit_confirm", render(&a, 80, 24));
    let reqs = key(&mut a, KeyCode::Char('y'));
    let mut values = serde_json::Map::new();
    values.insert("kpz".into(), json!(1.5));
    assert_eq!(
        reqs,
        vec![Request::ParamSet {
            blimp: fake::fake_mac(1),
            values: values.clone(),
            commit: true
        }]
    );
    let report = PushReport {
        results: vec![BlimpResult {
            blimp: "blimp-02".into(),
            mac: fake::fake_mac(1),
            outcome: Outcome::Committed,
            stage: "done".into(),
            reason: None,
            attempts: 2,
            stored_hash: Some("0a0b0c0e".into()),
            elapsed_ms: 410,
        }],
    };
    reply(
        &mut a,
        Request::ParamSet {
            blimp: fake::fake_mac(1),
            values,
            commit: true,
        },
        serde_json::to_value(report).unwrap(),
    );
    insta::assert_snapshot!("commit_results", render(&a, 80, 24));
}

#[test]
fn push_profile_to_marked_blimps_with_progress_and_results() {
    let dir = std::env::temp_dir().join(format!("mochi-tui-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("calm.toml");
    std::fs::write(&path, "kpz = 0.5\nkdz = 0.9\n").unwrap();
    let mut a = app(8);
    for i in [0usize, 1, 2] {
        key(&mut a, KeyCode::Char(char::from(b'1' + i as u8)));
        key(&mut a, KeyCode::Enter);
        key(&mut a, KeyCode::Char('t'));
    }
    key(&mut a, KeyCode::Char('P'));
    for _ in 0..40 {
        key(&mut a, KeyCode::Backspace);
    }
    type_text(&mut a, path.to_str().unwrap());
    let reqs = key(&mut a, KeyCode::Enter);
    let p = path.to_str().unwrap().to_string();
    assert_eq!(
        reqs,
        vec![Request::ParamPush {
            blimps: vec![fake::fake_mac(0), fake::fake_mac(1), fake::fake_mac(2)],
            profile: "kpz = 0.5\nkdz = 0.9\n".into(),
            path: p.clone(),
        }]
    );
    let now = a.now_ms;
    a.on_station(
        StationMsg::Progress(PushProgress {
            op: 1,
            blimp: "blimp-01".into(),
            stage: "done".into(),
            done: 1,
            total: 3,
            ..Default::default()
        }),
        now,
    );
    a.on_station(
        StationMsg::Progress(PushProgress {
            op: 1,
            blimp: "blimp-02".into(),
            stage: "verify".into(),
            done: 1,
            total: 3,
            ..Default::default()
        }),
        now,
    );
    let mut progress = render(&a, 80, 24);
    progress = progress.replace(&p, "[profile]");
    insta::assert_snapshot!("push_progress", progress);
    let r = |b: &str, i: usize, outcome, stage: &str, reason: Option<&str>| BlimpResult {
        blimp: b.into(),
        mac: fake::fake_mac(i),
        outcome,
        stage: stage.into(),
        reason: reason.map(String::from),
        attempts: 1,
        stored_hash: None,
        elapsed_ms: 300 + i as u64,
    };
    let report = PushReport {
        results: vec![
            r("blimp-01", 0, Outcome::Committed, "done", None),
            r(
                "blimp-02",
                1,
                Outcome::NotCommitted,
                "commit",
                Some("flying: flash is written only when landed"),
            ),
            r(
                "blimp-03",
                2,
                Outcome::Failed,
                "verify",
                Some("no answer after 4 tries"),
            ),
        ],
    };
    reply(
        &mut a,
        Request::ParamPush {
            blimps: vec![],
            profile: String::new(),
            path: p.clone(),
        },
        serde_json::to_value(report).unwrap(),
    );
    let results = render(&a, 80, 24).replace(&p, "[profile]");
    insta::assert_snapshot!("push_results", results);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn estop_grid_shows_each_blimps_confirmation() {
    let mut a = app(12);
    assert_eq!(key(&mut a, KeyCode::Char('E')), vec![Request::EstopAll]);
    snapshot(&mut a, 12, |s| {
        s.estop_latched = true;
        for (i, b) in s.blimps.iter_mut().enumerate() {
            b.estop = match i % 4 {
                0 | 1 => "confirmed",
                2 => "pending",
                _ => "confirmed",
            }
            .into();
        }
        s.blimps[10].estop = "unreachable".into();
    });
    insta::assert_snapshot!(render(&a, 80, 24));
}

#[test]
fn estop_release_asks_first() {
    let mut a = app(8);
    snapshot(&mut a, 8, |s| s.estop_latched = true);
    assert!(
        key(&mut a, KeyCode::Char('R')).is_empty(),
        "release asks first"
    );
    insta::assert_snapshot!(render(&a, 80, 24));
    assert_eq!(key(&mut a, KeyCode::Char('y')), vec![Request::EstopRelease]);
}

#[test]
fn quit_while_holding_asks_first() {
    let mut a = app(8);
    key(&mut a, KeyCode::Char('m'));
    grant_manual(&mut a, 38);
    assert!(key(&mut a, KeyCode::Char('q')).is_empty());
    assert!(!a.quit);
    insta::assert_snapshot!(render(&a, 80, 24));
    let reqs = key(&mut a, KeyCode::Char('y'));
    assert!(a.quit);
    assert_eq!(
        reqs,
        vec![Request::Release {
            blimp: fake::fake_mac(1),
            mode: "auto".into()
        }]
    );
}

#[test]
fn reconnecting_before_any_snapshot() {
    let mut a = App::new();
    a.on_station(
        StationMsg::Conn(ConnState::Reconnecting {
            attempt: 3,
            retry_ms: 800,
            error: "no socket".into(),
        }),
        0,
    );
    let s = render(&a, 80, 24);
    assert!(s.contains("reconnecting in 0.8 s (attempt 3)"));
    insta::assert_snapshot!(s);
}

#[test]
fn field_picker_and_the_picked_fields_overlaid() {
    let mut a = app(8);
    key(&mut a, KeyCode::Char('v'));
    key(&mut a, KeyCode::Char(' '));
    key(&mut a, KeyCode::Down);
    key(&mut a, KeyCode::Down);
    key(&mut a, KeyCode::Char(' '));
    let picker = render(&a, 80, 24);
    assert!(picker.contains("[1] height"), "{picker}");
    assert!(picker.contains("[2] vz"), "{picker}");
    insta::assert_snapshot!("field_picker", picker);
    key(&mut a, KeyCode::Esc);
    assert_eq!(a.view.plot, [SeriesField::Height, SeriesField::Vz]);
    let chart = render(&a, 100, 30);
    assert!(chart.contains("━ height m"), "{chart}");
    assert!(chart.contains("━ vz m/s"), "{chart}");
    assert!(
        !chart.contains("yaw °"),
        "the picked chart replaces the fixed ones"
    );
    insta::assert_snapshot!("picked_fields_overlaid", chart);
    // Picking a field again stops plotting it.
    key(&mut a, KeyCode::Char('v'));
    key(&mut a, KeyCode::Char(' '));
    key(&mut a, KeyCode::Esc);
    assert_eq!(a.view.plot, [SeriesField::Vz]);
}

#[test]
fn plot_picks_survive_a_restart_and_a_corrupt_file_is_said_and_kept() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("console-view.json");
    let mut a = app(8);
    a.load_prefs(&path);
    assert!(a.view.plot.is_empty() && a.view.status.is_none());
    key(&mut a, KeyCode::Char('v'));
    key(&mut a, KeyCode::Down);
    key(&mut a, KeyCode::Down);
    key(&mut a, KeyCode::Char(' '));
    key(&mut a, KeyCode::Esc);
    // The next console starts with the picks.
    let mut b = app(8);
    b.load_prefs(&path);
    assert_eq!(b.view.plot, [SeriesField::Vz]);
    // A file it cannot read: the defaults, a warning on screen, the file kept.
    std::fs::write(&path, "{not json").unwrap();
    let mut c = app(8);
    c.load_prefs(&path);
    assert!(c.view.plot.is_empty());
    let s = render(&c, 200, 24);
    assert!(s.contains("console-view.json") && s.contains(".bak"), "{s}");
    assert_eq!(
        std::fs::read_to_string(dir.path().join("console-view.json.bak")).unwrap(),
        "{not json"
    );
}
