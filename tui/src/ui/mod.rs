//! Drawing: one function of the [`App`] onto a ratatui frame, for any backend. Readable at
//! 80×24; more columns, charts and events appear when the terminal is larger. One module
//! per part of the screen; this one lays them out and holds what they share.

use mochi_api::types::*;
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::{self, Marker};
use ratatui::text::{Line, Span};
use ratatui::widgets::{
    Axis, Block, Borders, Cell, Chart, Clear, Dataset, Gauge, GraphType, LineGauge, Paragraph, Row,
    Table,
};

use crate::app::{App, value_text};
use crate::state::ConnState;
use crate::view::HELP;
use crate::view::{Level, Modal, Pane};

mod events;
mod focus;
mod footer;
mod grid;
mod header;
mod modals;
mod params;
mod swarm;

use events::*;
use focus::*;
use footer::*;
use grid::*;
use header::*;
use modals::*;
use params::*;
use swarm::*;

const DIM: Style = Style::new().fg(Color::DarkGray);

const OK: Style = Style::new().fg(Color::Green);

const WARN: Style = Style::new().fg(Color::Yellow);

const BAD: Style = Style::new().fg(Color::Red);

const SEL: Style = Style::new().bg(Color::Blue).fg(Color::White);

/// The blimp a typed number points at, before `Enter` selects it.
const PENDING: Style = Style::new().bg(Color::Yellow).fg(Color::Black);

/// Draw the whole console.
pub fn draw(f: &mut Frame, app: &App) {
    let area = f.area();
    let mut rows = vec![Constraint::Length(1)];
    let replay = app.is_replay();
    let latched = app.state.snapshot.estop_latched;
    if replay {
        rows.push(Constraint::Length(1));
    }
    if latched {
        rows.push(Constraint::Length(1));
    }
    let rec_failed = rec_failed(app);
    if rec_failed.is_some() {
        rows.push(Constraint::Length(1));
    }
    // The gamepad's notice, wrapped onto as many rows as it needs (at most 3).
    let pad_line = app.gamepad.notice.as_ref().and_then(|n| n.line());
    if let Some((t, _)) = &pad_line {
        let w = usize::from(area.width.max(1));
        let n = (t.chars().count() + 2).div_ceil(w).clamp(1, 3);
        rows.push(Constraint::Length(n as u16));
    }
    let rest = area.height.saturating_sub(rows.len() as u16 + 1);
    let events_h = (rest / 6).max(3);
    let focus_h = (rest * 2 / 5).max(9);
    rows.push(Constraint::Min(4));
    rows.push(Constraint::Length(focus_h));
    rows.push(Constraint::Length(events_h));
    rows.push(Constraint::Length(1));
    let parts = Layout::vertical(rows).split(area);
    let mut k = 0;
    header(f, parts[k], app);
    k += 1;
    if replay {
        replay_bar(f, parts[k], app);
        k += 1;
    }
    if let Some(t) = &rec_failed {
        f.render_widget(
            Paragraph::new(t.as_str()).style(Style::new().bg(Color::Red).fg(Color::White).bold()),
            parts[k],
        );
        k += 1;
    }
    if let Some((t, bad)) = &pad_line {
        let style = match bad {
            true => Style::new().bg(Color::Red).fg(Color::White).bold(),
            false => Style::new().bg(Color::Yellow).fg(Color::Black),
        };
        f.render_widget(
            Paragraph::new(format!(" {t} "))
                .style(style)
                .wrap(ratatui::widgets::Wrap { trim: false }),
            parts[k],
        );
        k += 1;
    }
    if latched {
        let t = " E-STOP LATCHED: every blimp holds stopped · R releases (asks first) ";
        f.render_widget(
            Paragraph::new(t).style(Style::new().bg(Color::Red).fg(Color::White).bold()),
            parts[k],
        );
        k += 1;
    }
    match app.view.layout {
        crate::view::Layout::Table => swarm_table(f, parts[k], app),
        crate::view::Layout::Grid => swarm_grid(f, parts[k], app),
    }
    match app.view.pane {
        Pane::Swarm => focus(f, parts[k + 1], app),
        Pane::Params => params(f, parts[k + 1], app),
    }
    event_log(f, parts[k + 2], app);
    footer(f, parts[k + 3], app);
    if let Some(m) = &app.view.modal {
        modal(f, area, app, m);
    }
}

pub use mochi_api::text::human_bytes;

/// The last `n` characters of `s`, with `…` in front when cut (a file name's end is the part
/// that differs: its time stamp).
fn short_tail(s: &str, n: usize) -> String {
    let c: Vec<char> = s.chars().collect();
    if c.len() <= n {
        s.to_string()
    } else {
        let mut t = String::from("…");
        t.extend(&c[c.len() - n.saturating_sub(1)..]);
        t
    }
}

fn width(spans: &[Span]) -> usize {
    spans.iter().map(|s| s.width()).sum()
}

/// The recording's file name gets at least this many characters before the header gives up
/// other words.
const REC_NAME_MIN: usize = 12;

/// Wall clock `HH:MM:SS` (UTC) of a Unix time in ms.
pub fn wall_clock(ms: u64) -> String {
    let s = ms / 1000;
    format!("{:02}:{:02}:{:02}", (s / 3600) % 24, (s / 60) % 60, s % 60)
}

/// Station time `MM:SS.s` (or `H:MM:SS`).
pub fn station_time(ms: u64) -> String {
    let s = ms / 1000;
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
    } else {
        format!("{:02}:{:02}.{}", s / 60, s % 60, (ms % 1000) / 100)
    }
}

fn short(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        let mut t: String = s.chars().take(n.saturating_sub(1)).collect();
        t.push('…');
        t
    }
}

/// The colour of a loss fraction.
fn loss_style(loss: f32) -> Style {
    if loss >= 0.2 {
        BAD
    } else if loss >= 0.05 {
        WARN
    } else {
        OK
    }
}

/// Lost of expected frames both ways, as the station counts them: `rx 2/100 tx 0/20`.
pub fn loss_counts(rx: &LossCounts, tx: &LossCounts) -> String {
    format!(
        "rx {}/{} tx {}/{}",
        rx.lost, rx.expected, tx.lost, tx.expected
    )
}

fn mac_suffix(mac: &str, n: usize) -> String {
    let c: Vec<char> = mac.chars().collect();
    c[c.len().saturating_sub(n)..].iter().collect()
}

fn popup(f: &mut Frame, area: Rect, w: u16, h: u16, title: &str, style: Style) -> Rect {
    let r = area.centered(
        Constraint::Length(w.min(area.width)),
        Constraint::Length(h.min(area.height)),
    );
    f.render_widget(Clear, r);
    let block = Block::bordered()
        .title(format!(" {title} "))
        .border_style(style);
    let inner = block.inner(r);
    f.render_widget(block, r);
    inner
}
