//! The console on a replay (`mochi replay FILE`): the timeline bar driven by the station's
//! `SwarmSnapshot.replay`, its keys (pause, speed, seek relative to the replay's position),
//! and every command that would transmit shown as unavailable. Snapshots through
//! `TestBackend`, fed by the deterministic fake station.

#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use crossterm::event::KeyCode;
use mochi_api::types::*;
use mochi_tui::app::{Pane, StationMsg};
use mochi_tui::conn::ConnState;
use mochi_tui::{App, Request, fake};

/// A console on a replay of 8 blimps standing at `pos` ms, blimp 2 selected.
fn replay_app(pos: u64, f: impl FnOnce(&mut ReplayStatus)) -> App {
    let mut a = App::new();
    a.on_station(StationMsg::Conn(ConnState::Connected), 0);
    let mut s = fake::fake_replay_snapshot(8, pos);
    f(s.replay.as_mut().unwrap());
    a.on_station(StationMsg::Snapshot(Box::new(s)), 0);
    for e in fake::fake_events(8, pos) {
        a.on_station(StationMsg::Event(e), 0);
    }
    key(&mut a, KeyCode::Char('j'));
    a.on_station(
        StationMsg::Reply {
            req: Request::Series {
                blimp: fake::fake_mac(1),
                since_ms: 0,
            },
            result: Ok(serde_json::to_value(fake::fake_series(1, pos, 60_000)).unwrap()),
        },
        0,
    );
    a
}

/// The station's answer to a replay control: its new status.
fn answer(a: &mut App, req: Request, r: ReplayStatus) {
    reply(a, req, serde_json::to_value(r).unwrap());
}

/// Press `c` `times` times; the replay speeds the console asks for (nothing else may be
/// asked).
fn speeds_asked(a: &mut App, c: char, times: usize) -> Vec<f32> {
    let mut asked = Vec::new();
    for _ in 0..times {
        for r in key(a, KeyCode::Char(c)) {
            match r {
                Request::ReplaySpeed { speed } => asked.push(speed),
                other => panic!("{c} asked for {other:?}"),
            }
        }
    }
    asked
}

fn status(a: &App) -> ReplayStatus {
    a.state.snapshot.replay.clone().unwrap()
}

#[test]
fn replay_playing_at_80x24() {
    let a = replay_app(83_400, |_| {});
    assert!(a.is_replay());
    let s = render(&a, 80, 24);
    let bar = s.lines().nth(1).unwrap();
    assert!(bar.contains("REPLAY") && bar.contains("▶ playing"), "{bar}");
    assert!(
        bar.contains("01:23.4") && bar.contains("05:00.0"),
        "position and length: {bar}"
    );
    assert!(bar.contains('━'), "the position as a gauge: {bar}");
    assert!(!bar.contains("indexed by scan"));
    assert!(
        s.contains("unavailable (replay)"),
        "the footer says what cannot be sent"
    );
    insta::assert_snapshot!(s);
}

#[test]
fn replay_paused_fast_and_scan_indexed_on_a_large_terminal() {
    let a = replay_app(240_000, |r| {
        r.paused = true;
        r.speed = 16.0;
        r.indexed = false;
    });
    let s = render(&a, 160, 48);
    let bar = s.lines().nth(1).unwrap();
    assert!(bar.contains("⏸ paused") && bar.contains("16×"), "{bar}");
    assert!(
        bar.contains("indexed by scan"),
        "an unfinished file says its index came from a scan: {bar}"
    );
    assert!(
        bar.contains("flight-2026-01-01.mcap"),
        "the file, on a wide screen: {bar}"
    );
    // The gauge is 80 % full: more thick than thin line.
    let thick = bar.matches('━').count();
    let thin = bar.matches('─').count();
    assert!(thick > 3 * thin, "{thick} filled, {thin} empty: {bar}");
    insta::assert_snapshot!(s);
}

#[test]
fn replay_at_its_end_says_ended() {
    let a = replay_app(fake::FAKE_RECORDING_MS, |_| {});
    assert!(status(&a).ended);
    let s = render(&a, 80, 24);
    let bar = s.lines().nth(1).unwrap();
    assert!(bar.contains("■ ended") && !bar.contains("playing"), "{bar}");
    insta::assert_snapshot!(s);
}

#[test]
fn p_pauses_and_resumes_from_what_the_station_reports() {
    let mut a = replay_app(83_400, |_| {});
    // `p` asks for a pause; the station answers it paused at `pos`.
    let pause = |a: &mut App, pos: u64| {
        assert_eq!(
            key(a, KeyCode::Char('p')),
            vec![Request::ReplayPause { paused: true }]
        );
        answer(
            a,
            Request::ReplayPause { paused: true },
            fake::fake_replay_status(pos, 1.0, true),
        );
    };
    pause(&mut a, 83_400);
    assert!(render(&a, 80, 24).contains("⏸ paused"));
    // Another console resumed it meanwhile: `p` pauses again rather than "resuming".
    let mut s = fake::fake_replay_snapshot(8, 84_000);
    s.replay.as_mut().unwrap().paused = false;
    a.on_station(StationMsg::Snapshot(Box::new(s)), 0);
    pause(&mut a, 84_000);
    assert_eq!(
        key(&mut a, KeyCode::Char('p')),
        vec![Request::ReplayPause { paused: false }]
    );
}

#[test]
fn speed_steps_from_a_tenth_to_64_times() {
    let mut a = replay_app(83_400, |_| {});
    let up = speeds_asked(&mut a, ']', 8);
    assert_eq!(up, vec![2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 64.0, 64.0]);
    assert!(render(&a, 80, 24).contains("64×"), "shown at once");
    let down = speeds_asked(&mut a, '[', 12);
    assert_eq!(
        down,
        vec![
            32.0, 16.0, 8.0, 4.0, 2.0, 1.0, 0.5, 0.25, 0.1, 0.1, 0.1, 0.1
        ]
    );
    // A speed set elsewhere between two steps moves to the neighbouring step.
    let set_elsewhere = |a: &mut App| {
        answer(
            a,
            Request::ReplaySpeed { speed: 3.0 },
            fake::fake_replay_status(83_400, 3.0, false),
        )
    };
    set_elsewhere(&mut a);
    assert_eq!(speeds_asked(&mut a, ']', 1), vec![4.0]);
    set_elsewhere(&mut a);
    assert_eq!(speeds_asked(&mut a, '[', 1), vec![2.0]);
}

#[test]
fn seek_is_relative_to_the_replay_position_and_stays_in_the_recording() {
    // The station's own clock differs from the recording's: seek follows the recording.
    let mut a = replay_app(83_400, |_| {});
    a.state.snapshot.t_ms = 5_000;
    assert_eq!(
        key(&mut a, KeyCode::Char('{')),
        vec![Request::ReplaySeek { t_ms: 73_400 }]
    );
    answer(
        &mut a,
        Request::ReplaySeek { t_ms: 73_400 },
        fake::fake_replay_status(73_400, 1.0, false),
    );
    assert!(
        render(&a, 80, 24)
            .lines()
            .nth(1)
            .unwrap()
            .contains("01:13.4")
    );
    assert_eq!(
        key(&mut a, KeyCode::Char('}')),
        vec![Request::ReplaySeek { t_ms: 83_400 }]
    );
    // Clamped at both ends.
    let mut a = replay_app(4_000, |_| {});
    assert_eq!(
        key(&mut a, KeyCode::Char('{')),
        vec![Request::ReplaySeek { t_ms: 0 }]
    );
    let mut a = replay_app(295_000, |_| {});
    assert_eq!(
        key(&mut a, KeyCode::Char('}')),
        vec![Request::ReplaySeek {
            t_ms: fake::FAKE_RECORDING_MS
        }]
    );
}

#[test]
fn nothing_that_transmits_is_sent_in_a_replay() {
    let mut a = replay_app(83_400, |_| {});
    for k in ['m', 'a', 's', 'L', 'E', 'R', 'P', '+', 'f'] {
        let reqs = key(&mut a, KeyCode::Char(k));
        assert!(reqs.is_empty(), "{k}: {reqs:?}");
        assert!(a.view.modal.is_none(), "{k} opens nothing");
        let st = a
            .current_status()
            .map(|s| s.text.clone())
            .unwrap_or_default();
        assert!(st.contains("unavailable"), "{k} says why: {st}");
    }
    assert!(a.manual.is_none());
    key(&mut a, KeyCode::Char('m'));
    insta::assert_snapshot!("replay_manual_unavailable", render(&a, 80, 24));

    // The parameters pane: the table, no read-back request, no editing, no commit.
    let reqs = key(&mut a, KeyCode::Tab);
    assert_eq!(a.view.pane, Pane::Params);
    assert_eq!(reqs, vec![Request::ParamList], "no param.get on a replay");
    reply(
        &mut a,
        Request::ParamList,
        serde_json::to_value(fake::fake_param_info()).unwrap(),
    );
    assert!(key(&mut a, KeyCode::Enter).is_empty());
    assert!(a.view.modal.is_none(), "no editor on a replay");
    assert!(key(&mut a, KeyCode::Char('c')).is_empty());
    a.view.status = None;
    let s = render(&a, 80, 24);
    assert!(s.contains("replay: no read-back"), "{s}");
    insta::assert_snapshot!("replay_parameters", s);
}

#[test]
fn q_quits_a_replay_at_once() {
    let mut a = replay_app(83_400, |_| {});
    assert!(key(&mut a, KeyCode::Char('q')).is_empty());
    assert!(a.quit);
}

#[test]
fn replay_keys_on_a_live_link_send_nothing() {
    let mut a = app(8);
    for k in ['p', '[', ']', '{', '}'] {
        assert!(key(&mut a, KeyCode::Char(k)).is_empty(), "{k}");
    }
    assert!(!render(&a, 80, 24).contains("REPLAY"));
}
