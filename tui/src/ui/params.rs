//! The parameters pane of the selected blimp.

use super::*;

pub(super) fn params(f: &mut Frame, area: Rect, app: &App) {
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
