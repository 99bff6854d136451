//! Selecting a blimp by number: while a number is being typed the target is shown in the
//! header, on its row and in the footer; `Enter` selects it; a key that acts on one blimp
//! does nothing but say so (it would act on the blimp selected before); keys that act on the
//! whole swarm work at once. Each case is a snapshot of the screen.

#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use crossterm::event::KeyCode;
use mochi_tui::{Request, fake};

/// The footer line (the screen's last non-empty line).
fn footer(screen: &str) -> &str {
    screen.lines().rev().find(|l| !l.is_empty()).unwrap_or("")
}

/// The swarm table's row of blimp `label` (not the header, not a pane's title).
fn row<'a>(screen: &'a str, label: &str) -> &'a str {
    screen
        .lines()
        .skip(1)
        .find(|l| l.contains(label) && !l.contains('─'))
        .unwrap_or("")
}

#[test]
fn a_typed_number_is_shown_in_the_header_on_its_row_and_in_the_footer() {
    let mut a = app(8);
    assert_eq!(key(&mut a, KeyCode::Char('3')), vec![]);
    let s = render(&a, 80, 24);
    let header = s.lines().next().unwrap();
    assert!(header.contains("▸ #3 blimp-03?"), "header: {header}");
    assert!(row(&s, "blimp-03").starts_with("▸3 "), "{s}");
    assert!(
        footer(&s).contains("select blimp #3_ (blimp-03)  Enter selects, Esc cancels"),
        "{s}"
    );
    // The focus pane still shows the blimp selected now, by name.
    assert!(s.contains(" blimp-02 "), "{s}");
    insta::assert_snapshot!(s);
}

#[test]
fn m_while_a_number_is_pending_does_nothing_but_say_so() {
    let mut a = app(8);
    key(&mut a, KeyCode::Char('3'));
    assert_eq!(
        key(&mut a, KeyCode::Char('m')),
        vec![],
        "no Manual for the blimp selected before (blimp-02)"
    );
    assert!(a.manual.is_none());
    let s = render(&a, 80, 24);
    assert!(
        footer(&s).contains("press Enter to select #3 first, Esc to cancel"),
        "{s}"
    );
    assert!(s.contains("▸ #3 blimp-03?"), "the number stays pending");
    insta::assert_snapshot!(s);

    // The same for every key that acts on the selected blimp.
    for k in [
        KeyCode::Char('a'),
        KeyCode::Char('s'),
        KeyCode::Char('+'),
        KeyCode::Char('-'),
        KeyCode::Left,
        KeyCode::Char('.'),
        KeyCode::Char('f'),
        KeyCode::Char('b'),
        KeyCode::Char(' '),
        KeyCode::Char('t'),
        KeyCode::Char('P'),
    ] {
        assert_eq!(
            key(&mut a, k),
            vec![],
            "{k:?} sends nothing while #3 is pending"
        );
        assert!(a.view.modal.is_none() && a.marked.is_empty(), "{k:?}");
        assert!(
            a.current_status()
                .is_some_and(|st| st.text == "press Enter to select #3 first, Esc to cancel"),
            "{k:?}: {:?}",
            a.view.status
        );
    }
    assert_eq!(a.pending_number(), Some(3));
}

#[test]
fn enter_selects_the_typed_blimp_and_m_then_takes_that_one() {
    let mut a = app(8);
    key(&mut a, KeyCode::Char('3'));
    key(&mut a, KeyCode::Char('m'));
    key(&mut a, KeyCode::Enter);
    assert_eq!(a.selected_blimp().unwrap().label(), "blimp-03");
    assert_eq!(
        key(&mut a, KeyCode::Char('m')),
        vec![Request::TakeManual {
            blimp: fake::fake_mac(2)
        }]
    );
    let s = render(&a, 80, 24);
    assert!(
        footer(&s).contains("taking blimp-03 into Manual"),
        "the Manual request names the blimp: {s}"
    );
    assert!(s.contains(" blimp-03 "), "the focus pane names it: {s}");
    assert!(row(&s, "blimp-03").contains("auto→manual…"), "{s}");
    assert!(!s.contains("▸"), "nothing pending any more: {s}");
    insta::assert_snapshot!(s);
}

#[test]
fn e_stops_all_at_once_and_clears_the_pending_number() {
    let mut a = app(8);
    key(&mut a, KeyCode::Char('3'));
    assert_eq!(key(&mut a, KeyCode::Char('E')), vec![Request::EstopAll]);
    assert_eq!(a.pending_number(), None);
    let s = render(&a, 80, 24);
    assert!(!s.contains("▸ #3"), "{s}");
    insta::assert_snapshot!(s);
}

#[test]
fn land_all_works_at_once_while_a_number_is_pending() {
    let mut a = app(8);
    key(&mut a, KeyCode::Char('3'));
    assert_eq!(key(&mut a, KeyCode::Char('L')), vec![Request::LandAll]);
}

#[test]
fn esc_cancels_the_number_and_the_selection_stays() {
    let mut a = app(8);
    key(&mut a, KeyCode::Char('3'));
    key(&mut a, KeyCode::Esc);
    assert_eq!(a.pending_number(), None);
    assert_eq!(a.selected_blimp().unwrap().label(), "blimp-02");
    let s = render(&a, 80, 24);
    assert!(!s.contains("▸"), "{s}");
    assert_eq!(
        key(&mut a, KeyCode::Char('m')),
        vec![Request::TakeManual {
            blimp: fake::fake_mac(1)
        }],
        "with nothing pending, m acts on the selected blimp"
    );
}

#[test]
fn a_number_with_no_blimp_says_so() {
    let mut a = app(8);
    key(&mut a, KeyCode::Char('9'));
    let s = render(&a, 80, 24);
    assert!(
        s.lines().next().unwrap().contains("▸ #9: no such blimp"),
        "{s}"
    );
    assert!(footer(&s).contains("#9_ (no such blimp)"), "{s}");
    insta::assert_snapshot!(s);
}

#[test]
fn in_the_parameters_pane_enter_selects_the_typed_blimp_instead_of_editing() {
    let mut a = app(8);
    key(&mut a, KeyCode::Tab);
    key(&mut a, KeyCode::Char('5'));
    key(&mut a, KeyCode::Enter);
    assert!(
        a.view.modal.is_none(),
        "no editor opened: {:?}",
        a.view.modal
    );
    assert_eq!(a.selected_blimp().unwrap().label(), "blimp-05");
}

#[test]
fn arrows_cancel_the_number_and_move_the_selection() {
    let mut a = app(8);
    key(&mut a, KeyCode::Char('3'));
    key(&mut a, KeyCode::Down);
    assert_eq!(a.pending_number(), None);
    assert_eq!(a.selected_blimp().unwrap().label(), "blimp-03");
}
