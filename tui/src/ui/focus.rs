//! The focus pane of the selected blimp: its values, link loss, charts and camera grid.

use super::*;

pub(super) fn focus(f: &mut Frame, area: Rect, app: &App) {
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
    if !app.view.plot.is_empty() {
        picked_chart(f, charts, app);
    } else {
        fixed_charts(f, charts, app);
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

/// Colours of the picked fields, in pick order.
const PICK_COLOURS: [Color; 6] = [
    Color::Cyan,
    Color::Yellow,
    Color::Green,
    Color::Magenta,
    Color::LightRed,
    Color::LightBlue,
];

/// The fields picked with `v`, overlaid in one chart of the window, a legend above it.
fn picked_chart(f: &mut Frame, area: Rect, app: &App) {
    let [legend, plot] = Layout::vertical([Constraint::Length(1), Constraint::Min(1)]).areas(area);
    let pts = &app.state.series;
    let t1 = pts.back().map(|p| p.t_ms).unwrap_or(0) as f64 / 1000.0;
    let t0 = t1 - app.state.window_ms as f64 / 1000.0;
    let data: Vec<(Vec<(f64, f64)>, Color)> = app
        .view
        .plot
        .iter()
        .zip(PICK_COLOURS.iter().cycle())
        .map(|(field, c)| {
            let d = pts
                .iter()
                .filter_map(|p| Some((p.t_ms as f64 / 1000.0, f64::from(p.get(*field)?))))
                .collect();
            (d, *c)
        })
        .collect();
    let mut spans = vec![Span::styled(
        format!("{:>12}", format!("{} s ", app.state.window_ms / 1000)),
        DIM,
    )];
    for (field, (_, c)) in app.view.plot.iter().zip(&data) {
        let unit = field.unit();
        let text = if unit.is_empty() {
            format!("━ {field}  ")
        } else {
            format!("━ {field} {unit}  ")
        };
        spans.push(Span::styled(text, Style::new().fg(*c)));
    }
    f.render_widget(Paragraph::new(Line::from(spans)), legend);
    let series: Vec<(&Vec<(f64, f64)>, Color)> = data.iter().map(|(d, c)| (d, *c)).collect();
    chart(f, plot, "picked", &series, t0, t1);
}

/// The height, yaw and motor charts of the selected blimp.
fn fixed_charts(f: &mut Frame, charts: Rect, app: &App) {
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
}

pub(super) fn chart(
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

pub(super) fn camera(f: &mut Frame, area: Rect, b: &BlimpView) {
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
