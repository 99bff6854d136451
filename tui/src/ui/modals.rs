//! The popups: help, questions, text fields, push results and the e-stop grid.

use super::*;

pub(super) fn modal(f: &mut Frame, area: Rect, app: &App, m: &Modal) {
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
        // Typed in the footer, so the swarm it filters stays in view.
        Modal::NameFilter { .. } => {}
        Modal::Fields { cursor } => fields(f, area, app, *cursor),
    }
}

pub(super) fn push_results(f: &mut Frame, area: Rect, app: &App) {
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

pub(super) fn estop_grid(f: &mut Frame, area: Rect, app: &App) {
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

/// The field picker: every series field, its unit, and whether the chart plots it.
fn fields(f: &mut Frame, area: Rect, app: &App, cursor: usize) {
    let inner = popup(
        f,
        area,
        40,
        SeriesField::KNOWN.len() as u16 + 4,
        "plot fields",
        Style::new().fg(Color::Cyan),
    );
    let mut lines: Vec<Line> = SeriesField::KNOWN
        .iter()
        .enumerate()
        .map(|(i, field)| {
            let pick = app.view.plot.iter().position(|p| p == field);
            let mark = match pick {
                Some(k) => format!("[{}]", k + 1),
                None => "[ ]".into(),
            };
            let text = format!(" {mark} {:<10} {}", field.as_str(), field.unit());
            let style = if i == cursor {
                Style::new().reversed()
            } else if pick.is_some() {
                Style::new().bold()
            } else {
                Style::new()
            };
            Line::from(Span::styled(text, style))
        })
        .collect();
    lines.push(Line::from(""));
    lines.push(Line::from(Span::styled(
        " ↑↓ move · Space pick · Esc close",
        DIM,
    )));
    f.render_widget(Paragraph::new(lines), inner);
}
