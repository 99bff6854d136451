//! The swarm table: one row per blimp, with the columns that fit the width.

use super::*;

pub(super) fn state_short(s: &str) -> &str {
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

pub(super) fn mode_cell(app: &App, b: &BlimpView, wide: bool) -> Cell<'static> {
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

pub(super) fn lease_cell(app: &App, b: &BlimpView, n: usize) -> Cell<'static> {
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

/// The station's windowed loss, coloured by the worse direction of the window: counts both
/// ways when `counts`, else that direction's percentage.
pub(super) fn link_cell(b: &BlimpView, counts: bool) -> Cell<'static> {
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

pub(super) fn param_cell(app: &App, b: &BlimpView) -> Cell<'static> {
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

pub(super) fn det_cell(b: &BlimpView, n: usize) -> Cell<'static> {
    match b.camera.as_ref().and_then(|c| c.detection.as_deref()) {
        Some(d) => Cell::from(Span::styled(
            short(d, n),
            Style::new().fg(Color::LightYellow),
        )),
        None => Cell::from(Span::styled("—", DIM)),
    }
}

pub(super) fn swarm_table(f: &mut Frame, area: Rect, app: &App) {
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
    let order = app.view.order(&app.state);
    let marked = if app.marked.is_empty() {
        String::new()
    } else {
        format!("· {} marked ", app.marked.len())
    };
    let mut title = format!(" swarm {online}/{n} online · h above launch {marked}");
    if title.chars().count() + air.width() + 2 > usize::from(area.width) {
        title = format!(" swarm {online}/{n} · h above launch {marked}");
    }
    // Sorted or filtered: what is shown comes first, the right-hand title may cover the end.
    if let Some(d) = app.view.describe() {
        title = format!(
            " swarm {online}/{n} · {} shown · {d} · h above launch {marked}",
            order.len()
        );
    }
    let block = Block::new()
        .borders(Borders::TOP)
        .title(title)
        .title_top(air.right_aligned())
        .border_style(DIM);
    let inner_h = area.height.saturating_sub(2) as usize;
    let pos = order
        .iter()
        .position(|&i| i == app.view.selected)
        .unwrap_or(0);
    let offset = if pos < inner_h { 0 } else { pos + 1 - inner_h };
    let (hdr, widths) = columns(wide);
    let blimps = &app.state.snapshot.blimps;
    let rows: Vec<Row> = order
        .iter()
        .skip(offset)
        .take(inner_h)
        .map(|&i| blimp_row(app, i, &blimps[i], wide))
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
pub(super) fn airtime_line(app: &App, wide: bool) -> Line<'static> {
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

/// One blimp's row of the table (`i`: its index in the snapshot), all columns when `wide`.
pub(super) fn blimp_row(app: &App, i: usize, b: &BlimpView, wide: bool) -> Row<'static> {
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
}

/// The table's column titles and widths, all of them when `wide`.
pub(super) fn columns(wide: bool) -> (Vec<&'static str>, Vec<Constraint>) {
    if wide {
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
    }
}
