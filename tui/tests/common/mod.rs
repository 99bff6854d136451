//! Shared helpers: a console fed by the deterministic fake station.
#![allow(dead_code)]

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use mochi_api::types::*;
use mochi_tui::app::StationMsg;
use mochi_tui::conn::ConnState;
use mochi_tui::fake;
use mochi_tui::{App, Request, map_key};
use ratatui::Terminal;
use ratatui::backend::TestBackend;

pub const ME: &str = "console@test";
pub const T: u64 = 42_300;

/// A connected console with `n` fake blimps at time `T`, blimp 2 selected.
pub fn app(n: usize) -> App {
    let mut a = App::new();
    a.on_station(StationMsg::Conn(ConnState::Connected), 0);
    a.on_station(
        StationMsg::Info(StationInfo {
            client: ME.into(),
            version: "0.1.0".into(),
            ..Default::default()
        }),
        0,
    );
    a.on_station(StationMsg::Snapshot(Box::new(fake_snapshot(n))), 0);
    for e in fake::fake_events(n, T) {
        a.on_station(StationMsg::Event(e), 0);
    }
    key(&mut a, KeyCode::Char('j'));
    let series = fake::fake_series(1, T, 60_000);
    a.on_station(
        StationMsg::Reply {
            req: Request::Series {
                blimp: fake::fake_mac(1),
                since_ms: 0,
            },
            result: Ok(serde_json::to_value(series).unwrap()),
        },
        0,
    );
    a
}

/// Press a key: map it and apply it; returns the requests.
pub fn key(a: &mut App, code: KeyCode) -> Vec<Request> {
    key_mod(a, code, KeyModifiers::NONE)
}

/// Press a key with modifiers.
pub fn key_mod(a: &mut App, code: KeyCode, m: KeyModifiers) -> Vec<Request> {
    let now = a.now_ms;
    match map_key(KeyEvent::new(code, m), a.view.modal.as_ref(), a.view.pane) {
        Some(act) => a.on_action(act, now),
        None => Vec::new(),
    }
}

/// Type a string into a text field.
pub fn type_text(a: &mut App, s: &str) {
    for c in s.chars() {
        key(a, KeyCode::Char(c));
    }
}

/// Edit the selected parameter: Enter opens the editor, its text is erased, `text` typed and
/// Enter submits it.
pub fn edit_param(a: &mut App, text: &str) {
    key(a, KeyCode::Enter);
    for _ in 0..5 {
        key(a, KeyCode::Backspace);
    }
    type_text(a, text);
    key(a, KeyCode::Enter);
}

/// The answer of the station to a request.
pub fn reply(a: &mut App, req: Request, v: serde_json::Value) -> Vec<Request> {
    let now = a.now_ms;
    a.on_station(StationMsg::Reply { req, result: Ok(v) }, now)
}

/// The fake station's snapshot of `n` blimps at time `T`: its blimp 4 is held by someone
/// else; nobody holds the rest.
pub fn fake_snapshot(n: usize) -> SwarmSnapshot {
    let mut s = fake::fake_snapshot(n, T);
    for b in &mut s.blimps {
        if b.lease.is_some() {
            b.lease = Some(LeaseView {
                holder: "console@lab-pc".into(),
                input_age_ms: 80,
                confirmed: true,
            });
        }
    }
    s
}

/// A new snapshot modified by `f`.
pub fn snapshot(a: &mut App, n: usize, f: impl FnOnce(&mut SwarmSnapshot)) -> Vec<Request> {
    let mut s = fake_snapshot(n);
    f(&mut s);
    let now = a.now_ms;
    a.on_station(StationMsg::Snapshot(Box::new(s)), now)
}

/// `m` on the selected blimp 2: asserts the console asks the station for Manual on it.
pub fn take_manual(a: &mut App) {
    assert_eq!(
        key(a, KeyCode::Char('m')),
        vec![Request::TakeManual {
            blimp: fake::fake_mac(1)
        }]
    );
}

/// The station grants the Manual request on blimp 2, confirmed after `elapsed_ms`; the
/// requests the console sends then.
pub fn grant_manual(a: &mut App, elapsed_ms: u64) -> Vec<Request> {
    reply(
        a,
        Request::TakeManual {
            blimp: fake::fake_mac(1),
        },
        serde_json::json!({
            "blimp": "blimp-02",
            "confirmed": true,
            "attempts": 1,
            "elapsed_ms": elapsed_ms
        }),
    )
}

/// Render at `w`×`h` and return the screen as text, the header's clock redacted.
pub fn render(a: &App, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| mochi_tui::ui::draw(f, a)).unwrap();
    let buf = t.backend().buffer().clone();
    let mut out = String::new();
    for y in 0..h {
        let mut line = String::new();
        for x in 0..w {
            line.push_str(buf[(x, y)].symbol());
        }
        if y == 0 {
            line = redact_clock(&line);
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
}

/// Replace `HH:MM:SS` with a placeholder (volatile in a live console).
pub fn redact_clock(s: &str) -> String {
    let c: Vec<char> = s.chars().collect();
    let mut out = String::new();
    let mut i = 0;
    while i < c.len() {
        let is_clock = i + 8 <= c.len()
            && c[i].is_ascii_digit()
            && c[i + 1].is_ascii_digit()
            && c[i + 2] == ':'
            && c[i + 3].is_ascii_digit()
            && c[i + 4].is_ascii_digit()
            && c[i + 5] == ':'
            && c[i + 6].is_ascii_digit()
            && c[i + 7].is_ascii_digit();
        if is_clock {
            out.push_str("[clock] ");
            i += 8;
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

/// Render at `w`×`h` and return the buffer (for colours).
pub fn render_buffer(a: &App, w: u16, h: u16) -> ratatui::buffer::Buffer {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| mochi_tui::ui::draw(f, a)).unwrap();
    t.backend().buffer().clone()
}

/// The row of the screen that contains `text`, as (row index, background of its first cell).
pub fn row_with(buf: &ratatui::buffer::Buffer, text: &str) -> Option<(u16, ratatui::style::Color)> {
    let area = buf.area;
    (0..area.height).find_map(|y| {
        let line: String = (0..area.width).map(|x| buf[(x, y)].symbol()).collect();
        line.contains(text).then(|| (y, buf[(0, y)].bg))
    })
}
