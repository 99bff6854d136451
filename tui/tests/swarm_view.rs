//! A hundred blimps on one screen: the grid shows every blimp on a 45-line terminal with the
//! selected one's full row; `o` sorts (name, attention, battery, loss, age), `!` `F` `/`
//! filter (attention only, by mode, by name), and ↑↓ move through the rows as shown.
#![allow(clippy::unwrap_used)]

mod common;

/// Tall enough for a table of 30 blimps.
const TALL: u16 = 80;

use common::*;
use crossterm::event::KeyCode;
use mochi_api::types::BlimpView;
use mochi_tui::view::attention;

/// The blimp names on the table's rows, top to bottom (the focus pane's title excluded).
fn table_names(screen: &str) -> Vec<String> {
    screen
        .lines()
        .skip(3)
        .take_while(|l| !l.starts_with(' '))
        .filter_map(|l| l.split_whitespace().find(|w| w.starts_with("blimp-")))
        .map(str::to_string)
        .collect()
}

fn blimp<'a>(a: &'a mochi_tui::App, name: &str) -> &'a BlimpView {
    a.state
        .snapshot
        .blimps
        .iter()
        .find(|b| b.label() == name)
        .expect("a blimp of the snapshot")
}

#[test]
fn the_grid_shows_all_hundred_blimps_on_a_45_line_terminal() {
    let mut a = app(100);
    key(&mut a, KeyCode::Char('g'));
    for w in [80u16, 120, 160] {
        let s = render(&a, w, 45);
        let lines: Vec<&str> = s.lines().collect();
        // Under the column titles, the selected blimp's full row.
        let hdr = lines
            .iter()
            .position(|l| l.starts_with('#'))
            .expect("column titles");
        assert!(
            lines[hdr + 1].contains("blimp-02") && lines[hdr + 1].contains("auto"),
            "the selected blimp's full row is above the grid:\n{s}"
        );
        // Then every blimp's cell, above the focus pane.
        let grid: Vec<&str> = lines[hdr + 3..]
            .iter()
            .take_while(|l| !l.contains("02:4d"))
            .copied()
            .collect();
        let numbers: Vec<&str> = grid
            .iter()
            .flat_map(|l| l.split(['▸', ' ']))
            .filter(|t| !t.is_empty())
            .collect();
        for i in 1..=100 {
            assert!(
                numbers.contains(&i.to_string().as_str()),
                "blimp {i} is on the {w}×45 grid:\n{s}"
            );
        }
        assert!(
            grid.len() <= 16,
            "the grid leaves the focus pane its room:\n{s}"
        );
    }
    insta::assert_snapshot!("grid_100_at_80x45", render(&a, 80, 45));
    insta::assert_snapshot!("grid_100_at_160x45", render(&a, 160, 45));
}

#[test]
fn grid_cells_are_coloured_by_state() {
    let mut a = app(100);
    key(&mut a, KeyCode::Char('g'));
    let buf = render_buffer(&a, 160, 45);
    // Find each blimp's cell by its name and check its background.
    let bg_of = |name: &str| {
        let area = buf.area;
        (5..area.height).find_map(|y| {
            let line: String = (0..area.width).map(|x| buf[(x, y)].symbol()).collect();
            let col = line.find(name)?;
            let x = line[..col].chars().count() as u16;
            Some(buf[(x, y)].bg)
        })
    };
    let blimps = a.state.snapshot.blimps.clone();
    let offline = blimps.iter().find(|b| !b.online).expect("an offline blimp");
    assert_eq!(bg_of(offline.label()), Some(ratatui::style::Color::Red));
    let warn = blimps
        .iter()
        .skip(2)
        .find(|b| b.online && !attention(b).is_empty())
        .expect("a blimp needing attention");
    assert_eq!(bg_of(warn.label()), Some(ratatui::style::Color::Yellow));
    let fine = blimps
        .iter()
        .skip(2)
        .find(|b| {
            attention(b).is_empty()
                && b.mode == Some(mochi_api::Mode::Auto)
                && b.state == Some(mochi_api::FlightState::RandomWalk)
        })
        .expect("a blimp flying without trouble");
    assert_eq!(bg_of(fine.label()), Some(ratatui::style::Color::Green));
}

#[test]
fn o_sorts_by_name_attention_battery_loss_and_age() {
    let mut a = app(30);
    let roster = table_names(&render(&a, 160, TALL));
    assert_eq!(roster.first().map(String::as_str), Some("blimp-01"));

    key(&mut a, KeyCode::Char('o'));
    let s = render(&a, 160, TALL);
    assert!(s.contains("by name"), "the title says the order:\n{s}");
    let mut sorted = roster.clone();
    sorted.sort();
    assert_eq!(table_names(&s), sorted);

    key(&mut a, KeyCode::Char('o'));
    let s = render(&a, 160, TALL);
    let names = table_names(&s);
    let needs: Vec<bool> = names
        .iter()
        .map(|n| !attention(blimp(&a, n)).is_empty())
        .collect();
    let first_fine = needs.iter().position(|x| !x).unwrap_or(needs.len());
    assert!(first_fine > 0, "some blimps need attention:\n{s}");
    assert!(
        needs[first_fine..].iter().all(|x| !x),
        "every blimp needing attention comes before the others:\n{s}"
    );
    assert!(
        !blimp(&a, &names[0]).online,
        "offline is the most urgent:\n{s}"
    );
    insta::assert_snapshot!("sorted_by_attention", s);

    key(&mut a, KeyCode::Char('o'));
    let names = table_names(&render(&a, 160, TALL));
    let volts: Vec<f32> = names
        .iter()
        .map(|n| blimp(&a, n).battery_v.unwrap_or(f32::INFINITY))
        .collect();
    assert!(
        volts.windows(2).all(|w| w[0] <= w[1]),
        "lowest battery first: {volts:?}"
    );

    key(&mut a, KeyCode::Char('o'));
    let names = table_names(&render(&a, 160, TALL));
    let loss: Vec<f32> = names
        .iter()
        .map(|n| {
            let b = blimp(&a, n);
            if b.online {
                b.link.rx_loss.max(b.link.tx_loss)
            } else {
                f32::INFINITY
            }
        })
        .collect();
    assert!(
        loss.windows(2).all(|w| w[0] >= w[1]),
        "highest loss first: {loss:?}"
    );

    key(&mut a, KeyCode::Char('o'));
    let names = table_names(&render(&a, 160, TALL));
    let age: Vec<u64> = names
        .iter()
        .map(|n| blimp(&a, n).link.age_ms.unwrap_or(u64::MAX))
        .collect();
    assert!(
        age.windows(2).all(|w| w[0] >= w[1]),
        "longest unheard first: {age:?}"
    );

    key(&mut a, KeyCode::Char('o'));
    assert_eq!(
        table_names(&render(&a, 160, TALL)),
        roster,
        "back to roster order"
    );
}

#[test]
fn filters_by_attention_mode_and_name() {
    let mut a = app(30);
    key(&mut a, KeyCode::Char('!'));
    let s = render(&a, 160, TALL);
    let names = table_names(&s);
    assert!(!names.is_empty() && names.len() < 30, "some shown:\n{s}");
    for n in &names {
        assert!(
            !attention(blimp(&a, n)).is_empty(),
            "{n} needs attention:\n{s}"
        );
    }
    let expected = a
        .state
        .snapshot
        .blimps
        .iter()
        .filter(|b| !attention(b).is_empty())
        .count();
    assert_eq!(names.len(), expected, "every blimp needing attention");
    assert!(s.contains(&format!("{expected} shown · attention only")));
    key(&mut a, KeyCode::Char('!'));

    // By mode: auto, then manual.
    key(&mut a, KeyCode::Char('F'));
    let s = render(&a, 160, TALL);
    assert!(s.contains("mode auto"), "{s}");
    for n in table_names(&s) {
        let m = blimp(&a, &n).mode.expect("a mode");
        assert!(m.as_str().starts_with("auto"), "{n} is in {m}:\n{s}");
    }
    key(&mut a, KeyCode::Char('F'));
    let s = render(&a, 160, TALL);
    let names = table_names(&s);
    assert!(!names.is_empty());
    for n in &names {
        assert_eq!(blimp(&a, n).mode, Some(mochi_api::Mode::Manual), "{s}");
    }
    for _ in 0..3 {
        key(&mut a, KeyCode::Char('F'));
    }
    assert_eq!(
        table_names(&render(&a, 160, TALL)).len(),
        30,
        "all modes again"
    );

    // By name: the table follows each key; the footer shows what is typed.
    key(&mut a, KeyCode::Char('/'));
    type_text(&mut a, "blimp-1");
    let s = render(&a, 160, TALL);
    let names = table_names(&s);
    assert_eq!(names.len(), 10, "blimp-10…19:\n{s}");
    assert!(names.iter().all(|n| n.contains("blimp-1")));
    assert!(s.contains("name contains: blimp-1▏ 10 shown"), "{s}");
    insta::assert_snapshot!("filtered_by_name", s);
    // The selection follows to a shown blimp; Enter keeps the filter.
    assert!(names.contains(&a.state.snapshot.blimps[a.view.selected].label().to_string()));
    key(&mut a, KeyCode::Enter);
    assert_eq!(table_names(&render(&a, 160, TALL)).len(), 10);
    // Esc in the name field clears it.
    key(&mut a, KeyCode::Char('/'));
    key(&mut a, KeyCode::Esc);
    assert_eq!(table_names(&render(&a, 160, TALL)).len(), 30);
}

#[test]
fn up_and_down_follow_the_rows_as_shown() {
    let mut a = app(30);
    // By battery: ↓ goes to the next lower battery, not the next row number.
    for _ in 0..3 {
        key(&mut a, KeyCode::Char('o'));
    }
    let names = table_names(&render(&a, 160, TALL));
    key(&mut a, KeyCode::Up);
    for _ in 0..40 {
        key(&mut a, KeyCode::Up);
    }
    let sel = |a: &mochi_tui::App| a.state.snapshot.blimps[a.view.selected].label().to_string();
    assert_eq!(sel(&a), names[0]);
    key(&mut a, KeyCode::Down);
    assert_eq!(sel(&a), names[1]);
    key(&mut a, KeyCode::Down);
    assert_eq!(sel(&a), names[2]);
}
