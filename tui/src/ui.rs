//! Drawing: one function of the [`App`] onto a ratatui frame, for any backend. Readable at
//! 80×24; more columns, charts and events appear when the terminal is larger.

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
    swarm_table(f, parts[k], app);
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

fn conn_span(app: &App, short: bool) -> Span<'static> {
    match &app.state.conn {
        // On a narrow terminal the green dot says it; the room goes to the recording.
        ConnState::Connected if short => Span::styled("●", OK),
        ConnState::Connected => Span::styled("● connected", OK),
        ConnState::Connecting { attempt } => {
            Span::styled(format!("◌ connecting (attempt {attempt})"), WARN)
        }
        ConnState::Reconnecting {
            attempt, retry_ms, ..
        } => Span::styled(
            format!(
                "○ reconnecting in {:.1} s (attempt {attempt})",
                *retry_ms as f64 / 1000.0
            ),
            BAD,
        ),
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

/// A link's name made short: `driver:` and the file name of its target, without the
/// parenthesised remarks (`native:/dev/ttyACM0` → `native:ttyACM0`).
fn link_label(name: &str) -> String {
    let base = name.split(" (").next().unwrap_or(name);
    match base.split_once(':') {
        Some((driver, target)) => format!("{driver}:{}", file_name(target)),
        None => file_name(base),
    }
}

/// The file name of a path.
fn file_name(path: &str) -> String {
    std::path::Path::new(path)
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.to_string())
}

/// The recording's header field, its file name cut to `name_w` characters.
fn rec_spans(app: &App, name_w: usize) -> Vec<Span<'static>> {
    let Some(r) = &app.state.snapshot.recording else {
        return vec![Span::styled("rec off", DIM)];
    };
    let file = file_name(&r.path);
    let name = short_tail(file.strip_suffix(".mcap").unwrap_or(&file), name_w.max(8));
    let size = human_bytes(r.bytes);
    let mut v = match r.state.as_str() {
        "recording" => vec![
            Span::styled("● rec ", BAD.bold()),
            Span::raw(format!("{name} {size}")),
        ],
        // The red line under the header says why.
        "error" => {
            return vec![
                Span::styled("✗ rec ", BAD.bold()),
                Span::styled(name, BAD),
                Span::styled(" FAILED", BAD.bold()),
            ];
        }
        other => vec![Span::styled(format!("rec {other} {name} {size}"), DIM)],
    };
    if r.dropped > 0 {
        v.push(Span::styled(format!(" ({} dropped)", r.dropped), WARN));
    }
    v
}

/// The recorder failed: the red line under the header (flying is not affected).
fn rec_failed(app: &App) -> Option<String> {
    let r = app.state.snapshot.recording.as_ref()?;
    (r.state == "error").then(|| {
        format!(
            " RECORDING STOPPED (flying goes on): {} ",
            r.error.as_deref().unwrap_or("write failed")
        )
    })
}

fn width(spans: &[Span]) -> usize {
    spans.iter().map(|s| s.width()).sum()
}

/// The recording's file name gets at least this many characters before the header gives up
/// other words.
const REC_NAME_MIN: usize = 12;

fn header(f: &mut Frame, area: Rect, app: &App) {
    // Full words first; on a narrow terminal the connection's word, then " UTC", give way to
    // the recording's file name.
    let w = usize::from(area.width);
    let mut built = header_spans(app, w, false, true, false);
    for (short_conn, utc, few_links) in [
        (true, true, false),
        (true, false, false),
        (true, false, true),
    ] {
        if built.2 {
            break;
        }
        built = header_spans(app, w, short_conn, utc, few_links);
    }
    let (spans, clock, _) = built;
    let [left, right] = Layout::horizontal([
        Constraint::Min(0),
        Constraint::Length(clock.chars().count() as u16 + 1),
    ])
    .areas(area);
    f.render_widget(Paragraph::new(Line::from(spans)), left);
    f.render_widget(Paragraph::new(clock).right_aligned(), right);
}

/// The header's spans and clock for width `w`; the flag says whether it all fits and the
/// recording's name got [`REC_NAME_MIN`] characters (or there is no recording to show).
/// `few_links`: several links are summed up as `links N/M up` (with any link's error).
fn header_spans(
    app: &App,
    w: usize,
    short_conn: bool,
    utc: bool,
    few_links: bool,
) -> (Vec<Span<'static>>, String, bool) {
    let wide = w >= 120;
    let mut spans = vec![
        Span::styled("mochi ", Style::new().bold()),
        conn_span(app, short_conn),
    ];
    if wide && let Some(me) = app.me() {
        spans.push(Span::styled(format!(" as {me}"), DIM));
    }
    if let Some(n) = app.pending_number() {
        let who = app
            .pending_row()
            .and_then(|i| app.state.snapshot.blimps.get(i))
            .map(|b| b.label().to_string());
        let t = match (who, short_conn) {
            (Some(l), false) => format!("▸ #{n} {l}? Enter selects "),
            (Some(l), true) => format!("▸ #{n} {l}? Enter "),
            (None, _) => format!("▸ #{n}: no such blimp "),
        };
        spans.push(Span::raw(" "));
        spans.push(Span::styled(t, PENDING.bold()));
    }
    let links = &app.state.snapshot.links;
    if few_links && links.len() > 1 {
        let up = links.iter().filter(|l| l.state == "up").count();
        spans.push(Span::styled(" │ ", DIM));
        spans.push(Span::styled(
            format!("links {up}/{} up", links.len()),
            if up == links.len() { OK } else { WARN },
        ));
        for l in links.iter().filter(|l| l.state != "up") {
            spans.push(Span::styled(
                format!(" {} {}", link_label(&l.name), l.state),
                BAD,
            ));
        }
    }
    for l in links.iter().filter(|_| !few_links || links.len() < 2) {
        spans.push(Span::styled(" │ ", DIM));
        let st = match l.state.as_str() {
            "up" => OK,
            "connecting" => WARN,
            _ => BAD,
        };
        let name = if wide {
            l.name.clone()
        } else {
            short(&link_label(&l.name), 22)
        };
        spans.push(Span::raw(format!("{name} ")));
        spans.push(Span::styled(l.state.as_str(), st));
        if let Some(ch) = l.channel {
            spans.push(Span::raw(format!(" ch{ch}")));
        }
        if w >= 180 {
            if let Some(m) = &l.dongle_mac {
                spans.push(Span::styled(format!(" dongle {m}"), DIM));
            }
            if let Some(fw) = &l.firmware {
                spans.push(Span::styled(format!(" fw {fw}"), DIM));
            }
        }
        if let Some(e) = &l.error {
            spans.push(Span::styled(format!(" {e}"), BAD));
        }
    }
    let d = &app.state.snapshot.drops;
    let total = d.link_rx + d.link_tx + d.api + d.auth_failed + d.bad_frames + d.dongle_queue;
    let drops = if wide && total > 0 {
        // Only the places that dropped something.
        let by: Vec<String> = [
            ("rx", d.link_rx),
            ("tx", d.link_tx),
            ("api", d.api),
            ("auth", d.auth_failed),
            ("bad", d.bad_frames),
            ("dongle", d.dongle_queue),
        ]
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(k, n)| format!("{k} {n}"))
        .collect();
        Span::styled(format!("drops {total} ({})", by.join(", ")), WARN)
    } else {
        Span::styled(
            format!("drops {total}"),
            if total == 0 { DIM } else { WARN },
        )
    };
    let utc = if utc { " UTC" } else { "" };
    let clock = if let Some(r) = app.replay_status() {
        // The recorded moment on the wall clock.
        format!(
            "rec'd {}{utc}",
            wall_clock(r.start_unix_ms.saturating_add(r.position_ms))
        )
    } else if app.is_replay() {
        format!("▶ {}", station_time(app.state.snapshot.t_ms))
    } else if app.state.snapshot.wall_ms > 0 {
        format!("{}{utc}", wall_clock(app.state.snapshot.wall_ms))
    } else {
        String::new()
    };
    let clock_w = clock.chars().count() + 1;
    let mut fits = true;
    // The recording (a replay is not recorded): its file name gets the room that is left.
    if !app.is_replay() {
        spans.push(Span::styled(" │ ", DIM));
        // `rec_spans(app, 0)` holds a name of the shortest length shown, 8.
        let fixed = width(&spans) + width(&rec_spans(app, 0)) + 3 + drops.width() + clock_w;
        let room = (w + 8).saturating_sub(fixed);
        fits = app.state.snapshot.recording.is_none() || room >= REC_NAME_MIN;
        spans.extend(rec_spans(app, room.min(40)));
    }
    spans.push(Span::styled(" │ ", DIM));
    spans.push(drops);
    let fits = fits && width(&spans) + clock_w <= w;
    (spans, clock, fits)
}

fn replay_bar(f: &mut Frame, area: Rect, app: &App) {
    let wide = area.width >= 120;
    let tag = Span::styled(
        " REPLAY ",
        Style::new().bg(Color::Magenta).fg(Color::White).bold(),
    );
    let Some(r) = app.replay_status() else {
        // A replay link that reports no clock: only the station time.
        let c = app.replay;
        let state = if c.paused {
            "⏸ paused"
        } else {
            "▶ playing"
        };
        let line = Line::from(vec![
            tag,
            Span::raw(format!(
                " {state} {}× t {}  ",
                fmt_speed(c.speed),
                station_time(app.state.snapshot.t_ms)
            )),
            Span::styled("read-only: no radio", WARN),
        ]);
        f.render_widget(Paragraph::new(line), area);
        return;
    };
    let (state, st) = if r.ended {
        ("■ ended", WARN.bold())
    } else if r.paused {
        ("⏸ paused", WARN.bold())
    } else {
        ("▶ playing", OK.bold())
    };
    let left = vec![
        tag,
        Span::styled(format!(" {state}"), st),
        Span::styled(
            format!(" {}×", fmt_speed(r.speed)),
            if (r.speed - 1.0).abs() < 1e-3 {
                Style::new()
            } else {
                Style::new().fg(Color::Cyan).bold()
            },
        ),
        Span::raw(" "),
    ];
    let mut right = vec![Span::raw(format!(" {}", station_time(r.duration_ms)))];
    if !r.indexed {
        right.push(Span::styled(" indexed by scan", WARN));
    }
    if wide {
        let file = file_name(&r.file);
        right.push(Span::styled(format!(" · {}", short(&file, 32)), DIM));
        right.push(Span::styled(" · read-only: no radio", WARN));
    }
    let lw: u16 = left.iter().map(|s| s.width() as u16).sum();
    let rw: u16 = right.iter().map(|s| s.width() as u16).sum();
    let [l, g, rr] = Layout::horizontal([
        Constraint::Length(lw),
        Constraint::Min(10),
        Constraint::Length(rw),
    ])
    .areas(area);
    f.render_widget(Paragraph::new(Line::from(left)), l);
    let ratio = if r.duration_ms == 0 {
        0.0
    } else {
        (r.position_ms as f64 / r.duration_ms as f64).clamp(0.0, 1.0)
    };
    f.render_widget(
        LineGauge::default()
            .ratio(ratio)
            .label(Span::styled(
                station_time(r.position_ms),
                Style::new().bold(),
            ))
            .filled_symbol(symbols::line::THICK.horizontal)
            .filled_style(Style::new().fg(Color::Magenta))
            .unfilled_style(DIM),
        g,
    );
    f.render_widget(Paragraph::new(Line::from(right)), rr);
}

fn fmt_speed(s: f32) -> String {
    if s >= 1.0 {
        format!("{s:.0}")
    } else {
        format!("{s:.2}")
    }
}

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

fn state_short(s: &str) -> &str {
    match s {
        "random_walk" => "walk",
        "move_to_goal" => "to-goal",
        "pass_through_goal" => "thru-goal",
        "lease_hold" => "hold",
        "low_battery" => "low-bat",
        "calibrating_esc" => "esc-cal",
        "estopped" => "ESTOP",
        other => other,
    }
}

fn mode_cell(app: &App, b: &BlimpView, wide: bool) -> Cell<'static> {
    let mode = b.mode.map(|m| m.to_string()).unwrap_or_else(|| "?".into());
    let state = b.state.map(|s| s.as_str()).unwrap_or("");
    let requested = app.manual.as_ref().is_some_and(|m| m.mac == b.mac);
    let confirmed = b.lease.as_ref().is_some_and(|l| l.confirmed) && mode == "manual";
    if requested && !confirmed {
        if !app.confirms(b) {
            // Sent over a link that cannot confirm: it will never say more than this.
            return Cell::from(Span::styled("manual~", Style::new().fg(Color::Cyan)));
        }
        // Asked, not yet confirmed by the blimp.
        return Cell::from(Span::styled(format!("{mode}→manual…"), WARN));
    }
    let text = if wide || state.is_empty() {
        mode.clone()
    } else {
        format!("{mode}·{}", state_short(state))
    };
    let style = match mode.as_str() {
        "manual" => Style::new().fg(Color::Cyan).bold(),
        "stop" | "land" => WARN,
        _ => Style::new(),
    };
    let style = if b.estop == "confirmed" || state == "estopped" {
        BAD.bold()
    } else {
        style
    };
    Cell::from(Span::styled(text, style))
}

fn lease_cell(app: &App, b: &BlimpView, n: usize) -> Cell<'static> {
    // `~`: the blimp's link has no lease and cannot confirm (an original MochiSwarm blimp).
    let unconfirmable = !app.confirms(b);
    match &b.lease {
        None if unconfirmable => Cell::from(Span::styled("~legacy", DIM)),
        None => Cell::from(Span::styled("—", DIM)),
        Some(l) if app.lease_is_mine(b) => {
            if l.confirmed {
                Cell::from(Span::styled("you ✓", OK.bold()))
            } else if unconfirmable {
                Cell::from(Span::styled("you ~", Style::new().fg(Color::Cyan).bold()))
            } else {
                Cell::from(Span::styled("you …", WARN))
            }
        }
        Some(l) => Cell::from(Span::styled(
            short(&l.holder, n),
            Style::new().fg(Color::Magenta),
        )),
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

/// The station's windowed loss, coloured by the worse direction of the window: counts both
/// ways when `counts`, else that direction's percentage.
fn link_cell(b: &BlimpView, counts: bool) -> Cell<'static> {
    if !b.online {
        return Cell::from(Span::styled("lost", BAD.bold()));
    }
    let l = &b.link;
    let loss = l.rx_loss.max(l.tx_loss);
    let text = if counts {
        loss_counts(&l.rx_window, &l.tx_window)
    } else {
        format!("{:.0}%", loss * 100.0)
    };
    Cell::from(Span::styled(text, loss_style(loss)))
}

fn param_cell(app: &App, b: &BlimpView) -> Cell<'static> {
    let p = &b.params;
    if !app.can_read_params(b) && p.active_hash.is_none() {
        Cell::from(Span::styled("n/a", DIM))
    } else if p.schema_drift {
        Cell::from(Span::styled("schema", BAD))
    } else if p.drift {
        Cell::from(Span::styled("drift", WARN))
    } else if p.uncommitted {
        Cell::from(Span::styled("uncmt", WARN))
    } else if p.active_hash.is_some() {
        Cell::from(Span::styled("ok", OK))
    } else {
        Cell::from(Span::styled("?", DIM))
    }
}

fn det_cell(b: &BlimpView, n: usize) -> Cell<'static> {
    match b.camera.as_ref().and_then(|c| c.detection.as_deref()) {
        Some(d) => Cell::from(Span::styled(
            short(d, n),
            Style::new().fg(Color::LightYellow),
        )),
        None => Cell::from(Span::styled("—", DIM)),
    }
}

fn swarm_table(f: &mut Frame, area: Rect, app: &App) {
    let wide = area.width >= 120;
    let n = app.state.snapshot.blimps.len();
    let online = app
        .state
        .snapshot
        .blimps
        .iter()
        .filter(|b| b.online)
        .count();
    // What the heights are measured from: each blimp's launch point (its barometer's zero).
    // It stays when the airtime needs the room; the word `online` gives way.
    let air = airtime_line(app, wide);
    let marked = if app.marked.is_empty() {
        String::new()
    } else {
        format!("· {} marked ", app.marked.len())
    };
    let mut title = format!(" swarm {online}/{n} online · h above launch {marked}");
    if title.chars().count() + air.width() + 2 > usize::from(area.width) {
        title = format!(" swarm {online}/{n} · h above launch {marked}");
    }
    let block = Block::new()
        .borders(Borders::TOP)
        .title(title)
        .title_top(air.right_aligned())
        .border_style(DIM);
    let inner_h = area.height.saturating_sub(2) as usize;
    let offset = if app.view.selected < inner_h {
        0
    } else {
        app.view.selected + 1 - inner_h
    };
    let (hdr, widths): (Vec<&str>, Vec<Constraint>) = if wide {
        let cols = [
            ("#", 4),
            ("name", 12),
            ("mac", 8),
            ("mode", 8),
            ("state", 12),
            ("h m", 5),
            ("h sp", 5),
            ("yaw°", 5),
            ("bat V", 5),
            ("loss (window)", 17),
            ("rssi", 5),
            ("age", 6),
            ("lease", 16),
            ("params", 7),
            ("estop", 7),
            ("detect", 8),
        ];
        (
            cols.iter().map(|c| c.0).collect(),
            cols.iter().map(|c| Constraint::Length(c.1)).collect(),
        )
    } else {
        let cols = [
            ("#", 3),
            ("name", 8),
            ("mac", 5),
            ("mode·state", 13),
            ("h m", 4),
            ("yaw°", 4),
            ("bat", 4),
            ("loss", 4),
            ("rssi", 4),
            ("lease", 7),
            ("par", 5),
            ("det", 5),
        ];
        (
            cols.iter().map(|c| c.0).collect(),
            cols.iter().map(|c| Constraint::Length(c.1)).collect(),
        )
    };
    let rows: Vec<Row> = app
        .state
        .snapshot
        .blimps
        .iter()
        .enumerate()
        .skip(offset)
        .take(inner_h)
        .map(|(i, b)| {
            let t = b.telemetry.as_ref();
            let h = t
                .map(|t| format!("{:.2}", t.height))
                .unwrap_or_else(|| "—".into());
            let hs = t
                .map(|t| format!("{:.2}", t.height_sp))
                .unwrap_or_else(|| "—".into());
            let yaw = t
                .map(|t| format!("{:.0}", t.yaw.to_degrees()))
                .unwrap_or_else(|| "—".into());
            let bat = b
                .battery_v
                .map(|v| format!("{v:.2}"))
                .unwrap_or_else(|| "—".into());
            let bat_st = match b.battery_v {
                Some(v) if v < 3.5 => BAD,
                Some(v) if v < 3.7 => WARN,
                _ => Style::new(),
            };
            let rssi = b
                .link
                .rssi
                .map(|r| r.to_string())
                .unwrap_or_else(|| "—".into());
            let mac = &b.mac;
            let pending = app.pending_row() == Some(i);
            let mark = if pending {
                "▸"
            } else if app.marked.contains(&b.mac) {
                "*"
            } else {
                ""
            };
            let num = format!("{mark}{}", i + 1);
            let name_st = if b.proto_mismatch {
                BAD
            } else if !b.known {
                WARN
            } else {
                Style::new()
            };
            let mut cells: Vec<Cell> = vec![
                Cell::from(num),
                Cell::from(Span::styled(
                    short(b.label(), if wide { 12 } else { 8 }),
                    name_st,
                )),
            ];
            if wide {
                cells.push(Cell::from(mac_suffix(mac, 8)));
                cells.push(mode_cell(app, b, true));
                cells.push(Cell::from(short(
                    b.state.map(|s| s.as_str()).unwrap_or("—"),
                    12,
                )));
                cells.push(Cell::from(h));
                cells.push(Cell::from(hs));
                cells.push(Cell::from(yaw));
                cells.push(Cell::from(Span::styled(bat, bat_st)));
                cells.push(link_cell(b, true));
                cells.push(Cell::from(rssi));
                cells.push(Cell::from(
                    b.link
                        .age_ms
                        .map(|a| format!("{a}ms"))
                        .unwrap_or_else(|| "never".into()),
                ));
                cells.push(lease_cell(app, b, 16));
                cells.push(param_cell(app, b));
                let es = match b.estop.as_str() {
                    "confirmed" => Span::styled("✓ stop", BAD),
                    "pending" => Span::styled("…", WARN),
                    "unreachable" => Span::styled("✗ unrch", BAD.bold()),
                    "sent" => Span::styled("~ sent", WARN),
                    _ => Span::styled("—", DIM),
                };
                cells.push(Cell::from(es));
                cells.push(det_cell(b, 8));
            } else {
                cells.push(Cell::from(mac_suffix(mac, 5)));
                cells.push(mode_cell(app, b, false));
                cells.push(Cell::from(h));
                cells.push(Cell::from(yaw));
                cells.push(Cell::from(Span::styled(bat, bat_st)));
                cells.push(link_cell(b, false));
                cells.push(Cell::from(rssi));
                cells.push(lease_cell(app, b, 7));
                cells.push(param_cell(app, b));
                cells.push(det_cell(b, 5));
            }
            let row = Row::new(cells);
            if pending {
                row.style(PENDING)
            } else if i == app.view.selected {
                row.style(SEL)
            } else {
                row
            }
        })
        .collect();
    let table = Table::new(rows, widths)
        .header(
            Row::new(hdr).style(Style::new().add_modifier(Modifier::BOLD | Modifier::UNDERLINED)),
        )
        .column_spacing(1)
        .block(block);
    f.render_widget(table, area);
}

/// Each channel's airtime: share of its capacity, the telemetry rate planned per blimp, and
/// whether rates were lowered to fit (`throttled`). Empty when the station reports none.
fn airtime_line(app: &App, wide: bool) -> Line<'static> {
    let air = &app.state.snapshot.airtime;
    if air.is_empty() {
        return Line::default();
    }
    let mut spans = vec![Span::raw(" airtime")];
    for (k, c) in air.iter().enumerate() {
        if k > 0 {
            spans.push(Span::styled(" ·", DIM));
        }
        let st = if c.share >= 0.9 {
            BAD.bold()
        } else if c.share >= 0.7 || c.throttled {
            WARN
        } else {
            OK
        };
        spans.push(Span::raw(format!(" ch{}", c.channel)));
        spans.push(Span::styled(format!(" {:.0}%", c.share * 100.0), st));
        let hz = if c.telemetry_hz >= 10.0 || c.telemetry_hz == c.telemetry_hz.round() {
            format!("{:.0}", c.telemetry_hz)
        } else {
            format!("{:.1}", c.telemetry_hz)
        };
        if wide {
            spans.push(Span::raw(format!(
                " {}/{} fps, {} blimps at {hz} Hz",
                c.used_fps.round(),
                c.capacity_fps.round(),
                c.blimps
            )));
        } else {
            spans.push(Span::raw(format!(" {hz} Hz")));
        }
        if c.throttled {
            spans.push(Span::styled(" ⚠throttled", WARN.bold()));
        }
    }
    spans.push(Span::raw(" "));
    Line::from(spans)
}

fn mac_suffix(mac: &str, n: usize) -> String {
    let c: Vec<char> = mac.chars().collect();
    c[c.len().saturating_sub(n)..].iter().collect()
}

fn focus(f: &mut Frame, area: Rect, app: &App) {
    let Some(b) = app.selected_blimp() else {
        let block = Block::new()
            .borders(Borders::TOP)
            .title(" no blimp yet ")
            .border_style(DIM);
        f.render_widget(
            Paragraph::new("waiting for the station's first snapshot…").block(block),
            area,
        );
        return;
    };
    let mut title = vec![Span::styled(
        format!(" {} ", b.label()),
        Style::new().bold(),
    )];
    let held_by_me = app.manual.as_ref().filter(|m| m.mac == b.mac);
    if held_by_me.is_none() || area.width >= 100 {
        title.push(Span::styled(format!("{} ", b.mac), DIM));
    }
    if let Some(m) = held_by_me {
        let st = if b.lease.as_ref().is_some_and(|l| l.confirmed) {
            OK
        } else {
            WARN
        };
        let s = app.steps;
        title.push(Span::styled(
            format!(
                "MANUAL h_sp {:.2} m (±{:.2}) yaw_sp {:.0}° (±{:.0}°) thrust {:+.2} (±{:.2}) ",
                m.height,
                s.height,
                m.yaw.to_degrees(),
                s.yaw.to_degrees(),
                m.forward,
                s.thrust
            ),
            st.bold(),
        ));
    } else if let Some(l) = &b.lease {
        title.push(Span::styled(
            format!("held in Manual by {} ", l.holder),
            Style::new().fg(Color::Magenta),
        ));
    }
    let block = Block::new()
        .borders(Borders::TOP)
        .title(Line::from(title))
        .border_style(DIM);
    let inner = block.inner(area);
    f.render_widget(block, area);
    // What this blimp's link cannot do, above everything else.
    let limits = app.limits_of(b);
    let inner = if limits.is_empty() || inner.height < 4 {
        inner
    } else {
        let [top, rest] =
            Layout::vertical([Constraint::Length(1), Constraint::Min(0)]).areas(inner);
        let mut text = limits.join(" · ");
        if top.width < 100 {
            text = text
                .replace("no confirmations", "no confirm")
                .replace("one telemetry slot", "1 telemetry slot")
                .replace("parameter", "param");
        }
        let via = match b.link_index.and_then(|i| app.state.snapshot.links.get(i)) {
            Some(l) if app.state.snapshot.links.len() > 1 && top.width >= 100 => {
                format!(" ({})", link_label(&l.name))
            }
            _ => String::new(),
        };
        let line = Line::from(vec![
            Span::styled(
                if top.width < 100 {
                    "link: ".to_string()
                } else {
                    format!("link limits{via}: ")
                },
                WARN.bold(),
            ),
            Span::styled(text, WARN),
        ]);
        f.render_widget(Paragraph::new(line), top);
        rest
    };
    let cam_w = if inner.width >= 60 { 23 } else { 0 };
    let [left, cam] =
        Layout::horizontal([Constraint::Min(10), Constraint::Length(cam_w)]).areas(inner);
    if cam_w > 0 {
        // 14 grid rows in half-blocks plus the border.
        let [cam, _] = Layout::vertical([Constraint::Max(9), Constraint::Min(0)]).areas(cam);
        camera(f, cam, b);
    }
    let ev_h = if left.height >= 14 { 4 } else { 0 };
    let [text, link, charts, evs] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(1),
        Constraint::Min(2),
        Constraint::Length(ev_h),
    ])
    .areas(left);
    // The station's loss figures both ways: over its window (coloured by it) and in total.
    let l = &b.link;
    let win = l.rx_loss.max(l.tx_loss);
    let link_line = Line::from(vec![
        Span::raw(format!("loss {:.0} s ", l.window_s)),
        Span::styled(loss_counts(&l.rx_window, &l.tx_window), loss_style(win)),
        Span::styled(
            format!("  total {}", loss_counts(&l.rx_total, &l.tx_total)),
            DIM,
        ),
    ]);
    f.render_widget(Paragraph::new(link_line), link);
    let t = b.telemetry.as_ref();
    let line = match t {
        Some(t) => {
            let act: Vec<String> = t
                .actuators
                .iter()
                .enumerate()
                .map(|(i, a)| {
                    if i < 2 {
                        format!("{a:.2}")
                    } else {
                        format!("{a:.0}°")
                    }
                })
                .collect();
            format!(
                "h {:.2}→{:.2} m  yaw {:.0}°→{:.0}°  fwd {:+.2}  act {}",
                t.height,
                t.height_sp,
                t.yaw.to_degrees(),
                t.yaw_sp.to_degrees(),
                t.forward,
                act.join(" ")
            )
        }
        None => "no telemetry yet".into(),
    };
    f.render_widget(Paragraph::new(line), text);
    let n_charts = if charts.height >= 9 { 3 } else { 2 };
    let cs =
        Layout::vertical(vec![Constraint::Ratio(1, n_charts); n_charts as usize]).split(charts);
    let pts = &app.state.series;
    let t1 = pts.back().map(|p| p.t_ms).unwrap_or(0) as f64 / 1000.0;
    let t0 = t1 - app.state.window_ms as f64 / 1000.0;
    let get = |g: fn(&SeriesPoint) -> f64| -> Vec<(f64, f64)> {
        pts.iter().map(|p| (p.t_ms as f64 / 1000.0, g(p))).collect()
    };
    let h = get(|p| f64::from(p.height));
    let hsp = get(|p| f64::from(p.height_sp));
    chart(
        f,
        cs[0],
        "height m",
        &[(&h, Color::Cyan), (&hsp, Color::DarkGray)],
        t0,
        t1,
    );
    let y = get(|p| f64::from(p.yaw.to_degrees()));
    let ysp = get(|p| f64::from(p.yaw_sp.to_degrees()));
    chart(
        f,
        cs[1],
        "yaw °",
        &[(&y, Color::Yellow), (&ysp, Color::DarkGray)],
        t0,
        t1,
    );
    if n_charts == 3 {
        let m1 = get(|p| f64::from(p.actuators[0]));
        let m2 = get(|p| f64::from(p.actuators[1]));
        let fw = get(|p| f64::from(p.forward));
        chart(
            f,
            cs[2],
            "motors, fwd",
            &[
                (&m1, Color::Green),
                (&m2, Color::LightGreen),
                (&fw, Color::Magenta),
            ],
            t0,
            t1,
        );
    }
    if ev_h > 0 {
        let label = b.label();
        let lines: Vec<Line> = app
            .state
            .events
            .iter()
            .rev()
            .filter(|e| e.blimp.as_deref() == Some(label))
            .take(ev_h as usize)
            .map(event_line)
            .collect();
        f.render_widget(
            Paragraph::new(lines).block(
                Block::new()
                    .borders(Borders::TOP)
                    .title(" its events ")
                    .border_style(DIM),
            ),
            evs,
        );
    }
}

fn chart(
    f: &mut Frame,
    area: Rect,
    name: &str,
    series: &[(&Vec<(f64, f64)>, Color)],
    t0: f64,
    t1: f64,
) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (s, _) in series {
        for &(_, v) in s.iter() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !lo.is_finite() {
        lo = 0.0;
        hi = 1.0;
    }
    if hi - lo < 1e-3 {
        hi = lo + 1.0;
    }
    let datasets: Vec<Dataset> = series
        .iter()
        .map(|(s, c)| {
            Dataset::default()
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::new().fg(*c))
                .data(s)
        })
        .collect();
    let [label, plot] =
        Layout::horizontal([Constraint::Length(12), Constraint::Min(4)]).areas(area);
    let lines = vec![
        Line::from(Span::styled(name.to_string(), Style::new().bold())),
        Line::from(Span::styled(format!("{hi:.1}…{lo:.1}"), DIM)),
    ];
    f.render_widget(Paragraph::new(lines), label);
    let c = Chart::new(datasets)
        .x_axis(Axis::default().bounds([t0, t1]))
        .y_axis(Axis::default().bounds([lo, hi]))
        .legend_position(None);
    f.render_widget(c, plot);
}

fn camera(f: &mut Frame, area: Rect, b: &BlimpView) {
    let Some(c) = &b.camera else {
        f.render_widget(Paragraph::new(" no camera").style(DIM), area);
        return;
    };
    let title = match &c.detection {
        Some(d) => format!(" {} {}×{} ", short(d, 9), c.rows, c.cols),
        None => format!(" camera {}×{} ", c.rows, c.cols),
    };
    let block = Block::bordered().title(title).border_style(DIM);
    let inner = block.inner(area);
    f.render_widget(block, area);
    let (rows, cols) = (usize::from(c.rows), usize::from(c.cols));
    let mut grid = vec![vec![false; cols]; rows];
    for [r, col] in &c.cells {
        if let Some(x) = grid
            .get_mut(usize::from(*r))
            .and_then(|row| row.get_mut(usize::from(*col)))
        {
            *x = true;
        }
    }
    let centre = c
        .centre
        .map(|[r, col]| (r.max(0.0) as usize, col.max(0.0) as usize));
    let mut lines = Vec::new();
    for pair in 0..rows.div_ceil(2).min(usize::from(inner.height)) {
        let mut spans = Vec::new();
        for col in 0..cols.min(usize::from(inner.width)) {
            let top = grid[pair * 2][col];
            let bot = grid.get(pair * 2 + 1).is_some_and(|r| r[col]);
            let is_centre = centre.is_some_and(|(r, cc)| cc == col && r / 2 == pair);
            if is_centre {
                spans.push(Span::styled("+", Style::new().fg(Color::Red).bold()));
                continue;
            }
            let ch = match (top, bot) {
                (true, true) => "█",
                (true, false) => "▀",
                (false, true) => "▄",
                (false, false) => "·",
            };
            spans.push(Span::styled(
                ch,
                if top || bot {
                    Style::new().fg(Color::LightYellow)
                } else {
                    DIM
                },
            ));
        }
        lines.push(Line::from(spans));
    }
    f.render_widget(Paragraph::new(lines), inner);
}

fn params(f: &mut Frame, area: Rect, app: &App) {
    let label = app
        .selected_blimp()
        .map(|b| b.label().to_string())
        .unwrap_or_default();
    let readable = app.selected_blimp().is_none_or(|b| app.can_read_params(b));
    let mut title = vec![Span::raw(format!(" parameters · {label} "))];
    if !readable {
        let why = if app.can_transmit() {
            "read-back unavailable on this link: values unknown "
        } else {
            "replay: no read-back "
        };
        title.push(Span::styled(format!("· {why}"), WARN));
    }
    if !app.staged.is_empty() {
        title.push(Span::raw(format!(
            "· {} staged (c commits) ",
            app.staged.len()
        )));
    }
    let block = Block::new()
        .borders(Borders::TOP)
        .title(Line::from(title))
        .border_style(DIM);
    let rows = app.param_rows();
    if rows.is_empty() {
        f.render_widget(
            Paragraph::new("reading the parameter table…")
                .style(DIM)
                .block(block),
            area,
        );
        return;
    }
    let loaded = app.state.params.is_some();
    let unknown = if readable { "…" } else { "n/a" };
    let inner_h = area.height.saturating_sub(2) as usize;
    let offset = if app.view.param_cursor < inner_h {
        0
    } else {
        app.view.param_cursor + 1 - inner_h
    };
    let show = |v: &Option<serde_json::Value>| {
        v.as_ref()
            .map(value_text)
            .unwrap_or_else(|| if loaded { "—".into() } else { unknown.into() })
    };
    let body: Vec<Row> = rows
        .iter()
        .enumerate()
        .skip(offset)
        .take(inner_h)
        .map(|(i, r)| {
            let range = match (&r.min, &r.max) {
                (Some(a), Some(b)) if !a.is_boolean() => {
                    format!("{}…{}", value_text(a), value_text(b))
                }
                _ => String::new(),
            };
            let staged = r.staged.as_ref().map(value_text).unwrap_or_default();
            let drift = r.drift();
            let row = Row::new(vec![
                Cell::from(r.name.clone()),
                Cell::from(show(&r.active)),
                Cell::from(Span::styled(staged, WARN.bold())),
                Cell::from(value_text(&r.default)),
                Cell::from(show(&r.stored)),
                Cell::from(Span::styled(
                    drift,
                    if drift.is_empty() { Style::new() } else { WARN },
                )),
                Cell::from(Span::styled(range, DIM)),
                Cell::from(Span::styled(r.unit.clone(), DIM)),
            ]);
            if i == app.view.param_cursor {
                row.style(SEL)
            } else {
                row
            }
        })
        .collect();
    let widths = [
        Constraint::Length(15),
        Constraint::Length(8),
        Constraint::Length(8),
        Constraint::Length(8),
        Constraint::Length(8),
        Constraint::Length(6),
        Constraint::Length(12),
        Constraint::Length(4),
    ];
    let table = Table::new(body, widths)
        .header(
            Row::new([
                "name", "value", "staged", "default", "stored", "drift", "range", "unit",
            ])
            .style(Style::new().add_modifier(Modifier::BOLD | Modifier::UNDERLINED)),
        )
        .block(block);
    f.render_widget(table, area);
}

fn event_line(e: &Event) -> Line<'static> {
    let st = match e.level.as_str() {
        "error" => BAD,
        "warn" => WARN,
        _ => Style::new(),
    };
    Line::from(vec![
        Span::styled(format!("{} ", station_time(e.t_ms)), DIM),
        Span::styled(format!("{:<5} ", e.level), st),
        Span::raw(e.message.clone()),
    ])
}

fn event_log(f: &mut Frame, area: Rect, app: &App) {
    let block = Block::new()
        .borders(Borders::TOP)
        .title(" events ")
        .border_style(DIM);
    let n = area.height.saturating_sub(1) as usize;
    let sel = app.selected_blimp().map(|b| b.label().to_string());
    let mut lines: Vec<Line> = app
        .state
        .events
        .iter()
        .rev()
        .take(n)
        .map(|e| {
            let l = event_line(e);
            if e.blimp.is_some() && e.blimp == sel {
                l.patch_style(Modifier::BOLD)
            } else {
                l
            }
        })
        .collect();
    lines.reverse();
    f.render_widget(Paragraph::new(lines).block(block), area);
}

fn footer(f: &mut Frame, area: Rect, app: &App) {
    // While a number is typed the footer prompts for Enter, unless a key was refused since
    // (typing a digit clears the status line), which the status line then says.
    if let Some(n) = app.pending_number()
        && app.current_status().is_none()
    {
        let who = match app
            .pending_row()
            .and_then(|i| app.state.snapshot.blimps.get(i))
        {
            Some(b) => format!(" ({})", b.label()),
            None => " (no such blimp)".to_string(),
        };
        let t = format!(" select blimp #{n}_{who}  Enter selects, Esc cancels");
        f.render_widget(Paragraph::new(t).style(PENDING), area);
        return;
    }
    if let Some(s) = app.current_status() {
        let st = match s.level {
            Level::Ok => OK,
            Level::Info => Style::new(),
            Level::Warn => WARN,
            Level::Error => BAD.bold(),
        };
        f.render_widget(Paragraph::new(format!(" {}", s.text)).style(st), area);
        return;
    }
    let line = if !app.can_transmit() {
        Line::from(vec![
            Span::raw(" p:pause [ ]:speed { }:±10 s ?:help q:quit "),
            Span::styled(
                "m a s L E R P: unavailable (replay)",
                DIM.add_modifier(Modifier::CROSSED_OUT),
            ),
        ])
    } else if app.manual.is_some() {
        Line::from(" +/-:height ←/→:yaw f/b:thrust Space:zero a:auto s:stop E:E-STOP ?:help")
    } else if app.view.pane == Pane::Params {
        Line::from(" ↑↓:param Enter:edit ⌫:unstage c:commit r:re-read t:mark P:push Tab:swarm ?")
    } else {
        Line::from(" ?:help m:manual a:auto s:stop L:land all E:E-STOP Tab:params t:mark q:quit")
    };
    f.render_widget(Paragraph::new(line), area);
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

fn modal(f: &mut Frame, area: Rect, app: &App, m: &Modal) {
    match m {
        Modal::Help => {
            let inner = popup(
                f,
                area,
                62,
                HELP.len() as u16 + 3,
                "keys (any key closes)",
                Style::new().fg(Color::Cyan),
            );
            let mut lines: Vec<Line> = HELP
                .iter()
                .map(|(k, d)| {
                    Line::from(vec![
                        Span::styled(format!("{k:>12}  "), Style::new().bold()),
                        Span::raw(*d),
                    ])
                })
                .collect();
            let s = app.steps;
            lines.push(Line::from(Span::styled(
                format!(
                    "steps: height {:.2} m, yaw {:.0}°, thrust {:.2}",
                    s.height,
                    s.yaw.to_degrees(),
                    s.thrust
                ),
                DIM,
            )));
            f.render_widget(Paragraph::new(lines), inner);
        }
        Modal::ConfirmQuit { label } => {
            let inner = popup(f, area, 56, 5, "quit?", WARN);
            let t = vec![
                Line::from(format!("This console holds {label} in Manual.")),
                Line::from("Hand it back to autonomy and quit?"),
                Line::from(Span::styled(
                    "y / Enter: yes    n / Esc: stay",
                    Style::new().bold(),
                )),
            ];
            f.render_widget(Paragraph::new(t), inner);
        }
        Modal::ConfirmEstopRelease => {
            let inner = popup(f, area, 58, 5, "release the e-stop?", BAD);
            let t = vec![
                Line::from("Release the e-stop on every blimp?"),
                Line::from("They stay disarmed until commanded again."),
                Line::from(Span::styled(
                    "y / Enter: release    n / Esc: keep stopped",
                    Style::new().bold(),
                )),
            ];
            f.render_widget(Paragraph::new(t), inner);
        }
        Modal::EstopGrid => estop_grid(f, area, app),
        Modal::ConfirmCommit => {
            let rows = app.param_rows();
            let label = app
                .selected_blimp()
                .map(|b| b.label().to_string())
                .unwrap_or_default();
            let mut t: Vec<Line> = app
                .staged
                .iter()
                .map(|(k, v)| {
                    let old = rows
                        .iter()
                        .find(|r| &r.name == k)
                        .and_then(|r| r.active.as_ref())
                        .map(value_text)
                        .unwrap_or_else(|| "?".into());
                    Line::from(format!("  {k:<15} {old} → {}", value_text(v)))
                })
                .collect();
            t.push(Line::from(""));
            t.push(Line::from(Span::styled(
                format!("Set, verify and commit to flash on {label}?  y / n"),
                Style::new().bold(),
            )));
            let inner = popup(f, area, 60, t.len() as u16 + 2, "commit parameters", WARN);
            f.render_widget(Paragraph::new(t), inner);
        }
        Modal::EditParam {
            name,
            buffer,
            error,
        } => {
            let info = app.state.param_info.iter().find(|p| &p.name == name);
            let desc = info
                .map(|i| {
                    let range = match (&i.min, &i.max) {
                        (Some(a), Some(b)) if !a.is_boolean() => {
                            format!(", {}…{}", value_text(a), value_text(b))
                        }
                        _ => String::new(),
                    };
                    format!(
                        "{} ({}{range}, default {}) {}",
                        i.name,
                        i.ty,
                        value_text(&i.default),
                        i.doc
                    )
                })
                .unwrap_or_else(|| name.clone());
            let mut t = vec![
                Line::from(desc),
                Line::from(vec![
                    Span::raw("> "),
                    Span::styled(format!("{buffer}▏"), Style::new().bold()),
                ]),
            ];
            match error {
                Some(e) => t.push(Line::from(Span::styled(e.clone(), BAD))),
                None => t.push(Line::from(Span::styled(
                    "Enter stages (acts in RAM after commit), Esc cancels",
                    DIM,
                ))),
            }
            let inner = popup(
                f,
                area,
                64,
                5,
                "edit parameter",
                Style::new().fg(Color::Cyan),
            );
            f.render_widget(Paragraph::new(t), inner);
        }
        Modal::PushPath { buffer, error } => {
            let targets = app.push_targets();
            let names: Vec<&str> = targets.iter().map(|(_, l)| l.as_str()).collect();
            let mut t = vec![
                Line::from(format!(
                    "Push a profile to {} blimp(s): {}",
                    names.len(),
                    short(&names.join(", "), 40)
                )),
                Line::from(vec![
                    Span::raw("file> "),
                    Span::styled(format!("{buffer}▏"), Style::new().bold()),
                ]),
            ];
            match error {
                Some(e) => t.push(Line::from(Span::styled(e.clone(), BAD))),
                None => t.push(Line::from(Span::styled(
                    "set, verify, commit, confirm per blimp · Enter pushes",
                    DIM,
                ))),
            }
            let inner = popup(f, area, 70, 5, "push profile", Style::new().fg(Color::Cyan));
            f.render_widget(Paragraph::new(t), inner);
        }
        Modal::PushResults => push_results(f, area, app),
    }
}

fn push_results(f: &mut Frame, area: Rect, app: &App) {
    let Some(job) = &app.push else { return };
    let total = job.targets.len().max(1);
    let h = (job.targets.len() as u16 + 5).min(area.height);
    let inner = popup(
        f,
        area,
        76,
        h,
        &format!("{} (any key closes)", short(&job.what, 40)),
        Style::new().fg(Color::Cyan),
    );
    let [g, list] = Layout::vertical([Constraint::Length(1), Constraint::Min(1)]).areas(inner);
    let done = if job.report.is_some() {
        total
    } else {
        job.done.min(total)
    };
    let label = match (&job.report, &job.error) {
        (Some(r), _) if r.all_ok() => format!("{done}/{total} done · all ok"),
        (Some(_), _) => format!("{done}/{total} done · some failed"),
        (None, Some(e)) => format!("failed: {}", short(e, 50)),
        (None, None) => format!("{done}/{total} in progress"),
    };
    let style = match (&job.report, &job.error) {
        (Some(r), _) if r.all_ok() => OK,
        (None, None) => Style::new().fg(Color::Cyan),
        _ => BAD,
    };
    f.render_widget(
        Gauge::default()
            .ratio(done as f64 / total as f64)
            .label(label)
            .gauge_style(style),
        g,
    );
    let mut lines = Vec::new();
    for t in &job.targets {
        let r = job
            .report
            .as_ref()
            .and_then(|r| r.results.iter().find(|x| &x.blimp == t));
        let line = match r {
            Some(r) => {
                let (txt, st) = match r.outcome {
                    Outcome::Committed => ("committed", OK),
                    Outcome::Applied => ("applied", OK),
                    Outcome::NotCommitted => ("not committed", WARN),
                    Outcome::Failed => ("FAILED", BAD),
                };
                Line::from(vec![
                    Span::raw(format!("{:<10} ", short(t, 10))),
                    Span::styled(format!("{txt:<13} "), st.bold()),
                    Span::styled(
                        format!(
                            "at {} · {} tries · {} ms {}",
                            r.stage,
                            r.attempts,
                            r.elapsed_ms,
                            r.reason.clone().unwrap_or_default()
                        ),
                        DIM,
                    ),
                ])
            }
            None => {
                let stage = job
                    .stages
                    .get(t)
                    .cloned()
                    .unwrap_or_else(|| "queued".into());
                Line::from(vec![
                    Span::raw(format!("{:<10} ", short(t, 10))),
                    Span::styled(stage, WARN),
                ])
            }
        };
        lines.push(line);
    }
    f.render_widget(Paragraph::new(lines), list);
}

fn estop_grid(f: &mut Frame, area: Rect, app: &App) {
    let blimps = &app.state.snapshot.blimps;
    let cell_w = 14u16;
    let w = area.width.saturating_sub(4).min(cell_w * 8 + 2);
    let per_row = ((w.saturating_sub(2)) / cell_w).max(1) as usize;
    let grid_rows = blimps.len().div_ceil(per_row) as u16;
    let h = (grid_rows + 4).min(area.height);
    let inner = popup(f, area, w, h, "E-STOP ALL", BAD.bold());
    let confirmed = blimps.iter().filter(|b| b.estop == "confirmed").count();
    let unreachable = blimps.iter().filter(|b| b.estop == "unreachable").count();
    let sent = blimps.iter().filter(|b| b.estop == "sent").count();
    let pending = blimps.len() - confirmed - unreachable - sent;
    let mut head = format!("{confirmed} confirmed · {pending} waiting · {unreachable} unreachable");
    if sent > 0 {
        head.push_str(&format!(" · {sent} sent, cannot confirm"));
    }
    if let Some(r) = &app.state.estop_report {
        head.push_str(&format!(" · burst {} frames", r.burst));
    } else if app.estop_pending {
        head.push_str(" · sending…");
    }
    let mut lines = vec![Line::from(Span::styled(head, Style::new().bold()))];
    for chunk in blimps.chunks(per_row) {
        let spans: Vec<Span> = chunk
            .iter()
            .map(|b| {
                let reported = app.state.estop_report.as_ref();
                let unreach = b.estop == "unreachable"
                    || reported.is_some_and(|r| r.unreachable.iter().any(|u| u == b.label()));
                let ok = b.estop == "confirmed"
                    || reported.is_some_and(|r| r.confirmed.iter().any(|u| u == b.label()));
                let unconfirmable = b.estop == "sent"
                    || reported.is_some_and(|r| r.unconfirmed.iter().any(|u| u == b.label()));
                let (mark, st) = if ok {
                    ("✓", Style::new().bg(Color::Green).fg(Color::Black))
                } else if unconfirmable {
                    ("~", Style::new().bg(Color::Blue).fg(Color::White))
                } else if unreach {
                    ("✗", Style::new().bg(Color::Red).fg(Color::White).bold())
                } else {
                    ("…", Style::new().bg(Color::Yellow).fg(Color::Black))
                };
                Span::styled(format!("{:<11}{mark} ", short(b.label(), 11)), st)
            })
            .flat_map(|s| [s, Span::raw(" ")])
            .collect();
        lines.push(Line::from(spans));
    }
    lines.push(Line::from(Span::styled(
        "R: release (asks) · any other key hides this grid",
        DIM,
    )));
    f.render_widget(Paragraph::new(lines), inner);
}
