//! The swarm grid: one cell per blimp, coloured by its state, so a hundred blimps fit a
//! 45-line terminal; above it the selected blimp's full row and what needs attention.

use super::*;
use crate::view::{Attention, attention};

/// Widest cell: number, a 12-character name, a mark.
const CELL_MAX: usize = 20;
/// Narrowest cell: number and mark.
const CELL_MIN: usize = 7;

/// How a cell looks: its mark and colours. Offline or unreachable red, another attention
/// yellow, Manual cyan, stopped or landing grey, flying green.
fn cell_look(app: &App, b: &BlimpView) -> (char, Style) {
    let why = attention(b);
    let black = |c: Color| Style::new().bg(c).fg(Color::Black);
    if why.contains(&Attention::Offline) || b.estop == mochi_api::EstopState::Unreachable {
        return ('✗', Style::new().bg(Color::Red).fg(Color::White).bold());
    }
    if !why.is_empty() {
        return ('!', black(Color::Yellow));
    }
    if b.mode == Some(mochi_api::Mode::Manual) {
        let mark = if app.lease_is_mine(b) { '✓' } else { 'M' };
        return (mark, black(Color::Cyan));
    }
    let grounded = matches!(
        b.mode,
        Some(mochi_api::Mode::Stop | mochi_api::Mode::Land) | None
    ) || matches!(
        b.state,
        Some(
            mochi_api::FlightState::Estopped
                | mochi_api::FlightState::Disarmed
                | mochi_api::FlightState::Landed
        )
    );
    if grounded {
        return ('■', Style::new().bg(Color::DarkGray).fg(Color::White));
    }
    (' ', black(Color::Green))
}

pub(super) fn swarm_grid(f: &mut Frame, area: Rect, app: &App) {
    let blimps = &app.state.snapshot.blimps;
    let n = blimps.len();
    let online = blimps.iter().filter(|b| b.online).count();
    let order = app.view.order(&app.state);
    let need = order
        .iter()
        .filter(|&&i| !attention(&blimps[i]).is_empty())
        .count();
    // Sorted or filtered: what is shown comes first, the right-hand title may cover the end.
    let title = match app.view.describe() {
        Some(d) => format!(
            " swarm {online}/{n} · {} shown · {d} · {need} need attention · grid ",
            order.len()
        ),
        None => format!(" swarm {online}/{n} online · {need} need attention · grid "),
    };
    let wide = area.width >= 120;
    let block = Block::new()
        .borders(Borders::TOP)
        .title(title)
        .title_top(airtime_line(app, wide).right_aligned())
        .border_style(DIM);
    let inner = block.inner(area);
    f.render_widget(block, area);
    if inner.height < 4 {
        return;
    }
    let [detail, legend, cells] = Layout::vertical([
        Constraint::Length(2),
        Constraint::Length(1),
        Constraint::Min(1),
    ])
    .areas(inner);

    // The selected blimp's full row.
    let (hdr, widths) = columns(wide);
    let rows: Vec<Row> = app
        .selected_blimp()
        .map(|b| blimp_row(app, app.view.selected, b, wide).style(SEL))
        .into_iter()
        .collect();
    let table = Table::new(rows, widths)
        .header(
            Row::new(hdr).style(Style::new().add_modifier(Modifier::BOLD | Modifier::UNDERLINED)),
        )
        .column_spacing(1);
    f.render_widget(table, detail);

    // What the colours say, and why the selected blimp needs attention.
    let mut spans = Vec::new();
    for (t, st) in [
        (" flying ", Style::new().bg(Color::Green).fg(Color::Black)),
        (
            " ! attention ",
            Style::new().bg(Color::Yellow).fg(Color::Black),
        ),
        (" ✗ offline ", Style::new().bg(Color::Red).fg(Color::White)),
        (" M manual ", Style::new().bg(Color::Cyan).fg(Color::Black)),
        (
            " ■ stopped ",
            Style::new().bg(Color::DarkGray).fg(Color::White),
        ),
    ] {
        spans.push(Span::styled(t, st));
        spans.push(Span::raw(" "));
    }
    if let Some(b) = app.selected_blimp() {
        let why: Vec<&str> = attention(b).iter().map(|a| a.name()).collect();
        if !why.is_empty() {
            spans.push(Span::styled(
                format!("{}: {}", b.label(), why.join(", ")),
                WARN,
            ));
        }
    }
    f.render_widget(Paragraph::new(Line::from(spans)), legend);

    if order.is_empty() {
        let t = if n == 0 {
            "no blimps yet"
        } else {
            "no blimp matches the filter · / ! F change it"
        };
        f.render_widget(Paragraph::new(Span::styled(t, DIM)), cells);
        return;
    }
    // The widest cells that fit every blimp shown; the narrowest scroll to the selection.
    let w = usize::from(cells.width);
    let h = usize::from(cells.height).max(1);
    let per_row = order.len().div_ceil(h).max(1);
    let cell_w = (w / per_row).clamp(CELL_MIN, CELL_MAX);
    let per_row = (w / cell_w).max(1);
    // Lead mark, number, space, name, space, mark, gap.
    let name_w = cell_w.saturating_sub(8);
    let pos = order.iter().position(|&i| i == app.view.selected);
    let first_row = match pos {
        Some(p) if p / per_row >= h => p / per_row + 1 - h,
        _ => 0,
    };
    let pending = app.pending_row();
    let lines: Vec<Line> = order
        .chunks(per_row)
        .skip(first_row)
        .take(h)
        .map(|row| {
            let mut spans = Vec::new();
            for &i in row {
                let b = &blimps[i];
                let (mark, mut st) = cell_look(app, b);
                let lead = if pending == Some(i) {
                    st = PENDING;
                    '▸'
                } else if i == app.view.selected {
                    st = SEL.bold();
                    '▸'
                } else if app.marked.contains(&b.mac) {
                    '*'
                } else {
                    ' '
                };
                // A name cut shorter than six characters says less than the number.
                let name = match name_w {
                    0..=5 => String::new(),
                    k => format!(" {:<k$}", short(b.label(), k)),
                };
                let text = format!("{lead}{:>3}{name} {mark}", i + 1);
                let pad = cell_w.saturating_sub(text.chars().count() + 1);
                spans.push(Span::styled(text, st));
                spans.push(Span::raw(" ".repeat(pad + 1)));
            }
            Line::from(spans)
        })
        .collect();
    f.render_widget(Paragraph::new(lines), cells);
}
