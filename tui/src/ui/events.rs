//! The event log.

use super::*;

pub(super) fn event_line(e: &Event) -> Line<'static> {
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

pub(super) fn event_log(f: &mut Frame, area: Rect, app: &App) {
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
