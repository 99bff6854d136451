//! The footer: the last command's result, or the keys that apply now.

use super::*;

pub(super) fn footer(f: &mut Frame, area: Rect, app: &App) {
    if let Some(Modal::NameFilter { buffer }) = &app.view.modal {
        let shown = app.view.order(&app.state).len();
        let t = format!(" name contains: {buffer}▏ {shown} shown · Enter keeps it, Esc clears it");
        f.render_widget(Paragraph::new(t).style(PENDING), area);
        return;
    }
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
