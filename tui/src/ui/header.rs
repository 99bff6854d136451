//! The header line (connection, links, recording, drops, clock) and the replay bar.

use super::*;

pub(super) fn conn_span(app: &App, short: bool) -> Span<'static> {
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

/// A link's name made short: `driver:` and the file name of its target, without the
/// parenthesised remarks (`native:/dev/ttyACM0` → `native:ttyACM0`).
pub(super) fn link_label(name: &str) -> String {
    let base = name.split(" (").next().unwrap_or(name);
    match base.split_once(':') {
        Some((driver, target)) => format!("{driver}:{}", file_name(target)),
        None => file_name(base),
    }
}

/// The file name of a path.
pub(super) fn file_name(path: &str) -> String {
    std::path::Path::new(path)
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.to_string())
}

/// The recording's header field, its file name cut to `name_w` characters.
pub(super) fn rec_spans(app: &App, name_w: usize) -> Vec<Span<'static>> {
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
pub(super) fn rec_failed(app: &App) -> Option<String> {
    let r = app.state.snapshot.recording.as_ref()?;
    (r.state == "error").then(|| {
        format!(
            " RECORDING STOPPED (flying goes on): {} ",
            r.error.as_deref().unwrap_or("write failed")
        )
    })
}

pub(super) fn header(f: &mut Frame, area: Rect, app: &App) {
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
pub(super) fn header_spans(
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

pub(super) fn replay_bar(f: &mut Frame, area: Rect, app: &App) {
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

pub(super) fn fmt_speed(s: f32) -> String {
    if s >= 1.0 {
        format!("{s:.0}")
    } else {
        format!("{s:.2}")
    }
}
